//! `farm eval`: a finished job's stored final policy, evaluated again.

use super::UsageError;
use super::common::choice;
use super::common::{chosen_sweeps, open_existing};
use crate::algo::eval::{Reevaluation, evaluate_again, mean_std};
use crate::algo::{Policy, RunConfig};
use crate::env::auv::world::Difficulty;
use crate::env::{EnvConfig, Outcome};
use crate::farm::store::{HeldOutWrite, Store};
use anyhow::{Context, Result, bail};
use clap::Args;
use rayon::prelude::*;
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The store holding the job.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
    /// The job's key, or a unique prefix of it (as `farm plan` prints it).
    #[arg(long, value_name = "KEY", required_unless_present = "sweep")]
    job: Option<String>,
    /// Every done job of this sweep instead of one (with --held-out): one JSON line each.
    #[arg(
        long,
        value_name = "NAME",
        conflicts_with = "job",
        requires = "held_out"
    )]
    sweep: Option<String>,
    /// Deterministic episodes to run.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Evaluate on another difficulty than the job trained on (AUV).
    #[arg(long, value_parser = choice(&Difficulty::ALL, Difficulty::as_str), conflicts_with = "store")]
    difficulty: Option<Difficulty>,
    /// Draw the obstacle layouts from this seed instead of the job's (AUV): layouts the
    /// policy never trained on, for a seed no training run of the sweep used.
    #[arg(long, value_name = "SEED", conflicts_with = "held_out")]
    layout_seed: Option<u64>,
    /// Draw each job's layouts from its run seed + OFFSET (AUV): layouts it never trained
    /// on, the same ones `farm compare --held-out OFFSET` uses.
    #[arg(long, value_name = "OFFSET")]
    held_out: Option<u64>,
    /// Write the held-out evaluation into the store (table `held_out_episodes`), where
    /// `farm verdicts` reads it (window `held-out:OFFSET`) and `farm verify` checks it.
    /// Jobs that already have it are skipped, so an interrupted run resumes.
    #[arg(long, requires = "held_out")]
    store: bool,
}

/// A job's stored config. One an older farm stored may no longer parse as a whole (a
/// learner section changed shape); evaluating and drawing need only its algorithm, env
/// and seed — the policy blob carries the rest — so those are read on their own, with a
/// note, and the learner sections take today's defaults.
fn stored_config(key: &str, text: &str) -> Result<RunConfig> {
    let whole = match serde_json::from_str::<RunConfig>(text) {
        Ok(config) => return Ok(config),
        Err(e) => e,
    };
    let acting: crate::algo::ActingConfig = serde_json::from_str(text).map_err(|e| {
        anyhow::anyhow!(
            "job {key}: its stored config comes from an older farm and does not parse ({whole}; its env: {e}); rerun the sweep with this farm (`farm run MANIFEST --db … --recompute-stale`)"
        )
    })?;
    super::note!(
        "farm: job {key}'s config comes from an older farm ({whole}); using its algorithm, env and seed, which is all acting needs"
    );
    let mut config = RunConfig::defaults(acting.algorithm, acting.env.kind());
    config.env = acting.env;
    config.seed = acting.seed;
    Ok(config)
}

/// The config and final policy of the job `key` (or unique key prefix) in `db`.
pub(crate) fn stored_job(db: &Path, key: &str) -> Result<(String, RunConfig, Policy)> {
    let store = open_existing(db)?;
    stored_job_in(&store, db, key)
}

