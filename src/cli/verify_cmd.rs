//! `farm verify`: re-runs the first episodes of finished jobs and compares them bit for
//! bit with what the store holds, so anyone can check on their own machine that a store
//! was produced by this code.

use super::UsageError;
use super::common::{chosen_sweeps, open_existing};
use crate::algo::{self, BanditPullRecord, EpisodeRecord, RunConfig, TrainEvent};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::collections::BTreeMap;
use std::ops::ControlFlow;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct VerifyArgs {
    /// The store to check.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
    /// Only this sweep (default: every sweep in the store).
    #[arg(long)]
    sweep: Option<String>,
    /// Check N finished jobs per sweep, spread over its manifest order (default: the
    /// first finished job of each group, i.e. of each variant and grid point but the seed).
    #[arg(long, value_name = "N")]
    sample: Option<usize>,
    /// Episodes to re-run and compare per job.
    #[arg(long, value_name = "K", default_value_t = 20)]
    episodes: u64,
}

pub fn run(args: &VerifyArgs) -> Result<()> {
    if args.episodes == 0 || args.sample == Some(0) {
        bail!(UsageError(
            "--episodes and --sample must be at least 1".into()
        ));
    }
    let store = open_existing(&args.db)?;
    let mut checked = 0usize;
    let mut older = 0usize;
    for sweep in chosen_sweeps(&store, &args.db, &args.sweep)? {
        let jobs: Vec<_> = store
            .jobs(&sweep)?
            .into_iter()
            .filter(|j| j.status == "done")
            .collect();
        let chosen: Vec<_> = match args.sample {
            Some(n) => {
                let step = jobs.len().div_ceil(n).max(1);
                jobs.iter().step_by(step).collect()
            }
            None => {
                let mut groups = BTreeMap::new();
                for job in &jobs {
                    let mut axes = job.axes.clone();
                    axes.remove("seed");
                    groups
                        .entry((
                            job.variant.clone(),
                            serde_json::Value::Object(axes).to_string(),
                        ))
                        .or_insert(job);
                }
                groups.into_values().collect()
            }
        };
        for job in chosen {
            let revision = store.job_numerics(&job.key)?.unwrap_or(1);
            if revision != crate::NUMERICS_REVISION {
                println!(
                    "{sweep} {}: made by numerics revision {revision}; this farm computes revision {} and cannot reproduce it",
                    &job.key[..12],
                    crate::NUMERICS_REVISION
                );
                older += 1;
                continue;
            }
            let config: RunConfig = store
                .jobs_by_key_prefix(&job.key)?
                .into_iter()
                .next()
                .map(|(_, config)| serde_json::from_str(&config))
                .transpose()
                .with_context(|| format!("job {}: its stored config does not parse", job.key))?
                .with_context(|| format!("job {} vanished from the store", job.key))?;
            let stored_episodes = store.episodes(&job.key)?;
            let stored_pulls = store.bandit_pulls(&job.key)?;
            let k = args.episodes.min(stored_episodes.len() as u64);
            let (episodes, pulls) =
                rerun(&config, k).with_context(|| format!("re-running job {}", job.key))?;
            let pulls_compared = pulls.len().min(stored_pulls.len());
            if let Some(difference) = first_difference(
                &episodes,
                &stored_episodes[..k as usize],
                &pulls[..pulls_compared],
                &stored_pulls[..pulls_compared],
            ) {
                bail!(
                    "{sweep} job {}: {difference} — the store was not produced by this code with these numerics (revision {}), or it was changed",
                    job.key,
                    crate::NUMERICS_REVISION
                );
            }
            println!(
                "{sweep} {}: {k} episodes and {pulls_compared} bandit pulls identical",
                &job.key[..12]
            );
            checked += 1;
        }
    }
    if checked == 0 {
        bail!(
            "nothing verified in {}: {older} of the chosen jobs were made by an older numerics revision (rerun them with `farm run MANIFEST --db {} --recompute-stale`)",
            args.db.display(),
            args.db.display()
        );
    }
    println!(
        "verified {checked} jobs of {}{}",
        args.db.display(),
        if older > 0 {
            format!("; {older} made by an older numerics revision were not checked")
        } else {
            String::new()
        }
    );
    Ok(())
}

/// The first `k` episodes of a fresh run of `config`, and the bandit pulls made by then.
fn rerun(config: &RunConfig, k: u64) -> Result<(Vec<EpisodeRecord>, Vec<BanditPullRecord>)> {
    let mut episodes = Vec::new();
    let mut pulls = Vec::new();
    algo::train(config, &mut |event| {
        match event {
            TrainEvent::EpisodeFinished(record) => episodes.push(record),
            TrainEvent::BanditPull(pull) => pulls.push(pull),
            _ => {}
        }
        if episodes.len() as u64 >= k {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })?;
    episodes.truncate(k as usize);
    Ok((episodes, pulls))
}

fn first_difference(
    episodes: &[EpisodeRecord],
    stored_episodes: &[EpisodeRecord],
    pulls: &[BanditPullRecord],
    stored_pulls: &[BanditPullRecord],
) -> Option<String> {
    if episodes.len() != stored_episodes.len() {
        return Some(format!(
            "the re-run finished {} episodes, the store holds {}",
            episodes.len(),
            stored_episodes.len()
        ));
    }
    for (new, old) in episodes.iter().zip(stored_episodes) {
        if new != old {
            return Some(format!(
                "episode {} differs: re-run {new:?}, stored {old:?}",
                old.index
            ));
        }
    }
    for (new, old) in pulls.iter().zip(stored_pulls) {
        if new != old {
            return Some(format!(
                "bandit pull {} differs: re-run {new:?}, stored {old:?}",
                old.update
            ));
        }
    }
    None
}
