//! `farm run` through the real binary: determinism across pool sizes, kill -9 and resume,
//! concurrent runs on one store, and a failing job.

mod common;

use common::{farm, long_jobs_manifest, run_command, scratch, sql};
use farm::farm::manifest::Manifest;
use farm::farm::store::Store;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// PPO and APPO on Pendulum, small nets; `steps` sets how long each job takes.
fn manifest(dir: &Path, steps: u64) -> PathBuf {
    let text = format!(
        r#"{{"name": "tiny", "base": {{"algorithm": "ppo", "env": {{"kind": "pendulum"}},
            "budget": {{"env_steps": {steps}}}, "ppo": {{"hidden": [32, 32]}}}},
            "grid": {{"seed": {{"range": [0, 3]}}}},
            "variants": [{{"name": "appo", "set": {{"algorithm": "appo", "appo.arms": [0.1, 0.2]}}}}]}}"#
    );
    let path = dir.join("tiny.json");
    std::fs::write(&path, text).unwrap();
    path
}

fn run(manifest: &Path, db: &Path, jobs: &str) -> Output {
    run_command(manifest, db, jobs).output().unwrap()
}

/// The jobs `manifest` expands to.
fn jobs_of(manifest: &Path) -> Vec<farm::farm::manifest::Job> {
    Manifest::parse(&std::fs::read_to_string(manifest).unwrap())
        .unwrap()
        .expand()
        .unwrap()
}

/// Every job's episodes, keyed by job, and each job's (status, attempts).
fn contents(
    manifest: &Path,
    db: &Path,
) -> Vec<(String, String, i64, Vec<farm::algo::EpisodeRecord>)> {
    let jobs = jobs_of(manifest);
    let store = Store::open(db).unwrap();
    jobs.iter()
        .map(|job| {
            let (status, attempts, _) = store.job_status(&job.key).unwrap().unwrap();
            (
                job.key.clone(),
                status,
                attempts,
                store.episodes(&job.key).unwrap(),
            )
        })
        .collect()
}

fn episodes_only(
    c: &[(String, String, i64, Vec<farm::algo::EpisodeRecord>)],
) -> Vec<(String, Vec<farm::algo::EpisodeRecord>)> {
    c.iter()
        .map(|(k, _, _, e)| (k.clone(), e.clone()))
        .collect()
}

