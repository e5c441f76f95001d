//! The reward of paper Eq. (13)–(16), on its own and inside hand-built episodes.

use farm::env::auv::reward::RewardConfig;
use farm::env::auv::world::{EpisodeLayout, Obstacle};
use farm::env::auv::{AuvConfig, AuvEnv};
use farm::env::{Env, Outcome};

const L_SAFE: f64 = 1.6;
const L_MAX: f64 = 2.5;

#[test]
fn collision_penalty_steps_with_the_ceil_of_eq_13() {
    let r = RewardConfig::default();
    // −500 · ceil(1.6 / l): l ∈ [0.8, 1.6) → ×2, [0.5333, 0.8) → ×3, …
    assert_eq!(r.collision_term(L_SAFE, 1.59), -1000.0);
    assert_eq!(r.collision_term(L_SAFE, 0.8), -1000.0);
    assert_eq!(r.collision_term(L_SAFE, 0.79), -1500.0);
    assert_eq!(r.collision_term(L_SAFE, 0.54), -1500.0);
    assert_eq!(r.collision_term(L_SAFE, 0.53), -2000.0);
    assert_eq!(
        r.collision_term(L_SAFE, 0.0),
        -5000.0,
        "capped at max_multiplier = 10"
    );
}

#[test]
fn goal_reward_steps_with_the_ceil_of_eq_14() {
    let r = RewardConfig::default();
    assert_eq!(r.goal_term(L_MAX, 2.5), 1000.0, "exactly at l_max");
    assert_eq!(r.goal_term(L_MAX, 2.49), 2000.0);
    assert_eq!(r.goal_term(L_MAX, 1.25), 2000.0);
    assert_eq!(r.goal_term(L_MAX, 1.24), 3000.0);
    assert_eq!(r.goal_term(L_MAX, 0.0), 10_000.0, "capped");
}

#[test]
fn progress_term_of_eq_15() {
    let r = RewardConfig::default();
    // −0.2 + 5·(10 − 9.8) + 2·(0.5 − 0.3) = −0.2 + 1.0 + 0.4
    assert!((r.progress_term(10.0, 9.8, 0.5, 0.3) - 1.2).abs() < 1e-12);
    // Moving away and turning away costs.
    assert!((r.progress_term(9.8, 10.0, 0.3, 0.5) - (-0.2 - 1.0 - 0.4)).abs() < 1e-12);
    // Angle differences are wrapped into (−π, π]: 3 − (−3) = 6 rad is really 6 − 2π.
    let wrapped = 6.0 - 2.0 * std::f64::consts::PI;
    assert!((r.progress_term(5.0, 5.0, 3.0, -3.0) - (-0.2 + 2.0 * wrapped)).abs() < 1e-12);
}

#[test]
fn weights_of_eq_16() {
    let r = RewardConfig {
        weight_collision: 2.0,
        weight_goal: 0.5,
        weight_progress: 3.0,
        ..Default::default()
    };
    assert_eq!(r.total(-1000.0, 2000.0, 1.5), -2000.0 + 1000.0 + 4.5);
}

/// An empty site (no obstacles) with the vehicle at `start` and the given targets.
fn scenario(
    config: AuvConfig,
    obstacles: &[Obstacle],
    start: [f64; 3],
    targets: Vec<[f64; 2]>,
) -> (AuvEnv, Vec<f32>) {
    let mut env = AuvEnv::new(config, 0).unwrap();
    let mut obs = vec![0.0f32; env.spec().observation_dim()];
    env.start_scenario(obstacles, &EpisodeLayout { start, targets }, &mut obs);
    (env, obs)
}

#[test]
fn each_target_pays_once_on_first_detection_then_the_next_is_current() {
    let (mut env, mut obs) = scenario(
        AuvConfig::default(),
        &[],
        [10.0, 20.0, 0.0],
        vec![[15.0, 20.0], [30.0, 20.0]],
    );
    let reward = env.config().reward.clone();
    let mut goal_steps = vec![];
    let mut last = None;
    for i in 1..=200 {
        let step = env.step(&[1.0, 0.0], &mut obs);
        if step.info.reward_terms[1] != 0.0 {
            let distance_to_reached =
                if goal_steps.is_empty() { 15.0 } else { 30.0 } - env.state()[0];
            assert_eq!(
                step.info.reward_terms[1],
                reward.goal_term(L_MAX, distance_to_reached.abs())
            );
            goal_steps.push(i);
        }
        if goal_steps.len() == 1 && !step.done() {
            assert_eq!(
                env.current_target(),
                1,
                "after the first target the second is current"
            );
            assert_eq!(step.info.targets_reached, 1);
        }
        if step.done() {
            last = Some(step);
            break;
        }
    }
    let last = last.expect("the episode ends at the last target");
    assert_eq!(
        goal_steps.len(),
        2,
        "one payment per target: {goal_steps:?}"
    );
    assert!(last.terminated && !last.truncated);
    assert_eq!(last.info.outcome, Outcome::Goal);
    assert_eq!(last.info.targets_reached, 2);
    assert_eq!(*obs.last().unwrap(), 1.0, "χ = 1 on the last observation");
}

