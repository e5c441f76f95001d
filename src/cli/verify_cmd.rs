//! `farm verify`: checks that a store holds what this code produced. First, cheaply, that
//! every done job's rows agree with each other (`farm::audit`: key and config, episodes
//! complete, summary recomputed, evaluation and pull counts, policy shapes); then it
//! re-runs jobs — their first episodes, or with `--full` the whole run — and compares
//! them bit for bit with the store, and evaluates every stored held-out evaluation again.
//! Every finding is printed with its job, table and row; any finding exits 1.

use super::UsageError;
use super::common::{chosen_sweeps, open_existing};
use crate::algo::trajectory::TrajectoryRecord;
use crate::algo::{
    self, BanditPullRecord, EpisodeRecord, EvaluationRecord, RunConfig, TrainEvent, UpdateRecord,
};
use crate::farm::audit::{self, JobRows};
use crate::farm::store::{JobRow, Store, Summary};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::collections::{BTreeMap, BTreeSet};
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
    /// Re-run N finished jobs per sweep, spread over its manifest order (default: the
    /// first finished job of each group, i.e. of each variant and grid point but the seed).
    #[arg(long, value_name = "N")]
    sample: Option<usize>,
    /// Episodes to re-run and compare per job.
    #[arg(long, value_name = "K", default_value_t = 20, conflicts_with = "full")]
    episodes: u64,
    /// Re-run the chosen jobs whole and compare every stored row — episodes,
    /// evaluations, bandit pulls, updates, trajectories — the summary and the final
    /// policy's bytes.
    #[arg(long)]
    full: bool,
}

pub fn run(args: &VerifyArgs) -> Result<()> {
    if args.episodes == 0 || args.sample == Some(0) {
        bail!(UsageError(
            "--episodes and --sample must be at least 1".into()
        ));
    }
    let store = open_existing(&args.db)?;
    let sweeps = chosen_sweeps(&store, &args.db, &args.sweep)?;
    let mut findings = 0usize;

    // PBT segments that copied another member: where each starts (its key names it).
    let mut continues: BTreeMap<String, (String, usize, usize)> = BTreeMap::new();
    for sweep in &sweeps {
        for row in store.lineage(sweep)? {
            if let Some((_, parent)) = row.parent {
                continues.insert(row.key, (parent, row.member, row.generation));
            }
        }
    }

    // Every done job's rows, against each other.
    let mut audited = BTreeSet::new();
    let mut held_out_checked = BTreeSet::new();
    for sweep in &sweeps {
        for job in store.jobs(sweep)?.iter().filter(|j| j.status == "done") {
            if !audited.insert(job.key.clone()) {
                continue;
            }
            for finding in audit_job(&store, job, continues.get(&job.key))? {
                println!(
                    "{sweep} job {} {}{}: {}",
                    job.key,
                    finding.table,
                    finding.row.map_or(String::new(), |r| format!(" row {r}")),
                    finding.message
                );
                findings += 1;
            }
        }
    }
    println!(
        "audited {} done jobs of {}: {findings} inconsistencies",
        audited.len(),
        args.db.display()
    );

    // Every stored held-out evaluation again, from the stored policy (cheap: no training).
    let mut evaluations = 0usize;
    for sweep in &sweeps {
        for job in store.jobs(sweep)?.iter().filter(|j| j.status == "done") {
            if !held_out_checked.insert(job.key.clone()) {
                continue;
            }
            for difference in reevaluate_held_out(&store, &args.db, job, &mut evaluations)? {
                println!("{sweep} job {}: {difference}", job.key);
                findings += 1;
            }
        }
    }
    if evaluations > 0 {
        println!("evaluated {evaluations} stored held-out evaluations again");
    }

    // Then re-runs.
    let mut checked = 0usize;
    let mut older = 0usize;
    for sweep in &sweeps {
        let jobs: Vec<JobRow> = store
            .jobs(sweep)?
            .into_iter()
            .filter(|j| j.status == "done")
            .collect();
        for job in chosen(&jobs, args.sample) {
            if let Some((parent, ..)) = continues.get(&job.key) {
                // Its run starts from another member's state, not from its config: the
                // lineage's first segment, a plain job, is re-run instead.
                println!(
                    "{sweep} {}: a PBT segment that continues {}, not re-run",
                    &job.key[..12],
                    &parent[..12]
                );
                continue;
            }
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
            let config: RunConfig = serde_json::from_str(&stored_config(&store, &job.key)?)
                .with_context(|| format!("job {}: its stored config does not parse", job.key))?;
            let differences = if args.full {
                rerun_whole(&store, job, &config)?
            } else {
                rerun_start(&store, job, &config, args.episodes)?
            };
            match differences {
                Ok(what) => println!("{sweep} {}: {what} identical", &job.key[..12]),
                Err(differences) => {
                    for difference in &differences {
                        println!("{sweep} job {}: {difference}", job.key);
                    }
                    findings += differences.len();
                }
            }
            checked += 1;
        }
    }
    if findings > 0 {
        bail!(
            "{findings} findings in {}: the store was not produced by this code with these numerics (revision {}), or it was changed",
            args.db.display(),
            crate::NUMERICS_REVISION
        );
    }
    if checked == 0 {
        bail!(
            "nothing re-run in {}: {older} of the chosen jobs were made by an older numerics revision (rerun them with `farm run MANIFEST --db {} --recompute-stale`)",
            args.db.display(),
            args.db.display()
        );
    }
    println!(
        "verified {} jobs of {} and re-ran {checked}{}",
        audited.len(),
        args.db.display(),
        if older > 0 {
            format!("; {older} made by an older numerics revision were not re-run")
        } else {
            String::new()
        }
    );
    Ok(())
}

