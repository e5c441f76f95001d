//! `farm run`: a manifest's jobs on all cores, into the store, resumable.

use crate::farm::runner::{self, CheckpointOptions, RunEvent, RunOptions};
use crate::farm::shard::Shard;
use crate::farm::store::Store;
use crate::farm::store::Summary;
use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The experiment manifest (JSON).
    manifest: PathBuf,
    /// The SQLite store.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
    /// Worker threads, one job each (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Also redo jobs that failed in an earlier run.
    #[arg(long)]
    retry_failed: bool,
    /// Recompute the sweep's jobs that an older farm finished with other numerics (their
    /// rows are deleted first); without it such a store is refused.
    #[arg(long)]
    recompute_stale: bool,
    /// No progress lines; only a line per finished job.
    #[arg(long)]
    quiet: bool,
    /// Run only shard M of N (0 ≤ M < N), for running one sweep on many machines
    /// (`docs/CLUSTER.md`): `M/N` or `hash:M/N` deals jobs by key (stable under manifest
    /// edits), `count:M/N` by manifest position (balanced to one job).
    #[arg(long, value_name = "M/N")]
    shard: Option<Shard>,
    /// How often a running job writes a checkpoint (`checkpoints/` beside the store), so
    /// that a job stopped any way continues where it was: `90s`, `5m`, `1h`, or `off`.
    /// Ctrl-C and SIGTERM write one at once.
    #[arg(long, value_name = "DURATION", default_value = "5m", value_parser = parse_interval)]
    checkpoint_every: Interval,
    /// Also write every job's episodes, evaluations, bandit pulls and updates, live, as
    /// TensorBoard runs under DIR/<sweep>/ (`tensorboard --logdir DIR`).
    #[arg(long, value_name = "DIR")]
    tensorboard: Option<PathBuf>,
}

/// A checkpoint interval, or none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval(Option<Duration>);

/// The most worker threads `--jobs` may ask for: far past any core count, below what
/// creating the pool can fail at (100,000 threads panicked there).
const MAX_WORKERS: usize = 1024;

/// The longest checkpoint interval: past it, `off` says what is meant (and a timer of
/// thousands of years overflowed the clock arithmetic).
const MAX_INTERVAL_SECONDS: u64 = 366 * 24 * 3600;

/// `off`, or a positive number with a unit: `ms`, `s`, `m` or `h`.
fn parse_interval(text: &str) -> Result<Interval, String> {
    if text == "off" {
        return Ok(Interval(None));
    }
    let split = text
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(text.len());
    let (number, unit) = text.split_at(split);
    let seconds = match unit {
        "ms" => 1e-3,
        "s" => 1.0,
        "m" => 60.0,
        "h" => 3600.0,
        _ => {
            return Err(format!(
                "`{text}`: give a unit (ms, s, m or h), e.g. 5m, or `off`"
            ));
        }
    };
    match number.parse::<f64>() {
        Ok(n) if n > 0.0 && n.is_finite() => Duration::try_from_secs_f64(n * seconds)
            .ok()
            .filter(|d| *d <= Duration::from_secs(MAX_INTERVAL_SECONDS))
            .map(|d| Interval(Some(d)))
            .ok_or_else(|| {
                format!("`{text}`: at most a year ({MAX_INTERVAL_SECONDS} s), or `off`")
            }),
        _ => Err(format!(
            "`{text}`: expected a positive number and a unit, e.g. 5m, or `off`"
        )),
    }
}

/// Set by a first Ctrl-C or SIGTERM (stop at the next episode boundary, or with
/// checkpoints at the next point a job can resume from, writing one); a second exits at
/// once.
fn install_interrupt(stop: Arc<AtomicBool>, checkpoints: bool) {
    let presses = AtomicUsize::new(0);
    let _ = ctrlc::set_handler(move || {
        if presses.fetch_add(1, Ordering::SeqCst) == 0 {
            if checkpoints {
                super::note!(
                    "\nfarm: stopping: running jobs write a checkpoint and continue from it on resume (Ctrl-C again to quit now)"
                );
            } else {
                super::note!(
                    "\nfarm: stopping: running jobs end at their next episode and are redone on resume (Ctrl-C again to quit now)"
                );
            }
            stop.store(true, Ordering::SeqCst);
        } else {
            std::process::exit(130);
        }
    });
}

