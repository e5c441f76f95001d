//! What several commands share: the error that means "fix your input" (exit 2), reading
//! the files a user names, opening the store, the `--db` argument, and clap parsers for
//! the lower layers' enums (which know nothing of clap).

use crate::farm::manifest::{Job, Manifest};
use crate::farm::store::{JobRow, Store, StoreError};
use crate::report;
use crate::report::stats::Bootstrap;
use anyhow::{Context, Result, bail};
use clap::Args;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use std::path::{Path, PathBuf};

/// Input the user has to fix (exit code 2), as opposed to a failure while working.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Jobs a run left pending because they do not fit this machine (exit code 3): nothing
/// failed, but the sweep is not done here.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct LeftPending(pub String);

/// Where `farm run` keeps results unless told otherwise.
pub const DEFAULT_STORE: &str = "results/farm.sqlite";

/// A clap parser for one of `all`'s values, spelled by `name` (`Difficulty::as_str`, …):
/// `--help` lists the names and a wrong one is refused with them, as clap's `ValueEnum`
/// would, without the sim and learn layers depending on clap.
pub(crate) fn choice<T>(
    all: &'static [T],
    name: fn(T) -> &'static str,
) -> impl TypedValueParser<Value = T>
where
    T: Copy + Send + Sync + 'static,
{
    PossibleValuesParser::new(all.iter().map(|&value| name(value))).map(move |text| {
        *all.iter()
            .find(|&&value| name(value) == text)
            .expect("clap accepts only the possible values")
    })
}

/// Reads the text file the user named as `what` ("manifest", "config"): a missing file,
/// a directory or text that is not UTF-8 is the user's to fix (exit 2).
pub(crate) fn read_input(path: &Path, what: &str) -> anyhow::Result<String> {
    use std::io::ErrorKind;
    std::fs::read_to_string(path).map_err(|e| {
        let reason = match e.kind() {
            ErrorKind::NotFound => "no such file".to_string(),
            ErrorKind::IsADirectory => "is a directory, not a file".to_string(),
            ErrorKind::InvalidData => "is not UTF-8 text".to_string(),
            _ if path.is_dir() => "is a directory, not a file".to_string(),
            _ => {
                return anyhow::Error::new(e)
                    .context(format!("failed to read {what} {}", path.display()));
            }
        };
        UsageError(format!("{what} {}: {reason}", path.display())).into()
    })
}

/// Reads a JSON file the user named (see [`read_input`]): duplicate keys and a BOM are
/// refused with their path, like any other bad input.
pub(crate) fn read_json(path: &Path, what: &str) -> anyhow::Result<serde_json::Value> {
    let text = read_input(path, what)?;
    crate::config::from_str(&text)
        .map_err(|e| UsageError(format!("{what} {}: {e}", path.display())).into())
}

/// Opens (creating if needed) the store at `db` for writing: a file that is not a farm
/// store — another program's database, not SQLite at all — is the user's to fix (exit 2).
pub(crate) fn open_for_writing(db: &Path) -> anyhow::Result<Store> {
    Store::open(db).map_err(|e| match e {
        StoreError::NotAStore { .. } => UsageError(format!("refusing to write into {e}")).into(),
        e => anyhow::Error::new(e).context(format!("failed to open the store {}", db.display())),
    })
}

/// How confidence intervals are bootstrapped.
#[derive(Debug, Clone, Args)]
pub struct BootstrapArgs {
    /// Bootstrap resamples for every confidence interval.
    #[arg(long, default_value_t = 2000)]
    resamples: usize,
    /// Confidence level of the intervals.
    #[arg(long, default_value_t = 0.95)]
    confidence: f64,
    /// Seed of the bootstrap resampling (same seed, same intervals).
    #[arg(long, default_value_t = 0)]
    bootstrap_seed: u64,
}

impl BootstrapArgs {
    pub fn bootstrap(&self) -> Result<Bootstrap> {
        if self.resamples == 0 {
            bail!(UsageError("--resamples must be at least 1".into()));
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            bail!(UsageError(format!(
                "--confidence must be between 0 and 1 (exclusive), got {}",
                self.confidence
            )));
        }
        Ok(Bootstrap {
            resamples: self.resamples,
            confidence: self.confidence,
            seed: self.bootstrap_seed,
        })
    }
}

