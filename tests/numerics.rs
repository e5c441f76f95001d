//! The numerics are fixed: a dozen short jobs hash to the fingerprints checked in beside
//! this file, under every SIMD path this CPU has (`FARM_SIMD`), so a change of any bit of
//! a result — a kernel, a transcendental, a learner's arithmetic — fails here until it is
//! made deliberately: `farm::NUMERICS_REVISION` bumped and the fingerprints rewritten
//! (`FARM_UPDATE_FINGERPRINTS=1 cargo test --release --test numerics`), visible in review.
//!
//! Each fingerprint hashes a job's every training episode, evaluation and bandit pull
//! (their JSON, which keeps every f64 bit) and its final policy's bytes — what training
//! computes; a second hash covers its update records (the learners' diagnostics), which
//! are as deterministic but may be extended without touching the first.

use farm::algo::appo::Arms;
use farm::algo::ppo::Rollout;
use farm::algo::{self, Algorithm, RunConfig, TrainEvent};
use farm::env::auv::world::Difficulty;
use farm::env::{EnvConfig, EnvKind};
use farm::nn::simd::SimdPath;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::process::Command;

/// The jobs: every learner on Pendulum (two seeds) and on the AUV task's easy and hard
/// sites (hard draws a new layout after 10 episodes), small enough to train in seconds
/// even on the scalar path (fma in software).
fn jobs() -> Vec<(String, RunConfig)> {
    let mut jobs = Vec::new();
    for algorithm in [Algorithm::Ppo, Algorithm::Appo, Algorithm::Sac] {
        for (env, difficulty, seed) in [
            (EnvKind::Pendulum, None, 7),
            (EnvKind::Pendulum, None, 8),
            (EnvKind::Auv, Some(Difficulty::Easy), 7),
            (EnvKind::Auv, Some(Difficulty::Hard), 7),
        ] {
            let mut config = RunConfig::defaults(algorithm, env);
            config.seed = seed;
            config.ppo.hidden = vec![24, 24];
            config.ppo.rollout = Rollout::Steps(256);
            config.ppo.minibatch_size = 64;
            config.ppo.update_epochs = 2;
            config.sac.hidden = vec![24, 24];
            config.sac.batch_size = 32;
            config.sac.learning_starts = 200;
            config.appo.arms = Arms::List(vec![0.1, 0.2, 0.3]);
            config.appo.eval_episodes = 2;
            match &mut config.env {
                EnvConfig::Pendulum(_) => {
                    config.budget.env_steps = Some(if algorithm == Algorithm::Sac {
                        800
                    } else {
                        3072
                    });
                    config.budget.episodes = None;
                }
                EnvConfig::Auv(auv) => {
                    auv.difficulty = difficulty.unwrap();
                    auv.max_episode_steps = 120;
                    config.budget.episodes = Some(12);
                    config.budget.env_steps = None;
                }
            }
            let name = format!(
                "{}-{}-seed{seed}",
                algorithm.as_str(),
                difficulty.map_or("pendulum", |d| d.as_str())
            );
            jobs.push((name, config));
        }
    }
    jobs
}

/// FNV-1a, 64 bits: stable across platforms and versions, unlike std's hasher.
fn fnv1a(hash: &mut u64, bytes: &[u8]) {
    for &byte in bytes {
        *hash ^= byte as u64;
        *hash = hash.wrapping_mul(0x100_0000_01b3);
    }
}

fn fingerprint(config: &RunConfig) -> String {
    let (mut hash, mut updates_hash) = (0xcbf2_9ce4_8422_2325u64, 0xcbf2_9ce4_8422_2325u64);
    let (mut events, mut updates) = (0usize, 0usize);
    let outcome = algo::train(config, &mut |event| {
        let bytes = serde_json::to_vec(&event).unwrap();
        if let TrainEvent::Update(_) = event {
            fnv1a(&mut updates_hash, &bytes);
            updates += 1;
        } else {
            fnv1a(&mut hash, &bytes);
            events += 1;
        }
        ControlFlow::Continue(())
    })
    .expect("the fingerprint job trains");
    fnv1a(&mut hash, &outcome.policy.to_blob());
    format!("{hash:016x} ({events} events), updates {updates_hash:016x} ({updates})")
}

fn fingerprints_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fingerprints.txt")
}

