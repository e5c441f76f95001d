//! A multilayer perceptron with cached activations and a hand-written backward pass.
//!
//! Layer l maps a batch X (B×n_l, row-major) to Y = act(X·W_l + b_l), W_l stored n_l×n_{l+1}
//! row-major; the last layer is linear. Backward, with Δ = ∂L/∂(pre-activation):
//!
//! ```text
//! ∂L/∂W_l = Xᵀ·Δ        ∂L/∂b_l = Σ_rows Δ        ∂L/∂X = Δ·W_lᵀ
//! Δ_{l−1} = ∂L/∂X ⊙ act′   with tanh′ = 1 − y², relu′ = [y > 0]  (y = the cached output)
//! ```

use super::linalg::{matmul, matmul_a_bt, matmul_at_b};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The hidden-layer non-linearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// tanh (CleanRL's PPO).
    Tanh,
    /// max(0, x) (CleanRL's SAC).
    Relu,
}

/// An MLP: layer sizes, activation and one flat parameter vector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mlp {
    sizes: Vec<usize>,
    activation: Activation,
    /// Per layer, W (n_in×n_out, row-major) then b (n_out).
    pub params: Vec<f32>,
}

/// Buffers of one forward/backward pass; reusable across calls and batch sizes.
#[derive(Debug, Clone, Default)]
pub struct MlpScratch {
    /// Output of every layer, the input included at index 0.
    activations: Vec<Vec<f32>>,
    delta: Vec<f32>,
    delta_next: Vec<f32>,
    batch: usize,
    output_width: usize,
}

impl MlpScratch {
    /// Buffers for `mlp` with room for `batch` rows (they grow if a bigger batch comes).
    pub fn new(mlp: &Mlp, batch: usize) -> Self {
        let mut scratch = MlpScratch::default();
        scratch.reserve(mlp, batch);
        scratch
    }

    fn reserve(&mut self, mlp: &Mlp, batch: usize) {
        let widest = *mlp.sizes.iter().max().expect("an MLP has layers");
        if self.activations.len() != mlp.sizes.len() {
            self.activations = mlp.sizes.iter().map(|_| Vec::new()).collect();
        }
        for (buffer, &size) in self.activations.iter_mut().zip(&mlp.sizes) {
            if buffer.len() < batch * size {
                buffer.resize(batch * size, 0.0);
            }
        }
        for buffer in [&mut self.delta, &mut self.delta_next] {
            if buffer.len() < batch * widest {
                buffer.resize(batch * widest, 0.0);
            }
        }
    }

    /// The output of the last forward pass (B×n_out).
    pub fn output(&self) -> &[f32] {
        &self.activations[self.activations.len() - 1][..self.batch * self.output_width]
    }

    /// Rows in the last forward pass.
    pub fn batch(&self) -> usize {
        self.batch
    }
}

impl Mlp {
    /// An MLP with orthogonal weights (gain `hidden_gain` on hidden layers, `output_gain`
    /// on the last) and zero biases, as CleanRL's `layer_init`.
    pub fn new(
        sizes: &[usize],
        activation: Activation,
        hidden_gain: f64,
        output_gain: f64,
        rng: &mut ChaCha8Rng,
    ) -> Self {
        let mut mlp = Mlp::zeros(sizes, activation);
        let layers = sizes.len() - 1;
        for l in 0..layers {
            let (w, _, n_in, n_out) = mlp.layer(l);
            let gain = if l + 1 == layers {
                output_gain
            } else {
                hidden_gain
            };
            let q = orthogonal(n_in, n_out, rng);
            for (p, q) in mlp.params[w..w + n_in * n_out].iter_mut().zip(q) {
                *p = (gain * q) as f32;
            }
        }
        mlp
    }

    /// An MLP initialised as PyTorch's `nn.Linear` default (what CleanRL's SAC uses):
    /// weights and biases uniform in ±1/√n_in.
    pub fn new_uniform(sizes: &[usize], activation: Activation, rng: &mut ChaCha8Rng) -> Self {
        let mut mlp = Mlp::zeros(sizes, activation);
        for l in 0..sizes.len() - 1 {
            let (w, b, n_in, n_out) = mlp.layer(l);
            let bound = 1.0 / (n_in as f32).sqrt();
            for p in &mut mlp.params[w..b + n_out] {
                *p = rng.random_range(-bound..bound);
            }
        }
        mlp
    }

    /// An MLP with all parameters zero.
    pub fn zeros(sizes: &[usize], activation: Activation) -> Self {
        assert!(
            sizes.len() >= 2 && sizes.iter().all(|&s| s > 0),
            "an MLP needs ≥ 2 positive sizes"
        );
        let count = sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
        Mlp {
            sizes: sizes.to_vec(),
            activation,
            params: vec![0.0; count],
        }
    }

