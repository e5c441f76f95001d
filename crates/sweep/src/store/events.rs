//! Writing what a job produces: its events as they come, its summary and final policy
//! when it finishes.

use super::{SUCCESS_WINDOW, Store, StoreError, now};
use crate::algo::{Diagnostics, EpisodeRecord, TrainEvent};
use crate::env::Outcome;
use sqlx::{Sqlite, Transaction};

/// What a finished job leaves in `summaries`.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Mean return of the last (up to) 100 episodes.
    pub last100_mean: f64,
    /// Population variance of those returns.
    pub last100_var: f64,
    /// Fraction of them that reached the last target.
    pub success_rate: f64,
    /// Fraction of them that ended in a collision.
    pub collision_rate: f64,
    /// Training episodes.
    pub episodes: u64,
    /// Training env steps.
    pub env_steps: u64,
    /// Evaluation env steps.
    pub eval_steps: u64,
    /// Wall time of the attempt that finished.
    pub wall_seconds: f64,
    /// The best success rate over any [`SUCCESS_WINDOW`] consecutive episodes (over all
    /// of them if fewer): with the last-100 rate it says whether a run collapsed.
    pub best100_success: f64,
}

impl Summary {
    /// The summary of a run's episodes.
    pub fn of(
        episodes: &[EpisodeRecord],
        env_steps: u64,
        eval_steps: u64,
        wall_seconds: f64,
    ) -> Summary {
        let tail = &episodes[episodes.len().saturating_sub(100)..];
        let n = tail.len().max(1) as f64;
        let mean = tail.iter().map(|e| e.episode_return).sum::<f64>() / n;
        let var = tail
            .iter()
            .map(|e| (e.episode_return - mean).powi(2))
            .sum::<f64>()
            / n;
        let rate = |o: Outcome| tail.iter().filter(|e| e.outcome == o).count() as f64 / n;
        let window = (SUCCESS_WINDOW as usize).min(episodes.len()).max(1);
        let goal = |e: &EpisodeRecord| usize::from(e.outcome == Outcome::Goal);
        let mut goals: usize = episodes[..window.min(episodes.len())]
            .iter()
            .map(goal)
            .sum();
        let mut best_goals = goals;
        for i in window..episodes.len() {
            goals = goals + goal(&episodes[i]) - goal(&episodes[i - window]);
            best_goals = best_goals.max(goals);
        }
        Summary {
            best100_success: best_goals as f64 / window as f64,
            last100_mean: mean,
            last100_var: var,
            success_rate: rate(Outcome::Goal),
            collision_rate: rate(Outcome::Collision),
            episodes: episodes.len() as u64,
            env_steps,
            eval_steps,
            wall_seconds,
        }
    }
}

