//! `farm export tensorboard`: a finished (or running) store as TensorBoard event files,
//! one run directory per job, readable by `tensorboard --logdir DIR` as they are.

use super::common::{chosen_sweeps, open_existing};
use crate::farm::store::{JobRow, Store};
use crate::tensorboard::{EventWriter, HParam, tags};
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use std::collections::HashMap;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// One TensorBoard run directory per job: every episode, evaluation and bandit pull
    /// as scalars (step = training env steps), the resolved config as text.
    Tensorboard(TensorboardArgs),
}

#[derive(Debug, Args)]
pub struct TensorboardArgs {
    /// The SQLite store.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
    /// The sweep (default: every sweep in the store).
    #[arg(long)]
    sweep: Option<String>,
    /// The log directory: `DIR/<sweep>/<run>/events.out.tfevents.*`.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

pub fn run(command: &ExportCommand) -> Result<()> {
    let ExportCommand::Tensorboard(args) = command;
    let store = open_existing(&args.db)?;
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let mut runs = 0;
    for sweep in chosen_sweeps(&store, &args.db, &args.sweep)? {
        let jobs = store.jobs(&sweep)?;
        let names = run_names(&jobs);
        for job in jobs {
            let dir = args.out.join(file_name(&sweep)).join(&names[&job.key]);
            let events = job_events(&store, &job, now)?;
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            let file = dir.join(format!("events.out.tfevents.{}.farm", now as u64));
            super::output::write_output(&file, &events, Some(&args.db))?;
            runs += 1;
        }
    }
    super::note!(
        "farm: wrote {runs} TensorBoard runs under {}: `tensorboard --logdir {}`",
        args.out.display(),
        args.out.display()
    );
    Ok(())
}

/// A name safe in a path: letters, digits and `. _ - = ,` kept, anything else `_`.
fn file_name(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || ".-_=,".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Each job's run directory name: its group's label as the figures' legends write it
/// ("APPO", "PPO, ε = 0.2", "APPO, random clip"), its seed and its key prefix, so that
/// TensorBoard's runs are named and sorted as the figures name the groups.
pub(crate) fn run_names(jobs: &[JobRow]) -> HashMap<String, String> {
    let groups = crate::report::group(jobs, &crate::report::default_dimensions(jobs));
    let mut names = HashMap::new();
    for g in &groups {
        let mut label = String::new();
        // "PPO, ε = 0.2" is PPO_eps=0.2: ASCII a shell and a path take as they are.
        for c in g.label.replace('ε', "eps").replace(" = ", "=").chars() {
            let c = if c.is_ascii_alphanumeric() || ".-=".contains(c) {
                c
            } else {
                '_'
            };
            if !(c == '_' && label.ends_with('_')) {
                label.push(c);
            }
        }
        for job in &g.jobs {
            names.insert(
                job.key.clone(),
                file_name(&format!(
                    "{},seed{},{}",
                    label.trim_matches('_'),
                    job.seed,
                    &job.key[..12]
                )),
            );
        }
    }
    names
}

/// The HParams session group of a run with these hyperparameters: their values, so the
/// runs of one config (seeds apart) form one group and no two configs share one.
fn session_group(hparams: &[(String, HParam)]) -> String {
    hparams
        .iter()
        .map(|(name, value)| match value {
            HParam::Number(x) => format!("{name}={x}"),
            HParam::Text(text) => format!("{name}={text}"),
            HParam::Bool(b) => format!("{name}={b}"),
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// A run's first events: the config as text. Returns the env's reward term names (none
/// for a config an older farm stored that no longer parses).
fn begin_run(writer: &mut EventWriter, key: &str, config: &str, wall_time: f64) -> Vec<String> {
    let pretty = serde_json::from_str::<serde_json::Value>(config)
        .and_then(|v| serde_json::to_string_pretty(&v))
        .unwrap_or_else(|_| config.to_string());
    writer.text(
        "config",
        0,
        &format!("job `{key}`\n\n```json\n{pretty}\n```"),
        wall_time,
    );
    serde_json::from_str::<crate::algo::RunConfig>(config)
        .ok()
        .and_then(|c| c.env.build(c.seed).ok())
        .map(|env| env.spec().reward_terms.clone())
        .unwrap_or_default()
}

/// The event file of one job: its config and hyperparameters, then its episodes,
/// evaluations, updates and pulls, and the HParams session's end if it ended.
fn job_events(store: &Store, job: &JobRow, wall_time: f64) -> Result<Vec<u8>> {
    let mut writer = EventWriter::new(wall_time);
    let config = store
        .jobs_by_key_prefix(&job.key)?
        .into_iter()
        .next()
        .map(|(_, config)| config)
        .unwrap_or_default();
    let terms = begin_run(&mut writer, &job.key, &config, wall_time);
    let hparams = hparams(&job.algorithm, job.variant.as_deref(), &job.axes);
    writer.hparams_start(
        &hparams,
        &session_group(&hparams),
        job.started_at.unwrap_or(wall_time),
        wall_time,
    );
    for e in store.episodes(&job.key)? {
        tags::episode(&mut writer, &e, &terms, wall_time);
    }
    let mut steps_at_update = HashMap::new();
    for e in store.evaluations(&job.key)? {
        steps_at_update.insert(e.update, e.env_steps as i64);
        tags::evaluation(&mut writer, &e, wall_time);
    }
    for u in store.updates(&job.key)? {
        steps_at_update
            .entry(u.update)
            .or_insert(u.env_steps as i64);
        tags::update(&mut writer, &u, wall_time);
    }
    for p in store.bandit_pulls(&job.key)? {
        let step = steps_at_update
            .get(&p.update)
            .copied()
            .unwrap_or(p.update as i64);
        tags::pull(&mut writer, &p, step, wall_time);
    }
    match job.status.as_str() {
        "done" => writer.hparams_end(true, job.finished_at.unwrap_or(wall_time), wall_time),
        "failed" => writer.hparams_end(false, job.finished_at.unwrap_or(wall_time), wall_time),
        _ => {}
    }
    Ok(writer.bytes().to_vec())
}

/// A run's hyperparameters for the HParams plugin: its algorithm, its variant and the
/// values that set it apart in its sweep (grid axes, a search's drawn values), its seed
/// aside (runs apart only by seed are one session group).
pub(crate) fn hparams(
    algorithm: &str,
    variant: Option<&str>,
    axes: &serde_json::Map<String, serde_json::Value>,
) -> Vec<(String, HParam)> {
    let mut hparams = vec![("algorithm".to_string(), HParam::Text(algorithm.to_string()))];
    if let Some(variant) = variant {
        hparams.push(("variant".to_string(), HParam::Text(variant.to_string())));
    }
    hparams.extend(
        axes.iter()
            .filter(|(name, _)| name.as_str() != "seed")
            .map(|(name, value)| (name.clone(), HParam::of(value))),
    );
    hparams
}

/// `farm run --tensorboard DIR`: every running job's events appended to its run's event
/// file as they arrive (TensorBoard picks them up live), in the dispatcher's thread.
pub(crate) struct LiveRuns {
    dir: PathBuf,
    /// Per job key: where its run goes, its config as JSON, its hyperparameters and
    /// session group.
    jobs: HashMap<String, LiveJob>,
    open: HashMap<String, OpenRun>,
}

struct LiveJob {
    dir: PathBuf,
    config: String,
    hparams: Vec<(String, HParam)>,
    group: String,
}

struct OpenRun {
    file: std::fs::File,
    writer: EventWriter,
    terms: Vec<String>,
    /// Training env steps at the last episode or evaluation: a pull's step.
    env_steps: i64,
}

impl LiveRuns {
    /// Runs under `dir/<sweep>/` for `jobs`; refuses a `dir` inside the store's files.
    pub(crate) fn new(
        dir: &std::path::Path,
        sweep: &str,
        jobs: &[crate::farm::manifest::Job],
        names: &HashMap<String, String>,
        store: &std::path::Path,
    ) -> Result<LiveRuns> {
        super::output::check_output(dir, Some(store))?;
        let sweep_dir = dir.join(file_name(sweep));
        let jobs = jobs
            .iter()
            .map(|j| {
                let name = names
                    .get(&j.key)
                    .cloned()
                    .unwrap_or_else(|| format!("seed{},{}", j.config.seed, &j.key[..12]));
                let config = serde_json::to_string(&j.config).expect("configs serialise");
                let axes = j.axes.clone().into_iter().collect();
                let hparams = hparams(j.config.algorithm.as_str(), j.variant.as_deref(), &axes);
                let live = LiveJob {
                    group: session_group(&hparams),
                    dir: sweep_dir.join(name),
                    config,
                    hparams,
                };
                (j.key.clone(), live)
            })
            .collect();
        Ok(LiveRuns {
            dir: dir.to_path_buf(),
            jobs,
            open: HashMap::new(),
        })
    }

    /// Follows one event of the run; a file that cannot be written is reported once and
    /// the run goes on (TensorBoard is a view, the store is the record).
    pub(crate) fn observe(&mut self, event: &crate::farm::runner::RunEvent) {
        use crate::algo::TrainEvent;
        use crate::farm::runner::RunEvent;
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        let result = match event {
            RunEvent::JobStarted { key, .. } => self.start(key, wall),
            RunEvent::JobProgress { key, episode } => self.append(key, |run| {
                run.env_steps = episode.env_steps as i64;
                tags::episode(&mut run.writer, episode, &run.terms, wall);
            }),
            RunEvent::JobRecorded { key, event } => self.append(key, |run| match event {
                TrainEvent::Evaluation(e) => {
                    run.env_steps = e.env_steps as i64;
                    tags::evaluation(&mut run.writer, e, wall);
                }
                TrainEvent::BanditPull(p) => tags::pull(&mut run.writer, p, run.env_steps, wall),
                TrainEvent::Update(u) => tags::update(&mut run.writer, u, wall),
                TrainEvent::EpisodeFinished(_) | TrainEvent::Trajectory(_) => {}
            }),
            RunEvent::JobFinished { key, .. } => self.end(key, true, wall),
            RunEvent::JobFailed { key, .. } => self.end(key, false, wall),
            _ => Ok(()),
        };
        if let Err(e) = result {
            super::note!(
                "farm: TensorBoard files under {} not written, the run goes on: {e:#}",
                self.dir.display()
            );
        }
    }

    /// A fresh event file for a job that starts (again): a job that continues from its
    /// checkpoint sends its earlier events again, so an older file would repeat them.
    fn start(&mut self, key: &str, wall: f64) -> Result<()> {
        let Some(LiveJob {
            dir,
            config,
            hparams,
            group,
        }) = self.jobs.get(key)
        else {
            return Ok(());
        };
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for old in std::fs::read_dir(dir)?.flatten() {
            if old
                .file_name()
                .to_string_lossy()
                .starts_with("events.out.tfevents.")
            {
                std::fs::remove_file(old.path())?;
            }
        }
        let path = dir.join(format!("events.out.tfevents.{}.farm", wall as u64));
        let file = std::fs::OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("creating {}", path.display()))?;
        let mut writer = EventWriter::new(wall);
        let terms = begin_run(&mut writer, key, config, wall);
        writer.hparams_start(hparams, group, wall, wall);
        let mut run = OpenRun {
            file,
            writer,
            terms,
            env_steps: 0,
        };
        flush(&mut run)?;
        self.open.insert(key.to_string(), run);
        Ok(())
    }

    /// The session's end, and the run's file closed.
    fn end(&mut self, key: &str, success: bool, wall: f64) -> Result<()> {
        let result = self.append(key, |run| run.writer.hparams_end(success, wall, wall));
        self.open.remove(key);
        result
    }

    fn append(&mut self, key: &str, write: impl FnOnce(&mut OpenRun)) -> Result<()> {
        let Some(run) = self.open.get_mut(key) else {
            return Ok(());
        };
        write(run);
        flush(run)
    }
}

fn flush(run: &mut OpenRun) -> Result<()> {
    use std::io::Write;
    run.file.write_all(&run.writer.take_bytes())?;
    Ok(())
}