/// [`stored_job`] in an open store (`db` its path, for messages).
pub(crate) fn stored_job_in(
    store: &Store,
    db: &Path,
    key: &str,
) -> Result<(String, RunConfig, Policy)> {
    let mut found = store.jobs_by_key_prefix(key)?;
    let (key, config) = match found.len() {
        1 => found.remove(0),
        0 => bail!(UsageError(format!(
            "no job with key {key} in {}: `farm status --db {}` lists the sweeps, `farm plan MANIFEST --db {}` their keys",
            db.display(),
            db.display(),
            db.display()
        ))),
        n => bail!(UsageError(format!(
            "{n} jobs in {} have keys starting with {key}: give more of the key",
            db.display()
        ))),
    };
    let config = stored_config(&key, &config)?;
    let Some(blob) = store.policy(&key)? else {
        bail!(UsageError(format!(
            "job {key} has no stored policy: it is not done, or it finished before farm kept policies (store schema 3); run it again with `farm run`"
        )));
    };
    let policy = Policy::from_blob(&blob).with_context(|| format!("job {key}"))?;
    let env = config
        .env
        .build(config.seed)
        .with_context(|| format!("job {key}: its env config"))?;
    let spec = env.spec();
    policy
        .check_fits(spec.observation_dim(), spec.action_dim())
        .map_err(|e| anyhow::anyhow!("job {key}: its stored policy does not fit its env: {e}"))?;
    Ok((key, config, policy))
}

/// A job's final policy on layouts from its seed + `offset`, which it never trained on:
/// the held-out evaluation `farm eval --held-out`, `--store` and `farm compare
/// --held-out` share.
pub(crate) fn held_out_evaluation(
    config: &RunConfig,
    policy: &Policy,
    offset: u64,
    episodes: usize,
) -> Result<Reevaluation, crate::config::ConfigError> {
    evaluate_again(
        &config.env,
        config.seed,
        offset + config.seed,
        policy.as_ref(),
        episodes,
    )
}

/// The refusal for a held-out evaluation of a job without layouts.
fn check_layouts(key: &str, config: &RunConfig, flag: &str) -> Result<()> {
    if !matches!(config.env, EnvConfig::Auv(_)) {
        bail!(UsageError(format!(
            "job {key} trained on {}: {flag} is for AUV jobs, which have layouts",
            config.env.kind().as_str()
        )));
    }
    Ok(())
}

/// The JSON summary of one evaluation.
fn summary(
    key: &str,
    config: &RunConfig,
    layout_seed: u64,
    again: &Reevaluation,
) -> serde_json::Value {
    let (mean, std) = mean_std(&again.returns);
    json!({
        "job": key,
        "algorithm": config.algorithm,
        "env": config.env.kind().as_str(),
        "difficulty": match &config.env {
            EnvConfig::Auv(auv) => json!(auv.difficulty.as_str()),
            EnvConfig::Pendulum(_) => json!(null),
        },
        "seed": config.seed,
        "layout_seed": layout_seed,
        "episodes": again.returns.len(),
        "mean_return": mean,
        "std_return": std,
        "success_rate": again.share(Outcome::Goal),
        "collision_rate": again.share(Outcome::Collision),
        "timeout_rate": again.share(Outcome::Timeout),
        "eval_steps": again.eval_steps,
    })
}

pub fn run(args: &EvalArgs) -> Result<()> {
    if args.episodes == 0 {
        bail!(UsageError("--episodes must be at least 1".into()));
    }
    if args.held_out == Some(0) {
        bail!(UsageError(
            "--held-out 0 gives the layouts the job trained on; give an offset of at least 1"
                .into()
        ));
    }
    if let Some(sweep) = &args.sweep {
        return run_sweep(args, sweep);
    }
    let job = args.job.as_deref().expect("clap requires --job or --sweep");
    let store = if args.store {
        open_for_writing(&args.db)?
    } else {
        open_existing(&args.db)?
    };
    let (key, mut config, policy) = stored_job_in(&store, &args.db, job)?;
    if let Some(difficulty) = args.difficulty {
        let EnvConfig::Auv(auv) = &mut config.env else {
            bail!(UsageError(format!(
                "job {key} trained on {}: --difficulty is for AUV jobs",
                config.env.kind().as_str()
            )));
        };
        auv.difficulty = difficulty;
    }
    if args.layout_seed.is_some() {
        check_layouts(&key, &config, "--layout-seed")?;
    }
    if args.held_out.is_some() {
        check_layouts(&key, &config, "--held-out")?;
    }
    let layout_seed = match args.held_out {
        Some(offset) => config.seed + offset,
        None => args.layout_seed.unwrap_or(config.seed),
    };
    let again = evaluate_again(
        &config.env,
        config.seed,
        layout_seed,
        policy.as_ref(),
        args.episodes,
    )?;
    let mut summary = summary(&key, &config, layout_seed, &again);
    if args.store {
        let write = store.store_held_out(&key, layout_seed, &again.returns, &again.outcomes)?;
        summary["stored"] = json!(stored_word(write));
    }
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

fn stored_word(write: HeldOutWrite) -> &'static str {
    match write {
        HeldOutWrite::Stored => "stored",
        HeldOutWrite::AlreadyStored => "already stored",
    }
}

