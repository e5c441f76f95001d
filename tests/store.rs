//! The store's claim, record, finish and recovery rules.

mod common;

use farm::algo::{EpisodeRecord, TrainEvent};
use farm::env::Outcome;
use farm::farm::manifest::Manifest;
use farm::farm::store::{JobCounts, Store, Summary};
use std::collections::BTreeSet;
use std::time::Duration;

const MANIFEST: &str = r#"{"name": "tiny", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
  "budget": {"env_steps": 400}}, "grid": {"seed": {"range": [0, 4]}}}"#;
const STALE: Duration = Duration::from_secs(60);

/// A store with MANIFEST registered, its path, and the scratch directory that holds it
/// (removed when the guard drops: keep it bound).
fn fresh_store(name: &str) -> (Store, std::path::PathBuf, common::Scratch) {
    let dir = common::scratch(&format!("store-{name}"));
    let path = dir.join("farm.sqlite");
    let store = Store::open(&path).unwrap();
    let manifest = Manifest::parse(MANIFEST).unwrap();
    store
        .register(&manifest, MANIFEST, &manifest.expand().unwrap())
        .unwrap();
    (store, path, dir)
}

fn episode(index: u64) -> TrainEvent {
    TrainEvent::EpisodeFinished(EpisodeRecord {
        index,
        env_steps: 200 * (index + 1),
        episode_return: -100.0 - index as f64,
        length: 200,
        outcome: Outcome::Timeout,
        reward_terms: [1.0, 2.0, 3.0],
        targets_reached: 0,
    })
}

#[test]
fn claim_record_finish() {
    let (store, _, _dir) = fresh_store("basic");
    assert_eq!(
        store.counts("tiny", None).unwrap(),
        JobCounts {
            pending: 4,
            ..Default::default()
        }
    );
    let claim = store.claim("tiny", None, STALE, false).unwrap().unwrap();
    assert_eq!(claim.config.seed, 0, "jobs are claimed in manifest order");
    assert_eq!(claim.attempts, 1);
    store
        .record(&[
            (claim.key.clone(), episode(0)),
            (claim.key.clone(), episode(1)),
        ])
        .unwrap();
    let episodes = store.episodes(&claim.key).unwrap();
    assert_eq!(episodes.len(), 2);
    assert_eq!(episodes[1].episode_return, -101.0);
    assert_eq!(episodes[1].reward_terms, [1.0, 2.0, 3.0]);
    // Keys make a duplicate row impossible.
    assert!(store.record(&[(claim.key.clone(), episode(1))]).is_err());
    store
        .finish(&claim.key, &Summary::of(&episodes, 400, 0, 1.0), b"policy")
        .unwrap();
    assert_eq!(
        store.counts("tiny", None).unwrap(),
        JobCounts {
            pending: 3,
            done: 1,
            ..Default::default()
        }
    );
    // Registering the sweep again (a resumed run) keeps what is done.
    let manifest = Manifest::parse(MANIFEST).unwrap();
    store
        .register(&manifest, MANIFEST, &manifest.expand().unwrap())
        .unwrap();
    assert_eq!(store.counts("tiny", None).unwrap().done, 1);
}

#[test]
fn a_released_job_is_redone_from_scratch() {
    let (store, _, _dir) = fresh_store("release");
    let claim = store.claim("tiny", None, STALE, false).unwrap().unwrap();
    store.record(&[(claim.key.clone(), episode(0))]).unwrap();
    store.release(&claim.key).unwrap();
    assert!(
        store.episodes(&claim.key).unwrap().is_empty(),
        "partial rows are discarded"
    );
    let again = store.claim("tiny", None, STALE, false).unwrap().unwrap();
    assert_eq!(again.key, claim.key);
    assert_eq!(again.attempts, 2);
}

