//! `farm train`: one training run from flags, with live progress, a curve and a policy.

use super::UsageError;
use super::common::choice;
use crate::algo::eval::{Evaluator, mean_std};
use crate::algo::{self, Algorithm, BanditPullRecord, EpisodeRecord, RunConfig, TrainEvent};
use crate::env::EnvKind;
use crate::env::auv::world::Difficulty;
use crate::farm::store::Summary;
use crate::rng::{self, Purpose};
use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::json;
use std::io::Write;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The learner.
    #[arg(long, value_parser = choice(&Algorithm::ALL, Algorithm::as_str), default_value = "appo")]
    algo: Algorithm,
    /// The environment.
    #[arg(long, value_parser = choice(&EnvKind::ALL, EnvKind::as_str), default_value = "auv")]
    env: EnvKind,
    /// AUV layout schedule.
    #[arg(long, value_parser = choice(&Difficulty::ALL, Difficulty::as_str))]
    difficulty: Option<Difficulty>,
    /// The run seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Train for this many episodes (AUV default: 1000).
    #[arg(long, conflicts_with = "steps")]
    episodes: Option<u64>,
    /// Train for this many env steps (Pendulum default: 200k for PPO/APPO, 20k for SAC).
    #[arg(long)]
    steps: Option<u64>,
    /// A JSON run config with overrides (e.g. `{"ppo": {"learning_rate": 1e-4}}`); flags win.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Where to write curve.csv, policy.json, config.json, summary.json (and pulls.csv).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Deterministic evaluation episodes of the final policy.
    #[arg(long, default_value_t = 10)]
    eval_episodes: usize,
    /// Print the final summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(args: &TrainArgs) -> Result<()> {
    let mut overrides = match &args.config {
        Some(path) => super::common::read_json(path, "config")?,
        None => json!({}),
    };
    if !overrides.is_object() {
        bail!(UsageError("a run config must be a JSON object".into()));
    }
    overrides["algorithm"] = json!(args.algo);
    overrides["seed"] = json!(args.seed);
    if !overrides["env"].is_object() {
        overrides["env"] = json!({});
    }
    overrides["env"]["kind"] = json!(args.env);
    if let Some(difficulty) = args.difficulty {
        if args.env != EnvKind::Auv {
            bail!(UsageError("--difficulty applies to --env auv only".into()));
        }
        overrides["env"]["difficulty"] = json!(difficulty);
    }
    if args.episodes.is_some() || args.steps.is_some() {
        overrides["budget"] = json!({"episodes": args.episodes, "env_steps": args.steps});
    }
    if args.eval_episodes == 0 {
        bail!(UsageError("--eval-episodes must be at least 1".into()));
    }
    let config = RunConfig::resolve(&overrides).map_err(|e| {
        // A whole resolved config (as a store holds it) that no longer resolves comes
        // from an older farm whose config shapes differed: say so, and what to do.
        let resolved = ["algorithm", "env", "seed", "budget"]
            .iter()
            .all(|k| overrides.get(k).is_some());
        let error = anyhow::Error::new(e).context("invalid run config");
        if resolved && args.config.is_some() {
            error.context(
                "this looks like a resolved config an older farm stored (its shapes have changed since): take only the fields you mean to set into a new file, or rerun the job's sweep with this farm",
            )
        } else {
            error
        }
    })?;
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "results/train/{}-{}-seed{}",
            config.algorithm.as_str(),
            args.env.as_str(),
            config.seed
        ))
    });

    let started = Instant::now();
    let mut episodes: Vec<EpisodeRecord> = Vec::new();
    let mut pulls: Vec<BanditPullRecord> = Vec::new();
    let mut last_print = Instant::now();
    let budget = config.budget;
    let interactive = !args.json;
    let outcome = algo::train(&config, &mut |event| {
        match event {
            TrainEvent::EpisodeFinished(record) => {
                episodes.push(record);
                if interactive && last_print.elapsed().as_millis() >= 200 {
                    last_print = Instant::now();
                    let record = episodes.last().expect("just pushed");
                    let (mean, _) = mean_std(
                        &episodes
                            .iter()
                            .rev()
                            .take(20)
                            .map(|e| e.episode_return)
                            .collect::<Vec<_>>(),
                    );
                    let of = match (budget.episodes, budget.env_steps) {
                        (Some(e), _) => format!("episode {}/{e}", record.index + 1),
                        (None, Some(s)) => format!("step {}/{s}", record.env_steps),
                        _ => String::new(),
                    };
                    eprint!(
                        "\r{of}  recent return {mean:9.1}  {:6.0} steps/s   ",
                        record.env_steps as f64 / started.elapsed().as_secs_f64()
                    );
                }
            }
            TrainEvent::BanditPull(pull) => pulls.push(pull),
            _ => {}
        }
        ControlFlow::Continue(())
    })?;
    let train_seconds = started.elapsed().as_secs_f64();
    if interactive {
        eprintln!();
    }

    let mut evaluator = Evaluator::new(
        &config.env,
        config.seed,
        args.eval_episodes,
        rng::substream(config.seed, Purpose::Evaluation, 1),
    )?;
    let (returns, _) = evaluator.run(outcome.policy.as_ref());
    let (eval_mean, eval_std) = mean_std(returns);
    let last100 = Summary::of(
        &episodes,
        outcome.env_steps,
        outcome.eval_steps,
        train_seconds,
    );
    let summary = json!({
        "algorithm": config.algorithm,
        "env": args.env,
        "seed": config.seed,
        "env_steps": outcome.env_steps,
        "episodes": outcome.episodes,
        "eval_steps": outcome.eval_steps,
        "last100_mean": last100.last100_mean,
        "last100_var": last100.last100_var,
        "last100_success_rate": last100.success_rate,
        "last100_collision_rate": last100.collision_rate,
        "eval_mean": eval_mean,
        "eval_std": eval_std,
        "eval_episodes": args.eval_episodes,
        "train_seconds": train_seconds,
        "wall_seconds": started.elapsed().as_secs_f64(),
        "out": out,
    });

    std::fs::create_dir_all(&out).with_context(|| format!("failed to create {}", out.display()))?;
    let write = |name: &str, text: String| {
        let path = out.join(name);
        super::output::write_output(&path, text.as_bytes(), None)
    };
    write("config.json", serde_json::to_string_pretty(&config)?)?;
    write("policy.json", serde_json::to_string(&outcome.policy)?)?;
    write("summary.json", serde_json::to_string_pretty(&summary)?)?;
    let mut curve =
        String::from("episode,env_steps,return,length,outcome,targets_reached,term0,term1,term2\n");
    for e in &episodes {
        let [a, b, c] = e.reward_terms;
        curve.push_str(&format!(
            "{},{},{},{},{},{},{a},{b},{c}\n",
            e.index, e.env_steps, e.episode_return, e.length, e.outcome, e.targets_reached
        ));
    }
    write("curve.csv", curve)?;
    if !pulls.is_empty() {
        let mut text = String::from("update,arm,clip,reward,values,counts\n");
        for p in &pulls {
            let values: Vec<String> = p
                .values
                .iter()
                .map(|v| v.map_or(String::new(), |v| v.to_string()))
                .collect();
            let counts: Vec<String> = p.counts.iter().map(|c| c.to_string()).collect();
            text.push_str(&format!(
                "{},{},{},{},{},{}\n",
                p.update,
                p.arm,
                p.clip,
                p.reward,
                values.join(";"),
                counts.join(";")
            ));
        }
        write("pulls.csv", text)?;
    }

    let mut stdout = std::io::stdout().lock();
    if args.json {
        writeln!(stdout, "{summary}")?;
    } else {
        // The summary's window is the last 100 episodes, or all of them if fewer.
        let window = format!("last-{}", outcome.episodes.min(100));
        let outcomes = match args.env {
            EnvKind::Auv => format!(
                "\n  {window} outcomes: {:.0} % success, {:.0} % collisions, {:.0} % timeouts",
                100.0 * last100.success_rate,
                100.0 * last100.collision_rate,
                100.0 * (1.0 - last100.success_rate - last100.collision_rate)
            ),
            EnvKind::Pendulum => String::new(),
        };
        writeln!(
            stdout,
            "{} on {} (seed {}): {} episodes, {} env steps in {:.1} s\n  {window} return: mean {:.2}, variance {:.2}{outcomes}\n  evaluation ({} episodes, deterministic): {:.2} ± {:.2}\n  wrote {}",
            config.algorithm.as_str(),
            args.env.as_str(),
            config.seed,
            outcome.episodes,
            outcome.env_steps,
            train_seconds,
            last100.last100_mean,
            last100.last100_var,
            args.eval_episodes,
            eval_mean,
            eval_std,
            out.display()
        )?;
    }
    Ok(())
}
