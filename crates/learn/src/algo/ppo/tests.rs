//! PPO's unit tests: the minibatch gradient against central differences, joint gradient
//! clipping, truncation bootstraps with the done flag hidden, a fresh policy's actions,
//! one layout for every env of a learner.

use super::*;
use crate::algo::Algorithm;
use crate::algo::gradient_check::{assert_mostly_checked, check_gradient};
use crate::env::{EnvConfig, EnvKind};
use std::ops::ControlFlow;

fn auv_run(edit: impl FnOnce(&mut RunConfig)) -> RunConfig {
    let mut run = RunConfig::defaults(Algorithm::Ppo, EnvKind::Auv);
    run.ppo.hidden = vec![16, 16];
    run.ppo.rollout = Rollout::Steps(64);
    edit(&mut run);
    run
}

fn collect_once(ppo: &mut Ppo, budget: &Budget) {
    ppo.start();
    let mut sink = |_| ControlFlow::Continue(());
    ppo.collect(budget, &mut sink);
}

/// χ = 1 only on final observations, which the normaliser never sees: a bootstrap
/// from such an observation fed the critic a clipped +10 it never trained on.
#[test]
fn truncation_bootstraps_see_the_done_flag_hidden() {
    let run = auv_run(|run| {
        let EnvConfig::Auv(auv) = &mut run.env else {
            unreachable!()
        };
        auv.max_episode_steps = 5;
    });
    let mut ppo = Ppo::new(&run).unwrap();
    collect_once(&mut ppo, &run.budget);
    let d = ppo.obs_dim;
    let done_index = ppo.envs[0].spec().episode_flags[0];
    let truncated = ppo.truncations.len();
    assert!(
        truncated > 0,
        "5-step episodes truncate in a 64-step rollout"
    );
    for k in 0..truncated {
        assert_eq!(ppo.truncated_obs[k * d + done_index], 0.0, "bootstrap {k}");
    }
}

/// The actor starts with a mean near 0; unscaled, that commanded v = 0, the lower
/// bound, and half of all exploratory speeds clipped to standing still.
#[test]
fn a_fresh_policy_commands_mid_range_speed() {
    let run = auv_run(|_| {});
    let mut ppo = Ppo::new(&run).unwrap();
    ppo.start();
    let mut scratch = super::super::policy::PolicyScratch::default();
    let mut command = [0.0; 2];
    let raw = ppo.state.raw_obs.clone();
    ppo.policy().act(&raw, 1, &mut scratch, &mut command);
    assert!((command[0] - 0.5).abs() < 0.05, "v = {}", command[0]);
    assert!(command[1].abs() < 0.05, "ω = {}", command[1]);

    collect_once(&mut ppo, &run.budget);
    let stopped = ppo.actions[..ppo.collected() * 2]
        .chunks_exact(2)
        .filter(|u| u[0] <= -1.0)
        .count();
    let share = stopped as f64 / ppo.collected() as f64;
    assert!(share < 0.3, "{share} of speed samples clip to v_min");
}

/// A minibatch of `m` synthetic rows: observations, actions, advantages, returns and
/// old values at random, old log-probabilities within `spread` of the current ones.
fn synthetic_minibatch(ppo: &mut Ppo, m: usize, spread: f32) {
    let mut rng = rng::stream(11, Purpose::Minibatch);
    let mut normal = |scale: f32| scale * standard_normal(&mut rng) as f32;
    let (d, a) = (ppo.obs_dim, ppo.act_dim);
    for x in &mut ppo.mb_obs[..m * d] {
        *x = normal(1.0);
    }
    for x in &mut ppo.mb_actions[..m * a] {
        *x = normal(1.0);
    }
    for j in 0..m {
        ppo.mb_advantages[j] = normal(1.0);
        ppo.mb_returns[j] = normal(3.0);
        ppo.mb_values[j] = normal(3.0);
    }
    let means = ppo
        .state
        .actor
        .forward(&ppo.mb_obs[..m * d], m, &mut ppo.actor_scratch);
    for j in 0..m {
        let current = gaussian::log_prob(
            &means[j * a..(j + 1) * a],
            &ppo.state.log_std,
            &ppo.mb_actions[j * a..(j + 1) * a],
        );
        ppo.mb_log_probs[j] = current + normal(spread);
    }
}

/// L = −surrogate − ent_coef·H + vf_coef·value loss, as `minibatch_gradients` defines it.
fn minibatch_loss(ppo: &mut Ppo, m: usize, clip: f32) -> f64 {
    let (surrogate, v_loss, entropy) = ppo.minibatch_gradients(m, clip);
    surrogate.loss as f64 - ppo.config.ent_coef as f64 * entropy as f64
        + ppo.config.vf_coef as f64 * v_loss as f64
}

/// Which parameter vector of the learner a check perturbs.
#[derive(Debug, Clone, Copy)]
enum Params {
    Actor,
    LogStd,
    Critic,
}

