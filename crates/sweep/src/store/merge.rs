//! Folding one store into another (`farm merge`), all or nothing.

use super::queue::discard_partial;
use super::{Store, StoreError};
use sqlx::{Row, Sqlite, Transaction};
use std::path::Path;

/// What [`Store::merge_from`] did, job by job.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MergeStats {
    /// Jobs new to the target store.
    pub added: u64,
    /// Jobs done in the source and not in the target, whose results were taken.
    pub completed: u64,
    /// Jobs done in both, or search trials paused at the same point in both, with
    /// identical results (nothing to do).
    pub identical: u64,
    /// Search trials the source has paused further along than the target (or the target
    /// has not started), whose rows and pause were taken: a trial's rows up to a pause
    /// are the first rows of its straight run, so the one further along holds the other.
    pub advanced: u64,
    /// Jobs the source has not finished, left as the target has them.
    pub unfinished: u64,
}

/// The tables holding a job's results, keyed by `job`.
pub(super) const RESULT_TABLES: [&str; 7] = [
    "episodes",
    "evaluations",
    "bandit_pulls",
    "updates",
    "trajectories",
    "summaries",
    "policies",
];

/// The merge proper, on a connection with the source attached as `source`: every sweep
/// of the source, or only those named in `only` and their jobs. The outer error is
/// SQLite's; the inner one a conflict (the transaction is rolled back).
pub(super) async fn merge_attached(
    conn: &mut sqlx::SqliteConnection,
    only: &[String],
) -> Result<Result<MergeStats, String>, sqlx::Error> {
    use sqlx::Connection;
    let mut tx = conn.begin_with("BEGIN IMMEDIATE").await?;
    // The sweeps taken, as a table the queries below read (temporary: this connection's).
    sqlx::query("CREATE TEMP TABLE IF NOT EXISTS merged_sweeps (name TEXT PRIMARY KEY)")
        .execute(&mut *tx)
        .await?;
    sqlx::query("DELETE FROM temp.merged_sweeps")
        .execute(&mut *tx)
        .await?;
    if only.is_empty() {
        sqlx::query("INSERT INTO temp.merged_sweeps SELECT name FROM source.sweeps")
            .execute(&mut *tx)
            .await?;
    }
    for name in only {
        let known: Option<String> =
            sqlx::query_scalar("SELECT name FROM source.sweeps WHERE name = ?")
                .bind(name)
                .fetch_optional(&mut *tx)
                .await?;
        if known.is_none() {
            return Ok(Err(format!("it has no sweep `{name}`")));
        }
        sqlx::query("INSERT OR IGNORE INTO temp.merged_sweeps VALUES (?)")
            .bind(name)
            .execute(&mut *tx)
            .await?;
    }
    let sweeps = sqlx::query(
        "SELECT s.name, s.manifest_hash, m.manifest_hash FROM source.sweeps s
         LEFT JOIN main.sweeps m ON m.name = s.name
         WHERE s.name IN (SELECT name FROM temp.merged_sweeps)",
    )
    .fetch_all(&mut *tx)
    .await?;
    for row in &sweeps {
        let (name, theirs, ours): (String, String, Option<String>) =
            (row.get(0), row.get(1), row.get(2));
        match ours {
            None => {
                sqlx::query("INSERT INTO main.sweeps SELECT * FROM source.sweeps WHERE name = ?")
                    .bind(&name)
                    .execute(&mut *tx)
                    .await?;
            }
            Some(ours) if ours != theirs => {
                return Ok(Err(format!(
                    "sweep `{name}` was registered from different manifests (hash {theirs} there, {ours} here); merge shards of one manifest"
                )));
            }
            Some(_) => {}
        }
    }
    let mut stats = MergeStats::default();
    // A whole store brings its jobs in no sweep too (a manifest edited since); a choice of
    // sweeps brings their jobs alone.
    let jobs_taken = if only.is_empty() {
        ""
    } else {
        "WHERE s.key IN (SELECT key FROM source.sweep_jobs
                         WHERE sweep IN (SELECT name FROM temp.merged_sweeps))"
    };
    let jobs = sqlx::query(sqlx::AssertSqlSafe(format!(
        "SELECT s.key, s.status, m.status, sp.episodes, sp.env_steps, mp.episodes, mp.env_steps
         FROM source.jobs s LEFT JOIN main.jobs m ON m.key = s.key
         LEFT JOIN source.pauses sp ON sp.job = s.key LEFT JOIN main.pauses mp ON mp.job = s.key
         {jobs_taken} ORDER BY s.key"
    )))
    .fetch_all(&mut *tx)
    .await?;
    for row in &jobs {
        let (key, theirs, ours): (String, String, Option<String>) =
            (row.get(0), row.get(1), row.get(2));
        // A pause counts on a pending job only (a claim deletes it with the rows).
        let pause = |status: Option<&str>, episodes: usize, steps: usize| {
            let at: (Option<i64>, Option<i64>) = (row.get(episodes), row.get(steps));
            match (status, at) {
                (Some("pending"), (Some(e), Some(s))) => Some((e, s)),
                _ => None,
            }
        };
        let their_pause = pause(Some(theirs.as_str()), 3, 4);
        let our_pause = pause(ours.as_deref(), 5, 6);
        match (theirs.as_str(), ours.as_deref()) {
            (_, None) => {
                // A job the target has never seen: as the source has it if finished (done
                // or failed), else pending — a source's `running` owner means nothing here.
                sqlx::query("INSERT INTO main.jobs SELECT * FROM source.jobs WHERE key = ?")
                    .bind(&key)
                    .execute(&mut *tx)
                    .await?;
                if theirs == "done" {
                    copy_results(&mut tx, &key).await?;
                } else if theirs != "failed" {
                    sqlx::query(
                        "UPDATE main.jobs SET status = 'pending', owner = NULL, heartbeat = NULL WHERE key = ?",
                    )
                    .bind(&key)
                    .execute(&mut *tx)
                    .await?;
                    if their_pause.is_some() {
                        copy_pause(&mut tx, &key).await?;
                    }
                }
                stats.added += 1;
            }
            ("done", Some("done")) => {
                let (theirs, ours): (Option<i64>, Option<i64>) = sqlx::query_as(
                    "SELECT s.numerics, m.numerics FROM source.jobs s, main.jobs m
                     WHERE s.key = ?1 AND m.key = ?1",
                )
                .bind(&key)
                .fetch_one(&mut *tx)
                .await?;
                if theirs != ours {
                    let name = |r: Option<i64>| r.unwrap_or(1).to_string();
                    return Ok(Err(format!(
                        "job {key} is done in both stores under different numerics revisions ({} there, {} here): results of two numerics never share a key; recompute the older one (`farm run --recompute-stale`) before merging",
                        name(theirs),
                        name(ours)
                    )));
                }
                if let Some(table) = first_difference(&mut tx, &key).await? {
                    return Ok(Err(format!(
                        "job {key} is done in both stores with different results (table `{table}` differs); the two runs did not compute the same thing — check the farm versions and CPU types, then keep one store's copy"
                    )));
                }
                stats.identical += 1;
            }
            ("done", Some(_)) => {
                discard_partial(&mut tx, &key).await?;
                sqlx::query(
                    "UPDATE main.jobs SET (status, attempts, owner, heartbeat, error, started_at,
                         finished_at, env_steps, episodes, farm_version, numerics) =
                     (SELECT status, attempts, owner, heartbeat, error, started_at, finished_at,
                         env_steps, episodes, farm_version, numerics FROM source.jobs WHERE key = ?1)
                     WHERE key = ?1",
                )
                .bind(&key)
                .execute(&mut *tx)
                .await?;
                copy_results(&mut tx, &key).await?;
                stats.completed += 1;
            }
            ("pending", Some("pending")) if their_pause.is_some() => {
                let theirs = their_pause.expect("matched");
                match our_pause {
                    Some(ours) if ours == theirs => {
                        if let Some(table) = first_difference(&mut tx, &key).await? {
                            return Ok(Err(format!(
                                "search trial {key} is paused at the same point in both stores with different rows (table `{table}` differs); the two runs did not compute the same thing — check the farm versions and CPU types, then keep one store's copy"
                            )));
                        }
                        stats.identical += 1;
                    }
                    Some(ours) if ours.0 >= theirs.0 && ours.1 >= theirs.1 => stats.unfinished += 1,
                    _ => {
                        discard_partial(&mut tx, &key).await?;
                        copy_pause(&mut tx, &key).await?;
                        stats.advanced += 1;
                    }
                }
            }
            ("failed", Some("pending")) if our_pause.is_none() => {
                // The failure is news here (a search ranks a failed trial last, and its
                // rungs wait for it); its partial rows stay in the source, for diagnosis.
                discard_partial(&mut tx, &key).await?;
                sqlx::query(
                    "UPDATE main.jobs SET (status, attempts, error, started_at, finished_at) =
                     (SELECT status, attempts, error, started_at, finished_at FROM source.jobs
                      WHERE key = ?1) WHERE key = ?1",
                )
                .bind(&key)
                .execute(&mut *tx)
                .await?;
                stats.unfinished += 1;
            }
            _ => stats.unfinished += 1,
        }
    }
    if let Some(conflict) = merge_held_out(&mut tx, jobs_taken).await? {
        return Ok(Err(conflict));
    }
    // After the jobs, which the job lists reference.
    sqlx::query(
        "INSERT OR IGNORE INTO main.sweep_jobs SELECT * FROM source.sweep_jobs
         WHERE sweep IN (SELECT name FROM temp.merged_sweeps)",
    )
    .execute(&mut *tx)
    .await?;
    tx.commit().await?;
    Ok(Ok(stats))
}

