//! PPO's losses, written with their gradients: the clipped surrogate of paper Eq. 20
//! with CleanRL's two KL estimators and the clip fraction, the (optionally clipped) value
//! loss, and the critic's explained variance.

/// Loss and diagnostics of the clipped surrogate on one minibatch.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SurrogateStats {
    /// mean_i max(−Aᵢ rᵢ, −Aᵢ clip(rᵢ, 1 − ε, 1 + ε)), the negated Eq. (20).
    pub loss: f32,
    /// mean((r − 1) − log r), the low-variance KL estimator CleanRL reports.
    pub approx_kl: f32,
    /// mean(−log r), CleanRL's `old_approx_kl`.
    pub old_approx_kl: f32,
    /// Fraction of samples with |r − 1| > ε.
    pub clip_fraction: f32,
}

/// The clipped surrogate (to minimise) and its gradient with respect to each sample's new
/// log-probability, written into `d_new_log_prob`.
///
/// With r = exp(log π_new − log π_old): when the unclipped term is the larger of the two,
/// ∂/∂log π_new = −A·r/B; otherwise the clipped term is active and constant in r.
pub fn clipped_surrogate(
    new_log_prob: &[f32],
    old_log_prob: &[f32],
    advantages: &[f32],
    clip: f32,
    d_new_log_prob: &mut [f32],
) -> SurrogateStats {
    let batch = new_log_prob.len() as f32;
    let (mut loss, mut kl, mut naive_kl, mut clipped) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for i in 0..new_log_prob.len() {
        let log_ratio = new_log_prob[i] - old_log_prob[i];
        let ratio = crate::math::expf(log_ratio);
        let a = advantages[i];
        let pg_loss1 = -a * ratio;
        let pg_loss2 = -a * ratio.clamp(1.0 - clip, 1.0 + clip);
        loss += pg_loss1.max(pg_loss2) as f64;
        d_new_log_prob[i] = if pg_loss1 >= pg_loss2 {
            -a * ratio / batch
        } else {
            0.0
        };
        kl += ((ratio - 1.0) - log_ratio) as f64;
        naive_kl -= log_ratio as f64;
        clipped += ((ratio - 1.0).abs() > clip) as usize;
    }
    SurrogateStats {
        loss: (loss / batch as f64) as f32,
        approx_kl: (kl / batch as f64) as f32,
        old_approx_kl: (naive_kl / batch as f64) as f32,
        clip_fraction: clipped as f32 / batch,
    }
}

/// 1 − Var(R − V) / Var(R), CleanRL's explained variance of the critic's V against the
/// GAE returns R (1: perfect; 0: no better than a constant; NaN when R is constant).
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f64 {
    let n = values.len() as f64;
    let (mut sum_r, mut sum_e) = (0.0f64, 0.0f64);
    for (&v, &r) in values.iter().zip(returns) {
        sum_r += r as f64;
        sum_e += (r - v) as f64;
    }
    let (mean_r, mean_e) = (sum_r / n, sum_e / n);
    let (mut var_r, mut var_e) = (0.0f64, 0.0f64);
    for (&v, &r) in values.iter().zip(returns) {
        var_r += (r as f64 - mean_r).powi(2);
        var_e += ((r - v) as f64 - mean_e).powi(2);
    }
    if var_r == 0.0 {
        return f64::NAN;
    }
    1.0 - var_e / var_r
}

/// The value loss ½·mean((V − R)²), or with `clip` = Some(ε) SB3's clipped form
/// ½·mean(max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²)); writes ∂loss/∂V.
pub fn value_loss(
    values: &[f32],
    returns: &[f32],
    old_values: &[f32],
    clip: Option<f32>,
    d_values: &mut [f32],
) -> f32 {
    let batch = values.len() as f32;
    let mut loss = 0.0f64;
    for i in 0..values.len() {
        let unclipped = values[i] - returns[i];
        match clip {
            None => {
                loss += 0.5 * (unclipped * unclipped) as f64;
                d_values[i] = unclipped / batch;
            }
            Some(eps) => {
                let delta = values[i] - old_values[i];
                let clipped = old_values[i] + delta.clamp(-eps, eps) - returns[i];
                if unclipped * unclipped >= clipped * clipped {
                    loss += 0.5 * (unclipped * unclipped) as f64;
                    d_values[i] = unclipped / batch;
                } else {
                    loss += 0.5 * (clipped * clipped) as f64;
                    d_values[i] = if delta.abs() < eps {
                        clipped / batch
                    } else {
                        0.0
                    };
                }
            }
        }
    }
    (loss / batch as f64) as f32
}
