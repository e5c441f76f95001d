//! A regression test that learning on the AUV task works at all: PPO with the defaults, a
//! CI-sized budget (200 episodes, about 10 s), seed 0, on the easy site.
//!
//! It guards the defects of the learners issue: with the done flag χ fed to the critic
//! (every time-limit bootstrap was noise) and PPO's Gaussian centred on v = v_min (half of
//! all exploratory speed commands clipped to standing still), this run succeeded in 49 %
//! of episodes 100–199; with both fixed and today's defaults, 81 % (the first 200 episodes
//! of `learnability`'s PPO seed 0 in results/learning.sqlite, the same job). The threshold
//! sits between the two, so either defect coming back fails it (checked: the code before
//! the fixes fails it with 49). Since numerics revision 2 the run is the same on every CPU,
//! so the margin does not depend on the machine; a change of numerics moves it, and
//! `tests/numerics.rs`' fingerprints say so first.

use farm::algo::{Algorithm, RunConfig, TrainEvent, train};
use farm::env::{EnvKind, Outcome};
use std::ops::ControlFlow;

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "trains for 200 episodes: run with --release"
)]
fn ppo_learns_to_reach_the_target_on_the_easy_site() {
    let mut config = RunConfig::defaults(Algorithm::Ppo, EnvKind::Auv);
    config.budget.episodes = Some(200);
    let mut outcomes = Vec::new();
    train(&config, &mut |event| {
        if let TrainEvent::EpisodeFinished(e) = event {
            outcomes.push(e.outcome);
        }
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(outcomes.len(), 200);
    let late = &outcomes[100..];
    let success = late.iter().filter(|&&o| o == Outcome::Goal).count();
    let timeouts = late.iter().filter(|&&o| o == Outcome::Timeout).count();
    assert!(
        success >= 65,
        "PPO reached the target in {success} of episodes 100-199 (needs 65; 49 before the fixes)"
    );
    assert!(timeouts <= 5, "{timeouts} timeouts in episodes 100-199");
}

/// APPO's evaluations, which pay the bandit, are part of the cost: with the defaults they
/// never take more env steps than the rollout they follow, and the arm is paid the
/// change the update made (the paper's level-paid reward is the evaluation mean itself).
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "trains for 60 episodes: run with --release"
)]
fn appo_evaluation_costs_at_most_the_training_it_follows() {
    for reward in [
        farm::algo::appo::BanditReward::Improvement,
        farm::algo::appo::BanditReward::Level,
    ] {
        let mut config = RunConfig::defaults(Algorithm::Appo, EnvKind::Auv);
        config.budget.episodes = Some(60);
        config.appo.reward = reward;
        let (mut previous_steps, mut updates) = (0, 0);
        let mut last_evaluation = f64::NAN;
        let outcome = train(&config, &mut |event| {
            match event {
                TrainEvent::Evaluation(e) => {
                    let rollout = e.env_steps - previous_steps;
                    previous_steps = e.env_steps;
                    assert!(
                        e.eval_steps <= rollout,
                        "{reward:?}: update {} evaluated {} steps after a {rollout}-step rollout",
                        e.update,
                        e.eval_steps
                    );
                    last_evaluation = e.mean_return;
                    updates += 1;
                }
                TrainEvent::BanditPull(p) if reward == farm::algo::appo::BanditReward::Level => {
                    assert_eq!(p.reward, last_evaluation);
                }
                _ => {}
            }
            ControlFlow::Continue(())
        })
        .unwrap();
        assert!(updates >= 3, "{reward:?}: {updates} updates");
        assert!(outcome.eval_steps <= outcome.env_steps);
        assert!(outcome.eval_steps > 0);
    }
}
