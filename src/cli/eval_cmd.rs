//! `farm eval`: a finished job's stored final policy, evaluated again.

use super::UsageError;
use super::report_cmd::open_existing;
use crate::algo::eval::{Evaluator, mean_std};
use crate::algo::{Policy, RunConfig};
use crate::env::auv::world::Difficulty;
use crate::env::{EnvConfig, Outcome};
use crate::rng::{self, Purpose};
use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The store holding the job.
    #[arg(long, default_value = "results/farm.sqlite")]
    db: PathBuf,
    /// The job's key, or a unique prefix of it (as `farm plan` prints it).
    #[arg(long, value_name = "KEY")]
    job: String,
    /// Deterministic episodes to run.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Evaluate on another difficulty than the job trained on (AUV).
    #[arg(long, value_enum)]
    difficulty: Option<Difficulty>,
}

/// The config and final policy of the job `key` (or unique key prefix) in `db`.
pub(crate) fn stored_job(db: &Path, key: &str) -> Result<(String, RunConfig, Policy)> {
    let store = open_existing(db)?;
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
    let config: RunConfig = serde_json::from_str(&config)
        .with_context(|| format!("job {key}: its stored config does not parse"))?;
    let Some(blob) = store.policy(&key)? else {
        bail!(UsageError(format!(
            "job {key} has no stored policy: it is not done, or it finished before farm kept policies (store schema 3); run it again with `farm run`"
        )));
    };
    let policy = Policy::from_blob(&blob).with_context(|| format!("job {key}"))?;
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
    // Layouts from the run's seed (for `easy`, the site it trained on); starts from an
    // evaluation substream no training run or APPO evaluation uses.
    let mut evaluator = Evaluator::new(
        &config.env,
        config.seed,
        args.episodes,
        rng::substream(config.seed, Purpose::Evaluation, 2),
    )?;
    let (returns, eval_steps) = evaluator.run(policy.as_ref());
    let (mean, std) = mean_std(returns);
    let share = |outcome: Outcome| {
        evaluator
            .outcomes()
            .iter()
            .filter(|&&o| o == outcome)
            .count() as f64
            / args.episodes as f64
    };
    let summary = json!({
        "job": key,
        "algorithm": config.algorithm,
        "env": config.env.kind().as_str(),
        "difficulty": match &config.env {
            EnvConfig::Auv(auv) => json!(auv.difficulty.as_str()),
            EnvConfig::Pendulum(_) => json!(null),
        },
        "seed": config.seed,
        "episodes": args.episodes,
        "mean_return": mean,
        "std_return": std,
        "success_rate": share(Outcome::Goal),
        "collision_rate": share(Outcome::Collision),
        "timeout_rate": share(Outcome::Timeout),
        "eval_steps": eval_steps,
    });
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}