/// Takes the source's held-out evaluations of the jobs merged (`jobs_taken` filters
/// `source.jobs s` as in [`merge_attached`]), after their results: an evaluation the
/// target lacks is copied, one both hold must be the same rows (else the conflict is
/// returned and the caller rolls back).
async fn merge_held_out(
    tx: &mut Transaction<'_, Sqlite>,
    jobs_taken: &str,
) -> Result<Option<String>, sqlx::Error> {
    let taken = format!(
        "SELECT * FROM source.held_out_episodes WHERE job IN (SELECT s.key FROM source.jobs s {jobs_taken})"
    );
    let conflict: Option<(String, i64)> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "WITH t AS ({taken}),
              both_hold AS (SELECT DISTINCT job, layout_seed FROM t
                            WHERE (job, layout_seed) IN
                                  (SELECT job, layout_seed FROM main.held_out_episodes))
         SELECT b.job, b.layout_seed FROM both_hold b
         WHERE EXISTS (SELECT episode, episode_return, outcome FROM t
                       WHERE t.job = b.job AND t.layout_seed = b.layout_seed
                       EXCEPT SELECT episode, episode_return, outcome FROM main.held_out_episodes m
                       WHERE m.job = b.job AND m.layout_seed = b.layout_seed)
            OR EXISTS (SELECT episode, episode_return, outcome FROM main.held_out_episodes m
                       WHERE m.job = b.job AND m.layout_seed = b.layout_seed
                       EXCEPT SELECT episode, episode_return, outcome FROM t
                       WHERE t.job = b.job AND t.layout_seed = b.layout_seed)
         ORDER BY b.job, b.layout_seed LIMIT 1"
    )))
    .fetch_optional(&mut **tx)
    .await?;
    if let Some((key, layout_seed)) = conflict {
        return Ok(Some(format!(
            "job {key} has a held-out evaluation on layout seed {layout_seed} in both stores, with different rows; evaluations are deterministic, so one of them is not this job's — remove it from one store (`DELETE FROM held_out_episodes WHERE job = '{key}'`) and evaluate again"
        )));
    }
    sqlx::query(sqlx::AssertSqlSafe(format!(
        "INSERT INTO main.held_out_episodes SELECT * FROM ({taken}) t
         WHERE (t.job, t.layout_seed) NOT IN (SELECT job, layout_seed FROM main.held_out_episodes)"
    )))
    .execute(&mut **tx)
    .await?;
    Ok(None)
}

