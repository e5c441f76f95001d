//! The bandit over clip bounds (paper §4.2–4.3, Eq. 21–24).
//!
//! Each arm i is a clip bound εᵢ. After a first round that tries every arm once, the
//! bandit pulls
//!
//! ```text
//! ε* = argmaxᵢ  U(εᵢ) + Û(εᵢ)                                      (Eq. 22, 24)
//! ```
//!
//! where U estimates the arm's reward from its past rewards and Û is the exploration
//! bonus. Each part is a setting, because the paper's choices, applied to the AUV, cannot
//! tell the arms apart (docs/LEARNERS.md, "APPO's bandit", has the measurements):
//!
//! | part | as written ([`BanditConfig::as_written`]) | default |
//! |---|---|---|
//! | U | Σₜ γᵗ rₜ over the arm's rewards, t from its first pull, γ = 0.99 (Eq. 21, `discounted_sum`) | discounted mean, every arm's weights decay by γ = 0.98 with every pull (`discounted`, D-UCB) |
//! | Û | λ·√(N / (Nᵢ + eps)) (Eq. 23, `paper`) | λ·σ̂·√(ln N / Nᵢ) (`ucb1`, `scale: noise`) |
//! | first round | ascending arm order | shuffled by the run's bandit stream |
//!
//! σ̂ is the pooled within-arm standard deviation of the rewards: the bonus is measured in
//! units of the noise of one reward, so λ is scale-free whatever the return scale (the
//! AUV's reach thousands, Pendulum's are near −1000…−150). The `random` selection is the
//! control: it keeps every estimate (so its figures show the same values) but pulls
//! uniformly at random.

use crate::config::{ConfigError, check_range};
use crate::rng::{self, ChaCha8Rng, Purpose};
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// How the next arm is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// The highest upper confidence bound (Eq. 24).
    Ucb,
    /// Uniformly at random from every arm, ignoring the estimates (the control).
    Random,
}

/// How an arm's value U is estimated from its rewards (γ is `discount`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Estimator {
    /// Eq. (21) as written: Σₜ γᵗ rₜ over the arm's t-th reward. A sum, so it grows (or
    /// falls) with the number of pulls.
    DiscountedSum,
    /// The average of the arm's rewards (ignores γ).
    SampleMean,
    /// A per-arm discounted average: a reward's weight falls by γ with every later pull of
    /// the *same* arm, so an arm left alone keeps its old value.
    RecencyWeighted,
    /// Discounted UCB (Garivier & Moulines 2011): every pull discounts every arm's reward
    /// and count weights by γ, so an arm left alone loses confidence and is tried again —
    /// the estimate follows a best arm that changes as the policy learns. 1/(1 − γ) pulls
    /// is its memory.
    Discounted,
}

/// The exploration bonus Û.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Bonus {
    /// Eq. (23): λ·√(N / (Nᵢ + eps)). It never decays: each arm keeps a fixed share.
    Paper,
    /// UCB1's λ·√(ln N / (Nᵢ + eps)): suboptimal arms get a logarithmic share.
    Ucb1,
}

/// The units the values and the bonus are compared in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scale {
    /// Raw rewards; λ is in reward units.
    None,
    /// Values rescaled to [0, 1] by the range of all rewards seen so far.
    Range,
    /// Raw values; the bonus is multiplied by σ̂, the pooled within-arm standard deviation.
    Noise,
    /// Raw values; the bonus is multiplied by the spread of the tried arms' values
    /// (max U − min U), so Eq. (23)'s λ is a share of the differences the bandit is
    /// choosing between, whatever the estimator's units (a discounted sum's grow with
    /// the pulls). 1 until two arms differ.
    Spread,
}

/// The order of the first round, in which every arm is tried once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FirstRound {
    /// Ascending arm index (the paper's arm lists are ascending in ε).
    InOrder,
    /// A permutation drawn from the run's bandit stream, so no ε is systematically scored
    /// on a later, better policy.
    Shuffled,
}