/// Sends `signal` to a running `farm run` and checks it stops as asked (exit 130).
fn stop_with(child: std::process::Child, signal: &str) -> Output {
    let sent = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let output = child.wait_with_output().unwrap();
    assert_eq!(
        output.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

#[test]
fn one_worker_and_two_workers_store_identical_episodes() {
    let dir = scratch("jobs");
    let manifest = manifest(&dir, 3000);
    let (one, two) = (dir.join("one.sqlite"), dir.join("two.sqlite"));
    assert!(run(&manifest, &one, "1").status.success());
    assert!(run(&manifest, &two, "2").status.success());
    let (a, b) = (contents(&manifest, &one), contents(&manifest, &two));
    assert!(
        a.iter()
            .all(|(_, status, attempts, episodes)| status == "done"
                && *attempts == 1
                && !episodes.is_empty())
    );
    assert_eq!(episodes_only(&a), episodes_only(&b));
    // Running again does nothing: everything is done.
    let again = run(&manifest, &two, "2");
    assert!(again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("6 already done"));
    assert_eq!(contents(&manifest, &two), b);
}

/// The `updates` table holds exactly the diagnostics each learner sent, in order, for PPO,
/// APPO and SAC (a job's own columns filled, the other learner's NULL).
#[test]
fn the_store_keeps_every_update_record_a_learner_sends() {
    let dir = scratch("updates");
    let manifest = long_jobs_manifest(&dir);
    let text = std::fs::read_to_string(&manifest)
        .unwrap()
        .replace("300000", "2048")
        .replace("8000", "1200");
    std::fs::write(&manifest, text).unwrap();
    let db = dir.join("updates.sqlite");
    assert!(run(&manifest, &db, "2").status.success());
    let store = Store::open_read_only(&db).unwrap();
    let mut learners = std::collections::BTreeSet::new();
    for job in jobs_of(&manifest) {
        let mut sent = Vec::new();
        farm::algo::train(&job.config, &mut |event| {
            if let farm::algo::TrainEvent::Update(u) = event {
                sent.push(u);
            }
            std::ops::ControlFlow::Continue(())
        })
        .unwrap();
        let stored = store.updates(&job.key).unwrap();
        assert!(!stored.is_empty(), "{}", job.key);
        // Debug text, so that a NaN (stored as NULL) compares equal to itself.
        assert_eq!(format!("{stored:?}"), format!("{sent:?}"), "{}", job.key);
        learners.insert(format!("{:?}", job.config.algorithm));
    }
    assert_eq!(learners.len(), 3, "{learners:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn kill_minus_nine_at_any_point_then_resume_loses_and_duplicates_nothing() {
    let dir = scratch("kill");
    // Each job takes about half a second, the sweep about 1.6 s on two cores, so every
    // kill lands mid-sweep.
    let manifest = manifest(&dir, 100_000);
    let reference = dir.join("reference.sqlite");
    assert!(run(&manifest, &reference, "2").status.success());
    let expected = episodes_only(&contents(&manifest, &reference));

    for (i, delay_ms) in [150u64, 600, 1100].into_iter().enumerate() {
        let db = dir.join(format!("killed-{i}.sqlite"));
        let mut child = run_command(&manifest, &db, "2")
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        if i == 0 {
            let interrupted = Store::open(&db).unwrap().counts("tiny", None).unwrap();
            assert!(
                interrupted.done < 6,
                "the kill came after the sweep ended: {interrupted:?}"
            );
        }
        let resumed = run(&manifest, &db, "2");
        assert!(
            resumed.status.success(),
            "{}",
            String::from_utf8_lossy(&resumed.stderr)
        );
        let got = contents(&manifest, &db);
        assert!(got.iter().all(|(_, status, _, _)| status == "done"));
        assert!(
            got.iter().all(|(_, _, attempts, _)| *attempts <= 2),
            "a job was redone more than once"
        );
        assert_eq!(episodes_only(&got), expected, "killed after {delay_ms} ms");
    }
}

#[test]
fn two_concurrent_runs_on_one_store_run_every_job_exactly_once() {
    let dir = scratch("concurrent");
    let manifest = manifest(&dir, 20_000);
    let db = dir.join("shared.sqlite");
    let spawn = || {
        run_command(&manifest, &db, "1")
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn(), spawn());
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(a.status.success() && b.status.success());
    let got = contents(&manifest, &db);
    assert!(
        got.iter()
            .all(|(_, status, attempts, _)| status == "done" && *attempts == 1),
        "{got:?}"
    );
    let finished = |o: &Output| String::from_utf8_lossy(&o.stderr).matches("done] ").count();
    assert_eq!(
        finished(&a) + finished(&b),
        6,
        "each job finished by exactly one of the runs"
    );
}

/// An analysis script as docs/STORE.md shows one: Python's sqlite3 opening a read-write
/// connection to `db`, counting episodes and closing it, every 5 ms until `stop` exists;
/// it prints how many connections it opened.
fn spawn_poller(db: &Path, stop: &Path) -> std::process::Child {
    Command::new("python3")
        .arg("-c")
        .arg(
            r#"
import os, sqlite3, sys, time
db, stop = sys.argv[1], sys.argv[2]
while not os.path.exists(db) and not os.path.exists(stop):
    time.sleep(0.005)
opened = 0
while not os.path.exists(stop):
    try:
        con = sqlite3.connect(db, timeout=60)
        con.execute("SELECT COUNT(*) FROM episodes").fetchone()
        con.close()
        opened += 1
    except sqlite3.Error:
        pass
    time.sleep(0.005)
print(opened)
"#,
        )
        .arg(db)
        .arg(stop)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("python3 runs")
}

/// What docs/STORE.md invites: an analysis script polling the store through ordinary
/// read-write connections (Python's sqlite3) while two `farm run`s write it. Each close
/// of such a connection tries to checkpoint and delete the WAL, which SQLite's locks must
/// prevent; when farm dropped its own fcntl locks (it opened and closed the database file
/// to flock it) the WAL went from under the writers and a sweep could vanish silently.
#[test]
fn readers_polling_with_read_write_connections_never_corrupt_a_running_sweep() {
    let dir = scratch("polling-readers");
    let first = manifest(&dir, 20_000);
    let second = dir.join("second.json");
    std::fs::write(
        &second,
        std::fs::read_to_string(&first)
            .unwrap()
            .replace(r#""name": "tiny""#, r#""name": "tiny2""#)
            .replace(r#"[0, 3]"#, r#"[3, 6]"#),
    )
    .unwrap();
    let db = dir.join("polled.sqlite");
    let stop = dir.join("stop");
    let reader = spawn_poller(&db, &stop);
    let (a, b) = (
        run_command(&first, &db, "1")
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
        run_command(&second, &db, "1")
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // While they write, SQLite's fcntl locks of the writers are on the database file.
    std::thread::sleep(Duration::from_millis(1500));
    let inode = {
        use std::os::unix::fs::MetadataExt;
        std::fs::metadata(&db).unwrap().ino()
    };
    let locks = std::fs::read_to_string("/proc/locks").unwrap();
    let posix_locks_on_store = locks
        .lines()
        .filter(|l| {
            l.contains("POSIX")
                && l.split_whitespace()
                    .any(|f| f.ends_with(&format!(":{inode}")))
        })
        .count();
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    std::fs::write(&stop, "").unwrap();
    let reader = reader.wait_with_output().unwrap();
    let opened: u64 = String::from_utf8_lossy(&reader.stdout)
        .trim()
        .parse()
        .unwrap();
    assert!(opened > 20, "the reader opened only {opened} connections");
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    assert!(
        posix_locks_on_store > 0,
        "no POSIX lock on the store while farm runs wrote it"
    );
    let integrity = Command::new("python3")
        .arg("-c")
        .arg("import sqlite3, sys; print(sqlite3.connect(sys.argv[1]).execute('PRAGMA integrity_check').fetchone()[0])")
        .arg(&db)
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&integrity.stdout).trim(), "ok");
    for manifest in [&first, &second] {
        for (key, status, attempts, episodes) in contents(manifest, &db) {
            assert_eq!((status.as_str(), attempts), ("done", 1), "job {key}");
            // 20,000 steps of 200-step Pendulum episodes.
            assert_eq!(episodes.len(), 100, "job {key}");
            assert!(
                episodes
                    .iter()
                    .enumerate()
                    .all(|(i, e)| e.index == i as u64)
            );
        }
    }
}

/// Many `farm run`s started together on a store that does not exist yet: creating the
/// schema is serialised, every process exits 0 and every job runs exactly once.
#[test]
fn racing_runs_on_a_new_store_all_succeed() {
    let dir = scratch("race");
    let manifest = manifest(&dir, 256);
    for round in 0..3 {
        let db = dir.join(format!("new-{round}.sqlite"));
        let children: Vec<_> = (0..8)
            .map(|_| {
                run_command(&manifest, &db, "1")
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for child in children {
            let output = child.wait_with_output().unwrap();
            assert!(
                output.status.success(),
                "round {round}: {}",
                String::from_utf8_lossy(&output.stderr)
            );
        }
        let got = contents(&manifest, &db);
        assert!(
            got.iter()
                .all(|(_, status, attempts, _)| status == "done" && *attempts == 1),
            "{got:?}"
        );
    }
}

#[test]
fn a_job_that_goes_non_finite_fails_with_its_reason_and_the_others_finish() {
    let dir = scratch("fail");
    let text = r#"{"name": "bad", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
        "budget": {"env_steps": 2048}, "ppo": {"hidden": [16, 16]}}, "grid": {"seed": [0, 1]},
        "variants": [{"name": "nan", "set": {"ppo.learning_rate": 1e30, "ppo.max_grad_norm": 1e30},
                      "grid": {"seed": [0]}}]}"#;
    let manifest = dir.join("bad.json");
    std::fs::write(&manifest, text).unwrap();
    let db = dir.join("bad.sqlite");
    let output = run(&manifest, &db, "2");
    assert_eq!(output.status.code(), Some(1));
    let jobs = Manifest::parse(text).unwrap().expand().unwrap();
    let store = Store::open(&db).unwrap();
    for job in &jobs {
        let (status, _, error) = store.job_status(&job.key).unwrap().unwrap();
        if job.variant.as_deref() == Some("nan") {
            assert_eq!(status, "failed");
            assert!(
                error.unwrap().contains("non-finite"),
                "the reason is stored"
            );
        } else {
            assert_eq!(status, "done");
        }
    }
    drop(store);
    // The failed group's wall time is 0, not "-0.00" (an empty f64 sum is −0).
    let report = farm()
        .args(["report", "--db", db.to_str().unwrap()])
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&report.stdout);
    assert!(report.status.success(), "{table}");
    assert!(table.contains("nan") && !table.contains("-0.00"), "{table}");
}

/// A store with no sweeps says so: `status` in a line, `report` and `plot` with exit 2.
#[test]
fn an_empty_store_says_so() {
    let dir = scratch("empty");
    let db = dir.join("empty.sqlite");
    drop(Store::open(&db).unwrap());
    let db = db.to_str().unwrap();
    let status = farm().args(["status", "--db", db]).output().unwrap();
    assert!(status.status.success());
    assert!(String::from_utf8_lossy(&status.stdout).contains("no sweeps yet"));
    for command in ["report", "plot"] {
        let output = farm().args([command, "--db", db]).output().unwrap();
        assert_eq!(output.status.code(), Some(2), "{command}");
        assert!(String::from_utf8_lossy(&output.stderr).contains("holds no sweeps yet"));
    }
}

#[test]
fn every_class_of_bad_manifest_exits_2_with_its_message_and_leaves_the_store_alone() {
    let dir = scratch("badmanifest");
    // A store with a finished sweep in it, which no refused manifest may change.
    let good = manifest(&dir, 1024);
    let db = dir.join("existing.sqlite");
    assert!(run(&good, &db, "2").status.success());
    let before = contents(&good, &db);
    for (text, expected) in [
        (r#"{"name": "x", "grdi": {}}"#, "unknown field `grdi`"),
        (
            r#"{"name": "x", "grid": {"ppo.learning_rat": [0.1]}}"#,
            "ppo.learning_rat: unknown field `learning_rat`",
        ),
        (r#"{"name": "x", "base": {"seed": "zero"}}"#, "seed"),
        (
            r#"{"name": "x", "base": {"algorithm": "dqn"}}"#,
            "algorithm: unknown variant `dqn`",
        ),
        (
            r#"{"name": "x", "grid": {"env.difficulty": ["brutal"]}}"#,
            "unknown variant `brutal`, expected one of `easy`, `medium`, `hard`",
        ),
        (
            r#"{"name": "x", "grid": {"appo.arms": ["arms7"]}}"#,
            "unknown arm set `arms7`: expected arms6, arms9, arms12",
        ),
        (
            r#"{"name": "x", "grid": {"seed": []}}"#,
            "grid.seed: an axis needs at least one value",
        ),
        (
            r#"{"name": "x", "grid": {"seed": [3, 3]}}"#,
            "duplicate job",
        ),
        (
            r#"{"name": "x", "base": {"budget": {"env_steps": 0}}}"#,
            "budget.env_steps: must be positive",
        ),
        ("{not json", "not valid JSON"),
        (
            r#"{"name": "x", "grid": {"seed": {"range": [-9223372036854775808, 9223372036854775807]}}}"#,
            "a range may hold at most 100000 values",
        ),
        (
            r#"{"name": "x", "grid": {"seed": {"range": [0, 100000]}, "ppo.learning_rate": {"range": [1, 100001]}}}"#,
            "the sweep expands to 10000000000 jobs, more than max_jobs = 1000000",
        ),
        (
            r#"{"name": "x", "base": {"ppo": {"rollout": {"steps": 4294967295}}}}"#,
            "rollout.steps × num_envs must be at most 1000000",
        ),
        (
            r#"{"name": "x", "base": {"algorithm": "sac", "sac": {"buffer_size": 100000000000}}}"#,
            "sac.buffer_size: buffer_size must be at most 10000000",
        ),
        (
            r#"{"name": "x", "grid": {"seed": [0]}, "grid": {"seed": [1]}}"#,
            "grid: given twice in one object",
        ),
        ("\u{feff}{\"name\": \"x\"}", "byte-order mark"),
        (
            r#"{"name": "../escaped"}"#,
            "name: `../escaped` may use only letters",
        ),
        (
            r#"{"name": "x", "variants": [{"name": "a/b", "set": {"seed": 1}}]}"#,
            "variants[0].name:",
        ),
    ] {
        let path = dir.join("bad.json");
        std::fs::write(&path, text).unwrap();
        for store in [db.clone(), dir.join("never.sqlite")] {
            let output = run(&path, &store, "1");
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert_eq!(output.status.code(), Some(2), "{text}: {stderr}");
            assert!(
                stderr.contains(expected),
                "{text}: expected {expected:?} in {stderr}"
            );
        }
        assert!(
            !dir.join("never.sqlite").exists(),
            "{text}: a store was created"
        );
    }
    // Files that are not manifests, and bad flags, are bad input too; no store appears.
    let not_utf8 = dir.join("latin1.json");
    std::fs::write(&not_utf8, b"{\"name\": \"caf\xe9\"}").unwrap();
    for (manifest, jobs, expected) in [
        (dir.join("missing.json"), "1", "no such file"),
        (dir.to_path_buf(), "1", "is a directory"),
        (not_utf8, "1", "is not UTF-8 text"),
        (good.clone(), "0", "--jobs must be at least 1"),
    ] {
        let store = dir.join("never.sqlite");
        let output = run(&manifest, &store, jobs);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{manifest:?}: {stderr}");
        assert!(
            stderr.contains(expected),
            "expected {expected:?} in {stderr}"
        );
        assert!(!store.exists(), "{manifest:?}: a store was created");
    }
    assert_eq!(contents(&good, &db), before);
}

#[test]
fn plan_shows_what_the_store_already_has() {
    let dir = scratch("plan");
    let manifest = manifest(&dir, 1024);
    let db = dir.join("plan.sqlite");
    let plan = |db: &Path| {
        let output = farm()
            .args([
                "plan",
                manifest.to_str().unwrap(),
                "--db",
                db.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        String::from_utf8_lossy(&output.stdout).to_string()
    };
    assert!(plan(&db).contains("6 jobs, 0 already done"));
    assert!(!db.exists(), "plan never creates a store");
    assert!(run(&manifest, &db, "2").status.success());
    let after = plan(&db);
    assert!(after.contains("6 jobs, 6 already done"), "{after}");
    assert_eq!(
        after
            .lines()
            .filter(|l| l.split_whitespace().nth(2) == Some("done"))
            .count(),
        6
    );
}

#[test]
fn status_and_report_summarise_the_store() {
    let dir = scratch("report");
    let manifest = manifest(&dir, 2048);
    let db = dir.join("report.sqlite");
    assert!(run(&manifest, &db, "2").status.success());

    let status = farm()
        .args(["status", "--db", db.to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(
        text.contains("tiny: 6 jobs — 6 done, 0 running, 0 pending, 0 failed"),
        "{text}"
    );
    // Nothing left is 0 s of worker time, not the −0 an empty float sum gives.
    assert!(text.contains("0 left ≈ 0 s of worker time"), "{text}");

    let report = farm()
        .args(["report", "--db", db.to_str().unwrap(), "--format", "json"])
        .output()
        .unwrap();
    assert!(
        report.status.success(),
        "{}",
        String::from_utf8_lossy(&report.stderr)
    );
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&report.stdout).unwrap();
    assert_eq!(
        rows.len(),
        2,
        "PPO and the APPO variant, seeds pooled: {rows:?}"
    );
    // Check one group's statistics against the stored summaries.
    let store = Store::open(&db).unwrap();
    let ppo: Vec<f64> = store
        .jobs("tiny")
        .unwrap()
        .iter()
        .filter(|j| j.algorithm == "ppo")
        .map(|j| j.summary.as_ref().unwrap().last100_mean)
        .collect();
    let mean = ppo.iter().sum::<f64>() / 3.0;
    let std = (ppo.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
    let row = rows.iter().find(|r| r["algorithm"] == "ppo").unwrap();
    assert_eq!(row["seeds_done"], 3);
    assert!((row["last100_mean"].as_f64().unwrap() - mean).abs() < 1e-9);
    assert!((row["last100_mean_std"].as_f64().unwrap() - std).abs() < 1e-9);

    let by_seed = farm()
        .args([
            "report",
            "--db",
            db.to_str().unwrap(),
            "--format",
            "csv",
            "--group-by",
            "seed",
        ])
        .output()
        .unwrap();
    let csv = String::from_utf8_lossy(&by_seed.stdout);
    assert_eq!(csv.lines().count(), 1 + 3, "{csv}");
    assert!(csv.starts_with("sweep,seed,seeds_done"));
}

/// `farm status`'s time left: each unfinished job at its variant's (or algorithm's)
/// mean, shared among the workers running now (live heartbeats), whatever else the
/// store's finish times say.
#[test]
fn status_shares_the_time_left_among_the_workers_running_now() {
    let dir = scratch("status_time_left");
    let manifest = manifest(&dir, 2048);
    let db = dir.join("status.sqlite");
    assert!(run(&manifest, &db, "2").status.success());
    let jobs = Store::open(&db).unwrap().jobs("tiny").unwrap();
    let ppo: Vec<&str> = jobs
        .iter()
        .filter(|j| j.algorithm == "ppo")
        .map(|j| j.key.as_str())
        .collect();
    // The one PPO job left finished took 1000 s, in a run two days ago; two PPO jobs
    // run from their start, with owners alive now.
    sql(
        &db,
        "UPDATE summaries SET wall_seconds = 1000 WHERE job = ?1;
         UPDATE jobs SET finished_at = unixepoch() - 172800 WHERE key = ?1",
        ppo[2],
    );
    let restart = |key: &str, heartbeat_age: u32| {
        sql(
            &db,
            &format!(
                "DELETE FROM summaries WHERE job = ?1; DELETE FROM episodes WHERE job = ?1;
                 UPDATE jobs SET status = 'running', finished_at = NULL,
                     heartbeat = unixepoch() - {heartbeat_age} WHERE key = ?1"
            ),
            key,
        )
    };
    restart(ppo[0], 0);
    restart(ppo[1], 0);
    let status = || {
        let out = farm()
            .args(["status", "--db", db.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(out.status.success());
        String::from_utf8(out.stdout).unwrap()
    };
    let text = status();
    assert!(
        text.contains("2 left ≈ 2000 s of worker time")
            && text.contains("≈ 1000 s of wall time with the 2 jobs running now"),
        "{text}"
    );
    // An owner not heard from for an hour is gone: one worker is left to run both.
    restart(ppo[1], 3600);
    let text = status();
    assert!(
        text.contains("≈ 2000 s of wall time with the 1 job running now"),
        "{text}"
    );
    restart(ppo[0], 3600);
    let text = status();
    assert!(text.contains("no wall time: no job is running"), "{text}");
}

#[test]
fn ctrl_c_stops_at_an_episode_boundary_and_the_rerun_completes_the_sweep() {
    let dir = scratch("sigint");
    let manifest = manifest(&dir, 100_000);
    let reference = dir.join("reference.sqlite");
    assert!(run(&manifest, &reference, "2").status.success());
    let expected = episodes_only(&contents(&manifest, &reference));

    let db = dir.join("interrupted.sqlite");
    let child = run_command(&manifest, &db, "2")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(400));
    stop_with(child, "-INT");
    // A stopped sweep's .sqlite alone holds everything: the WAL was folded at exit.
    let wal = db.with_file_name("interrupted.sqlite-wal");
    assert!(
        std::fs::metadata(&wal).map_or(true, |m| m.len() == 0),
        "Ctrl-C left a WAL of {} bytes beside the store",
        std::fs::metadata(&wal).map_or(0, |m| m.len())
    );
    let stopped = contents(&manifest, &db);
    assert!(
        stopped
            .iter()
            .all(|(_, status, _, _)| status == "done" || status == "pending"),
        "{stopped:?}"
    );
    assert!(
        stopped.iter().any(|(_, status, _, _)| status == "pending"),
        "the interrupt came too late to test"
    );
    for (_, status, _, episodes) in &stopped {
        if status == "pending" {
            assert!(
                episodes.is_empty(),
                "a stopped job's partial rows are discarded"
            );
        }
    }
    assert!(run(&manifest, &db, "2").status.success());
    assert_eq!(episodes_only(&contents(&manifest, &db)), expected);
}

/// A finished job keeps its final policy bit for bit: `farm eval` and `farm env render
/// --policy-from-job` act with it later.
#[test]
fn finished_jobs_keep_their_final_policy_for_eval_and_render() {
    let dir = scratch("policies");
    let manifest = dir.join("auv.json");
    std::fs::write(
        &manifest,
        r#"{"name": "auv_policies", "base": {"algorithm": "ppo",
            "env": {"kind": "auv", "max_episode_steps": 60}, "budget": {"episodes": 3},
            "ppo": {"hidden": [16, 16], "rollout": {"steps": 64}}},
            "variants": [{"name": "sac", "set": {"algorithm": "sac", "sac.hidden": [16, 16],
                          "sac.learning_starts": 50, "sac.batch_size": 32}}]}"#,
    )
    .unwrap();
    let db = dir.join("policies.sqlite");
    let output = run(&manifest, &db, "2");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let store = Store::open(&db).unwrap();
    for job in store.jobs("auv_policies").unwrap() {
        let blob = store
            .policy(&job.key)
            .unwrap()
            .expect("a done job has a policy");
        let stored = farm::algo::Policy::from_blob(&blob).unwrap();
        let config: farm::algo::RunConfig = serde_json::from_value(
            serde_json::from_str::<serde_json::Value>(
                &store.jobs_by_key_prefix(&job.key).unwrap()[0].1,
            )
            .unwrap(),
        )
        .unwrap();
        let trained = farm::algo::train(&config, &mut |_| std::ops::ControlFlow::Continue(()))
            .unwrap()
            .policy;
        assert_eq!(
            stored, trained,
            "{}: the stored policy is the final one",
            job.algorithm
        );

        let eval = farm()
            .args([
                "eval",
                "--db",
                db.to_str().unwrap(),
                "--job",
                &job.key[..12],
            ])
            .args(["--episodes", "4"])
            .output()
            .unwrap();
        assert!(
            eval.status.success(),
            "{}",
            String::from_utf8_lossy(&eval.stderr)
        );
        let summary: serde_json::Value = serde_json::from_slice(&eval.stdout).unwrap();
        assert_eq!(summary["job"], job.key.as_str());
        assert_eq!(summary["episodes"], 4);
        let rates = ["success_rate", "collision_rate", "timeout_rate"]
            .map(|r| summary[r].as_f64().unwrap());
        assert!((rates.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{summary}");
        assert_eq!(summary["layout_seed"], summary["seed"], "{summary}");
        // Held-out layouts: another layout seed puts the same starts' episodes on
        // obstacles the policy never trained among.
        let held_out = farm()
            .args(["eval", "--db", db.to_str().unwrap(), "--job", &job.key])
            .args(["--episodes", "4", "--layout-seed", "12345"])
            .output()
            .unwrap();
        assert!(held_out.status.success());
        let held_out: serde_json::Value = serde_json::from_slice(&held_out.stdout).unwrap();
        assert_eq!(held_out["layout_seed"], 12345);
        assert_ne!(
            held_out["mean_return"], summary["mean_return"],
            "{held_out}"
        );

        let svg = dir.join(format!("{}.svg", job.algorithm));
        let render = farm()
            .args(["env", "render", "--db", db.to_str().unwrap()])
            .args([
                "--policy-from-job",
                &job.key,
                "--out",
                svg.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(
            render.status.success(),
            "{}",
            String::from_utf8_lossy(&render.stderr)
        );
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(
            text.contains(&format!("job {} path", &job.key[..12])),
            "{text}"
        );
    }
    let missing = farm()
        .args([
            "eval",
            "--db",
            db.to_str().unwrap(),
            "--job",
            "ffffffffffffffff",
        ])
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("no job with key"));
}

/// After `farm run` exits, the `.sqlite` file alone holds everything: the WAL has been
/// folded in, so the file can be copied or committed as it is.
#[test]
fn a_clean_exit_leaves_no_wal_behind() {
    let dir = scratch("wal");
    let manifest = manifest(&dir, 1024);
    let db = dir.join("store.sqlite");
    assert!(run(&manifest, &db, "2").status.success());
    let wal = dir.join("store.sqlite-wal");
    assert!(
        !wal.exists() || std::fs::metadata(&wal).unwrap().len() == 0,
        "the WAL was left behind"
    );
    let alone = dir.join("copy").join("store.sqlite");
    std::fs::create_dir_all(alone.parent().unwrap()).unwrap();
    std::fs::copy(&db, &alone).unwrap();
    assert_eq!(contents(&manifest, &alone), contents(&manifest, &db));
}

/// `status`, `report`, `plot` and `plan --db` open the store read-only: a file that is not
/// a farm store is refused (exit 2) and keeps every byte, and a farm store is left as it
/// was, with no WAL switched on or created.
#[test]
fn readers_never_write() {
    let dir = scratch("readers");
    let foreign = dir.join("foreign.sqlite");
    {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        runtime.block_on(async {
            use sqlx::ConnectOptions;
            let mut conn = sqlx::sqlite::SqliteConnectOptions::new()
                .filename(&foreign)
                .create_if_missing(true)
                .journal_mode(sqlx::sqlite::SqliteJournalMode::Delete)
                .connect()
                .await
                .unwrap();
            sqlx::query("CREATE TABLE someone_elses (x)")
                .execute(&mut conn)
                .await
                .unwrap();
            sqlx::Connection::close(conn).await.unwrap();
        });
    }
    let empty = dir.join("empty.sqlite");
    std::fs::write(&empty, b"").unwrap();
    let text = dir.join("notes.sqlite");
    std::fs::write(&text, b"just some notes, not a database at all").unwrap();
    let manifest = manifest(&dir, 1024);
    let farm_store = dir.join("farm.sqlite");
    assert!(run(&manifest, &farm_store, "2").status.success());
    let manifest = manifest.to_str().unwrap().to_string();
    let figures = dir.join("figures");

    let readers = |db: &Path| -> Vec<Vec<String>> {
        let db = db.to_str().unwrap().to_string();
        let figures = figures.to_str().unwrap().to_string();
        [
            vec!["status", "--db", &db],
            vec!["report", "--db", &db],
            vec!["plot", "--db", &db, "--out", &figures],
            vec!["plan", &manifest, "--db", &db],
        ]
        .into_iter()
        .map(|args| args.into_iter().map(String::from).collect())
        .collect()
    };
    let side_files = |db: &Path| {
        ["-wal", "-shm", "-journal"]
            .map(|suffix| PathBuf::from(format!("{}{suffix}", db.display())).exists())
    };
    for (db, expected) in [
        (&foreign, "not a farm store"),
        (&empty, "not a farm store"),
        (&text, "not an SQLite database"),
    ] {
        let before = std::fs::read(db).unwrap();
        for args in readers(db) {
            let output = farm().args(&args).output().unwrap();
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
            assert!(stderr.contains(expected), "{args:?}: {stderr}");
            assert_eq!(
                std::fs::read(db).unwrap(),
                before,
                "{args:?} changed {db:?}"
            );
            assert_eq!(side_files(db), [false; 3], "{args:?} made side files");
        }
    }
    let before = std::fs::read(&farm_store).unwrap();
    for args in readers(&farm_store) {
        let output = farm().args(&args).output().unwrap();
        assert!(
            output.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        assert_eq!(
            std::fs::read(&farm_store).unwrap(),
            before,
            "{args:?} changed the store"
        );
    }
}

/// Everything a job stores but its timing: episodes, bandit pulls, learner diagnostics,
/// final policy bits.
type JobRows = (
    String,
    Vec<farm::algo::EpisodeRecord>,
    Vec<farm::algo::BanditPullRecord>,
    Vec<farm::algo::UpdateRecord>,
    Option<Vec<u8>>,
);

fn all_rows(manifest: &Path, db: &Path) -> Vec<JobRows> {
    let jobs = jobs_of(manifest);
    let store = Store::open(db).unwrap();
    jobs.iter()
        .map(|job| {
            let (status, _, _) = store.job_status(&job.key).unwrap().unwrap();
            assert_eq!(status, "done", "{}", job.key);
            (
                job.key.clone(),
                store.episodes(&job.key).unwrap(),
                store.bandit_pulls(&job.key).unwrap(),
                store.updates(&job.key).unwrap(),
                store.policy(&job.key).unwrap(),
            )
        })
        .collect()
}

/// Polls the store at `db` (read-only, while a `farm run` writes it) until `ready` says
/// so; a store not yet created or busy is polled again. Fails after two minutes.
fn wait_for(
    db: &Path,
    mut ready: impl FnMut(&Store) -> Result<bool, farm::farm::store::StoreError>,
) {
    let started = std::time::Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(20));
        assert!(started.elapsed() < Duration::from_secs(120), "no progress");
        if let Ok(store) = Store::open_read_only(db)
            && let Ok(true) = ready(&store)
        {
            return;
        }
    }
}

/// Where `farm run --db DB` writes its checkpoints: `checkpoints/<store file name>/`.
fn checkpoint_dir(db: &Path) -> PathBuf {
    db.with_file_name("checkpoints")
        .join(db.file_name().unwrap())
}

fn checkpoint_files(db: &Path) -> usize {
    std::fs::read_dir(checkpoint_dir(db))
        .map(|d| {
            d.filter(|e| {
                e.as_ref()
                    .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "ckpt"))
            })
            .count()
        })
        .unwrap_or(0)
}

/// A name planted where checkpoints are written (a symlink to a file elsewhere, at the
/// temporary name farm once used) is never followed: the file it points to keeps its
/// bytes, and the sweep's checkpoints are still written and used.
#[test]
fn a_planted_symlink_in_the_checkpoint_directory_is_never_written_through() {
    let dir = scratch("checkpoint-symlink");
    let manifest = long_jobs_manifest(&dir);
    let db = dir.join("store.sqlite");
    let victim = dir.join("precious.txt");
    std::fs::write(&victim, "not a checkpoint").unwrap();
    let checkpoints = checkpoint_dir(&db);
    std::fs::create_dir_all(&checkpoints).unwrap();
    for job in jobs_of(&manifest) {
        for name in [
            format!("{}.ckpt.tmp", job.key),
            format!("{}.ckpt.{}.0.tmp", job.key, std::process::id() + 1),
        ] {
            std::os::unix::fs::symlink(&victim, checkpoints.join(name)).unwrap();
        }
    }
    let mut child = run_command(&manifest, &db, "2")
        .args(["--checkpoint-every", "100ms"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for(&db, |_| Ok(checkpoint_files(&db) > 0));
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(
        std::fs::read_to_string(&victim).unwrap(),
        "not a checkpoint"
    );
    let resumed = run_command(&manifest, &db, "2")
        .args(["--checkpoint-every", "100ms"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{stderr}");
    assert!(stderr.contains("continues from its checkpoint"), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(&victim).unwrap(),
        "not a checkpoint"
    );
}

#[test]
fn a_job_killed_mid_training_continues_from_its_checkpoint_bit_for_bit() {
    let dir = scratch("checkpoint-kill");
    let manifest = long_jobs_manifest(&dir);
    let reference = dir.join("reference.sqlite");
    let output = run_command(&manifest, &reference, "2")
        .args(["--checkpoint-every", "off"])
        .output()
        .unwrap();
    assert!(output.status.success());
    let expected = all_rows(&manifest, &reference);

    // Two kill points, found by watching the store rather than a clock (the speed of a
    // test machine varies): as soon as a running job has written a checkpoint, and once a
    // job is done while another is still mid-training with one.
    for (i, jobs_done) in [0u64, 1].into_iter().enumerate() {
        let db = dir
            .join(format!("killed-{i}").as_str())
            .join("store.sqlite");
        std::fs::create_dir_all(db.parent().unwrap()).unwrap();
        let mut child = run_command(&manifest, &db, "2")
            .args(["--checkpoint-every", "100ms"])
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        wait_for(&db, |store| {
            let counts = store.counts("long", None)?;
            assert!(
                counts.done < 3,
                "the sweep ended before the kill point: make the jobs longer"
            );
            Ok(counts.done >= jobs_done && counts.running > 0 && checkpoint_files(&db) > 0)
        });
        child.kill().unwrap(); // SIGKILL: no chance to write anything more
        child.wait().unwrap();
        let interrupted = Store::open(&db).unwrap().counts("long", None).unwrap();
        assert!(interrupted.done < 3, "the kill came after the sweep ended");
        assert!(checkpoint_files(&db) > 0);
        let resumed = run_command(&manifest, &db, "2")
            .args(["--checkpoint-every", "100ms"])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&resumed.stderr);
        assert!(resumed.status.success(), "{stderr}");
        assert!(
            stderr.contains("continues from its checkpoint"),
            "no job resumed: {stderr}"
        );
        assert!(
            all_rows(&manifest, &db) == expected,
            "killed with {jobs_done} jobs done: the resumed sweep differs from the uninterrupted one"
        );
        assert_eq!(
            checkpoint_files(&db),
            0,
            "finished jobs leave no checkpoint"
        );
    }
}

#[test]
fn sigterm_checkpoints_and_releases_then_a_corrupt_checkpoint_restarts_with_a_warning() {
    let dir = scratch("checkpoint-term");
    let manifest = long_jobs_manifest(&dir);
    let reference = dir.join("reference.sqlite");
    assert!(
        run_command(&manifest, &reference, "2")
            .args(["--checkpoint-every", "off"])
            .output()
            .unwrap()
            .status
            .success()
    );
    let expected = all_rows(&manifest, &reference);

    let db = dir.join("store.sqlite");
    let child = run_command(&manifest, &db, "3")
        .args(["--checkpoint-every", "1h"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Signal once every job has stored episodes (they are all running then).
    wait_for(&db, |store| {
        let jobs = store.jobs("long")?;
        assert!(
            jobs.iter().all(|j| j.status != "done"),
            "a job finished before all had started: make the jobs longer"
        );
        Ok(jobs.len() == 3 && jobs.iter().all(|j| j.status == "running" && j.episodes > 0))
    });
    stop_with(child, "-TERM");
    // The hour-long interval never came: these checkpoints are the SIGTERM's. Every job
    // that was stopped has one; a job whose budget ran out before its next resumable
    // point finished instead (and has none).
    let store = Store::open(&db).unwrap();
    let counts = store.counts("long", None).unwrap();
    assert_eq!(counts.running, 0, "every claim was released: {counts:?}");
    let dir = checkpoint_dir(&db);
    let mut stopped = Vec::new();
    for job in jobs_of(&manifest) {
        let (status, _, _) = store.job_status(&job.key).unwrap().unwrap();
        let has = farm::farm::checkpoint::path(&dir, &job.key).exists();
        assert_eq!(status == "pending", has, "{status} job, checkpoint: {has}");
        if has {
            stopped.push(job);
        }
    }
    drop(store);
    assert!(
        stopped.len() >= 2,
        "{} jobs were stopped: make the jobs longer",
        stopped.len()
    );

    // Give the second stopped job the first one's state under its own key (intact bytes,
    // another algorithm: a state that does not fit), then damage the first one's file:
    // both start over with a warning, any third resumes.
    let (first, second) = (&stopped[0], &stopped[1]);
    let checkpoint = farm::farm::checkpoint::read(&dir, &first.key)
        .unwrap()
        .unwrap();
    farm::farm::checkpoint::write(&dir, &second.key, &checkpoint).unwrap();
    let path = farm::farm::checkpoint::path(&dir, &first.key);
    let mut bytes = std::fs::read(&path).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&path, bytes).unwrap();
    let misfit = format!(
        "it holds a {} run, the config is {}",
        first.config.algorithm.as_str(),
        second.config.algorithm.as_str()
    );

    let resumed = run_command(&manifest, &db, "2")
        .args(["--checkpoint-every", "1h"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{stderr}");
    assert_eq!(
        stderr.matches("starts again from episode 0").count(),
        2,
        "{stderr}"
    );
    assert!(stderr.contains("checksum mismatch"), "{stderr}");
    assert!(stderr.contains(&misfit), "{stderr}");
    assert_eq!(
        stderr.matches("continues from its checkpoint").count(),
        stopped.len() - 2,
        "an intact checkpoint resumes: {stderr}"
    );
    assert!(all_rows(&manifest, &db) == expected);
}

/// `farm verify` re-runs stored jobs' first episodes: a store this code made passes, a
/// store with one changed bit in one episode fails naming that episode (exit 1), and a
/// job from an older numerics revision is reported as not reproducible, never as passed.
#[test]
fn verify_passes_on_a_fresh_store_and_names_the_first_changed_episode() {
    let dir = scratch("verify");
    let manifest = manifest(&dir, 4_000);
    let db = dir.join("store.sqlite");
    assert!(run(&manifest, &db, "2").status.success());
    let verify = |extra: &[&str]| {
        let mut args = vec!["verify", "--db", db.to_str().unwrap()];
        args.extend_from_slice(extra);
        farm().args(&args).output().unwrap()
    };
    let passed = verify(&["--sample", "6"]);
    let stdout = String::from_utf8_lossy(&passed.stdout);
    assert!(
        passed.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&passed.stderr)
    );
    assert!(stdout.contains("and re-ran 6"), "{stdout}");
    let sql = |statement: &str| {
        let status = Command::new("python3")
            .args([
                "-c",
                "import sqlite3, sys; c = sqlite3.connect(sys.argv[1]); c.execute(sys.argv[2]); c.commit()",
            ])
            .arg(&db)
            .arg(statement)
            .status()
            .unwrap();
        assert!(status.success());
    };
    sql("UPDATE episodes SET episode_return = episode_return + 1e-9 WHERE episode = 3");
    let failed = verify(&[]);
    let stdout = String::from_utf8_lossy(&failed.stdout);
    assert_eq!(failed.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("episodes row 3: re-run"), "{stdout}");
    sql("UPDATE jobs SET numerics = NULL");
    let older = verify(&[]);
    assert_eq!(older.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&older.stdout).contains("made by numerics revision 1"));
}

/// No output path may land on the store: a report page, a render or a plot written over
/// it (directly or through a symlink) would destroy the experiment. Refused with exit 2,
/// every byte of the store kept.
#[test]
fn no_command_writes_its_output_over_the_store() {
    let dir = scratch("outputs");
    let manifest = manifest(&dir, 1_000);
    let db = dir.join("store.sqlite");
    assert!(run(&manifest, &db, "2").status.success());
    let link = dir.join("innocent.html");
    std::os::unix::fs::symlink(&db, &link).unwrap();
    let before = std::fs::read(&db).unwrap();
    let db_arg = db.to_str().unwrap();
    let wal = format!("{db_arg}-wal");
    for args in [
        vec!["report", "--db", db_arg, "--html", db_arg],
        vec!["report", "--db", db_arg, "--html", link.to_str().unwrap()],
        vec!["report", "--db", db_arg, "--html", &wal],
        vec!["env", "render", "--db", db_arg, "--out", db_arg],
        vec!["env", "render", "--out", link.to_str().unwrap()],
    ] {
        let output = farm().args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains("refusing to write"), "{args:?}: {stderr}");
        assert_eq!(
            std::fs::read(&db).unwrap(),
            before,
            "{args:?} changed the store"
        );
    }
}

/// Inputs that used to panic or to give a wrong answer silently: each is now exit 2 with
/// the name of what is wrong.
#[test]
fn hostile_inputs_get_clear_errors_and_csv_cells_stay_in_their_columns() {
    let dir = scratch("hostile");
    let manifest = manifest(&dir, 1_000);
    let db = dir.join("store.sqlite");
    for (extra, says) in [
        (
            vec!["--checkpoint-every", "99999999999999999999h"],
            "at most a year",
        ),
        (
            vec!["--checkpoint-every", "18446744073709551616s"],
            "at most a year",
        ),
        (vec!["--jobs", "100000"], "at most 1024 worker threads"),
    ] {
        let output = farm()
            .args([
                "run",
                manifest.to_str().unwrap(),
                "--db",
                db.to_str().unwrap(),
            ])
            .args(&extra)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{extra:?}: {stderr}");
        assert!(stderr.contains(says), "{extra:?}: {stderr}");
    }
    // List-valued grid values in CSV.
    let lists = dir.join("lists.json");
    std::fs::write(
        &lists,
        r#"{"name": "lists", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 600}},
            "grid": {"ppo.hidden": [[16, 16], [8]], "seed": {"range": [0, 1]}}}"#,
    )
    .unwrap();
    assert!(run(&lists, &db, "2").status.success());
    let report = |extra: &[&str]| {
        let mut args = vec!["report", "--db", db.to_str().unwrap(), "--sweep", "lists"];
        args.extend_from_slice(extra);
        farm().args(&args).output().unwrap()
    };
    let csv = report(&["--format", "csv"]);
    assert!(csv.status.success());
    let parsed = Command::new("python3")
        .args([
            "-c",
            "import csv, sys; rows = list(csv.reader(sys.stdin)); \
             print(len(rows), sorted({len(r) for r in rows}), rows[1][rows[0].index('ppo.hidden')])",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .and_then(|mut child| {
            use std::io::Write;
            child.stdin.take().unwrap().write_all(&csv.stdout)?;
            child.wait_with_output()
        })
        .unwrap();
    let parsed = String::from_utf8_lossy(&parsed.stdout);
    // Header and two groups, every row as wide as the header, the list in one cell.
    assert!(parsed.starts_with("3 ["), "{parsed}");
    assert!(!parsed.contains(", "), "rows of different widths: {parsed}");
    assert!(
        parsed.trim_end().ends_with("[16,16]") || parsed.trim_end().ends_with("[8]"),
        "{parsed}"
    );
    // A typo in --group-by.
    let typo = report(&["--group-by", "algoritm"]);
    let stderr = String::from_utf8_lossy(&typo.stderr);
    assert_eq!(typo.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--group-by algoritm: no such field") && stderr.contains("algorithm"),
        "{stderr}"
    );
}

/// `farm run M 2>&1 | head -1`: the reader closes the pipe after one line. The run must
/// neither panic nor leave a job `running`: it finishes the sweep and exits 0.
#[test]
fn a_closed_stderr_never_kills_a_run() {
    use std::io::BufRead;
    let dir = scratch("closed-pipe");
    let manifest = manifest(&dir, 2_000);
    let db = dir.join("store.sqlite");
    let mut child = run_command(&manifest, &db, "2")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    {
        let mut first = String::new();
        std::io::BufReader::new(child.stderr.take().unwrap())
            .read_line(&mut first)
            .unwrap();
        assert!(!first.is_empty());
    } // the read end closes here
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    for (key, status, _, _) in contents(&manifest, &db) {
        assert_eq!(status, "done", "job {key}");
    }
}

/// A store with one finished PPO job on the AUV site (three short episodes, small
/// networks) and its key: a policy to evaluate and render, made by this farm.
fn finished_auv_job(dir: &Path) -> (PathBuf, String) {
    let text = r#"{"name": "auv-tiny", "base": {"algorithm": "ppo", "env": {"kind": "auv"},
        "budget": {"episodes": 3}, "ppo": {"hidden": [16, 16], "rollout": {"steps": 256}}}}"#;
    let manifest = dir.join("auv-tiny.json");
    std::fs::write(&manifest, text).unwrap();
    let db = dir.join("auv.sqlite");
    let output = run(&manifest, &db, "1");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let key = jobs_of(&manifest).remove(0).key;
    (db, key)
}

/// Replaces a job's stored config with the text an older farm stored for a PPO job on
/// the easy site (`tests/fixtures/older_farm_config.json`: its APPO bandit section has a
/// shape this farm no longer reads).
fn store_older_farms_config(db: &Path, key: &str) {
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/older_farm_config.json");
    let status = Command::new("python3")
        .args([
            "-c",
            "import sqlite3, sys; c = sqlite3.connect(sys.argv[1]); \
             c.execute('UPDATE jobs SET config = ? WHERE key = ?', (open(sys.argv[2]).read().strip(), sys.argv[3])); c.commit()",
        ])
        .arg(db)
        .arg(&fixture)
        .arg(key)
        .status()
        .unwrap();
    assert!(status.success());
}

/// A config an older farm stored (its bandit section of another shape) no longer parses
/// as a whole; `farm eval` still evaluates the job's policy from its env and seed, and
/// says so.
#[test]
fn eval_reads_a_job_an_older_farm_stored() {
    let dir = scratch("eval-older-farm");
    let (db, key) = finished_auv_job(&dir);
    store_older_farms_config(&db, &key);
    let output = farm()
        .args(["eval", "--db", db.to_str().unwrap(), "--job", &key[..8]])
        .args(["--episodes", "2"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(stderr.contains("comes from an older farm"), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(summary["algorithm"], "ppo");
    assert_eq!(summary["episodes"], 2);
}

/// `farm eval --difficulty hard` evaluates on hard's layouts (one per episode), not on
/// layout 0 with a label that says hard.
#[test]
fn eval_difficulty_changes_the_layouts() {
    let dir = scratch("eval-difficulty");
    let (db, key) = finished_auv_job(&dir);
    let eval = |difficulty: &str, episodes: &str| {
        let output = farm()
            .args(["eval", "--db", db.to_str().unwrap(), "--job", &key])
            .args(["--episodes", episodes, "--difficulty", difficulty])
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        serde_json::from_slice::<serde_json::Value>(&output.stdout).unwrap()
    };
    let (easy, hard) = (eval("easy", "6"), eval("hard", "6"));
    assert_eq!(hard["difficulty"], "hard");
    assert_ne!(easy["mean_return"], hard["mean_return"]);
    assert_ne!(easy["eval_steps"], hard["eval_steps"]);
}

/// `farm env render --policy-from-job K --difficulty D` draws the job's policy on D's
/// layouts (the title said the job's own difficulty whatever was asked).
#[test]
fn render_from_a_job_follows_the_difficulty_asked_for() {
    let dir = scratch("render-difficulty");
    let (db, key) = finished_auv_job(&dir);
    for difficulty in ["easy", "hard"] {
        let out = dir.join(format!("{difficulty}.svg"));
        let output = farm()
            .args(["env", "render", "--db", db.to_str().unwrap()])
            .args(["--policy-from-job", &key, "--episode", "15"])
            .args(["--difficulty", difficulty, "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let svg = std::fs::read_to_string(&out).unwrap();
        assert!(
            svg.contains(&format!("{difficulty} difficulty")),
            "{difficulty}"
        );
    }
}

/// A stored policy whose vectors do not fit its env (an empty `action_bias`, a
/// normaliser of the wrong width) is refused with the reason — it panicked, or
/// evaluated silently wrong.
#[test]
fn a_stored_policy_that_does_not_fit_its_env_is_refused() {
    let dir = scratch("misfit-policy");
    let manifest = manifest(&dir, 1_000);
    let db = dir.join("store.sqlite");
    assert!(run(&manifest, &db, "2").status.success());
    let key = jobs_of(&manifest)[0].key.clone();
    for (field, says) in [
        ("h['action_bias'] = []", "action_bias has 0 components"),
        (
            "h['obs_norm']['mean'] = h['obs_norm']['mean'][:2]",
            "obs_norm.mean has 2 components",
        ),
    ] {
        let script = format!(
            "import json, sqlite3, struct, sys\n\
             c = sqlite3.connect(sys.argv[1])\n\
             blob = c.execute('SELECT policy FROM policies WHERE job = ?', (sys.argv[2],)).fetchone()[0]\n\
             fmt, n = struct.unpack_from('<II', blob, 8)\n\
             h = json.loads(blob[16:16 + n])\n\
             {field}\n\
             head = json.dumps(h).encode()\n\
             new = blob[:8] + struct.pack('<II', fmt, len(head)) + head + blob[16 + n:]\n\
             c.execute('UPDATE policies SET policy = ? WHERE job = ?', (new, sys.argv[2]))\n\
             c.commit()\n"
        );
        let copy = dir.join("copy.sqlite");
        std::fs::copy(&db, &copy).unwrap();
        let status = Command::new("python3")
            .arg("-c")
            .arg(&script)
            .arg(&copy)
            .arg(&key)
            .status()
            .unwrap();
        assert!(status.success());
        let output = farm()
            .args([
                "eval",
                "--db",
                copy.to_str().unwrap(),
                "--job",
                &key,
                "--episodes",
                "2",
            ])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{field}: {stderr}");
        assert!(
            stderr.contains("does not fit its env") && stderr.contains(says),
            "{stderr}"
        );
    }
}

/// Jobs a manifest no longer names and checkpoints no job can use: `farm status` lists
/// the jobs, `farm gc --dry-run` lists both and changes nothing, `farm gc` removes them
/// from the store's own checkpoint directory and keeps what an older farm left in the
/// directory all stores there shared (any of them may need it).
#[test]
fn gc_removes_jobs_in_no_sweep_and_useless_checkpoints() {
    let dir = scratch("gc");
    let manifest = manifest(&dir, 1_000);
    let db = dir.join("store.sqlite");
    assert!(run(&manifest, &db, "2").status.success());
    let done_key = jobs_of(&manifest)[0].key.clone();
    // The manifest shrinks to seed 0: the seed 1 and 2 jobs leave the sweep.
    std::fs::write(
        &manifest,
        std::fs::read_to_string(&manifest)
            .unwrap()
            .replace("[0, 3]", "[0, 1]"),
    )
    .unwrap();
    assert!(run(&manifest, &db, "2").status.success());
    let checkpoints = checkpoint_dir(&db);
    std::fs::create_dir_all(&checkpoints).unwrap();
    let useless = checkpoints.join(format!("{done_key}.ckpt"));
    let stale_tmp = checkpoints.join(format!("{done_key}.ckpt.999999999.0.tmp"));
    let older_farms = db
        .with_file_name("checkpoints")
        .join(format!("{done_key}.ckpt"));
    for path in [&useless, &stale_tmp, &older_farms] {
        std::fs::write(path, "x").unwrap();
    }
    // A temporary is abandoned once nobody holds it and it is past the grace period.
    std::fs::File::options()
        .write(true)
        .open(&stale_tmp)
        .unwrap()
        .set_modified(std::time::SystemTime::now() - Duration::from_secs(3600))
        .unwrap();
    let status = farm()
        .args(["status", "--db", db.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&status.stdout).contains("4 jobs belong to no sweep"));
    let dry = farm()
        .args(["gc", "--db", db.to_str().unwrap(), "--dry-run"])
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&dry.stdout);
    assert!(
        dry.status.success(),
        "{}",
        String::from_utf8_lossy(&dry.stderr)
    );
    assert!(
        printed.contains("would remove 4 jobs in no sweep and 2 checkpoint files"),
        "{printed}"
    );
    assert!(useless.exists() && stale_tmp.exists());
    let gc = farm()
        .args(["gc", "--db", db.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(gc.status.success());
    assert!(!useless.exists() && !stale_tmp.exists() && older_farms.exists());
    let store = Store::open_read_only(&db).unwrap();
    assert!(store.orphan_jobs().unwrap().is_empty());
    assert_eq!(
        store.counts("tiny", None).unwrap().done,
        2,
        "the sweep keeps its jobs"
    );
}

/// Ctrl-C while an analysis script polls the store through read-write connections: the
/// running jobs are checkpointed and given back (`pending`, each with its checkpoint),
/// none is left `running`, and the rerun completes the sweep bit for bit. With farm's
/// SQLite locks dropped (issue 20), the same stop left jobs `running` with partial rows
/// and no checkpoint.
#[test]
fn ctrl_c_while_a_reader_polls_leaves_every_job_resumable() {
    let dir = scratch("sigint-polled");
    let manifest = long_jobs_manifest(&dir);
    let reference = dir.join("reference.sqlite");
    let output = run_command(&manifest, &reference, "2")
        .args(["--checkpoint-every", "off"])
        .output()
        .unwrap();
    assert!(output.status.success());
    let expected = all_rows(&manifest, &reference);

    let db = dir.join("polled.sqlite");
    let stop = dir.join("stop");
    // Stops the reader however the test ends (a panic included).
    struct StopFile(PathBuf);
    impl Drop for StopFile {
        fn drop(&mut self) {
            let _ = std::fs::write(&self.0, "");
        }
    }
    let stop_guard = StopFile(stop.clone());
    let mut reader = spawn_poller(&db, &stop);
    let child = run_command(&manifest, &db, "2")
        .args(["--checkpoint-every", "100ms"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(&db, |store| {
        let counts = store.counts("long", None)?;
        assert!(
            counts.done < 3,
            "the sweep ended before the stop: make the jobs longer"
        );
        Ok(counts.running >= 2 && checkpoint_files(&db) >= 2)
    });
    stop_with(child, "-INT");
    let store = Store::open_read_only(&db).unwrap();
    let counts = store.counts("long", None).unwrap();
    assert_eq!(counts.running, 0, "a job was left running: {counts:?}");
    for job in store.jobs("long").unwrap() {
        // A job given back (it had started); one never claimed has nothing to resume.
        if job.status == "pending" && job.attempts > 0 {
            assert!(
                checkpoint_dir(&db)
                    .join(format!("{}.ckpt", job.key))
                    .exists(),
                "pending job {} has no checkpoint",
                job.key
            );
        }
    }
    drop(store);
    let resumed = run_command(&manifest, &db, "2").output().unwrap();
    drop(stop_guard);
    reader.wait().unwrap();
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert!(
        all_rows(&manifest, &db) == expected,
        "the resumed sweep differs"
    );
}

/// A resolved config an older farm stored, given to `farm train --config`, is refused
/// with a message that says where it comes from and what to do (exit 2).
#[test]
fn train_explains_an_older_farms_stored_config() {
    let dir = scratch("old-config");
    let config =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/older_farm_config.json");
    let output = farm()
        .args(["train", "--config", config.to_str().unwrap(), "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("older farm stored") && stderr.contains("appo.bandit.estimator"),
        "{stderr}"
    );
}