/// The jobs to re-run: `sample` spread over the manifest order, or one per group.
fn chosen(jobs: &[JobRow], sample: Option<usize>) -> Vec<&JobRow> {
    match sample {
        Some(n) => {
            let step = jobs.len().div_ceil(n).max(1);
            jobs.iter().step_by(step).collect()
        }
        None => {
            let mut groups = BTreeMap::new();
            for job in jobs {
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
    }
}

fn stored_config(store: &Store, key: &str) -> Result<String> {
    store
        .jobs_by_key_prefix(key)?
        .into_iter()
        .find(|(k, _)| k == key)
        .map(|(_, config)| config)
        .with_context(|| format!("job {key} vanished from the store"))
}

fn audit_job(
    store: &Store,
    job: &JobRow,
    continues: Option<&(String, usize, usize)>,
) -> Result<Vec<audit::Finding>> {
    let Some(summary) = &job.summary else {
        return Ok(vec![audit::Finding {
            table: "summaries",
            row: None,
            message: "a done job without a summary".into(),
        }]);
    };
    let config_text = stored_config(store, &job.key)?;
    let policy = store.policy(&job.key)?;
    Ok(audit::audit(&JobRows {
        key: &job.key,
        config_text: &config_text,
        job_counts: (job.episodes, job.env_steps),
        summary,
        episodes: &store.episodes(&job.key)?,
        evaluations: &store.evaluations(&job.key)?,
        pulls: &store.bandit_pulls(&job.key)?,
        updates: &store.updates(&job.key)?,
        policy: policy.as_deref(),
        held_out: &store.held_out_episodes(&job.key)?,
        continues: continues
            .map(|(parent, member, generation)| (parent.as_str(), *member, *generation)),
    }))
}

/// The job's stored held-out evaluations, each made again from its stored policy on its
/// layout seed with its episode count and compared bit for bit; `evaluated` counts those
/// this revision can reproduce (an older revision's are skipped, as re-runs are).
fn reevaluate_held_out(
    store: &Store,
    db: &std::path::Path,
    job: &JobRow,
    evaluated: &mut usize,
) -> Result<Vec<String>> {
    let stored = store.held_out_episodes(&job.key)?;
    let mut differences = Vec::new();
    let mut policy = None;
    for evaluation in stored.chunk_by(|a, b| a.layout_seed == b.layout_seed) {
        let layout_seed = evaluation[0].layout_seed;
        if evaluation
            .iter()
            .any(|e| e.numerics != crate::NUMERICS_REVISION)
        {
            continue;
        }
        if policy.is_none() {
            policy = Some(super::eval_cmd::stored_job_in(store, db, &job.key)?);
        }
        let (_, config, policy) = policy.as_ref().expect("read above");
        let again = algo::eval::evaluate_again(
            &config.env,
            config.seed,
            layout_seed,
            policy.as_ref(),
            evaluation.len(),
        )?;
        let fresh: Vec<(f64, crate::env::Outcome)> =
            again.returns.iter().copied().zip(again.outcomes).collect();
        let held: Vec<(f64, crate::env::Outcome)> = evaluation
            .iter()
            .map(|e| (e.episode_return, e.outcome))
            .collect();
        if let Some((i, (new, old))) = fresh
            .iter()
            .zip(&held)
            .enumerate()
            .find(|(_, (new, old))| new.0.to_bits() != old.0.to_bits() || new.1 != old.1)
        {
            differences.push(format!(
                "held_out_episodes layout seed {layout_seed} row {i}: re-evaluated {new:?}, stored {old:?}"
            ));
        }
        *evaluated += 1;
    }
    Ok(differences)
}

/// What a re-run sent.
#[derive(Default)]
struct Rerun {
    episodes: Vec<EpisodeRecord>,
    evaluations: Vec<EvaluationRecord>,
    pulls: Vec<BanditPullRecord>,
    updates: Vec<UpdateRecord>,
    trajectories: Vec<TrajectoryRecord>,
}

impl Rerun {
    fn sink(&mut self, event: TrainEvent) {
        match event {
            TrainEvent::EpisodeFinished(e) => self.episodes.push(e),
            TrainEvent::Evaluation(e) => self.evaluations.push(e),
            TrainEvent::BanditPull(p) => self.pulls.push(p),
            TrainEvent::Update(u) => self.updates.push(u),
            TrainEvent::Trajectory(t) => self.trajectories.push(t),
        }
    }
}

/// The first `k` episodes of a fresh run, and the bandit pulls made by then, against the
/// store: `Ok` with what was compared, or the differences.
fn rerun_start(
    store: &Store,
    job: &JobRow,
    config: &RunConfig,
    k: u64,
) -> Result<Result<String, Vec<String>>> {
    let stored_episodes = store.episodes(&job.key)?;
    let stored_pulls = store.bandit_pulls(&job.key)?;
    let k = k.min(stored_episodes.len() as u64);
    let mut rerun = Rerun::default();
    algo::train(config, &mut |event| {
        rerun.sink(event);
        if rerun.episodes.len() as u64 >= k {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .with_context(|| format!("re-running job {}", job.key))?;
    rerun.episodes.truncate(k as usize);
    let pulls = rerun.pulls.len().min(stored_pulls.len());
    let mut differences = Vec::new();
    compare(
        "episodes",
        &rerun.episodes,
        &stored_episodes[..k as usize],
        |e| e.index,
        &mut differences,
    );
    compare(
        "bandit_pulls",
        &rerun.pulls[..pulls],
        &stored_pulls[..pulls],
        |p| p.update,
        &mut differences,
    );
    Ok(if differences.is_empty() {
        Ok(format!("{k} episodes and {pulls} bandit pulls"))
    } else {
        Err(differences)
    })
}

/// The whole run again, against every row, the summary and the policy of the store.
fn rerun_whole(
    store: &Store,
    job: &JobRow,
    config: &RunConfig,
) -> Result<Result<String, Vec<String>>> {
    let mut rerun = Rerun::default();
    let outcome = algo::train(config, &mut |event| {
        rerun.sink(event);
        ControlFlow::Continue(())
    })
    .with_context(|| format!("re-running job {}", job.key))?;
    let mut differences = Vec::new();
    let episodes = store.episodes(&job.key)?;
    compare(
        "episodes",
        &rerun.episodes,
        &episodes,
        |e| e.index,
        &mut differences,
    );
    let evaluations = store.evaluations(&job.key)?;
    compare(
        "evaluations",
        &rerun.evaluations,
        &evaluations,
        |e| e.update,
        &mut differences,
    );
    let pulls = store.bandit_pulls(&job.key)?;
    compare(
        "bandit_pulls",
        &rerun.pulls,
        &pulls,
        |p| p.update,
        &mut differences,
    );
    let mut compared = vec![
        format!("{} episodes", episodes.len()),
        format!("{} evaluations", evaluations.len()),
        format!("{} bandit pulls", pulls.len()),
    ];
    // Diagnostics, trajectories and policies may have been deleted to keep a store small
    // (docs/STORE.md); what is there must be the re-run's.
    let updates = store.updates(&job.key)?;
    if !updates.is_empty() {
        let bits = |u: &UpdateRecord| {
            let scalars: Vec<(&str, u64)> = u
                .diagnostics
                .scalars()
                .into_iter()
                .map(|(name, v)| {
                    (
                        name,
                        if v.is_nan() {
                            f64::NAN.to_bits()
                        } else {
                            v.to_bits()
                        },
                    )
                })
                .collect();
            (u.update, u.env_steps, scalars)
        };
        let fresh: Vec<_> = rerun.updates.iter().map(bits).collect();
        let stored: Vec<_> = updates.iter().map(bits).collect();
        compare("updates", &fresh, &stored, |u| u.0, &mut differences);
        compared.push(format!("{} updates", updates.len()));
    }
    let trajectories = store.trajectories(&job.key)?;
    if !trajectories.is_empty() {
        // Stored as JSON text: compare the re-run's through the same text.
        let fresh: Vec<TrajectoryRecord> = rerun
            .trajectories
            .iter()
            .map(|t| serde_json::from_str(&serde_json::to_string(t).expect("serialises")))
            .collect::<Result<_, _>>()
            .context("a re-run trajectory does not read back")?;
        compare(
            "trajectories",
            &fresh,
            &trajectories,
            |t| u64::from(t.layout),
            &mut differences,
        );
        compared.push(format!("{} trajectories", trajectories.len()));
    }
    if let Some(stored) = &job.summary {
        let fresh = Summary::of(
            &rerun.episodes,
            outcome.env_steps,
            outcome.eval_steps,
            stored.wall_seconds,
        );
        if !same_bits(&fresh, stored) {
            differences.push(format!("summaries: re-run {fresh:?}, stored {stored:?}"));
        }
        compared.push("the summary".into());
    }
    if let Some(stored) = store.policy(&job.key)? {
        if outcome.policy.to_blob() != stored {
            differences
                .push("policies: the re-run's final policy differs from the stored blob".into());
        }
        compared.push("the final policy".into());
    }
    Ok(if differences.is_empty() {
        Ok(compared.join(", "))
    } else {
        Err(differences)
    })
}

fn same_bits(a: &Summary, b: &Summary) -> bool {
    let bits = |s: &Summary| {
        (
            [
                s.last100_mean,
                s.last100_var,
                s.success_rate,
                s.collision_rate,
                s.best100_success,
            ]
            .map(f64::to_bits),
            s.episodes,
            s.env_steps,
            s.eval_steps,
        )
    };
    bits(a) == bits(b)
}

/// The first difference between re-run and stored rows of one table, if any.
fn compare<T: PartialEq + std::fmt::Debug>(
    table: &str,
    fresh: &[T],
    stored: &[T],
    row: impl Fn(&T) -> u64,
    differences: &mut Vec<String>,
) {
    if let Some((new, old)) = fresh.iter().zip(stored).find(|(new, old)| new != old) {
        differences.push(format!(
            "{table} row {}: re-run {new:?}, stored {old:?}",
            row(old)
        ));
    } else if fresh.len() != stored.len() {
        differences.push(format!(
            "{table}: the re-run made {} rows, the store holds {}",
            fresh.len(),
            stored.len()
        ));
    }
}
