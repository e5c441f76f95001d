//! Adaptive searches through the binary: a promoted trial continues from its checkpoint
//! and ends with the rows of a straight run of its config, and a search's decisions and
//! stored rows do not depend on `--jobs`, interruptions or `kill -9`.

mod common;

use common::{farm_ok, run_command, scratch, sql};
use farm::farm::store::Store;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

/// Successive halving over the learner and PPO's step size on Pendulum: 8 trials, rungs
/// at 8, 16, 32 and 64 episodes. Every learner pauses and continues (APPO and PPO at update
/// boundaries, SAC between steps).
fn search_manifest(dir: &Path) -> PathBuf {
    let path = dir.join("search.json");
    std::fs::write(
        &path,
        r#"{"name": "halving", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"episodes": 64},
            "ppo": {"hidden": [16, 16], "rollout": {"steps": 256}, "num_envs": 2, "anneal_lr": true},
            "appo": {"arms": [0.1, 0.3], "eval_episodes": 1},
            "sac": {"hidden": [16, 16], "batch_size": 32, "learning_starts": 300}},
            "search": {"space": {"algorithm": {"choice": ["ppo", "appo", "sac"]},
                                 "ppo.learning_rate": {"log_uniform": [1e-4, 3e-2]}},
                       "method": {"successive_halving": {"trials": 8, "eta": 2, "min_budget": 8}},
                       "seed": 3}}"#,
    )
    .unwrap();
    path
}

/// Every stored row a trial has: status, episodes, updates, bandit pulls, evaluations,
/// the pause and the policy.
type Rows = Vec<(String, String, String, Option<(u64, u64)>)>;

fn rows(db: &Path, sweep: &str) -> Rows {
    let store = Store::open_read_only(db).unwrap();
    let pauses = store.pauses(sweep).unwrap();
    store
        .jobs(sweep)
        .unwrap()
        .into_iter()
        .map(|job| {
            let stored = format!(
                "{:?}{:?}{:?}{:?}{:?}",
                store.episodes(&job.key).unwrap(),
                store.updates(&job.key).unwrap(),
                store.bandit_pulls(&job.key).unwrap(),
                store.evaluations(&job.key).unwrap(),
                store.policy(&job.key).unwrap(),
            );
            (
                job.key.clone(),
                job.status,
                stored,
                pauses.get(&job.key).copied(),
            )
        })
        .collect()
}

fn search_report(db: &Path) -> String {
    String::from_utf8(farm_ok(&["report", "--search", "--db", db.to_str().unwrap()]).stdout)
        .unwrap()
}

/// Runs `manifest` into `db`, SIGKILLed again and again, each time `step_ms` later, and
/// resumed by the same command until a run gets to the end; it must take more than one
/// kill.
fn run_killed_until_done(manifest: &Path, db: &Path, step_ms: u64) {
    let mut kills = 0;
    let log = db.with_extension("stderr");
    for attempt in 1.. {
        let mut child = run_command(manifest, db, "2")
            .args(["--checkpoint-every", "50ms"])
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(step_ms * attempt));
        match child.try_wait().unwrap() {
            Some(status) => {
                assert!(
                    status.success(),
                    "run {attempt}, after {kills} kill(s): {status}\n{}",
                    std::fs::read_to_string(&log).unwrap()
                );
                break;
            }
            None => {
                child.kill().unwrap();
                child.wait().unwrap();
                kills += 1;
            }
        }
        assert!(attempt < 100, "the search never finished");
    }
    assert!(kills > 1, "the search finished after {kills} kill(s)");
}

/// `farm report --search --format json` of `db`, with `more` arguments.
fn search_json(db: &Path, more: &[&str]) -> serde_json::Value {
    let mut args = vec!["report", "--search", "--db", db.to_str().unwrap()];
    args.extend(more);
    args.extend(["--format", "json"]);
    serde_json::from_slice(&farm_ok(&args).stdout).unwrap()
}

fn run_search(manifest: &Path, db: &Path, jobs: &str) -> String {
    let output = run_command(manifest, db, jobs).output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr).to_string();
    assert!(output.status.success(), "{stderr}");
    stderr
}