    /// Layer sizes, input first.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Width of the input.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Width of the output.
    pub fn output_dim(&self) -> usize {
        *self.sizes.last().unwrap()
    }

    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }

    /// The parameter count its layer sizes call for (W and b of every layer), saturating:
    /// what a deserialised MLP's `params` must hold.
    pub fn expected_params(&self) -> usize {
        self.sizes.windows(2).fold(0usize, |total, pair| {
            total.saturating_add(pair[0].saturating_mul(pair[1]).saturating_add(pair[1]))
        })
    }

    /// Multiply-adds of one forward pass per row (for FLOP counts).
    pub fn macs_per_row(&self) -> usize {
        self.sizes.windows(2).map(|w| w[0] * w[1]).sum()
    }

    /// (offset of W, offset of b, n_in, n_out) of layer `l`.
    fn layer(&self, l: usize) -> (usize, usize, usize, usize) {
        let offset: usize = self
            .sizes
            .windows(2)
            .take(l)
            .map(|w| w[0] * w[1] + w[1])
            .sum();
        let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
        (offset, offset + n_in * n_out, n_in, n_out)
    }

    /// Forward pass of `batch` rows of `input` (B×n_in); returns the output (B×n_out) and
    /// keeps every activation in `scratch` for [`Mlp::backward`].
    pub fn forward<'s>(
        &self,
        input: &[f32],
        batch: usize,
        scratch: &'s mut MlpScratch,
    ) -> &'s [f32] {
        #[cfg(target_arch = "x86_64")]
        if super::has_avx2() {
            // SAFETY: the CPU has AVX2.
            return unsafe { self.forward_avx2(input, batch, scratch) };
        }
        self.forward_impl(input, batch, scratch)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn forward_avx2<'s>(
        &self,
        input: &[f32],
        batch: usize,
        scratch: &'s mut MlpScratch,
    ) -> &'s [f32] {
        self.forward_impl(input, batch, scratch)
    }

    #[inline(always)]
    fn forward_impl<'s>(
        &self,
        input: &[f32],
        batch: usize,
        scratch: &'s mut MlpScratch,
    ) -> &'s [f32] {
        assert_eq!(
            input.len(),
            batch * self.input_dim(),
            "input must be batch × {}",
            self.input_dim()
        );
        scratch.reserve(self, batch);
        scratch.batch = batch;
        scratch.output_width = self.output_dim();
        scratch.activations[0][..input.len()].copy_from_slice(input);
        let layers = self.sizes.len() - 1;
        for l in 0..layers {
            let (w, b, n_in, n_out) = self.layer(l);
            let (before, after) = scratch.activations.split_at_mut(l + 1);
            let x = &before[l][..batch * n_in];
            let y = &mut after[0][..batch * n_out];
            let (weights, bias) = (&self.params[w..b], &self.params[b..b + n_out]);
            for row in y.chunks_exact_mut(n_out) {
                row.copy_from_slice(bias);
            }
            matmul(batch, n_in, n_out, x, weights, y, true);
            if l + 1 < layers {
                match self.activation {
                    Activation::Tanh => y.iter_mut().for_each(|v| *v = tanh(*v)),
                    Activation::Relu => y.iter_mut().for_each(|v| *v = v.max(0.0)),
                }
            }
        }
        &scratch.activations[layers][..batch * self.output_dim()]
    }

    /// Backward pass for the batch of the last [`Mlp::forward`] with `scratch`, given
    /// `d_output` = ∂L/∂output (B×n_out). Writes ∂L/∂params into `grads` (overwriting)
    /// and ∂L/∂input into `d_input`, each only if asked for.
    pub fn backward(
        &self,
        scratch: &mut MlpScratch,
        d_output: &[f32],
        grads: Option<&mut [f32]>,
        d_input: Option<&mut [f32]>,
    ) {
        #[cfg(target_arch = "x86_64")]
        if super::has_avx2() {
            // SAFETY: the CPU has AVX2.
            return unsafe { self.backward_avx2(scratch, d_output, grads, d_input) };
        }
        self.backward_impl(scratch, d_output, grads, d_input)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn backward_avx2(
        &self,
        scratch: &mut MlpScratch,
        d_output: &[f32],
        grads: Option<&mut [f32]>,
        d_input: Option<&mut [f32]>,
    ) {
        self.backward_impl(scratch, d_output, grads, d_input)
    }

    #[inline(always)]
    fn backward_impl(
        &self,
        scratch: &mut MlpScratch,
        d_output: &[f32],
        mut grads: Option<&mut [f32]>,
        d_input: Option<&mut [f32]>,
    ) {
        let batch = scratch.batch;
        assert_eq!(d_output.len(), batch * self.output_dim());
        if let Some(g) = grads.as_deref() {
            assert_eq!(g.len(), self.params.len());
        }
        let layers = self.sizes.len() - 1;
        scratch.delta[..d_output.len()].copy_from_slice(d_output);
        let mut d_input = d_input;
        for l in (0..layers).rev() {
            let (w, b, n_in, n_out) = self.layer(l);
            let x = &scratch.activations[l][..batch * n_in];
            let delta = &scratch.delta[..batch * n_out];
            if let Some(g) = grads.as_deref_mut() {
                matmul_at_b(n_in, batch, n_out, x, delta, &mut g[w..b], false);
                let db = &mut g[b..b + n_out];
                db.fill(0.0);
                for row in delta.chunks_exact(n_out) {
                    db.iter_mut().zip(row).for_each(|(d, &r)| *d += r);
                }
            }
            if l == 0 {
                if let Some(dx) = d_input.take() {
                    assert_eq!(dx.len(), batch * n_in);
                    matmul_a_bt(batch, n_out, n_in, delta, &self.params[w..b], dx, false);
                }
                break;
            }
            let dx = &mut scratch.delta_next[..batch * n_in];
            matmul_a_bt(batch, n_out, n_in, delta, &self.params[w..b], dx, false);
            match self.activation {
                Activation::Tanh => dx.iter_mut().zip(x).for_each(|(d, &y)| *d *= 1.0 - y * y),
                // A select, not a branch, so the loop vectorises.
                Activation::Relu => dx
                    .iter_mut()
                    .zip(x)
                    .for_each(|(d, &y)| *d = if y > 0.0 { *d } else { 0.0 }),
            }
            std::mem::swap(&mut scratch.delta, &mut scratch.delta_next);
        }
    }
}

