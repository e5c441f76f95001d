//! Policy distributions over continuous actions, with their gradients written out.
//!
//! * [`gaussian`]: a diagonal Gaussian with a state-independent log-std (PPO).
//! * [`squashed`]: a tanh-squashed Gaussian whose log-std comes from the network and is
//!   bounded (SAC), sampled by reparameterisation.

/// ½·log(2π).
const HALF_LOG_2PI: f32 = 0.918_938_5;

/// The diagonal Gaussian N(μ, diag(σ²)) with σ = exp(log_std) shared by all states.
pub mod gaussian {
    use super::HALF_LOG_2PI;

    /// log N(a; μ, σ) = Σᵢ −½((aᵢ − μᵢ)/σᵢ)² − log σᵢ − ½ log 2π.
    pub fn log_prob(mean: &[f32], log_std: &[f32], action: &[f32]) -> f32 {
        let mut total = 0.0;
        for i in 0..mean.len() {
            let z = (action[i] - mean[i]) * crate::math::expf(-log_std[i]);
            total += -0.5 * z * z - log_std[i] - HALF_LOG_2PI;
        }
        total
    }

    /// Adds `scale`·∂log_prob/∂μ to `d_mean` and `scale`·∂log_prob/∂log σ to `d_log_std`:
    /// ∂/∂μᵢ = (aᵢ − μᵢ)/σᵢ², ∂/∂log σᵢ = ((aᵢ − μᵢ)/σᵢ)² − 1.
    pub fn add_log_prob_grad(
        mean: &[f32],
        log_std: &[f32],
        action: &[f32],
        scale: f32,
        d_mean: &mut [f32],
        d_log_std: &mut [f32],
    ) {
        for i in 0..mean.len() {
            let inv_std = crate::math::expf(-log_std[i]);
            let z = (action[i] - mean[i]) * inv_std;
            d_mean[i] += scale * z * inv_std;
            d_log_std[i] += scale * (z * z - 1.0);
        }
    }

    /// Entropy Σᵢ ½ + ½ log 2π + log σᵢ; its gradient is 1 per log σᵢ.
    pub fn entropy(log_std: &[f32]) -> f32 {
        log_std.iter().map(|&l| 0.5 + HALF_LOG_2PI + l).sum()
    }

    /// μ + σ·ε for a standard-normal `noise` ε.
    pub fn sample(mean: &[f32], log_std: &[f32], noise: &[f32], action: &mut [f32]) {
        for i in 0..mean.len() {
            action[i] = mean[i] + crate::math::expf(log_std[i]) * noise[i];
        }
    }
}

/// The tanh-squashed Gaussian of SAC (CleanRL's `Actor`): the network outputs μ and a raw
/// log-std r per action component; log σ = MIN + ½(MAX − MIN)(tanh r + 1) keeps it in
/// [−5, 2]; u = μ + σ·ε, y = tanh u, action = scale·y + bias, and
///
/// ```text
/// log π(a|s) = Σᵢ [−½ εᵢ² − log σᵢ − ½ log 2π] − Σᵢ log(scaleᵢ (1 − yᵢ²) + 1e-6)
/// ```
///
/// (the second sum is the change of variables through tanh; 1e-6 keeps it finite).
pub mod squashed {
    use super::HALF_LOG_2PI;
    use crate::nn::mlp::tanh;

    /// Lower bound of log σ.
    pub const LOG_STD_MIN: f32 = -5.0;
    /// Upper bound of log σ.
    pub const LOG_STD_MAX: f32 = 2.0;
    const JACOBIAN_EPS: f32 = 1e-6;

    /// What a reparameterised sample keeps for its backward pass, per action component.
    #[derive(Debug, Clone, Copy, Default)]
    pub struct SampleCache {
        /// tanh of the raw log-std output.
        pub t: f32,
        /// σ.
        pub std: f32,
        /// ε.
        pub noise: f32,
        /// y = tanh(u).
        pub y: f32,
    }

    /// log σ from the raw network output.
    pub fn log_std(raw: f32) -> f32 {
        LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (tanh(raw) + 1.0)
    }

    /// Samples an action for one state: `out` holds [μ, r] (2A values), `noise` ε (A).
    /// Writes the action and returns log π(a|s), filling `cache` for [`backward`].
    pub fn sample(
        out: &[f32],
        noise: &[f32],
        scale: &[f32],
        bias: &[f32],
        action: &mut [f32],
        cache: &mut [SampleCache],
    ) -> f32 {
        let dim = action.len();
        let mut log_prob = 0.0;
        for i in 0..dim {
            let t = tanh(out[dim + i]);
            let log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (t + 1.0);
            let std = crate::math::expf(log_std);
            let u = out[i] + std * noise[i];
            let y = tanh(u);
            action[i] = scale[i] * y + bias[i];
            log_prob += -0.5 * noise[i] * noise[i]
                - log_std
                - HALF_LOG_2PI
                - crate::math::lnf(scale[i] * (1.0 - y * y) + JACOBIAN_EPS);
            cache[i] = SampleCache {
                t,
                std,
                noise: noise[i],
                y,
            };
        }
        log_prob
    }

    /// The deterministic (mean) action scale·tanh(μ) + bias.
    pub fn mean_action(out: &[f32], scale: &[f32], bias: &[f32], action: &mut [f32]) {
        for i in 0..action.len() {
            action[i] = scale[i] * tanh(out[i]) + bias[i];
        }
    }

    /// Given ∂L/∂action (`d_action`) and ∂L/∂log π (`d_log_prob`) of one sample, writes
    /// ∂L/∂[μ, r] into `d_out` (2A values). With u = μ + σε, y = tanh u:
    ///
    /// ```text
    /// ∂a/∂u = scale(1 − y²)       ∂(−log(scale(1 − y²) + 1e-6))/∂u = 2y·scale(1 − y²)/(scale(1 − y²) + 1e-6)
    /// ∂L/∂μ = g_u                 ∂L/∂log σ = g_u·σε − ∂L/∂log π       (the −log σ term)
    /// ∂L/∂r = ∂L/∂log σ · ½(MAX − MIN)(1 − tanh² r)
    /// ```
    pub fn backward(
        cache: &[SampleCache],
        scale: &[f32],
        d_action: &[f32],
        d_log_prob: f32,
        d_out: &mut [f32],
    ) {
        let dim = cache.len();
        for i in 0..dim {
            let c = cache[i];
            let slope = scale[i] * (1.0 - c.y * c.y);
            let g_u = d_action[i] * slope + d_log_prob * 2.0 * c.y * slope / (slope + JACOBIAN_EPS);
            let d_log_std = g_u * c.std * c.noise - d_log_prob;
            d_out[i] = g_u;
            d_out[dim + i] = d_log_std * 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (1.0 - c.t * c.t);
        }
    }
}