pub fn run(args: &RunArgs) -> Result<()> {
    if args.jobs == Some(0) {
        bail!(super::UsageError("--jobs must be at least 1".into()));
    }
    if let Some(jobs) = args.jobs.filter(|&j| j > MAX_WORKERS) {
        bail!(super::UsageError(format!(
            "--jobs {jobs}: at most {MAX_WORKERS} worker threads (each trains one job; this machine has {} cores)",
            std::thread::available_parallelism().map_or(1, |n| n.get())
        )));
    }
    let (manifest, jobs, text) = super::common::load_manifest(&args.manifest)?;
    let store = super::common::open_for_writing(&args.db)?;
    init_logging(&args.db)?;
    tracing::info!(sweep = %manifest.name, jobs = jobs.len(), db = %args.db.display(), "run started");
    let registering = Instant::now();
    store.register(&manifest, &text, &jobs)?;
    let stale = store.stale_jobs(&manifest.name)?;
    if !stale.is_empty() {
        if !args.recompute_stale {
            let (key, revision) = &stale[0];
            bail!(super::UsageError(format!(
                "{} of sweep {}'s jobs in {} were computed by an older farm (numerics revision {revision}, e.g. job {key}); this farm computes revision {}, and one store never mixes two numerics under one key: run with --recompute-stale to recompute them, or use another --db",
                stale.len(),
                manifest.name,
                args.db.display(),
                crate::NUMERICS_REVISION
            )));
        }
        let reset = store.reset_stale(&manifest.name)?;
        super::note!(
            "farm: {reset} jobs of numerics revision {} will be recomputed with revision {}",
            stale[0].1,
            crate::NUMERICS_REVISION
        );
    }
    tracing::info!(
        jobs = jobs.len(),
        seconds = registering.elapsed().as_secs_f64(),
        "sweep registered"
    );
    let before = store.counts(&manifest.name, args.shard)?;
    let total = match args.shard {
        Some(shard) => (0u64..)
            .zip(&jobs)
            .filter(|(p, j)| shard.contains(&j.key, *p))
            .count() as u64,
        None => jobs.len() as u64,
    };
    let shard_note = args
        .shard
        .map(|s| format!(" in shard {s} (of {} in all)", jobs.len()))
        .unwrap_or_default();
    super::note!(
        "farm: sweep {}: {} jobs{shard_note}, {} already done, store {}",
        manifest.name,
        total,
        before.done,
        args.db.display()
    );
    let mut options = RunOptions {
        retry_failed: args.retry_failed,
        shard: args.shard,
        ..RunOptions::default()
    };
    if let Some(jobs) = args.jobs {
        options.jobs = jobs;
    }
    if let Some(available) = crate::farm::available_memory() {
        options.jobs = fit_in_memory(&store, &jobs, args.shard, options.jobs, available)?;
        options.memory_limit = Some(available);
    }
    options.checkpoints = args.checkpoint_every.0.map(|every| CheckpointOptions {
        dir: super::common::checkpoint_dir(&args.db),
        every,
    });
    let stop = Arc::new(AtomicBool::new(false));
    install_interrupt(stop.clone(), options.checkpoints.is_some());

    let mut live = args
        .tensorboard
        .as_deref()
        .map(|dir| super::export_cmd::LiveRuns::new(dir, &manifest.name, &jobs, &args.db))
        .transpose()?;
    options.forward_records = live.is_some();
    let started = Instant::now();
    let mut reporter = Reporter::new(total, before.done, args.quiet);
    let stats = runner::run(
        &store,
        &manifest.name,
        &options,
        stop.clone(),
        &mut |event| {
            if let Some(live) = &mut live {
                live.observe(&event);
            }
            reporter.report(event)
        },
    )?;
    reporter.finish();
    let after = store.counts(&manifest.name, args.shard)?;
    let wall = started.elapsed().as_secs_f64();
    // The store's share of the wall time says something only when jobs trained; a
    // re-run of a finished sweep printed "store 0.004 s = 88.95 %".
    let overhead = if stats.finished + stats.failed + stats.released > 0 {
        format!(
            "; store {:.3} s = {:.2} %",
            stats.store_seconds,
            100.0 * stats.store_seconds / wall.max(1e-9)
        )
    } else {
        String::new()
    };
    super::note!(
        "farm: sweep {}: {} done, {} failed, {} pending, {} running elsewhere ({:.1} s{overhead})",
        manifest.name,
        after.done,
        after.failed,
        after.pending,
        after.running,
        wall,
    );
    if stop.load(Ordering::SeqCst) {
        // exit() runs no destructors: close the store first, so that its WAL is folded
        // into the .sqlite file (a stopped sweep's file alone then holds everything).
        drop(store);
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

/// The machine's available memory in bytes (Linux's `MemAvailable`), if it says.
fn gib(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / (1u64 << 30) as f64)
}

/// The worker count at which the jobs this run may start fit in `available` bytes
/// together: fewer than `workers` if that many of the largest would not. A job that alone
/// needs more than `available` does not count here: the runner fails it when claimed
/// ([`RunOptions::memory_limit`]), before it allocates anything.
fn fit_in_memory(
    store: &Store,
    jobs: &[crate::farm::manifest::Job],
    shard: Option<crate::farm::shard::Shard>,
    workers: usize,
    available: u64,
) -> Result<usize> {
    let statuses = store.statuses()?;
    let largest = (0u64..)
        .zip(jobs)
        .filter(|(p, j)| shard.is_none_or(|s| s.contains(&j.key, *p)))
        .filter(|(_, j)| statuses.get(&j.key).map(String::as_str) != Some("done"))
        .map(|(_, j)| crate::algo::memory_estimate(&j.config))
        .filter(|&bytes| bytes <= available)
        .max();
    let Some(bytes) = largest else {
        return Ok(workers);
    };
    let fit = usize::try_from(available / bytes.max(1))
        .unwrap_or(usize::MAX)
        .max(1);
    if fit < workers {
        super::note!(
            "farm: running {fit} job(s) at a time instead of {workers}: the largest needs at least {} and {} is available",
            gib(bytes),
            gib(available)
        );
        return Ok(fit);
    }
    Ok(workers)
}

/// The display of a run: an overall bar (jobs done of total, ETA) and one line per running
/// job on a terminal; plain log lines otherwise, or with `--quiet`. It changes only in
/// response to run events.
struct Reporter {
    bars: Option<(MultiProgress, ProgressBar)>,
    running: BTreeMap<String, (String, Option<ProgressBar>, Vec<f64>, crate::algo::Budget)>,
    /// Per running job, the fraction of its budget done.
    progress: BTreeMap<String, f64>,
    done: u64,
    done_before: u64,
    total: u64,
    started: Instant,
}

/// The sweep's time left, from the work this run has done: a finished job counts 1, a
/// running one the fraction of its budget done, and the rest goes at the rate of that
/// work over the elapsed wall time (so it is spread over the workers). `None` until there
/// is a basis: 2 s and a hundredth of a job.
fn time_left(
    total: u64,
    done_before: u64,
    finished: u64,
    running: impl Iterator<Item = f64>,
    elapsed: Duration,
) -> Option<Duration> {
    let work = finished as f64 + running.sum::<f64>();
    if elapsed < Duration::from_secs(2) || work < 0.01 {
        return None;
    }
    let left = (total.saturating_sub(done_before) as f64 - work).max(0.0);
    Some(Duration::from_secs_f64(left * elapsed.as_secs_f64() / work))
}

/// A duration as a person reads an ETA: `45s`, `12m 05s`, `3h 20m`.
fn human(duration: Duration) -> String {
    let s = duration.as_secs();
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m {:02}s", s / 60, s % 60),
        _ => format!("{}h {:02}m", s / 3600, (s % 3600) / 60),
    }
}

