//! Gymnasium's `Pendulum-v1`, reproduced exactly, for validating the learners.
//!
//! Source: `gymnasium/envs/classic_control/pendulum.py` (v1). The reward is the negative
//! cost of the state *before* the update,
//! `cost = normalize(θ)² + 0.1·θ̇² + 0.001·u²`, then
//! `θ̇' = clip(θ̇ + (3g/(2l)·sin θ + 3/(m l²)·u)·dt, −8, 8)` and `θ' = θ + θ̇'·dt`
//! (semi-implicit Euler: the new speed moves the angle). The observation is
//! `[cos θ, sin θ, θ̇]`, the torque is clipped to ±2, resets draw θ ~ U(−π, π) and
//! θ̇ ~ U(−1, 1), and the `TimeLimit` wrapper truncates at 200 steps. Like Gymnasium we
//! compute in f64 and hand out f32 observations.

use super::{Env, EnvError, EnvSpec, Info, MAX_REWARD_TERMS, Outcome, Step};
use crate::config::{ConfigError, check_positive};
use crate::rng::ChaCha8Rng;
use rand::RngExt;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Pendulum-v1 parameters; the defaults are Gymnasium's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PendulumConfig {
    /// Gravity g (m/s²); Gymnasium's default 10.0.
    pub gravity: f64,
    /// Bob mass m (kg).
    pub mass: f64,
    /// Rod length l (m).
    pub length: f64,
    /// Integration step dt (s).
    pub dt: f64,
    /// Speed clip |θ̇| ≤ max_speed (rad/s).
    pub max_speed: f64,
    /// Torque clip |u| ≤ max_torque (N m).
    pub max_torque: f64,
    /// Steps before truncation (Gymnasium's registration: 200).
    pub max_episode_steps: u32,
}

impl Default for PendulumConfig {
    fn default() -> Self {
        PendulumConfig {
            gravity: 10.0,
            mass: 1.0,
            length: 1.0,
            dt: 0.05,
            max_speed: 8.0,
            max_torque: 2.0,
            max_episode_steps: 200,
        }
    }
}

impl PendulumConfig {
    /// Rejects non-physical values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_positive("gravity", self.gravity)?;
        check_positive("mass", self.mass)?;
        check_positive("length", self.length)?;
        check_positive("dt", self.dt)?;
        check_positive("max_speed", self.max_speed)?;
        check_positive("max_torque", self.max_torque)?;
        if self.max_episode_steps == 0 {
            return Err(ConfigError::new("max_episode_steps", "must be at least 1"));
        }
        Ok(())
    }
}

/// The pendulum swing-up task.
#[derive(Debug, Clone)]
pub struct Pendulum {
    config: PendulumConfig,
    spec: EnvSpec,
    /// [θ, θ̇]
    state: [f64; 2],
    steps: u32,
}

/// Gymnasium's `angle_normalize`: `((x + π) mod 2π) − π`, with Python's floored modulo.
fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Pendulum {
    /// A pendulum with the given (validated) parameters.
    pub fn new(config: PendulumConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let max_speed = config.max_speed as f32;
        let max_torque = config.max_torque as f32;
        let spec = EnvSpec {
            observation_names: vec!["cos_theta".into(), "sin_theta".into(), "theta_dot".into()],
            observation_low: vec![-1.0, -1.0, -max_speed],
            observation_high: vec![1.0, 1.0, max_speed],
            action_names: vec!["torque".into()],
            action_low: vec![-max_torque],
            action_high: vec![max_torque],
            reward_terms: vec![
                "angle_cost".into(),
                "speed_cost".into(),
                "torque_cost".into(),
            ],
            state_names: vec!["theta".into(), "theta_dot".into()],
            max_episode_steps: config.max_episode_steps,
            episode_flags: Vec::new(),
        };
        Ok(Pendulum {
            config,
            spec,
            state: [0.0; 2],
            steps: 0,
        })
    }

    /// The parameters.
    pub fn config(&self) -> &PendulumConfig {
        &self.config
    }

    fn observe(&self, observation: &mut [f32]) {
        let [theta, theta_dot] = self.state;
        observation[0] = crate::math::cos(theta) as f32;
        observation[1] = crate::math::sin(theta) as f32;
        observation[2] = theta_dot as f32;
    }
}

impl Env for Pendulum {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut ChaCha8Rng, observation: &mut [f32]) {
        self.state = [rng.random_range(-PI..=PI), rng.random_range(-1.0..=1.0)];
        self.steps = 0;
        self.observe(observation);
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Step {
        let c = &self.config;
        let [theta, theta_dot] = self.state;
        let mut u = [0.0];
        super::clip_action(
            action,
            &self.spec.action_low,
            &self.spec.action_high,
            &mut u,
        );
        let u = u[0];

        let angle_cost = angle_normalize(theta).powi(2);
        let speed_cost = 0.1 * theta_dot.powi(2);
        let torque_cost = 0.001 * u.powi(2);

        let new_theta_dot = (theta_dot
            + (3.0 * c.gravity / (2.0 * c.length) * crate::math::sin(theta)
                + 3.0 / (c.mass * c.length.powi(2)) * u)
                * c.dt)
            .clamp(-c.max_speed, c.max_speed);
        let new_theta = theta + new_theta_dot * c.dt;
        self.state = [new_theta, new_theta_dot];
        self.steps += 1;
        self.observe(observation);

        let truncated = self.steps >= c.max_episode_steps;
        let mut reward_terms = [0.0; MAX_REWARD_TERMS];
        reward_terms[..3].copy_from_slice(&[-angle_cost, -speed_cost, -torque_cost]);
        Step {
            reward: -(angle_cost + speed_cost + torque_cost),
            terminated: false,
            truncated,
            info: Info {
                outcome: if truncated {
                    Outcome::Timeout
                } else {
                    Outcome::Running
                },
                reward_terms,
                position: [
                    c.length * crate::math::sin(new_theta),
                    c.length * crate::math::cos(new_theta),
                ],
                targets_reached: 0,
            },
        }
    }

    fn state(&self) -> &[f64] {
        &self.state
    }

    fn set_state(&mut self, state: &[f64], observation: &mut [f32]) -> Result<(), EnvError> {
        if state.len() != 2 {
            return Err(EnvError::StateLength {
                expected: 2,
                got: state.len(),
                names: self.spec.state_names.join(", "),
            });
        }
        if !state.iter().all(|v| v.is_finite()) {
            return Err(EnvError::InvalidState(
                "theta and theta_dot must be finite".into(),
            ));
        }
        self.state = [state[0], state[1]];
        self.observe(observation);
        Ok(())
    }

    fn snapshot(&self) -> serde_json::Value {
        serde_json::json!({"state": self.state, "steps": self.steps})
    }

    fn restore(&mut self, snapshot: &serde_json::Value) -> Result<(), EnvError> {
        #[derive(Deserialize)]
        struct Snapshot {
            state: [f64; 2],
            steps: u32,
        }
        let s: Snapshot = serde_json::from_value(snapshot.clone())
            .map_err(|e| EnvError::Snapshot(e.to_string()))?;
        self.state = s.state;
        self.steps = s.steps;
        Ok(())
    }
}
