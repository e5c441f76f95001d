//! The SQLite store: sweeps, jobs and everything they produce (docs/DESIGN.md §5).
//!
//! **Architecture invariant:** only this module knows SQL. Workers never touch the store;
//! the farm's single writer calls these methods. The store offers a blocking API over
//! sqlx and owns the current-thread tokio runtime sqlx needs.
//!
//! Semantics that make interruption safe:
//! * Every row is keyed ((job, episode), (job, update), …), so nothing can be stored twice.
//! * [`Store::claim`] takes a job in one `BEGIN IMMEDIATE` transaction — SQLite's write
//!   lock serialises claims across processes, so two `farm run`s never take the same job —
//!   and in the same transaction deletes whatever partial rows an interrupted attempt
//!   left, so a redone job starts clean.
//! * A job left `running` is taken again once its owner is gone: its heartbeat is older
//!   than the stale limit, or its owner was a process on this host that no longer exists.

use super::manifest::{Job, Manifest};
use super::shard::{Partition, Shard};
use crate::algo::trajectory::TrajectoryRecord;
use crate::algo::{
    BanditPullRecord, Diagnostics, EpisodeRecord, EvaluationRecord, PpoDiagnostics, RunConfig,
    SacDiagnostics, TrainEvent, UpdateRecord,
};
use crate::env::{EnvConfig, Outcome};
use rayon::prelude::*;
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};
use sqlx::{Row, Sqlite, Transaction};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A store operation that failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// SQLite or sqlx said no. The cause is in the message and deliberately not a
    /// `source`: sqlx's errors already print their own sources, so an error chain
    /// printed them two more times.
    #[error("store {path}: {cause}")]
    Sql {
        /// The database file.
        path: PathBuf,
        /// What went wrong.
        cause: sqlx::Error,
    },
    /// The schema migration failed.
    #[error("store {path}: migrating the schema failed: {cause}")]
    Migrate {
        /// The database file.
        path: PathBuf,
        /// What went wrong.
        cause: sqlx::migrate::MigrateError,
    },
    /// The file is not a farm store, or one of a newer schema than this farm reads.
    #[error("{path}: {reason}")]
    NotAStore {
        /// The file.
        path: PathBuf,
        /// Why, and what to do.
        reason: String,
    },
    /// Anything else (IO, a corrupt row).
    #[error("store {path}: {message}")]
    Other {
        /// The database file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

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
}

/// Jobs per INSERT statement of [`Store::register`]: 8 parameters each, well below
/// SQLite's limit of 32,766 per statement.
const REGISTER_BATCH: usize = 500;

/// A count shard as `position % modulus = remainder`, for SQL; `(1, 0)` (every job) for the
/// whole sweep or a hash shard, which is filtered after the query.
fn position_filter(shard: Option<Shard>) -> (i64, i64) {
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
struct RegisteredJob<'a> {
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
    fn of(position: usize, job: &'a Job) -> Self {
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

/// An open store.
pub struct Store {
    runtime: tokio::runtime::Runtime,
    pool: SqlitePool,
    path: PathBuf,
    owner: String,
    /// The schema version of the file (a reader may open an older one as it is).
    schema: i64,
    /// Per sweep, the position of the last job this store handle claimed: the next claim
    /// looks for pending jobs after it first.
    claim_cursor: std::sync::Mutex<std::collections::HashMap<String, i64>>,
}

impl Drop for Store {
    /// Closes the connection properly: the last connection to a WAL database checkpoints
    /// the WAL into the main file and removes it, so after a clean exit the `.sqlite`
    /// file alone holds everything (and can be copied or committed as it is). Dropping
    /// the pool without closing left the WAL behind.
    fn drop(&mut self) {
        self.runtime.block_on(self.pool.close());
    }
}

/// The current-thread runtime a store drives sqlx with.
fn store_runtime(path: &Path) -> Result<tokio::runtime::Runtime, StoreError> {
    tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .map_err(|e| StoreError::Other {
            path: path.to_path_buf(),
            message: format!("failed to start the store's runtime: {e}"),
        })
}

/// The schema version this farm writes: the newest embedded migration.
fn latest_schema() -> i64 {
    sqlx::migrate!("./migrations")
        .migrations
        .iter()
        .map(|m| m.version)
        .max()
        .unwrap_or(0)
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| std::env::var("HOSTNAME").unwrap_or_else(|_| "localhost".into()))
}

/// Whether the owner string `host:pid:start` names a process that is certainly gone:
/// one on this host whose pid no longer exists. Elsewhere only the heartbeat can tell.
fn owner_is_gone(owner: &str) -> bool {
    let mut parts = owner.split(':');
    let (Some(owner_host), Some(pid)) = (parts.next(), parts.next()) else {
        return true;
    };
    owner_host == host()
        && Path::new("/proc/self").exists()
        && !Path::new(&format!("/proc/{pid}")).exists()
}

/// (tables, farm's tables) in an SQLite file: what tells a farm store from any other.
const TABLE_COUNTS: &str = "SELECT COUNT(*), COUNT(*) FILTER (WHERE name IN ('_sqlx_migrations',
     'sweeps', 'jobs', 'sweep_jobs', 'episodes', 'summaries'))
     FROM sqlite_master WHERE type = 'table'";
