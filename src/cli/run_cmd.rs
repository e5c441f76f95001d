//! `farm run`: a manifest's jobs on all cores, into the store, resumable.

use crate::farm::runner::{self, RunEvent, RunOptions};
use crate::farm::store::Store;
use anyhow::{Context, Result, bail};
use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The experiment manifest (JSON).
    manifest: PathBuf,
    /// The SQLite store.
    #[arg(long, default_value = "results/farm.sqlite")]
    db: PathBuf,
    /// Worker threads, one job each (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Also redo jobs that failed in an earlier run.
    #[arg(long)]
    retry_failed: bool,
    /// No progress lines; only a line per finished job.
    #[arg(long)]
    quiet: bool,
}

/// Set by a first Ctrl-C (stop at the next episode boundary); a second exits at once.
fn install_interrupt(stop: Arc<AtomicBool>) {
    let presses = AtomicUsize::new(0);
    let _ = ctrlc::set_handler(move || {
        if presses.fetch_add(1, Ordering::SeqCst) == 0 {
            eprintln!(
                "\nfarm: stopping: running jobs end at their next episode and are redone on resume (Ctrl-C again to quit now)"
            );
            stop.store(true, Ordering::SeqCst);
        } else {
            std::process::exit(130);
        }
    });
}

pub fn run(args: &RunArgs) -> Result<()> {
    let (manifest, jobs) = super::plan_cmd::load(&args.manifest)?;
    let text = std::fs::read_to_string(&args.manifest)?;
    let store = Store::open(&args.db)
        .with_context(|| format!("failed to open the store {}", args.db.display()))?;
    store.register(&manifest, &text, &jobs)?;
    let before = store.counts(&manifest.name)?;
    let total = jobs.len() as u64;
    eprintln!(
        "farm: sweep {}: {} jobs, {} already done, store {}",
        manifest.name,
        total,
        before.done,
        args.db.display()
    );
    let mut options = RunOptions {
        retry_failed: args.retry_failed,
        ..RunOptions::default()
    };
    if let Some(jobs) = args.jobs {
        if jobs == 0 {
            bail!(super::UsageError("--jobs must be at least 1".into()));
        }
        options.jobs = jobs;
    }
    let stop = Arc::new(AtomicBool::new(false));
    install_interrupt(stop.clone());

    let started = Instant::now();
    let mut done = before.done;
    let mut progress: BTreeMap<String, (String, u64)> = BTreeMap::new();
    let mut last_print = Instant::now();
    let quiet = args.quiet;
    let stats = runner::run(
        &store,
        &manifest.name,
        &options,
        stop.clone(),
        &mut |event| match event {
            RunEvent::JobStarted { key, label } => {
                progress.insert(key, (label, 0));
            }
            RunEvent::JobProgress { key, episode } => {
                if let Some(entry) = progress.get_mut(&key) {
                    entry.1 = episode.index + 1;
                }
                if !quiet && last_print.elapsed().as_millis() >= 1000 {
                    last_print = Instant::now();
                    let running: Vec<String> = progress
                        .values()
                        .map(|(l, e)| format!("{l}: {e} ep"))
                        .collect();
                    eprintln!(
                        "[{done}/{total} done, {:.0} s] {}",
                        started.elapsed().as_secs_f64(),
                        running.join(" | ")
                    );
                }
            }
            RunEvent::JobFinished { key, summary } => {
                done += 1;
                let label = progress.remove(&key).map(|p| p.0).unwrap_or_default();
                eprintln!(
                    "[{done}/{total} done] {label} ({}): last-100 return {:.1} ± {:.1}, {} episodes in {:.1} s",
                    &key[..12],
                    summary.last100_mean,
                    summary.last100_var.sqrt(),
                    summary.episodes,
                    summary.wall_seconds
                );
            }
            RunEvent::JobFailed { key, error } => {
                let label = progress.remove(&key).map(|p| p.0).unwrap_or_default();
                eprintln!("farm: job {label} ({}) failed: {error}", &key[..12]);
            }
        },
    )?;
    let after = store.counts(&manifest.name)?;
    eprintln!(
        "farm: sweep {}: {} done, {} failed, {} pending, {} running elsewhere ({:.1} s)",
        manifest.name,
        after.done,
        after.failed,
        after.pending,
        after.running,
        started.elapsed().as_secs_f64()
    );
    if stop.load(Ordering::SeqCst) {
        std::process::exit(130);
    }
    if stats.failed > 0 || after.failed > 0 {
        bail!(
            "{} job(s) failed; see `farm status`, or rerun with --retry-failed",
            after.failed
        );
    }
    Ok(())
}