#[test]
fn jobs_of_a_dead_or_silent_owner_are_taken_back_and_cleaned() {
    let (store, _, _dir) = fresh_store("recover");
    let mut claims = vec![];
    while let Some(claim) = store.claim("tiny", None, STALE, false).unwrap() {
        store.record(&[(claim.key.clone(), episode(0))]).unwrap();
        claims.push(claim);
    }
    assert_eq!(claims.len(), 4);
    assert!(
        store.claim("tiny", None, STALE, false).unwrap().is_none(),
        "our own running jobs are not stale"
    );

    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .unwrap()
        .trim()
        .to_string();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();
    // A process on this host that no longer exists (pid beyond pid_max), fresh heartbeat.
    store
        .stage_owner_for_tests(&claims[1].key, &format!("{host}:4194999:1"), now)
        .unwrap();
    // A process elsewhere that stopped beating two minutes ago.
    store
        .stage_owner_for_tests(&claims[2].key, "other-host:12:1", now - 120.0)
        .unwrap();
    // A process elsewhere that is still beating: not to be touched.
    store
        .stage_owner_for_tests(&claims[3].key, "other-host:13:1", now)
        .unwrap();

    let taken: BTreeSet<String> =
        std::iter::from_fn(|| store.claim("tiny", None, STALE, false).unwrap())
            .map(|c| c.key)
            .collect();
    assert_eq!(
        taken,
        BTreeSet::from([claims[1].key.clone(), claims[2].key.clone()])
    );
    for key in &taken {
        assert!(
            store.episodes(key).unwrap().is_empty(),
            "the dead attempt's rows are gone"
        );
    }
    assert_eq!(store.episodes(&claims[3].key).unwrap().len(), 1);
}

#[test]
fn failed_jobs_keep_their_reason_and_are_retried_only_when_asked() {
    let (store, _, _dir) = fresh_store("fail");
    let claim = store.claim("tiny", None, STALE, false).unwrap().unwrap();
    store
        .fail(&claim.key, "non-finite PPO loss at update 3")
        .unwrap();
    let (status, _, error) = store.job_status(&claim.key).unwrap().unwrap();
    assert_eq!(status, "failed");
    assert_eq!(error.as_deref(), Some("non-finite PPO loss at update 3"));
    let mut others = 0;
    while let Some(c) = store.claim("tiny", None, STALE, false).unwrap() {
        assert_ne!(c.key, claim.key);
        others += 1;
    }
    assert_eq!(others, 3);
    let retried = store.claim("tiny", None, STALE, true).unwrap().unwrap();
    assert_eq!(retried.key, claim.key);
    assert_eq!(retried.attempts, 2);
}

