//! SAC's unit tests: the actor, critic and temperature gradients against central
//! differences.

use super::*;
use crate::algo::Algorithm;
use crate::algo::gradient_check::{STEP, assert_mostly_checked, check_gradient};
use crate::env::EnvKind;

/// A SAC learner with small ReLU networks and a synthetic batch: random observations,
/// actions and targets, noise drawn.
fn learner_with_a_batch() -> Sac {
    let mut run = RunConfig::defaults(Algorithm::Sac, EnvKind::Auv);
    run.sac.hidden = vec![8, 8];
    run.sac.batch_size = 16;
    let mut sac = Sac::new(&run).unwrap();
    let mut rng = rng::stream(5, Purpose::Minibatch);
    let mut normal = || standard_normal(&mut rng) as f32;
    for x in sac.batch.obs.iter_mut().chain(&mut sac.batch.actions) {
        *x = normal();
    }
    for y in &mut sac.targets {
        *y = 3.0 * normal();
    }
    sac.state.log_alpha = crate::math::lnf(0.3f32);
    sac.draw_noise(16);
    sac
}

/// Picks one parameter vector of the learner.
type ParamsOf = fn(&mut Sac) -> &mut Vec<f32>;

/// `check_gradient` of `loss` against `analytic` for every `stride`-th entry of the
/// parameter vector `params` picks.
fn check(
    sac: &mut Sac,
    analytic: &[f32],
    params: ParamsOf,
    loss: fn(&mut Sac) -> f64,
    what: &str,
) -> (usize, usize) {
    check_gradient(analytic, 3, what, |i, shift| {
        let saved = params(sac)[i];
        params(sac)[i] = saved + shift;
        let value = loss(sac);
        params(sac)[i] = saved;
        value
    })
}

/// The actor step of sac.rs — through the squashed Gaussian, the smaller of the twin
/// Q networks and the action columns of their input — is the gradient of its loss.
#[test]
fn the_actor_gradient_is_the_gradient_of_the_actor_loss() {
    let mut sac = learner_with_a_batch();
    // A small α and steep critics (output layers ×50), so the Q path, not α log π,
    // dominates ∂L/∂actor: a wrong route through the twins or the action columns of
    // their input then fails the check.
    sac.state.log_alpha = crate::math::lnf(0.05f32);
    for q in [&mut sac.state.qf1, &mut sac.state.qf2] {
        let n = q.params.len();
        q.params[n - 9..].iter_mut().for_each(|w| *w *= 50.0);
    }
    // Shift Q2 so that each twin is the smaller on about half the rows: both routes
    // of the min get checked.
    sac.actor_gradients();
    let b = 16;
    let q2 = sac.state.qf2.forward(&sac.q_input, b, &mut sac.q2_scratch);
    let mut gaps: Vec<f32> = (0..b).map(|j| q2[j] - sac.q1_values[j]).collect();
    gaps.sort_by(f32::total_cmp);
    *sac.state.qf2.params.last_mut().expect("an output bias") -= 0.5 * (gaps[7] + gaps[8]);
    sac.actor_gradients();
    let q1_smaller = (0..b).filter(|&j| sac.d_q[j] != 0.0).count();
    assert!(
        (4..=12).contains(&q1_smaller),
        "Q1 smaller in {q1_smaller} of {b}"
    );

    let analytic = sac.actor_grads.clone();
    let tally = check(
        &mut sac,
        &analytic,
        |s| &mut s.state.actor.params,
        |s| s.actor_gradients().0,
        "actor",
    );
    assert_mostly_checked(tally, [3, 4], "actor");
}

/// The critic step of sac.rs is the gradient of the twin mean-squared errors.
#[test]
fn the_critic_gradients_are_the_gradients_of_the_critic_loss() {
    let mut sac = learner_with_a_batch();
    sac.critic_gradients();
    let (q1, q2) = (sac.q1_grads.clone(), sac.q2_grads.clone());
    let twins: [(&[f32], ParamsOf, &str); 2] = [
        (&q1, |s| &mut s.state.qf1.params, "Q1"),
        (&q2, |s| &mut s.state.qf2.params, "Q2"),
    ];
    for (analytic, params, what) in twins {
        let loss = |s: &mut Sac| {
            let losses = s.critic_gradients();
            losses.qf1 + losses.qf2
        };
        let tally = check(&mut sac, analytic, params, loss, what);
        assert_mostly_checked(tally, [3, 4], what);
    }
}

/// The α step of sac.rs is the gradient of its loss in log α.
#[test]
fn the_alpha_gradient_is_the_gradient_of_the_alpha_loss() {
    for (log_alpha, mean_log_prob, target) in [(0.1, -0.4, -2.0), (-1.5, 1.3, -2.0)] {
        let (_, analytic) = alpha_loss(log_alpha, mean_log_prob, target);
        let loss = |la: f32| alpha_loss(la, mean_log_prob, target).0 as f64;
        let numeric = (loss(log_alpha + STEP) - loss(log_alpha - STEP)) / (2.0 * STEP as f64);
        assert!(
            (analytic as f64 - numeric).abs() < 1e-4,
            "{analytic} vs {numeric}"
        );
    }
}
