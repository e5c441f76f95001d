//! What a finished job's rows must say of each other, checked without re-running it:
//! `farm verify`'s first pass over every done job of a store.
//!
//! A done job's rows are written by one run of one config, so they agree: its key is the
//! hash of its stored config (a PBT segment's: of its config and where it starts), its episodes are numbered 0, 1, … up to where the budget
//! stopped the run, its summary is [`Summary::of`] those episodes bit for bit, APPO made
//! one update, evaluation and bandit pull per rollout, and its final policy decodes to
//! the shapes its config gives. A row changed, added or deleted behind the farm's back
//! breaks one of these; [`audit`] names each break with its table and row.

use crate::algo::ppo::Rollout;
use crate::algo::{
    Algorithm, BanditPullRecord, EpisodeRecord, EvaluationRecord, Policy, RunConfig, UpdateRecord,
};
use crate::store::{HeldOutEpisode, Summary};

/// One thing a job's rows say that they should not.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// The table the row is in.
    pub table: &'static str,
    /// The row within the job (episode or update index), if one row is at fault.
    pub row: Option<u64>,
    /// What is wrong, with the stored and the expected value.
    pub message: String,
}

/// A done job's rows as the store holds them.
#[derive(Debug, Clone)]
pub struct JobRows<'a> {
    /// `jobs.key`.
    pub key: &'a str,
    /// `jobs.config`, the text as stored.
    pub config_text: &'a str,
    /// `jobs.episodes` and `jobs.env_steps`.
    pub job_counts: (i64, i64),
    /// The job's summary.
    pub summary: &'a Summary,
    /// Its episodes, in episode order.
    pub episodes: &'a [EpisodeRecord],
    /// Its evaluations, in update order.
    pub evaluations: &'a [EvaluationRecord],
    /// Its bandit pulls, in update order.
    pub pulls: &'a [BanditPullRecord],
    /// Its update diagnostics, in update order (a store may have deleted them all).
    pub updates: &'a [UpdateRecord],
    /// Its final policy blob (a store may have deleted it).
    pub policy: Option<&'a [u8]>,
    /// Its held-out evaluations, by layout seed then episode (most jobs have none).
    pub held_out: &'a [HeldOutEpisode],
    /// For a PBT segment that copied another member: (the segment it continues, its
    /// member, its generation), which its key names beside its config.
    pub continues: Option<(&'a str, usize, usize)>,
}

