//! The runner: claims a sweep's jobs from the store, trains them on a thread pool, and
//! writes what they report through the one store writer.
//!
//! ```text
//! dispatcher (this thread, owns the Store) ──claim──▶ rayon pool: one job per thread
//!        ▲                                                   │ algo::train(config, sink)
//!        └──────────── crossbeam channel of WorkerEvents ◀───┘
//! ```
//!
//! **Architecture invariant:** workers never touch the store; the dispatcher alone writes,
//! in batched transactions. A job's results depend only on its config: the pool size and
//! the order jobs finish in change nothing that is stored except timings.

use super::checkpoint::{self, Checkpoint};
use super::shard::Shard;
use super::store::{Claim, Store, StoreError, Summary};
use crate::algo::{self, Checkpoints, EpisodeRecord, LearnerState, TrainEvent};
use crate::search::BudgetUnit;
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use std::cell::{Cell, RefCell};
use std::collections::BTreeSet;
use std::ops::ControlFlow;
use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How a run behaves.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Worker threads (one job each).
    pub jobs: usize,
    /// Also redo jobs that failed before.
    pub retry_failed: bool,
    /// Run only this shard's jobs (`None`: all).
    pub shard: Option<Shard>,
    /// A running job whose heartbeat is older than this is taken back.
    pub stale_after: Duration,
    /// How often running jobs' heartbeats are refreshed.
    pub heartbeat_every: Duration,
    /// Events buffered before a write transaction (also written at least every second).
    pub batch_size: usize,
    /// Checkpoints of running jobs (`None`: a stopped job starts again from zero).
    pub checkpoints: Option<CheckpointOptions>,
    /// The bytes a job may take: one whose [`algo::memory_estimate`] is larger is given
    /// back when claimed ([`Store::defer`]: pending, with the reason), instead of aborting
    /// the process (`None`: no check).
    pub memory_limit: Option<u64>,
    /// Also report every evaluation, bandit pull and update (`RunEvent::JobRecorded`),
    /// for a reporter that shows them (TensorBoard).
    pub forward_records: bool,
}

/// Where and how often running jobs write checkpoints.
#[derive(Debug, Clone)]
pub struct CheckpointOptions {
    /// The directory of this store's `<job key>.ckpt` files
    /// (`checkpoints/<store file name>/` beside the store).
    pub dir: PathBuf,
    /// A directory older farms wrote every store's checkpoints to: read when a job has
    /// none in `dir`, never written or cleaned (another store may need its files).
    pub shared_dir: Option<PathBuf>,
    /// The time between two checkpoints of a job; a stop request also writes one.
    pub every: Duration,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            jobs: std::thread::available_parallelism().map_or(1, |n| n.get()),
            retry_failed: false,
            shard: None,
            stale_after: Duration::from_secs(60),
            heartbeat_every: Duration::from_secs(10),
            batch_size: 512,
            checkpoints: None,
            memory_limit: None,
            forward_records: false,
        }
    }
}

/// What workers tell the dispatcher.
enum WorkerEvent {
    Train {
        key: String,
        event: TrainEvent,
    },
    Finished {
        key: String,
        summary: Summary,
        policy: Vec<u8>,
    },
    Failed {
        key: String,
        error: String,
    },
    Stopped {
        key: String,
    },
    Paused {
        key: String,
        episodes: u64,
        env_steps: u64,
    },
    Resumed {
        key: String,
        episodes: u64,
    },
    CheckpointRefused {
        key: String,
        reason: String,
    },
}

/// What the run tells its reporter (the display), in order.
#[derive(Debug, Clone)]
pub enum RunEvent {
    /// A job was claimed and started.
    JobStarted {
        /// Job key.
        key: String,
        /// A short description: algorithm, env, seed.
        label: String,
        /// The job's budget.
        budget: crate::algo::Budget,
    },
    /// A job's evaluation, bandit pull or update, forwarded when
    /// [`RunOptions::forward_records`] asks for them (episodes come as `JobProgress`).
    JobRecorded {
        /// Job key.
        key: String,
        /// The event.
        event: TrainEvent,
    },
    /// A job's episode finished.
    JobProgress {
        /// Job key.
        key: String,
        /// The episode.
        episode: EpisodeRecord,
    },
    /// A job is done.
    JobFinished {
        /// Job key.
        key: String,
        /// Its summary.
        summary: Summary,
    },
    /// A job failed; the others go on.
    JobFailed {
        /// Job key.
        key: String,
        /// Why.
        error: String,
    },
    /// A job was given back without running: it needs more memory than this process may
    /// take ([`RunOptions::memory_limit`]); it stays pending with the reason.
    JobDeferred {
        /// Job key.
        key: String,
        /// Why.
        reason: String,
    },
    /// A search's trial used the budget its rung allows and waits at a checkpoint for the
    /// rung's decision.
    JobPaused {
        /// Job key.
        key: String,
        /// Episodes it finished.
        episodes: u64,
    },
    /// A job continues from its checkpoint.
    JobResumed {
        /// Job key.
        key: String,
        /// Episodes it had finished.
        episodes: u64,
    },
    /// A job's checkpoint could not be used; the job starts from episode 0.
    CheckpointRefused {
        /// Job key.
        key: String,
        /// Why.
        reason: String,
    },
}

