//! Environments: the [`Env`] trait the learners use, the AUV navigation task and Pendulum-v1.
//!
//! **Architecture invariant:** nothing under `env` does IO, spawns threads or reads a
//! clock. An environment's trajectory depends only on its config, its layout seed and the
//! reset RNG the caller passes in.
//!
//! **Architecture invariant:** [`Env::step`] does not allocate. Observations are written
//! into a caller's buffer and the step result is a plain `Copy` value.

pub mod auv;
pub mod pendulum;
mod vec_env;

pub use vec_env::VecEnv;

use crate::rng::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::fmt;

/// How many reward terms an [`Info`] can carry; the names are in [`EnvSpec::reward_terms`].
pub const MAX_REWARD_TERMS: usize = 3;

/// The interface of an environment: sizes, bounds and names.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvSpec {
    /// Name of each observation component, in order.
    pub observation_names: Vec<String>,
    /// Lower bound of each observation component (after the env's own normalisation).
    pub observation_low: Vec<f32>,
    /// Upper bound of each observation component.
    pub observation_high: Vec<f32>,
    /// Name of each action component.
    pub action_names: Vec<String>,
    /// Lower bound of each action component; actions below it are clipped.
    pub action_low: Vec<f32>,
    /// Upper bound of each action component; actions above it are clipped.
    pub action_high: Vec<f32>,
    /// Names of the reward terms reported in [`Info::reward_terms`].
    pub reward_terms: Vec<String>,
    /// Names of the physical state components returned by [`Env::state`].
    pub state_names: Vec<String>,
    /// Steps after which an episode is truncated.
    pub max_episode_steps: u32,
    /// Observation components that only the last observation of an episode sets (the
    /// AUV's done flag χ of Eq. 11). They stay in the env's observation for fidelity, but
    /// learners zero them ([`EnvSpec::hide_episode_flags`]) before a normaliser or a
    /// network sees them: a running normaliser never sees a terminal observation, so a
    /// bootstrap from one would put an input the networks were never trained on through
    /// first-layer weights that never got a gradient.
    pub episode_flags: Vec<usize>,
}

impl EnvSpec {
    /// Zeroes the [`EnvSpec::episode_flags`] of every row of `observations` (rows of
    /// [`EnvSpec::observation_dim`] values).
    pub fn hide_episode_flags(&self, observations: &mut [f32]) {
        for row in observations.chunks_exact_mut(self.observation_dim()) {
            for &k in &self.episode_flags {
                row[k] = 0.0;
            }
        }
    }

    /// Half the range and the midpoint of each action component: a learner's action
    /// u ∈ [−1, 1] commands bias + scale·u, so a policy centred on 0 starts mid-range
    /// instead of on a bound (docs/DESIGN.md §3, Actions).
    pub fn action_scale_bias(&self) -> (Vec<f32>, Vec<f32>) {
        let low_high = self.action_low.iter().zip(&self.action_high);
        (
            low_high.clone().map(|(lo, hi)| (hi - lo) / 2.0).collect(),
            low_high.map(|(lo, hi)| (hi + lo) / 2.0).collect(),
        )
    }

    /// Length of an observation vector.
    pub fn observation_dim(&self) -> usize {
        self.observation_names.len()
    }

    /// Length of an action vector.
    pub fn action_dim(&self) -> usize {
        self.action_names.len()
    }
}

/// How an episode ended, or `Running` while it goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// The episode has not ended.
    Running,
    /// The last target was reached.
    Goal,
    /// The vehicle came closer than the safe distance to an obstacle or wall.
    Collision,
    /// The step limit was reached (a truncation, not a termination).
    Timeout,
}

impl Outcome {
    /// The lowercase name used in JSON and in the store.
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Running => "running",
            Outcome::Goal => "goal",
            Outcome::Collision => "collision",
            Outcome::Timeout => "timeout",
        }
    }
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What a step reports besides the observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Info {
    /// How the episode ended, if it did.
    pub outcome: Outcome,
    /// The unweighted reward terms, named by [`EnvSpec::reward_terms`]; unused slots are 0.
    pub reward_terms: [f64; MAX_REWARD_TERMS],
    /// Position in the plane after the step (AUV: x, y in metres; Pendulum: the tip).
    pub position: [f64; 2],
    /// Targets reached so far in this episode (always 0 for Pendulum).
    pub targets_reached: u32,
}

/// The result of one [`Env::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The (weighted) reward of the transition.
    pub reward: f64,
    /// The episode ended in a terminal state: do not bootstrap its value.
    pub terminated: bool,
    /// The episode was cut by the time limit: bootstrap from the final observation.
    pub truncated: bool,
    /// Outcome, reward terms and position.
    pub info: Info,
}