#[test]
fn a_promoted_trial_continues_from_its_checkpoint_and_ends_as_a_straight_run() {
    let dir = scratch("search-straight");
    let manifest = search_manifest(&dir);
    let db = dir.join("search.sqlite");
    let stderr = run_search(&manifest, &db, "2");
    assert!(stderr.contains("paused after episode"), "{stderr}");
    assert!(stderr.contains("continues from its checkpoint"), "{stderr}");
    let report = search_report(&db);
    assert!(report.contains("Winner: trial"), "{report}");
    assert!(report.contains("stopped at rung 0"), "{report}");

    // `farm plot` draws the search's own figure, and only it, with readable text.
    let figures = dir.join("figures");
    farm_ok(&[
        "plot",
        "--db",
        db.to_str().unwrap(),
        "--out",
        figures.to_str().unwrap(),
    ]);
    let drawn: Vec<String> = std::fs::read_dir(figures.join("halving"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(drawn.len(), 2, "{drawn:?}");
    let svg = std::fs::read_to_string(figures.join("halving/search.svg")).unwrap();
    let problems = farm::plot::png::text_problems(&svg, farm::plot::print_width("search")).unwrap();
    assert!(problems.is_empty(), "{problems:?}");
    assert!(svg.contains("winner"));

    let store = Store::open_read_only(&db).unwrap();
    let searched = rows(&db, "halving");
    assert!(searched.iter().any(|r| r.1 == "done"), "{report}");
    assert!(searched.iter().any(|r| r.3.is_some()), "{report}");
    for (key, status, stored, pause) in &searched {
        // The trial's config as a grid job of its own, run straight to its budget in a
        // store of its own: the same key, and the rows the search stored are its rows
        // (a stopped trial's, the first ones).
        let config = &store.jobs_by_key_prefix(key).unwrap()[0].1;
        let straight_manifest = dir.join(format!("{key}.json"));
        std::fs::write(
            &straight_manifest,
            format!(r#"{{"name": "straight", "base": {config}}}"#),
        )
        .unwrap();
        let straight_db = dir.join(format!("{key}.sqlite"));
        run_search(&straight_manifest, &straight_db, "1");
        let straight = rows(&straight_db, "straight");
        assert_eq!(&straight[0].0, key, "a trial's key is its config's");
        if status == "done" {
            assert_eq!(&straight[0].2, stored, "trial {key}");
        } else {
            let (episodes, _) = pause.expect("a stopped trial is paused");
            let straight_store = Store::open_read_only(&straight_db).unwrap();
            let all = straight_store.episodes(key).unwrap();
            assert_eq!(
                store.episodes(key).unwrap(),
                all[..episodes as usize],
                "trial {key}: its first {episodes} episodes"
            );
        }
    }
}

#[test]
fn decisions_and_rows_do_not_depend_on_jobs_or_kill_9() {
    let dir = scratch("search-kill");
    let manifest = search_manifest(&dir);
    let one = dir.join("one.sqlite");
    run_search(&manifest, &one, "1");
    let two = dir.join("two.sqlite");
    run_search(&manifest, &two, "2");
    assert_eq!(rows(&one, "halving"), rows(&two, "halving"));
    assert_eq!(search_report(&one), search_report(&two));

    // Killed (SIGKILL) again and again, each time a little later, then resumed by the
    // same command, until a run gets to the end.
    let killed = dir.join("killed.sqlite");
    run_killed_until_done(&manifest, &killed, 50);
    assert_eq!(rows(&one, "halving"), rows(&killed, "halving"));
    assert_eq!(search_report(&one), search_report(&killed));
}

#[test]
fn a_search_manifest_with_a_grid_or_without_checkpoints_is_refused() {
    let dir = scratch("search-refused");
    let manifest = search_manifest(&dir);
    let text = std::fs::read_to_string(&manifest).unwrap();
    let with_grid = dir.join("grid.json");
    std::fs::write(
        &with_grid,
        text.replace(r#""search":"#, r#""grid": {"seed": [0, 1]}, "search":"#),
    )
    .unwrap();
    let db = dir.join("store.sqlite");
    let output = run_command(&with_grid, &db, "1").output().unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("has no `grid`"));
    let output = run_command(&manifest, &db, "1")
        .args(["--checkpoint-every", "off"])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("checkpoints"));
    let seeds = dir.join("seeds.json");
    std::fs::write(
        &seeds,
        text.replace(r#""space": {"#, r#""space": {"seed": {"int": [0, 9]}, "#),
    )
    .unwrap();
    let output = run_command(&seeds, &db, "1").output().unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("base.seed"));

    // `--rungs-from` is a search shard's: not without --shard, not for a grid, and not
    // the shard's own store.
    let merged = dir.join("merged.sqlite");
    let output = run_command(&manifest, &db, "1")
        .args(["--rungs-from", merged.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("--shard"));
    let grid = dir.join("plain.json");
    std::fs::write(&grid, r#"{"name": "plain", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"}, "budget": {"episodes": 2}}}"#).unwrap();
    let output = run_command(&grid, &db, "1")
        .args(["--shard", "0/2", "--rungs-from", merged.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("no `search` section"));
    let own = dir.join("own.sqlite");
    drop(Store::open(&own).unwrap());
    let output = run_command(&manifest, &own, "1")
        .args(["--shard", "0/2", "--rungs-from", own.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("own store"));
}

/// Hyperband with budgets in env steps: its brackets decide the same with one worker or
/// two, every stopped trial paused past its rung's steps, and the report names a winner.
#[test]
fn a_hyperband_search_in_env_steps_decides_the_same_with_one_or_two_workers() {
    let dir = scratch("search-hyperband");
    let manifest = dir.join("hyperband.json");
    std::fs::write(
        &manifest,
        r#"{"name": "hyperband", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 12800},
            "ppo": {"hidden": [16, 16], "rollout": {"steps": 256}, "num_envs": 2}},
            "search": {"space": {"ppo.learning_rate": {"log_uniform": [1e-4, 3e-2]},
                                 "ppo.update_epochs": {"int": [1, 6]}},
                       "method": {"hyperband": {"eta": 2, "min_budget": 1600}},
                       "metric": {"last": 5},
                       "budget": "env_steps", "seed": 11}}"#,
    )
    .unwrap();
    let one = dir.join("one.sqlite");
    let two = dir.join("two.sqlite");
    run_search(&manifest, &one, "1");
    run_search(&manifest, &two, "2");
    assert_eq!(rows(&one, "hyperband"), rows(&two, "hyperband"));
    let report = search_report(&one);
    assert_eq!(report, search_report(&two));
    assert!(report.contains("Hyperband, 4 brackets"), "{report}");
    assert!(report.contains("Winner: trial"), "{report}");
    let store = Store::open_read_only(&one).unwrap();
    let pauses = store.pauses("hyperband").unwrap();
    assert!(!pauses.is_empty(), "{report}");
    for (_, env_steps) in pauses.values() {
        assert!(
            *env_steps >= 1600,
            "paused at {env_steps} env steps, before the first rung"
        );
    }
}

/// Two shards of a search, each in its own store, meeting once per rung at a merged store
/// (`--rungs-from`), end with the rows and decisions of one store's run; a shard killed
/// mid-round and resumed changes nothing.
#[test]
fn two_shards_meeting_at_a_merged_store_decide_as_one_store() {
    let dir = scratch("search-shards");
    shards_meet(&dir, &search_manifest(&dir), "halving", "Winner: trial", 4);
}

/// The same for PBT: a member copies a parent that the other shard ran, from the
/// checkpoint the merges carried.
#[test]
fn two_pbt_shards_meeting_at_a_merged_store_decide_as_one_store() {
    let dir = scratch("search-pbt-shards");
    shards_meet(&dir, &pbt_manifest(&dir), "pbt", "Winner: member", 4);
}

fn shards_meet(dir: &Path, manifest: &Path, sweep: &str, winner: &str, most_rounds: usize) {
    let one = dir.join("one.sqlite");
    run_search(manifest, &one, "2");

    let merged = dir.join("merged.sqlite");
    let shard_store = |m: usize| dir.join(format!("shard{m}.sqlite"));
    let shard_run = |m: usize| {
        let mut command = run_command(manifest, &shard_store(m), "1");
        command.args([
            "--shard",
            &format!("{m}/2"),
            "--rungs-from",
            merged.to_str().unwrap(),
        ]);
        command
    };
    let mut rounds = 0;
    loop {
        rounds += 1;
        assert!(rounds <= most_rounds, "at most {most_rounds} rounds");
        for m in 0..2 {
            if rounds == 2 && m == 0 {
                // Killed partway through its round, then the same command again.
                let mut child = shard_run(m)
                    .args(["--checkpoint-every", "50ms"])
                    .stderr(Stdio::null())
                    .spawn()
                    .unwrap();
                std::thread::sleep(Duration::from_millis(400));
                let _ = child.kill();
                child.wait().unwrap();
            }
            let output = shard_run(m).output().unwrap();
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert!(output.status.success(), "{stderr}");
            if rounds == 1 {
                assert!(stderr.contains("is at a rung"), "{stderr}");
            }
        }
        farm_ok(&[
            "merge",
            "--into",
            merged.to_str().unwrap(),
            shard_store(0).to_str().unwrap(),
            shard_store(1).to_str().unwrap(),
        ]);
        if search_report(&merged).contains(winner) {
            break;
        }
    }
    assert!(rounds > 1, "the search needed the shards to meet");
    assert_eq!(rows(&one, sweep), rows(&merged, sweep));
    assert_eq!(search_report(&one), search_report(&merged));
    let lineage = |db: &Path| Store::open_read_only(db).unwrap().lineage(sweep).unwrap();
    assert_eq!(
        lineage(&one),
        lineage(&merged),
        "the merges carry PBT's lineage"
    );
    // Merging a shard again changes nothing.
    farm_ok(&[
        "merge",
        "--into",
        merged.to_str().unwrap(),
        shard_store(1).to_str().unwrap(),
    ]);
    assert_eq!(rows(&one, sweep), rows(&merged, sweep));
}

/// `farm slurm` for a search, on the one-node Slurm of `scripts/test.sh`: rounds chained
/// with dependencies (`--submit`) and rounds waited for one by one (`--wait`) both end
/// with one store's rows and decisions.
#[test]
#[ignore = "needs Slurm; run by scripts/test.sh"]
fn a_search_as_slurm_rounds_ends_as_one_store() {
    let dir = scratch("search-slurm");
    let manifest = search_manifest(&dir);
    let one = dir.join("one.sqlite");
    run_search(&manifest, &one, "2");
    let slurm_of = |manifest: &Path, name: &str, how: &str| {
        let merged = dir.join(format!("{name}.sqlite"));
        let output = common::farm()
            .current_dir(&dir)
            .args([
                "slurm",
                manifest.to_str().unwrap(),
                "--shards",
                "2",
                "--cpus-per-task",
                "1",
                "--shards-dir",
                dir.join(format!("{name}-shards")).to_str().unwrap(),
                "--script-dir",
                dir.join(format!("{name}-slurm")).to_str().unwrap(),
                "--into",
                merged.to_str().unwrap(),
                how,
            ])
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&output.stdout).to_string();
        assert!(
            output.status.success(),
            "farm slurm {how}: {stdout}{}",
            String::from_utf8_lossy(&output.stderr)
        );
        (merged, stdout)
    };
    let slurm = |name: &str, how: &str| slurm_of(&manifest, name, how);

    let (chained, stdout) = slurm("chained", "--submit");
    // The last round's merge job: wait for it (an empty job after it).
    let last = stdout
        .rsplit(" then ")
        .next()
        .and_then(|rest| rest.split(';').next())
        .expect("job ids")
        .trim()
        .to_string();
    let waited = std::process::Command::new("sbatch")
        .args([
            "--wait",
            &format!("--dependency=afterok:{last}"),
            "--quiet",
            "--wrap",
            "true",
            "--output",
            "/dev/null",
        ])
        .status()
        .unwrap();
    assert!(waited.success(), "the chain did not end well: {stdout}");
    assert_eq!(rows(&one, "halving"), rows(&chained, "halving"));
    assert_eq!(search_report(&one), search_report(&chained));

    let (waited, stdout) = slurm("waited", "--wait");
    assert!(stdout.contains("finished after"), "{stdout}");
    assert_eq!(rows(&one, "halving"), rows(&waited, "halving"));

    // PBT too: its members copy parents that another task ran.
    let pbt = pbt_manifest(&dir);
    let pbt_one = dir.join("pbt-one.sqlite");
    run_search(&pbt, &pbt_one, "2");
    let (pbt_merged, _) = slurm_of(&pbt, "pbt-merged", "--wait");
    assert_eq!(rows(&pbt_one, "pbt"), rows(&pbt_merged, "pbt"));
    assert_eq!(search_report(&pbt_one), search_report(&pbt_merged));
}

/// PBT over PPO's step size, clip bound and epochs on Pendulum: 4 members, generations
/// of 16 episodes.
fn pbt_manifest(dir: &Path) -> PathBuf {
    let path = dir.join("pbt.json");
    std::fs::write(
        &path,
        r#"{"name": "pbt", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"episodes": 64},
            "ppo": {"hidden": [16, 16], "rollout": {"steps": 256}, "num_envs": 2}},
            "search": {"space": {"ppo.learning_rate": {"log_uniform": [1e-4, 3e-2]},
                                 "ppo.clip_coef": {"uniform": [0.05, 0.5]},
                                 "ppo.update_epochs": {"int": [1, 8]}},
                       "method": {"pbt": {"population": 4, "generation": 16}},
                       "metric": {"last": 10}, "seed": 5}}"#,
    )
    .unwrap();
    path
}

/// A PBT search: the same segments, rows, lineage and report with `--jobs 1`, `--jobs 2`
/// and a run SIGKILLed again and again; a member that copied another starts with the
/// other's episodes and goes on under perturbed values.
#[test]
fn a_pbt_search_decides_the_same_with_one_or_two_workers_and_after_kill_9() {
    let dir = scratch("search-pbt");
    let manifest = pbt_manifest(&dir);
    let one = dir.join("one.sqlite");
    let two = dir.join("two.sqlite");
    run_search(&manifest, &one, "1");
    run_search(&manifest, &two, "2");
    assert_eq!(rows(&one, "pbt"), rows(&two, "pbt"));
    let report = search_report(&one);
    assert_eq!(report, search_report(&two));
    assert!(report.contains("Winner: member"), "{report}");
    let store = Store::open_read_only(&one).unwrap();
    let lineage = store.lineage("pbt").unwrap();
    assert_eq!(
        lineage,
        Store::open_read_only(&two).unwrap().lineage("pbt").unwrap()
    );
    assert_eq!(lineage.len(), 4 * 4, "every member in every generation");
    let copies: Vec<_> = lineage.iter().filter(|r| r.parent.is_some()).collect();
    assert_eq!(
        copies.len(),
        3,
        "one of four copies at each of three boundaries"
    );
    let configs: std::collections::BTreeMap<String, String> = store
        .jobs("pbt")
        .unwrap()
        .into_iter()
        .map(|j| (j.key.clone(), format!("{:?}", j.axes)))
        .collect();
    for copy in &copies {
        let (_, parent) = copy.parent.as_ref().unwrap();
        let start = 16 * copy.generation;
        let (child_rows, parent_rows) = (
            store.episodes(&copy.key).unwrap(),
            store.episodes(parent).unwrap(),
        );
        assert!(
            child_rows.len() >= start + 16,
            "a segment's rows are its whole lineage's, to its generation's end"
        );
        assert_eq!(
            child_rows[..start],
            parent_rows[..start],
            "segment {} starts from its parent's episodes",
            copy.key
        );
        assert_ne!(configs[&copy.key], configs[parent], "and goes on perturbed");
        let overlap = child_rows.len().min(parent_rows.len());
        assert_ne!(child_rows[start..overlap], parent_rows[start..overlap]);
    }

    let killed = dir.join("killed.sqlite");
    run_killed_until_done(&manifest, &killed, 40);
    assert_eq!(rows(&one, "pbt"), rows(&killed, "pbt"));
    assert_eq!(report, search_report(&killed));

    // `farm status` counts the replaced segments as such, not as work left, and the
    // members' runs, not the segments', as the compute.
    let status =
        String::from_utf8(farm_ok(&["status", "--db", one.to_str().unwrap()]).stdout).unwrap();
    assert!(
        status.contains("7 jobs — 4 done, 0 running, 0 pending, 3 replaced by a copy, 0 failed"),
        "{status}"
    );
    assert!(
        status.contains("of the 256 episodes the search gives its trials have run (100 %)"),
        "{status}"
    );

    // `farm verify` audits every segment (its key names its config and its start) and
    // re-runs the plain jobs, not the segments that continue another member.
    let verified =
        String::from_utf8(farm_ok(&["verify", "--db", one.to_str().unwrap()]).stdout).unwrap();
    assert!(verified.contains(": 0 inconsistencies"), "{verified}");
    assert!(
        verified.contains("a PBT segment that continues"),
        "{verified}"
    );

    // `farm plot` draws the members and their schedules, with readable text.
    let figures = dir.join("figures");
    farm_ok(&[
        "plot",
        "--db",
        one.to_str().unwrap(),
        "--out",
        figures.to_str().unwrap(),
    ]);
    let svg = std::fs::read_to_string(figures.join("pbt/search.svg")).unwrap();
    let problems = farm::plot::png::text_problems(&svg, farm::plot::print_width("search")).unwrap();
    assert!(problems.is_empty(), "{problems:?}");
    assert!(svg.contains("log10 ppo.learning_rate"));
}

/// A search over the synthetic learner's (x, y) (its optimum is at (0.3, −0.2)), with
/// its curve's other fields in `base` and the method and goal given.
fn synthetic_manifest(dir: &Path, name: &str, base: &str, method: &str, goal: &str) -> PathBuf {
    let path = dir.join(format!("{name}.json"));
    std::fs::write(
        &path,
        format!(
            r#"{{"name": "{name}", "base": {{"algorithm": "synthetic", "env": {{"kind": "pendulum"}},
                "seed": 9, "budget": {{"episodes": 270}}, "synthetic": {base}}},
                "search": {{"space": {{"synthetic.x": {{"uniform": [-1.0, 1.0]}},
                                      "synthetic.y": {{"uniform": [-1.0, 1.0]}}}},
                           "method": {method},
                           "metric": {{"score": "return", "last": 100, "goal": "{goal}"}},
                           "seed": 4}}}}"#
        ),
    )
    .unwrap();
    path
}

