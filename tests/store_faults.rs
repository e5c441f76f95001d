//! What a store claims, checked; what a sibling store, a torn creation, a killed writer or
//! a job too big for the machine must not cost. Each test goes through the binary.

mod common;

use common::{farm, long_jobs_manifest, run_command, scratch};
use farm::farm::manifest::Manifest;
use farm::farm::store::Store;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

/// Two PPO and two APPO jobs on Pendulum, a second or so each.
fn tiny_manifest(dir: &Path) -> PathBuf {
    let path = dir.join("tiny.json");
    std::fs::write(
        &path,
        r#"{"name": "tiny", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 4000}, "ppo": {"hidden": [32, 32]}},
            "grid": {"seed": {"range": [0, 2]}},
            "variants": [{"name": "appo", "set": {"algorithm": "appo", "appo.arms": [0.1, 0.2]}}]}"#,
    )
    .unwrap();
    path
}

fn run(manifest: &Path, db: &Path) -> Output {
    run_command(manifest, db, "3").output().unwrap()
}

/// Runs the tiny manifest into `db`, which must succeed with all four jobs done.
fn runs_all_four(manifest: &Path, db: &Path) {
    let output = run(manifest, db);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(
        Store::open_read_only(db)
            .unwrap()
            .counts("tiny", None)
            .unwrap()
            .done,
        4
    );
}

fn keys(manifest: &Path) -> Vec<String> {
    Manifest::parse(&std::fs::read_to_string(manifest).unwrap())
        .unwrap()
        .expand()
        .unwrap()
        .into_iter()
        .map(|job| job.key)
        .collect()
}

/// Runs SQL statements against `db` with Python's sqlite3: a change made behind farm's back.
fn tamper(db: &Path, statements: &[&str]) {
    let status = Command::new("python3")
        .args([
            "-c",
            "import sqlite3, sys\nc = sqlite3.connect(sys.argv[1])\nfor s in sys.argv[2:]: c.execute(s)\nc.commit()",
        ])
        .arg(db)
        .args(statements)
        .status()
        .unwrap();
    assert!(status.success(), "{statements:?}");
}

