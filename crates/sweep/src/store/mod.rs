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

mod events;
mod held_out;
mod merge;
mod queue;
mod reads;

pub use events::Summary;
pub use held_out::{HeldOutEpisode, HeldOutWrite};
pub use merge::MergeStats;
pub use queue::{Claim, JobCounts, LineageRow};
pub use reads::{JobRow, PullHistory, SUCCESS_WINDOW};

use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};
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
    /// Jobs this handle gave back for lack of memory ([`Store::defer`]): its claims skip
    /// them.
    deferred: std::sync::Mutex<std::collections::HashSet<String>>,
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
    let unopenable = |e| refuse(format!("cannot be opened as an SQLite database ({e})"));
    runtime.block_on(async {
        use sqlx::{ConnectOptions, Connection};
        let mut conn = options.clone().connect().await.map_err(unopenable)?;
        let mut counts: Result<(i64, i64), sqlx::Error> =
            sqlx::query_as(TABLE_COUNTS).fetch_one(&mut conn).await;
        if counts.as_ref().is_err_and(is_hot_journal) {
            // A process killed mid-transaction (a first run, say, while SQLite wrote the
            // new file's first page) left a hot journal, which a read-only connection
            // cannot roll back. Any writer's first read rolls it back, restoring the file
            // as it was before that transaction; nothing of farm's is written by it.
            let _ = conn.close().await;
            conn = options
                .read_only(false)
                .connect()
                .await
                .map_err(unopenable)?;
            counts = sqlx::query_as(TABLE_COUNTS).fetch_one(&mut conn).await;
        }
        let verdict = match counts {
            Err(e) => Err(refuse(format!("not an SQLite database ({e})"))),
            Ok((0, _)) => Ok(()),
            Ok((_, FARM_TABLES)) => Ok(()),
            Ok(_) if only_farm_migrations(&mut conn).await => Ok(()),
            Ok(_) => Err(refuse(
                "an SQLite database of another program (it lacks farm's tables); farm writes only into its own stores".into(),
            )),
        };
        let _ = conn.close().await;
        verdict
    })
}

/// Whether `e` is SQLite's SQLITE_READONLY_ROLLBACK: the file has a hot journal (a
/// transaction of a killed process) that a read-only connection cannot roll back.
fn is_hot_journal(e: &sqlx::Error) -> bool {
    const SQLITE_READONLY_ROLLBACK: &str = "776";
    matches!(e, sqlx::Error::Database(db) if db.code().as_deref() == Some(SQLITE_READONLY_ROLLBACK))
}

/// Whether a database is a farm store cut short while its schema was being made: sqlx
/// creates `_sqlx_migrations` (committed on its own) before the first migration's
/// transaction, so a power cut between the two leaves that table alone and empty (a
/// migration's row commits with its tables, so rows without tables are no cut's work).
/// Migrating it onward loses nothing; another program's sqlx database has tables or rows.
async fn only_farm_migrations(conn: &mut sqlx::SqliteConnection) -> bool {
    let tables: Result<Vec<String>, _> = sqlx::query_scalar(
        "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'",
    )
    .fetch_all(&mut *conn)
    .await;
    if tables.ok().as_deref() != Some(&["_sqlx_migrations".to_string()][..]) {
        return false;
    }
    let applied: Result<i64, _> = sqlx::query_scalar("SELECT COUNT(*) FROM _sqlx_migrations")
        .fetch_one(&mut *conn)
        .await;
    applied.is_ok_and(|n| n == 0)
}

/// The file whose flock serialises schema creation: `<store>.lock` beside the store.
pub fn lock_file_path(store: &Path) -> PathBuf {
    let mut name = store.as_os_str().to_os_string();
    name.push(".lock");
    PathBuf::from(name)
}

/// FNV-1a-64 of a text, in hex (the manifest's fingerprint).
fn text_hash(text: &str) -> String {
    let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{hash:016x}")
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
            deferred: Default::default(),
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
            .map_err(|e| {
                refuse(if is_hot_journal(&e) {
                    "a process was killed while writing it, and its unfinished transaction \
                     (a hot journal) cannot be undone read-only: `farm run` on this store \
                     undoes it"
                        .into()
                } else {
                    format!("not an SQLite database ({e})")
                })
            })?;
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
            deferred: Default::default(),
        })
    }

    /// This process's owner tag, `host:pid:start`.
    pub fn owner(&self) -> &str {
        &self.owner
    }

    /// An sqlx error as this store's.
    pub(super) fn sql(&self, cause: sqlx::Error) -> StoreError {
        StoreError::Sql {
            path: self.path.clone(),
            cause,
        }
    }

    /// Runs a query (or a transaction's `async` block) to completion on the store's
    /// runtime, its error naming the store.
    pub(super) fn run<T>(
        &self,
        query: impl Future<Output = Result<T, sqlx::Error>>,
    ) -> Result<T, StoreError> {
        self.runtime.block_on(query).map_err(|e| self.sql(e))
    }
}
