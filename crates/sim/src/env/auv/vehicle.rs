//! The 3-DOF Fossen model of the vehicle, paper Eq. (1)–(6).
//!
//! State: pose η = [x, y, ψ] in the world frame and body velocity ν = [u, v, r]
//! (surge, sway, yaw rate). The model is
//!
//! ```text
//! η̇ = J(ψ) ν                                  (Eq. 1, J of Eq. 3)
//! M ν̇ + C(ν) ν + D(ν) ν + G = τ               (Eq. 2), G = 0 in the horizontal plane
//! ```
//!
//! with, for a vehicle whose centre of gravity is at the body origin (Fossen 2011,
//! §6.4–6.5; the hydrodynamic derivatives X_u̇, Y_v̇, N_ṙ, X_u, … are negative):
//!
//! ```text
//! M    = M_RB + M_A = diag(m − X_u̇, m − Y_v̇, I_z − N_ṙ)
//! C_RB = [[0, 0, −m v], [0, 0, m u], [m v, −m u, 0]]
//! C_A  = [[0, 0, Y_v̇ v], [0, 0, −X_u̇ u], [−Y_v̇ v, X_u̇ u, 0]]
//! D(ν) = −diag(X_u + X_|u|u |u|, Y_v + Y_|v|v |v|, N_r + N_|r|r |r|)
//! ```
//!
//! C = C_RB + C_A is skew-symmetric, so it moves energy between axes but never adds
//! any: with τ = 0 the kinetic energy ½ νᵀMν can only fall (through D). The paper's
//! Eq. (4)–(5) is one explicit Euler step; with Δt = 0.25 s that diverges for these light
//! vehicles, so [`Vehicle::integrate`] holds τ over the step and integrates with RK4
//! substeps.

use crate::config::{ConfigError, check_positive};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Hydrodynamic and actuator parameters of a vehicle (SI units, Fossen's sign convention).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Mass m (kg).
    pub mass: f64,
    /// Yaw moment of inertia I_z (kg m²).
    pub inertia_z: f64,
    /// Added mass in surge X_u̇ (kg, ≤ 0).
    pub x_udot: f64,
    /// Added mass in sway Y_v̇ (kg, ≤ 0).
    pub y_vdot: f64,
    /// Added inertia in yaw N_ṙ (kg m², ≤ 0).
    pub n_rdot: f64,
    /// Linear surge damping X_u (kg/s, ≤ 0).
    pub x_u: f64,
    /// Linear sway damping Y_v (kg/s, ≤ 0).
    pub y_v: f64,
    /// Linear yaw damping N_r (kg m²/s, ≤ 0).
    pub n_r: f64,
    /// Quadratic surge damping X_|u|u (kg/m, ≤ 0).
    pub x_uu: f64,
    /// Quadratic sway damping Y_|v|v (kg/m, ≤ 0).
    pub y_vv: f64,
    /// Quadratic yaw damping N_|r|r (kg m², ≤ 0).
    pub n_rr: f64,
    /// Actuator limits |τ| ≤ tau_max: surge force (N), sway force (N), yaw moment (N m).
    /// A zero sway limit models an under-actuated torpedo.
    pub tau_max: [f64; 3],
}

impl VehicleParams {
    /// BlueROV2 Heavy (published identification; the default vehicle, as it can turn at
    /// the paper's 1.6 rad/s).
    pub const BLUEROV2: VehicleParams = VehicleParams {
        mass: 11.5,
        inertia_z: 0.245,
        x_udot: -7.57,
        y_vdot: -7.57,
        n_rdot: -0.12,
        x_u: -4.03,
        y_v: -6.22,
        n_r: -0.07,
        x_uu: -18.18,
        y_vv: -21.66,
        n_rr: -1.55,
        tau_max: [56.6, 56.6, 7.56],
    };

    /// REMUS 100 (Fossen's derivation). Its ≈ 1 N m yaw moment saturates the turn rate
    /// near 0.1 rad/s, far below the paper's ω_max; it has no sway actuator. This 3-DOF
    /// model has no fin or body lift, so under way the Munk moment (X_u̇ − Y_v̇)·u·v is
    /// unopposed and the hull is directionally unstable: at 1 m/s a full-rudder command
    /// settles near 0.47 rad/s rather than 0.1.
    pub const REMUS100: VehicleParams = VehicleParams {
        mass: 31.03,
        inertia_z: 4.028,
        x_udot: -0.839,
        y_vdot: -29.44,
        n_rdot: -3.426,
        x_u: -1.593,
        y_v: -3.023,
        n_r: -7.454,
        x_uu: -6.11,
        y_vv: -187.0,
        n_rr: -23.9,
        tau_max: [80.0, 0.0, 1.0],
    };

    /// Rejects non-physical parameters, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_positive("mass", self.mass)?;
        check_positive("inertia_z", self.inertia_z)?;
        let non_positive = [
            ("x_udot", self.x_udot),
            ("y_vdot", self.y_vdot),
            ("n_rdot", self.n_rdot),
            ("x_u", self.x_u),
            ("y_v", self.y_v),
            ("n_r", self.n_r),
            ("x_uu", self.x_uu),
            ("y_vv", self.y_vv),
            ("n_rr", self.n_rr),
        ];
        for (name, value) in non_positive {
            if !(value.is_finite() && value <= 0.0) {
                return Err(ConfigError::new(
                    name,
                    format!("must be ≤ 0 (Fossen's sign convention), got {value}"),
                ));
            }
        }
        for (i, &limit) in self.tau_max.iter().enumerate() {
            if !(limit.is_finite() && limit >= 0.0) {
                return Err(ConfigError::new(
                    format!("tau_max[{i}]"),
                    format!("must be ≥ 0, got {limit}"),
                ));
            }
        }
        Ok(())
    }
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams::BLUEROV2
    }
}