/// tanh in f32 from 1 − 2/(e^{2x} + 1) with a polynomial exp, max error ≈ 2e-7.
///
/// libm's `tanhf` is a call per element and doubled a PPO update (docs/DESIGN.md §4); this one
/// is branch-free and vectorises.
#[inline]
pub fn tanh(x: f32) -> f32 {
    // tanh(±9) = ±(1 − 3e-8): beyond it the result is ±1 in f32. (`max`/`min`, not
    // `clamp`, which keeps a NaN check that stops vectorisation.)
    #[allow(clippy::manual_clamp)]
    let x = x.max(-9.0).min(9.0);
    1.0 - 2.0 / (exp(2.0 * x) + 1.0)
}

/// e^x for |x| ≤ 18 to ≈ 1e-7 relative: 2^(x·log₂e) split into 2ⁿ·2^f, f ∈ [−½, ½],
/// with 2^f = e^{f ln 2} by its degree-7 Taylor polynomial (truncation < 5e-9).
///
/// n is never converted with `as i32` (a saturating, scalar conversion): adding
/// 1.5·2²³ rounds t to an integer and leaves n in the low mantissa bits, so 2ⁿ is built
/// with integer operations on the bit pattern, and the whole function vectorises.
#[inline]
fn exp(x: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0; // 1.5·2²³
    let t = x * std::f32::consts::LOG2_E;
    let shifted = t + ROUND;
    let n = shifted - ROUND;
    let f = (t - n) * std::f32::consts::LN_2;
    let p = 1.0
        + f * (1.0
            + f * (1.0 / 2.0
                + f * (1.0 / 6.0
                    + f * (1.0 / 24.0
                        + f * (1.0 / 120.0 + f * (1.0 / 720.0 + f * (1.0 / 5040.0)))))));
    // shifted's bits are 0x4B40_0000 + n; 2ⁿ's are (n + 127) << 23.
    let n_bits = shifted.to_bits().wrapping_sub(0x4B40_0000);
    p * f32::from_bits(n_bits.wrapping_add(127) << 23)
}

/// A random n_in×n_out matrix with orthonormal columns (or rows, if n_in < n_out): the
/// Q of a QR decomposition of a Gaussian matrix, signs fixed by diag(R) as in PyTorch's
/// `orthogonal_`.
fn orthogonal(n_in: usize, n_out: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let (rows, cols) = (n_in.max(n_out), n_in.min(n_out));
    let gaussian = nalgebra::DMatrix::from_fn(rows, cols, |_, _| standard_normal(rng));
    let qr = gaussian.qr();
    let (mut q, r) = (qr.q(), qr.r());
    for j in 0..cols {
        if r[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    // q is rows×cols; lay it out as n_in×n_out row-major.
    let mut out = vec![0.0; n_in * n_out];
    for i in 0..n_in {
        for j in 0..n_out {
            out[i * n_out + j] = if n_in >= n_out { q[(i, j)] } else { q[(j, i)] };
        }
    }
    out
}

/// One N(0, 1) draw by Box–Muller from two uniforms of `rng`.
pub fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * crate::math::ln(u1)).sqrt() * crate::math::cos(2.0 * std::f64::consts::PI * u2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_tanh_is_within_three_tenths_of_a_micro() {
        let mut worst = 0.0f64;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            worst = worst.max((tanh(x) as f64 - libm::tanh(x as f64)).abs());
        }
        assert!(worst < 3e-7, "max error {worst}");
        // Saturated, within one f32 ulp of ±1, and never beyond.
        assert!((1.0 - tanh(50.0)) <= f32::EPSILON && tanh(50.0) <= 1.0);
        assert!((1.0 + tanh(-50.0)) <= f32::EPSILON && tanh(-50.0) >= -1.0);
    }

    #[test]
    fn orthogonal_init_has_orthonormal_columns() {
        let mut rng = crate::rng::stream(0, crate::rng::Purpose::PolicyInit);
        let q = orthogonal(7, 4, &mut rng);
        for a in 0..4 {
            for b in 0..4 {
                let dot: f64 = (0..7).map(|i| q[i * 4 + a] * q[i * 4 + b]).sum();
                assert!((dot - if a == b { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }
}
