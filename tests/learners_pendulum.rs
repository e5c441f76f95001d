//! Validation of the learners on Pendulum-v1 against published results (release mode).
//!
//! Reference (rl-baselines3-zoo, Pendulum-v1): SAC −157 ± 89 after 20k steps; PPO −172 ±
//! 104 after 100k (tuned, gSDE). Each test trains seeds 0, 1, 2 with the documented
//! Pendulum defaults and evaluates each final policy deterministically for 10 episodes.

use farm::algo::eval::{Evaluator, mean_std};
use farm::algo::{self, Algorithm, RunConfig, TrainEvent};
use farm::env::EnvKind;
use farm::rng::{Purpose, substream};
use std::ops::ControlFlow;

/// Trains seeds 0–2 of `algorithm` in parallel; returns each seed's evaluation mean and
/// the set of arms each APPO run pulled.
fn train_seeds(
    algorithm: Algorithm,
    adjust: impl Fn(&mut RunConfig) + Sync,
) -> Vec<(f64, Vec<usize>)> {
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..3)
            .map(|seed| {
                let adjust = &adjust;
                scope.spawn(move || {
                    let mut config = RunConfig::defaults(algorithm, EnvKind::Pendulum);
                    config.seed = seed;
                    adjust(&mut config);
                    let mut arms = Vec::new();
                    let outcome = algo::train(&config, &mut |event| {
                        if let TrainEvent::BanditPull(pull) = event {
                            arms.push(pull.arm);
                        }
                        ControlFlow::Continue(())
                    })
                    .expect("training succeeds");
                    let mut evaluator = Evaluator::new(
                        &config.env,
                        seed,
                        10,
                        substream(seed, Purpose::Evaluation, 1),
                    )
                    .unwrap();
                    let (returns, _) = evaluator.run(outcome.policy.as_ref());
                    (mean_std(returns).0, arms)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    })
}

fn mean_of(results: &[(f64, Vec<usize>)]) -> f64 {
    results.iter().map(|r| r.0).sum::<f64>() / results.len() as f64
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "release-mode validation: run `cargo test --release`"
)]
fn sac_reaches_minus_200_in_20k_steps() {
    let results = train_seeds(Algorithm::Sac, |c| {
        assert_eq!(c.budget.env_steps, Some(20_000));
        assert_eq!(c.sac.q_lr, 1e-3);
        assert_eq!(c.sac.policy_lr, 1e-3);
    });
    let mean = mean_of(&results);
    eprintln!(
        "SAC Pendulum 20k: {:?}, mean {mean:.1}",
        results.iter().map(|r| r.0).collect::<Vec<_>>()
    );
    assert!(
        mean >= -200.0,
        "SAC mean evaluation return {mean:.1} < −200"
    );
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "release-mode validation: run `cargo test --release`"
)]
fn ppo_reaches_minus_200_in_200k_steps() {
    let results = train_seeds(Algorithm::Ppo, |c| {
        assert_eq!(c.budget.env_steps, Some(200_000))
    });
    let mean = mean_of(&results);
    eprintln!(
        "PPO Pendulum 200k: {:?}, mean {mean:.1}",
        results.iter().map(|r| r.0).collect::<Vec<_>>()
    );
    assert!(
        mean >= -200.0,
        "PPO mean evaluation return {mean:.1} < −200"
    );
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "release-mode validation: run `cargo test --release`"
)]
fn appo_with_six_arms_reaches_minus_200_and_tries_every_arm() {
    let results = train_seeds(Algorithm::Appo, |c| {
        c.appo.arms = farm::algo::appo::Arms::Named(farm::algo::appo::ArmSet::Arms6);
    });
    let mean = mean_of(&results);
    eprintln!(
        "APPO arms6 Pendulum 200k: {:?}, mean {mean:.1}",
        results.iter().map(|r| r.0).collect::<Vec<_>>()
    );
    for (seed, (_, arms)) in results.iter().enumerate() {
        for arm in 0..6 {
            assert!(arms.contains(&arm), "seed {seed} never pulled arm {arm}");
        }
        let mut first_round = arms[..6].to_vec();
        first_round.sort();
        assert_eq!(first_round, [0, 1, 2, 3, 4, 5], "untried arms come first");
    }
    assert!(
        mean >= -200.0,
        "APPO mean evaluation return {mean:.1} < −200"
    );
}