fn params(ppo: &mut Ppo, which: Params) -> &mut Vec<f32> {
    match which {
        Params::Actor => &mut ppo.state.actor.params,
        Params::LogStd => &mut ppo.state.log_std,
        Params::Critic => &mut ppo.state.critic.params,
    }
}

/// Central differences of the real minibatch loss against `minibatch_gradients`, for
/// every `stride`-th parameter of the actor and critic and every log-std.
fn check_against_differences(ppo: &mut Ppo, m: usize, clip: f32, stride: usize) -> (usize, usize) {
    minibatch_loss(ppo, m, clip);
    let analytic = [
        (Params::Actor, ppo.actor_grads.clone(), stride),
        (Params::LogStd, ppo.log_std_grads.clone(), 1),
        (Params::Critic, ppo.critic_grads.clone(), stride),
    ];
    let (mut checked, mut skipped) = (0, 0);
    for (which, grads, stride) in analytic {
        let what = format!("{which:?} (clip {clip})");
        let (c, s) = check_gradient(&grads, stride, &what, |i, shift| {
            let saved = params(ppo, which)[i];
            params(ppo, which)[i] = saved + shift;
            let loss = minibatch_loss(ppo, m, clip);
            params(ppo, which)[i] = saved;
            loss
        });
        (checked, skipped) = (checked + c, skipped + s);
    }
    (checked, skipped)
}

/// The composed PPO step — surrogate through the Gaussian into the actor and the
/// log-std, the entropy bonus, the value loss weighted by vf_coef — is the gradient of
/// its loss, checked on the learner's own code path, clipped and unclipped.
#[test]
fn the_minibatch_gradient_is_the_gradient_of_the_minibatch_loss() {
    let mut run = RunConfig::defaults(Algorithm::Ppo, EnvKind::Pendulum);
    run.ppo.hidden = vec![8, 8];
    run.ppo.ent_coef = 0.05;
    run.ppo.vf_coef = 0.7;
    run.ppo.log_std_init = -0.4;
    let m = 16;
    for (clip, spread, clip_vloss) in [(10.0, 0.05, false), (0.1, 0.3, true)] {
        run.ppo.clip_vloss = clip_vloss;
        let mut ppo = Ppo::new(&run).unwrap();
        synthetic_minibatch(&mut ppo, m, spread);
        let tally = check_against_differences(&mut ppo, m, clip, 5);
        assert_mostly_checked(tally, [4, 5], &format!("clip {clip}"));
    }
}

/// The norm clip scales the actor, log-std and critic gradients by one factor, so the
/// joint norm is max_grad_norm and the direction is kept.
#[test]
fn the_gradient_norm_is_clipped_jointly() {
    let mut run = RunConfig::defaults(Algorithm::Ppo, EnvKind::Pendulum);
    run.ppo.hidden = vec![8, 8];
    let mut ppo = Ppo::new(&run).unwrap();
    synthetic_minibatch(&mut ppo, 16, 0.05);
    ppo.minibatch_gradients(16, 0.2);
    let joint = |ppo: &Ppo| -> Vec<f32> {
        [&ppo.actor_grads, &ppo.log_std_grads, &ppo.critic_grads]
            .into_iter()
            .flatten()
            .copied()
            .collect()
    };
    let norm_of = |g: &[f32]| g.iter().map(|g| (*g as f64).powi(2)).sum::<f64>().sqrt();
    let before = joint(&ppo);
    let norm = norm_of(&before);
    let max_norm = (norm / 4.0) as f32;
    clip_grad_norm(
        &mut [
            &mut ppo.actor_grads,
            &mut ppo.log_std_grads,
            &mut ppo.critic_grads,
        ],
        max_norm,
    );
    let after = joint(&ppo);
    let clipped = norm_of(&after);
    assert!(
        (clipped - max_norm as f64).abs() < 1e-4 * norm,
        "{clipped} vs {max_norm}"
    );
    for (b, a) in before.iter().zip(&after) {
        assert!((*a as f64 - *b as f64 * max_norm as f64 / norm).abs() < 1e-5 * norm);
    }
}

/// With several envs, `easy` must still be one site: every env gets the run's layout.
#[test]
fn every_env_of_a_learner_shares_the_run_layout() {
    let run = auv_run(|run| run.ppo.num_envs = 3);
    let mut ppo = Ppo::new(&run).unwrap();
    let d = ppo.obs_dim;
    let mut observations = vec![vec![0.0f32; d]; 3];
    // The same reset stream for each: same site → same start, beams and target.
    for (env, obs) in ppo.envs.iter_mut().zip(&mut observations) {
        env.reset(&mut rng::stream(7, Purpose::EnvReset), obs);
    }
    assert_eq!(observations[0], observations[1]);
    assert_eq!(observations[0], observations[2]);
}
