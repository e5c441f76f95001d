//! Past one machine: shards partition a sweep stably, merging is idempotent and refuses
//! conflicts, and a sweep run as shards (by hand or as a real Slurm job array) merges into
//! exactly the store a local `farm run` makes.

mod common;

use common::farm_output as farm;

use common::scratch;
use farm::farm::manifest::Manifest;
use farm::farm::shard::{Partition, Shard};
use farm::farm::store::Store;
use std::path::{Path, PathBuf};
use std::process::Command;

/// `farm ARGS`, which must succeed; its stderr (where the commands report).
fn farm_ok(args: &[&str]) -> String {
    String::from_utf8_lossy(&common::farm_ok(args).stderr).into_owned()
}

fn keys(seeds: u64) -> Vec<String> {
    let text = format!(
        r#"{{"name": "s", "base": {{"algorithm": "ppo", "env": {{"kind": "pendulum"}}, "budget": {{"env_steps": 1000}}}},
            "grid": {{"seed": {{"range": [0, {seeds}]}}, "ppo.learning_rate": [0.001, 0.0003]}}}}"#
    );
    Manifest::parse(&text)
        .unwrap()
        .expand()
        .unwrap()
        .into_iter()
        .map(|j| j.key)
        .collect()
}

#[test]
fn shards_partition_the_jobs_and_keep_them_when_the_manifest_grows() {
    let small = keys(20);
    let large = keys(60);
    for count in 1..=7 {
        for key in &large {
            let owners: Vec<u64> = (0..count)
                .filter(|&index| hash(index, count).contains(key, 0))
                .collect();
            assert_eq!(
                owners.len(),
                1,
                "{key} must be in exactly one of {count} shards"
            );
        }
        // The 40 jobs of the small manifest keep their shards in the large one.
        let assign = |keys: &[String]| -> std::collections::BTreeMap<String, u64> {
            (0..count)
                .flat_map(|index| {
                    keys.iter()
                        .filter(move |k| hash(index, count).contains(k, 0))
                        .map(move |k| (k.clone(), index))
                })
                .collect()
        };
        let (in_small, in_large) = (assign(&small), assign(&large));
        for (key, shard) in &in_small {
            assert_eq!(
                in_large.get(key),
                Some(shard),
                "{key} moved when the manifest grew"
            );
        }
        // And no shard of a 120-job sweep is starved.
        for index in 0..count {
            let members = large
                .iter()
                .filter(|k| hash(index, count).contains(k, 0))
                .count();
            assert!(
                members * count as usize >= large.len() / 3,
                "shard {index}/{count}: {members}"
            );
        }
    }
    assert_eq!("2/4".parse::<Shard>().unwrap(), hash(2, 4));
    assert_eq!("hash:2/4".parse::<Shard>().unwrap(), hash(2, 4));
    for bad in ["4/4", "1", "a/b", "0/0", "-1/3", "round:1/4", "count:4/4"] {
        assert!(bad.parse::<Shard>().is_err(), "{bad} accepted");
    }
}

fn hash(index: u64, count: u64) -> Shard {
    Shard {
        index,
        count,
        by: Partition::Hash,
    }
}

#[test]
fn count_shards_deal_jobs_by_position_balanced_to_one() {
    let jobs = keys(60).len() as u64; // 120 jobs
    for count in 1..=7 {
        let shard: Shard = format!("count:0/{count}").parse().unwrap();
        assert_eq!(shard.by, Partition::Count);
        let sizes: Vec<u64> = (0..count)
            .map(|index| {
                let shard = Shard {
                    index,
                    count,
                    by: Partition::Count,
                };
                (0..jobs).filter(|&p| shard.contains("any key", p)).count() as u64
            })
            .collect();
        assert_eq!(sizes.iter().sum::<u64>(), jobs, "every job in one shard");
        let (min, max) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
        assert!(max - min <= 1, "{count} shards: {sizes:?}");
    }
    // The quickstart's six jobs over four shards: none empty, which hash cannot promise.
    let six: Vec<u64> = (0..4)
        .map(|index| {
            (0..6u64)
                .filter(|&p| {
                    Shard {
                        index,
                        count: 4,
                        by: Partition::Count,
                    }
                    .contains("", p)
                })
                .count() as u64
        })
        .collect();
    assert_eq!(six, [2, 2, 1, 1]);
}

