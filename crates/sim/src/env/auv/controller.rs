//! The velocity controller that turns the agent's command [v, ω] into thrust τ.
//!
//! The paper's action is a velocity command (Eq. 12), not a force, so a low-level
//! controller sits between the agent and the dynamics. It is an inverse-dynamics PI law
//! on the body velocity, with desired ν_d = [v, 0, ω] (no sway command):
//!
//! ```text
//! e = ν_d − ν
//! τ = C(ν)ν + D(ν)ν + M (K_p e + K_i ∫e dt)      then clipped to ±τ_max per axis
//! ```
//!
//! The feed-forward term cancels the model, so without saturation the error obeys
//! ė = −K_p e − K_i ∫e. τ is computed once per agent step and held for Δt (a zero-order
//! hold, as a real thruster command would be). The integral is frozen on an axis while it
//! saturates (conditional integration), so it does not wind up during long turns of an
//! under-actuated vehicle.

use super::vehicle::Vehicle;
use crate::config::{ConfigError, check_range};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Gains of the PI velocity controller, per axis (surge, sway, yaw).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// Proportional gains K_p (1/s). With Δt = 0.25 s, K_p·Δt must stay below 2 for the
    /// held command to be stable; 4/s brings a BlueROV2 to [1 m/s, 1.6 rad/s] within
    /// 1 % in 3 s with about 1 % overshoot.
    pub kp: [f64; 3],
    /// Integral gains K_i (1/s²). The feed-forward cancels the model exactly, so the
    /// integral only has to absorb what the zero-order hold misses; larger values
    /// overshoot (K_i = 0.5 overshoots the turn rate by 5 %).
    pub ki: [f64; 3],
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            kp: [4.0, 4.0, 4.0],
            ki: [0.1, 0.1, 0.1],
        }
    }
}

impl ControllerConfig {
    /// Rejects negative or unstable gains for the step `dt`.
    pub fn validate(&self, dt: f64) -> Result<(), ConfigError> {
        for i in 0..3 {
            check_range(&format!("kp[{i}]"), self.kp[i], 0.0, 2.0 / dt)?;
            check_range(&format!("ki[{i}]"), self.ki[i], 0.0, 1.0 / (dt * dt))?;
        }
        Ok(())
    }
}

/// The controller's state: the error integral.
#[derive(Debug, Clone, Default)]
pub struct VelocityController {
    config: ControllerConfig,
    integral: Vector3<f64>,
}

impl VelocityController {
    /// The integral term's state (a checkpoint's part of the controller).
    pub fn integral(&self) -> [f64; 3] {
        [self.integral[0], self.integral[1], self.integral[2]]
    }

    /// Restores [`VelocityController::integral`].
    pub fn set_integral(&mut self, integral: [f64; 3]) {
        self.integral = Vector3::new(integral[0], integral[1], integral[2]);
    }

    /// A controller with zero integral.
    pub fn new(config: ControllerConfig) -> Self {
        VelocityController {
            config,
            integral: Vector3::zeros(),
        }
    }

    /// Forgets the integral (at episode start).
    pub fn reset(&mut self) {
        self.integral = Vector3::zeros();
    }

    /// The thrust to hold for the next `dt` seconds to track `command` = [v, ω].
    pub fn thrust(
        &mut self,
        vehicle: &Vehicle,
        nu: &Vector3<f64>,
        command: [f64; 2],
        dt: f64,
    ) -> Vector3<f64> {
        let desired = Vector3::new(command[0], 0.0, command[1]);
        let error = desired - nu;
        let kp = Vector3::from(self.config.kp);
        let ki = Vector3::from(self.config.ki);
        let feedback = kp.component_mul(&error) + ki.component_mul(&self.integral);
        let unclipped = vehicle.passive_forces(nu) + vehicle.mass_matrix() * feedback;
        let limits = vehicle.params().tau_max;
        let mut tau = Vector3::zeros();
        for i in 0..3 {
            tau[i] = unclipped[i].clamp(-limits[i], limits[i]);
            if tau[i] == unclipped[i] {
                self.integral[i] += error[i] * dt;
            }
        }
        tau
    }
}
