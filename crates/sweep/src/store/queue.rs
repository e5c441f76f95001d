//! The job queue: registering a sweep, claiming jobs under leases (owner and heartbeat),
//! giving them back, failing them, and counting them.

use super::{Store, StoreError, now, owner_is_gone, text_hash};
use crate::algo::RunConfig;
use crate::env::EnvConfig;
use crate::manifest::{Job, Manifest};
use crate::search::BudgetUnit;
use crate::shard::{Partition, Shard};
use rayon::prelude::*;
use sqlx::{Row, Sqlite, Transaction};
use std::time::Duration;

/// Jobs of a sweep by status.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct JobCounts {
    /// Not started, or released after an interruption.
    pub pending: u64,
    /// Claimed by a live (or not yet known dead) process.
    pub running: u64,
    /// Finished with a summary.
    pub done: u64,
    /// Failed with a stored reason.
    pub failed: u64,
}

/// A job handed out by [`Store::claim`].
#[derive(Debug, Clone)]
pub struct Claim {
    /// The job key.
    pub key: String,
    /// Its resolved config.
    pub config: RunConfig,
    /// Attempts so far, this one included.
    pub attempts: i64,
    /// For a search's trial: the budget its rung allows, where it pauses
    /// ([`Store::pause`]) instead of running on to its config's budget.
    pub stop_after: Option<(BudgetUnit, u64)>,
    /// For a PBT segment that starts from another member's weights: that member's
    /// segment. Such a job only ever continues from its checkpoint (copied from the
    /// parent's when its generation was decided); without one it fails, never starts
    /// afresh.
    pub continues: Option<String>,
}

/// One member's generation in a PBT sweep's lineage (`pbt_lineage`).
#[derive(Debug, Clone, PartialEq)]
pub struct LineageRow {
    /// The member.
    pub member: usize,
    /// The generation.
    pub generation: usize,
    /// The segment (job) it trained in.
    pub key: String,
    /// The member and segment it copied at the generation's start, if it did.
    pub parent: Option<(usize, String)>,
    /// Its score at the generation's end, once decided.
    pub score: Option<f64>,
}

/// Jobs per INSERT statement of [`Store::register`]: 8 parameters each, well below
/// SQLite's limit of 32,766 per statement.
pub(super) const REGISTER_BATCH: usize = 500;

/// A count shard as `position % modulus = remainder`, for SQL; `(1, 0)` (every job) for the
/// whole sweep or a hash shard, which is filtered after the query.
pub(super) fn position_filter(shard: Option<Shard>) -> (i64, i64) {
    match shard {
        // Positions are below 2^63, so a modulus beyond it leaves them as they are, and an
        // index beyond it matches none.
        Some(s) if s.by == Partition::Count => (
            i64::try_from(s.count).unwrap_or(i64::MAX),
            i64::try_from(s.index).unwrap_or(-1),
        ),
        _ => (1, 0),
    }
}

/// A job's `jobs` and `sweep_jobs` columns, serialised for [`Store::register`].
pub(super) struct RegisteredJob<'a> {
    key: &'a str,
    algorithm: &'static str,
    env: &'static str,
    difficulty: Option<&'static str>,
    arms: Option<String>,
    seed: i64,
    config: String,
    position: i64,
    variant: &'a Option<String>,
    axes: String,
}

impl<'a> RegisteredJob<'a> {
    pub(super) fn of(position: usize, job: &'a Job) -> Self {
        let (env, difficulty) = match &job.config.env {
            EnvConfig::Auv(auv) => ("auv", Some(auv.difficulty.as_str())),
            EnvConfig::Pendulum(_) => ("pendulum", None),
        };
        RegisteredJob {
            key: &job.key,
            algorithm: job.config.algorithm.as_str(),
            env,
            difficulty,
            arms: (job.config.algorithm == crate::algo::Algorithm::Appo)
                .then(|| serde_json::to_value(&job.config.appo.arms).expect("serialises"))
                .map(|v| {
                    v.as_str()
                        .map(String::from)
                        .unwrap_or_else(|| v.to_string())
                }),
            seed: job.config.seed as i64,
            config: serde_json::to_string(&job.config).expect("configs serialise"),
            position: position as i64,
            variant: &job.variant,
            axes: serde_json::to_string(&job.axes).expect("serialises"),
        }
    }
}