/// A small sweep of eight quick Pendulum jobs.
fn manifest(dir: &Path) -> PathBuf {
    let path = dir.join("sweep.json");
    std::fs::write(
        &path,
        r#"{"name": "sweep", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 3000}, "ppo": {"hidden": [16, 16], "num_envs": 2, "rollout": {"steps": 256}}},
            "grid": {"seed": {"range": [0, 4]}},
            "variants": [{"name": "appo", "set": {"algorithm": "appo", "appo.arms": [0.1, 0.2], "appo.eval_episodes": 2}}]}"#,
    )
    .unwrap();
    path
}

/// Every job of the sweep with everything it produced (wall times aside).
fn contents(db: &Path) -> Vec<String> {
    let store = Store::open(db).unwrap();
    let mut jobs = store.jobs("sweep").unwrap();
    jobs.sort_by(|a, b| a.key.cmp(&b.key));
    jobs.iter()
        .map(|j| {
            let mut summary = j.summary.clone().unwrap();
            summary.wall_seconds = 0.0;
            format!(
                "{} {} {:?} {:?} {:?} {:?}",
                j.key,
                j.status,
                summary,
                store.episodes(&j.key).unwrap(),
                store.bandit_pulls(&j.key).unwrap(),
                store.trajectories(&j.key).unwrap(),
            )
        })
        .collect()
}

fn run_local(dir: &Path, manifest: &Path) -> PathBuf {
    let local = dir.join("local.sqlite");
    farm_ok(&[
        "run",
        manifest.to_str().unwrap(),
        "--db",
        local.to_str().unwrap(),
        "--quiet",
    ]);
    local
}

/// `farm run --shard {kind}M/3` for M = 0, 1, 2, each into its own store: the stores and
/// what each run printed.
fn run_shards(dir: &Path, manifest: &Path, kind: &str) -> (Vec<PathBuf>, Vec<String>) {
    let shards: Vec<PathBuf> = (0..3)
        .map(|m| dir.join(format!("shard-{m}.sqlite")))
        .collect();
    let printed = shards
        .iter()
        .enumerate()
        .map(|(m, shard)| {
            farm_ok(&[
                "run",
                manifest.to_str().unwrap(),
                "--shard",
                &format!("{kind}{m}/3"),
                "--db",
                shard.to_str().unwrap(),
                "--quiet",
            ])
        })
        .collect();
    (shards, printed)
}

#[test]
fn shards_merged_equal_a_local_run_and_merging_again_changes_nothing() {
    let dir = scratch("merge");
    let manifest = manifest(&dir);
    let (shards, printed) = run_shards(&dir, &manifest, "");
    for (m, printed) in printed.iter().enumerate() {
        assert!(
            printed.contains(&format!("in shard {m}/3 (of 8 in all)")),
            "{printed}"
        );
    }
    let merged = dir.join("merged.sqlite");
    let mut args = vec!["merge", "--into", merged.to_str().unwrap()];
    args.extend(shards.iter().map(|s| s.to_str().unwrap()));
    farm_ok(&args);
    let local = run_local(&dir, &manifest);
    let once = contents(&merged);
    assert_eq!(once.len(), 8);
    assert_eq!(
        once,
        contents(&local),
        "merged shards differ from a local run"
    );

    // Again, and the local store on top: nothing changes; every job was already there.
    farm_ok(&args);
    let printed = farm_ok(&[
        "merge",
        "--into",
        merged.to_str().unwrap(),
        local.to_str().unwrap(),
    ]);
    assert!(
        printed.contains("0 new jobs, 0 completed here, 8 already identical"),
        "{printed}"
    );
    assert_eq!(contents(&merged), once);
}