/// How a run ended.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunStats {
    /// Jobs finished by this run.
    pub finished: u64,
    /// Jobs that failed in this run.
    pub failed: u64,
    /// Jobs interrupted and given back (Ctrl-C).
    pub released: u64,
    /// Search trials paused at their rung's budget.
    pub paused: u64,
    /// Jobs left pending because they need more memory than this process may take.
    pub deferred: u64,
    /// Wall time spent in store calls (claims, writes, heartbeats): the farm's overhead.
    pub store_seconds: f64,
}

impl std::ops::AddAssign for RunStats {
    /// The stats of two runs one after the other (a search runs the pool rung by rung).
    fn add_assign(&mut self, other: RunStats) {
        self.finished += other.finished;
        self.failed += other.failed;
        self.released += other.released;
        self.paused += other.paused;
        self.deferred += other.deferred;
        self.store_seconds += other.store_seconds;
    }
}

/// Runs `f`, adding its wall time to `total`.
fn timed<T>(total: &mut f64, f: impl FnOnce() -> T) -> T {
    let start = Instant::now();
    let value = f();
    *total += start.elapsed().as_secs_f64();
    value
}

/// Runs the pending jobs of `sweep` until none is left or `stop` is set; `report` sees
/// every [`RunEvent`].
pub fn run(
    store: &Store,
    sweep: &str,
    options: &RunOptions,
    stop: Arc<AtomicBool>,
    report: &mut dyn FnMut(RunEvent),
) -> Result<RunStats, StoreError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs.max(1))
        .thread_name(|i| format!("farm-worker-{i}"))
        .build()
        .expect("a thread pool can be built");
    let (sender, receiver): (Sender<WorkerEvent>, Receiver<WorkerEvent>) =
        crossbeam_channel::unbounded();
    let mut running: BTreeSet<String> = BTreeSet::new();
    let mut stats = RunStats::default();
    let mut batch: Vec<(String, TrainEvent)> = Vec::with_capacity(options.batch_size);
    let mut last_flush = Instant::now();
    let mut last_heartbeat = Instant::now();
    let mut exhausted = false;

    loop {
        // Keep every worker busy while there is work and no stop.
        while !exhausted && !stop.load(Ordering::SeqCst) && running.len() < options.jobs.max(1) {
            match timed(&mut stats.store_seconds, || {
                store.claim(
                    sweep,
                    options.shard,
                    options.stale_after,
                    options.retry_failed,
                )
            })? {
                Some(claim) => {
                    if let Some(reason) = too_large(&claim, options.memory_limit) {
                        // Not a failure of the job: it did not fit here. It stays pending,
                        // with the reason, for a machine where it fits.
                        timed(&mut stats.store_seconds, || {
                            store.defer(&claim.key, &reason)
                        })?;
                        stats.deferred += 1;
                        tracing::info!(job = %claim.key, "left pending: {reason}");
                        report(RunEvent::JobDeferred {
                            key: claim.key,
                            reason,
                        });
                        continue;
                    }
                    tracing::info!(job = %claim.key, attempt = claim.attempts, "claimed {}", label(&claim));
                    report(RunEvent::JobStarted {
                        key: claim.key.clone(),
                        label: label(&claim),
                        budget: claim.config.budget,
                    });
                    running.insert(claim.key.clone());
                    let (sender, stop) = (sender.clone(), stop.clone());
                    let checkpoints = options.checkpoints.clone();
                    pool.spawn(move || run_job(claim, sender, stop, checkpoints));
                }
                None => exhausted = true,
            }
        }
        if running.is_empty() {
            break;
        }
        match receiver.recv_timeout(Duration::from_millis(200)) {
            Ok(WorkerEvent::Resumed { key, episodes }) => {
                tracing::info!(job = %key, episodes, "resumed from its checkpoint");
                report(RunEvent::JobResumed { key, episodes });
            }
            Ok(WorkerEvent::CheckpointRefused { key, reason }) => {
                tracing::info!(job = %key, "checkpoint refused, starting from episode 0: {reason}");
                report(RunEvent::CheckpointRefused { key, reason });
            }
            Ok(WorkerEvent::Train { key, event }) => {
                match &event {
                    TrainEvent::EpisodeFinished(episode) => report(RunEvent::JobProgress {
                        key: key.clone(),
                        episode: episode.clone(),
                    }),
                    TrainEvent::Trajectory(_) => {}
                    _ if options.forward_records => report(RunEvent::JobRecorded {
                        key: key.clone(),
                        event: event.clone(),
                    }),
                    _ => {}
                }
                batch.push((key, event));
                if batch.len() >= options.batch_size {
                    timed(&mut stats.store_seconds, || store.record(&batch))?;
                    batch.clear();
                    last_flush = Instant::now();
                }
            }
            Ok(done) => {
                // A job's rows are all written before its status changes.
                timed(&mut stats.store_seconds, || store.record(&batch))?;
                batch.clear();
                match done {
                    WorkerEvent::Finished {
                        key,
                        summary,
                        policy,
                    } => {
                        timed(&mut stats.store_seconds, || {
                            store.finish(&key, &summary, &policy)
                        })?;
                        remove_checkpoint(options, &key);
                        running.remove(&key);
                        stats.finished += 1;
                        tracing::info!(job = %key, episodes = summary.episodes, env_steps = summary.env_steps,
                            last100_mean = summary.last100_mean, "finished");
                        report(RunEvent::JobFinished { key, summary });
                    }
                    WorkerEvent::Failed { key, error } => {
                        timed(&mut stats.store_seconds, || store.fail(&key, &error))?;
                        remove_checkpoint(options, &key);
                        running.remove(&key);
                        stats.failed += 1;
                        tracing::info!(job = %key, "failed: {error}");
                        report(RunEvent::JobFailed { key, error });
                    }
                    WorkerEvent::Stopped { key } => {
                        timed(&mut stats.store_seconds, || store.release(&key))?;
                        running.remove(&key);
                        stats.released += 1;
                        tracing::info!(job = %key, "stopped; released to be redone");
                    }
                    WorkerEvent::Paused {
                        key,
                        episodes,
                        env_steps,
                    } => {
                        timed(&mut stats.store_seconds, || {
                            store.pause(&key, episodes, env_steps)
                        })?;
                        running.remove(&key);
                        stats.paused += 1;
                        tracing::info!(job = %key, episodes, env_steps, "paused at its rung's budget");
                        report(RunEvent::JobPaused { key, episodes });
                    }
                    WorkerEvent::Train { .. }
                    | WorkerEvent::Resumed { .. }
                    | WorkerEvent::CheckpointRefused { .. } => unreachable!("handled above"),
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => unreachable!("the dispatcher holds a sender"),
        }
        if !batch.is_empty() && last_flush.elapsed() >= Duration::from_secs(1) {
            timed(&mut stats.store_seconds, || store.record(&batch))?;
            batch.clear();
            last_flush = Instant::now();
        }
        if last_heartbeat.elapsed() >= options.heartbeat_every {
            let keys: Vec<String> = running.iter().cloned().collect();
            timed(&mut stats.store_seconds, || store.heartbeat(&keys))?;
            last_heartbeat = Instant::now();
        }
    }
    Ok(stats)
}

fn label(claim: &Claim) -> String {
    let c = &claim.config;
    let env = match &c.env {
        crate::env::EnvConfig::Auv(auv) => format!("auv/{}", auv.difficulty.as_str()),
        crate::env::EnvConfig::Pendulum(_) => "pendulum".into(),
    };
    format!("{} {env} seed {}", c.algorithm.as_str(), c.seed)
}

/// A done or failed job needs its checkpoint no more.
fn remove_checkpoint(options: &RunOptions, key: &str) {
    if let Some(c) = &options.checkpoints
        && let Err(e) = checkpoint::remove(&c.dir, key)
    {
        tracing::warn!(job = %key, "could not remove its checkpoint: {e}");
    }
}

/// A job's checkpoints: due every `every`, and at once when a stop is requested (the run
/// then stops right after writing it).
struct JobCheckpoints<'a> {
    options: &'a CheckpointOptions,
    key: &'a str,
    stop: &'a AtomicBool,
    /// Every event the run has sent, the replayed ones included.
    history: &'a RefCell<Vec<TrainEvent>>,
    last: Instant,
    started: Instant,
    wall_before: f64,
    /// A search trial's rung budget: past it, the run pauses at its next checkpoint.
    stop_after: Option<(BudgetUnit, u64)>,
    /// (episodes finished, env steps at the last one's end), kept by the sink.
    progress: &'a Cell<(u64, u64)>,
    /// Set when the run stops because it used its rung's budget.
    paused: &'a Cell<bool>,
}

