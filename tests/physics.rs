//! Vehicle dynamics and the velocity controller (paper Eq. 1–6, docs/DESIGN.md §3).

use farm::env::auv::controller::{ControllerConfig, VelocityController};
use farm::env::auv::vehicle::{State, Vehicle, VehicleParams, rotation};
use nalgebra::Vector3;

const DT: f64 = 0.25;
const SUBSTEPS: u32 = 10;

/// Drives `vehicle` from rest with a constant command for `seconds`; returns the body
/// velocity at every agent step.
fn track(params: VehicleParams, command: [f64; 2], seconds: f64) -> Vec<[f64; 3]> {
    let vehicle = Vehicle::new(params);
    let mut controller = VelocityController::new(ControllerConfig::default());
    let mut state: State = [20.0, 20.0, 0.0, 0.0, 0.0, 0.0];
    let steps = (seconds / DT).round() as usize;
    (0..steps)
        .map(|_| {
            let nu = Vector3::new(state[3], state[4], state[5]);
            let tau = controller.thrust(&vehicle, &nu, command, DT);
            vehicle.integrate(&mut state, &tau, DT, SUBSTEPS);
            [state[3], state[4], state[5]]
        })
        .collect()
}

#[test]
fn zero_command_from_rest_stays_at_rest() {
    let vehicle = Vehicle::new(VehicleParams::BLUEROV2);
    let mut controller = VelocityController::new(ControllerConfig::default());
    let mut state: State = [12.0, 7.0, 0.3, 0.0, 0.0, 0.0];
    for _ in 0..400 {
        let nu = Vector3::new(state[3], state[4], state[5]);
        let tau = controller.thrust(&vehicle, &nu, [0.0, 0.0], DT);
        assert_eq!(tau, Vector3::zeros());
        vehicle.integrate(&mut state, &tau, DT, SUBSTEPS);
    }
    assert_eq!(state, [12.0, 7.0, 0.3, 0.0, 0.0, 0.0]);
}

#[test]
fn bluerov2_tracks_full_speed_within_2_percent_in_5_seconds() {
    let nu = track(VehicleParams::BLUEROV2, [1.0, 0.0], 5.0);
    let [u, v, r] = *nu.last().unwrap();
    assert!((u - 1.0).abs() <= 0.02, "surge {u} after 5 s");
    assert!(
        v.abs() < 1e-9 && r.abs() < 1e-9,
        "straight run drifted: v {v}, r {r}"
    );
}

#[test]
fn bluerov2_tracks_speed_and_max_turn_rate_within_5_percent_in_3_seconds() {
    let nu = track(VehicleParams::BLUEROV2, [1.0, 1.6], 3.0);
    let [u, v, r] = *nu.last().unwrap();
    assert!((u - 1.0).abs() <= 0.05, "surge {u} after 3 s");
    assert!((r - 1.6).abs() <= 0.05 * 1.6, "yaw rate {r} after 3 s");
    assert!(v.abs() <= 0.05, "sway {v} should be held near 0");
}

#[test]
fn bluerov2_settles_without_large_overshoot() {
    let nu = track(VehicleParams::BLUEROV2, [1.0, 1.6], 10.0);
    let peak_u = nu.iter().map(|n| n[0]).fold(0.0, f64::max);
    let peak_r = nu.iter().map(|n| n[2]).fold(0.0, f64::max);
    assert!(peak_u < 1.05, "surge overshoot to {peak_u}");
    assert!(peak_r < 1.6 * 1.05, "yaw-rate overshoot to {peak_r}");
}

#[test]
fn remus100_turn_rate_saturates_near_a_tenth_of_a_radian_per_second() {
    // Steady state of N_r r + N_|r|r r² = −1 N m (the yaw-moment limit):
    // 7.454 r + 23.9 r² = 1  →  r = (−7.454 + √(7.454² + 4·23.9)) / (2·23.9) ≈ 0.1013 rad/s.
    let expected = (-7.454 + (7.454f64.powi(2) + 4.0 * 23.9).sqrt()) / (2.0 * 23.9);
    let nu = track(VehicleParams::REMUS100, [0.0, 1.6], 20.0);
    let r = nu.last().unwrap()[2];
    assert!(
        (r - expected).abs() < 0.01 * expected,
        "turn rate {r}, expected {expected}"
    );
    assert!(r < 0.1 * 1.6, "far below the command");
}

#[test]
fn kinetic_energy_never_increases_without_thrust() {
    for params in [VehicleParams::BLUEROV2, VehicleParams::REMUS100] {
        let vehicle = Vehicle::new(params);
        let mut state: State = [20.0, 20.0, 0.4, 1.2, -0.7, 1.5];
        let initial = vehicle.kinetic_energy(&Vector3::new(state[3], state[4], state[5]));
        let mut energy = initial;
        for _ in 0..2000 {
            // One substep at a time, so every RK4 step is checked.
            vehicle.integrate(&mut state, &Vector3::zeros(), DT / SUBSTEPS as f64, 1);
            let now = vehicle.kinetic_energy(&Vector3::new(state[3], state[4], state[5]));
            assert!(now <= energy, "energy rose from {energy} to {now}");
            energy = now;
        }
        assert!(
            energy < 0.01 * initial,
            "50 s of coasting should bleed the energy, left {energy} of {initial}"
        );
    }
}

#[test]
fn coriolis_matrix_is_skew_symmetric() {
    let vehicle = Vehicle::new(VehicleParams::REMUS100);
    let c = vehicle.coriolis(&Vector3::new(0.8, -0.3, 0.5));
    assert!((c + c.transpose()).norm() < 1e-12);
}

#[test]
fn j_is_a_rotation() {
    for psi in [-3.0, -1.0, 0.0, 0.5, 2.0, 3.1] {
        let j = rotation(psi);
        assert!((j.transpose() * j - nalgebra::Matrix3::identity()).norm() < 1e-12);
        assert!((j.determinant() - 1.0).abs() < 1e-12);
        // Surge along the heading moves the vehicle along (cos ψ, sin ψ).
        let world = j * Vector3::new(1.0, 0.0, 0.0);
        assert!(
            (world[0] - farm::math::cos(psi)).abs() < 1e-12
                && (world[1] - farm::math::sin(psi)).abs() < 1e-12
        );
    }
}

#[test]
fn constant_surge_moves_the_vehicle_along_its_heading() {
    let vehicle = Vehicle::new(VehicleParams::BLUEROV2);
    let psi = 0.7f64;
    let speed = 0.5;
    // The thrust that holds `speed` exactly: τ = D(ν)ν (C(ν)ν = 0 without sway or yaw).
    let tau = vehicle.passive_forces(&Vector3::new(speed, 0.0, 0.0));
    let mut state: State = [10.0, 10.0, psi, speed, 0.0, 0.0];
    vehicle.integrate(&mut state, &tau, 2.0, 80);
    assert!((state[0] - (10.0 + speed * 2.0 * farm::math::cos(psi))).abs() < 1e-9);
    assert!((state[1] - (10.0 + speed * 2.0 * farm::math::sin(psi))).abs() < 1e-9);
    assert!((state[3] - speed).abs() < 1e-12);
}
