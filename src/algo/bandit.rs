//! The UCB bandit over clip bounds (paper §4.2–4.3, Eq. 21–24).
//!
//! Each arm i is a clip bound εᵢ. The bandit picks
//!
//! ```text
//! ε* = argmaxᵢ  U(εᵢ) + λ·√(N / (Nᵢ + eps))                       (Eq. 22–24)
//! ```
//!
//! trying every untried arm first (in order), where N is the total number of pulls and Nᵢ
//! arm i's. U(εᵢ) estimates the arm's reward, which is the mean evaluation return of the
//! policy right after an update made with εᵢ. Eq. (21) writes U as a discounted *sum*,
//! which grows with the number of pulls and would favour arms merely for being pulled;
//! we offer its normalised forms instead:
//!
//! * `sample_mean`: the plain average of the arm's rewards;
//! * `recency_weighted` (default, discount γ = 0.9): Σₖ γ^{n−k} rₖ / Σₖ γ^{n−k}, which
//!   follows an arm whose value drifts as the policy improves (γ = 1 is the sample mean).
//!
//! Returns have no fixed scale (Pendulum's are near −1000…−150, the AUV's reach thousands),
//! so with `normalize` (default) the values enter the UCB rescaled to [0, 1] by the range
//! of all rewards seen so far, and λ (default 0.2) is scale-free.

use crate::config::{ConfigError, check_range};
use serde::{Deserialize, Serialize};

/// How an arm's value is estimated from its rewards.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Estimator {
    /// The average of the arm's rewards.
    SampleMean,
    /// A discounted average that weighs recent rewards more.
    RecencyWeighted {
        /// γ ∈ (0, 1]: the weight of a reward falls by γ with every later pull of the arm.
        discount: f64,
    },
}

/// Bandit settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BanditConfig {
    /// λ of Eq. (23).
    pub lambda: f64,
    /// eps of Eq. (23), keeping the bonus finite.
    pub eps: f64,
    /// Value estimator.
    pub estimator: Estimator,
    /// Rescale values to [0, 1] by the observed reward range before adding the bonus.
    pub normalize: bool,
}

impl Default for BanditConfig {
    fn default() -> Self {
        BanditConfig {
            lambda: 0.2,
            eps: 1e-6,
            estimator: Estimator::RecencyWeighted { discount: 0.9 },
            normalize: true,
        }
    }
}

impl BanditConfig {
    /// Rejects out-of-range values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_range("lambda", self.lambda, 0.0, 1e9)?;
        check_range("eps", self.eps, 1e-12, 1.0)?;
        if let Estimator::RecencyWeighted { discount } = self.estimator {
            check_range("estimator.recency_weighted.discount", discount, 1e-6, 1.0)?;
        }
        Ok(())
    }
}

/// A UCB bandit over `arms` (any values; APPO's are clip bounds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UcbBandit {
    config: BanditConfig,
    arms: Vec<f64>,
    counts: Vec<u64>,
    /// Discounted reward sums and weight sums per arm: value = sum / weight.
    sums: Vec<f64>,
    weights: Vec<f64>,
    reward_min: f64,
    reward_max: f64,
}

impl UcbBandit {
    /// A bandit with no pulls yet.
    pub fn new(arms: Vec<f64>, config: BanditConfig) -> Self {
        assert!(!arms.is_empty(), "a bandit needs arms");
        let n = arms.len();
        UcbBandit {
            config,
            arms,
            counts: vec![0; n],
            sums: vec![0.0; n],
            weights: vec![0.0; n],
            reward_min: f64::INFINITY,
            reward_max: f64::NEG_INFINITY,
        }
    }

    /// The arms.
    pub fn arms(&self) -> &[f64] {
        &self.arms
    }