impl JobCheckpoints<'_> {
    fn budget_used(&self) -> bool {
        let (episodes, env_steps) = self.progress.get();
        match self.stop_after {
            Some((BudgetUnit::Episodes, budget)) => episodes >= budget,
            Some((BudgetUnit::EnvSteps, budget)) => env_steps >= budget,
            None => false,
        }
    }
}

impl Checkpoints for JobCheckpoints<'_> {
    fn due(&mut self) -> bool {
        self.stop.load(Ordering::SeqCst)
            || self.last.elapsed() >= self.options.every
            || self.budget_used()
    }

    fn save(&mut self, state: LearnerState) -> ControlFlow<()> {
        let checkpoint = Checkpoint {
            state,
            events: self.history.borrow().clone(),
            wall_seconds: self.wall_before + self.started.elapsed().as_secs_f64(),
        };
        let writing = Instant::now();
        match checkpoint::write(&self.options.dir, self.key, &checkpoint) {
            Ok(path) => tracing::info!(
                job = %self.key,
                bytes = std::fs::metadata(&path).map_or(0, |m| m.len()),
                seconds = writing.elapsed().as_secs_f64(),
                episodes = checkpoint.state.episodes(),
                env_steps = checkpoint.state.env_steps(),
                "checkpoint written"
            ),
            // The run goes on: a checkpoint is an optimisation, never a reason to fail.
            Err(e) => tracing::warn!(job = %self.key, "could not write a checkpoint: {e}"),
        }
        self.last = Instant::now();
        if self.budget_used() {
            self.paused.set(true);
            ControlFlow::Break(())
        } else if self.stop.load(Ordering::SeqCst) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

/// Why `claim`'s job cannot run within `limit` bytes, if it cannot.
fn too_large(claim: &Claim, limit: Option<u64>) -> Option<String> {
    let limit = limit?;
    let bytes = algo::memory_estimate(&claim.config);
    let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
    (bytes > limit).then(|| {
        format!(
            "needs at least {:.1} GiB of memory (rollout or replay storage, networks and their batch buffers), more than the {:.1} GiB this process may take (free memory, its address-space limit, its cgroup's memory.max): shrink ppo.rollout, sac.buffer_size or the hidden widths, or run it on a bigger machine",
            gib(bytes),
            gib(limit)
        )
    })
}

/// One job on a worker thread: train (from its checkpoint, if it has a usable one),
/// forwarding events; a panic or an error fails the job, a stop request releases it.
fn run_job(
    claim: Claim,
    sender: Sender<WorkerEvent>,
    stop: Arc<AtomicBool>,
    checkpoints: Option<CheckpointOptions>,
) {
    let started = Instant::now();
    let key = claim.key.clone();
    let refuse = |reason: String| {
        let _ = sender.send(WorkerEvent::CheckpointRefused {
            key: key.clone(),
            reason,
        });
    };
    let mut resume = checkpoints.as_ref().and_then(|c| {
        let own = checkpoint::read(&c.dir, &key);
        let found = match (own, &c.shared_dir) {
            (Ok(None), Some(shared)) => checkpoint::read(shared, &key),
            (own, _) => own,
        };
        found.unwrap_or_else(|e| {
            refuse(e.to_string());
            None
        })
    });
    if let (Some(parent), None) = (&claim.continues, &resume) {
        // A PBT segment's start is another member's state: afresh would be another run
        // under this key.
        let _ = sender.send(WorkerEvent::Failed {
            key: key.clone(),
            error: format!(
                "this PBT segment starts from member segment {parent}'s checkpoint, copied to its own when its generation was decided, and no usable checkpoint of it is here (checkpoints on, in the directory beside this store?); it never starts afresh"
            ),
        });
        return;
    }
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| {
        loop {
            let resuming = resume.is_some();
            let attempt = train_job(
                &claim,
                &sender,
                &stop,
                checkpoints.as_ref(),
                resume.take(),
                started,
            );
            match attempt {
                // A checkpoint that decodes but does not fit the learner: nothing of it
                // was sent yet, so the job starts afresh.
                (Err(algo::TrainError::Resume(reason)), ..)
                    if resuming && claim.continues.is_none() =>
                {
                    refuse(reason)
                }
                done => return done,
            }
        }
    }));
    let event = match result {
        Ok((Ok(outcome), episodes, _, true)) if outcome.stopped => WorkerEvent::Paused {
            key,
            episodes: episodes.len() as u64,
            env_steps: episodes.last().map_or(0, |e| e.env_steps),
        },
        Ok((Ok(outcome), ..)) if outcome.stopped => WorkerEvent::Stopped { key },
        Ok((Ok(outcome), episodes, wall_before, _)) => WorkerEvent::Finished {
            summary: Summary::of(
                &episodes,
                outcome.env_steps,
                outcome.eval_steps,
                wall_before + started.elapsed().as_secs_f64(),
            ),
            policy: outcome.policy.to_blob(),
            key,
        },
        Ok((Err(error), ..)) => WorkerEvent::Failed {
            key,
            error: error.to_string(),
        },
        Err(panic) => {
            let message = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            WorkerEvent::Failed {
                key,
                error: format!("panicked: {message}"),
            }
        }
    };
    let _ = sender.send(event);
}