/// Every inconsistency among `rows` (none for a job as the farm wrote it).
pub fn audit(rows: &JobRows<'_>) -> Vec<Finding> {
    let mut findings = Vec::new();
    let mut find = |table: &'static str, row: Option<u64>, message: String| {
        findings.push(Finding {
            table,
            row,
            message,
        })
    };
    let config: RunConfig = match serde_json::from_str(rows.config_text) {
        Ok(config) => config,
        Err(e) => {
            find("jobs", None, format!("config does not parse: {e}"));
            return findings;
        }
    };
    // Through the struct, as the key was made: the JSON's f32 fields read back exactly.
    let key = match rows.continues {
        Some((parent, member, generation)) => crate::pbt::segment_key(
            parent,
            member,
            generation,
            &crate::manifest::job_key(&config),
        ),
        None => crate::manifest::job_key(&config),
    };
    if key != rows.key {
        find(
            "jobs",
            None,
            format!("config hashes to key {key}, not to the job's key"),
        );
    }
    let summary = rows.summary;
    let episodes = rows.episodes;

    // Episodes: numbered from 0 without a gap, steps counted up, as many as the budget.
    for (i, episode) in episodes.iter().enumerate() {
        if episode.index != i as u64 {
            find(
                "episodes",
                Some(episode.index),
                format!(
                    "episode {} stored where episode {i} belongs: rows are missing",
                    episode.index
                ),
            );
            break;
        }
    }
    let envs = match config.algorithm {
        Algorithm::Ppo | Algorithm::Appo => config.ppo.num_envs as u64,
        Algorithm::Sac | Algorithm::Synthetic => 1,
    };
    let mut previous_steps = 0;
    for episode in episodes {
        let steps = episode.env_steps;
        let bad = if envs == 1 {
            steps != previous_steps + u64::from(episode.length)
        } else {
            steps < previous_steps
        };
        if bad {
            find(
                "episodes",
                Some(episode.index),
                format!(
                    "env_steps {steps} after {previous_steps} does not fit a length of {}",
                    episode.length
                ),
            );
            break;
        }
        previous_steps = steps;
    }
    let n = episodes.len() as u64;
    if summary.episodes != n {
        find(
            "summaries",
            None,
            format!(
                "episodes is {}, the job has {n} episode rows",
                summary.episodes
            ),
        );
    }
    if rows.job_counts != (n as i64, summary.env_steps as i64) {
        find(
            "jobs",
            None,
            format!(
                "episodes, env_steps are {}, {}; the summary and episode rows say {n}, {}",
                rows.job_counts.0, rows.job_counts.1, summary.env_steps
            ),
        );
    }
    if previous_steps > summary.env_steps {
        find(
            "summaries",
            None,
            format!(
                "env_steps is {}, fewer than the {previous_steps} of the last episode",
                summary.env_steps
            ),
        );
    }
    // Steps not in a stored episode are those of episodes still running at the end: at
    // most one unfinished episode per env.
    let spec = match config.env.build(config.seed) {
        Ok(env) => env.spec().clone(),
        Err(e) => {
            find("jobs", None, format!("its env config does not build: {e}"));
            return findings;
        }
    };
    let finished_steps: u64 = episodes.iter().map(|e| u64::from(e.length)).sum();
    let unfinished_limit = envs * (u64::from(spec.max_episode_steps) - 1);
    if finished_steps > summary.env_steps || summary.env_steps - finished_steps > unfinished_limit {
        find(
            "episodes",
            None,
            format!(
                "the episodes' lengths add up to {finished_steps} of the {} env steps, more than {envs} unfinished episode(s) can leave: rows are missing",
                summary.env_steps
            ),
        );
    }
    let budget = config.budget;
    if !budget.exhausted(n, summary.env_steps) {
        find(
            "episodes",
            None,
            format!(
                "{n} episodes and {} env steps do not use up the budget ({}): rows are missing",
                summary.env_steps,
                serde_json::to_string(&budget).expect("serialises")
            ),
        );
    }
    if let (Some(limit), None) = (budget.episodes, budget.env_steps) {
        // The budget is checked after each lockstep step, so each other env may finish
        // one more episode in the step that reached it.
        if n > limit + envs - 1 {
            find(
                "episodes",
                Some(limit + envs - 1),
                format!("{n} episodes, past the budget of {limit}: rows were added"),
            );
        }
        if envs == 1 && n == limit && previous_steps != summary.env_steps {
            find(
                "summaries",
                None,
                format!(
                    "env_steps is {}, but the run stopped with its last episode at {previous_steps}",
                    summary.env_steps
                ),
            );
        }
    }

    // The summary, recomputed from the stored episodes, bit for bit.
    let recomputed = Summary::of(
        episodes,
        summary.env_steps,
        summary.eval_steps,
        summary.wall_seconds,
    );
    for (name, stored, fresh) in [
        (
            "last100_mean",
            summary.last100_mean,
            recomputed.last100_mean,
        ),
        ("last100_var", summary.last100_var, recomputed.last100_var),
        (
            "success_rate",
            summary.success_rate,
            recomputed.success_rate,
        ),
        (
            "collision_rate",
            summary.collision_rate,
            recomputed.collision_rate,
        ),
        (
            "best100_success",
            summary.best100_success,
            recomputed.best100_success,
        ),
    ] {
        if stored.to_bits() != fresh.to_bits() {
            find(
                "summaries",
                None,
                format!("{name} is {stored}, its episodes give {fresh}"),
            );
        }
    }

    // APPO: one update, evaluation and pull per rollout; the others none.
    let expected_updates = match config.algorithm {
        Algorithm::Sac | Algorithm::Synthetic => None,
        Algorithm::Ppo | Algorithm::Appo => Some(match config.ppo.rollout {
            Rollout::Steps(steps) => (summary.env_steps / envs).div_ceil(steps as u64),
            // An update per episode, and one for a step budget's unfinished last one.
            Rollout::Episode => n + u64::from(summary.env_steps > previous_steps),
        }),
    };
    if config.algorithm == Algorithm::Appo {
        let updates = expected_updates.expect("a PPO-family learner");
        for (table, count) in [
            ("evaluations", rows.evaluations.len()),
            ("bandit_pulls", rows.pulls.len()),
        ] {
            if count as u64 != updates {
                find(
                    table,
                    None,
                    format!(
                        "{count} rows, where {updates} updates were made ({} env steps)",
                        summary.env_steps
                    ),
                );
            }
        }
        let arms = config.appo.arms.values();
        for (i, pull) in rows.pulls.iter().enumerate() {
            let fits = arms.get(pull.arm).is_some_and(|&clip| clip == pull.clip)
                && pull.values.len() == arms.len()
                && pull.counts.len() == arms.len();
            if pull.update != i as u64 || !fits {
                find(
                    "bandit_pulls",
                    Some(pull.update),
                    format!(
                        "pull {i}: update {}, arm {} with clip {} does not fit the arm set {arms:?}",
                        pull.update, pull.arm, pull.clip
                    ),
                );
                break;
            }
        }
        let mut steps = 0;
        for (i, evaluation) in rows.evaluations.iter().enumerate() {
            if evaluation.update != i as u64
                || evaluation.episodes as usize != config.appo.eval_episodes
                || evaluation.env_steps < steps
            {
                find(
                    "evaluations",
                    Some(evaluation.update),
                    format!(
                        "evaluation {i}: update {}, {} episodes at {} env steps does not follow the schedule",
                        evaluation.update, evaluation.episodes, evaluation.env_steps
                    ),
                );
                break;
            }
            steps = evaluation.env_steps;
        }
        let spent: u64 = rows.evaluations.iter().map(|e| e.eval_steps).sum();
        if spent != summary.eval_steps {
            find(
                "summaries",
                None,
                format!(
                    "eval_steps is {}, its evaluations took {spent}",
                    summary.eval_steps
                ),
            );
        }
    } else {
        for (table, count) in [
            ("evaluations", rows.evaluations.len()),
            ("bandit_pulls", rows.pulls.len()),
        ] {
            if count > 0 {
                find(
                    table,
                    None,
                    format!(
                        "{count} rows for a {} job, which makes none",
                        config.algorithm.as_str()
                    ),
                );
            }
        }
        if summary.eval_steps != 0 {
            find(
                "summaries",
                None,
                format!(
                    "eval_steps is {} for a job that evaluates nothing",
                    summary.eval_steps
                ),
            );
        }
    }
    if !rows.updates.is_empty() {
        if let Some(updates) = expected_updates.filter(|&u| rows.updates.len() as u64 != u) {
            find(
                "updates",
                None,
                format!(
                    "{} rows, where {updates} updates were made",
                    rows.updates.len()
                ),
            );
        }
        if let Some((i, u)) = rows
            .updates
            .iter()
            .enumerate()
            .find(|(i, u)| u.update != *i as u64)
        {
            find(
                "updates",
                Some(u.update),
                format!("record {} stored where record {i} belongs", u.update),
            );
        }
    }

    // Held-out evaluations: each numbered from 0 without a gap, on layouts other than
    // the ones the job trained on (those come from its own seed).
    let mut expected = (None, 0);
    for episode in rows.held_out {
        if expected.0 != Some(episode.layout_seed) {
            expected = (Some(episode.layout_seed), 0);
            if episode.layout_seed == config.seed {
                find(
                    "held_out_episodes",
                    None,
                    format!(
                        "an evaluation on layout seed {}, the seed the job trained on: those layouts are not held out",
                        episode.layout_seed
                    ),
                );
            }
        }
        if episode.episode != expected.1 {
            find(
                "held_out_episodes",
                Some(episode.episode),
                format!(
                    "layout seed {}: episode {} stored where episode {} belongs",
                    episode.layout_seed, episode.episode, expected.1
                ),
            );
            expected.1 = episode.episode;
        }
        expected.1 += 1;
    }

    // The final policy: it decodes, and it is of this config's networks.
    if let Some(blob) = rows.policy {
        match Policy::from_blob(blob) {
            Err(e) => find("policies", None, format!("the blob does not decode: {e}")),
            Ok(policy) => {
                let hidden = match config.algorithm {
                    Algorithm::Ppo | Algorithm::Appo => &config.ppo.hidden,
                    Algorithm::Sac => &config.sac.hidden,
                    Algorithm::Synthetic => &[][..],
                };
                let sizes = policy.actor().sizes();
                if let Err(e) = policy.check_fits(spec.observation_dim(), spec.action_dim()) {
                    find(
                        "policies",
                        None,
                        format!("the policy does not fit its env: {e}"),
                    );
                } else if sizes.len() < 2 || sizes[1..sizes.len() - 1] != hidden[..] {
                    find(
                        "policies",
                        None,
                        format!(
                            "the actor's widths are {sizes:?}, its config's hidden layers {hidden:?}"
                        ),
                    );
                }
            }
        }
    }
    findings
}
