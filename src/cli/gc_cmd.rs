//! `farm gc`: removes what no sweep needs any more — jobs that belong to no sweep (left
//! when a manifest was edited) and checkpoint files of jobs that are finished or gone.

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
    let (useless, foreign) = checkpoints(&store, &super::common::checkpoint_dir(&args.db))?;
    for path in &useless {
        if !args.dry_run {
            std::fs::remove_file(path)
                .with_context(|| format!("failed to remove {}", path.display()))?;
        }
        println!("{verb} {}", path.display());
    }
    for path in &foreign {
        println!(
            "kept {}: its job is not in {} (it may belong to another store in that directory)",
            path.display(),
            args.db.display()
        );
    }
    println!(
        "farm gc: {verb} {} jobs in no sweep and {} checkpoint files",
        orphans.len(),
        useless.len()
    );
    Ok(())
}

/// Checkpoint files no job of `store` can use (its job is done, failed or removed, or a
/// temporary left by a process that is gone), and those of keys `store` does not have.
fn checkpoints(store: &Store, dir: &Path) -> Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let (mut useless, mut foreign) = (Vec::new(), Vec::new());
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok((useless, foreign));
    };
    let statuses = store.statuses()?;
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for path in paths {
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        let Some((key, rest)) = name.split_once(".ckpt") else {
            continue;
        };
        if key.len() != 32 || !key.bytes().all(|b| b.is_ascii_hexdigit()) {
            continue;
        }
        if !rest.is_empty() {
            // `<key>.ckpt.<pid>.<n>.tmp`: a write cut short, unless its process still runs.
            let pid = rest.split('.').nth(1).unwrap_or("");
            let alive = !pid.is_empty() && Path::new(&format!("/proc/{pid}")).exists();
            if !alive {
                useless.push(path);
            }
            continue;
        }
        match statuses.get(key).map(String::as_str) {
            Some("pending" | "running") => {}
            Some(_) => useless.push(path),
            None => foreign.push(path),
        }
    }
    Ok((useless, foreign))
}
