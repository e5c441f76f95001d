//! Every hand-written gradient against central finite differences.
//!
//! The networks compute in f32, so differences use a step of 1e-2 and the losses are
//! summed in f64; a wrong term shows up as an O(1) relative error, far above the
//! tolerance of 1e-3·(1 + |g|) + 1e-3.

use farm::algo::gradient_check::{assert_mostly_checked, check_gradient, check_smooth_gradient};
use farm::algo::ppo::{clipped_surrogate, value_loss};
use farm::nn::dist::{gaussian, squashed};
use farm::nn::{Activation, Mlp, MlpScratch};
use farm::rng::{Purpose, stream};
use rand::RngExt;

/// The loss `f` with `x[i]` moved by `delta`, `x` put back exactly afterwards: what the
/// checkers difference.
fn shifted(x: &mut [f32], i: usize, delta: f32, f: &mut dyn FnMut(&[f32]) -> f64) -> f64 {
    let saved = x[i];
    x[i] = saved + delta;
    let loss = f(x);
    x[i] = saved;
    loss
}

fn random_vec(n: usize, scale: f32, seed: u64) -> Vec<f32> {
    let mut rng = stream(seed, Purpose::PolicyInit);
    (0..n).map(|_| rng.random_range(-scale..scale)).collect()
}

fn check_mlp(activation: Activation) {
    let mut rng = stream(1, Purpose::PolicyInit);
    let mlp = Mlp::new(&[3, 6, 5, 2], activation, 1.4, 1.0, &mut rng);
    let batch = 4;
    let input = random_vec(batch * 3, 1.5, 2);
    let weights = random_vec(batch * 2, 1.0, 3); // L = Σ weights ⊙ output
    let loss = |mlp: &Mlp, input: &[f32]| -> f64 {
        let mut scratch = MlpScratch::new(mlp, batch);
        let out = mlp.forward(input, batch, &mut scratch);
        out.iter()
            .zip(&weights)
            .map(|(o, w)| (*o as f64) * (*w as f64))
            .sum()
    };
    let mut scratch = MlpScratch::new(&mlp, batch);
    mlp.forward(&input, batch, &mut scratch);
    let mut grads = vec![0.0; mlp.num_params()];
    let mut d_input = vec![0.0; batch * 3];
    mlp.backward(&mut scratch, &weights, Some(&mut grads), Some(&mut d_input));

    let mut probe = mlp.clone();
    let what = format!("{activation:?} params");
    check_smooth_gradient(&grads, &what, |i, delta| {
        probe.params[i] += delta;
        let l = loss(&probe, &input);
        probe.params[i] = mlp.params[i];
        l
    });
    let mut x = input.clone();
    let what = format!("{activation:?} inputs");
    check_smooth_gradient(&d_input, &what, |i, delta| {
        shifted(&mut x, i, delta, &mut |x| loss(&mlp, x))
    });
    // A second backward reuses the scratch and overwrites (not accumulates) the grads.
    mlp.forward(&input, batch, &mut scratch);
    let mut again = vec![0.0; mlp.num_params()];
    mlp.backward(&mut scratch, &weights, Some(&mut again), None);
    assert_eq!(grads, again);
}

#[test]
fn mlp_tanh_gradients() {
    check_mlp(Activation::Tanh);
}

#[test]
fn mlp_relu_gradients() {
    check_mlp(Activation::Relu);
}

#[test]
fn gaussian_log_prob_gradients() {
    let mean = random_vec(3, 1.0, 4);
    let log_std = random_vec(3, 0.5, 5);
    let action = random_vec(3, 2.0, 6);
    let (mut d_mean, mut d_log_std) = (vec![0.0; 3], vec![0.0; 3]);
    gaussian::add_log_prob_grad(&mean, &log_std, &action, 1.0, &mut d_mean, &mut d_log_std);
    let mut m = mean.clone();
    check_smooth_gradient(&d_mean, "d log π / d μ", |i, delta| {
        shifted(&mut m, i, delta, &mut |m| {
            gaussian::log_prob(m, &log_std, &action) as f64
        })
    });
    let mut l = log_std.clone();
    check_smooth_gradient(&d_log_std, "d log π / d log σ", |i, delta| {
        shifted(&mut l, i, delta, &mut |l| {
            gaussian::log_prob(&mean, l, &action) as f64
        })
    });
    check_smooth_gradient(&[1.0; 3], "d H / d log σ", |i, delta| {
        shifted(&mut l, i, delta, &mut |l| gaussian::entropy(l) as f64)
    });
}