/// Which vehicle to simulate: a preset name, or `{"custom": {…}}` whose missing fields
/// are BlueROV2's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum VehicleChoice {
    /// BlueROV2 Heavy.
    #[default]
    Bluerov2,
    /// REMUS 100.
    Remus100,
    /// User-supplied parameters.
    Custom(VehicleParams),
}

impl VehicleChoice {
    /// The parameters this choice stands for.
    pub fn params(&self) -> VehicleParams {
        match self {
            VehicleChoice::Bluerov2 => VehicleParams::BLUEROV2,
            VehicleChoice::Remus100 => VehicleParams::REMUS100,
            VehicleChoice::Custom(params) => *params,
        }
    }
}

/// The vehicle model with its matrices precomputed.
#[derive(Debug, Clone)]
pub struct Vehicle {
    params: VehicleParams,
    mass_matrix: Matrix3<f64>,
    mass_matrix_inv: Matrix3<f64>,
}

/// Full state [x, y, ψ, u, v, r].
pub type State = [f64; 6];

impl Vehicle {
    /// A vehicle with `params`, which must already be valid.
    pub fn new(params: VehicleParams) -> Self {
        let mass_matrix = Matrix3::from_diagonal(&Vector3::new(
            params.mass - params.x_udot,
            params.mass - params.y_vdot,
            params.inertia_z - params.n_rdot,
        ));
        let mass_matrix_inv = mass_matrix
            .try_inverse()
            .expect("validated parameters give a positive diagonal M");
        Vehicle {
            params,
            mass_matrix,
            mass_matrix_inv,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// M = M_RB + M_A.
    pub fn mass_matrix(&self) -> &Matrix3<f64> {
        &self.mass_matrix
    }

    /// C(ν) = C_RB(ν) + C_A(ν), Fossen's 3-DOF form.
    pub fn coriolis(&self, nu: &Vector3<f64>) -> Matrix3<f64> {
        let p = &self.params;
        let (u, v) = (nu[0], nu[1]);
        let c_rb = Matrix3::new(
            0.0,
            0.0,
            -p.mass * v, //
            0.0,
            0.0,
            p.mass * u, //
            p.mass * v,
            -p.mass * u,
            0.0,
        );
        let c_a = Matrix3::new(
            0.0,
            0.0,
            p.y_vdot * v, //
            0.0,
            0.0,
            -p.x_udot * u, //
            -p.y_vdot * v,
            p.x_udot * u,
            0.0,
        );
        c_rb + c_a
    }

    /// D(ν), linear plus quadratic damping (positive definite).
    pub fn damping(&self, nu: &Vector3<f64>) -> Matrix3<f64> {
        let p = &self.params;
        Matrix3::from_diagonal(&Vector3::new(
            -(p.x_u + p.x_uu * nu[0].abs()),
            -(p.y_v + p.y_vv * nu[1].abs()),
            -(p.n_r + p.n_rr * nu[2].abs()),
        ))
    }

    /// C(ν)ν + D(ν)ν: the force the fluid and the rigid body's own motion demand.
    pub fn passive_forces(&self, nu: &Vector3<f64>) -> Vector3<f64> {
        (self.coriolis(nu) + self.damping(nu)) * nu
    }

    /// ν̇ = M⁻¹ (τ − C(ν)ν − D(ν)ν), Eq. (5)–(6) with G = 0.
    pub fn acceleration(&self, nu: &Vector3<f64>, tau: &Vector3<f64>) -> Vector3<f64> {
        self.mass_matrix_inv * (tau - self.passive_forces(nu))
    }

    /// Kinetic energy ½ νᵀ M ν (J).
    pub fn kinetic_energy(&self, nu: &Vector3<f64>) -> f64 {
        0.5 * nu.dot(&(self.mass_matrix * nu))
    }

    /// Advances `state` by `dt` with τ held constant, using `substeps` RK4 steps.
    pub fn integrate(&self, state: &mut State, tau: &Vector3<f64>, dt: f64, substeps: u32) {
        let h = dt / substeps as f64;
        for _ in 0..substeps {
            let k1 = self.derivative(state, tau);
            let k2 = self.derivative(&offset(state, &k1, 0.5 * h), tau);
            let k3 = self.derivative(&offset(state, &k2, 0.5 * h), tau);
            let k4 = self.derivative(&offset(state, &k3, h), tau);
            for i in 0..6 {
                state[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }

    fn derivative(&self, state: &State, tau: &Vector3<f64>) -> State {
        let nu = Vector3::new(state[3], state[4], state[5]);
        let eta_dot = rotation(state[2]) * nu;
        let nu_dot = self.acceleration(&nu, tau);
        [
            eta_dot[0], eta_dot[1], eta_dot[2], nu_dot[0], nu_dot[1], nu_dot[2],
        ]
    }
}

/// J(ψ) of Eq. (3): body-frame velocity to world-frame pose rate.
pub fn rotation(psi: f64) -> Matrix3<f64> {
    let (s, c) = crate::math::sin_cos(psi);
    Matrix3::new(
        c, -s, 0.0, //
        s, c, 0.0, //
        0.0, 0.0, 1.0,
    )
}

fn offset(state: &State, slope: &State, h: f64) -> State {
    std::array::from_fn(|i| state[i] + h * slope[i])
}
