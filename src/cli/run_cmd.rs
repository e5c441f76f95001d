//! `farm run`: a manifest's jobs on all cores, into the store, resumable.

use crate::farm::runner::{self, CheckpointOptions, RunOptions};
use crate::farm::shard::Shard;
use crate::farm::store::Store;
use anyhow::{Context, Result, bail};
use clap::Args;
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
    /// A search's shard: first take the search's progress from STORE, where the shards
    /// are merged, so the rungs the other shards' trials reached are decided here
    /// (docs/SEARCH.md, "Past one machine"). A missing STORE is a first round.
    #[arg(long, value_name = "STORE", requires = "shard")]
    rungs_from: Option<PathBuf>,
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

/// Where a search stands in its budget unit, for the progress display: the units it gives
/// its trials and those they have run, of this shard's share (`shard_jobs` of `all_jobs`)
/// when sharded, a share that is only approximate, as a shard's trials are promoted or
/// stopped by the others' scores too.
fn search_work(
    store: &Store,
    sweep: &str,
    shard_jobs: u64,
    all_jobs: u64,
) -> Result<Option<super::reporter::SearchWork>> {
    let Some(view) = super::search_view::view(store, sweep)? else {
        return Ok(None);
    };
    let jobs = store.jobs(sweep)?;
    let share = |units: u64| (units as u128 * shard_jobs as u128 / all_jobs.max(1) as u128) as u64;
    Ok(Some(super::reporter::SearchWork::new(
        view.plan.search.budget,
        share(view.planned()),
        share(view.run_so_far(&view.stored_units(&jobs))),
    )))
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
    let search = manifest
        .search_plan()
        .map_err(|e| super::UsageError(format!("{}: {e}", args.manifest.display())))?;
    let pbt = search
        .as_ref()
        .is_some_and(|plan| matches!(plan.search.method, crate::farm::search::Method::Pbt(_)));
    if search.is_some() {
        if args.checkpoint_every.0.is_none() {
            bail!(super::UsageError(
                "a search pauses its trials at checkpoints and continues the promoted ones from them: run it without `--checkpoint-every off`".into()
            ));
        }
    } else if args.rungs_from.is_some() {
        bail!(super::UsageError(format!(
            "--rungs-from is for a search's shards, and {} has no `search` section: a grid's shards need nothing from each other",
            args.manifest.display()
        )));
    }
    let store = super::common::open_for_writing(&args.db)?;
    init_logging(&args.db)?;
    tracing::info!(sweep = %manifest.name, jobs = jobs.len(), db = %args.db.display(), "run started");
    let registering = Instant::now();
    match &search {
        // The segments made so far stay on the sweep's list: their rows are the search's.
        Some(plan) if pbt => {
            let population = crate::farm::pbt::read_population(&store, plan)?;
            store.register(&manifest, &text, &population.jobs())?;
        }
        _ => store.register(&manifest, &text, &jobs)?,
    }
    if let Some(merged) = &args.rungs_from {
        take_rungs_from(&store, &args.db, merged, &manifest.name)?;
    }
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
        shared_dir: Some(super::common::shared_checkpoint_dir(&args.db)),
        every,
    });
    remove_abandoned_temporaries(&args.db);
    let stop = Arc::new(AtomicBool::new(false));
    install_interrupt(stop.clone(), options.checkpoints.is_some());

    let mut live = args
        .tensorboard
        .as_deref()
        .map(|dir| {
            // The store's rows of the sweep's jobs give the groups' labels (run names).
            let names = super::export_cmd::run_names(&store.jobs(&manifest.name)?);
            super::export_cmd::LiveRuns::new(dir, &manifest.name, &jobs, &names, &args.db)
        })
        .transpose()?;
    options.forward_records = live.is_some();
    let started = Instant::now();
    let search_work = match &search {
        Some(_) => search_work(&store, &manifest.name, total, jobs.len() as u64)?,
        None => None,
    };
    let mut reporter = super::reporter::Reporter::new(total, before.done, search_work, args.quiet);
    let mut run_pool = |store: &Store| {
        runner::run(
            store,
            &manifest.name,
            &options,
            stop.clone(),
            &mut |event| {
                if let Some(live) = &mut live {
                    live.observe(&event);
                }
                reporter.report(event)
            },
        )
    };
    let (stats, waiting) = match &search {
        None => (run_pool(&store)?, None),
        Some(plan) => {
            let dir = super::common::checkpoint_dir(&args.db);
            let (stats, finished) = run_decided(&store, &stop, &mut run_pool, || {
                if pbt {
                    decide_pbt(&store, (&manifest, &text), plan, &dir)
                } else {
                    decide_rungs(&store, &manifest.name, plan)
                }
            })?;
            (stats, (!finished).then_some(plan.rounds()))
        }
    };
    reporter.finish();
    if let (Some(shard), Some(rounds), false) = (args.shard, waiting, stop.load(Ordering::SeqCst)) {
        super::note!(
            "farm: shard {shard} of search {} is at a rung: its other trials wait for the other shards' scores. Merge the shards (`farm merge --into MERGED SHARD_STORES…`), then run every shard again with `--rungs-from MERGED`; the search takes at most {rounds} such rounds",
            manifest.name
        );
    }
    let after = store.counts(&manifest.name, args.shard)?;
    // A search's trials stopped for good are pending in the store but will not run.
    let (stopped, stopped_note) = match &search {
        Some(_) => {
            let view = super::search_view::view(&store, &manifest.name)?;
            let keys = view
                .as_ref()
                .map(|view| view.stopped_early())
                .unwrap_or_default();
            let name = view.as_ref().map_or("stopped early", |v| v.stopped_name());
            let stopped = store.pending_among(&manifest.name, args.shard, &keys)?;
            (stopped, format!(", {stopped} {name}"))
        }
        None => (0, String::new()),
    };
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
        "farm: sweep {}: {} done, {} failed, {} pending{stopped_note}, {} running elsewhere ({:.1} s{overhead})",
        manifest.name,
        after.done,
        after.failed,
        after.pending - stopped,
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
    if stats.deferred > 0 {
        bail!(super::LeftPending(format!(
            "{} job(s) left pending: each needs more memory than this process may take (`farm status` says how much); run them where they fit, or shrink them",
            stats.deferred
        )));
    }
    Ok(())
}

