//! `farm eval`: a finished job's stored final policy, evaluated again.

use super::UsageError;
use super::common::choice;
use super::common::open_existing;
use crate::algo::eval::{evaluate_again, mean_std};
use crate::algo::{Policy, RunConfig};
use crate::env::auv::world::Difficulty;
use crate::env::{EnvConfig, Outcome};
use crate::farm::store::Store;
use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The store holding the job.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
    /// The job's key, or a unique prefix of it (as `farm plan` prints it).
    #[arg(long, value_name = "KEY")]
    job: String,
    /// Deterministic episodes to run.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Evaluate on another difficulty than the job trained on (AUV).
    #[arg(long, value_parser = choice(&Difficulty::ALL, Difficulty::as_str))]
    difficulty: Option<Difficulty>,
    /// Draw the obstacle layouts from this seed instead of the job's (AUV): layouts the
    /// policy never trained on, for a seed no training run of the sweep used.
    #[arg(long, value_name = "SEED")]
    layout_seed: Option<u64>,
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

pub fn run(args: &EvalArgs) -> Result<()> {
    if args.episodes == 0 {
        bail!(UsageError("--episodes must be at least 1".into()));
    }
    let (key, mut config, policy) = stored_job(&args.db, &args.job)?;
    if let Some(difficulty) = args.difficulty {
        let EnvConfig::Auv(auv) = &mut config.env else {
            bail!(UsageError(format!(
                "job {key} trained on {}: --difficulty is for AUV jobs",
                config.env.kind().as_str()
            )));
        };
        auv.difficulty = difficulty;
    }
    if args.layout_seed.is_some() && !matches!(config.env, EnvConfig::Auv(_)) {
        bail!(UsageError(format!(
            "job {key} trained on {}: --layout-seed is for AUV jobs",
            config.env.kind().as_str()
        )));
    }
    let layout_seed = args.layout_seed.unwrap_or(config.seed);
    let again = evaluate_again(
        &config.env,
        config.seed,
        layout_seed,
        policy.as_ref(),
        args.episodes,
    )?;
    let (mean, std) = mean_std(&again.returns);
    let summary = json!({
        "job": key,
        "algorithm": config.algorithm,
        "env": config.env.kind().as_str(),
        "difficulty": match &config.env {
            EnvConfig::Auv(auv) => json!(auv.difficulty.as_str()),
            EnvConfig::Pendulum(_) => json!(null),
        },
        "seed": config.seed,
        "layout_seed": layout_seed,
        "episodes": args.episodes,
        "mean_return": mean,
        "std_return": std,
        "success_rate": again.share(Outcome::Goal),
        "collision_rate": again.share(Outcome::Collision),
        "timeout_rate": again.share(Outcome::Timeout),
        "eval_steps": again.eval_steps,
    });
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}