/// Opens the store at `db` for reading only; a missing file, or one that is not a farm
/// store (or of a newer schema), is the user's to fix (exit 2).
pub(crate) fn open_existing(db: &Path) -> Result<Store> {
    if !db.exists() {
        bail!(UsageError(format!(
            "no store at {}: run `farm run MANIFEST --db {}` first",
            db.display(),
            db.display()
        )));
    }
    Store::open_read_only(db).map_err(|e| match e {
        StoreError::NotAStore { .. } => UsageError(e.to_string()).into(),
        e => e.into(),
    })
}

/// The sweeps a command is about: the one asked for, or every sweep in the store.
pub(crate) fn chosen_sweeps(
    store: &Store,
    db: &Path,
    sweep: &Option<String>,
) -> Result<Vec<String>> {
    let all = store.sweeps()?;
    if all.is_empty() {
        bail!(UsageError(format!(
            "{} holds no sweeps yet: `farm run MANIFEST --db {}` adds one",
            db.display(),
            db.display()
        )));
    }
    match sweep {
        Some(name) if !all.contains(name) => bail!(UsageError(format!(
            "no sweep `{name}` in {}; it has: {}",
            db.display(),
            all.join(", ")
        ))),
        Some(name) => Ok(vec![name.clone()]),
        None => Ok(all),
    }
}

/// The grouping asked for, or the default one for `jobs`.
/// A name `--group-by` does not know (a typo pooled every job under `name=null`) is the
/// user's to fix, with the names it knows.
pub(crate) fn dimensions(jobs: &[JobRow], group_by: &Option<Vec<String>>) -> Result<Vec<String>> {
    let Some(dims) = group_by else {
        return Ok(report::default_dimensions(jobs));
    };
    let known = report::known_dimensions(jobs);
    if let Some(unknown) = dims.iter().find(|d| !known.contains(d)) {
        bail!(UsageError(format!(
            "--group-by {unknown}: no such field; the jobs have: {}",
            known.join(", ")
        )));
    }
    Ok(dims.clone())
}

/// Reads, validates and expands a manifest; errors name the file and the JSON path.
/// Returns the text too, which the store keeps as given.
pub fn load_manifest(path: &Path) -> Result<(Manifest, Vec<Job>, String)> {
    let text = read_input(path, "manifest")?;
    let manifest =
        Manifest::parse(&text).map_err(|e| UsageError(format!("{}: {e}", path.display())))?;
    let jobs = manifest
        .expand()
        .map_err(|e| UsageError(format!("{}: {e}", path.display())))?;
    Ok((manifest, jobs, text))
}

/// Where the checkpoints of the store at `db` live: `checkpoints/<its file name>/` beside
/// it, a directory of its own, since stores side by side often hold the same job keys.
pub(crate) fn checkpoint_dir(db: &Path) -> PathBuf {
    let name = db.file_name().unwrap_or(db.as_os_str());
    shared_checkpoint_dir(db).join(name)
}

/// `checkpoints/` beside the store at `db`, where farms before per-store directories wrote
/// every store's checkpoints: a job still continues from its file there, and `farm gc`
/// keeps such files (any store in the directory may need one).
pub(crate) fn shared_checkpoint_dir(db: &Path) -> PathBuf {
    db.with_file_name("checkpoints")
}

/// After merging the store at `source_db` into `target` (at `target_db`): each job the
/// target now has paused where the source has it paused gets the source's checkpoint,
/// unless the target holds one of the same point already. So a trial continues, and a
/// PBT segment can copy a parent, in whichever store its shard meets the others in.
/// How many were carried.
pub(crate) fn carry_checkpoints(
    source_db: &Path,
    target: &Store,
    target_db: &Path,
) -> anyhow::Result<usize> {
    use crate::farm::checkpoint;
    let (from, into) = (checkpoint_dir(source_db), checkpoint_dir(target_db));
    if std::fs::canonicalize(source_db).ok() == std::fs::canonicalize(target_db).ok() {
        return Ok(0);
    }
    let theirs = Store::open_read_only(source_db)?.all_pauses()?;
    let mut carried = 0;
    for (key, point) in target.all_pauses()? {
        if theirs.get(&key) != Some(&point) {
            continue;
        }
        let Ok(Some(start)) = checkpoint::read(&from, &key) else {
            continue;
        };
        let here = checkpoint::read(&into, &key).ok().flatten();
        if here.is_some_and(|c| c.state.episodes() == start.state.episodes()) {
            continue;
        }
        checkpoint::write(&into, &key, &start)
            .with_context(|| format!("carrying job {key}'s checkpoint into {}", into.display()))?;
        carried += 1;
    }
    Ok(carried)
}