/// Jobs in no sweep, in key order.
pub(super) const ORPHAN_JOBS: &str =
    "SELECT key FROM jobs WHERE key NOT IN (SELECT key FROM sweep_jobs) ORDER BY key";

pub(super) async fn discard_partial(
    tx: &mut Transaction<'_, Sqlite>,
    key: &str,
) -> Result<(), sqlx::Error> {
    for statement in [
        "DELETE FROM episodes WHERE job = ?",
        "DELETE FROM evaluations WHERE job = ?",
        "DELETE FROM bandit_pulls WHERE job = ?",
        "DELETE FROM updates WHERE job = ?",
        "DELETE FROM summaries WHERE job = ?",
        "DELETE FROM trajectories WHERE job = ?",
        "DELETE FROM policies WHERE job = ?",
        "DELETE FROM held_out_episodes WHERE job = ?",
        "DELETE FROM pauses WHERE job = ?",
    ] {
        sqlx::query(statement).bind(key).execute(&mut **tx).await?;
    }
    Ok(())
}

impl Store {
    /// Records a sweep and its jobs (existing jobs — same key — are kept as they are, with
    /// their results; the sweep's job list becomes exactly `jobs`).
    pub fn register(
        &self,
        manifest: &Manifest,
        text: &str,
        jobs: &[Job],
    ) -> Result<(), StoreError> {
        self.run(async {
            let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
            sqlx::query(
                "INSERT INTO sweeps (name, description, manifest, manifest_hash, created_at)
                 VALUES (?, ?, ?, ?, datetime('now'))
                 ON CONFLICT(name) DO UPDATE SET description = excluded.description,
                     manifest = excluded.manifest, manifest_hash = excluded.manifest_hash",
            )
            .bind(&manifest.name)
            .bind(&manifest.description)
            .bind(text)
            .bind(text_hash(text))
            .execute(&mut *tx)
            .await?;
            // The sweep's job list is the manifest's current expansion; jobs it no longer
            // names keep their rows but leave the sweep.
            sqlx::query("DELETE FROM sweep_jobs WHERE sweep = ?").bind(&manifest.name).execute(&mut *tx).await?;
            // Rows serialised on the rayon pool, then inserted a few hundred per statement:
            // one statement per row made registering 100,000 jobs take 10 s.
            let mut rows: Vec<RegisteredJob> = jobs
                .par_iter()
                .enumerate()
                .map(|(position, job)| RegisteredJob::of(position, job))
                .collect();
            // In key order, so that the key indexes grow at their end instead of taking
            // inserts all over (a job key is a hash): 100,000 jobs in hash order spent
            // most of their time moving through and re-reading index pages.
            rows.par_sort_unstable_by(|a, b| a.key.cmp(b.key));
            for chunk in rows.chunks(REGISTER_BATCH) {
                let mut insert = sqlx::QueryBuilder::<Sqlite>::new(
                    "INSERT INTO jobs (key, algorithm, env, difficulty, arms, seed, config, farm_version) ",
                );
                insert.push_values(chunk, |mut row, job| {
                    row.push_bind(job.key)
                        .push_bind(job.algorithm)
                        .push_bind(job.env)
                        .push_bind(job.difficulty)
                        .push_bind(&job.arms)
                        .push_bind(job.seed)
                        .push_bind(&job.config)
                        .push_bind(env!("CARGO_PKG_VERSION"));
                });
                // A job not done here (or done under other numerics, so to be recomputed)
                // runs from the config of today's expansion: a key hashes only the sections
                // its algorithm reads, so an older farm's text of the others (a renamed
                // APPO field in a SAC job) may no longer parse. A done job keeps the text
                // that made its results.
                insert.push(" ON CONFLICT(key) DO UPDATE SET config = excluded.config WHERE jobs.status <> 'done' OR COALESCE(jobs.numerics, 1) <> ");
                insert.push_bind(crate::NUMERICS_REVISION as i64);
                insert.build().execute(&mut *tx).await?;
                let mut member = sqlx::QueryBuilder::<Sqlite>::new(
                    "INSERT INTO sweep_jobs (sweep, key, position, variant, axes) ",
                );
                member.push_values(chunk, |mut row, job| {
                    row.push_bind(&manifest.name)
                        .push_bind(job.key)
                        .push_bind(job.position)
                        .push_bind(job.variant)
                        .push_bind(&job.axes);
                });
                member.push(
                    " ON CONFLICT(sweep, key) DO UPDATE SET position = excluded.position,
                         variant = excluded.variant, axes = excluded.axes",
                );
                member.build().execute(&mut *tx).await?;
            }
            tx.commit().await
        })
    }

