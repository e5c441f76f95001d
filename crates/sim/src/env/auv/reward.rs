//! The reward of paper Eq. (13)–(16).
//!
//! ```text
//! r_c = −500 · ceil(l_safe / min(l))          on collision, i.e. when min(l) < l_safe
//! r_g = 1000 · ceil(l_max / l_{A↔T})          the first time the current target is within l_max
//! r_e = −0.2 + 5 (l_{t−1} − l_t) + 2 wrap(φ_{t−1} − φ_t)     every step
//! r   = δ_c r_c + δ_g r_g + δ_e r_e
//! ```
//!
//! φ is the heading error |wrap(bearing to target − ψ)| ∈ [0, π], so the last term pays
//! for turning towards the target (a signed bearing would pay for turning one way only).
//! The difference is wrapped into (−π, π] as the paper's angles are; with φ ∈ [0, π] the
//! wrap only matters at exactly −π.
//!
//! Both ceil factors blow up as their distance goes to 0, which the vehicle cannot reach
//! in one 0.25 s step from outside the threshold but a hand-set state can, so the factor
//! is capped at `max_multiplier` (10 by default). Just inside a threshold the factor is 2: a collision usually costs −1000 and
//! a target usually pays 2000.

use crate::config::{ConfigError, check_range};
use crate::env::wrap_angle;
use serde::{Deserialize, Serialize};

/// Reward magnitudes and weights; defaults are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardConfig {
    /// Base of r_c (Eq. 13): −500.
    pub collision_penalty: f64,
    /// Base of r_g (Eq. 14): 1000.
    pub goal_reward: f64,
    /// Constant term of r_e (Eq. 15): −0.2 per step.
    pub step_penalty: f64,
    /// Gain on the distance decrease l_{t−1} − l_t (Eq. 15): 5 per metre.
    pub distance_gain: f64,
    /// Gain on the heading-error decrease φ_{t−1} − φ_t (Eq. 15): 2 per radian.
    pub heading_gain: f64,
    /// δ_c (Eq. 16).
    pub weight_collision: f64,
    /// δ_g (Eq. 16).
    pub weight_goal: f64,
    /// δ_e (Eq. 16).
    pub weight_progress: f64,
    /// Cap on the ceil factors of r_c and r_g.
    pub max_multiplier: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            collision_penalty: -500.0,
            goal_reward: 1000.0,
            step_penalty: -0.2,
            distance_gain: 5.0,
            heading_gain: 2.0,
            weight_collision: 1.0,
            weight_goal: 1.0,
            weight_progress: 1.0,
            max_multiplier: 10.0,
        }
    }
}

impl RewardConfig {
    /// Rejects non-finite values and a cap below 1.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let big = 1e9;
        for (name, value) in [
            ("collision_penalty", self.collision_penalty),
            ("goal_reward", self.goal_reward),
            ("step_penalty", self.step_penalty),
            ("distance_gain", self.distance_gain),
            ("heading_gain", self.heading_gain),
            ("weight_collision", self.weight_collision),
            ("weight_goal", self.weight_goal),
            ("weight_progress", self.weight_progress),
        ] {
            check_range(name, value, -big, big)?;
        }
        check_range("max_multiplier", self.max_multiplier, 1.0, 1e6)
    }

    /// r_c of Eq. (13) for the shortest beam `min_beam` (< l_safe on a collision).
    pub fn collision_term(&self, l_safe: f64, min_beam: f64) -> f64 {
        self.collision_penalty * self.ceil_factor(l_safe, min_beam)
    }

    /// r_g of Eq. (14) at distance `distance` (≤ l_max) from the target.
    pub fn goal_term(&self, l_max: f64, distance: f64) -> f64 {
        self.goal_reward * self.ceil_factor(l_max, distance)
    }

    /// r_e of Eq. (15) for distances and heading errors before and after the step.
    pub fn progress_term(
        &self,
        distance_before: f64,
        distance_after: f64,
        heading_before: f64,
        heading_after: f64,
    ) -> f64 {
        self.step_penalty
            + self.distance_gain * (distance_before - distance_after)
            + self.heading_gain * wrap_angle(heading_before - heading_after)
    }

    /// r of Eq. (16) from the three terms.
    pub fn total(&self, collision: f64, goal: f64, progress: f64) -> f64 {
        self.weight_collision * collision
            + self.weight_goal * goal
            + self.weight_progress * progress
    }

    fn ceil_factor(&self, threshold: f64, distance: f64) -> f64 {
        (threshold / distance).ceil().min(self.max_multiplier)
    }
}