/// How many of farm's tables [`TABLE_COUNTS`] names.
const FARM_TABLES: i64 = 6;

/// The files SQLite and farm keep beside a store: `<store><suffix>`.
pub const SIDE_FILES: [&str; 4] = ["-wal", "-shm", "-journal", ".lock"];

/// Jobs in no sweep, in key order.
const ORPHAN_JOBS: &str =
    "SELECT key FROM jobs WHERE key NOT IN (SELECT key FROM sweep_jobs) ORDER BY key";

/// Refuses to make a store of a file that is something else: an SQLite database of
/// another program (it would get farm's tables, and WAL mode, written into it) or a file
/// that is not SQLite at all. A missing or empty file is a new store. The probe is a
/// read-only SQLite connection, closed before the writer's connection opens.
fn refuse_foreign(runtime: &tokio::runtime::Runtime, path: &Path) -> Result<(), StoreError> {
    let refuse = |reason: String| StoreError::NotAStore {
        path: path.to_path_buf(),
        reason,
    };
    match std::fs::metadata(path) {
        Err(_) => return Ok(()),
        Ok(meta) if meta.is_dir() => return Err(refuse("is a directory".into())),
        Ok(meta) if meta.len() == 0 => return Ok(()),
        Ok(_) => {}
    }
    let options = SqliteConnectOptions::new()
        .filename(path)
        .read_only(true)
        .create_if_missing(false)
        .busy_timeout(Duration::from_secs(60));
    runtime.block_on(async {
        use sqlx::{ConnectOptions, Connection};
        let mut conn = options
            .connect()
            .await
            .map_err(|e| refuse(format!("cannot be opened as an SQLite database ({e})")))?;
        let counts: Result<(i64, i64), sqlx::Error> =
            sqlx::query_as(TABLE_COUNTS).fetch_one(&mut conn).await;
        let _ = conn.close().await;
        match counts {
            Err(e) => Err(refuse(format!("not an SQLite database ({e})"))),
            Ok((0, _)) => Ok(()),
            Ok((_, FARM_TABLES)) => Ok(()),
            Ok(_) => Err(refuse(
                "an SQLite database of another program (it lacks farm's tables); farm writes only into its own stores".into(),
            )),
        }
    })
}

/// The file whose flock serialises schema creation: `<store>.lock` beside the store.
pub fn lock_file_path(store: &Path) -> PathBuf {
    let mut name = store.as_os_str().to_os_string();
    name.push(".lock");
    PathBuf::from(name)
}

