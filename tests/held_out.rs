//! Held-out evaluations as stored results: `farm eval --held-out OFFSET --store` writes
//! them once, `farm compare` and `farm verdicts` read them as the window
//! `held-out:OFFSET`, `farm verify` evaluates them again, `farm merge` carries them.

mod common;

use common::{farm, farm_ok, farm_output, run_command, scratch};
use farm::farm::store::Store;
use std::path::{Path, PathBuf};
use std::process::Command;

/// PPO and APPO on the easy AUV site, seeds 0–2, three short episodes each.
fn auv_manifest(dir: &Path) -> PathBuf {
    let path = dir.join("auv.json");
    std::fs::write(
        &path,
        r#"{"name": "auv_held_out", "base": {"algorithm": "ppo",
            "env": {"kind": "auv", "max_episode_steps": 60}, "budget": {"episodes": 3},
            "ppo": {"hidden": [16, 16], "rollout": {"steps": 64}}, "appo": {"arms": [0.1, 0.2]}},
            "grid": {"seed": {"range": [0, 3]}},
            "variants": [{"name": "appo", "set": {"algorithm": "appo"}}]}"#,
    )
    .unwrap();
    path
}

fn trained(dir: &Path, name: &str) -> (PathBuf, PathBuf) {
    let manifest = auv_manifest(dir);
    let db = dir.join(name);
    let output = run_command(&manifest, &db, "2").output().unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    (manifest, db)
}

fn eval_store(db: &Path, offset: &str, episodes: &str) -> std::process::Output {
    farm_output(&[
        "eval",
        "--db",
        db.to_str().unwrap(),
        "--sweep",
        "auv_held_out",
        "--held-out",
        offset,
        "--episodes",
        episodes,
        "--store",
    ])
}

