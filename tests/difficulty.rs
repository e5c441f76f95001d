//! Layout schedules (easy / medium / hard) and where episodes start.

use farm::env::Env;
use farm::env::auv::world::{Difficulty, FreeSpace, Obstacle, RedrawEvery, clearance};
use farm::env::auv::{AuvConfig, AuvEnv};
use farm::rng::{Purpose, stream};

/// The obstacle layout of each of `episodes` consecutive episodes.
fn layouts(config: AuvConfig, seed: u64, episodes: usize) -> Vec<Vec<Obstacle>> {
    let mut env = AuvEnv::new(config, seed).unwrap();
    let mut rng = stream(seed, Purpose::EnvReset);
    let mut obs = vec![0.0f32; env.spec().observation_dim()];
    (0..episodes)
        .map(|_| {
            env.reset(&mut rng, &mut obs);
            env.obstacles().to_vec()
        })
        .collect()
}

fn change_points(layouts: &[Vec<Obstacle>]) -> Vec<usize> {
    (1..layouts.len())
        .filter(|&i| layouts[i] != layouts[i - 1])
        .collect()
}

fn config(difficulty: Difficulty) -> AuvConfig {
    AuvConfig {
        difficulty,
        ..Default::default()
    }
}

#[test]
fn easy_keeps_one_layout_for_a_hundred_episodes() {
    let all = layouts(config(Difficulty::Easy), 4, 100);
    assert!(change_points(&all).is_empty());
    assert_eq!(all[0].len(), 8);
}

#[test]
fn medium_changes_exactly_every_k_episodes() {
    let all = layouts(config(Difficulty::Medium), 4, 160);
    assert_eq!(change_points(&all), vec![50, 100, 150]);
}

#[test]
fn hard_changes_exactly_every_k_prime_episodes() {
    let all = layouts(config(Difficulty::Hard), 4, 45);
    assert_eq!(change_points(&all), vec![10, 20, 30, 40]);
}

#[test]
fn an_env_set_to_a_schedule_position_sees_the_layout_training_is_on() {
    // An evaluator follows a training env by jumping to its episode, forwards (medium:
    // several layouts skipped at once) and back again; it must see exactly the layout the
    // training env had in that episode.
    let walked = layouts(config(Difficulty::Hard), 4, 75);
    let mut follower = AuvEnv::new(config(Difficulty::Hard), 4).unwrap();
    let mut rng = stream(99, Purpose::Evaluation);
    let mut obs = vec![0.0f32; follower.spec().observation_dim()];
    for episode in [0u64, 3, 47, 48, 74, 12, 12, 31] {
        follower.set_schedule_position(episode);
        follower.reset(&mut rng, &mut obs);
        assert_eq!(follower.schedule_position(), episode);
        assert_eq!(
            follower.obstacles(),
            &walked[episode as usize][..],
            "episode {episode}"
        );
    }
}

#[test]
fn schedules_follow_the_configured_periods() {
    let mut medium = config(Difficulty::Medium);
    medium.world.redraw_every = RedrawEvery { medium: 7, hard: 3 };
    assert_eq!(
        change_points(&layouts(medium.clone(), 1, 22)),
        vec![7, 14, 21]
    );
    let hard = AuvConfig {
        difficulty: Difficulty::Hard,
        ..medium
    };
    assert_eq!(change_points(&layouts(hard, 1, 10)), vec![3, 6, 9]);
}