#[test]
fn count_shards_run_balanced_and_merge_equal_to_a_local_run() {
    let dir = scratch("count-merge");
    let manifest = manifest(&dir);
    let (shards, printed) = run_shards(&dir, &manifest, "count:");
    for (m, printed) in printed.iter().enumerate() {
        // 8 jobs over 3 shards: 3, 3 and 2.
        let expected = if m < 2 { 3 } else { 2 };
        assert!(
            printed.contains(&format!(
                "{expected} jobs in shard count:{m}/3 (of 8 in all)"
            )),
            "{printed}"
        );
    }
    let merged = dir.join("merged.sqlite");
    let mut args = vec!["merge", "--into", merged.to_str().unwrap()];
    args.extend(shards.iter().map(|s| s.to_str().unwrap()));
    farm_ok(&args);
    assert_eq!(contents(&merged), contents(&run_local(&dir, &manifest)));
}

#[test]
fn merging_a_different_result_for_a_job_is_refused_and_changes_nothing() {
    let dir = scratch("conflict");
    let manifest = manifest(&dir);
    let target = run_local(&dir, &manifest);
    let tampered = dir.join("tampered.sqlite");
    farm_ok(&[
        "run",
        manifest.to_str().unwrap(),
        "--db",
        tampered.to_str().unwrap(),
        "--quiet",
    ]);
    // One episode of one job computed differently.
    let status = Command::new("python3")
        .args([
            "-c",
            "import sqlite3, sys; db = sqlite3.connect(sys.argv[1]); \
             db.execute('UPDATE episodes SET episode_return = episode_return + 1 WHERE rowid = 1'); db.commit()",
            tampered.to_str().unwrap(),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let before = contents(&target);
    let output = farm(&[
        "merge",
        "--into",
        target.to_str().unwrap(),
        tampered.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("done in both stores with different results (table `episodes` differs)"),
        "{stderr}"
    );
    assert_eq!(contents(&target), before);
}

#[test]
fn slurm_writes_an_array_script_with_the_options_asked_for() {
    let dir = scratch("script");
    let manifest = manifest(&dir);
    let script_dir = dir.join("slurm");
    let output = farm(&[
        "slurm",
        manifest.to_str().unwrap(),
        "--shards",
        "5",
        "--throttle",
        "2",
        "--partition",
        "gpu",
        "--time",
        "01:30:00",
        "--cpus-per-task",
        "4",
        "--script-dir",
        script_dir.to_str().unwrap(),
        "--shards-dir",
        dir.join("shards").to_str().unwrap(),
    ]);
    assert!(output.status.success());
    let script = std::fs::read_to_string(script_dir.join("sweep.sbatch")).unwrap();
    for line in [
        "#SBATCH --array=0-4%2",
        "#SBATCH --partition=gpu",
        "#SBATCH --time=01:30:00",
        "#SBATCH --cpus-per-task=4",
        "#SBATCH --signal=B:TERM@120",
        "#SBATCH --requeue",
        "--shard \"count:${SLURM_ARRAY_TASK_ID}/5\"",
    ] {
        assert!(script.contains(line), "script lacks {line}:\n{script}");
    }
    let bad = farm(&["run", manifest.to_str().unwrap(), "--shard", "3/3"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("0 ≤ M < N"));
}

/// Needs a running Slurm (`scripts/slurm-up.sh`; `scripts/test.sh` starts one).
#[test]
#[ignore = "needs Slurm; run by scripts/test.sh"]
fn a_slurm_job_array_of_four_shards_merges_into_the_local_result() {
    let dir = scratch("slurm");
    let manifest = manifest(&dir);
    let merged = dir.join("merged.sqlite");
    let output = Command::new(env!("CARGO_BIN_EXE_farm"))
        .current_dir(&dir)
        .args([
            "slurm",
            manifest.to_str().unwrap(),
            "--shards",
            "4",
            "--cpus-per-task",
            "1",
            "--into",
            merged.to_str().unwrap(),
            "--wait",
        ])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "farm slurm --wait failed: {}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    for m in 0..4 {
        assert!(
            dir.join(format!("results/shards/sweep-{m}.sqlite"))
                .exists()
        );
        assert!(dir.join(format!("results/slurm/sweep-{m}.out")).exists());
    }
    assert_eq!(contents(&merged), contents(&run_local(&dir, &manifest)));
}

/// A good shard and a conflicting one merged together: the conflict is found before the
/// target takes anything, so the merge is all or nothing across its inputs.
#[test]
fn a_merge_with_one_conflicting_input_merges_nothing() {
    let dir = scratch("all-or-nothing");
    let manifest = manifest(&dir);
    let (shards, _) = run_shards(&dir, &manifest, "count:");
    let tampered = run_local(&dir, &manifest);
    let status = Command::new("python3")
        .args([
            "-c",
            "import sqlite3, sys; db = sqlite3.connect(sys.argv[1]); \
             db.execute('UPDATE episodes SET episode_return = episode_return + 1'); db.commit()",
            tampered.to_str().unwrap(),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let target = dir.join("target.sqlite");
    let output = farm(&[
        "merge",
        "--into",
        target.to_str().unwrap(),
        shards[0].to_str().unwrap(),
        tampered.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("nothing was merged into"), "{stderr}");
    let store = Store::open_read_only(&target).unwrap();
    assert!(
        store.sweeps().unwrap().is_empty(),
        "the target took a sweep"
    );
    assert_eq!(store.counts("sweep", None).unwrap().done, 0);
    // No staging store is left beside the target.
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".merge-"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// Another program's SQLite database is neither a merge target nor an input: farm's
/// tables are never written into it, and it keeps every byte.
#[test]
fn merging_into_or_from_a_foreign_database_is_refused() {
    let dir = scratch("foreign");
    let manifest = manifest(&dir);
    let (shards, _) = run_shards(&dir, &manifest, "count:");
    let foreign = dir.join("theirs.sqlite");
    let status = Command::new("python3")
        .args([
            "-c",
            "import sqlite3, sys; db = sqlite3.connect(sys.argv[1]); \
             db.execute('CREATE TABLE notes (body TEXT)'); db.execute(\"INSERT INTO notes VALUES ('mine')\"); db.commit()",
            foreign.to_str().unwrap(),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let before = std::fs::read(&foreign).unwrap();
    for args in [
        vec![
            "merge",
            "--into",
            foreign.to_str().unwrap(),
            shards[0].to_str().unwrap(),
        ],
        vec![
            "merge",
            "--into",
            shards[1].to_str().unwrap(),
            foreign.to_str().unwrap(),
        ],
        vec![
            "run",
            manifest.to_str().unwrap(),
            "--db",
            foreign.to_str().unwrap(),
        ],
    ] {
        let output = farm(&args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(
            stderr.contains("another program") || stderr.contains("not a farm store"),
            "{stderr}"
        );
        assert_eq!(
            std::fs::read(&foreign).unwrap(),
            before,
            "{args:?} changed it"
        );
    }
}

/// `farm merge --sweep S` moves one sweep of a store, with its jobs and their results,
/// and nothing else; a sweep the input lacks is a usage error that writes nothing.
#[test]
fn merge_of_one_sweep_takes_that_sweep_and_its_jobs_alone() {
    let dir = scratch("merge-sweep");
    let source = dir.join("source.sqlite");
    // Seeds 2-3 and 3-5: one job (seed 3) is in both sweeps.
    for (name, first, end) in [("kept", 2, 4), ("left", 3, 6)] {
        let manifest = dir.join(format!("{name}.json"));
        std::fs::write(
            &manifest,
            format!(
                r#"{{"name": "{name}", "base": {{"algorithm": "ppo", "env": {{"kind": "pendulum"}},
                    "budget": {{"env_steps": 400}},
                    "ppo": {{"rollout": {{"steps": 32}}, "num_envs": 1, "minibatch_size": 32, "hidden": [4]}}}},
                    "grid": {{"seed": {{"range": [{first}, {end}]}}}}}}"#
            ),
        )
        .unwrap();
        farm_ok(&[
            "run",
            manifest.to_str().unwrap(),
            "--db",
            source.to_str().unwrap(),
            "--quiet",
        ]);
    }
    let target = dir.join("target.sqlite");
    let (target_arg, source_arg) = (target.to_str().unwrap(), source.to_str().unwrap());
    let printed = farm_ok(&["merge", "--sweep", "kept", "--into", target_arg, source_arg]);
    assert!(printed.contains("2 new jobs"), "{printed}");
    let (from, into) = (Store::open(&source).unwrap(), Store::open(&target).unwrap());
    assert_eq!(into.sweeps().unwrap(), vec!["kept".to_string()]);
    let (kept, copied) = (from.jobs("kept").unwrap(), into.jobs("kept").unwrap());
    assert_eq!(copied.len(), 2);
    for (a, b) in kept.iter().zip(&copied) {
        assert_eq!((&a.key, &a.status), (&b.key, &b.status));
        let episodes = from.episodes(&a.key).unwrap();
        assert_eq!(episodes.len(), 2, "400 steps of Pendulum");
        assert_eq!(episodes, into.episodes(&b.key).unwrap());
    }
    // The job both sweeps share came (as `kept`'s); `left`'s own seeds 4 and 5 did not.
    let left_only: Vec<String> = from
        .jobs("left")
        .unwrap()
        .into_iter()
        .map(|j| j.key)
        .filter(|key| !kept.iter().any(|k| &k.key == key))
        .collect();
    assert_eq!(left_only.len(), 2);
    for key in &left_only {
        assert_eq!(from.episodes(key).unwrap().len(), 2);
        assert!(into.episodes(key).unwrap().is_empty(), "{key} came along");
    }

    let output = farm(&["merge", "--sweep", "nope", "--into", target_arg, source_arg]);
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("has no sweep `nope` (it has: "), "{stderr}");
    assert_eq!(into.sweeps().unwrap(), vec!["kept".to_string()]);
}

/// `farm merge` only reads its inputs. A store of an older schema (the committed
/// Pendulum store is schema 6) is merged through a migrated copy that is then removed,
/// so the input keeps every byte, as a current one does; the target gets every sweep
/// and every job's episodes.
#[test]
fn merging_leaves_every_input_byte_for_byte_as_it_was() {
    let dir = scratch("merge-reads-only");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for name in ["pendulum.sqlite", "search_synthetic.sqlite"] {
        let source = dir.join(name);
        std::fs::copy(root.join("results").join(name), &source).unwrap();
        let before = std::fs::read(&source).unwrap();
        let reader = Store::open_read_only(&source).unwrap();
        let target = dir.join(format!("into-{name}"));
        farm_ok(&[
            "merge",
            "--into",
            target.to_str().unwrap(),
            source.to_str().unwrap(),
        ]);
        assert!(
            std::fs::read(&source).unwrap() == before,
            "merging from {name} rewrote it"
        );
        let into = Store::open_read_only(&target).unwrap();
        let sweeps = reader.sweeps().unwrap();
        assert!(!sweeps.is_empty());
        assert_eq!(into.sweeps().unwrap(), sweeps, "{name}");
        for sweep in &sweeps {
            let jobs = reader.jobs(sweep).unwrap();
            assert_eq!(into.jobs(sweep).unwrap().len(), jobs.len());
            for job in jobs.iter().step_by(7) {
                assert_eq!(
                    into.episodes(&job.key).unwrap(),
                    reader.episodes(&job.key).unwrap(),
                    "{name}: {sweep} {}",
                    job.key
                );
            }
        }
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|f| f.contains("merge-source"))
            .collect();
        assert!(left.is_empty(), "the migrated copy stayed: {left:?}");
    }
}
