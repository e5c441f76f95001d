//! Pendulum-v1 against Gymnasium's formulas.
//!
//! Expected values were computed by a straight Python transcription of
//! `gymnasium/envs/classic_control/pendulum.py` (`step` and `angle_normalize`) using the
//! `math` module in f64, e.g. `step(1.0, 0.5, 1.5) -> (1.0678051619302962, 1.3561032386059226, -1.02725)`.

use farm::env::pendulum::{Pendulum, PendulumConfig};
use farm::env::{Env, Outcome};
use farm::rng::{Purpose, stream};

fn pendulum() -> Pendulum {
    Pendulum::new(PendulumConfig::default()).unwrap()
}

fn step_from(theta: f64, theta_dot: f64, torque: f32) -> ([f64; 2], f64, [f32; 3]) {
    let mut env = pendulum();
    let mut obs = [0.0f32; 3];
    env.set_state(&[theta, theta_dot], &mut obs).unwrap();
    let step = env.step(&[torque], &mut obs);
    ([env.state()[0], env.state()[1]], step.reward, obs)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

#[test]
fn one_step_matches_gymnasium() {
    let ([theta, theta_dot], reward, obs) = step_from(1.0, 0.5, 1.5);
    assert!(close(theta, 1.0678051619302962), "{theta}");
    assert!(close(theta_dot, 1.3561032386059226), "{theta_dot}");
    assert!(close(reward, -1.02725), "{reward}");
    assert_eq!(
        obs,
        [
            farm::math::cos(theta) as f32,
            farm::math::sin(theta) as f32,
            theta_dot as f32
        ]
    );
}

#[test]
fn speed_is_clipped_at_eight() {
    let ([theta, theta_dot], reward, _) = step_from(std::f64::consts::FRAC_PI_2, 7.9, 2.0);
    assert_eq!(theta_dot, 8.0);
    assert!(close(theta, 1.9707963267948965), "{theta}");
    assert!(close(reward, -8.71240110027234), "{reward}");

    let ([theta, theta_dot], reward, _) = step_from(-2.5, -7.95, -2.0);
    assert_eq!(theta_dot, -8.0);
    assert!(close(theta, -2.9), "{theta}");
    assert!(close(reward, -12.574250000000001), "{reward}");
}

#[test]
fn torque_is_clipped_and_the_cost_uses_the_normalised_angle() {
    // θ = 4 rad normalises to 4 − 2π; the torque 5 is clipped to 2 before the cost.
    let ([theta, theta_dot], reward, _) = step_from(4.0, -3.0, 5.0);
    assert!(close(theta, 3.8366199064259527), "{theta}");
    assert!(close(theta_dot, -3.267601871480946), "{theta_dot}");
    assert!(close(reward, -6.116935146920741), "{reward}");
}

#[test]
fn several_steps_in_a_row_match_gymnasium() {
    let mut env = pendulum();
    let mut obs = [0.0f32; 3];
    env.set_state(&[0.3, -0.2], &mut obs).unwrap();
    let expected = [
        (
            0.30483200774980024,
            0.09664015499600465,
            -0.0942499999999999,
        ),
        (0.313419000452479, 0.17173985405357528, -0.09485648490453938),
        (0.348567726005409, 0.7029745110586, -0.1051809275916654),
    ];
    for (torque, (theta, theta_dot, reward)) in [0.5, -1.0, 2.0].into_iter().zip(expected) {
        let step = env.step(&[torque], &mut obs);
        assert!(close(env.state()[0], theta) && close(env.state()[1], theta_dot));
        assert!(close(step.reward, reward));
    }
}

#[test]
fn reset_draws_from_gymnasiums_ranges() {
    let mut env = pendulum();
    let mut rng = stream(3, Purpose::EnvReset);
    let mut obs = [0.0f32; 3];
    for _ in 0..1000 {
        env.reset(&mut rng, &mut obs);
        let [theta, theta_dot] = [env.state()[0], env.state()[1]];
        assert!((-std::f64::consts::PI..=std::f64::consts::PI).contains(&theta));
        assert!((-1.0..=1.0).contains(&theta_dot));
        assert_eq!(obs[2], theta_dot as f32);
    }
}

#[test]
fn episodes_are_truncated_after_200_steps() {
    let mut env = pendulum();
    let mut obs = [0.0f32; 3];
    env.reset(&mut stream(0, Purpose::EnvReset), &mut obs);
    for i in 1..=200 {
        let step = env.step(&[0.0], &mut obs);
        assert!(!step.terminated, "Pendulum never terminates");
        assert_eq!(step.truncated, i == 200, "step {i}");
        assert_eq!(step.info.outcome == Outcome::Timeout, i == 200);
    }
}

#[test]
fn set_state_rejects_the_wrong_length() {
    let mut env = pendulum();
    let err = env.set_state(&[1.0], &mut [0.0; 3]).unwrap_err();
    assert!(err.to_string().contains("theta, theta_dot"), "{err}");
}