#[test]
fn collision_ends_the_episode_with_eq_13() {
    let obstacle = Obstacle {
        center: [16.0, 20.0],
        radius: 1.0,
    };
    let (mut env, mut obs) = scenario(
        AuvConfig::default(),
        &[obstacle],
        [10.0, 20.0, 0.0],
        vec![[30.0, 30.0]],
    );
    let reward = env.config().reward.clone();
    for _ in 0..100 {
        let step = env.step(&[1.0, 0.0], &mut obs);
        let shortest = env
            .beam_readings()
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        if step.done() {
            assert!(shortest < L_SAFE);
            assert!(step.terminated);
            assert_eq!(step.info.outcome, Outcome::Collision);
            assert_eq!(
                step.info.reward_terms[0],
                reward.collision_term(L_SAFE, shortest)
            );
            assert_eq!(
                step.reward,
                step.info.reward_terms[0] + step.info.reward_terms[2]
            );
            return;
        }
        assert!(shortest >= L_SAFE);
        assert_eq!(step.info.reward_terms[0], 0.0);
    }
    panic!("the vehicle drove 25 m at an obstacle 5 m ahead without colliding");
}

#[test]
fn every_step_pays_the_progress_term() {
    let (mut env, mut obs) = scenario(
        AuvConfig::default(),
        &[],
        [10.0, 20.0, 0.0],
        vec![[30.0, 20.0]],
    );
    let reward = env.config().reward.clone();
    let before = 20.0;
    let step = env.step(&[0.5, 0.0], &mut obs);
    let after = 30.0 - env.state()[0];
    // Heading error stays 0 on a straight run at the target.
    assert!(
        (step.info.reward_terms[2] - reward.progress_term(before, after, 0.0, 0.0)).abs() < 1e-9
    );
    assert_eq!(step.reward, step.info.reward_terms[2]);
}

#[test]
fn the_time_limit_truncates() {
    let config = AuvConfig {
        max_episode_steps: 5,
        ..Default::default()
    };
    let (mut env, mut obs) = scenario(config, &[], [10.0, 20.0, 0.0], vec![[30.0, 20.0]]);
    for i in 1..=5 {
        let step = env.step(&[0.0, 0.0], &mut obs);
        assert!(!step.terminated);
        assert_eq!(step.truncated, i == 5);
        assert_eq!(
            step.info.outcome,
            if i == 5 {
                Outcome::Timeout
            } else {
                Outcome::Running
            }
        );
        // Standing still costs exactly the step penalty.
        assert!((step.reward + 0.2).abs() < 1e-12);
    }
}

/// With `goal_reward` 0 a reached target must still hand over to the next one: the step
/// after it measures progress towards the next target, not a jump from the old distance
/// (which cost −45 to −127 when the switch was keyed on the payment).
#[test]
fn the_next_target_is_measured_when_a_target_is_reached_even_if_it_pays_nothing() {
    let mut config = AuvConfig::default();
    config.reward.goal_reward = 0.0;
    let (mut env, mut obs) = scenario(
        config,
        &[],
        [10.0, 20.0, 0.0],
        vec![[13.0, 20.0], [30.0, 30.0]],
    );
    let mut reached_at = None;
    for i in 0..100 {
        let step = env.step(&[1.0, 0.0], &mut obs);
        let progress = step.info.reward_terms[2];
        if let Some(at) = reached_at {
            // One 0.25 s step at ≤ 1 m/s moves ≤ 0.25 m and turns ≤ 0.4 rad: |r_e| ≤ 0.2 +
            // 5·0.25 + 2·0.4 = 2.25.
            assert!(
                progress.abs() < 2.25,
                "step {i}, {} after the first target: progress {progress}",
                i - at
            );
        }
        if step.info.targets_reached == 1 && reached_at.is_none() {
            reached_at = Some(i);
            assert_eq!(env.current_target(), 1);
        }
        if reached_at.is_some_and(|at| i > at + 3) {
            return;
        }
    }
    panic!("the first target was never reached");
}