pub(super) async fn insert_event(
    tx: &mut Transaction<'_, Sqlite>,
    key: &str,
    event: &TrainEvent,
) -> Result<(), sqlx::Error> {
    match event {
        TrainEvent::EpisodeFinished(e) => {
            sqlx::query(
                "INSERT INTO episodes (job, episode, env_steps, episode_return, length, outcome, term0, term1, term2,
                     targets_reached) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(key)
            .bind(e.index as i64)
            .bind(e.env_steps as i64)
            .bind(e.episode_return)
            .bind(e.length as i64)
            .bind(e.outcome.as_str())
            .bind(e.reward_terms[0])
            .bind(e.reward_terms[1])
            .bind(e.reward_terms[2])
            .bind(e.targets_reached as i64)
            .execute(&mut **tx)
            .await?;
        }
        TrainEvent::Evaluation(e) => {
            sqlx::query(
                "INSERT INTO evaluations (job, update_index, env_steps, mean_return, std_return, episodes, eval_steps)
                 VALUES (?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(key)
            .bind(e.update as i64)
            .bind(e.env_steps as i64)
            .bind(e.mean_return)
            .bind(e.std_return)
            .bind(e.episodes as i64)
            .bind(e.eval_steps as i64)
            .execute(&mut **tx)
            .await?;
        }
        TrainEvent::BanditPull(p) => {
            sqlx::query(
                "INSERT INTO bandit_pulls (job, update_index, arm, clip, reward, arm_values, arm_counts)
                 VALUES (?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(key)
            .bind(p.update as i64)
            .bind(p.arm as i64)
            .bind(p.clip)
            .bind(p.reward)
            .bind(serde_json::to_string(&p.values).expect("serialises"))
            .bind(serde_json::to_string(&p.counts).expect("serialises"))
            .execute(&mut **tx)
            .await?;
        }
        TrainEvent::Trajectory(t) => {
            sqlx::query(
                "INSERT INTO trajectories (job, layout, outcome, episode_return, targets_reached, site, path)
                 VALUES (?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(key)
            .bind(t.layout as i64)
            .bind(t.outcome.as_str())
            .bind(t.episode_return)
            .bind(t.targets_reached as i64)
            .bind(serde_json::to_string(&t.site).expect("serialises"))
            .bind(serde_json::to_string(&t.path).expect("serialises"))
            .execute(&mut **tx)
            .await?;
        }
        TrainEvent::Update(u) => {
            let (learner, sql) = match u.diagnostics {
                Diagnostics::Ppo(_) => ("ppo", PPO_UPDATE_INSERT.as_str()),
                Diagnostics::Sac(_) => ("sac", SAC_UPDATE_INSERT.as_str()),
            };
            let mut query = sqlx::query(sql)
                .bind(key)
                .bind(u.update as i64)
                .bind(u.env_steps as i64)
                .bind(learner);
            // SQLite stores NaN as NULL anyway; an INTEGER column keeps a whole f64 as an integer.
            for (_, value) in u.diagnostics.scalars() {
                query = query.bind(value);
            }
            query.execute(&mut **tx).await?;
        }
    }
    Ok(())
}

/// `INSERT INTO updates` of a learner's columns, in [`Diagnostics::scalars`]' order.
pub(super) fn update_insert(diagnostics: Diagnostics) -> String {
    let names: Vec<&str> = diagnostics
        .scalars()
        .iter()
        .map(|(name, _)| *name)
        .collect();
    format!(
        "INSERT INTO updates (job, update_index, env_steps, learner, {}) VALUES (?, ?, ?, ?{})",
        names.join(", "),
        ", ?".repeat(names.len())
    )
}

pub(super) static PPO_UPDATE_INSERT: std::sync::LazyLock<String> =
    std::sync::LazyLock::new(|| update_insert(Diagnostics::Ppo(Default::default())));

pub(super) static SAC_UPDATE_INSERT: std::sync::LazyLock<String> =
    std::sync::LazyLock::new(|| update_insert(Diagnostics::Sac(Default::default())));

impl Store {
    /// Stores a batch of events, each for its job, in one transaction.
    pub fn record(&self, events: &[(String, TrainEvent)]) -> Result<(), StoreError> {
        self.run(async {
            let mut tx = self.pool.begin().await?;
            for (key, event) in events {
                insert_event(&mut tx, key, event).await?;
            }
            tx.commit().await
        })
    }

    /// Marks a job done with its summary and its final policy
    /// ([`crate::algo::Policy::to_blob`]).
    pub fn finish(&self, key: &str, summary: &Summary, policy: &[u8]) -> Result<(), StoreError> {
        self.run(async {
                let mut tx = self.pool.begin().await?;
                sqlx::query("INSERT INTO policies (job, format, policy) VALUES (?, ?, ?)")
                    .bind(key)
                    .bind(crate::algo::policy::POLICY_BLOB_FORMAT as i64)
                    .bind(policy)
                    .execute(&mut *tx)
                    .await?;
                sqlx::query(
                    "INSERT INTO summaries (job, last100_mean, last100_var, success_rate, collision_rate,
                         episodes, env_steps, eval_steps, wall_seconds, best100_success)
                     VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                )
                .bind(key)
                .bind(summary.last100_mean)
                .bind(summary.last100_var)
                .bind(summary.success_rate)
                .bind(summary.collision_rate)
                .bind(summary.episodes as i64)
                .bind(summary.env_steps as i64)
                .bind(summary.eval_steps as i64)
                .bind(summary.wall_seconds)
                .bind(summary.best100_success)
                .execute(&mut *tx)
                .await?;
                sqlx::query(
                    "UPDATE jobs SET status = 'done', finished_at = ?, env_steps = ?, episodes = ?, owner = NULL,
                         numerics = ?
                     WHERE key = ?",
                )
                .bind(now())
                .bind(summary.env_steps as i64)
                .bind(summary.episodes as i64)
                .bind(crate::NUMERICS_REVISION as i64)
                .bind(key)
                .execute(&mut *tx)
                .await?;
                tx.commit().await
            })
    }
}