impl Reporter {
    fn new(total: u64, done: u64, quiet: bool) -> Self {
        let bars = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let multi = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
            let overall = multi.add(ProgressBar::new(total));
            overall.set_style(
                ProgressStyle::with_template(
                    "{prefix:.bold} [{bar:30}] {pos}/{len} jobs  {elapsed_precise} elapsed, {msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            overall.set_prefix("sweep");
            overall.set_position(done);
            overall.set_message("ETA estimating…");
            overall.enable_steady_tick(Duration::from_millis(500));
            (multi, overall)
        });
        Reporter {
            bars,
            running: BTreeMap::new(),
            progress: BTreeMap::new(),
            done,
            done_before: done,
            total,
            started: Instant::now(),
        }
    }

    fn line(&self, text: String) {
        match &self.bars {
            Some((multi, _)) => {
                let _ = multi.println(text);
            }
            None => super::note!("{text}"),
        }
    }

    fn report(&mut self, event: RunEvent) {
        match event {
            RunEvent::JobStarted { key, label, budget } => {
                let bar = self.bars.as_ref().map(|(multi, _)| {
                    let bar = multi.add(ProgressBar::new_spinner());
                    bar.set_style(
                        ProgressStyle::with_template("  {spinner} {msg}").expect("valid template"),
                    );
                    bar.set_message(format!("{label}: starting"));
                    bar.enable_steady_tick(Duration::from_millis(200));
                    bar
                });
                self.running.insert(key, (label, bar, Vec::new(), budget));
            }
            RunEvent::JobProgress { key, episode } => {
                if let Some((label, bar, returns, budget)) = self.running.get_mut(&key) {
                    returns.push(episode.episode_return);
                    let of_episodes = budget
                        .episodes
                        .map_or(0.0, |n| (episode.index + 1) as f64 / n as f64);
                    let of_steps = budget
                        .env_steps
                        .map_or(0.0, |n| episode.env_steps as f64 / n as f64);
                    self.progress
                        .insert(key.clone(), of_episodes.max(of_steps).min(1.0));
                    if let Some(bar) = bar {
                        let recent = &returns[returns.len().saturating_sub(20)..];
                        let mean = recent.iter().sum::<f64>() / recent.len() as f64;
                        let of =
                            |limit: Option<u64>| limit.map_or(String::new(), |l| format!("/{l}"));
                        bar.set_message(format!(
                            "{label}: episode {}{}, {}{} env steps, recent return {mean:.1}",
                            episode.index + 1,
                            of(budget.episodes),
                            episode.env_steps,
                            of(budget.env_steps)
                        ));
                    }
                }
                self.show_eta();
            }
            RunEvent::JobFinished { key, summary } => {
                self.done += 1;
                self.progress.remove(&key);
                let label = self.close(&key);
                let eta = self.eta_text();
                self.line(format!(
                    "{}; sweep {eta}",
                    finished_line(self.done, self.total, &label, &key, &summary)
                ));
                if let Some((_, overall)) = &self.bars {
                    overall.inc(1);
                }
                self.show_eta();
            }
            RunEvent::JobFailed { key, error } => {
                let label = self.close(&key);
                self.line(format!(
                    "farm: job {label} ({}) failed: {error}",
                    &key[..12]
                ));
            }
            RunEvent::JobResumed { key, episodes } => {
                let label = self.running.get(&key).map_or("", |r| r.0.as_str());
                self.line(format!(
                    "farm: job {label} ({}) continues from its checkpoint after episode {episodes}",
                    &key[..12]
                ));
            }
            // The progress display shows episodes; TensorBoard shows the rest.
            RunEvent::JobRecorded { .. } => {}
            RunEvent::CheckpointRefused { key, reason } => {
                let label = self.running.get(&key).map_or("", |r| r.0.as_str());
                self.line(format!(
                    "farm: warning: job {label} ({}) starts again from episode 0: its checkpoint cannot be used ({reason})",
                    &key[..12]
                ));
            }
        }
    }