#[test]
fn two_writers_on_one_file_never_claim_the_same_job() {
    let (_, path, _dir) = fresh_store("race");
    let claimed: Vec<Vec<String>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..2)
            .map(|_| {
                let path = path.clone();
                scope.spawn(move || {
                    let store = Store::open(&path).unwrap();
                    std::iter::from_fn(|| store.claim("tiny", None, STALE, false).unwrap())
                        .map(|c| c.key)
                        .collect()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let all: Vec<&String> = claimed.iter().flatten().collect();
    let unique: BTreeSet<&String> = all.iter().copied().collect();
    assert_eq!(all.len(), 4);
    assert_eq!(unique.len(), 4, "a job was claimed twice: {claimed:?}");
}

#[test]
fn re_registering_an_edited_manifest_keeps_results_and_follows_the_new_job_list() {
    let (store, _, _dir) = fresh_store("edit");
    let claim = store.claim("tiny", None, STALE, false).unwrap().unwrap();
    store.record(&[(claim.key.clone(), episode(0))]).unwrap();
    store
        .finish(
            &claim.key,
            &Summary::of(&store.episodes(&claim.key).unwrap(), 200, 0, 1.0),
            b"policy",
        )
        .unwrap();
    // Seeds 0-1 only now: seed 0 is done, seed 1 pending, seeds 2-3 leave the sweep.
    let edited = MANIFEST.replace(r#"{"range": [0, 4]}"#, r#"{"range": [0, 2]}"#);
    let manifest = Manifest::parse(&edited).unwrap();
    store
        .register(&manifest, &edited, &manifest.expand().unwrap())
        .unwrap();
    assert_eq!(
        store.counts("tiny", None).unwrap(),
        JobCounts {
            pending: 1,
            done: 1,
            ..Default::default()
        }
    );
    assert_eq!(
        store.episodes(&claim.key).unwrap().len(),
        1,
        "the done job's rows are kept"
    );
}

#[test]
fn a_job_to_run_takes_the_config_of_todays_expansion_and_a_done_one_keeps_its_own() {
    // A key hashes only the sections its algorithm reads, so a store written by an older
    // farm can hold, under today's key, config text that no longer parses (a renamed
    // APPO field in a SAC job): `farm run --recompute-stale` of such a store died at its
    // first claim. Re-registering must give jobs still to run today's text.
    let (store, path, _dir) = fresh_store("old-config");
    let first = store.claim("tiny", None, STALE, false).unwrap().unwrap();
    store.record(&[(first.key.clone(), episode(0))]).unwrap();
    let episodes = store.episodes(&first.key).unwrap();
    store
        .finish(&first.key, &Summary::of(&episodes, 400, 0, 1.0), b"policy")
        .unwrap();
    let unparsable = r#"{"written_by": "an older farm"}"#;
    let status = sqlite_with_python(&path, &format!("UPDATE jobs SET config = '{unparsable}';"));
    assert!(status.success());
    let manifest = Manifest::parse(MANIFEST).unwrap();
    store
        .register(&manifest, MANIFEST, &manifest.expand().unwrap())
        .unwrap();
    let claim = store.claim("tiny", None, STALE, false).unwrap().unwrap();
    assert_eq!(
        claim.config.seed, 1,
        "the next pending job, its config parsed"
    );
    let config_of = |key: &str| store.jobs_by_key_prefix(key).unwrap().remove(0).1;
    assert_eq!(
        config_of(&first.key),
        unparsable,
        "a done job keeps the text that made it"
    );
    let all = store.jobs_by_key_prefix("").unwrap();
    assert_eq!(all.len(), 4);
    for (key, config) in all.iter().filter(|(key, _)| *key != first.key) {
        assert_ne!(
            config, unparsable,
            "job {key} still to run has today's config"
        );
    }
}

#[test]
fn a_store_error_names_its_cause_once() {
    let dir = common::scratch("store-notdb");
    let path = dir.join("not-a-store.sqlite");
    std::fs::write(
        &path,
        b"these bytes are no SQLite database, not even a header",
    )
    .unwrap();
    let Err(error) = Store::open(&path) else {
        panic!("a non-database opened as a store")
    };
    // As `farm` prints it: the whole chain.
    let printed = format!("{:#}", anyhow::Error::from(error));
    assert_eq!(
        printed.matches("file is not a database").count(),
        1,
        "{printed}"
    );
}

/// Job A: 30 collisions, 90 goals, 80 collisions: best window 90 %, last 100 20 %.
/// Job B: 40 episodes, one goal in four: fewer than a window, so the best is all of them.
fn window_jobs(store: &Store) -> (String, String) {
    let with = |index: u64, outcome: Outcome| match episode(index) {
        TrainEvent::EpisodeFinished(mut e) => {
            e.outcome = outcome;
            TrainEvent::EpisodeFinished(e)
        }
        _ => unreachable!(),
    };
    let mut keys = Vec::new();
    for outcomes in [
        (0..200u64)
            .map(|i| match i {
                30..120 => Outcome::Goal,
                _ => Outcome::Collision,
            })
            .collect::<Vec<_>>(),
        (0..40u64)
            .map(|i| {
                if i % 4 == 0 {
                    Outcome::Goal
                } else {
                    Outcome::Timeout
                }
            })
            .collect(),
    ] {
        let key = store
            .claim("tiny", None, STALE, false)
            .unwrap()
            .unwrap()
            .key;
        let events: Vec<_> = outcomes
            .into_iter()
            .enumerate()
            .map(|(i, o)| (key.clone(), with(i as u64, o)))
            .collect();
        store.record(&events).unwrap();
        let episodes = store.episodes(&key).unwrap();
        store
            .finish(&key, &Summary::of(&episodes, 0, 0, 1.0), b"policy")
            .unwrap();
        keys.push(key);
    }
    (keys[0].clone(), keys[1].clone())
}

fn best_windows(store: &Store) -> Vec<(String, f64)> {
    store
        .jobs("tiny")
        .unwrap()
        .into_iter()
        .filter_map(|j| Some((j.key, j.summary?.best100_success)))
        .collect()
}

#[test]
fn the_best_100_episode_success_window_is_kept_with_each_summary() {
    let (store, _, _dir) = fresh_store("window");
    let (a, b) = window_jobs(&store);
    assert_eq!(best_windows(&store), vec![(a, 0.9), (b, 0.25)]);
}

/// A store finished before schema 5 has no stored best window: read as it is, the
/// readers compute it from the episodes; opened by a writer, migration 5 fills it in
/// with the same numbers Summary::of gives.
#[test]
fn stores_before_schema_5_get_the_same_best_windows() {
    let (store, path, _dir) = fresh_store("window-old");
    let expected = {
        let (a, b) = window_jobs(&store);
        vec![(a, 0.9), (b, 0.25)]
    };
    drop(store);
    // Back to schema 4, as a store written by the previous farm was.
    let old = sqlite_with_python(
        &path,
        "ALTER TABLE summaries DROP COLUMN best100_success;
         ALTER TABLE jobs DROP COLUMN numerics;
         DROP TABLE updates;
         DROP TABLE held_out_episodes;
         DROP TABLE pauses;
         DROP TABLE trial_budgets;
         DROP TABLE pbt_lineage;
         DELETE FROM _sqlx_migrations WHERE version >= 5;",
    );
    assert!(old.success(), "sqlite3 failed");
    let reader = Store::open_read_only(&path).unwrap();
    assert_eq!(best_windows(&reader), expected);
    drop(reader);
    let writer = Store::open(&path).unwrap();
    assert_eq!(best_windows(&writer), expected);
    drop(writer);
    // And the migration stored them: the column itself, read with SQL.
    let stored = std::process::Command::new("python3")
        .args([
            "-c",
            "import sqlite3, sys; c = sqlite3.connect(sys.argv[1]); \
             print(sorted(v for (v,) in c.execute('SELECT best100_success FROM summaries')))",
        ])
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(
        String::from_utf8_lossy(&stored.stdout).trim(),
        "[0.25, 0.9]"
    );
}

/// Runs SQL on the store file with Python's sqlite3 (the farm's own API cannot undo a
/// migration, which is the point).
fn sqlite_with_python(path: &std::path::Path, sql: &str) -> std::process::ExitStatus {
    std::process::Command::new("python3")
        .args([
            "-c",
            "import sqlite3, sys; c = sqlite3.connect(sys.argv[1]); c.executescript(sys.argv[2]); c.commit()",
        ])
        .arg(path)
        .arg(sql)
        .status()
        .unwrap()
}

#[test]
fn shard_counts_and_claims_cover_exactly_the_shards_jobs() {
    use farm::farm::shard::{Partition, Shard};
    let text = r#"{"name": "tiny", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
      "budget": {"env_steps": 400}}, "grid": {"seed": {"range": [0, 11]}}}"#;
    let dir = common::scratch("store-shards");
    let store = Store::open(&dir.join("farm.sqlite")).unwrap();
    let manifest = Manifest::parse(text).unwrap();
    let jobs = manifest.expand().unwrap();
    store.register(&manifest, text, &jobs).unwrap();
    // One job done, so that the counts split by status.
    let first = store.claim("tiny", None, STALE, false).unwrap().unwrap();
    let records = [(first.key.clone(), episode(0))];
    store.record(&records).unwrap();
    let episodes = store.episodes(&first.key).unwrap();
    store
        .finish(&first.key, &Summary::of(&episodes, 400, 0, 1.0), b"policy")
        .unwrap();
    for by in [Partition::Count, Partition::Hash] {
        for index in 0..3 {
            let shard = Shard {
                index,
                count: 3,
                by,
            };
            let members: BTreeSet<&str> = (0u64..)
                .zip(&jobs)
                .filter(|(p, j)| shard.contains(&j.key, *p))
                .map(|(_, j)| j.key.as_str())
                .collect();
            let done = u64::from(members.contains(first.key.as_str()));
            assert_eq!(
                store.counts("tiny", Some(shard)).unwrap(),
                JobCounts {
                    pending: members.len() as u64 - done,
                    done,
                    ..Default::default()
                },
                "{shard}"
            );
            // Claimed until none is left: exactly the shard's pending jobs.
            let mut claimed = Vec::new();
            while let Some(claim) = store.claim("tiny", Some(shard), STALE, false).unwrap() {
                claimed.push(claim.key);
            }
            let expected: BTreeSet<&str> =
                members.into_iter().filter(|k| *k != first.key).collect();
            assert_eq!(
                claimed.iter().map(String::as_str).collect::<BTreeSet<_>>(),
                expected
            );
            assert_eq!(
                claimed.len(),
                expected.len(),
                "{shard}: a job claimed twice"
            );
            for key in &claimed {
                store.release(key).unwrap();
            }
        }
    }
}

/// `merge_from` and a search's paused trials: the copy further along is taken, the same
/// pause with the same rows is identical, the same pause with other rows is refused, and
/// a failure reaches a store that has the trial pending.
#[test]
fn a_merge_takes_the_trial_paused_further_along_and_refuses_two_rows_at_one_pause() {
    let (ahead, ahead_path, _a) = fresh_store("merge-ahead");
    let (behind, behind_path, _b) = fresh_store("merge-behind");
    let pause_after = |store: &Store, episodes: u64, shift: f64| {
        let claim = store.claim("tiny", None, STALE, false).unwrap().unwrap();
        let events: Vec<_> = (0..episodes)
            .map(|i| {
                let mut event = episode(i);
                if let TrainEvent::EpisodeFinished(e) = &mut event {
                    e.episode_return += shift;
                }
                (claim.key.clone(), event)
            })
            .collect();
        store.record(&events).unwrap();
        store.pause(&claim.key, episodes, 200 * episodes).unwrap();
        claim.key
    };
    let key = pause_after(&ahead, 2, 0.0);
    assert_eq!(pause_after(&behind, 1, 0.0), key);
    let stats = behind.merge_from(&ahead_path).unwrap();
    assert_eq!(stats.advanced, 1, "{stats:?}");
    assert_eq!(
        behind.episodes(&key).unwrap(),
        ahead.episodes(&key).unwrap()
    );
    assert_eq!(behind.pauses("tiny").unwrap()[&key], (2, 400));
    // Again: the same pause, the same rows. The other way: behind is not further along.
    assert_eq!(behind.merge_from(&ahead_path).unwrap().identical, 1);
    assert_eq!(ahead.merge_from(&behind_path).unwrap().advanced, 0);

    let (other, other_path, _c) = fresh_store("merge-other");
    assert_eq!(pause_after(&other, 2, 0.5), key);
    let refused = behind.merge_from(&other_path).unwrap_err().to_string();
    assert!(
        refused.contains("paused at the same point in both stores with different rows"),
        "{refused}"
    );
    assert_eq!(
        behind.episodes(&key).unwrap(),
        ahead.episodes(&key).unwrap()
    );

    // A failure in the source marks the target's pending (unpaused) job failed.
    let failed = other.claim("tiny", None, STALE, false).unwrap().unwrap();
    other.fail(&failed.key, "diverged").unwrap();
    let (fresh, _, _d) = fresh_store("merge-failed");
    drop(other);
    let stats = fresh.merge_from(&other_path).unwrap();
    assert_eq!((stats.advanced, stats.unfinished), (1, 3), "{stats:?}");
    let counts = fresh.counts("tiny", None).unwrap();
    assert_eq!((counts.failed, counts.pending), (1, 3), "{counts:?}");
}