/// Each job's synthetic plateau, from the values its search gave it.
fn plateaus(store: &Store, sweep: &str) -> Vec<(String, f64)> {
    store
        .jobs(sweep)
        .unwrap()
        .into_iter()
        .map(|job| {
            let config = farm::algo::synthetic::SyntheticConfig {
                x: job.axes["synthetic.x"].as_f64().unwrap(),
                y: job.axes["synthetic.y"].as_f64().unwrap(),
                ..Default::default()
            };
            (job.key, config.plateau())
        })
        .collect()
}

/// On a noiseless curve whose learning rate all trials share, every rung ranks the trials
/// as their plateaus do. So successive halving must keep exactly the trial that the full
/// grid of the same 27 trials ranks first, and that trial must be the one nearest the known
/// optimum (farthest, when lower is better), at a ninth of the grid's episodes.
#[test]
fn on_a_known_objective_successive_halving_keeps_the_trial_the_full_grid_ranks_first() {
    let dir = scratch("search-synthetic");
    let base = r#"{"rate": 0.05, "noise": 0.0}"#;
    for goal in ["max", "min"] {
        let db = dir.join(format!("{goal}.sqlite"));
        let halving = synthetic_manifest(
            &dir,
            "halving",
            base,
            r#"{"successive_halving": {"trials": 27, "eta": 3, "min_budget": 10}}"#,
            goal,
        );
        let grid = synthetic_manifest(
            &dir,
            "grid",
            base,
            r#"{"successive_halving": {"trials": 27, "eta": 3, "min_budget": 270}}"#,
            goal,
        );
        run_search(&halving, &db, "2");
        let store = Store::open_read_only(&db).unwrap();
        let mut trials = plateaus(&store, "halving");
        assert_eq!(trials.len(), 27);
        trials.sort_by(|a, b| a.1.total_cmp(&b.1));
        let known_best = match goal {
            "max" => trials.last(),
            _ => trials.first(),
        }
        .unwrap()
        .0
        .clone();

        let finished: Vec<String> = store
            .jobs("halving")
            .unwrap()
            .into_iter()
            .filter(|j| j.status == "done")
            .map(|j| j.key)
            .collect();
        assert_eq!(finished, std::slice::from_ref(&known_best), "goal {goal}");

        // `farm status` says how far the search has run of what it gives: all of it here,
        // and on a shard run alone up to the first rung, that shard's trials' first rung.
        let status = |db: &Path| {
            String::from_utf8(farm_ok(&["status", "--db", db.to_str().unwrap()]).stdout).unwrap()
        };
        let done = status(&db);
        assert!(
            done.contains(
                "810 of the 810 episodes the search gives its trials have run (100 %); it gives 11 % of the 7290"
            ),
            "{done}"
        );
        let shard = dir.join(format!("{goal}-shard.sqlite"));
        farm_ok(&[
            "run",
            halving.to_str().unwrap(),
            "--db",
            shard.to_str().unwrap(),
            "--shard",
            "count:0/2",
            "--quiet",
        ]);
        let first_rung = status(&shard);
        assert!(
            first_rung
                .contains("140 of the 810 episodes the search gives its trials have run (17 %)"),
            "14 of the 27 trials at the first rung of 10 episodes: {first_rung}"
        );

        // The grid continues the paused trials in the same store to the full budget.
        run_search(&grid, &db, "2");

        let mut grid_scores: Vec<(f64, String)> = store
            .jobs("grid")
            .unwrap()
            .into_iter()
            .map(|j| (j.summary.expect("every grid trial ran").last100_mean, j.key))
            .collect();
        assert_eq!(grid_scores.len(), 27);
        grid_scores.sort_by(|a, b| a.0.total_cmp(&b.0));
        let grid_best = match goal {
            "max" => grid_scores.last(),
            _ => grid_scores.first(),
        };
        assert_eq!(grid_best.unwrap().1, known_best, "goal {goal}");

        let report = String::from_utf8(
            farm_ok(&[
                "report",
                "--search",
                "--db",
                db.to_str().unwrap(),
                "--sweep",
                "halving",
            ])
            .stdout,
        )
        .unwrap();
        assert!(
            report.contains("Winner: trial") && report.contains(&known_best[..12]),
            "{report}"
        );
        assert!(
            report.contains("810 episodes given to the trials")
                && report.contains("against 7290 for the full grid of these 27 trials (11.1 %)"),
            "{report}"
        );
        let json = search_json(&db, &["--sweep", "halving"]);
        let search = &json[0];
        assert_eq!(search["winner"]["key"], known_best.as_str());
        assert_eq!(search["compute"]["given"], 810);
        assert_eq!(search["compute"]["full_grid"], 7290);
        assert_eq!(search["trials"].as_array().unwrap().len(), 27);
        assert_eq!(search["rungs"].as_array().unwrap().len(), 4);
    }
}

