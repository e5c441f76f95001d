//! The read models: a job's episodes, evaluations, pulls, updates and trajectories, and
//! the rows `farm status`, `farm report` and `farm plot` see.

use super::{Store, StoreError, Summary};
use crate::algo::trajectory::TrajectoryRecord;
use crate::algo::{
    BanditPullRecord, Diagnostics, EpisodeRecord, EvaluationRecord, PpoDiagnostics, SacDiagnostics,
    UpdateRecord,
};
use crate::env::Outcome;
use sqlx::Row;

/// A job as `farm status` and `farm report` see it.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRow {
    /// Job key.
    pub key: String,
    /// Variant, if the job came from one.
    pub variant: Option<String>,
    /// The variant's `label` in the sweep's manifest, if it gives one (legends use it).
    pub variant_label: Option<String>,
    /// Grid axis values (JSON object).
    pub axes: serde_json::Map<String, serde_json::Value>,
    /// Algorithm name.
    pub algorithm: String,
    /// Env name.
    pub env: String,
    /// AUV difficulty.
    pub difficulty: Option<String>,
    /// APPO arm set.
    pub arms: Option<String>,
    /// Seed.
    pub seed: i64,
    /// pending / running / done / failed.
    pub status: String,
    /// Attempts.
    pub attempts: i64,
    /// Failure reason.
    pub error: Option<String>,
    /// Training env steps stored so far (done: total; running: up to the last episode).
    pub env_steps: i64,
    /// Episodes stored so far.
    pub episodes: i64,
    /// Summary of a done job.
    pub summary: Option<Summary>,
    /// When the current or last attempt started (unix s).
    pub started_at: Option<f64>,
    /// When it finished (unix s).
    pub finished_at: Option<f64>,
    /// A running job's owner's last sign of life (unix s): older than the runner's
    /// `stale_after`, the owner is gone and the job waits to be taken back.
    pub heartbeat: Option<f64>,
}

/// Episodes per window of [`Summary::best100_success`] (the summaries' last-100 window).
pub const SUCCESS_WINDOW: i64 = 100;

/// A job's bandit pulls as [`Store::pull_history`] reads them.
#[derive(Debug, Clone, PartialEq)]
pub struct PullHistory {
    /// (arm, clip bound) of each pull, in update order.
    pub pulls: Vec<(usize, f64)>,
    /// Every arm's value estimate after the last pull (`None`: never tried).
    pub final_values: Vec<Option<f64>>,
}

impl Store {
    /// The final policy blob of a finished job, if it has one (jobs finished before
    /// schema version 3 have none).
    pub fn policy(&self, key: &str) -> Result<Option<Vec<u8>>, StoreError> {
        if self.schema < 3 {
            return Ok(None);
        }
        self.run(
            sqlx::query_scalar::<_, Vec<u8>>("SELECT policy FROM policies WHERE job = ?")
                .bind(key)
                .fetch_optional(&self.pool),
        )
    }