/// Runs a search round by round: `decide` reads the stored rows, sets every trial's
/// budget from its method's decisions and says whether the search is finished and
/// whether anything may run; then the pool runs what may, and it decides again, until
/// the search is finished, a stop is asked, or nothing is left that this process can
/// run (trials running in another process, or in another shard). Says whether the
/// search finished.
fn run_decided(
    store: &Store,
    stop: &AtomicBool,
    run_pool: &mut dyn FnMut(&Store) -> Result<runner::RunStats, crate::farm::store::StoreError>,
    mut decide: impl FnMut() -> Result<Decided>,
) -> Result<(runner::RunStats, bool)> {
    let mut total = runner::RunStats::default();
    loop {
        let Decided { finished, runnable } = decide()?;
        if finished || !runnable {
            return Ok((total, finished));
        }
        let stats = run_pool(store)?;
        total += stats;
        if stop.load(Ordering::SeqCst) || stats.finished + stats.failed + stats.paused == 0 {
            return Ok((total, false));
        }
    }
}

/// What one decision step of a search found.
struct Decided {
    /// Every trial has run as far as the search lets it.
    finished: bool,
    /// Some trial may run now (false: the pool would find nothing).
    runnable: bool,
}

/// Successive halving's and Hyperband's step: each trial's budget is the budget of the
/// highest rung it entered.
fn decide_rungs(
    store: &Store,
    sweep: &str,
    plan: &crate::farm::manifest::SearchPlan,
) -> Result<Decided> {
    use crate::farm::search;
    let (decisions, progress) = search::read_decisions(store, plan)?;
    let budgets: Vec<(String, u64)> = plan
        .jobs
        .iter()
        .zip(&decisions.targets)
        .map(|(job, &budget)| (job.key.clone(), budget))
        .collect();
    store.set_trial_budgets(sweep, plan.search.budget, &budgets)?;
    for rung in decisions.rungs.iter().filter(|r| r.decided) {
        tracing::info!(
            bracket = rung.bracket,
            rung = rung.index,
            budget = rung.budget,
            trials = rung.trials.len(),
            promoted = rung.promoted,
            "rung decided"
        );
    }
    Ok(Decided {
        finished: decisions.finished(&plan.brackets),
        runnable: !search::runnable(&decisions, &progress).is_empty(),
    })
}