fn computed() -> String {
    let mut text = format!(
        "# Fingerprints of tests/numerics.rs's jobs, numerics revision {}.\n",
        farm::NUMERICS_REVISION
    );
    let jobs = jobs();
    let prints: Vec<String> = std::thread::scope(|scope| {
        let handles: Vec<_> = jobs
            .iter()
            .map(|(_, config)| scope.spawn(move || fingerprint(config)))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for ((name, _), print) in jobs.iter().zip(prints) {
        text.push_str(&format!("{name} {print}\n"));
    }
    text
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release mode: run `cargo test --release`")]
fn the_jobs_hash_to_the_checked_in_fingerprints() {
    let path = SimdPath::ALL
        .into_iter()
        .find(|p| Some(p.name()) == std::env::var("FARM_SIMD").ok().as_deref())
        .unwrap_or_else(SimdPath::best);
    let got = computed();
    if std::env::var_os("FARM_UPDATE_FINGERPRINTS").is_some() {
        std::fs::write(fingerprints_file(), &got).unwrap();
        return;
    }
    let expected = std::fs::read_to_string(fingerprints_file()).unwrap();
    assert!(
        got == expected,
        "numerics changed (SIMD path {}):\n--- checked in\n{expected}--- computed\n{got}\
         If the change is deliberate, bump farm::NUMERICS_REVISION and run \
         FARM_UPDATE_FINGERPRINTS=1 cargo test --release --test numerics",
        path.name()
    );
}

/// The same jobs in a child process per SIMD path this CPU has, each forced with
/// `FARM_SIMD`: all must give the checked-in fingerprints.
#[test]
#[cfg_attr(debug_assertions, ignore = "release mode: run `cargo test --release`")]
fn every_simd_path_this_cpu_has_gives_the_same_bits() {
    let paths = SimdPath::available();
    assert!(paths.contains(&SimdPath::Scalar));
    for path in &paths {
        let output = Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "the_jobs_hash_to_the_checked_in_fingerprints",
                "--include-ignored",
                "--test-threads",
                "1",
            ])
            .env("FARM_SIMD", path.name())
            .env_remove("FARM_UPDATE_FINGERPRINTS")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(
            output.status.success() && stdout.contains("1 passed"),
            "FARM_SIMD={}: {stdout}{}",
            path.name(),
            String::from_utf8_lossy(&output.stderr)
        );
    }
    eprintln!(
        "bit-identical on {}",
        paths
            .iter()
            .map(|p| p.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
}

/// A path the CPU lacks, or a name that is none, is refused at start-up (exit 2).
#[test]
fn an_unknown_or_unsupported_simd_path_is_refused() {
    let farm = env!("CARGO_BIN_EXE_farm");
    let mut refused = vec!["bogus"];
    refused.extend(
        SimdPath::ALL
            .into_iter()
            .filter(|p| !p.supported())
            .map(|p| p.name()),
    );
    for name in refused {
        let output = Command::new(farm)
            .args(["env", "info"])
            .env("FARM_SIMD", name)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "FARM_SIMD={name}: {stderr}");
        assert!(stderr.contains(&format!("FARM_SIMD={name}")), "{stderr}");
    }
}

/// Subnormals are flushed, inputs and results, on every architecture farm runs on (x86
/// FTZ + DAZ, aarch64 FPCR.FZ), and the previous mode comes back: a CPU that kept them
/// would compute other bits wherever a gradient underflows.
#[test]
fn subnormals_are_flushed_while_the_guard_lives() {
    use std::hint::black_box;
    let subnormal = black_box(1.0e-40f32);
    assert!(subnormal.is_subnormal());
    assert_ne!(
        black_box(subnormal) * black_box(1.0f32),
        0.0,
        "kept without the guard"
    );
    {
        let _flush = farm::nn::FlushSubnormals::new();
        // An input flushed (DAZ, FZ): a subnormal times one is zero.
        assert_eq!(black_box(subnormal) * black_box(1.0f32), 0.0);
        // A result flushed (FTZ, FZ): 1e-20 · 1e-20 underflows to a subnormal, then zero.
        assert_eq!(black_box(1.0e-20f32) * black_box(1.0e-20f32), 0.0);
        let tiny = black_box(1.0e-310f64);
        assert_eq!(tiny * black_box(1.0f64), 0.0);
    }
    assert_ne!(
        black_box(subnormal) * black_box(1.0f32),
        0.0,
        "restored on drop"
    );
}