    /// The (key, resolved config) of every job whose key starts with `prefix` (hex
    /// digits, as `farm plan` and `farm status` print them), in key order.
    pub fn jobs_by_key_prefix(&self, prefix: &str) -> Result<Vec<(String, String)>, StoreError> {
        if !prefix.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Ok(Vec::new());
        }
        self.run(
                sqlx::query_as::<_, (String, String)>(
                    "SELECT key, config FROM jobs WHERE substr(key, 1, length(?1)) = lower(?1) ORDER BY key",
                )
                .bind(prefix)
                .fetch_all(&self.pool),
            )
    }

    /// The rows `sql` selects for one job (`sql` binds the job key as its one parameter).
    pub(super) fn job_rows(
        &self,
        sql: &'static str,
        key: &str,
    ) -> Result<Vec<sqlx::sqlite::SqliteRow>, StoreError> {
        self.run(sqlx::query(sql).bind(key).fetch_all(&self.pool))
    }

    /// The stored episodes of a job, in order.
    pub fn episodes(&self, key: &str) -> Result<Vec<EpisodeRecord>, StoreError> {
        let rows = self.job_rows(
            "SELECT episode, env_steps, episode_return, length, outcome, term0, term1, term2, targets_reached
                     FROM episodes WHERE job = ? ORDER BY episode",
            key,
        )?;
        rows.iter()
            .map(|r| {
                let outcome: String = r.get(4);
                Ok(EpisodeRecord {
                    index: r.get::<i64, _>(0) as u64,
                    env_steps: r.get::<i64, _>(1) as u64,
                    episode_return: r.get(2),
                    length: r.get::<i64, _>(3) as u32,
                    outcome: self.parse_outcome(outcome)?,
                    reward_terms: [r.get(5), r.get(6), r.get(7)],
                    targets_reached: r.get::<i64, _>(8) as u32,
                })
            })
            .collect()
    }

    /// The returns of a job's stored episodes, in episode order: what a reward curve
    /// needs, without decoding the other eight columns of [`Store::episodes`].
    pub fn episode_returns(&self, key: &str) -> Result<Vec<f64>, StoreError> {
        self.run(
            sqlx::query_scalar(
                "SELECT episode_return FROM episodes WHERE job = ? ORDER BY episode",
            )
            .bind(key)
            .fetch_all(&self.pool),
        )
    }

    /// A job's evaluations (APPO's, one per update), in update order.
    pub fn evaluations(&self, key: &str) -> Result<Vec<EvaluationRecord>, StoreError> {
        let rows = self.job_rows(
            "SELECT update_index, env_steps, mean_return, std_return, episodes, eval_steps
                     FROM evaluations WHERE job = ? ORDER BY update_index",
            key,
        )?;
        Ok(rows
            .iter()
            .map(|r| EvaluationRecord {
                update: r.get::<i64, _>(0) as u64,
                env_steps: r.get::<i64, _>(1) as u64,
                mean_return: r.get(2),
                std_return: r.get(3),
                episodes: r.get::<i64, _>(4) as u32,
                eval_steps: r.get::<i64, _>(5) as u64,
            })
            .collect())
    }

    /// The stored bandit pulls of a job, in update order.
    pub fn bandit_pulls(&self, key: &str) -> Result<Vec<BanditPullRecord>, StoreError> {
        let rows = self.job_rows(
            "SELECT update_index, arm, clip, reward, arm_values, arm_counts
                     FROM bandit_pulls WHERE job = ? ORDER BY update_index",
            key,
        )?;
        rows.iter()
            .map(|r| {
                Ok(BanditPullRecord {
                    update: r.get::<i64, _>(0) as u64,
                    arm: r.get::<i64, _>(1) as usize,
                    clip: r.get(2),
                    reward: r.get(3),
                    values: self.parse_json(&r.get::<String, _>(4), "arm_values")?,
                    counts: self.parse_json(&r.get::<String, _>(5), "arm_counts")?,
                })
            })
            .collect()
    }

    /// What a bandit figure needs of a job's pulls, without decoding every pull's JSON:
    /// each pull's arm and clip bound in update order, and every arm's value estimate
    /// after the last pull. `None` for a job without pulls.
    pub fn pull_history(&self, key: &str) -> Result<Option<PullHistory>, StoreError> {
        let pulls: Vec<(i64, f64)> = self.run(
            sqlx::query_as(
                "SELECT arm, clip FROM bandit_pulls WHERE job = ? ORDER BY update_index",
            )
            .bind(key)
            .fetch_all(&self.pool),
        )?;
        if pulls.is_empty() {
            return Ok(None);
        }
        let last: String = self.run(
            sqlx::query_scalar(
                "SELECT arm_values FROM bandit_pulls WHERE job = ?
                     ORDER BY update_index DESC LIMIT 1",
            )
            .bind(key)
            .fetch_one(&self.pool),
        )?;
        Ok(Some(PullHistory {
            pulls: pulls
                .into_iter()
                .map(|(arm, clip)| (arm as usize, clip))
                .collect(),
            final_values: self.parse_json(&last, "arm_values")?,
        }))
    }

    /// The stored learner diagnostics of a job, in update order (none before schema 7).
    pub fn updates(&self, key: &str) -> Result<Vec<UpdateRecord>, StoreError> {
        if self.schema < 7 {
            return Ok(Vec::new());
        }
        let rows = self.job_rows(
            "SELECT update_index, env_steps, learner,
                    policy_loss, value_loss, entropy, approx_kl, old_approx_kl, clip_fraction,
                    explained_variance, grad_norm, learning_rate, clip, epochs, minibatches,
                    qf1_loss, qf2_loss, actor_loss, alpha, alpha_loss, mean_q, mean_log_prob,
                    gradient_steps, actor_steps
                     FROM updates WHERE job = ? ORDER BY update_index",
            key,
        )?;
        // NULL is a value that was undefined (NaN) when it was written.
        let real =
            |r: &sqlx::sqlite::SqliteRow, i: usize| r.get::<Option<f64>, _>(i).unwrap_or(f64::NAN);
        let int = |r: &sqlx::sqlite::SqliteRow, i: usize| r.get::<Option<i64>, _>(i).unwrap_or(0);
        rows.iter()
            .map(|r| {
                let learner: String = r.get(2);
                let diagnostics = match learner.as_str() {
                    "ppo" => Diagnostics::Ppo(PpoDiagnostics {
                        policy_loss: real(r, 3),
                        value_loss: real(r, 4),
                        entropy: real(r, 5),
                        approx_kl: real(r, 6),
                        old_approx_kl: real(r, 7),
                        clip_fraction: real(r, 8),
                        explained_variance: real(r, 9),
                        grad_norm: real(r, 10),
                        learning_rate: real(r, 11),
                        clip: real(r, 12),
                        epochs: int(r, 13) as u32,
                        minibatches: int(r, 14) as u32,
                    }),
                    "sac" => Diagnostics::Sac(SacDiagnostics {
                        qf1_loss: real(r, 15),
                        qf2_loss: real(r, 16),
                        actor_loss: real(r, 17),
                        alpha: real(r, 18),
                        alpha_loss: real(r, 19),
                        mean_q: real(r, 20),
                        mean_log_prob: real(r, 21),
                        gradient_steps: int(r, 22) as u64,
                        actor_steps: int(r, 23) as u64,
                    }),
                    other => {
                        return Err(StoreError::Other {
                            path: self.path.clone(),
                            message: format!("job {key}: unknown learner {other:?} in updates"),
                        });
                    }
                };
                Ok(UpdateRecord {
                    update: r.get::<i64, _>(0) as u64,
                    env_steps: r.get::<i64, _>(1) as u64,
                    diagnostics,
                })
            })
            .collect()
    }

    /// The stored trajectories of a job, by layout.
    pub fn trajectories(&self, key: &str) -> Result<Vec<TrajectoryRecord>, StoreError> {
        if self.schema < 2 {
            return Ok(Vec::new());
        }
        let rows = self.job_rows(
            "SELECT layout, outcome, episode_return, targets_reached, site, path
                     FROM trajectories WHERE job = ? ORDER BY layout",
            key,
        )?;
        rows.iter()
            .map(|r| {
                Ok(TrajectoryRecord {
                    layout: r.get::<i64, _>(0) as u32,
                    outcome: self.parse_outcome(r.get(1))?,
                    episode_return: r.get(2),
                    targets_reached: r.get::<i64, _>(3) as u32,
                    site: self.parse_json(&r.get::<String, _>(4), "site")?,
                    path: self.parse_json(&r.get::<String, _>(5), "path")?,
                })
            })
            .collect()
    }

    /// The manifest text a sweep was registered with.
    pub fn manifest(&self, sweep: &str) -> Result<Option<String>, StoreError> {
        self.run(
            sqlx::query("SELECT manifest FROM sweeps WHERE name = ?")
                .bind(sweep)
                .fetch_optional(&self.pool),
        )
        .map(|row| row.map(|r| r.get(0)))
    }

    pub(super) fn parse_outcome(&self, outcome: String) -> Result<Outcome, StoreError> {
        self.parse_json(&serde_json::Value::String(outcome).to_string(), "outcome")
    }

    pub(super) fn parse_json<T: serde::de::DeserializeOwned>(
        &self,
        text: &str,
        column: &str,
    ) -> Result<T, StoreError> {
        serde_json::from_str(text).map_err(|e| StoreError::Other {
            path: self.path.clone(),
            message: format!("corrupt {column} {text:.40?}: {e}"),
        })
    }

    /// The paused jobs of `sweep` (a search's trials stopped at their rung's budget): key →
    /// (episodes, env steps) they reached. None before schema 9.
    pub fn pauses(
        &self,
        sweep: &str,
    ) -> Result<std::collections::BTreeMap<String, (u64, u64)>, StoreError> {
        if self.schema < 9 {
            return Ok(Default::default());
        }
        self.run(
            sqlx::query_as::<_, (String, i64, i64)>(
                "SELECT p.job, p.episodes, p.env_steps FROM pauses p
                 JOIN sweep_jobs s ON s.key = p.job JOIN jobs j ON j.key = p.job
                 WHERE s.sweep = ? AND j.status = 'pending'",
            )
            .bind(sweep)
            .fetch_all(&self.pool),
        )
        .map(|rows| {
            rows.into_iter()
                .map(|(k, e, s)| (k, (e as u64, s as u64)))
                .collect()
        })
    }

    /// PBT sweep `sweep`'s lineage as last written, by member then generation. None
    /// before schema 10.
    pub fn lineage(&self, sweep: &str) -> Result<Vec<super::LineageRow>, StoreError> {
        if self.schema < 10 {
            return Ok(Vec::new());
        }
        self.run(
            sqlx::query_as::<_, (i64, i64, String, Option<i64>, Option<String>, Option<f64>)>(
                "SELECT member, generation, key, parent_member, parent_key, score FROM pbt_lineage
                 WHERE sweep = ? ORDER BY member, generation",
            )
            .bind(sweep)
            .fetch_all(&self.pool),
        )
        .map(|rows| {
            rows.into_iter()
                .map(
                    |(member, generation, key, parent_member, parent_key, score)| {
                        super::LineageRow {
                            member: member as usize,
                            generation: generation as usize,
                            key,
                            parent: parent_member.zip(parent_key).map(|(m, k)| (m as usize, k)),
                            score,
                        }
                    },
                )
                .collect()
        })
    }

    /// Every paused job of the store, in any sweep or none (a PBT segment is out of its
    /// sweep's list between a run's start and its first decision): key → (episodes, env
    /// steps) reached. None before schema 9.
    pub fn all_pauses(&self) -> Result<std::collections::BTreeMap<String, (u64, u64)>, StoreError> {
        if self.schema < 9 {
            return Ok(Default::default());
        }
        self.run(
            sqlx::query_as::<_, (String, i64, i64)>(
                "SELECT p.job, p.episodes, p.env_steps FROM pauses p
                 JOIN jobs j ON j.key = p.job WHERE j.status = 'pending'",
            )
            .fetch_all(&self.pool),
        )
        .map(|rows| {
            rows.into_iter()
                .map(|(k, e, s)| (k, (e as u64, s as u64)))
                .collect()
        })
    }

    /// Names of the sweeps in the store, oldest first.
    pub fn sweeps(&self) -> Result<Vec<String>, StoreError> {
        self.run(
            sqlx::query("SELECT name FROM sweeps ORDER BY created_at, name").fetch_all(&self.pool),
        )
        .map(|rows| rows.iter().map(|r| r.get(0)).collect())
    }

    /// Every job of `sweep` in manifest order, with progress and summary.
    pub fn jobs(&self, sweep: &str) -> Result<Vec<JobRow>, StoreError> {
        let rows = self.run(
                sqlx::query(sqlx::AssertSqlSafe(format!(
                    "SELECT j.key, s.variant, s.axes, j.algorithm, j.env, j.difficulty, j.arms, j.seed, j.status,
                            j.attempts, j.error, j.started_at, j.finished_at,
                            -- A done job's counts are in its row; only the others' are counted.
                            CASE WHEN j.status = 'done' AND j.episodes IS NOT NULL THEN j.env_steps
                                 ELSE (SELECT COALESCE(MAX(e.env_steps), 0) FROM episodes e WHERE e.job = j.key) END,
                            CASE WHEN j.status = 'done' AND j.episodes IS NOT NULL THEN j.episodes
                                 ELSE (SELECT COUNT(*) FROM episodes e WHERE e.job = j.key) END,
                            m.last100_mean, m.last100_var, m.success_rate, m.collision_rate, m.episodes,
                            m.env_steps, m.eval_steps, m.wall_seconds, {best}, j.heartbeat
                     FROM jobs j JOIN sweep_jobs s ON s.key = j.key LEFT JOIN summaries m ON m.job = j.key
                     WHERE s.sweep = ? ORDER BY s.position",
                    // Stores before schema 5 lack the column; their best windows are
                    // computed from the episodes below.
                    best = if self.schema >= 5 {
                        "m.best100_success"
                    } else {
                        "NULL"
                    }
                )))
                .bind(sweep)
                .fetch_all(&self.pool),
            )?;
        // A store of schema < 5 (read as it is): one pass over the sweep's episodes, a
        // sliding count of goals per job (SQLite has no lateral joins, so not a subquery
        // per job). Migration 5 stores the same number with each summary.
        let computed: std::collections::HashMap<String, f64> = if self.schema >= 5 {
            Default::default()
        } else {
            self.run(
                sqlx::query_as::<_, (String, f64)>(
                    "SELECT job, MAX(goals) * 1.0 / MIN(?2, MAX(n)) FROM (
                         SELECT e.job, e.episode,
                                SUM(e.outcome = 'goal') OVER (PARTITION BY e.job ORDER BY e.episode
                                    ROWS BETWEEN ?2 - 1 PRECEDING AND CURRENT ROW) AS goals,
                                COUNT(*) OVER (PARTITION BY e.job) AS n
                         FROM episodes e JOIN sweep_jobs s ON s.key = e.job WHERE s.sweep = ?1)
                     WHERE episode >= MIN(?2, n) - 1 GROUP BY job",
                )
                .bind(sweep)
                .bind(SUCCESS_WINDOW)
                .fetch_all(&self.pool),
            )?
            .into_iter()
            .collect()
        };
        // Variant labels from the stored manifest, read leniently: an older manifest
        // without them, or one that no longer parses, just has none.
        let labels: std::collections::HashMap<String, String> = self
            .manifest(sweep)?
            .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok())
            .and_then(|m| m.get("variants").and_then(|v| v.as_array()).cloned())
            .unwrap_or_default()
            .iter()
            .filter_map(|v| {
                Some((
                    v.get("name")?.as_str()?.to_string(),
                    v.get("label")?.as_str()?.to_string(),
                ))
            })
            .collect();
        Ok(rows
            .iter()
            .map(|r| {
                let axes: String = r.get(2);
                let key: String = r.get(0);
                let summary = r.get::<Option<f64>, _>(15).map(|last100_mean| Summary {
                    last100_mean,
                    last100_var: r.get(16),
                    success_rate: r.get(17),
                    collision_rate: r.get(18),
                    episodes: r.get::<i64, _>(19) as u64,
                    env_steps: r.get::<i64, _>(20) as u64,
                    eval_steps: r.get::<i64, _>(21) as u64,
                    wall_seconds: r.get(22),
                    best100_success: r
                        .get::<Option<f64>, _>(23)
                        .or_else(|| computed.get(&key).copied())
                        .unwrap_or(f64::NAN),
                });
                let variant: Option<String> = r.get(1);
                JobRow {
                    key,
                    variant_label: variant.as_ref().and_then(|v| labels.get(v).cloned()),
                    variant,
                    axes: serde_json::from_str(&axes).unwrap_or_default(),
                    algorithm: r.get(3),
                    env: r.get(4),
                    difficulty: r.get(5),
                    arms: r.get(6),
                    seed: r.get(7),
                    status: r.get(8),
                    attempts: r.get(9),
                    error: r.get(10),
                    started_at: r.get(11),
                    finished_at: r.get(12),
                    env_steps: r.get(13),
                    episodes: r.get(14),
                    summary,
                    heartbeat: r.get(24),
                }
            })
            .collect())
    }
}
