//! The sonar equation (paper Eq. 7–9) and the ray casts behind the beams.
//!
//! Expected ranges were computed independently in Python: the same formulas, and a
//! 200-step bisection of EM(d) ≥ 0 on [1e-3, 1e4].

use farm::env::Env;
use farm::env::auv::sonar::{
    NoiseConfig, SonarConfig, ray_circle, ray_walls, stojanovic_noise_db, thorp_attenuation,
};
use farm::env::auv::world::{EpisodeLayout, Obstacle};
use farm::env::auv::{AuvConfig, AuvEnv};
use std::f64::consts::SQRT_2;

#[test]
fn default_sonar_reaches_about_fifteen_metres() {
    let sonar = SonarConfig::default();
    assert!((thorp_attenuation(200.0) - 51.022294302222946).abs() < 1e-9);
    assert!((sonar.noise_level_db() - 71.40763432012899).abs() < 1e-9);
    assert!(
        (sonar.detection_range() - 15.014327039099735).abs() < 1e-9,
        "{}",
        sonar.detection_range()
    );
    // At r_m the echo margin is zero: the definition of Eq. (9).
    assert!(sonar.echo_margin_db(sonar.detection_range()).abs() < 1e-9);
}

#[test]
fn a_second_hand_computed_set() {
    // f = 100 kHz: a(100) = 0.11·10⁴/10001 + 44·10⁴/14100 + 2.75 + 0.003 = 34.06866… dB/km.
    // EM = 150 − 2 TL − 10 − 60 + 10 − 10 = 80 − 2 TL, so r_m solves 20 log d + 0.0340687 d = 40.
    let sonar = SonarConfig {
        frequency_khz: 100.0,
        source_level_db: 150.0,
        target_strength_db: -10.0,
        directivity_index_db: 10.0,
        detection_threshold_db: 10.0,
        noise: NoiseConfig {
            level_db: Some(60.0),
            ..NoiseConfig::default()
        },
        ..SonarConfig::default()
    };
    assert!((sonar.attenuation_db_per_km() - 34.068662759965136).abs() < 1e-9);
    assert!(
        (sonar.detection_range() - 74.62459563953861).abs() < 1e-9,
        "{}",
        sonar.detection_range()
    );
}

#[test]
// The platform's libm as an independent reference, compared to 1e-12.
#[allow(clippy::disallowed_methods)]
fn stojanovic_noise_is_a_power_sum() {
    // At 1 kHz the four terms are 17, 40 + 0 + 0 − 60 log 1.03, 50 + 7.5√5 − 40 log 1.4, −15.
    let lg = f64::log10;
    let parts = [
        17.0,
        40.0 - 60.0 * lg(1.03),
        50.0 + 7.5 * 5f64.sqrt() - 40.0 * lg(1.4),
        -15.0,
    ];
    let expected = 10.0 * lg(parts.iter().map(|p| 10f64.powf(p / 10.0)).sum::<f64>());
    assert!((stojanovic_noise_db(1.0, 0.5, 5.0) - expected).abs() < 1e-12);
}

#[test]
fn echo_margin_decreases_with_distance() {
    let sonar = SonarConfig::default();
    let mut previous = f64::INFINITY;
    for i in 1..10_000 {
        let em = sonar.echo_margin_db(i as f64 * 0.01);
        assert!(em < previous);
        previous = em;
    }
}

#[test]
fn ray_hits_a_circle_head_on() {
    assert_eq!(
        ray_circle([0.0, 0.0], [1.0, 0.0], [10.0, 0.0], 2.0),
        Some(8.0)
    );
    let d = [1.0 / SQRT_2, 1.0 / SQRT_2];
    let t = ray_circle([0.0, 0.0], d, [10.0, 10.0], 1.0).unwrap();
    assert!((t - (200f64.sqrt() - 1.0)).abs() < 1e-12);
}

#[test]
fn tangent_ray_touches_and_a_hair_further_misses() {
    assert_eq!(
        ray_circle([0.0, 0.0], [1.0, 0.0], [5.0, 2.0], 2.0),
        Some(5.0)
    );
    assert_eq!(
        ray_circle([0.0, 0.0], [1.0, 0.0], [5.0, 2.0 + 1e-9], 2.0),
        None
    );
}

#[test]
fn circle_behind_the_ray_is_not_seen() {
    assert_eq!(ray_circle([0.0, 0.0], [1.0, 0.0], [-10.0, 0.0], 2.0), None);
}

#[test]
fn ray_from_inside_a_circle_reads_zero() {
    assert_eq!(
        ray_circle([10.5, 0.0], [1.0, 0.0], [10.0, 0.0], 2.0),
        Some(0.0)
    );
    assert_eq!(
        ray_circle([12.0, 0.0], [-1.0, 0.0], [10.0, 0.0], 2.0),
        Some(0.0),
        "on the surface"
    );
}

#[test]
fn walls_and_corners() {
    let size = [40.0, 40.0];
    assert_eq!(ray_walls([10.0, 10.0], [1.0, 0.0], size), 30.0);
    assert_eq!(ray_walls([10.0, 10.0], [0.0, -1.0], size), 10.0);
    let t = ray_walls([30.0, 30.0], [1.0 / SQRT_2, 1.0 / SQRT_2], size);
    assert!((t - 10.0 * SQRT_2).abs() < 1e-12, "into the corner: {t}");
    let t = ray_walls([30.0, 35.0], [1.0 / SQRT_2, 1.0 / SQRT_2], size);
    assert!(
        (t - 5.0 * SQRT_2).abs() < 1e-12,
        "the nearer wall wins: {t}"
    );
    assert_eq!(
        ray_walls([-1.0, 10.0], [1.0, 0.0], size),
        0.0,
        "outside the site"
    );
}

#[test]
fn beams_read_the_nearest_hit_capped_at_the_range() {
    let mut env = AuvEnv::new(AuvConfig::default(), 0).unwrap();
    let obstacle = Obstacle {
        center: [26.0, 20.0],
        radius: 2.0,
    };
    let episode = EpisodeLayout {
        start: [20.0, 20.0, 0.0],
        targets: vec![[20.0, 5.0]],
    };
    let mut obs = vec![0.0f32; env.spec().observation_dim()];
    env.start_scenario(&[obstacle], &episode, &mut obs);
    let readings = env.beam_readings();
    let r_m = env.detection_range();
    // 32 beams, 11.25° apart, beam 0 dead ahead (+x), beam 8 to port (+y).
    assert!(
        (readings[0] - 4.0).abs() < 1e-12,
        "obstacle ahead: {}",
        readings[0]
    );
    assert!(
        (readings[16] - r_m).abs() < 1e-12,
        "20 m of water astern, capped at r_m"
    );
    assert!((readings[8] - r_m).abs() < 1e-12, "20 m of water to port");
    assert_eq!(obs[0], (4.0 / r_m) as f32, "beams are normalised by r_m");

    // Close to the south wall, the starboard beam reads the wall distance.
    env.set_state(&[20.0, 3.0, 0.0], &mut obs).unwrap();
    assert!(
        (env.beam_readings()[24] - 3.0).abs() < 1e-12,
        "{}",
        env.beam_readings()[24]
    );
}