fn text(output: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

fn tamper(db: &Path, statement: &str) {
    let status = Command::new("python3")
        .args([
            "-c",
            "import sqlite3, sys\nc = sqlite3.connect(sys.argv[1])\nc.execute(sys.argv[2])\nc.commit()",
        ])
        .arg(db)
        .arg(statement)
        .status()
        .unwrap();
    assert!(status.success(), "{statement}");
}

/// Held-out rows per job: (layout seed, episodes, sum of returns' bits as a fingerprint).
fn held_out_rows(db: &Path) -> Vec<(String, u64, usize, Vec<u64>)> {
    let store = Store::open_read_only(db).unwrap();
    let mut rows = Vec::new();
    for job in store.jobs("auv_held_out").unwrap() {
        let episodes = store.held_out_episodes(&job.key).unwrap();
        if let Some(first) = episodes.first() {
            rows.push((
                job.key.clone(),
                first.layout_seed,
                episodes.len(),
                episodes
                    .iter()
                    .map(|e| e.episode_return.to_bits())
                    .collect(),
            ));
        }
    }
    rows
}

/// The group means a `farm compare --format json` prints, by window and group.
fn group_means(args: &[&str]) -> Vec<(String, f64, f64)> {
    let output = farm_ok(&[&["compare", "--format", "json"], args].concat());
    let value: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    value["levels"]
        .as_array()
        .expect("levels")
        .iter()
        .filter(|l| l["window"].as_str().unwrap().starts_with("held-out"))
        .map(|l| {
            (
                l["group"].as_str().unwrap().to_string(),
                l["mean_return"].as_f64().unwrap(),
                l["success"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn held_out_evaluations_are_stored_once_read_as_a_window_and_evaluated_again_by_verify() {
    let dir = scratch("held-out-store");
    let (_, db) = trained(&dir, "store.sqlite");
    let db_arg = db.to_str().unwrap();

    // Nothing stored yet: the window says how to store it.
    let output = farm_output(&["compare", "--db", db_arg, "--window", "held-out:100"]);
    assert_eq!(output.status.code(), Some(2), "{}", text(&output));
    assert!(
        text(&output).contains("--held-out 100 --store"),
        "{}",
        text(&output)
    );

    let output = eval_store(&db, "100", "5");
    assert!(output.status.success(), "{}", text(&output));
    assert_eq!(String::from_utf8_lossy(&output.stdout).lines().count(), 6);
    let rows = held_out_rows(&db);
    assert_eq!(rows.len(), 6, "every done job evaluated");
    for (key, layout_seed, episodes, _) in &rows {
        let store = Store::open_read_only(&db).unwrap();
        let job = store
            .jobs("auv_held_out")
            .unwrap()
            .into_iter()
            .find(|j| &j.key == key)
            .unwrap();
        assert_eq!(*layout_seed, job.seed as u64 + 100);
        assert_eq!(*episodes, 5);
    }

    // Again: nothing new, nothing changed; another episode count is refused.
    let output = eval_store(&db, "100", "5");
    assert!(output.status.success(), "{}", text(&output));
    assert!(text(&output).contains("0 held-out evaluations stored"));
    assert!(text(&output).contains("6 already there"));
    assert_eq!(held_out_rows(&db), rows);
    let output = eval_store(&db, "100", "6");
    assert_eq!(output.status.code(), Some(2), "{}", text(&output));
    assert!(text(&output).contains("--episodes 5"), "{}", text(&output));

    // The stored window is what `farm compare --held-out` computes afresh.
    let stored = group_means(&["--db", db_arg, "--window", "held-out:100"]);
    let fresh = group_means(&[
        "--db",
        db_arg,
        "--held-out",
        "100",
        "--held-out-episodes",
        "5",
    ]);
    assert_eq!(stored.len(), 2);
    assert_eq!(stored, fresh);

    // verify evaluates every stored evaluation again and finds a changed or missing row.
    let output = farm_ok(&["verify", "--db", db_arg, "--sample", "1", "--episodes", "2"]);
    assert!(
        text(&output).contains("evaluated 6 stored held-out evaluations again"),
        "{}",
        text(&output)
    );
    let (key, layout_seed, _, _) = &rows[0];
    tamper(
        &db,
        &format!(
            "UPDATE held_out_episodes SET episode_return = episode_return + 1 WHERE job = '{key}' AND episode = 3"
        ),
    );
    let output = farm_output(&["verify", "--db", db_arg, "--sample", "1", "--episodes", "2"]);
    assert_eq!(output.status.code(), Some(1), "{}", text(&output));
    assert!(
        text(&output).contains(&format!(
            "job {key}: held_out_episodes layout seed {layout_seed} row 3: re-evaluated"
        )),
        "{}",
        text(&output)
    );
    tamper(
        &db,
        &format!("DELETE FROM held_out_episodes WHERE job = '{key}' AND episode = 1"),
    );
    let output = farm_output(&["verify", "--db", db_arg, "--sample", "1", "--episodes", "2"]);
    assert_eq!(output.status.code(), Some(1), "{}", text(&output));
    assert!(
        text(&output).contains(&format!(
            "job {key} held_out_episodes row 2: layout seed {layout_seed}: episode 2 stored where episode 1 belongs"
        )),
        "{}",
        text(&output)
    );
}

#[test]
fn held_out_offsets_that_are_not_held_out_and_jobs_without_layouts_are_refused() {
    let dir = scratch("held-out-refusals");
    let (_, db) = trained(&dir, "store.sqlite");
    for (offset, says) in [
        ("0", "--held-out 0 gives the layouts the job trained on"),
        ("2", "trains on seeds up to 2"),
    ] {
        let output = eval_store(&db, offset, "5");
        assert_eq!(output.status.code(), Some(2), "{}", text(&output));
        assert!(text(&output).contains(says), "{}", text(&output));
    }
    assert!(held_out_rows(&db).is_empty());
    let output = farm_output(&[
        "compare",
        "--db",
        db.to_str().unwrap(),
        "--window",
        "held-out:0",
    ]);
    assert_eq!(output.status.code(), Some(2), "{}", text(&output));
    assert!(text(&output).contains("OFFSET ≥ 1"), "{}", text(&output));

    let pendulum = dir.join("pendulum.json");
    std::fs::write(
        &pendulum,
        r#"{"name": "pendulum_held_out", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 2000}, "ppo": {"hidden": [16, 16]}}}"#,
    )
    .unwrap();
    let pendulum_db = dir.join("pendulum.sqlite");
    assert!(
        run_command(&pendulum, &pendulum_db, "1")
            .status()
            .unwrap()
            .success()
    );
    let output = farm_output(&[
        "eval",
        "--db",
        pendulum_db.to_str().unwrap(),
        "--sweep",
        "pendulum_held_out",
        "--held-out",
        "10",
        "--store",
    ]);
    assert_eq!(output.status.code(), Some(2), "{}", text(&output));
    assert!(
        text(&output).contains("is for AUV jobs"),
        "{}",
        text(&output)
    );
}

#[test]
fn merge_carries_held_out_evaluations_and_refuses_two_that_differ() {
    let dir = scratch("held-out-merge");
    let (_, evaluated) = trained(&dir, "evaluated.sqlite");
    assert!(eval_store(&evaluated, "100", "4").status.success());
    let (_, plain) = trained(&dir, "plain.sqlite");
    assert!(held_out_rows(&plain).is_empty());

    let merge = |into: &Path, from: &Path| {
        farm()
            .args(["merge", "--into", into.to_str().unwrap()])
            .arg(from)
            .output()
            .unwrap()
    };
    let output = merge(&plain, &evaluated);
    assert!(output.status.success(), "{}", text(&output));
    assert_eq!(held_out_rows(&plain), held_out_rows(&evaluated));
    let output = merge(&plain, &evaluated);
    assert!(output.status.success(), "a second merge changes nothing");
    assert_eq!(held_out_rows(&plain), held_out_rows(&evaluated));

    let key = held_out_rows(&evaluated)[0].0.clone();
    tamper(
        &evaluated,
        &format!(
            "UPDATE held_out_episodes SET episode_return = 0 WHERE job = '{key}' AND episode = 0"
        ),
    );
    let before = held_out_rows(&plain);
    let output = merge(&plain, &evaluated);
    assert!(!output.status.success());
    assert!(
        text(&output).contains(&format!(
            "job {key} has a held-out evaluation on layout seed"
        )),
        "{}",
        text(&output)
    );
    assert_eq!(held_out_rows(&plain), before, "nothing merged");
}