impl Store {
    /// Opens (creating if needed) the store at `path`: WAL, a busy timeout, migrations.
    pub fn open(path: &Path) -> Result<Store, StoreError> {
        let err = |cause| StoreError::Sql {
            path: path.to_path_buf(),
            cause,
        };
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| StoreError::Other {
                path: path.to_path_buf(),
                message: format!("failed to create {}: {e}", parent.display()),
            })?;
        }
        let runtime = store_runtime(path)?;
        // Creating the schema is serialised across processes: two `farm run`s started
        // together on a new store both saw no tables and both created them ("table
        // sweeps already exists"). The lock is an flock on a sibling file, never on the
        // database itself: on POSIX, closing *any* descriptor of the database file drops
        // every fcntl lock this process holds on it, SQLite's own included, after which
        // another process's closing connection deletes the WAL from under this one
        // (issue 20). Nothing outside SQLite opens the database file.
        let schema_lock = lock_file_path(path);
        let schema_lock = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&schema_lock)
            .and_then(|file| file.lock().map(|()| file))
            .map_err(|e| StoreError::Other {
                path: path.to_path_buf(),
                message: format!("failed to open and lock {}: {e}", schema_lock.display()),
            })?;
        // Under the lock: a store another process is creating has its tables half made.
        refuse_foreign(&runtime, path)?;
        let options = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(Duration::from_secs(60))
            .foreign_keys(true)
            // 64 MiB of page cache, taken only as pages are read: SQLite's 2 MiB default
            // made registering a large sweep re-read the key indexes from the OS.
            .pragma("cache_size", "-65536");
        // One connection: the store has one writer, and one connection keeps its
        // transactions strictly ordered.
        let pool = runtime
            .block_on(
                SqlitePoolOptions::new()
                    .max_connections(1)
                    .connect_with(options),
            )
            .map_err(err)?;
        runtime
            .block_on(sqlx::migrate!("./migrations").run(&pool))
            .map_err(|cause| StoreError::Migrate {
                path: path.to_path_buf(),
                cause,
            })?;
        drop(schema_lock);
        let owner = format!(
            "{}:{}:{}",
            host(),
            std::process::id(),
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_nanos())
                .unwrap_or(0)
        );
        Ok(Store {
            runtime,
            pool,
            path: path.to_path_buf(),
            owner,
            schema: latest_schema(),
            claim_cursor: Default::default(),
        })
    }

    /// Opens an existing store for reading only (`farm status`, `report`, `plot`,
    /// `eval`, `plan --db`): nothing is created, migrated or switched to WAL, and every
    /// byte of the file stays as it was. A file that is not a farm store, or is of a
    /// newer schema than this farm's, is refused with [`StoreError::NotAStore`]; an
    /// older farm store is read as it is (what it lacks reads as empty).
    pub fn open_read_only(path: &Path) -> Result<Store, StoreError> {
        let refuse = |reason: String| StoreError::NotAStore {
            path: path.to_path_buf(),
            reason,
        };
        if !path.is_file() {
            return Err(refuse(
                "no such file: run `farm run MANIFEST --db PATH` to make a store".into(),
            ));
        }
        let runtime = store_runtime(path)?;
        let options = SqliteConnectOptions::new()
            .filename(path)
            .read_only(true)
            .create_if_missing(false)
            .busy_timeout(Duration::from_secs(60));
        let pool = runtime
            .block_on(
                SqlitePoolOptions::new()
                    .max_connections(1)
                    .connect_with(options),
            )
            .map_err(|e| refuse(format!("cannot be opened as an SQLite database ({e})")))?;
        let (_, farm_tables): (i64, i64) = runtime
            .block_on(sqlx::query_as(TABLE_COUNTS).fetch_one(&pool))
            .map_err(|e| refuse(format!("not an SQLite database ({e})")))?;
        if farm_tables < FARM_TABLES {
            return Err(refuse(
                "not a farm store (it lacks farm's tables); `farm run MANIFEST --db PATH` makes one".into(),
            ));
        }
        let schema: i64 = runtime
            .block_on(
                sqlx::query_scalar(
                    "SELECT COALESCE(MAX(version), 0) FROM _sqlx_migrations WHERE success",
                )
                .fetch_one(&pool),
            )
            .map_err(|e| refuse(format!("its schema history is unreadable ({e})")))?;
        if schema > latest_schema() {
            return Err(refuse(format!(
                "a farm store of schema {schema}, newer than this farm's {}: read it with a newer farm",
                latest_schema()
            )));
        }
        Ok(Store {
            runtime,
            pool,
            path: path.to_path_buf(),
            owner: String::new(),
            schema,
            claim_cursor: Default::default(),
        })
    }

    /// This process's owner tag, `host:pid:start`.
    pub fn owner(&self) -> &str {
        &self.owner
    }

    fn sql(&self, cause: sqlx::Error) -> StoreError {
        StoreError::Sql {
            path: self.path.clone(),
            cause,
        }
    }

    /// Records a sweep and its jobs (existing jobs — same key — are kept as they are, with
    /// their results; the sweep's job list becomes exactly `jobs`).
    pub fn register(
        &self,
        manifest: &Manifest,
        text: &str,
        jobs: &[Job],
    ) -> Result<(), StoreError> {
        self.runtime.block_on(async {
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
        .map_err(|e| self.sql(e))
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
        let claimed = self
            .runtime
            .block_on(async {
                let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
                let in_shard =
                    |key: &String, position: i64| shard.is_none_or(|s| s.contains(key, position as u64));
                // Pending jobs in manifest order, from just after this handle's last claim
                // (a page at a time, so a claim reads a few rows, not the whole sweep),
                // then from the start (a job released back to pending behind the cursor).
                let by_position = position_filter(shard);
                let cursor = self.claim_cursor.lock().expect("not poisoned").get(sweep).copied();
                let mut pick: Option<(String, i64)> = None;
                'scan: for start in [cursor, None] {
                    let mut after = start.unwrap_or(-1);
                    loop {
                        let page = sqlx::query(
                            "SELECT j.key, s.position FROM sweep_jobs s JOIN jobs j ON j.key = s.key
                             WHERE s.sweep = ? AND s.position > ? AND j.status = 'pending'
                                 AND s.position % ? = ?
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
                            if in_shard(&key, position) {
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
                        if !in_shard(&key, position) {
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
                tx.commit().await?;
                Ok(Some((key, config, attempts)))
            })
            .map_err(|e| self.sql(e))?;
        claimed
            .map(|(key, config, attempts)| {
                let config: RunConfig =
                    serde_json::from_str(&config).map_err(|e| StoreError::Other {
                        path: self.path.clone(),
                        message: format!("job {key}: stored config does not parse: {e}"),
                    })?;
                Ok(Claim {
                    key,
                    config,
                    attempts,
                })
            })
            .transpose()
    }

    /// Marks `keys` (running here) as alive now.
    pub fn heartbeat(&self, keys: &[String]) -> Result<(), StoreError> {
        self.runtime
            .block_on(async {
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
            .map_err(|e| self.sql(e))
    }

    /// Stores a batch of events, each for its job, in one transaction.
    pub fn record(&self, events: &[(String, TrainEvent)]) -> Result<(), StoreError> {
        self.runtime
            .block_on(async {
                let mut tx = self.pool.begin().await?;
                for (key, event) in events {
                    insert_event(&mut tx, key, event).await?;
                }
                tx.commit().await
            })
            .map_err(|e| self.sql(e))
    }

    /// Marks a job done with its summary and its final policy
    /// ([`crate::algo::Policy::to_blob`]).
    pub fn finish(&self, key: &str, summary: &Summary, policy: &[u8]) -> Result<(), StoreError> {
        self.runtime
            .block_on(async {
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
            .map_err(|e| self.sql(e))
    }

    /// The final policy blob of a finished job, if it has one (jobs finished before
    /// schema version 3 have none).
    pub fn policy(&self, key: &str) -> Result<Option<Vec<u8>>, StoreError> {
        if self.schema < 3 {
            return Ok(None);
        }
        self.runtime
            .block_on(
                sqlx::query_scalar::<_, Vec<u8>>("SELECT policy FROM policies WHERE job = ?")
                    .bind(key)
                    .fetch_optional(&self.pool),
            )
            .map_err(|e| self.sql(e))
    }

    /// The (key, resolved config) of every job whose key starts with `prefix` (hex
    /// digits, as `farm plan` and `farm status` print them), in key order.
    pub fn jobs_by_key_prefix(&self, prefix: &str) -> Result<Vec<(String, String)>, StoreError> {
        if !prefix.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Ok(Vec::new());
        }
        self.runtime
            .block_on(
                sqlx::query_as::<_, (String, String)>(
                    "SELECT key, config FROM jobs WHERE substr(key, 1, length(?1)) = lower(?1) ORDER BY key",
                )
                .bind(prefix)
                .fetch_all(&self.pool),
            )
            .map_err(|e| self.sql(e))
    }

    /// Marks a job failed with its reason (its partial rows stay, for diagnosis, until a
    /// retry claims it).
    pub fn fail(&self, key: &str, error: &str) -> Result<(), StoreError> {
        self.runtime
            .block_on(
                sqlx::query("UPDATE jobs SET status = 'failed', error = ?, finished_at = ?, owner = NULL WHERE key = ?")
                    .bind(error)
                    .bind(now())
                    .bind(key)
                    .execute(&self.pool),
            )
            .map(|_| ())
            .map_err(|e| self.sql(e))
    }

    /// Gives an interrupted job back: pending again, its partial rows deleted.
    pub fn release(&self, key: &str) -> Result<(), StoreError> {
        // The released job is pending again behind the cursors: claims start over.
        self.claim_cursor.lock().expect("not poisoned").clear();
        self.runtime
            .block_on(async {
                let mut tx = self.pool.begin().await?;
                discard_partial(&mut tx, key).await?;
                sqlx::query("UPDATE jobs SET status = 'pending', owner = NULL, heartbeat = NULL WHERE key = ?")
                    .bind(key)
                    .execute(&mut *tx)
                    .await?;
                tx.commit().await
            })
            .map_err(|e| self.sql(e))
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
        self.runtime
            .block_on(
                sqlx::query_as::<_, (String, i64)>(query)
                    .bind(sweep)
                    .bind(crate::NUMERICS_REVISION as i64)
                    .fetch_all(&self.pool),
            )
            .map(|rows| rows.into_iter().map(|(k, r)| (k, r as u32)).collect())
            .map_err(|e| self.sql(e))
    }

    /// The numerics revision job `key` was finished with (1 where the store predates
    /// schema 6 or the job finished before it), or `None` if it is not done.
    pub fn job_numerics(&self, key: &str) -> Result<Option<u32>, StoreError> {
        let query = if self.schema >= 6 {
            "SELECT COALESCE(numerics, 1) FROM jobs WHERE key = ? AND status = 'done'"
        } else {
            "SELECT 1 FROM jobs WHERE key = ? AND status = 'done'"
        };
        self.runtime
            .block_on(
                sqlx::query_scalar::<_, i64>(query)
                    .bind(key)
                    .fetch_optional(&self.pool),
            )
            .map(|r| r.map(|r| r as u32))
            .map_err(|e| self.sql(e))
    }

    /// Keys of the jobs that belong to no sweep (left when a manifest was edited: rows are
    /// kept by design until `farm gc`), in key order.
    pub fn orphan_jobs(&self) -> Result<Vec<String>, StoreError> {
        self.runtime
            .block_on(sqlx::query_scalar::<_, String>(ORPHAN_JOBS).fetch_all(&self.pool))
            .map_err(|e| self.sql(e))
    }

    /// Deletes the jobs that belong to no sweep, with every row they have, in one
    /// transaction (a job a sweep takes up meanwhile is kept). Returns the keys removed.
    pub fn remove_orphan_jobs(&self) -> Result<Vec<String>, StoreError> {
        self.runtime
            .block_on(async {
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
            .map_err(|e| self.sql(e))
    }

    /// Makes the stale jobs of `sweep` ([`Store::stale_jobs`]) pending again, their rows
    /// deleted, so that `farm run` recomputes them with this farm's numerics. Returns how
    /// many. One transaction: all of them or none.
    pub fn reset_stale(&self, sweep: &str) -> Result<usize, StoreError> {
        let stale = self.stale_jobs(sweep)?;
        self.runtime
            .block_on(async {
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
            })
            .map_err(|e| self.sql(e))?;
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
            let rows = self
                .runtime
                .block_on(
                    sqlx::query(
                        "SELECT j.key, j.status FROM jobs j JOIN sweep_jobs s ON s.key = j.key WHERE s.sweep = ?",
                    )
                    .bind(sweep)
                    .fetch_all(&self.pool),
                )
                .map_err(|e| self.sql(e))?;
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
        let rows = self
            .runtime
            .block_on(
                sqlx::query(
                    "SELECT j.status, count(*) FROM jobs j JOIN sweep_jobs s ON s.key = j.key
                     WHERE s.sweep = ? AND s.position % ? = ? GROUP BY j.status",
                )
                .bind(sweep)
                .bind(by_position.0)
                .bind(by_position.1)
                .fetch_all(&self.pool),
            )
            .map_err(|e| self.sql(e))?;
        for row in rows {
            let (status, n): (String, i64) = (row.get(0), row.get(1));
            add(&status, n as u64);
        }
        Ok(counts)
    }

    /// The rows `sql` selects for one job (`sql` binds the job key as its one parameter).
    fn job_rows(
        &self,
        sql: &'static str,
        key: &str,
    ) -> Result<Vec<sqlx::sqlite::SqliteRow>, StoreError> {
        self.runtime
            .block_on(sqlx::query(sql).bind(key).fetch_all(&self.pool))
            .map_err(|e| self.sql(e))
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
        self.runtime
            .block_on(
                sqlx::query_scalar(
                    "SELECT episode_return FROM episodes WHERE job = ? ORDER BY episode",
                )
                .bind(key)
                .fetch_all(&self.pool),
            )
            .map_err(|e| self.sql(e))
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
        let pulls: Vec<(i64, f64)> = self
            .runtime
            .block_on(
                sqlx::query_as(
                    "SELECT arm, clip FROM bandit_pulls WHERE job = ? ORDER BY update_index",
                )
                .bind(key)
                .fetch_all(&self.pool),
            )
            .map_err(|e| self.sql(e))?;
        if pulls.is_empty() {
            return Ok(None);
        }
        let last: String = self
            .runtime
            .block_on(
                sqlx::query_scalar(
                    "SELECT arm_values FROM bandit_pulls WHERE job = ?
                     ORDER BY update_index DESC LIMIT 1",
                )
                .bind(key)
                .fetch_one(&self.pool),
            )
            .map_err(|e| self.sql(e))?;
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
        self.runtime
            .block_on(
                sqlx::query("SELECT manifest FROM sweeps WHERE name = ?")
                    .bind(sweep)
                    .fetch_optional(&self.pool),
            )
            .map(|row| row.map(|r| r.get(0)))
            .map_err(|e| self.sql(e))
    }

    fn parse_outcome(&self, outcome: String) -> Result<Outcome, StoreError> {
        self.parse_json(&serde_json::Value::String(outcome).to_string(), "outcome")
    }

    fn parse_json<T: serde::de::DeserializeOwned>(
        &self,
        text: &str,
        column: &str,
    ) -> Result<T, StoreError> {
        serde_json::from_str(text).map_err(|e| StoreError::Other {
            path: self.path.clone(),
            message: format!("corrupt {column} {text:.40?}: {e}"),
        })
    }

    /// Rewrites a running job's owner and heartbeat, to stage a dead or silent owner in
    /// tests of the recovery rules. Not for anything else.
    #[doc(hidden)]
    pub fn stage_owner_for_tests(
        &self,
        key: &str,
        owner: &str,
        heartbeat: f64,
    ) -> Result<(), StoreError> {
        self.runtime
            .block_on(
                sqlx::query("UPDATE jobs SET owner = ?, heartbeat = ? WHERE key = ?")
                    .bind(owner)
                    .bind(heartbeat)
                    .bind(key)
                    .execute(&self.pool),
            )
            .map(|_| ())
            .map_err(|e| self.sql(e))
    }

    /// (status, attempts, error) of a job.
    pub fn job_status(
        &self,
        key: &str,
    ) -> Result<Option<(String, i64, Option<String>)>, StoreError> {
        self.runtime
            .block_on(
                sqlx::query("SELECT status, attempts, error FROM jobs WHERE key = ?")
                    .bind(key)
                    .fetch_optional(&self.pool),
            )
            .map(|row| row.map(|r| (r.get(0), r.get(1), r.get(2))))
            .map_err(|e| self.sql(e))
    }
}

impl Store {
    /// The status of every job in the store, by key, in one query (`farm plan --db` of
    /// 100,000 jobs made one query per job).
    pub fn statuses(&self) -> Result<std::collections::HashMap<String, String>, StoreError> {
        self.runtime
            .block_on(
                sqlx::query_as::<_, (String, String)>("SELECT key, status FROM jobs")
                    .fetch_all(&self.pool),
            )
            .map(|rows| rows.into_iter().collect())
            .map_err(|e| self.sql(e))
    }
}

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
}

/// Episodes per window of [`Summary::best100_success`] (the summaries' last-100 window).
pub const SUCCESS_WINDOW: i64 = 100;

impl Store {
    /// Names of the sweeps in the store, oldest first.
    pub fn sweeps(&self) -> Result<Vec<String>, StoreError> {
        self.runtime
            .block_on(
                sqlx::query("SELECT name FROM sweeps ORDER BY created_at, name")
                    .fetch_all(&self.pool),
            )
            .map(|rows| rows.iter().map(|r| r.get(0)).collect())
            .map_err(|e| self.sql(e))
    }

    /// Every job of `sweep` in manifest order, with progress and summary.
    pub fn jobs(&self, sweep: &str) -> Result<Vec<JobRow>, StoreError> {
        let rows = self
            .runtime
            .block_on(
                sqlx::query(sqlx::AssertSqlSafe(format!(
                    "SELECT j.key, s.variant, s.axes, j.algorithm, j.env, j.difficulty, j.arms, j.seed, j.status,
                            j.attempts, j.error, j.started_at, j.finished_at,
                            -- A done job's counts are in its row; only the others' are counted.
                            CASE WHEN j.status = 'done' AND j.episodes IS NOT NULL THEN j.env_steps
                                 ELSE (SELECT COALESCE(MAX(e.env_steps), 0) FROM episodes e WHERE e.job = j.key) END,
                            CASE WHEN j.status = 'done' AND j.episodes IS NOT NULL THEN j.episodes
                                 ELSE (SELECT COUNT(*) FROM episodes e WHERE e.job = j.key) END,
                            m.last100_mean, m.last100_var, m.success_rate, m.collision_rate, m.episodes,
                            m.env_steps, m.eval_steps, m.wall_seconds, {best}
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
            )
            .map_err(|e| self.sql(e))?;
        // A store of schema < 5 (read as it is): one pass over the sweep's episodes, a
        // sliding count of goals per job (SQLite has no lateral joins, so not a subquery
        // per job). Migration 5 stores the same number with each summary.
        let computed: std::collections::HashMap<String, f64> = if self.schema >= 5 {
            Default::default()
        } else {
            self.runtime
                .block_on(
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
                )
                .map_err(|e| self.sql(e))?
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
                }
            })
            .collect())
    }
}

/// A job's bandit pulls as [`Store::pull_history`] reads them.
#[derive(Debug, Clone, PartialEq)]
pub struct PullHistory {
    /// (arm, clip bound) of each pull, in update order.
    pub pulls: Vec<(usize, f64)>,
    /// Every arm's value estimate after the last pull (`None`: never tried).
    pub final_values: Vec<Option<f64>>,
}

/// What [`Store::merge_from`] did, job by job.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MergeStats {
    /// Jobs new to the target store.
    pub added: u64,
    /// Jobs done in the source and not in the target, whose results were taken.
    pub completed: u64,
    /// Jobs done in both with identical results (nothing to do).
    pub identical: u64,
    /// Jobs the source has not finished, left as the target has them.
    pub unfinished: u64,
}

/// The tables holding a job's results, keyed by `job`.
const RESULT_TABLES: [&str; 7] = [
    "episodes",
    "evaluations",
    "bandit_pulls",
    "updates",
    "trajectories",
    "summaries",
    "policies",
];

impl Store {
    /// Folds the store at `source` into this one, in one transaction: sweeps and their job
    /// lists are united, and each job done in the source and not here is copied with all
    /// its rows. Idempotent: a job done in both is kept once, and must have the same
    /// results in both (wall-clock times aside), else nothing is merged and the error
    /// names the job. A sweep registered from different manifests in the two is refused.
    pub fn merge_from(&self, source: &Path) -> Result<MergeStats, StoreError> {
        if !source.exists() {
            return Err(StoreError::Other {
                path: source.to_path_buf(),
                message: "no such store".into(),
            });
        }
        // Opening migrates the source to this version's schema, so the tables line up.
        drop(Store::open(source)?);
        let conflict = |message: String| StoreError::Other {
            path: self.path.clone(),
            message,
        };
        let result = self.runtime.block_on(async {
            let mut conn = self.pool.acquire().await?;
            sqlx::query("ATTACH DATABASE ? AS source")
                .bind(source.to_string_lossy().as_ref())
                .execute(&mut *conn)
                .await?;
            let merged = merge_attached(&mut conn).await;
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

/// The merge proper, on a connection with the source attached as `source`. The outer
/// error is SQLite's; the inner one a conflict (the transaction is rolled back).
async fn merge_attached(
    conn: &mut sqlx::SqliteConnection,
) -> Result<Result<MergeStats, String>, sqlx::Error> {
    use sqlx::Connection;
    let mut tx = conn.begin_with("BEGIN IMMEDIATE").await?;
    let sweeps = sqlx::query(
        "SELECT s.name, s.manifest_hash, m.manifest_hash FROM source.sweeps s
         LEFT JOIN main.sweeps m ON m.name = s.name",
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
    let jobs = sqlx::query(
        "SELECT s.key, s.status, m.status FROM source.jobs s LEFT JOIN main.jobs m ON m.key = s.key
         ORDER BY s.key",
    )
    .fetch_all(&mut *tx)
    .await?;
    for row in &jobs {
        let (key, theirs, ours): (String, String, Option<String>) =
            (row.get(0), row.get(1), row.get(2));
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
            _ => stats.unfinished += 1,
        }
    }
    // After the jobs, which the job lists reference.
    sqlx::query("INSERT OR IGNORE INTO main.sweep_jobs SELECT * FROM source.sweep_jobs")
        .execute(&mut *tx)
        .await?;
    tx.commit().await?;
    Ok(Ok(stats))
}

async fn copy_results(tx: &mut Transaction<'_, Sqlite>, key: &str) -> Result<(), sqlx::Error> {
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
async fn first_difference(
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

async fn discard_partial(tx: &mut Transaction<'_, Sqlite>, key: &str) -> Result<(), sqlx::Error> {
    for statement in [
        "DELETE FROM episodes WHERE job = ?",
        "DELETE FROM evaluations WHERE job = ?",
        "DELETE FROM bandit_pulls WHERE job = ?",
        "DELETE FROM updates WHERE job = ?",
        "DELETE FROM summaries WHERE job = ?",
        "DELETE FROM trajectories WHERE job = ?",
        "DELETE FROM policies WHERE job = ?",
    ] {
        sqlx::query(statement).bind(key).execute(&mut **tx).await?;
    }
    Ok(())
}

async fn insert_event(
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
fn update_insert(diagnostics: Diagnostics) -> String {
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

static PPO_UPDATE_INSERT: std::sync::LazyLock<String> =
    std::sync::LazyLock::new(|| update_insert(Diagnostics::Ppo(Default::default())));
static SAC_UPDATE_INSERT: std::sync::LazyLock<String> =
    std::sync::LazyLock::new(|| update_insert(Diagnostics::Sac(Default::default())));

/// FNV-1a-64 of a text, in hex (the manifest's fingerprint).
fn text_hash(text: &str) -> String {
    let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{hash:016x}")
}