/// PBT's step: adds the segments made to the sweep, writes the lineage, copies each new
/// segment's start from its parent's checkpoint, and only then raises any budget — so a
/// parent's checkpoint is still its state at the generation's end when it is copied.
fn decide_pbt(
    store: &Store,
    (manifest, text): (&crate::farm::manifest::Manifest, &str),
    plan: &crate::farm::manifest::SearchPlan,
    checkpoint_dir: &std::path::Path,
) -> Result<Decided> {
    let sweep = &manifest.name;
    let population = record_population(store, (manifest, text), plan)?;
    seed_segments(store, sweep, &population, checkpoint_dir)?;
    store.set_trial_budgets(sweep, plan.search.budget, &segment_budgets(&population))?;
    for generation in population.generations.iter().filter(|g| g.decided) {
        tracing::info!(end = generation.end, "generation decided");
    }
    // Whether a segment may run is the pool's to find: a shard's own are some of them.
    Ok(Decided {
        finished: population.finished(plan),
        runnable: true,
    })
}

/// PBT's decisions as the stored rows give them, written down: the segments they made
/// join the sweep, and the lineage is replaced.
fn record_population(
    store: &Store,
    (manifest, text): (&crate::farm::manifest::Manifest, &str),
    plan: &crate::farm::manifest::SearchPlan,
) -> Result<crate::farm::pbt::Population> {
    let population = crate::farm::pbt::read_population(store, plan)?;
    store.register(manifest, text, &population.jobs())?;
    store.set_lineage(&manifest.name, &crate::farm::pbt::lineage(&population))?;
    Ok(population)
}

/// How far each PBT segment may run now.
fn segment_budgets(population: &crate::farm::pbt::Population) -> Vec<(String, u64)> {
    population
        .segments
        .iter()
        .zip(population.targets())
        .map(|(s, budget)| (s.job.key.clone(), budget))
        .collect()
}

/// Writes down the decisions of search `sweep` that `store`'s rows give, running
/// nothing: its trials' budgets, and PBT's segments and lineage. `farm merge` calls it,
/// so a store the shards are merged into holds what one store that ran the whole search
/// would, the last generation's scores included (no shard can decide those alone).
pub(super) fn record_decisions(store: &Store, sweep: &str) -> Result<()> {
    let Some(text) = store.manifest(sweep)? else {
        return Ok(());
    };
    let Ok(manifest) = crate::farm::manifest::Manifest::parse(&text) else {
        return Ok(());
    };
    let Some(plan) = manifest.search_plan()? else {
        return Ok(());
    };
    if matches!(plan.search.method, crate::farm::search::Method::Pbt(_)) {
        let population = record_population(store, (&manifest, &text), &plan)?;
        store.set_trial_budgets(sweep, plan.search.budget, &segment_budgets(&population))?;
    } else {
        decide_rungs(store, sweep, &plan)?;
    }
    Ok(())
}

