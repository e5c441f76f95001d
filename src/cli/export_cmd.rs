//! `farm export tensorboard`: a finished (or running) store as TensorBoard event files,
//! one run directory per job, readable by `tensorboard --logdir DIR` as they are.

use super::report_cmd::{chosen_sweeps, open_existing};
use crate::env::Outcome;
use crate::farm::store::{JobRow, Store};
use crate::tensorboard::EventWriter;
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
    #[arg(long, default_value = "results/farm.sqlite")]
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
        for job in store.jobs(&sweep)? {
            let dir = args.out.join(file_name(&sweep)).join(run_name(&job));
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

/// A job's run directory name: variant, grid values, seed and key prefix, so runs sort by
/// setting and stay apart.
pub(crate) fn run_name(job: &JobRow) -> String {
    let mut parts = vec![job.variant.clone().unwrap_or_else(|| "base".into())];
    parts.extend(
        job.axes
            .iter()
            .filter(|(k, _)| k.as_str() != "seed")
            .map(|(k, v)| format!("{k}={}", crate::report::value_text(v))),
    );
    parts.push(format!("seed{}", job.seed));
    parts.push(job.key[..12].to_string());
    file_name(&parts.join(","))
}

/// The event file of one job: its config, then its episodes, evaluations and pulls.
fn job_events(store: &Store, job: &JobRow, wall_time: f64) -> Result<Vec<u8>> {
    let mut writer = EventWriter::new(wall_time);
    let config = store
        .jobs_by_key_prefix(&job.key)?
        .into_iter()
        .next()
        .map(|(_, config)| config)
        .unwrap_or_default();
    let pretty = serde_json::from_str::<serde_json::Value>(&config)
        .and_then(|v| serde_json::to_string_pretty(&v))
        .unwrap_or(config);
    writer.text(
        "config",
        0,
        &format!("job `{}`\n\n```json\n{pretty}\n```", job.key),
        wall_time,
    );
    // Reward term names from the job's env; an older store's config may not parse, and
    // the terms are then numbered.
    let terms: Vec<String> = serde_json::from_str::<crate::algo::RunConfig>(&pretty)
        .ok()
        .and_then(|c| c.env.build(c.seed).ok())
        .map(|env| env.spec().reward_terms.clone())
        .unwrap_or_default();
    for e in store.episodes(&job.key)? {
        let step = e.env_steps as i64;
        writer.scalar("episode/return", step, e.episode_return, wall_time);
        writer.scalar("episode/length", step, e.length as f64, wall_time);
        for (outcome, tag) in [
            (Outcome::Goal, "episode/success"),
            (Outcome::Collision, "episode/collision"),
            (Outcome::Timeout, "episode/timeout"),
        ] {
            writer.scalar(
                tag,
                step,
                f64::from(u8::from(e.outcome == outcome)),
                wall_time,
            );
        }
        writer.scalar(
            "episode/targets_reached",
            step,
            e.targets_reached as f64,
            wall_time,
        );
        for (i, name) in terms.iter().enumerate() {
            writer.scalar(
                &format!("episode/reward/{name}"),
                step,
                e.reward_terms[i],
                wall_time,
            );
        }
    }
    let mut steps_at_update = HashMap::new();
    for e in store.evaluations(&job.key)? {
        let step = e.env_steps as i64;
        steps_at_update.insert(e.update, step);
        writer.scalar("eval/mean_return", step, e.mean_return, wall_time);
        writer.scalar("eval/std_return", step, e.std_return, wall_time);
    }
    for p in store.bandit_pulls(&job.key)? {
        let step = steps_at_update
            .get(&p.update)
            .copied()
            .unwrap_or(p.update as i64);
        writer.scalar("bandit/clip", step, p.clip, wall_time);
        writer.scalar("bandit/arm", step, p.arm as f64, wall_time);
        writer.scalar("bandit/reward", step, p.reward, wall_time);
    }
    Ok(writer.bytes().to_vec())
}