    /// Pulls per arm.
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }

    /// Value estimate U(εᵢ) per arm (`None` for an untried arm), in reward units.
    pub fn values(&self) -> Vec<Option<f64>> {
        (0..self.arms.len())
            .map(|i| (self.counts[i] > 0).then(|| self.value(i)))
            .collect()
    }

    fn value(&self, arm: usize) -> f64 {
        if self.weights[arm] > 0.0 {
            self.sums[arm] / self.weights[arm]
        } else {
            f64::NAN
        }
    }

    /// The UCB score of each tried arm (Eq. 22).
    pub fn scores(&self) -> Vec<f64> {
        let total: u64 = self.counts.iter().sum();
        let range = self.reward_max - self.reward_min;
        (0..self.arms.len())
            .map(|i| {
                let mut value = self.value(i);
                if self.config.normalize {
                    value = if range > 0.0 {
                        (value - self.reward_min) / range
                    } else {
                        0.5
                    };
                }
                value
                    + self.config.lambda
                        * (total as f64 / (self.counts[i] as f64 + self.config.eps)).sqrt()
            })
            .collect()
    }

    /// The arm to pull next: the first untried arm, else the highest UCB score (the
    /// lowest index on ties, so the choice is deterministic).
    pub fn select(&self) -> usize {
        if let Some(untried) = self.counts.iter().position(|&c| c == 0) {
            return untried;
        }
        let scores = self.scores();
        let mut best = 0;
        for (i, &score) in scores.iter().enumerate() {
            if score > scores[best] {
                best = i;
            }
        }
        best
    }

    /// Records `reward` for `arm`.
    pub fn update(&mut self, arm: usize, reward: f64) {
        let discount = match self.config.estimator {
            Estimator::SampleMean => 1.0,
            Estimator::RecencyWeighted { discount } => discount,
        };
        self.counts[arm] += 1;
        self.sums[arm] = discount * self.sums[arm] + reward;
        self.weights[arm] = discount * self.weights[arm] + 1.0;
        self.reward_min = self.reward_min.min(reward);
        self.reward_max = self.reward_max.max(reward);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, stream};
    use rand::RngExt;

    /// Pulls `bandit` `pulls` times; `reward(arm, t)` is the mean reward, plus uniform
    /// noise of ±0.1. Returns the arm chosen at each pull.
    fn play(
        bandit: &mut UcbBandit,
        pulls: usize,
        reward: impl Fn(usize, usize) -> f64,
    ) -> Vec<usize> {
        let mut rng = stream(1, Purpose::Evaluation);
        (0..pulls)
            .map(|t| {
                let arm = bandit.select();
                bandit.update(arm, reward(arm, t) + rng.random_range(-0.1..0.1));
                arm
            })
            .collect()
    }

    #[test]
    fn untried_arms_come_first() {
        let mut bandit = UcbBandit::new(vec![0.1, 0.2, 0.3], BanditConfig::default());
        let choices = play(&mut bandit, 3, |_, _| 0.0);
        assert_eq!(choices, vec![0, 1, 2]);
    }

    #[test]
    fn concentrates_on_the_best_arm_of_a_stationary_problem() {
        let means = [0.2, 0.5, 0.8, 0.4];
        for estimator in [
            Estimator::SampleMean,
            Estimator::RecencyWeighted { discount: 0.9 },
        ] {
            let config = BanditConfig {
                estimator,
                ..BanditConfig::default()
            };
            let mut bandit = UcbBandit::new(vec![0.0; 4], config);
            let choices = play(&mut bandit, 1000, |arm, _| means[arm]);
            // The paper's bonus λ√(N/Nᵢ) keeps each arm at a fixed share instead of a
            // logarithmic one: an arm Δ below the best (on the [0, 1] rescaled values)
            // settles where λ(√(N/Nᵢ) − √(N/N_best)) = Δ. With λ = 0.2 and Δ ≥ 0.375 here
            // that is Nᵢ/N ≲ 0.1 per arm, so the best arm should take well over 60 %.
            let pulls_of = |arm| choices[500..].iter().filter(|&&a| a == arm).count();
            let best = pulls_of(2);
            let runner_up = [0, 1, 3].into_iter().map(pulls_of).max().unwrap();
            assert!(
                best > 300,
                "{estimator:?}: best arm chosen {best} of the last 500"
            );
            assert!(
                best > 4 * runner_up,
                "{estimator:?}: best {best}, runner-up {runner_up}"
            );
            assert_eq!(bandit.counts().iter().sum::<u64>(), 1000);
        }
    }

    #[test]
    fn the_recency_weighted_estimator_follows_a_change() {
        // Arm 0 is best for 300 pulls, then arm 2 is.
        let reward = |arm: usize, t: usize| match (arm, t < 300) {
            (0, true) | (2, false) => 0.9,
            _ => 0.3,
        };
        let recent = |estimator| {
            let config = BanditConfig {
                estimator,
                ..BanditConfig::default()
            };
            let mut bandit = UcbBandit::new(vec![0.0; 3], config);
            let choices = play(&mut bandit, 600, reward);
            choices[450..].iter().filter(|&&a| a == 2).count()
        };
        let weighted = recent(Estimator::RecencyWeighted { discount: 0.8 });
        let mean = recent(Estimator::SampleMean);
        assert!(
            weighted > 100,
            "recency-weighted picked the new best arm {weighted} of the last 150 pulls"
        );
        assert!(
            weighted > mean,
            "recency-weighted ({weighted}) should adapt faster than the sample mean ({mean})"
        );
    }

    #[test]
    fn values_are_the_estimators_definitions() {
        let mut bandit = UcbBandit::new(
            vec![0.1],
            BanditConfig {
                estimator: Estimator::RecencyWeighted { discount: 0.5 },
                ..Default::default()
            },
        );
        for r in [1.0, 2.0, 4.0] {
            bandit.update(0, r);
        }
        // (0.25·1 + 0.5·2 + 4) / (0.25 + 0.5 + 1)
        assert!((bandit.values()[0].unwrap() - 5.25 / 1.75).abs() < 1e-12);
    }
}