/// A store opened to write held-out rows into (it must exist: evaluating needs its jobs).
fn open_for_writing(db: &Path) -> Result<Store> {
    open_existing(db)?;
    Ok(Store::open(db)?)
}

/// `farm eval --sweep S --held-out OFFSET [--store]`: every done job of the sweep, a
/// batch of jobs at a time on all cores, each batch stored before the next starts.
fn run_sweep(args: &EvalArgs, sweep: &str) -> Result<()> {
    let offset = args
        .held_out
        .expect("clap requires --held-out with --sweep");
    let store = if args.store {
        open_for_writing(&args.db)?
    } else {
        open_existing(&args.db)?
    };
    chosen_sweeps(&store, &args.db, &Some(sweep.to_string()))?;
    let jobs = store.jobs(sweep)?;
    let highest = jobs.iter().map(|j| j.seed).max().unwrap_or(0);
    if offset as i64 <= highest {
        bail!(UsageError(format!(
            "--held-out {offset}: sweep {sweep} trains on seeds up to {highest}, so layout seeds from {offset} on may be ones one of its runs trained on; give a number above {highest}"
        )));
    }
    let done: Vec<_> = jobs.iter().filter(|j| j.status == "done").collect();
    if done.is_empty() {
        bail!(UsageError(format!(
            "sweep {sweep} has no done job to evaluate: `farm status --db {}`",
            args.db.display()
        )));
    }
    let mut out = std::io::stdout().lock();
    let (mut stored, mut skipped) = (0usize, 0usize);
    for batch in done.chunks(rayon::current_num_threads().max(1)) {
        let mut todo = Vec::new();
        for job in batch {
            let layout_seed = job.seed as u64 + offset;
            let held = store.held_out_evaluation(&job.key, layout_seed)?;
            if args.store && held.len() == args.episodes {
                skipped += 1;
                continue;
            }
            if args.store && !held.is_empty() {
                bail!(UsageError(format!(
                    "job {} already has a held-out evaluation of {} episodes on layout seed {layout_seed}; a job keeps one per layout seed, so give --episodes {} (or another --held-out offset)",
                    job.key,
                    held.len(),
                    held.len()
                )));
            }
            let (key, config, policy) = stored_job_in(&store, &args.db, &job.key)?;
            check_layouts(&key, &config, "--held-out")?;
            todo.push((key, config, policy));
        }
        let evaluated = todo
            .par_iter()
            .map(|(_, config, policy)| held_out_evaluation(config, policy, offset, args.episodes))
            .collect::<Result<Vec<_>, _>>()?;
        for ((key, config, _), again) in todo.iter().zip(evaluated) {
            let layout_seed = config.seed + offset;
            let mut summary = summary(key, config, layout_seed, &again);
            if args.store {
                let write =
                    store.store_held_out(key, layout_seed, &again.returns, &again.outcomes)?;
                summary["stored"] = json!(stored_word(write));
                stored += 1;
            }
            writeln!(out, "{}", serde_json::to_string(&summary)?)?;
        }
    }
    if args.store {
        super::note!(
            "farm: sweep {sweep}: {stored} held-out evaluations stored in {}, {skipped} already there",
            args.db.display()
        );
    }
    Ok(())
}
