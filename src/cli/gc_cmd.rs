//! `farm gc`: removes what no sweep needs any more — jobs that belong to no sweep (left
//! when a manifest was edited), the store's own checkpoint files of jobs that are
//! finished or gone, and checkpoint temporaries whose writer died. Another store's
//! checkpoints are never touched: each store has its own directory.

use super::UsageError;
use crate::farm::store::Store;
use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct GcArgs {
    /// The store to clean.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
    /// Only list what would be removed.
    #[arg(long)]
    dry_run: bool,
}

pub fn run(args: &GcArgs) -> Result<()> {
    if !args.db.is_file() {
        bail!(UsageError(format!("no store at {}", args.db.display())));
    }
    let store = super::common::open_for_writing(&args.db)?;
    let orphans = if args.dry_run {
        store.orphan_jobs()?
    } else {
        store.remove_orphan_jobs()?
    };
    let verb = if args.dry_run {
        "would remove"
    } else {
        "removed"
    };
    for key in &orphans {
        println!("{verb} job {key} (in no sweep)");
    }
    let own = super::common::checkpoint_dir(&args.db);
    let shared = super::common::shared_checkpoint_dir(&args.db);
    let useless = useless_checkpoints(&store, &own)?;
    for path in &useless {
        if !args.dry_run {
            std::fs::remove_file(path)
                .with_context(|| format!("failed to remove {}", path.display()))?;
        }
        println!("{verb} {}", path.display());
    }
    let mut temporaries = Vec::new();
    for dir in [&own, &shared] {
        temporaries.extend(
            crate::farm::checkpoint::abandoned_temporaries(dir, !args.dry_run)
                .with_context(|| format!("failed to clean {}", dir.display()))?,
        );
    }
    for path in &temporaries {
        println!("{verb} {} (a write cut short)", path.display());
    }
    let older = older_farms_checkpoints(&shared);
    if older > 0 {
        println!(
            "kept {older} checkpoint files in {} written by an older farm: any store in {} may continue from them, so gc leaves them (remove them by hand once no store there needs them)",
            shared.display(),
            shared.parent().map_or(shared.as_path(), |p| p).display()
        );
    }
    println!(
        "farm gc: {verb} {} jobs in no sweep and {} checkpoint files",
        orphans.len(),
        useless.len() + temporaries.len()
    );
    Ok(())
}

/// The checkpoints in `store`'s own directory that none of its jobs can continue from:
/// the job is done, failed or gone from the store. Only `store` writes that directory, so
/// no other store's progress is there.
fn useless_checkpoints(store: &Store, dir: &Path) -> Result<Vec<PathBuf>> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(Vec::new());
    };
    let statuses = store.statuses()?;
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    Ok(paths
        .into_iter()
        .filter(|path| {
            checkpoint_key(path).is_some_and(|key| {
                !matches!(
                    statuses.get(key).map(String::as_str),
                    Some("pending" | "running")
                )
            })
        })
        .collect())
}

/// How many `<key>.ckpt` files lie in the directory older farms shared between stores.
fn older_farms_checkpoints(dir: &Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |entries| {
        entries
            .filter_map(|e| e.ok())
            .filter(|e| checkpoint_key(&e.path()).is_some())
            .count()
    })
}

/// The job key of a checkpoint file's name, `<32 hex digits>.ckpt`.
fn checkpoint_key(path: &Path) -> Option<&str> {
    let key = path.file_name()?.to_str()?.strip_suffix(".ckpt")?;
    (key.len() == 32 && key.bytes().all(|b| b.is_ascii_hexdigit())).then_some(key)
}