/// PBT on the synthetic learner, noiseless and fast to plateau, so a member's score is
/// its plateau: copying the top and perturbing must move the population toward the known
/// optimum, its best and its median both, and it must decide the same after `kill -9`.
#[test]
fn pbt_on_a_known_objective_moves_the_population_toward_the_optimum() {
    let dir = scratch("search-synthetic-pbt");
    let manifest = synthetic_manifest(
        &dir,
        "pbt",
        r#"{"rate": 0.5, "noise": 0.0}"#,
        r#"{"pbt": {"population": 8, "generation": 27}}"#,
        "max",
    );
    let db = dir.join("pbt.sqlite");
    run_search(&manifest, &db, "2");
    let store = Store::open_read_only(&db).unwrap();
    let plateau: std::collections::BTreeMap<String, f64> =
        plateaus(&store, "pbt").into_iter().collect();
    let lineage = store.lineage("pbt").unwrap();
    let generation = |g: usize| {
        let mut values: Vec<f64> = lineage
            .iter()
            .filter(|r| r.generation == g)
            .map(|r| plateau[&r.key])
            .collect();
        assert_eq!(values.len(), 8);
        values.sort_by(f64::total_cmp);
        (values[7], (values[3] + values[4]) / 2.0)
    };
    let (first_best, first_median) = generation(0);
    let (last_best, last_median) = generation(9);
    assert!(last_best > first_best, "{first_best} → {last_best}");
    assert!(last_median > first_median, "{first_median} → {last_median}");
    assert!(
        lineage.iter().filter(|r| r.parent.is_some()).count() == 2 * 9,
        "the bottom quarter copies at each of nine boundaries"
    );

    let json = search_json(&db, &[]);
    let search = &json[0];
    assert_eq!(search["lineage"].as_array().unwrap().len(), 8 * 10);
    assert_eq!(search["generations"].as_array().unwrap().len(), 10);
    let winner = &search["winner"];
    assert_eq!(plateau[winner["segment"].as_str().unwrap()], last_best);
    assert_eq!(winner["history"][0]["generation"], 0);
    assert!(winner["replay"]["schedule"].is_array());

    let killed = dir.join("killed.sqlite");
    run_killed_until_done(&manifest, &killed, 15);
    assert_eq!(rows(&db, "pbt"), rows(&killed, "pbt"));
    assert_eq!(
        lineage,
        Store::open_read_only(&killed)
            .unwrap()
            .lineage("pbt")
            .unwrap()
    );
}