/// Copies a paused search trial: its rows so far and how far it got (its job row, pending,
/// is the target's already).
async fn copy_pause(tx: &mut Transaction<'_, Sqlite>, key: &str) -> Result<(), sqlx::Error> {
    copy_results(tx, key).await?;
    sqlx::query("INSERT INTO main.pauses SELECT * FROM source.pauses WHERE job = ?")
        .bind(key)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

pub(super) async fn copy_results(
    tx: &mut Transaction<'_, Sqlite>,
    key: &str,
) -> Result<(), sqlx::Error> {
    for table in RESULT_TABLES {
        // Table names come from RESULT_TABLES, never from input.
        sqlx::query(sqlx::AssertSqlSafe(format!(
            "INSERT INTO main.{table} SELECT * FROM source.{table} WHERE job = ?"
        )))
        .bind(key)
        .execute(&mut **tx)
        .await?;
    }
    Ok(())
}

/// The first result table in which job `key`'s rows differ between the stores. Summaries
/// are compared without `wall_seconds`, which no two runs share.
pub(super) async fn first_difference(
    tx: &mut Transaction<'_, Sqlite>,
    key: &str,
) -> Result<Option<&'static str>, sqlx::Error> {
    for table in RESULT_TABLES {
        let columns = if table == "summaries" {
            "job, last100_mean, last100_var, success_rate, collision_rate, episodes, env_steps, eval_steps"
        } else {
            "*"
        };
        let differing: i64 = sqlx::query_scalar(sqlx::AssertSqlSafe(format!(
            "SELECT COUNT(*) FROM (
                 SELECT * FROM (SELECT {columns} FROM source.{table} WHERE job = ?1
                                EXCEPT SELECT {columns} FROM main.{table} WHERE job = ?1)
                 UNION ALL
                 SELECT * FROM (SELECT {columns} FROM main.{table} WHERE job = ?1
                                EXCEPT SELECT {columns} FROM source.{table} WHERE job = ?1))"
        )))
        .bind(key)
        .fetch_one(&mut **tx)
        .await?;
        if differing > 0 {
            return Ok(Some(table));
        }
    }
    Ok(None)
}

