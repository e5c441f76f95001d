//! Every hand-written gradient against central finite differences.
//!
//! The networks compute in f32, so differences use a step of 1e-2 and the losses are
//! summed in f64; a wrong term shows up as an O(1) relative error, far above the
//! tolerance of 1e-3·(1 + |g|) + 1e-3.

use farm::algo::ppo::{clipped_surrogate, value_loss};
use farm::nn::dist::{gaussian, squashed};
use farm::nn::{Activation, Mlp, MlpScratch};
use farm::rng::{Purpose, stream};
use rand::RngExt;

const STEP: f32 = 1e-2;

fn assert_close(analytic: f64, numeric: f64, what: &str) {
    let tolerance = 1e-3 * (1.0 + analytic.abs()) + 1e-3;
    assert!(
        (analytic - numeric).abs() <= tolerance,
        "{what}: analytic {analytic}, numeric {numeric}"
    );
}

/// Central difference of `f` with respect to `x[i]`.
fn numeric(x: &mut [f32], i: usize, f: &mut dyn FnMut(&[f32]) -> f64) -> f64 {
    let saved = x[i];
    x[i] = saved + STEP;
    let plus = f(x);
    x[i] = saved - STEP;
    let minus = f(x);
    x[i] = saved;
    (plus - minus) / (2.0 * STEP as f64)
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

    for i in 0..mlp.num_params() {
        let mut params = mlp.params.clone();
        let n = numeric(&mut params, i, &mut |p| {
            let mut probe = mlp.clone();
            probe.params.copy_from_slice(p);
            loss(&probe, &input)
        });
        assert_close(grads[i] as f64, n, &format!("{activation:?} param {i}"));
    }
    let mut x = input.clone();
    for i in 0..x.len() {
        let n = numeric(&mut x, i, &mut |x| loss(&mlp, x));
        assert_close(d_input[i] as f64, n, &format!("{activation:?} input {i}"));
    }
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
    for i in 0..3 {
        let n = numeric(&mut m, i, &mut |m| {
            gaussian::log_prob(m, &log_std, &action) as f64
        });
        assert_close(d_mean[i] as f64, n, "d log π / d μ");
    }
    let mut l = log_std.clone();
    for i in 0..3 {
        let n = numeric(&mut l, i, &mut |l| {
            gaussian::log_prob(&mean, l, &action) as f64
        });
        assert_close(d_log_std[i] as f64, n, "d log π / d log σ");
        let n = numeric(&mut l, i, &mut |l| gaussian::entropy(l) as f64);
        assert_close(1.0, n, "d H / d log σ");
    }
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
    for i in 0..batch {
        let n = numeric(&mut new, i, &mut |x| {
            clipped_surrogate(x, &old, &advantages, 0.2, &mut scratch).loss as f64
        });
        assert_close(grad[i] as f64, n, &format!("surrogate sample {i}"));
    }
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
        let mut checked = 0;
        for i in 0..batch {
            // The clipped loss has kinks (|V − V_old| = ε, and where the max switches);
            // a difference straddling one is no test of the gradient: skip it, but only it.
            let mut f = |v: &[f32]| value_loss(v, &returns, &old, clip, &mut scratch) as f64;
            let centre = f(&values);
            let saved = values[i];
            values[i] = saved + STEP;
            let right = (f(&values) - centre) / STEP as f64;
            values[i] = saved - STEP;
            let left = (centre - f(&values)) / STEP as f64;
            values[i] = saved;
            if (right - left).abs() > 0.02 * (right.abs() + left.abs()) + 1e-4 {
                continue;
            }
            assert_close(
                grad[i] as f64,
                0.5 * (left + right),
                &format!("value loss {clip:?} sample {i}"),
            );
            checked += 1;
        }
        assert!(
            checked >= batch * 2 / 3,
            "only {checked} of {batch} samples were away from a kink"
        );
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
    for i in 0..4 {
        let n = numeric(&mut out, i, &mut |o| sac_actor_loss(o, &noise, alpha));
        assert_close(d_out[i] as f64, n, &format!("actor output {i}"));
    }
}

// The composed updates — PPO's minibatch loss, SAC's actor, critic and α steps — are
// checked on the learners' own code paths in the unit tests of crates/learn/src/algo/ppo/tests.rs and
// crates/learn/src/algo/sac/tests.rs, which can reach their private buffers.