/// Bandit settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BanditConfig {
    /// UCB, or the random control.
    pub selection: Selection,
    /// Value estimator U.
    pub estimator: Estimator,
    /// γ ∈ (0, 1] of the estimator.
    pub discount: f64,
    /// Exploration bonus Û.
    pub bonus: Bonus,
    /// λ of Eq. (23).
    pub lambda: f64,
    /// eps of Eq. (23), keeping the bonus finite.
    pub eps: f64,
    /// The units of values and bonus.
    pub scale: Scale,
    /// First-round order.
    pub first_round: FirstRound,
}

impl Default for BanditConfig {
    fn default() -> Self {
        BanditConfig {
            selection: Selection::Ucb,
            estimator: Estimator::Discounted,
            discount: 0.98,
            bonus: Bonus::Ucb1,
            lambda: 0.5,
            eps: 1e-6,
            scale: Scale::Noise,
            first_round: FirstRound::Shuffled,
        }
    }
}

impl BanditConfig {
    /// Eq. (21)–(24) as the paper writes them: the discounted *sum* with the paper's
    /// γ = 0.99 (Table 1), its bonus on raw returns, arms tried in ascending order. The
    /// paper gives no λ; 0.2 is kept from this crate's first default.
    pub fn as_written() -> Self {
        BanditConfig {
            selection: Selection::Ucb,
            estimator: Estimator::DiscountedSum,
            discount: 0.99,
            bonus: Bonus::Paper,
            lambda: 0.2,
            eps: 1e-6,
            scale: Scale::None,
            first_round: FirstRound::InOrder,
        }
    }

    /// Rejects out-of-range values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_range("lambda", self.lambda, 0.0, 1e9)?;
        check_range("eps", self.eps, 1e-12, 1.0)?;
        check_range("discount", self.discount, 1e-6, 1.0)?;
        Ok(())
    }
}

/// A UCB bandit over `arms` (any values; APPO's are clip bounds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UcbBandit {
    config: BanditConfig,
    arms: Vec<f64>,
    counts: Vec<u64>,
    /// The estimator's reward and count weights per arm: value = sum / weight (the
    /// discounted sum is `sums` itself).
    sums: Vec<f64>,
    weights: Vec<f64>,
    /// Undiscounted first and second moments per arm, for σ̂.
    raw_sums: Vec<f64>,
    raw_squares: Vec<f64>,
    reward_min: f64,
    reward_max: f64,
    first_round: Vec<usize>,
    rng: ChaCha8Rng,
}