#[test]
fn ppo_surrogate_gradient() {
    let batch = 16;
    let old = random_vec(batch, 1.0, 7);
    // New log-probs within and beyond the clip range of 0.2.
    let mut new: Vec<f32> = old
        .iter()
        .zip(random_vec(batch, 0.5, 8))
        .map(|(o, d)| o + d)
        .collect();
    let advantages = random_vec(batch, 2.0, 9);
    let mut grad = vec![0.0; batch];
    clipped_surrogate(&new, &old, &advantages, 0.2, &mut grad);
    let mut scratch = vec![0.0; batch];
    check_smooth_gradient(&grad, "surrogate", |i, delta| {
        shifted(&mut new, i, delta, &mut |x| {
            clipped_surrogate(x, &old, &advantages, 0.2, &mut scratch).loss as f64
        })
    });
    assert!(
        grad.contains(&0.0) && grad.iter().any(|&g| g != 0.0),
        "both regimes are exercised"
    );
}

#[test]
fn value_loss_gradients_clipped_and_not() {
    let batch = 12;
    let mut values = random_vec(batch, 2.0, 10);
    let returns = random_vec(batch, 2.0, 11);
    let old: Vec<f32> = values
        .iter()
        .zip(random_vec(batch, 0.6, 12))
        .map(|(v, d)| v + d)
        .collect();
    for clip in [None, Some(0.2)] {
        let mut grad = vec![0.0; batch];
        value_loss(&values, &returns, &old, clip, &mut grad);
        let mut scratch = vec![0.0; batch];
        let what = format!("value loss {clip:?}");
        // The clipped loss has kinks (|V − V_old| = ε, and where the max switches); a
        // difference straddling one is no test of the gradient and is skipped.
        let tally = check_gradient(&grad, 1, &what, |i, delta| {
            shifted(&mut values, i, delta, &mut |v| {
                value_loss(v, &returns, &old, clip, &mut scratch) as f64
            })
        });
        assert_mostly_checked(tally, [2, 3], &what);
    }
}

/// SAC's actor loss for one state as a function of the actor outputs [μ, r], with fixed
/// noise and a fixed smooth "critic" Q(a) = −Σ (a − c)²: α log π(ã) − Q(ã).
fn sac_actor_loss(out: &[f32], noise: &[f32], alpha: f32) -> f64 {
    let (scale, bias) = ([2.0f32, 0.5], [0.0f32, 0.5]);
    let mut action = [0.0f32; 2];
    let mut cache = [squashed::SampleCache::default(); 2];
    let log_prob = squashed::sample(out, noise, &scale, &bias, &mut action, &mut cache);
    let q: f32 = -action
        .iter()
        .zip([0.3f32, 0.6])
        .map(|(a, c)| (a - c).powi(2))
        .sum::<f32>();
    (alpha * log_prob - q) as f64
}

#[test]
fn sac_actor_loss_gradient_through_the_squashed_gaussian() {
    let (scale, bias) = ([2.0f32, 0.5], [0.0f32, 0.5]);
    let noise = [0.7f32, -1.1];
    let alpha = 0.3;
    let mut out = vec![0.4f32, -0.8, 0.2, -0.5];
    let mut action = [0.0f32; 2];
    let mut cache = [squashed::SampleCache::default(); 2];
    squashed::sample(&out, &noise, &scale, &bias, &mut action, &mut cache);
    // ∂L/∂a = −∂Q/∂a = 2(a − c); ∂L/∂log π = α.
    let d_action: Vec<f32> = action
        .iter()
        .zip([0.3f32, 0.6])
        .map(|(a, c)| 2.0 * (a - c))
        .collect();
    let mut d_out = [0.0f32; 4];
    squashed::backward(&cache, &scale, &d_action, alpha, &mut d_out);
    check_smooth_gradient(&d_out, "actor output", |i, delta| {
        shifted(&mut out, i, delta, &mut |o| {
            sac_actor_loss(o, &noise, alpha)
        })
    });
}

// The composed updates — PPO's minibatch loss, SAC's actor, critic and α steps — are
// checked on the learners' own code paths in the unit tests of crates/learn/src/algo/ppo/tests.rs and
// crates/learn/src/algo/sac/tests.rs, which can reach their private buffers.
