//! Adam, global-norm gradient clipping and Polyak averaging over flat parameter slices.

use serde::{Deserialize, Serialize};

/// Adam (Kingma & Ba 2015) in PyTorch's formulation:
/// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
/// `θ ← θ − (lr / (1−β₁ᵗ)) · m / (√v / √(1−β₂ᵗ) + ε)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Step size.
    pub lr: f32,
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// ε (PyTorch 1e-8; CleanRL's and SB3's PPO use 1e-5).
    pub eps: f32,
    m: Vec<f32>,
    v: Vec<f32>,
    t: u64,
}

impl Adam {
    /// Adam for `len` parameters with the usual β = (0.9, 0.999).
    pub fn new(len: usize, lr: f32, eps: f32) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps,
            m: vec![0.0; len],
            v: vec![0.0; len],
            t: 0,
        }
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// One update of `params` along `grads` (the gradient of the loss to *minimise*).
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        #[cfg(target_arch = "x86_64")]
        if super::has_avx2() {
            // SAFETY: the CPU has AVX2.
            return unsafe { self.step_avx2(params, grads) };
        }
        self.step_impl(params, grads)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn step_avx2(&mut self, params: &mut [f32], grads: &[f32]) {
        self.step_impl(params, grads)
    }

    #[inline(always)]
    fn step_impl(&mut self, params: &mut [f32], grads: &[f32]) {
        assert_eq!(params.len(), self.m.len());
        assert_eq!(grads.len(), self.m.len());
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let bias1 = 1.0 - (b1 as f64).powi(self.t as i32);
        let bias2 = 1.0 - (b2 as f64).powi(self.t as i32);
        let step_size = (self.lr as f64 / bias1) as f32;
        let inv_sqrt_bias2 = (1.0 / bias2.sqrt()) as f32;
        let eps = self.eps;
        for (((p, &g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step_size * *m / (v.sqrt() * inv_sqrt_bias2 + eps);
        }
    }
}

/// Scales all `grads` together so their joint L2 norm is at most `max_norm` (PyTorch's
/// `clip_grad_norm_`); returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut [&mut [f32]], max_norm: f32) -> f32 {
    let norm = grads.iter().map(|g| sum_of_squares(g)).sum::<f64>().sqrt() as f32;
    let scale = max_norm / (norm + 1e-6);
    if scale < 1.0 {
        for g in grads.iter_mut() {
            g.iter_mut().for_each(|x| *x *= scale);
        }
    }
    norm
}

/// Σ x², in 16 f32 lanes (so it vectorises; a single f64 accumulator is a serial chain
/// that cost a tenth of a PPO update), the lanes then summed in f64. The order is fixed,
/// so the result is deterministic.
fn sum_of_squares(x: &[f32]) -> f64 {
    const LANES: usize = 16;
    let mut lanes = [0.0f32; LANES];
    let chunks = x.chunks_exact(LANES);
    let rest: f64 = chunks
        .remainder()
        .iter()
        .map(|&v| (v as f64) * (v as f64))
        .sum();
    for chunk in chunks {
        for i in 0..LANES {
            lanes[i] += chunk[i] * chunk[i];
        }
    }
    lanes.iter().map(|&v| v as f64).sum::<f64>() + rest
}

/// `target ← (1 − τ)·target + τ·source`.
pub fn polyak(target: &mut [f32], source: &[f32], tau: f32) {
    assert_eq!(target.len(), source.len());
    for (t, &s) in target.iter_mut().zip(source) {
        *t += tau * (s - *t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_adam_step_moves_each_parameter_by_about_lr() {
        // After one step m̂ = g and v̂ = g², so the update is lr·g/(|g| + ε).
        let mut adam = Adam::new(3, 0.1, 1e-8);
        let mut params = [1.0, 1.0, 1.0];
        adam.step(&mut params, &[2.0, -0.5, 0.0]);
        assert!((params[0] - 0.9).abs() < 1e-6);
        assert!((params[1] - 1.1).abs() < 1e-6);
        assert_eq!(params[2], 1.0);
    }

    #[test]
    fn adam_minimises_a_quadratic() {
        let mut adam = Adam::new(2, 0.05, 1e-8);
        let mut x = [3.0f32, -2.0];
        for _ in 0..2000 {
            let grads = [2.0 * (x[0] - 1.0), 2.0 * (x[1] + 0.5)];
            adam.step(&mut x, &grads);
        }
        assert!(
            (x[0] - 1.0).abs() < 1e-3 && (x[1] + 0.5).abs() < 1e-3,
            "{x:?}"
        );
    }

    #[test]
    fn clipping_scales_the_joint_norm() {
        let mut a = [3.0f32];
        let mut b = [4.0f32];
        let norm = clip_grad_norm(&mut [&mut a, &mut b], 1.0);
        assert!((norm - 5.0).abs() < 1e-6);
        assert!((a[0] - 0.6).abs() < 1e-5 && (b[0] - 0.8).abs() < 1e-5);
        let norm = clip_grad_norm(&mut [&mut a, &mut b], 10.0);
        assert!(
            (norm - 1.0).abs() < 1e-5 && (a[0] - 0.6).abs() < 1e-5,
            "small norms are left alone"
        );
    }

    #[test]
    fn polyak_interpolates() {
        let mut target = [0.0f32, 10.0];
        polyak(&mut target, &[1.0, 0.0], 0.25);
        assert_eq!(target, [0.25, 7.5]);
    }
}