    /// Takes the next job of `sweep` (of `shard`'s jobs only, if given) for this process:
    /// a pending one, else one whose owner is gone (stale heartbeat, or a dead process on
    /// this host), else — with `retry_failed` — a failed one. Partial rows of earlier
    /// attempts are deleted in the same transaction.
    pub fn claim(
        &self,
        sweep: &str,
        shard: Option<Shard>,
        stale_after: Duration,
        retry_failed: bool,
    ) -> Result<Option<Claim>, StoreError> {
        let claimed = self.run(async {
                let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
                let in_shard =
                    |key: &String, position: i64| shard.is_none_or(|s| s.contains(key, position as u64));
                // Pending jobs in manifest order, from just after this handle's last claim
                // (a page at a time, so a claim reads a few rows, not the whole sweep),
                // then from the start (a job released back to pending behind the cursor).
                let by_position = position_filter(shard);
                let cursor = self.claim_cursor.lock().expect("not poisoned").get(sweep).copied();
                let deferred = self.deferred.lock().expect("not poisoned").clone();
                let mut pick: Option<(String, i64)> = None;
                'scan: for start in [cursor, None] {
                    let mut after = start.unwrap_or(-1);
                    loop {
                        let page = sqlx::query(
                            "SELECT j.key, s.position FROM sweep_jobs s JOIN jobs j ON j.key = s.key
                             WHERE s.sweep = ? AND s.position > ? AND j.status = 'pending'
                                 AND s.position % ? = ?
                                 AND NOT EXISTS (SELECT 1 FROM pauses p JOIN trial_budgets t
                                     ON t.key = p.job AND t.sweep = s.sweep WHERE p.job = j.key
                                     AND (CASE t.unit WHEN 'episodes' THEN p.episodes ELSE p.env_steps END) >= t.budget)
                             ORDER BY s.position LIMIT 256",
                        )
                        .bind(sweep)
                        .bind(after)
                        .bind(by_position.0)
                        .bind(by_position.1)
                        .fetch_all(&mut *tx)
                        .await?;
                        for row in &page {
                            let (key, position): (String, i64) = (row.get(0), row.get(1));
                            if in_shard(&key, position) && !deferred.contains(&key) {
                                pick = Some((key, position));
                                break 'scan;
                            }
                            after = position;
                        }
                        if page.len() < 256 {
                            break;
                        }
                    }
                    if start.is_none() {
                        break;
                    }
                }
                if pick.is_none() {
                    // No pending job: a running one whose owner is gone, or a failed one.
                    let rows = sqlx::query(
                        "SELECT j.key, j.status, j.owner, j.heartbeat, s.position FROM jobs j
                         JOIN sweep_jobs s ON s.key = j.key
                         WHERE s.sweep = ? AND j.status IN ('running', 'failed') ORDER BY s.position",
                    )
                    .bind(sweep)
                    .fetch_all(&mut *tx)
                    .await?;
                    let stale_before = now() - stale_after.as_secs_f64();
                    let mut failed = None;
                    for row in &rows {
                        let (key, status): (String, String) = (row.get(0), row.get(1));
                        let (owner, heartbeat): (Option<String>, Option<f64>) = (row.get(2), row.get(3));
                        let position: i64 = row.get(4);
                        if !in_shard(&key, position) || deferred.contains(&key) {
                            continue;
                        }
                        let taken_back = status == "running"
                            && owner.as_deref() != Some(self.owner.as_str())
                            && (heartbeat.is_none_or(|h| h < stale_before)
                                || owner.as_deref().is_none_or(owner_is_gone));
                        if taken_back {
                            pick = Some((key, position));
                            break;
                        }
                        if retry_failed && status == "failed" && failed.is_none() {
                            failed = Some((key, position));
                        }
                    }
                    pick = pick.or(failed);
                }
                let Some((key, position)) = pick else {
                    tx.commit().await?;
                    return Ok(None);
                };
                self.claim_cursor
                    .lock()
                    .expect("not poisoned")
                    .insert(sweep.to_string(), position);
                let key = key.clone();
                discard_partial(&mut tx, &key).await?;
                let row = sqlx::query(
                    "UPDATE jobs SET status = 'running', owner = ?, heartbeat = ?, started_at = ?,
                         attempts = attempts + 1, error = NULL, finished_at = NULL
                     WHERE key = ? RETURNING config, attempts",
                )
                .bind(&self.owner)
                .bind(now())
                .bind(now())
                .bind(&key)
                .fetch_one(&mut *tx)
                .await?;
                let (config, attempts): (String, i64) = (row.get(0), row.get(1));
                let stop_after: Option<(String, i64)> =
                    sqlx::query_as("SELECT unit, budget FROM trial_budgets WHERE sweep = ? AND key = ?")
                        .bind(sweep)
                        .bind(&key)
                        .fetch_optional(&mut *tx)
                        .await?;
                let continues: Option<String> = if self.schema >= 10 {
                    sqlx::query_scalar(
                        "SELECT parent_key FROM pbt_lineage WHERE sweep = ? AND key = ? AND parent_key IS NOT NULL LIMIT 1",
                    )
                    .bind(sweep)
                    .bind(&key)
                    .fetch_optional(&mut *tx)
                    .await?
                } else {
                    None
                };
                tx.commit().await?;
                Ok(Some((key, config, attempts, stop_after, continues)))
            })?;
        claimed
            .map(|(key, config, attempts, stop_after, continues)| {
                let config: RunConfig =
                    serde_json::from_str(&config).map_err(|e| StoreError::Other {
                        path: self.path.clone(),
                        message: format!("job {key}: stored config does not parse: {e}"),
                    })?;
                let stop_after = stop_after.map(|(unit, budget)| {
                    let unit = if unit == "env_steps" {
                        BudgetUnit::EnvSteps
                    } else {
                        BudgetUnit::Episodes
                    };
                    (unit, budget as u64)
                });
                Ok(Claim {
                    key,
                    config,
                    attempts,
                    stop_after,
                    continues,
                })
            })
            .transpose()
    }

    /// Marks `keys` (running here) as alive now.
    pub fn heartbeat(&self, keys: &[String]) -> Result<(), StoreError> {
        self.run(async {
            let mut tx = self.pool.begin().await?;
            for key in keys {
                sqlx::query("UPDATE jobs SET heartbeat = ? WHERE key = ? AND owner = ?")
                    .bind(now())
                    .bind(key)
                    .bind(&self.owner)
                    .execute(&mut *tx)
                    .await?;
            }
            tx.commit().await
        })
    }

    /// Marks a job failed with its reason (its partial rows stay, for diagnosis, until a
    /// retry claims it).
    pub fn fail(&self, key: &str, error: &str) -> Result<(), StoreError> {
        self.run(
                sqlx::query("UPDATE jobs SET status = 'failed', error = ?, finished_at = ?, owner = NULL WHERE key = ?")
                    .bind(error)
                    .bind(now())
                    .bind(key)
                    .execute(&self.pool),
            )
            .map(|_| ())
    }

    /// Gives an interrupted job back: pending again, its partial rows deleted.
    pub fn release(&self, key: &str) -> Result<(), StoreError> {
        // The released job is pending again behind the cursors: claims start over.
        self.claim_cursor.lock().expect("not poisoned").clear();
        self.run(async {
            let mut tx = self.pool.begin().await?;
            discard_partial(&mut tx, key).await?;
            sqlx::query(
                "UPDATE jobs SET status = 'pending', owner = NULL, heartbeat = NULL WHERE key = ?",
            )
            .bind(key)
            .execute(&mut *tx)
            .await?;
            tx.commit().await
        })
    }

    /// Pauses a search's trial that used the budget its rung allows: pending again, its
    /// rows kept (the rung's score is read from them), how far it got recorded; its
    /// checkpoint at that point is where it continues if promoted. Not claimed again
    /// while its sweep's budget for it is no larger.
    pub fn pause(&self, key: &str, episodes: u64, env_steps: u64) -> Result<(), StoreError> {
        self.run(async {
            let mut tx = self.pool.begin().await?;
            sqlx::query(
                "UPDATE jobs SET status = 'pending', owner = NULL, heartbeat = NULL WHERE key = ?",
            )
            .bind(key)
            .execute(&mut *tx)
            .await?;
            sqlx::query(
                "INSERT OR REPLACE INTO pauses (job, episodes, env_steps) VALUES (?, ?, ?)",
            )
            .bind(key)
            .bind(episodes as i64)
            .bind(env_steps as i64)
            .execute(&mut *tx)
            .await?;
            tx.commit().await
        })
    }

    /// Sets the budget each listed trial of search `sweep` may run to (in `unit`), in one
    /// transaction.
    pub fn set_trial_budgets(
        &self,
        sweep: &str,
        unit: BudgetUnit,
        budgets: &[(String, u64)],
    ) -> Result<(), StoreError> {
        self.run(async {
            let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
            for (key, budget) in budgets {
                sqlx::query(
                    "INSERT INTO trial_budgets (sweep, key, unit, budget) VALUES (?, ?, ?, ?)
                     ON CONFLICT(sweep, key) DO UPDATE SET unit = excluded.unit, budget = excluded.budget",
                )
                .bind(sweep)
                .bind(key)
                .bind(unit.as_str())
                .bind(*budget as i64)
                .execute(&mut *tx)
                .await?;
            }
            tx.commit().await
        })
    }

    /// Writes PBT sweep `sweep`'s lineage as decided now, replacing what was there: a
    /// row per member and generation opened.
    pub fn set_lineage(&self, sweep: &str, rows: &[LineageRow]) -> Result<(), StoreError> {
        self.run(async {
            let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
            sqlx::query("DELETE FROM pbt_lineage WHERE sweep = ?")
                .bind(sweep)
                .execute(&mut *tx)
                .await?;
            for row in rows {
                sqlx::query(
                    "INSERT INTO pbt_lineage (sweep, member, generation, key, parent_member, parent_key, score)
                     VALUES (?, ?, ?, ?, ?, ?, ?)",
                )
                .bind(sweep)
                .bind(row.member as i64)
                .bind(row.generation as i64)
                .bind(&row.key)
                .bind(row.parent.as_ref().map(|p| p.0 as i64))
                .bind(row.parent.as_ref().map(|p| p.1.clone()))
                .bind(row.score)
                .execute(&mut *tx)
                .await?;
            }
            tx.commit().await
        })
    }

    /// Gives back a job this process cannot run (it needs more memory than the process
    /// may take): pending again, the claim's attempt undone, `reason` kept for `farm
    /// status`, and never claimed again by this store handle — a machine where it fits
    /// runs it; a claim there clears the reason.
    pub fn defer(&self, key: &str, reason: &str) -> Result<(), StoreError> {
        self.deferred
            .lock()
            .expect("not poisoned")
            .insert(key.to_string());
        self.run(async {
            let mut tx = self.pool.begin().await?;
            discard_partial(&mut tx, key).await?;
            sqlx::query(
                "UPDATE jobs SET status = 'pending', owner = NULL, heartbeat = NULL, started_at = NULL,
                     attempts = MAX(attempts - 1, 0), error = ? WHERE key = ?",
            )
            .bind(reason)
            .bind(key)
            .execute(&mut *tx)
            .await?;
            tx.commit().await
        })
    }

    /// The done jobs of `sweep` computed by another numerics revision than this farm's
    /// ([`crate::NUMERICS_REVISION`]), with theirs (1 for jobs stored before schema 6
    /// recorded it), in key order.
    pub fn stale_jobs(&self, sweep: &str) -> Result<Vec<(String, u32)>, StoreError> {
        let query = if self.schema >= 6 {
            "SELECT j.key, COALESCE(j.numerics, 1) FROM jobs j JOIN sweep_jobs s ON s.key = j.key
             WHERE s.sweep = ? AND j.status = 'done' AND COALESCE(j.numerics, 1) != ? ORDER BY j.key"
        } else {
            "SELECT j.key, 1 FROM jobs j JOIN sweep_jobs s ON s.key = j.key
             WHERE s.sweep = ? AND j.status = 'done' AND ? IS NOT NULL ORDER BY j.key"
        };
        self.run(
            sqlx::query_as::<_, (String, i64)>(query)
                .bind(sweep)
                .bind(crate::NUMERICS_REVISION as i64)
                .fetch_all(&self.pool),
        )
        .map(|rows| rows.into_iter().map(|(k, r)| (k, r as u32)).collect())
    }

    /// The numerics revision job `key` was finished with (1 where the store predates
    /// schema 6 or the job finished before it), or `None` if it is not done.
    pub fn job_numerics(&self, key: &str) -> Result<Option<u32>, StoreError> {
        let query = if self.schema >= 6 {
            "SELECT COALESCE(numerics, 1) FROM jobs WHERE key = ? AND status = 'done'"
        } else {
            "SELECT 1 FROM jobs WHERE key = ? AND status = 'done'"
        };
        self.run(
            sqlx::query_scalar::<_, i64>(query)
                .bind(key)
                .fetch_optional(&self.pool),
        )
        .map(|r| r.map(|r| r as u32))
    }

    /// Keys of the jobs that belong to no sweep (left when a manifest was edited: rows are
    /// kept by design until `farm gc`), in key order.
    pub fn orphan_jobs(&self) -> Result<Vec<String>, StoreError> {
        self.run(sqlx::query_scalar::<_, String>(ORPHAN_JOBS).fetch_all(&self.pool))
    }

    /// Deletes the jobs that belong to no sweep, with every row they have, in one
    /// transaction (a job a sweep takes up meanwhile is kept). Returns the keys removed.
    pub fn remove_orphan_jobs(&self) -> Result<Vec<String>, StoreError> {
        self.run(async {
            let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
            let keys: Vec<String> = sqlx::query_scalar(ORPHAN_JOBS).fetch_all(&mut *tx).await?;
            for key in &keys {
                discard_partial(&mut tx, key).await?;
                sqlx::query("DELETE FROM jobs WHERE key = ?")
                    .bind(key)
                    .execute(&mut *tx)
                    .await?;
            }
            tx.commit().await?;
            Ok(keys)
        })
    }

    /// Makes the stale jobs of `sweep` ([`Store::stale_jobs`]) pending again, their rows
    /// deleted, so that `farm run` recomputes them with this farm's numerics. Returns how
    /// many. One transaction: all of them or none.
    pub fn reset_stale(&self, sweep: &str) -> Result<usize, StoreError> {
        let stale = self.stale_jobs(sweep)?;
        self.run(async {
                let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
                for (key, _) in &stale {
                    discard_partial(&mut tx, key).await?;
                    sqlx::query(
                        "UPDATE jobs SET status = 'pending', owner = NULL, heartbeat = NULL, error = NULL,
                             started_at = NULL, finished_at = NULL, env_steps = NULL, episodes = NULL,
                             numerics = NULL, attempts = 0
                         WHERE key = ?",
                    )
                    .bind(key)
                    .execute(&mut *tx)
                    .await?;
                }
                tx.commit().await
            })?;
        Ok(stale.len())
    }

    /// Jobs of `sweep` (of `shard`'s only, if given) by status.
    pub fn counts(&self, sweep: &str, shard: Option<Shard>) -> Result<JobCounts, StoreError> {
        let mut counts = JobCounts::default();
        let mut add = |status: &str, n: u64| match status {
            "pending" => counts.pending += n,
            "running" => counts.running += n,
            "done" => counts.done += n,
            _ => counts.failed += n,
        };
        if let Some(shard) = shard.filter(|s| s.by == Partition::Hash) {
            // A hash shard is a function of the key SQLite cannot compute: every row.
            let rows = self.run(
                    sqlx::query(
                        "SELECT j.key, j.status FROM jobs j JOIN sweep_jobs s ON s.key = j.key WHERE s.sweep = ?",
                    )
                    .bind(sweep)
                    .fetch_all(&self.pool),
                )?;
            for row in rows {
                let (key, status): (String, String) = (row.get(0), row.get(1));
                if shard.contains(&key, 0) {
                    add(&status, 1);
                }
            }
            return Ok(counts);
        }
        // The whole sweep or a count shard: counted by SQLite (100,000 rows through the
        // driver took a second).
        let by_position = position_filter(shard);
        let rows = self.run(
            sqlx::query(
                "SELECT j.status, count(*) FROM jobs j JOIN sweep_jobs s ON s.key = j.key
                     WHERE s.sweep = ? AND s.position % ? = ? GROUP BY j.status",
            )
            .bind(sweep)
            .bind(by_position.0)
            .bind(by_position.1)
            .fetch_all(&self.pool),
        )?;
        for row in rows {
            let (status, n): (String, i64) = (row.get(0), row.get(1));
            add(&status, n as u64);
        }
        Ok(counts)
    }

    /// How many of `keys` are pending jobs of `sweep` (of `shard`'s only, if given): the
    /// trials a search stopped for good stay pending in the store, and a count of what is
    /// left to run leaves them out.
    pub fn pending_among(
        &self,
        sweep: &str,
        shard: Option<Shard>,
        keys: &std::collections::BTreeSet<String>,
    ) -> Result<u64, StoreError> {
        if keys.is_empty() {
            return Ok(0);
        }
        let rows = self.run(
            sqlx::query_as::<_, (String, i64)>(
                "SELECT j.key, s.position FROM jobs j JOIN sweep_jobs s ON s.key = j.key
                     WHERE s.sweep = ? AND j.status = 'pending'",
            )
            .bind(sweep)
            .fetch_all(&self.pool),
        )?;
        Ok(rows
            .iter()
            .filter(|(key, position)| {
                keys.contains(key) && shard.is_none_or(|s| s.contains(key, *position as u64))
            })
            .count() as u64)
    }

    /// Rewrites a running job's owner and heartbeat, to stage a dead or silent owner in
    /// tests of the recovery rules (`tests/store.rs`); compiled only with the `test-hooks`
    /// feature, which the root package's tests turn on.
    #[cfg(feature = "test-hooks")]
    pub fn stage_owner_for_tests(
        &self,
        key: &str,
        owner: &str,
        heartbeat: f64,
    ) -> Result<(), StoreError> {
        self.run(
            sqlx::query("UPDATE jobs SET owner = ?, heartbeat = ? WHERE key = ?")
                .bind(owner)
                .bind(heartbeat)
                .bind(key)
                .execute(&self.pool),
        )
        .map(|_| ())
    }

    /// (status, attempts, error) of a job.
    pub fn job_status(
        &self,
        key: &str,
    ) -> Result<Option<(String, i64, Option<String>)>, StoreError> {
        self.run(
            sqlx::query("SELECT status, attempts, error FROM jobs WHERE key = ?")
                .bind(key)
                .fetch_optional(&self.pool),
        )
        .map(|row| row.map(|r| (r.get(0), r.get(1), r.get(2))))
    }

    /// The status of every job in the store, by key, in one query (`farm plan --db` of
    /// 100,000 jobs made one query per job).
    pub fn statuses(&self) -> Result<std::collections::HashMap<String, String>, StoreError> {
        self.run(
            sqlx::query_as::<_, (String, String)>("SELECT key, status FROM jobs")
                .fetch_all(&self.pool),
        )
        .map(|rows| rows.into_iter().collect())
    }
}
