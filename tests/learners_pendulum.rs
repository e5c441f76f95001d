//! Validation of the learners on Pendulum-v1 (release mode): each learner, with the
//! documented Pendulum defaults, still learns to swing up and balance.
//!
//! What is guarded, and why the thresholds hold with margin: each test trains the first
//! seeds and evaluates each final policy for 100 deterministic episodes — exactly what
//! `farm eval --episodes 100` does on a job of `experiments/pendulum_validation.json` —
//! and requires the *median* over seeds to clear a threshold set from that manifest's
//! twelve-seed distribution (docs/LEARNERS.md, "Validation on Pendulum-v1"): below the
//! distribution's lowest seed, far above an untrained policy (≈ −1200). A median needs
//! most seeds to fail together, which one unlucky seed cannot do. (The old test asked the
//! mean of three seeds for −200, the published rl-baselines3-zoo level, and failed on
//! an AMD CPU whose numerics were then other: the mean of three seeds is luck.)

use farm::algo::eval::{Evaluator, mean_std};
use farm::algo::{self, Algorithm, RunConfig, TrainEvent};
use farm::env::EnvKind;
use farm::rng::{Purpose, substream};
use std::ops::ControlFlow;

/// Trains seeds 0..`seeds` of `algorithm` in parallel; returns each seed's evaluation
/// mean and the arms each APPO run pulled.
fn train_seeds(
    algorithm: Algorithm,
    seeds: u64,
    adjust: impl Fn(&mut RunConfig) + Sync,
) -> Vec<(f64, Vec<usize>)> {
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..seeds)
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
                    // `farm eval`'s evaluation: 100 episodes from its substream.
                    let mut evaluator = Evaluator::new(
                        &config.env,
                        seed,
                        100,
                        substream(seed, Purpose::Evaluation, 2),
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

fn median_of(results: &[(f64, Vec<usize>)]) -> f64 {
    let mut returns: Vec<f64> = results.iter().map(|r| r.0).collect();
    returns.sort_by(f64::total_cmp);
    let n = returns.len();
    if n % 2 == 1 {
        returns[n / 2]
    } else {
        (returns[n / 2 - 1] + returns[n / 2]) / 2.0
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "release-mode validation: run `cargo test --release`"
)]
fn sac_learns_pendulum_in_20k_steps() {
    let results = train_seeds(Algorithm::Sac, 3, |c| {
        assert_eq!(c.budget.env_steps, Some(20_000));
        assert_eq!(c.sac.q_lr, 1e-3);
        assert_eq!(c.sac.policy_lr, 1e-3);
    });
    let median = median_of(&results);
    eprintln!(
        "SAC Pendulum 20k: {:?}, median {median:.1}",
        results.iter().map(|r| r.0).collect::<Vec<_>>()
    );
    // Twelve seeds: median −144.3, lowest −161.9 (zoo: −157 ± 89).
    assert!(
        median >= -190.0,
        "SAC median evaluation return {median:.1} < −190"
    );
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "release-mode validation: run `cargo test --release`"
)]
fn ppo_learns_pendulum_in_200k_steps() {
    let results = train_seeds(Algorithm::Ppo, 5, |c| {
        assert_eq!(c.budget.env_steps, Some(200_000))
    });
    let median = median_of(&results);
    eprintln!(
        "PPO Pendulum 200k: {:?}, median {median:.1}",
        results.iter().map(|r| r.0).collect::<Vec<_>>()
    );
    // Twelve seeds: median −187.5, lowest −241.5 (zoo, tuned with gSDE: −172 ± 104).
    assert!(
        median >= -260.0,
        "PPO median evaluation return {median:.1} < −260"
    );
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "release-mode validation: run `cargo test --release`"
)]
fn appo_with_six_arms_learns_pendulum_and_tries_every_arm() {
    let results = train_seeds(Algorithm::Appo, 5, |c| {
        c.appo.arms = farm::algo::appo::Arms::Named(farm::algo::appo::ArmSet::Arms6);
    });
    let median = median_of(&results);
    eprintln!(
        "APPO arms6 Pendulum 200k: {:?}, median {median:.1}",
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
    // Twelve seeds: median −193.5, lowest −249.0.
    assert!(
        median >= -260.0,
        "APPO median evaluation return {median:.1} < −260"
    );
}