    fn eta_text(&self) -> String {
        time_left(
            self.total,
            self.done_before,
            self.done - self.done_before,
            self.progress.values().copied(),
            self.started.elapsed(),
        )
        .map_or("ETA estimating…".into(), |left| {
            format!("ETA {}", human(left))
        })
    }

    fn show_eta(&self) {
        if let Some((_, overall)) = &self.bars {
            overall.set_message(self.eta_text());
        }
    }

    fn close(&mut self, key: &str) -> String {
        match self.running.remove(key) {
            Some((label, bar, _, _)) => {
                if let (Some(bar), Some((multi, _))) = (bar, &self.bars) {
                    bar.finish_and_clear();
                    multi.remove(&bar);
                }
                label
            }
            None => String::new(),
        }
    }

    fn finish(&mut self) {
        if let Some((_, overall)) = &self.bars {
            overall.finish_and_clear();
        }
    }
}

fn finished_line(done: u64, total: u64, label: &str, key: &str, summary: &Summary) -> String {
    let result = if summary.episodes == 0 {
        // A budget shorter than an episode: there is no return to show (and the empty
        // mean would print as -0.0).
        "no episode finished".to_string()
    } else {
        format!(
            "last-100 return {:.1} ± {:.1}, {} episodes",
            summary.last100_mean,
            summary.last100_var.sqrt(),
            summary.episodes
        )
    };
    format!(
        "[{done}/{total} done] {label} ({}): {result} in {:.1} s",
        &key[..12],
        summary.wall_seconds
    )
}