impl UcbBandit {
    /// A bandit with no pulls yet; `seed` is the run's (its bandit stream orders the first
    /// round and makes the random control's choices).
    pub fn new(arms: Vec<f64>, config: BanditConfig, seed: u64) -> Self {
        assert!(!arms.is_empty(), "a bandit needs arms");
        let n = arms.len();
        let mut rng = rng::stream(seed, Purpose::Bandit);
        let mut first_round: Vec<usize> = (0..n).collect();
        if config.first_round == FirstRound::Shuffled {
            for i in (1..n).rev() {
                first_round.swap(i, rng.random_range(0..=i));
            }
        }
        UcbBandit {
            config,
            arms,
            counts: vec![0; n],
            sums: vec![0.0; n],
            weights: vec![0.0; n],
            raw_sums: vec![0.0; n],
            raw_squares: vec![0.0; n],
            reward_min: f64::INFINITY,
            reward_max: f64::NEG_INFINITY,
            first_round,
            rng,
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
        match self.config.estimator {
            Estimator::DiscountedSum => self.sums[arm],
            _ if self.weights[arm] > 0.0 => self.sums[arm] / self.weights[arm],
            // A discounted weight can underflow after ~10⁴ pulls elsewhere: the arm is
            // then as good as untried, and its bonus is the largest.
            _ => 0.0,
        }
    }

    /// The count the bonus uses: pulls, or their discounted weight under `discounted`.
    fn bonus_count(&self, arm: usize) -> f64 {
        match self.config.estimator {
            Estimator::Discounted => self.weights[arm],
            _ => self.counts[arm] as f64,
        }
    }

    /// σ̂: the pooled within-arm standard deviation of the rewards; before any arm has a
    /// second reward, the standard deviation of all rewards; 1 while that is undefined or 0.
    pub fn noise_scale(&self) -> f64 {
        let pulls: u64 = self.counts.iter().sum();
        let tried = self.counts.iter().filter(|&&c| c > 0).count() as u64;
        let within: f64 = (0..self.arms.len())
            .filter(|&i| self.counts[i] > 0)
            .map(|i| self.raw_squares[i] - self.raw_sums[i].powi(2) / self.counts[i] as f64)
            .sum();
        if pulls > tried && within > 0.0 {
            return (within / (pulls - tried) as f64).sqrt();
        }
        if pulls >= 2 {
            let sum: f64 = self.raw_sums.iter().sum();
            let squares: f64 = self.raw_squares.iter().sum();
            let variance = (squares - sum * sum / pulls as f64) / (pulls - 1) as f64;
            if variance > 0.0 {
                return variance.sqrt();
            }
        }
        1.0
    }

    /// max U − min U over the tried arms, or 1 while fewer than two differ.
    pub fn value_spread(&self) -> f64 {
        let (low, high) = (0..self.arms.len())
            .filter(|&i| self.counts[i] > 0)
            .map(|i| self.value(i))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        if high > low { high - low } else { 1.0 }
    }

    /// The UCB score U + Û of each arm (Eq. 22); meaningful for tried arms.
    pub fn scores(&self) -> Vec<f64> {
        let total: f64 = (0..self.arms.len()).map(|i| self.bonus_count(i)).sum();
        let range = self.reward_max - self.reward_min;
        let scale = match self.config.scale {
            Scale::Noise => self.noise_scale(),
            Scale::Spread => self.value_spread(),
            Scale::None | Scale::Range => 1.0,
        };
        (0..self.arms.len())
            .map(|i| {
                let mut value = self.value(i);
                if self.config.scale == Scale::Range {
                    value = if range > 0.0 {
                        (value - self.reward_min) / range
                    } else {
                        0.5
                    };
                }
                let count = self.bonus_count(i) + self.config.eps;
                let spread = match self.config.bonus {
                    Bonus::Paper => (total / count).sqrt(),
                    Bonus::Ucb1 => (crate::math::ln(total.max(1.0)) / count).sqrt(),
                };
                value + self.config.lambda * scale * spread
            })
            .collect()
    }

    /// The arm to pull next: under `ucb`, the next untried arm of the first round, else the
    /// highest score (the lowest index on ties, so the choice is deterministic); under
    /// `random`, any arm with equal probability.
    pub fn select(&mut self) -> usize {
        if self.config.selection == Selection::Random {
            return self.rng.random_range(0..self.arms.len());
        }
        if let Some(&untried) = self.first_round.iter().find(|&&i| self.counts[i] == 0) {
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
        let discount = self.config.discount;
        match self.config.estimator {
            Estimator::DiscountedSum => {
                self.sums[arm] += crate::math::powf(discount, self.counts[arm] as f64) * reward;
                self.weights[arm] += 1.0;
            }
            Estimator::SampleMean => {
                self.sums[arm] += reward;
                self.weights[arm] += 1.0;
            }
            Estimator::RecencyWeighted => {
                self.sums[arm] = discount * self.sums[arm] + reward;
                self.weights[arm] = discount * self.weights[arm] + 1.0;
            }
            Estimator::Discounted => {
                for (sum, weight) in self.sums.iter_mut().zip(&mut self.weights) {
                    *sum *= discount;
                    *weight *= discount;
                }
                self.sums[arm] += reward;
                self.weights[arm] += 1.0;
            }
        }
        self.counts[arm] += 1;
        self.raw_sums[arm] += reward;
        self.raw_squares[arm] += reward * reward;
        self.reward_min = self.reward_min.min(reward);
        self.reward_max = self.reward_max.max(reward);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, stream};

    fn normal(rng: &mut ChaCha8Rng) -> f64 {
        crate::nn::mlp::standard_normal(rng)
    }

    /// Plays `pulls` pulls; `mean(arm, t)` is the expected reward of `arm` at pull t, and
    /// each reward adds Gaussian noise of standard deviation `noise`. Returns the arms
    /// pulled.
    fn play(
        bandit: &mut UcbBandit,
        pulls: usize,
        noise: f64,
        seed: u64,
        mean: impl Fn(usize, usize) -> f64,
    ) -> Vec<usize> {
        let mut rng = stream(seed, Purpose::Evaluation);
        (0..pulls)
            .map(|t| {
                let arm = bandit.select();
                bandit.update(arm, mean(arm, t) + noise * normal(&mut rng));
                arm
            })
            .collect()
    }

    fn share(choices: &[usize], arm: usize) -> f64 {
        choices.iter().filter(|&&a| a == arm).count() as f64 / choices.len() as f64
    }

    /// Nine arms whose means are 10 % of the reward scale apart, the best in the middle
    /// (so neither index order nor first-round order favours it).
    const NINE_ARMS: [f64; 9] = [0.3, 0.1, 0.6, 0.0, 0.8, 0.2, 0.7, 0.4, 0.5];
    const BEST: usize = 4;

    /// The bandit this crate had before issue 11 (paid the level in APPO).
    fn old_default() -> BanditConfig {
        BanditConfig {
            estimator: Estimator::RecencyWeighted,
            discount: 0.9,
            bonus: Bonus::Paper,
            lambda: 0.2,
            scale: Scale::Range,
            first_round: FirstRound::InOrder,
            ..BanditConfig::default()
        }
    }

    /// The mean, over `seeds` problems, of f(choices).
    fn mean_over_seeds(
        config: &BanditConfig,
        seeds: u64,
        pulls: usize,
        noise: f64,
        mean: impl Fn(usize, usize) -> f64 + Copy,
        f: impl Fn(&[usize]) -> f64,
    ) -> f64 {
        (0..seeds)
            .map(|seed| {
                let mut bandit = UcbBandit::new(vec![0.0; 9], config.clone(), seed);
                f(&play(&mut bandit, pulls, noise, 100 + seed, mean))
            })
            .sum::<f64>()
            / seeds as f64
    }

    /// Eq. (23) as written on returns in the thousands: λ = 0.2 adds ≈ 0.2·√3 to values
    /// hundreds apart, so the bandit never leaves the arm that looked best first. Scaled
    /// by the values' spread, the same λ is a share of the differences, and the bonus
    /// is λ·(max U − min U)·√(N / Nᵢ) exactly.
    #[test]
    fn the_spread_scale_puts_the_papers_bonus_on_the_values_scale() {
        let config = |scale| BanditConfig {
            scale,
            ..BanditConfig::as_written()
        };
        let mut spread = UcbBandit::new(vec![0.1, 0.2, 0.3], config(Scale::Spread), 0);
        for (arm, reward) in [(0, 1000.0), (1, 1300.0), (2, 1100.0)] {
            spread.update(arm, reward);
        }
        assert_eq!(spread.value_spread(), 300.0);
        let scores = spread.scores();
        let bonus = 0.2 * 300.0 * (3.0f64 / (1.0 + 1e-6)).sqrt();
        for (score, value) in scores.iter().zip([1000.0, 1300.0, 1100.0]) {
            assert!((score - value - bonus).abs() < 1e-9, "{scores:?}");
        }
        let mut raw = UcbBandit::new(vec![0.1, 0.2, 0.3], config(Scale::None), 0);
        for (arm, reward) in [(0, 1000.0), (1, 1300.0), (2, 1100.0)] {
            raw.update(arm, reward);
        }
        let bonus = raw.scores()[0] - 1000.0;
        assert!(bonus < 0.5, "{bonus}");
        // One arm tried, or all equal: no spread to scale by.
        let mut one = UcbBandit::new(vec![0.1, 0.2], config(Scale::Spread), 0);
        one.update(0, 5.0);
        assert_eq!(one.value_spread(), 1.0);
    }

    #[test]
    fn untried_arms_come_first_in_order_or_shuffled() {
        let mut in_order = UcbBandit::new(vec![0.1, 0.2, 0.3], BanditConfig::as_written(), 0);
        assert_eq!(play(&mut in_order, 3, 0.0, 0, |_, _| 0.0), vec![0, 1, 2]);
        let orders: Vec<Vec<usize>> = (0..8)
            .map(|seed| {
                let mut bandit = UcbBandit::new(vec![0.0; 5], BanditConfig::default(), seed);
                let mut first = play(&mut bandit, 5, 0.0, 0, |_, _| 0.0);
                let order = first.clone();
                first.sort();
                assert_eq!(first, vec![0, 1, 2, 3, 4], "each arm once");
                order
            })
            .collect();
        assert!(
            orders.iter().any(|o| o != &orders[0]),
            "seeds give different orders"
        );
    }

    #[test]
    fn the_default_concentrates_on_the_best_of_nine_stationary_arms() {
        // The issue's problem: 9 arms, gaps of 10 % of the reward scale, noise σ = gap.
        let config = BanditConfig::default();
        // Over all of the first 200 pulls, the first round included (0.89 when written).
        let first_200 = mean_over_seeds(
            &config,
            20,
            200,
            0.1,
            |a, _| NINE_ARMS[a],
            |c| share(c, BEST),
        );
        assert!(
            first_200 >= 0.8,
            "best arm's share of the first 200 pulls: {first_200:.2}"
        );
    }

    #[test]
    fn the_papers_bonus_keeps_every_arm_near_a_fixed_share() {
        // Why the old default could not concentrate: λ√(N/Nᵢ) on range-normalised values.
        let old = old_default();
        let after_200 = mean_over_seeds(
            &old,
            20,
            400,
            0.1,
            |a, _| NINE_ARMS[a],
            |c| share(&c[200..], BEST),
        );
        assert!(
            after_200 < 0.5,
            "old design's best-arm share {after_200:.2}"
        );
    }

    #[test]
    fn the_default_follows_a_change_of_best_arm() {
        // Arm 4 is best for 150 pulls, then arm 1 is (and arm 4 drops to the bottom). The
        // bound: within 60 pulls of the change the new best arm takes most pulls.
        let mean = |arm: usize, t: usize| {
            if t < 150 {
                NINE_ARMS[arm]
            } else {
                match arm {
                    BEST => 0.0,
                    1 => 0.8,
                    _ => NINE_ARMS[arm].min(0.7),
                }
            }
        };
        let recovered = |config: &BanditConfig| {
            mean_over_seeds(config, 20, 300, 0.1, mean, |c| share(&c[210..300], 1))
        };
        let default = recovered(&BanditConfig::default());
        let sample_mean = recovered(&BanditConfig {
            estimator: Estimator::SampleMean,
            ..BanditConfig::default()
        });
        assert!(
            default >= 0.6,
            "share of the new best arm 60–150 pulls after the change: {default:.2}"
        );
        assert!(
            default > sample_mean + 0.1,
            "discounting ({default:.2}) should follow faster than the sample mean ({sample_mean:.2})"
        );
    }

    /// A policy whose evaluated return L improves by `gain[arm]` per update made with
    /// `arm` (plus noise), as APPO's does while it learns. Pays the bandit the level after
    /// the update (`paid_level`, the paper's reward) or the change it caused. Returns the
    /// pulls.
    fn improving_policy(config: &BanditConfig, paid_level: bool, seed: u64) -> Vec<usize> {
        // The best arm (index 4) improves the policy fastest; every arm improves it.
        let gain = [0.2, 0.4, 0.1, 0.5, 1.0, 0.3, 0.6, 0.2, 0.7];
        let mut bandit = UcbBandit::new(vec![0.0; 9], config.clone(), seed);
        let mut rng = stream(100 + seed, Purpose::Evaluation);
        let mut level = 0.0;
        (0..200)
            .map(|_| {
                let arm = bandit.select();
                let before = level;
                level += gain[arm] + 0.5 * normal(&mut rng);
                bandit.update(arm, if paid_level { level } else { level - before });
                arm
            })
            .collect()
    }

    #[test]
    fn paying_the_level_rewards_the_latest_arm_and_paying_the_change_the_best() {
        let old = old_default();
        let seeds = 20;
        let best_share = |config: &BanditConfig, paid_level: bool| {
            (0..seeds)
                .map(|seed| share(&improving_policy(config, paid_level, seed)[100..], BEST))
                .sum::<f64>()
                / seeds as f64
        };
        let level_old = best_share(&old, true);
        let level_new = best_share(&BanditConfig::default(), true);
        let change_new = best_share(&BanditConfig::default(), false);
        // Paid the level, any bandit chases whichever arm was pulled last on a higher
        // policy: the best arm gets about a uniform share.
        assert!(level_old < 0.25, "old design, level-paid: {level_old:.2}");
        assert!(
            level_new < 0.35,
            "default estimator, level-paid: {level_new:.2}"
        );
        assert!(
            change_new >= 0.6,
            "default, paid the change: best arm's share of pulls 101–200 {change_new:.2}"
        );
    }

    #[test]
    fn values_are_the_estimators_definitions() {
        let values = |estimator, discount| {
            let config = BanditConfig {
                estimator,
                discount,
                ..Default::default()
            };
            let mut bandit = UcbBandit::new(vec![0.1, 0.2], config, 0);
            for (arm, r) in [(0, 1.0), (1, 8.0), (0, 2.0), (0, 4.0)] {
                bandit.update(arm, r);
            }
            bandit.values()
        };
        let close = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-12;
        // Σₜ γᵗ rₜ: 1 + 0.5·2 + 0.25·4.
        let v = values(Estimator::DiscountedSum, 0.5);
        assert!(close(v[0], 3.0) && close(v[1], 8.0));
        let v = values(Estimator::SampleMean, 0.5);
        assert!(close(v[0], 7.0 / 3.0));
        // (0.25·1 + 0.5·2 + 4) / (0.25 + 0.5 + 1)
        let v = values(Estimator::RecencyWeighted, 0.5);
        assert!(close(v[0], 5.25 / 1.75));
        // Every pull discounts every arm: arm 0's rewards at pulls 0, 2, 3 weigh
        // 0.125, 0.5, 1; arm 1's value is its one reward whatever its weight.
        let v = values(Estimator::Discounted, 0.5);
        assert!(close(v[0], (0.125 + 1.0 + 4.0) / 1.625) && close(v[1], 8.0));
    }

    #[test]
    fn the_noise_scale_is_the_pooled_within_arm_deviation() {
        let mut bandit = UcbBandit::new(vec![0.0; 2], BanditConfig::default(), 0);
        assert_eq!(bandit.noise_scale(), 1.0);
        bandit.update(0, 10.0);
        bandit.update(1, 20.0);
        // One reward per arm: fall back to the spread of all rewards.
        assert!((bandit.noise_scale() - 50f64.sqrt()).abs() < 1e-12);
        for (arm, r) in [(0, 12.0), (1, 24.0)] {
            bandit.update(arm, r);
        }
        // Squared deviations 1 + 1 + 4 + 4 over 4 − 2 degrees of freedom.
        assert!((bandit.noise_scale() - 5f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn the_random_control_pulls_uniformly() {
        let config = BanditConfig {
            selection: Selection::Random,
            ..BanditConfig::default()
        };
        let mut bandit = UcbBandit::new(vec![0.0; 9], config, 3);
        let choices = play(&mut bandit, 9000, 0.1, 0, |a, _| NINE_ARMS[a]);
        for arm in 0..9 {
            let s = share(&choices, arm);
            assert!((s - 1.0 / 9.0).abs() < 0.02, "arm {arm}: {s:.3}");
        }
    }

    #[test]
    fn validation_names_the_discount() {
        let config = BanditConfig {
            discount: 1.5,
            ..BanditConfig::default()
        };
        let error = config.validate().unwrap_err().to_string();
        assert!(error.contains("discount"), "{error}");
    }
}