/// A PBT winner's weights trained under a schedule of values, which `farm report
/// --search --format json` gives as a run config (`replay`). Run as one job on the
/// search's seed, with the config's `schedule` changing the values where the copies
/// happened, it must store exactly the winner's rows and final policy.
#[test]
fn a_pbt_winners_schedule_run_as_one_job_stores_the_winners_rows() {
    let dir = scratch("search-pbt-replay");
    // Search seed 4: the winner's weights pass through two copies.
    let manifest = pbt_manifest(&dir);
    let text = std::fs::read_to_string(&manifest).unwrap();
    std::fs::write(&manifest, text.replace(r#""seed": 5"#, r#""seed": 4"#)).unwrap();
    let db = dir.join("pbt.sqlite");
    run_search(&manifest, &db, "2");
    let json = search_json(&db, &[]);
    let winner = &json[0]["winner"];
    let replay = &winner["replay"];
    assert_eq!(
        replay["schedule"].as_array().unwrap().len(),
        2,
        "the winner's weights passed through two copies: {winner}"
    );
    let mut set = replay["set"].clone();
    set["schedule"] = replay["schedule"].clone();
    let base: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    let replay_manifest = dir.join("replay.json");
    std::fs::write(
        &replay_manifest,
        serde_json::json!({"name": "replay", "base": base["base"],
                           "variants": [{"name": "winner", "set": set}]})
        .to_string(),
    )
    .unwrap();
    let replayed = dir.join("replay.sqlite");
    run_search(&replay_manifest, &replayed, "1");
    let (pbt, one) = (
        Store::open_read_only(&db).unwrap(),
        Store::open_read_only(&replayed).unwrap(),
    );
    let job = one
        .jobs("replay")
        .unwrap()
        .into_iter()
        .find(|j| j.variant.as_deref() == Some("winner"))
        .unwrap();
    let segment = winner["segment"].as_str().unwrap();
    assert_eq!(
        pbt.episodes(segment).unwrap(),
        one.episodes(&job.key).unwrap()
    );
    assert_eq!(
        pbt.updates(segment).unwrap(),
        one.updates(&job.key).unwrap()
    );
    assert_eq!(pbt.policy(segment).unwrap(), one.policy(&job.key).unwrap());
}

/// While the trials promoted from a rung run, the rung is still decided for a reader:
/// a running trial has reached as far as its stored rows go. Here the winner of a
/// finished search is set back to running, as a claim leaves it (its pause row gone,
/// its rows stored again from its checkpoint); `farm status` and `farm report
/// --search` read its rung as decided and the trial as running, not as "to run".
#[test]
fn a_rung_stays_decided_while_its_promoted_trials_run() {
    let dir = scratch("search-running");
    let (db, done) = finished_halving(&dir, "halving", 27, 10);
    let winner = &done[0];
    claimed_elsewhere(&db, winner);
    let status = |db: &Path| {
        String::from_utf8(farm_ok(&["status", "--db", db.to_str().unwrap()]).stdout).unwrap()
    };
    let running = status(&db);
    for rung in [
        "rung 0 (budget 10): 27 trial(s), 27 reached it; decided, 9 promoted",
        "rung 1 (budget 30): 9 trial(s), 9 reached it; decided, 3 promoted",
        "rung 2 (budget 90): 3 trial(s), 3 reached it; decided, 1 promoted",
    ] {
        assert!(running.contains(rung), "{rung}: {running}");
    }
    assert_eq!(
        trial_state(&db, winner),
        "winner",
        "its rows reach the full budget"
    );

    // Only the first 50 of its 270 episodes stored: rung 2 (90) is open again.
    let unfinished = dir.join("unfinished.sqlite");
    std::fs::copy(&db, &unfinished).unwrap();
    sql(
        &unfinished,
        "DELETE FROM episodes WHERE job = ?1 AND episode >= 50;",
        winner,
    );
    let open = status(&unfinished);
    assert!(
        open.contains("rung 1 (budget 30): 9 trial(s), 9 reached it; decided, 3 promoted")
            && open.contains("rung 2 (budget 90): 3 trial(s), 2 reached it; open"),
        "{open}"
    );
    assert_eq!(trial_state(&unfinished, winner), "running");

    // A last rung of three: while one finalist still runs, the other two have run to
    // the full budget and wait for no one (they were "to run" before).
    let (db, done) = finished_halving(&dir, "finals", 9, 90);
    assert_eq!(done.len(), 3);
    claimed_elsewhere(&db, &done[0]);
    sql(
        &db,
        "DELETE FROM episodes WHERE job = ?1 AND episode >= 200;",
        &done[0],
    );
    for key in &done {
        let expected = if key == &done[0] {
            "running"
        } else {
            "ran to the full budget"
        };
        assert_eq!(trial_state(&db, key), expected, "{key}");
    }
    assert!(search_json(&db, &[])[0]["winner"].is_null());
}

/// A noiseless synthetic successive-halving search `name` of `trials` trials from
/// `min_budget` episodes, run to its end in a store of its own: the store and the keys of
/// the trials that ran to the full budget.
fn finished_halving(
    dir: &Path,
    name: &str,
    trials: usize,
    min_budget: u64,
) -> (PathBuf, Vec<String>) {
    let manifest = synthetic_manifest(
        dir,
        name,
        r#"{"rate": 0.05, "noise": 0.0}"#,
        &format!(
            r#"{{"successive_halving": {{"trials": {trials}, "eta": 3, "min_budget": {min_budget}}}}}"#
        ),
        "max",
    );
    let db = dir.join(format!("{name}.sqlite"));
    run_search(&manifest, &db, "2");
    let done = Store::open_read_only(&db)
        .unwrap()
        .jobs(name)
        .unwrap()
        .into_iter()
        .filter(|j| j.status == "done")
        .map(|j| j.key)
        .collect();
    (db, done)
}

/// Sets trial `key` back to running as a claim by another process leaves it: its
/// summary and pause row gone, its rows kept.
fn claimed_elsewhere(db: &Path, key: &str) {
    sql(
        db,
        "UPDATE jobs SET status = 'running', owner = 'elsewhere', heartbeat = 0 WHERE key = ?1;
         DELETE FROM summaries WHERE job = ?1; DELETE FROM pauses WHERE job = ?1;",
        key,
    );
}

/// Trial `key`'s state in `farm report --search --format json`.
fn trial_state(db: &Path, key: &str) -> serde_json::Value {
    search_json(db, &[])[0]["trials"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["key"] == key)
        .unwrap()["state"]
        .clone()
}