impl Step {
    /// Whether the episode is over, for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// An error from an environment call that got bad input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    /// `set_state` got the wrong number of values.
    #[error("expected {expected} state values ({names}), got {got}")]
    StateLength {
        /// How many values the state has.
        expected: usize,
        /// How many were given.
        got: usize,
        /// The state's component names, comma-separated.
        names: String,
    },
    /// A snapshot that does not fit this env.
    #[error("env snapshot does not fit: {0}")]
    Snapshot(String),
    /// `set_state` got a value the environment cannot hold.
    #[error("invalid state: {0}")]
    InvalidState(String),
}

/// A reinforcement-learning environment with continuous actions.
///
/// The caller owns the observation buffers (length [`EnvSpec::observation_dim`]) and the
/// reset RNG; the environment owns its physical state. Actions outside the bounds are
/// clipped to them. After a step with [`Step::done`], call [`Env::reset`] before stepping
/// again.
pub trait Env: Send {
    /// Sizes, bounds and names.
    fn spec(&self) -> &EnvSpec;

    /// Starts a new episode, drawing its randomness from `rng`, and writes the first
    /// observation.
    fn reset(&mut self, rng: &mut ChaCha8Rng, observation: &mut [f32]);

    /// Applies `action` for one time step and writes the next observation.
    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Step;

    /// The physical state, named by [`EnvSpec::state_names`].
    fn state(&self) -> &[f64];

    /// Replaces the physical state of the current episode (for tests and for comparing
    /// against other simulators) and writes the matching observation.
    fn set_state(&mut self, state: &[f64], observation: &mut [f32]) -> Result<(), EnvError>;

    /// The index, on the env's own schedule of layouts, of the episode in progress (0
    /// before the first reset). Envs without a schedule return 0.
    fn schedule_position(&self) -> u64 {
        0
    }

    /// Makes the next reset start episode `episode` of the schedule, so another env (an
    /// evaluator's) can be put on the layout a training env is on. Envs without a schedule
    /// ignore it.
    fn set_schedule_position(&mut self, episode: u64) {
        let _ = episode;
    }

    /// Everything the env's future depends on (physical state, episode, layout, streams),
    /// for a checkpoint; [`Env::restore`] on an env built from the same config and layout
    /// seed continues bit for bit.
    fn snapshot(&self) -> serde_json::Value;

    /// Puts the env back in the state of a [`Env::snapshot`].
    fn restore(&mut self, snapshot: &serde_json::Value) -> Result<(), EnvError>;
}

/// Which environment to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EnvKind {
    /// The AUV navigation task of the paper.
    Auv,
    /// Gymnasium's Pendulum-v1, for validating learners.
    Pendulum,
}

impl EnvKind {
    /// Every environment, in the order the command line lists them.
    pub const ALL: [EnvKind; 2] = [EnvKind::Auv, EnvKind::Pendulum];

    /// The lowercase name.
    pub fn as_str(self) -> &'static str {
        match self {
            EnvKind::Auv => "auv",
            EnvKind::Pendulum => "pendulum",
        }
    }
}

/// Clips `action` into `[low, high]` component-wise, writing into `out`.
pub(crate) fn clip_action(action: &[f32], low: &[f32], high: &[f32], out: &mut [f64]) {
    for (((o, &a), &lo), &hi) in out.iter_mut().zip(action).zip(low).zip(high) {
        // NaN actions become the lower bound instead of poisoning the physics.
        *o = if a.is_nan() { lo } else { a.clamp(lo, hi) } as f64;
    }
}

/// Wraps an angle into (−π, π].
pub fn wrap_angle(angle: f64) -> f64 {
    use std::f64::consts::PI;
    let wrapped = (angle + PI).rem_euclid(2.0 * PI) - PI;
    if wrapped == -PI { PI } else { wrapped }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_maps_into_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-7.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_angle(0.25), 0.25);
    }

    #[test]
    fn clip_action_clamps_and_neutralises_nan() {
        let mut out = [0.0; 3];
        clip_action(
            &[2.0, -5.0, f32::NAN],
            &[0.0, -1.0, -1.0],
            &[1.0, 1.0, 1.0],
            &mut out,
        );
        assert_eq!(out, [1.0, -1.0, -1.0]);
    }
}

