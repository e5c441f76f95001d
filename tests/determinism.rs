//! Same seed → bit-identical trajectories; different seeds → different worlds.

use farm::env::auv::world::Difficulty;
use farm::env::auv::{AuvConfig, AuvEnv};
use farm::env::pendulum::{Pendulum, PendulumConfig};
use farm::env::{Env, VecEnv};
use farm::rng::{Purpose, stream, substream};
use rand::RngExt;

/// Every number a random-policy rollout of `episodes` episodes produces, as raw bits.
fn fingerprint(seed: u64, episodes: usize) -> Vec<u64> {
    let config = AuvConfig {
        difficulty: Difficulty::Hard,
        ..Default::default()
    };
    let mut env = AuvEnv::new(config, seed).unwrap();
    let mut reset_rng = stream(seed, Purpose::EnvReset);
    let mut action_rng = stream(seed, Purpose::ActionSampling);
    let mut obs = vec![0.0f32; env.spec().observation_dim()];
    let mut bits = vec![];
    for _ in 0..episodes {
        env.reset(&mut reset_rng, &mut obs);
        bits.extend(
            env.obstacles()
                .iter()
                .flat_map(|o| [o.center[0].to_bits(), o.center[1].to_bits()]),
        );
        loop {
            let action = [
                action_rng.random_range(0.0..=1.0f32),
                action_rng.random_range(-1.6..=1.6f32),
            ];
            let step = env.step(&action, &mut obs);
            bits.extend(obs.iter().map(|o| o.to_bits() as u64));
            bits.extend(env.state().iter().map(|s| s.to_bits()));
            bits.push(step.reward.to_bits());
            if step.done() {
                break;
            }
        }
    }
    bits
}

#[test]
fn same_seed_gives_a_bit_identical_rollout() {
    assert_eq!(fingerprint(42, 12), fingerprint(42, 12));
}

#[test]
fn threads_running_beside_each_other_change_nothing() {
    let alone = fingerprint(9, 6);
    let handles: Vec<_> = (0..2)
        .map(|_| std::thread::spawn(|| fingerprint(9, 6)))
        .collect();
    for handle in handles {
        assert_eq!(handle.join().unwrap(), alone);
    }
}

#[test]
fn different_seeds_give_different_layouts() {
    let obstacles = |seed| {
        AuvEnv::new(AuvConfig::default(), seed)
            .unwrap()
            .obstacles()
            .to_vec()
    };
    assert_ne!(obstacles(1), obstacles(2));
    assert_eq!(obstacles(1), obstacles(1));
}

#[test]
fn vec_env_resets_finished_episodes_and_keeps_their_last_observation() {
    let envs = (0..3)
        .map(|_| Pendulum::new(PendulumConfig::default()).unwrap())
        .collect();
    let rngs = (0..3).map(|i| substream(5, Purpose::EnvReset, i)).collect();
    let mut vec_env = VecEnv::new(envs, rngs);
    vec_env.reset();
    let first = vec_env.observations().to_vec();
    assert_ne!(
        first[0..3],
        first[3..6],
        "each env has its own reset stream"
    );
    for i in 1..=200 {
        let steps = vec_env.step(&[0.5, -0.5, 0.0]).to_vec();
        assert!(steps.iter().all(|s| s.truncated == (i == 200)));
        if i == 200 {
            // The final observations are the pre-reset ones; the live ones are fresh resets.
            assert_ne!(vec_env.final_observations(), vec_env.observations());
        }
    }
}