/// One training attempt of `claim`'s job, from `resume` if given: its result, every
/// episode of the run (the checkpoint's included), the wall time before this attempt, and
/// whether it paused at its rung's budget.
/// The checkpoint's events are sent again just before the resumed run's first event (or
/// at its end), so a state the learner refuses has sent nothing.
fn train_job(
    claim: &Claim,
    sender: &Sender<WorkerEvent>,
    stop: &AtomicBool,
    checkpoints: Option<&CheckpointOptions>,
    resume: Option<Checkpoint>,
    started: Instant,
) -> (
    Result<algo::TrainOutcome, algo::TrainError>,
    Vec<EpisodeRecord>,
    f64,
    bool,
) {
    let key = &claim.key;
    let mut episodes: Vec<EpisodeRecord> = Vec::new();
    let history = RefCell::new(Vec::new());
    let progress = Cell::new((0, 0));
    let paused = Cell::new(false);
    let (state, mut pending, wall_before) = match resume {
        Some(c) => {
            let resumed_at = c.state.episodes();
            if let Some(TrainEvent::EpisodeFinished(e)) = c
                .events
                .iter()
                .rev()
                .find(|e| matches!(e, TrainEvent::EpisodeFinished(_)))
            {
                progress.set((e.index + 1, e.env_steps));
            }
            *history.borrow_mut() = c.events.clone();
            (Some(c.state), Some((c.events, resumed_at)), c.wall_seconds)
        }
        None => (None, None, 0.0),
    };
    // The claim discarded the job's rows: the ones before the checkpoint are written again.
    let mut replay = |episodes: &mut Vec<EpisodeRecord>| {
        if let Some((events, resumed_at)) = pending.take() {
            for event in events {
                if let TrainEvent::EpisodeFinished(e) = &event {
                    episodes.push(e.clone());
                }
                let _ = sender.send(WorkerEvent::Train {
                    key: key.clone(),
                    event,
                });
            }
            let _ = sender.send(WorkerEvent::Resumed {
                key: key.clone(),
                episodes: resumed_at,
            });
        }
    };
    let result = {
        let mut sink = |event: TrainEvent| {
            replay(&mut episodes);
            if let TrainEvent::EpisodeFinished(e) = &event {
                progress.set((e.index + 1, e.env_steps));
                episodes.push(e.clone());
            }
            if checkpoints.is_some() {
                history.borrow_mut().push(event.clone());
            }
            // A closed channel means the dispatcher is gone: stop. A stop request stops
            // at once without checkpoints; with them, at the next checkpoint.
            let gone = sender
                .send(WorkerEvent::Train {
                    key: key.clone(),
                    event,
                })
                .is_err();
            if gone || (checkpoints.is_none() && stop.load(Ordering::SeqCst)) {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        };
        match checkpoints {
            Some(options) => algo::train_resumable(
                &claim.config,
                state,
                &mut sink,
                &mut JobCheckpoints {
                    options,
                    key,
                    stop,
                    history: &history,
                    last: Instant::now(),
                    started,
                    wall_before,
                    stop_after: claim.stop_after,
                    progress: &progress,
                    paused: &paused,
                },
            ),
            None => algo::train_resumable(&claim.config, None, &mut sink, &mut algo::NoCheckpoints),
        }
    };
    if result.is_ok() {
        replay(&mut episodes);
    }
    (result, episodes, wall_before, paused.get())
}