/// Gives each PBT segment that starts from another member (and has not started) its
/// start: the parent's checkpoint, written as the segment's own. A parent's checkpoint
/// is taken only while the parent is still paused where it was ranked, so a parent run
/// on by another process is never copied from a later point.
fn seed_segments(
    store: &Store,
    sweep: &str,
    population: &crate::farm::pbt::Population,
    dir: &std::path::Path,
) -> Result<()> {
    use crate::farm::checkpoint;
    let statuses = store.statuses()?;
    let pauses = store.pauses(sweep)?;
    for segment in &population.segments {
        let Some((_, parent)) = segment.parent else {
            continue;
        };
        let key = &segment.job.key;
        let parent_key = &population.segments[parent].job.key;
        let started = statuses.get(key).map(String::as_str) != Some("pending")
            || pauses.contains_key(key)
            || checkpoint::path(dir, key).exists();
        if started {
            continue;
        }
        let Some(&(episodes, env_steps)) = pauses.get(parent_key) else {
            tracing::warn!(segment = %key, parent = %parent_key, "the parent is not paused: its start cannot be copied");
            continue;
        };
        // The pause row goes (in the claim's transaction) before a continued parent
        // writes a later checkpoint: still there after the read, the file was the pause's.
        let read = checkpoint::read(dir, parent_key);
        let still_paused = store.pauses(sweep)?.get(parent_key) == Some(&(episodes, env_steps));
        match read {
            Ok(Some(start)) if still_paused && start.state.episodes() == episodes => {
                checkpoint::write(dir, key, &start).with_context(|| {
                    format!(
                        "writing PBT segment {key}'s start (its parent {parent_key}'s checkpoint)"
                    )
                })?;
                tracing::info!(segment = %key, parent = %parent_key, episodes, "PBT segment starts from its parent's checkpoint");
            }
            found => {
                let why = match found {
                    Ok(Some(c)) if still_paused => format!(
                        "it is from episode {}, the pause from episode {episodes}",
                        c.state.episodes()
                    ),
                    Ok(Some(_)) => "the parent was continued meanwhile".to_string(),
                    Ok(None) => "there is none".to_string(),
                    Err(e) => e.to_string(),
                };
                tracing::warn!(segment = %key, parent = %parent_key, "the parent's checkpoint cannot start the segment: {why}");
            }
        }
    }
    Ok(())
}

/// A search shard's start: the sweep's rows from the store the shards are merged into,
/// so this shard's store holds every trial's progress and decides the rungs the others
/// reached. Nothing there yet (a first round) is no error.
fn take_rungs_from(
    store: &Store,
    db: &std::path::Path,
    merged: &std::path::Path,
    sweep: &str,
) -> Result<()> {
    if std::fs::canonicalize(merged).ok() == std::fs::canonicalize(db).ok() {
        bail!(super::UsageError(format!(
            "--rungs-from {} is this shard's own store (--db): give the store the shards are merged into",
            merged.display()
        )));
    }
    let has_sweep = merged.exists()
        && super::common::open_existing(merged)?
            .sweeps()?
            .iter()
            .any(|s| s == sweep);
    if !has_sweep {
        super::note!(
            "farm: {} holds no sweep {sweep} yet: a first round, decided from this shard's trials alone",
            merged.display()
        );
        return Ok(());
    }
    let stats = store
        .merge_sweeps_from(merged, &[sweep.to_string()])
        .with_context(|| format!("taking search {sweep}'s rungs from {}", merged.display()))?;
    // With their checkpoints: a PBT segment starts from a parent another shard ran.
    let carried = super::common::carry_checkpoints(merged, store, db)?;
    super::note!(
        "farm: took search {sweep}'s progress from {}: {} trials done there, {} paused further along ({carried} checkpoints carried)",
        merged.display(),
        stats.completed,
        stats.advanced
    );
    Ok(())
}

/// Removes the checkpoint temporaries that writers killed mid-write left (in the store's
/// checkpoint directory and the shared one older farms used); never one a live process
/// is writing. A failure here costs disk space, not results: it is logged and the run
/// goes on.
fn remove_abandoned_temporaries(db: &std::path::Path) {
    use crate::farm::checkpoint::abandoned_temporaries;
    for dir in [
        super::common::checkpoint_dir(db),
        super::common::shared_checkpoint_dir(db),
    ] {
        match abandoned_temporaries(&dir, true) {
            Ok(removed) => {
                for path in removed {
                    tracing::info!(path = %path.display(), "removed an abandoned checkpoint temporary");
                }
            }
            Err(e) => {
                tracing::warn!(dir = %dir.display(), "could not clean checkpoint temporaries: {e}")
            }
        }
    }
}

/// The machine's available memory in bytes (Linux's `MemAvailable`), if it says.
fn gib(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / (1u64 << 30) as f64)
}

/// The worker count at which the jobs this run may start fit in `available` bytes
/// together: fewer than `workers` if that many of the largest would not. A job that alone
/// needs more than `available` does not count here: the runner gives it back, pending
/// with the reason, when it claims it ([`RunOptions::memory_limit`]), before it allocates
/// anything.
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
