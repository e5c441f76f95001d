//! The `farm env` commands through the real binary.

mod common;

use common::farm_output as farm;

use serde_json::Value;
use std::io::Write;
use std::process::{Command, Output, Stdio};

fn farm_with_stdin(args: &[&str], stdin: &str) -> Output {
    let mut child = common::farm()
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("farm runs");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn json_lines(output: &Output) -> Vec<Value> {
    assert!(
        output.status.success(),
        "farm failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout.clone())
        .unwrap()
        .lines()
        .map(|line| serde_json::from_str(line).expect("each line is JSON"))
        .collect()
}

/// `contents` written to `name` in a scratch directory of its own (removed when the
/// returned guard drops: keep it bound).
fn temp_file(name: &str, contents: &str) -> (common::Scratch, std::path::PathBuf) {
    let dir = common::scratch(&format!("cli-{name}"));
    let path = dir.join(name);
    std::fs::write(&path, contents).unwrap();
    (dir, path)
}

#[test]
fn info_reports_the_resolved_config_and_derived_values() {
    let output = farm(&["env", "info"]);
    assert!(output.status.success());
    let info: Value = serde_json::from_slice(&output.stdout).unwrap();
    let derived = &info["derived"];
    assert!((derived["detection_range_m"].as_f64().unwrap() - 15.0143).abs() < 1e-3);
    assert_eq!(derived["observation"].as_array().unwrap().len(), 36);
    assert_eq!(derived["observation"][32]["name"], "target_distance");
    assert_eq!(derived["action"][1]["high"].as_f64().unwrap() as f32, 1.6);
    assert_eq!(info["config"]["max_episode_steps"], 2000);
    assert_eq!(info["config"]["vehicle"], "bluerov2");
}

#[test]
fn info_applies_a_config_file_and_the_difficulty_flag() {
    let (_dir, path) = temp_file(
        "remus.json",
        r#"{"vehicle": "remus100", "sonar": {"beams": 8}}"#,
    );
    let output = farm(&[
        "env",
        "info",
        "--config",
        path.to_str().unwrap(),
        "--difficulty",
        "hard",
    ]);
    let info: Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(info["config"]["difficulty"], "hard");
    assert_eq!(info["derived"]["observation"].as_array().unwrap().len(), 12);
    assert_eq!(info["derived"]["vehicle"]["mass"], 31.03);
}

#[test]
fn unknown_keys_and_bad_values_name_the_field_and_exit_2() {
    for (contents, expected) in [
        (r#"{"sonar": {"bems": 8}}"#, "unknown field `bems`"),
        (r#"{"sonar": {"beams": 0}}"#, "sonar.beams"),
        (
            r#"{"world": {"redraw_every": {"medium": 5, "hard": 9}}}"#,
            "world.redraw_every.hard",
        ),
        (
            r#"{"vehicle": {"custom": {"mass": -1}}}"#,
            "vehicle.custom.mass",
        ),
        (
            r#"{"difficulty": "nightmare"}"#,
            "unknown variant `nightmare`",
        ),
        (r#"{"dt": "fast"}"#, "dt"),
        ("{not json", "not valid JSON"),
    ] {
        let (_dir, path) = temp_file("bad.json", contents);
        let output = farm(&["env", "info", "--config", path.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{contents}: {stderr}");
        assert!(
            stderr.contains(expected),
            "{contents}: expected {expected:?} in {stderr}"
        );
        assert!(output.stdout.is_empty());
    }
}

#[test]
fn rollout_writes_one_json_object_per_step() {
    let lines = json_lines(&farm(&[
        "env",
        "rollout",
        "--seed",
        "1",
        "--policy",
        "toward-target",
    ]));
    assert_eq!(lines[0]["step"], 0);
    assert!(lines[0]["action"].is_null());
    let last = lines.last().unwrap();
    assert_eq!(last["step"].as_u64().unwrap() as usize, lines.len() - 1);
    assert!(last["terminated"].as_bool().unwrap() || last["truncated"].as_bool().unwrap());
    for key in [
        "observation",
        "reward",
        "reward_terms",
        "outcome",
        "x",
        "y",
        "theta",
        "u",
        "v",
        "r",
    ] {
        assert!(!last[key].is_null(), "missing {key}");
    }
    assert_eq!(last["observation"].as_array().unwrap().len(), 36);
}

#[test]
fn rollout_stops_after_the_requested_steps() {
    let lines = json_lines(&farm(&[
        "env", "rollout", "--policy", "zero", "--steps", "5",
    ]));
    assert_eq!(lines.len(), 6, "the reset line and five steps");
    assert_eq!(
        lines[5]["x"], lines[0]["x"],
        "a zero command keeps the vehicle still"
    );
}

#[test]
fn rollout_is_reproducible() {
    let a = farm(&["env", "rollout", "--seed", "7", "--difficulty", "hard"]);
    let b = farm(&["env", "rollout", "--seed", "7", "--difficulty", "hard"]);
    assert_eq!(a.stdout, b.stdout);
    let c = farm(&["env", "rollout", "--seed", "8", "--difficulty", "hard"]);
    assert_ne!(a.stdout, c.stdout);
}

#[test]
fn pendulum_can_be_driven_from_stdin_with_an_exact_initial_state() {
    let output = farm_with_stdin(
        &[
            "env",
            "rollout",
            "--env",
            "pendulum",
            "--init-state",
            "1.0,0.5",
            "--actions",
            "-",
        ],
        "[1.5]\n\n[0.0]\n",
    );
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 3, "reset + two actions, then stdin ends");
    assert_eq!(lines[0]["theta"], 1.0);
    // Same numbers as the Gymnasium transcription in tests/pendulum.rs.
    assert!((lines[1]["theta"].as_f64().unwrap() - 1.0678051619302962).abs() < 1e-12);
    assert!((lines[1]["reward"].as_f64().unwrap() + 1.02725).abs() < 1e-12);
}

#[test]
fn bad_action_lines_are_reported_with_their_line_number() {
    let output = farm_with_stdin(
        &["env", "rollout", "--env", "pendulum", "--actions", "-"],
        "[1.0]\n[1.0, 2.0]\n",
    );
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("stdin:2: expected 1 action values (torque), got 2"),
        "{stderr}"
    );
}

#[test]
fn render_draws_every_obstacle_and_target() {
    let dir = common::scratch("render");
    let out = dir.join("world.svg");
    let output = farm(&[
        "env",
        "render",
        "--seed",
        "2",
        "--policy",
        "toward-target",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let svg = std::fs::read_to_string(&out).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    // Each obstacle is a filled disc plus a dashed safety halo.
    assert_eq!(svg.matches(r##"fill="#6c757d" stroke"##).count(), 8);
    assert!(svg.contains(">T1</text>"));
    assert!(svg.contains("<polyline"), "the policy's path is drawn");
}

#[test]
fn a_python_program_driving_pendulum_over_stdin_agrees_with_gymnasium() {
    // scripts/compare_pendulum.py sends one action at a time and waits for each answer,
    // so this also proves the rollout answers line by line instead of buffering.
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/compare_pendulum.py");
    for seed in ["0", "5"] {
        let output = Command::new("python3")
            .args([script, env!("CARGO_BIN_EXE_farm"), "--seed", seed])
            .output()
            .expect("python3 is on every machine this project supports");
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(
            output.status.success(),
            "{stdout}{}",
            String::from_utf8_lossy(&output.stderr)
        );
        assert!(stdout.contains("200 steps agree"), "{stdout}");
    }
}

#[test]
fn train_writes_its_curve_policy_and_a_json_summary() {
    let dir = common::scratch("train");
    let output = farm(&[
        "train",
        "--algo",
        "appo",
        "--env",
        "pendulum",
        "--steps",
        "2048",
        "--eval-episodes",
        "3",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let summary: Value = serde_json::from_slice(&output.stdout).unwrap();
    for key in [
        "env_steps",
        "episodes",
        "last100_mean",
        "last100_var",
        "eval_mean",
        "eval_std",
        "wall_seconds",
    ] {
        assert!(summary[key].is_number(), "summary lacks {key}: {summary}");
    }
    assert_eq!(summary["env_steps"], 2048);
    let curve = std::fs::read_to_string(dir.join("curve.csv")).unwrap();
    assert_eq!(
        curve.lines().count() as u64,
        1 + summary["episodes"].as_u64().unwrap()
    );
    assert!(
        std::fs::read_to_string(dir.join("pulls.csv"))
            .unwrap()
            .lines()
            .count()
            >= 2
    );
    let policy: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("policy.json")).unwrap()).unwrap();
    assert_eq!(policy["type"], "gaussian");
}

#[test]
fn train_rejects_a_bad_config_with_exit_2() {
    let (_dir, path) = temp_file("run.json", r#"{"ppo": {"clip_coef": -1}}"#);
    let output = farm(&[
        "train",
        "--algo",
        "ppo",
        "--env",
        "pendulum",
        "--config",
        path.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("ppo.clip_coef"));
}

/// `farm run --quiet` of a manifest written to a temp file, into a fresh store beside it.
fn run_manifest(name: &str, manifest: &str) -> (Output, std::path::PathBuf, common::Scratch) {
    let (dir, manifest) = temp_file(&format!("{name}.json"), manifest);
    let db = manifest.with_file_name(format!("{name}.sqlite"));
    let _ = std::fs::remove_file(&db);
    let run = farm(&[
        "run",
        manifest.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
        "--quiet",
    ]);
    (run, db, dir)
}

/// A job that cannot fit in the machine's memory is left pending before it allocates
/// anything, with the reason in the store, while the rest of its sweep trains: before,
/// `run` allocated it and aborted the whole process with another job in flight (and later
/// refused the whole sweep); then it failed, and a machine where it fits skipped it.
#[test]
fn a_job_larger_than_the_machines_memory_is_left_pending_and_the_sweep_goes_on() {
    let (run, db, _dir) = run_manifest(
        "huge",
        r#"{"name": "huge", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 64},
            "ppo": {"rollout": {"steps": 32}, "num_envs": 1, "minibatch_size": 32, "hidden": [4]}},
            "grid": {"seed": [0, 1]},
            "variants": [{"name": "huge", "set": {"ppo.rollout": {"steps": 1000000},
                "ppo.hidden": [8192, 8192, 8192]}}]}"#,
    );
    assert_eq!(run.status.code(), Some(3), "{run:?}");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("2 job(s) left pending"), "{stderr}");
    let status = farm(&["status", "--db", db.to_str().unwrap()]);
    let status = String::from_utf8_lossy(&status.stdout);
    assert!(
        status.contains("2 done, 0 running, 2 pending, 0 failed"),
        "{status}"
    );
    assert!(
        status.contains("needs at least") && status.contains("GiB of memory"),
        "{status}"
    );
}

#[test]
fn a_job_shorter_than_an_episode_says_so_instead_of_a_negative_zero_return() {
    let (run, _, _dir) = run_manifest(
        "one-step",
        r#"{"name": "one_step", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 1},
            "ppo": {"hidden": [4], "rollout": {"steps": 1}, "num_envs": 1, "minibatch_size": 1}},
            "grid": {"seed": [0]}}"#,
    );
    assert!(run.status.success(), "{run:?}");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("no episode finished"), "{stderr}");
    assert!(!stderr.contains("-0.0"), "{stderr}");
}

/// `farm compare` pairs the runs of two groups by seed, in the windows asked for, with
/// permutation p-values and Holm's correction across every comparison it prints; bad
/// windows, an unknown baseline and held-out layouts of an env without layouts are
/// refused (exit 2).
#[test]
fn compare_pairs_runs_by_seed_in_windows_with_corrected_p_values() {
    let (run, db, _dir) = run_manifest(
        "compare",
        r#"{"name": "compare", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 800},
            "ppo": {"rollout": {"steps": 200}, "num_envs": 1, "minibatch_size": 50, "hidden": [4]}},
            "grid": {"seed": [0, 1, 2], "ppo.learning_rate": [0.001, 0.01]}}"#,
    );
    assert!(run.status.success(), "{run:?}");
    let db = db.to_str().unwrap();
    let compare = farm(&[
        "compare", "--db", db, "--window", "0-1", "--window", "last100", "--format", "json",
    ]);
    assert!(compare.status.success(), "{compare:?}");
    let out: serde_json::Value = serde_json::from_slice(&compare.stdout).unwrap();
    let comparisons = out["comparisons"].as_array().unwrap();
    assert_eq!(comparisons.len(), 2, "{out}");
    assert_eq!(out["levels"].as_array().unwrap().len(), 4, "{out}");
    for c in comparisons {
        assert_eq!(c["pairs"], 3, "{c}");
        let (p, holm) = (c["p"].as_f64().unwrap(), c["p_holm"].as_f64().unwrap());
        // Three pairs: 2^3 sign patterns, so p is a multiple of 1/8.
        assert!((p * 8.0).fract() == 0.0 && p > 0.0 && p <= 1.0, "{c}");
        assert!(holm >= p && holm <= 1.0, "{c}");
        let d = c["return_diff"].as_f64().unwrap();
        assert!(c["return_diff_low"].as_f64().unwrap() <= d, "{c}");
        assert!(d <= c["return_diff_high"].as_f64().unwrap(), "{c}");
    }
    // With --variance, the last 100 episodes' return variance of each group is the mean
    // of its runs' stored `last100_var` (the summaries compute it on their own).
    let with_variance = farm(&["compare", "--db", db, "--variance", "--format", "json"]);
    assert!(with_variance.status.success(), "{with_variance:?}");
    let out: serde_json::Value = serde_json::from_slice(&with_variance.stdout).unwrap();
    let sorted = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v
    };
    let compared = sorted(
        out["levels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l["variance"].as_f64().unwrap())
            .collect(),
    );
    let report = farm(&["report", "--db", db, "--format", "json"]);
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&report.stdout).unwrap();
    let stored = sorted(
        rows.iter()
            .map(|r| r["last100_var"].as_f64().unwrap())
            .collect(),
    );
    assert_eq!(compared.len(), 2, "{out}");
    for (c, s) in compared.iter().zip(&stored) {
        assert!(
            (c - s).abs() <= 1e-9 * s.abs().max(1.0),
            "{compared:?} vs {stored:?}"
        );
    }
    let c = &out["comparisons"][0];
    let d = c["variance_diff"].as_f64().unwrap();
    assert!(c["variance_diff_low"].as_f64().unwrap() <= d, "{c}");
    assert!(d <= c["variance_diff_high"].as_f64().unwrap(), "{c}");
    // Every run pairs, so the mean paired difference is the difference of the means.
    let spread = (compared[0] - compared[1]).abs();
    assert!((spread - d.abs()).abs() < 1e-6 * spread.max(1.0), "{c}");
    assert!(c["variance_p"].as_f64().unwrap() > 0.0, "{c}");
    for (args, says) in [
        (vec!["--window", "9-3"], "window `9-3`"),
        (vec!["--baseline", "nobody"], "no such group"),
        (vec!["--held-out", "1000"], "has no layouts"),
        (vec!["--held-out", "2"], "give a number above 2"),
    ] {
        let refused = farm(&[&["compare", "--db", db][..], &args].concat());
        assert_eq!(refused.status.code(), Some(2), "{args:?}: {refused:?}");
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    }
}

/// Groups are named in a reader's words — the algorithm, then the variant, then the grid
/// values ("PPO, learning_rate = 0.01") — and a variant's `label` in the manifest names
/// its groups instead.
#[test]
fn groups_are_named_in_words_and_a_variant_label_overrides_them() {
    let (run, db, _dir) = run_manifest(
        "labels",
        r#"{"name": "labels", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 64},
            "ppo": {"rollout": {"steps": 32}, "num_envs": 1, "minibatch_size": 32, "hidden": [4]}},
            "grid": {"seed": [0], "ppo.learning_rate": [0.001, 0.01]},
            "variants": [
              {"name": "wide", "set": {"ppo.hidden": [8]}},
              {"name": "appo_small", "label": "APPO, the small one",
               "set": {"algorithm": "appo", "appo.arms": "arms6"}, "grid": {"seed": [0]}}]}"#,
    );
    assert!(run.status.success(), "{run:?}");
    let report = farm(&[
        "report",
        "--db",
        db.to_str().unwrap(),
        "--stats",
        "--format",
        "json",
    ]);
    let out: serde_json::Value = serde_json::from_slice(&report.stdout).unwrap();
    let mut labels: Vec<&str> = out["statistics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["group"].as_str().unwrap())
        .collect();
    labels.sort();
    assert_eq!(
        labels,
        [
            "APPO, the small one",
            "PPO, learning_rate = 0.001",
            "PPO, learning_rate = 0.01",
            "PPO, wide, learning_rate = 0.001",
            "PPO, wide, learning_rate = 0.01",
        ],
        "{out}"
    );
}
