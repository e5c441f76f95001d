//! Running statistics for observation normalisation and reward scaling.
//!
//! Both follow Gymnasium's `NormalizeObservation` / `NormalizeReward` (and SB3's
//! `VecNormalize`): a running mean and variance merged batch by batch (Chan et al.), an
//! initial count of 1e-4, normalised observations clipped to ±10, and rewards divided by
//! the standard deviation of the discounted return. The statistics are part of a saved
//! policy: a policy trained on normalised inputs is meaningless without them.

use serde::{Deserialize, Serialize};

/// Running mean and variance per component, in f64.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    /// Mean per component.
    pub mean: Vec<f64>,
    /// Population variance per component.
    pub var: Vec<f64>,
    /// Number of samples merged (starts at 1e-4).
    pub count: f64,
}

/// Observations are clipped to ±this after normalisation.
pub const OBSERVATION_CLIP: f32 = 10.0;
const EPSILON: f64 = 1e-8;

impl RunningMeanStd {
    /// Statistics for vectors of `dim` components: mean 0, variance 1.
    pub fn new(dim: usize) -> Self {
        RunningMeanStd {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    /// Merges one sample.
    pub fn update(&mut self, x: &[f32]) {
        self.update_batch(x, 1);
    }

    /// Merges `rows` samples stored row-major in `batch`.
    pub fn update_batch(&mut self, batch: &[f32], rows: usize) {
        let dim = self.mean.len();
        assert_eq!(batch.len(), rows * dim);
        if rows == 0 {
            return;
        }
        let n = rows as f64;
        let total = self.count + n;
        for i in 0..dim {
            let column = batch.iter().skip(i).step_by(dim).map(|&v| v as f64);
            let batch_mean = column.clone().sum::<f64>() / n;
            let batch_var = column.map(|v| (v - batch_mean).powi(2)).sum::<f64>() / n;
            let delta = batch_mean - self.mean[i];
            let m2 =
                self.var[i] * self.count + batch_var * n + delta * delta * self.count * n / total;
            self.mean[i] += delta * n / total;
            self.var[i] = m2 / total;
        }
        self.count = total;
    }

    /// (x − mean)/√(var + 1e-8), clipped to ±10, into `out` (rows of `dim` values).
    pub fn normalize(&self, x: &[f32], out: &mut [f32]) {
        out[..x.len()].copy_from_slice(x);
        self.normalize_in_place(&mut out[..x.len()]);
    }

    /// [`RunningMeanStd::normalize`] in place.
    pub fn normalize_in_place(&self, x: &mut [f32]) {
        let dim = self.mean.len();
        for row in x.chunks_exact_mut(dim) {
            for i in 0..dim {
                let z = (row[i] as f64 - self.mean[i]) / (self.var[i] + EPSILON).sqrt();
                row[i] = (z as f32).clamp(-OBSERVATION_CLIP, OBSERVATION_CLIP);
            }
        }
    }
}

/// Scales rewards by the running standard deviation of the discounted return, per env.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RewardScaler {
    /// Statistics of the discounted return.
    pub return_stats: RunningMeanStd,
    returns: Vec<f64>,
    gamma: f64,
}

/// Scaled rewards are clipped to ±this (SB3's `clip_reward`).
pub const REWARD_CLIP: f64 = 10.0;

impl RewardScaler {
    /// A scaler for `envs` parallel envs with discount `gamma`.
    pub fn new(envs: usize, gamma: f64) -> Self {
        RewardScaler {
            return_stats: RunningMeanStd::new(1),
            returns: vec![0.0; envs],
            gamma,
        }
    }

    /// Updates the return of env `env` with `reward` and returns the scaled reward;
    /// `done` ends that env's return after this step.
    pub fn scale(&mut self, env: usize, reward: f64, done: bool) -> f64 {
        self.returns[env] = self.returns[env] * self.gamma + reward;
        self.return_stats.update(&[self.returns[env] as f32]);
        if done {
            self.returns[env] = 0.0;
        }
        (reward / (self.return_stats.var[0] + EPSILON).sqrt()).clamp(-REWARD_CLIP, REWARD_CLIP)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_updates_match_the_plain_statistics() {
        let data: Vec<f32> = (0..60).map(|i| ((i * 37) % 11) as f32 - 3.0).collect();
        let mut stats = RunningMeanStd::new(3);
        for chunk in data.chunks(9) {
            stats.update_batch(chunk, chunk.len() / 3);
        }
        for i in 0..3 {
            let column: Vec<f64> = data.iter().skip(i).step_by(3).map(|&v| v as f64).collect();
            let n = column.len() as f64;
            let mean = column.iter().sum::<f64>() / n;
            let var = column.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
            // The 1e-4 prior sample at mean 0, variance 1 shifts things by ~1e-5.
            assert!(
                (stats.mean[i] - mean).abs() < 1e-4,
                "{} vs {mean}",
                stats.mean[i]
            );
            assert!(
                (stats.var[i] - var).abs() < 1e-3,
                "{} vs {var}",
                stats.var[i]
            );
        }
    }

    #[test]
    fn normalised_values_are_clipped() {
        let mut stats = RunningMeanStd::new(1);
        stats.update_batch(&[1.0, 1.0, 1.0, 1.0], 4);
        let mut out = [0.0];
        stats.normalize(&[1e6], &mut out);
        assert_eq!(out[0], OBSERVATION_CLIP);
    }
}