impl Store {
    /// Folds the store at `source` into this one, in one transaction: sweeps and their job
    /// lists are united, each job done in the source and not here is copied with all its
    /// rows, and each search trial paused further along there than here is taken with its
    /// rows so far (a shard's trials meet the others' at a rung this way). Idempotent: a job done in both is kept once, and must have the same
    /// results in both (wall-clock times aside), else nothing is merged and the error
    /// names the job. A sweep registered from different manifests in the two is refused.
    pub fn merge_from(&self, source: &Path) -> Result<MergeStats, StoreError> {
        self.merge_sweeps_from(source, &[])
    }

    /// [`Store::merge_from`] of the sweeps named in `only` (every sweep if empty) and
    /// their jobs: a store's sweeps moved into another without the rest.
    pub fn merge_sweeps_from(
        &self,
        source: &Path,
        only: &[String],
    ) -> Result<MergeStats, StoreError> {
        if !source.exists() {
            return Err(StoreError::Other {
                path: source.to_path_buf(),
                message: "no such store".into(),
            });
        }
        // The source is only read. One of an older schema is copied and the copy migrated,
        // so that the tables line up without rewriting the source: a committed, finished
        // store merged into another stays byte for byte what git has.
        let reader = Store::open_read_only(source)?;
        let migrated_copy = if reader.schema < super::latest_schema() {
            let copy = ScratchCopy::beside(&self.path);
            let target = copy.path.to_string_lossy().into_owned();
            reader.run(
                sqlx::query("VACUUM INTO ?")
                    .bind(target)
                    .execute(&reader.pool),
            )?;
            drop(Store::open(&copy.path)?);
            Some(copy)
        } else {
            None
        };
        drop(reader);
        let attached = migrated_copy.as_ref().map_or(source, |c| c.path.as_path());
        let conflict = |message: String| StoreError::Other {
            path: self.path.clone(),
            message,
        };
        let result = self.runtime.block_on(async {
            let mut conn = self.pool.acquire().await?;
            sqlx::query("ATTACH DATABASE ? AS source")
                .bind(attached.to_string_lossy().as_ref())
                .execute(&mut *conn)
                .await?;
            let merged = merge_attached(&mut conn, only).await;
            sqlx::query("DETACH DATABASE source")
                .execute(&mut *conn)
                .await?;
            Ok::<_, sqlx::Error>(merged)
        });
        match result {
            Ok(Ok(Ok(stats))) => Ok(stats),
            Ok(Ok(Err(message))) => {
                Err(conflict(format!("merging {}: {message}", source.display())))
            }
            Ok(Err(e)) | Err(e) => Err(self.sql(e)),
        }
    }
}

/// A migrated copy of a merge's source, removed (with its lock, WAL and shared-memory
/// files) when the merge is over, however it ends.
struct ScratchCopy {
    path: std::path::PathBuf,
}

impl ScratchCopy {
    /// A fresh name beside `target`, whose directory is known to be writable and to have
    /// room for a store.
    fn beside(target: &Path) -> ScratchCopy {
        let name = format!(
            ".{}.merge-source-{}.sqlite",
            target.file_name().unwrap_or_default().to_string_lossy(),
            std::process::id()
        );
        let copy = ScratchCopy {
            path: target.with_file_name(name),
        };
        // One left by a killed process of the same id would make VACUUM INTO refuse.
        copy.remove();
        copy
    }

    fn remove(&self) {
        for suffix in ["", ".lock", "-wal", "-shm"] {
            let mut file = self.path.clone().into_os_string();
            file.push(suffix);
            let _ = std::fs::remove_file(file);
        }
    }
}

impl Drop for ScratchCopy {
    fn drop(&mut self) {
        self.remove();
    }
}