/// tracing to stderr, filtered by `RUST_LOG` (default: warnings), and at `info` to
/// `farm.log` beside the store, appended across runs.
fn init_logging(db: &std::path::Path) -> Result<()> {
    use tracing_subscriber::prelude::*;
    use tracing_subscriber::{EnvFilter, fmt};
    let path = db.with_file_name("farm.log");
    super::output::check_output(&path, Some(db))?;
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("failed to open the log {}", path.display()))?;
    let stderr = fmt::layer()
        .with_writer(std::io::stderr)
        .with_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn")));
    let log = fmt::layer()
        .with_ansi(false)
        .with_writer(std::sync::Mutex::new(file))
        .with_filter(EnvFilter::new("info"));
    // A second initialisation (tests driving run() twice in one process) keeps the first.
    let _ = tracing_subscriber::registry()
        .with(stderr)
        .with(log)
        .try_init();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_left_counts_running_jobs_and_waits_for_a_basis() {
        let s = Duration::from_secs_f64;
        assert_eq!(time_left(15, 0, 0, [0.3].into_iter(), s(1.0)), None);
        assert_eq!(time_left(15, 0, 0, [0.0].into_iter(), s(30.0)), None);
        // The case: one worker, 69 s jobs. Before the first job ends the running
        // one already gives a rate (not "0s"); right after, the rest is ~15 minutes (not
        // "6d").
        let before = time_left(15, 0, 0, [0.5].into_iter(), s(34.5)).unwrap();
        assert!(
            (before.as_secs_f64() - 14.5 * 69.0).abs() < 1e-6,
            "{before:?}"
        );
        let after = time_left(15, 0, 1, [0.0].into_iter(), s(69.0)).unwrap();
        assert!(
            (after.as_secs_f64() - 14.0 * 69.0).abs() < 1e-6,
            "{after:?}"
        );
        // Jobs done by an earlier run are neither work of this run nor left to do.
        let resumed = time_left(15, 10, 1, [0.0].into_iter(), s(69.0)).unwrap();
        assert!((resumed.as_secs_f64() - 4.0 * 69.0).abs() < 1e-6);
        assert_eq!(time_left(3, 0, 3, std::iter::empty(), s(9.0)), Some(s(0.0)));
    }

    #[test]
    fn etas_read_as_minutes_and_hours() {
        assert_eq!(human(Duration::from_secs(45)), "45s");
        assert_eq!(human(Duration::from_secs(725)), "12m 05s");
        assert_eq!(human(Duration::from_secs(12_000)), "3h 20m");
    }

    #[test]
    fn checkpoint_intervals_need_a_unit() {
        assert_eq!(parse_interval("off"), Ok(Interval(None)));
        assert_eq!(
            parse_interval("5m"),
            Ok(Interval(Some(Duration::from_secs(300))))
        );
        assert_eq!(
            parse_interval("100ms"),
            Ok(Interval(Some(Duration::from_millis(100))))
        );
        assert!(parse_interval("5").unwrap_err().contains("unit"));
        assert!(parse_interval("0s").is_err());
        assert!(parse_interval("-1m").is_err());
    }
}