/// The config of any environment, tagged by `kind` (`{"kind": "auv", "difficulty": "hard"}`;
/// `kind` defaults to `auv`).
///
/// Deserialisation goes through [`EnvConfig::from_value`] rather than serde's internally
/// tagged enums, which buffer the content and lose the path of a bad nested field.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
#[allow(clippy::large_enum_variant)] // one per run; boxing buys nothing
pub enum EnvConfig {
    /// The AUV task.
    Auv(auv::AuvConfig),
    /// Pendulum-v1.
    Pendulum(pendulum::PendulumConfig),
}

/// Why [`EnvConfig::resolve`] refused.
#[derive(Debug, thiserror::Error)]
pub enum ResolveError {
    /// The overrides do not parse as the env's config.
    #[error("{0}")]
    Parse(crate::config::ConfigError),
    /// The resolved config has a value out of range.
    #[error("{0}")]
    Invalid(crate::config::ConfigError),
    /// A difficulty was given for an env that has none (Pendulum).
    #[error("a difficulty applies to the AUV env only")]
    DifficultyNeedsAuv,
}

impl<'de> Deserialize<'de> for EnvConfig {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let value = serde_json::Value::deserialize(deserializer)?;
        EnvConfig::from_value(value).map_err(serde::de::Error::custom)
    }
}

impl EnvConfig {
    /// Parses `{"kind": …, <fields of that env's config>}`, naming the path of a bad field.
    pub fn from_value(value: serde_json::Value) -> Result<Self, crate::config::ConfigError> {
        use crate::config::{ConfigError, from_value};
        let serde_json::Value::Object(mut fields) = value else {
            return Err(ConfigError::new(
                "",
                "must be an object with a `kind` and that env's fields",
            ));
        };
        let kind = match fields.remove("kind") {
            None => EnvKind::Auv,
            Some(kind) => from_value::<EnvKind>(kind).map_err(|e| e.within("kind"))?,
        };
        let rest = serde_json::Value::Object(fields);
        Ok(match kind {
            EnvKind::Auv => EnvConfig::Auv(from_value(rest)?),
            EnvKind::Pendulum => EnvConfig::Pendulum(from_value(rest)?),
        })
    }

    /// The config of a `kind` env as a user asks for it: its defaults, overridden by
    /// `overrides` (an object of that env's fields, from a file or a string), with
    /// `difficulty` if given (AUV only), validated. The `farm env` commands and the Python
    /// package both resolve through here.
    pub fn resolve(
        kind: EnvKind,
        overrides: Option<serde_json::Value>,
        difficulty: Option<auv::world::Difficulty>,
    ) -> Result<Self, ResolveError> {
        use crate::config::from_value;
        let overrides = overrides.unwrap_or_else(|| serde_json::json!({}));
        let config = match kind {
            EnvKind::Auv => {
                let mut config: auv::AuvConfig =
                    from_value(overrides).map_err(ResolveError::Parse)?;
                if let Some(difficulty) = difficulty {
                    config.difficulty = difficulty;
                }
                EnvConfig::Auv(config)
            }
            EnvKind::Pendulum => {
                if difficulty.is_some() {
                    return Err(ResolveError::DifficultyNeedsAuv);
                }
                EnvConfig::Pendulum(from_value(overrides).map_err(ResolveError::Parse)?)
            }
        };
        config.validate().map_err(ResolveError::Invalid)?;
        Ok(config)
    }

    /// The default config of `kind`.
    pub fn default_for(kind: EnvKind) -> Self {
        match kind {
            EnvKind::Auv => EnvConfig::Auv(auv::AuvConfig::default()),
            EnvKind::Pendulum => EnvConfig::Pendulum(pendulum::PendulumConfig::default()),
        }
    }

    /// Which environment this configures.
    pub fn kind(&self) -> EnvKind {
        match self {
            EnvConfig::Auv(_) => EnvKind::Auv,
            EnvConfig::Pendulum(_) => EnvKind::Pendulum,
        }
    }

    /// Rejects out-of-range values, naming the field.
    pub fn validate(&self) -> Result<(), crate::config::ConfigError> {
        match self {
            EnvConfig::Auv(c) => c.validate(),
            EnvConfig::Pendulum(c) => c.validate(),
        }
    }

    /// Builds the environment; `layout_seed` seeds the AUV's obstacle layouts.
    pub fn build(&self, layout_seed: u64) -> Result<Box<dyn Env>, crate::config::ConfigError> {
        Ok(match self {
            EnvConfig::Auv(c) => Box::new(auv::AuvEnv::new(c.clone(), layout_seed)?),
            EnvConfig::Pendulum(c) => Box::new(pendulum::Pendulum::new(c.clone())?),
        })
    }
}