fn verify(db: &Path, extra: &[&str]) -> (Option<i32>, String) {
    let output = farm()
        .args(["verify", "--db", db.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap();
    (
        output.status.code(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        ),
    )
}

/// Every kind of change the fault tests made behind farm's back is found by the audit
/// alone (no re-run compares the rows it changed), named with its job and table; a store
/// as farm wrote it passes, and `--full` re-runs whole jobs to the policy's bytes.
#[test]
fn verify_finds_rows_that_disagree_with_each_other_in_every_done_job() {
    let dir = scratch("verify-audit");
    let manifest = tiny_manifest(&dir);
    let db = dir.join("store.sqlite");
    assert!(run(&manifest, &db).status.success());
    let (code, printed) = verify(&db, &["--full"]);
    assert_eq!(code, Some(0), "{printed}");
    assert!(printed.contains("audited 4 done jobs"), "{printed}");
    assert!(printed.contains("the final policy identical"), "{printed}");

    let keys = keys(&manifest);
    let (ppo, appo) = (&keys[0], &keys[2]);
    let cases: Vec<(String, Vec<String>, &str)> = vec![
        (
            "summary".into(),
            vec![format!(
                "UPDATE summaries SET last100_mean = last100_mean + 1000 WHERE job = '{ppo}'"
            )],
            "summaries: last100_mean is",
        ),
        (
            "truncated".into(),
            vec![
                format!("DELETE FROM episodes WHERE job = '{ppo}' AND episode >= 10"),
                format!(
                    "UPDATE summaries SET episodes = 10, last100_mean = (SELECT AVG(episode_return) FROM episodes WHERE job = '{ppo}') WHERE job = '{ppo}'"
                ),
            ],
            "rows are missing",
        ),
        (
            "pull".into(),
            vec![format!(
                "DELETE FROM bandit_pulls WHERE job = '{appo}' AND update_index = (SELECT MAX(update_index) FROM bandit_pulls WHERE job = '{appo}')"
            )],
            "bandit_pulls: ",
        ),
        (
            "policy".into(),
            vec![format!(
                "UPDATE policies SET policy = substr(policy, 1, length(policy) - 4) WHERE job = '{ppo}'"
            )],
            "policies: the blob does not decode",
        ),
        (
            "config".into(),
            vec![format!(
                "UPDATE jobs SET config = replace(config, '\"gamma\":0.9', '\"gamma\":0.95') WHERE key = '{ppo}'"
            )],
            "jobs: config hashes to key",
        ),
    ];
    for (name, statements, expected) in cases {
        let copy = dir.join(format!("{name}.sqlite"));
        std::fs::copy(&db, &copy).unwrap();
        let statements: Vec<&str> = statements.iter().map(String::as_str).collect();
        tamper(&copy, &statements);
        // One episode re-run per job: the changed rows lie past what it compares.
        let (code, printed) = verify(&copy, &["--episodes", "1"]);
        assert_eq!(code, Some(1), "{name}: {printed}");
        assert!(printed.contains(expected), "{name}: {printed}");
        let culprit = if name == "pull" { appo } else { ppo };
        assert!(
            printed.contains(&format!("job {culprit}")),
            "{name}: {printed}"
        );
    }
}

/// Stores side by side hold the same keys (one manifest run twice): a finished store's
/// `farm gc` leaves the other store's checkpoints, and that store's stopped jobs continue
/// from them. It deleted them when both shared `checkpoints/`.
#[test]
fn gc_of_a_finished_store_keeps_a_sibling_stores_checkpoints() {
    let dir = scratch("gc-siblings");
    let manifest = long_jobs_manifest(&dir);
    let finished = dir.join("finished.sqlite");
    let stopped = dir.join("stopped.sqlite");
    let output = run_command(&manifest, &finished, "3")
        .args(["--checkpoint-every", "off"])
        .output()
        .unwrap();
    assert!(output.status.success());

    let child = run_command(&manifest, &stopped, "3")
        .args(["--checkpoint-every", "1h"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(20));
        assert!(started.elapsed() < Duration::from_secs(120), "no progress");
        if let Ok(store) = Store::open_read_only(&stopped)
            && let Ok(jobs) = store.jobs("long")
            && !jobs.is_empty()
            && jobs.iter().all(|j| j.episodes > 0)
        {
            break;
        }
    }
    let signal = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(signal.success());
    assert_eq!(child.wait_with_output().unwrap().status.code(), Some(130));
    let checkpoints = |db: &Path| -> Vec<PathBuf> {
        let own = db
            .with_file_name("checkpoints")
            .join(db.file_name().unwrap());
        let mut files: Vec<PathBuf> = std::fs::read_dir(own)
            .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
        files.sort();
        files
    };
    let progress = checkpoints(&stopped);
    assert!(!progress.is_empty(), "SIGTERM wrote no checkpoint");

    let gc = farm()
        .args(["gc", "--db", finished.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        gc.status.success(),
        "{}",
        String::from_utf8_lossy(&gc.stderr)
    );
    assert_eq!(
        checkpoints(&stopped),
        progress,
        "gc took the sibling's progress"
    );

    let resumed = run_command(&manifest, &stopped, "3").output().unwrap();
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{stderr}");
    assert!(stderr.contains("continues from its checkpoint"), "{stderr}");
}

/// A power cut between sqlx's creation of `_sqlx_migrations` and the first migration's
/// commit leaves that table alone, empty: the file is farm's, and the next run migrates
/// it and runs. Another program's sqlx database (migrations farm never had) is refused.
#[test]
fn a_store_cut_short_before_its_first_migration_is_migrated_onward() {
    let dir = scratch("torn-creation");
    let manifest = tiny_manifest(&dir);
    let create = "CREATE TABLE _sqlx_migrations (version BIGINT PRIMARY KEY, description TEXT NOT NULL, installed_on TIMESTAMP NOT NULL DEFAULT CURRENT_TIMESTAMP, success BOOLEAN NOT NULL, checksum BLOB NOT NULL, execution_time BIGINT NOT NULL)";
    let torn = dir.join("torn.sqlite");
    tamper(&torn, &[create]);
    runs_all_four(&manifest, &torn);

    let other = dir.join("other.sqlite");
    tamper(
        &other,
        &[
            create,
            "INSERT INTO _sqlx_migrations VALUES (20240101, 'init', CURRENT_TIMESTAMP, 1, x'00', 1)",
        ],
    );
    let output = run(&manifest, &other);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("another program"), "{stderr}");
}

/// A first run killed while SQLite wrote the new file's first pages leaves a hot journal
/// (the test's own `farm run` hit it under `kill -9`), which a read-only connection
/// cannot roll back: `farm run` refused its own new store as "not an SQLite database".
/// Now a reader says what happened and what undoes it, and `farm run` rolls the
/// transaction back (the file is empty again, a new store) and runs. Another program's
/// database with a hot journal is rolled back the same way and still refused.
#[test]
fn a_hot_journal_left_by_a_killed_first_run_is_rolled_back_by_the_next() {
    let dir = scratch("hot-journal");
    let manifest = tiny_manifest(&dir);
    // A process that dies mid-transaction after SQLite spilled pages into the file.
    let killed_mid_transaction = |db: &Path| {
        let status = Command::new("python3")
            .args([
                "-c",
                "import sqlite3, os, sys\nc = sqlite3.connect(sys.argv[1], isolation_level=None)\n\
                 c.execute('PRAGMA cache_size=2')\nc.execute('BEGIN')\nc.execute('CREATE TABLE t (x)')\n\
                 for i in range(3000): c.execute('INSERT INTO t VALUES (?)', (os.urandom(200),))\n\
                 os._exit(0)",
            ])
            .arg(db)
            .status()
            .unwrap();
        assert!(status.success());
        let mut journal = db.as_os_str().to_os_string();
        journal.push("-journal");
        assert!(Path::new(&journal).exists(), "no hot journal was left");
    };
    let new = dir.join("new.sqlite");
    killed_mid_transaction(&new);
    let status = farm()
        .args(["status", "--db", new.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert_eq!(status.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("a process was killed while writing it")
            && stderr.contains("`farm run` on this store undoes it"),
        "{stderr}"
    );
    runs_all_four(&manifest, &new);

    // Another program's database: its last commit has a table, and it stays foreign.
    let other = dir.join("other.sqlite");
    tamper(
        &other,
        &["CREATE TABLE theirs (y)", "INSERT INTO theirs VALUES (1)"],
    );
    killed_mid_transaction(&other);
    let output = run(&manifest, &other);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("another program"), "{stderr}");
    let rows = Command::new("python3")
        .args([
            "-c",
            "import sqlite3, sys; c = sqlite3.connect(sys.argv[1]); \
             print([r[0] for r in c.execute(\"SELECT name FROM sqlite_master\")], c.execute('SELECT y FROM theirs').fetchall())",
        ])
        .arg(&other)
        .output()
        .unwrap();
    assert_eq!(
        String::from_utf8_lossy(&rows.stdout).trim(),
        "['theirs'] [(1,)]",
        "the killed transaction is undone and nothing of farm's is in it"
    );
}

/// A writer killed between creating a checkpoint temporary and renaming it leaves the
/// temporary behind. The next `farm run` removes those no live process holds, in the
/// store's checkpoint directory and the shared one older farms wrote, and never one
/// that a process is writing (it holds the file's lock) or that was just made.
#[test]
fn abandoned_checkpoint_temporaries_are_removed_and_live_ones_kept() {
    let dir = scratch("temporaries");
    let manifest = tiny_manifest(&dir);
    let db = dir.join("store.sqlite");
    let shared = dir.join("checkpoints");
    let own = shared.join("store.sqlite");
    std::fs::create_dir_all(&own).unwrap();
    let key = "0123456789abcdef0123456789abcdef";
    let long_ago = SystemTime::now() - Duration::from_secs(3600);
    let make = |path: &Path, old: bool| {
        let file = std::fs::File::create(path).unwrap();
        if old {
            file.set_modified(long_ago).unwrap();
        }
        file
    };
    let abandoned = own.join(format!("{key}.ckpt.4242.0.tmp"));
    let abandoned_shared = shared.join(format!("{key}.ckpt.4242.1.tmp"));
    let written = own.join(format!("{key}.ckpt.4242.2.tmp"));
    let fresh = own.join(format!("{key}.ckpt.4242.3.tmp"));
    let not_ours = own.join("notes.tmp");
    drop(make(&abandoned, true));
    drop(make(&abandoned_shared, true));
    drop(make(&fresh, false));
    drop(make(&not_ours, true));
    let writer = make(&written, true);
    writer.lock().unwrap();

    let output = run(&manifest, &db);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(!abandoned.exists() && !abandoned_shared.exists());
    assert!(written.exists(), "a temporary being written was removed");
    assert!(fresh.exists(), "a temporary just made was removed");
    assert!(not_ours.exists(), "a file not of farm's naming was removed");

    // Its writer gone, the held one is abandoned too: gc removes it.
    drop(writer);
    let gc = farm()
        .args(["gc", "--db", db.to_str().unwrap()])
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&gc.stdout);
    assert!(gc.status.success(), "{printed}");
    assert!(!written.exists(), "{printed}");
    assert!(printed.contains("a write cut short"), "{printed}");
}

/// A job that needs more memory than the process may take (here an address-space limit)
/// did not fail: it stays pending with its reason, `farm status` shows it, the run's exit
/// status (3) says jobs were left, the jobs that fit finish, and a later run — on this
/// machine or a bigger one — takes it up again rather than skipping it as failed.
#[test]
fn a_job_that_does_not_fit_stays_pending_with_its_reason() {
    let dir = scratch("does-not-fit");
    let manifest = dir.join("big.json");
    std::fs::write(
        &manifest,
        r#"{"name": "big", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 2000}, "ppo": {"hidden": [32, 32]}},
            "variants": [{"name": "huge", "set": {"algorithm": "sac", "env": {"kind": "auv"},
                "budget": {"episodes": 5000}, "sac": {"buffer_size": 10000000}}}]}"#,
    )
    .unwrap();
    let db = dir.join("store.sqlite");
    let limited_run = || {
        Command::new("sh")
            .arg("-c")
            .arg(format!(
                "ulimit -v 1000000 && exec {} run {} --db {} --jobs 1 --quiet",
                env!("CARGO_BIN_EXE_farm"),
                manifest.display(),
                db.display()
            ))
            .output()
            .unwrap()
    };
    for attempt in 0..2 {
        let output = limited_run();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(3), "run {attempt}: {stderr}");
        assert!(stderr.contains("1 job(s) left pending"), "{stderr}");
        let store = Store::open_read_only(&db).unwrap();
        let counts = store.counts("big", None).unwrap();
        assert_eq!(
            (counts.done, counts.pending, counts.failed),
            (1, 1, 0),
            "{stderr}"
        );
        let job = store
            .jobs("big")
            .unwrap()
            .into_iter()
            .find(|j| j.status == "pending")
            .unwrap();
        assert_eq!(job.attempts, 0, "a job that never ran counts no attempt");
        let reason = job.error.unwrap_or_default();
        assert!(reason.contains("address-space limit"), "{reason}");
    }
    let status = farm()
        .args(["status", "--db", db.to_str().unwrap()])
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&status.stdout);
    assert!(printed.contains("pending sac auv"), "{printed}");
    assert!(printed.contains("address-space limit"), "{printed}");
}