#[test]
fn starts_and_targets_are_clear_reachable_and_apart() {
    let mut config = config(Difficulty::Hard);
    config.world.targets = 3;
    config.world.obstacles.count = 14;
    let w = config.world.clone();
    let (l_safe, margin) = (config.l_safe, config.world.clearance_margin);
    let mut env = AuvEnv::new(config, 11).unwrap();
    let mut rng = stream(11, Purpose::EnvReset);
    let mut obs = vec![0.0f32; env.spec().observation_dim()];
    let mut free = FreeSpace::default();
    for _ in 0..200 {
        env.reset(&mut rng, &mut obs);
        let obstacles = env.obstacles();
        for (i, a) in obstacles.iter().enumerate() {
            for b in &obstacles[i + 1..] {
                let d = ((a.center[0] - b.center[0]).powi(2) + (a.center[1] - b.center[1]).powi(2))
                    .sqrt();
                assert!(
                    d >= a.radius + b.radius + w.obstacles.gap - 1e-9,
                    "obstacles too close"
                );
            }
        }
        free.rebuild(obstacles, [w.width, w.height], l_safe, w.grid_resolution);
        let layout = env.episode_layout();
        let start = [layout.start[0], layout.start[1]];
        let component = free.component_at(start);
        assert_ne!(component, 0);
        assert!(clearance(start, obstacles, [w.width, w.height]) >= l_safe + margin);
        assert!(
            env.beam_readings().iter().all(|&b| b >= l_safe),
            "no collision at the start"
        );
        let mut previous = start;
        for target in &layout.targets {
            assert!(clearance(*target, obstacles, [w.width, w.height]) >= l_safe + margin);
            assert_eq!(
                free.component_at(*target),
                component,
                "target reachable from the start"
            );
            let d = ((target[0] - previous[0]).powi(2) + (target[1] - previous[1]).powi(2)).sqrt();
            assert!(d >= w.min_target_distance);
            previous = *target;
        }
    }
}

#[test]
fn free_space_splits_at_a_wall_of_obstacles() {
    // A row of touching discs across the site at y = 20 cuts it in two.
    let obstacles: Vec<Obstacle> = (0..11)
        .map(|i| Obstacle {
            center: [i as f64 * 4.0, 20.0],
            radius: 2.0,
        })
        .collect();
    let mut free = FreeSpace::default();
    free.rebuild(&obstacles, [40.0, 40.0], 1.6, 0.25);
    let (south, north) = (
        free.component_at([20.0, 5.0]),
        free.component_at([20.0, 35.0]),
    );
    assert!(south != 0 && north != 0);
    assert_ne!(south, north);
    assert_eq!(free.component_at([2.0, 20.0]), 0, "inside an obstacle");
}

/// With `medium_obstacles`/`hard_obstacles` set, the difficulty changes the obstacles
/// themselves (count and size), not only how often they are re-drawn; unset, every
/// difficulty draws the easy obstacles and the stored config has no such field, so jobs
/// made before it keep their keys.
#[test]
fn a_difficulty_with_obstacles_of_its_own_draws_them() {
    use farm::env::auv::world::ObstacleConfig;
    let mut with_own = config(Difficulty::Hard);
    with_own.world.medium_obstacles = Some(ObstacleConfig {
        count: 12,
        ..ObstacleConfig::default()
    });
    with_own.world.hard_obstacles = Some(ObstacleConfig {
        count: 16,
        radius_min: 1.5,
        radius_max: 3.0,
        gap: 1.0,
    });
    with_own.validate().unwrap();
    let hard = layouts(with_own.clone(), 4, 25);
    assert!(hard.iter().all(|l| l.len() == 16), "{:?}", hard[0].len());
    assert!(
        hard.iter()
            .flatten()
            .all(|o| (1.5..=3.0).contains(&o.radius))
    );
    assert_eq!(change_points(&hard), vec![10, 20]);
    let medium = layouts(
        AuvConfig {
            difficulty: Difficulty::Medium,
            ..with_own.clone()
        },
        4,
        1,
    );
    assert_eq!(medium[0].len(), 12);
    let easy = layouts(
        AuvConfig {
            difficulty: Difficulty::Easy,
            ..with_own
        },
        4,
        1,
    );
    assert_eq!(easy[0].len(), 8);
    let stored = serde_json::to_value(config(Difficulty::Hard)).unwrap();
    assert!(stored["world"].get("hard_obstacles").is_none(), "{stored}");
}

#[test]
fn obstacles_of_a_difficulty_that_cannot_fit_are_refused_by_name() {
    use farm::env::auv::world::ObstacleConfig;
    let mut crowded = config(Difficulty::Hard);
    crowded.world.hard_obstacles = Some(ObstacleConfig {
        count: 200,
        ..ObstacleConfig::default()
    });
    let error = crowded.validate().unwrap_err().to_string();
    assert!(error.contains("world.hard_obstacles"), "{error}");
}
