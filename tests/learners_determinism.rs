//! A run's results depend only on its config and seed: never on what runs beside it.

use farm::algo::{self, Algorithm, Policy, RunConfig, TrainEvent};
use farm::env::EnvKind;
use farm::nn::{Adam, RunningMeanStd};
use std::ops::ControlFlow;

fn small(algorithm: Algorithm, env: EnvKind) -> RunConfig {
    let mut config = RunConfig::defaults(algorithm, env);
    config.seed = 11;
    match env {
        EnvKind::Pendulum => {
            config.budget.env_steps = Some(if algorithm == Algorithm::Sac {
                1_500
            } else {
                6_000
            })
        }
        EnvKind::Auv => {
            config.budget.episodes = Some(3);
            config.ppo.hidden = vec![32, 32];
            config.ppo.rollout = farm::algo::ppo::Rollout::Steps(256);
        }
    }
    config.sac.hidden = vec![32, 32];
    config.sac.batch_size = 64;
    config.sac.learning_starts = 500;
    config.appo.arms = farm::algo::appo::Arms::List(vec![0.1, 0.2, 0.3]);
    config
}

/// Every event and the final policy of a run.
fn run(config: &RunConfig) -> (Vec<TrainEvent>, Policy) {
    let mut events = Vec::new();
    let outcome = algo::train(config, &mut |event| {
        events.push(event);
        ControlFlow::Continue(())
    })
    .unwrap();
    (events, outcome.policy)
}

#[test]
fn parallel_runs_match_a_run_alone_bit_for_bit() {
    let configs = [
        small(Algorithm::Ppo, EnvKind::Pendulum),
        small(Algorithm::Appo, EnvKind::Pendulum),
        small(Algorithm::Sac, EnvKind::Pendulum),
        small(Algorithm::Appo, EnvKind::Auv),
    ];
    for config in &configs {
        let alone = run(config);
        assert!(
            alone
                .0
                .iter()
                .any(|e| matches!(e, TrainEvent::EpisodeFinished(_)))
        );
        let side_by_side: Vec<_> = std::thread::scope(|scope| {
            let a = scope.spawn(|| run(config));
            let b = scope.spawn(|| run(config));
            vec![a.join().unwrap(), b.join().unwrap()]
        });
        for other in side_by_side {
            assert_eq!(other.0, alone.0, "{:?}: events differ", config.algorithm);
            assert_eq!(
                other.1, alone.1,
                "{:?}: final policies differ",
                config.algorithm
            );
        }
    }
}

#[test]
fn different_seeds_give_different_runs() {
    let a = small(Algorithm::Ppo, EnvKind::Pendulum);
    let mut b = a.clone();
    b.seed += 1;
    assert_ne!(run(&a).1, run(&b).1);
}

#[test]
fn policies_optimisers_and_normalisers_round_trip_through_json_exactly() {
    let (_, policy) = run(&small(Algorithm::Ppo, EnvKind::Pendulum));
    let text = serde_json::to_string(&policy).unwrap();
    assert_eq!(serde_json::from_str::<Policy>(&text).unwrap(), policy);
    let Policy::Gaussian {
        obs_norm: Some(stats),
        ..
    } = &policy
    else {
        panic!("PPO normalises observations")
    };
    let text = serde_json::to_string(stats).unwrap();
    assert_eq!(
        &serde_json::from_str::<RunningMeanStd>(&text).unwrap(),
        stats
    );

    let mut adam = Adam::new(3, 1e-3, 1e-5);
    let mut params = [0.1f32, -0.2, 0.3];
    for k in 0..5 {
        adam.step(&mut params, &[0.01 * k as f32, -0.3, 1e-7]);
    }
    let text = serde_json::to_string(&adam).unwrap();
    let restored: Adam = serde_json::from_str(&text).unwrap();
    assert_eq!(restored, adam);
    // A restored optimiser continues exactly as the original would.
    let (mut p1, mut p2) = (params, params);
    let (mut a1, mut a2) = (adam, restored);
    a1.step(&mut p1, &[0.5, 0.5, 0.5]);
    a2.step(&mut p2, &[0.5, 0.5, 0.5]);
    assert_eq!(p1, p2);
}

#[test]
fn run_configs_name_bad_fields() {
    let err = RunConfig::resolve(&serde_json::json!({"ppo": {"learning_rat": 1}})).unwrap_err();
    assert!(err.to_string().contains("learning_rat"), "{err}");
    let err = RunConfig::resolve(&serde_json::json!({"env": {"sonar": {"beams": 0}}})).unwrap_err();
    assert_eq!(err.path, "env.sonar.beams");
    let err = RunConfig::resolve(&serde_json::json!({"appo": {"arms": "arms7"}})).unwrap_err();
    assert!(err.to_string().contains("unknown arm set `arms7`"), "{err}");
    let err = RunConfig::resolve(&serde_json::json!({"algorithm": "dqn"})).unwrap_err();
    assert_eq!(err.path, "algorithm");
    let err = RunConfig::resolve(&serde_json::json!({"budget": {"episodes": 0}})).unwrap_err();
    assert_eq!(err.path, "budget.episodes");
}

#[test]
fn episode_rollouts_update_after_every_episode() {
    let mut config = RunConfig::defaults(Algorithm::Ppo, EnvKind::Pendulum);
    config.ppo.num_envs = 1;
    config.ppo.rollout = farm::algo::ppo::Rollout::Episode;
    config.budget.env_steps = None;
    config.budget.episodes = Some(4);
    let (events, _) = run(&config);
    let kinds: Vec<&str> = events
        .iter()
        .map(|e| match e {
            TrainEvent::EpisodeFinished(_) => "episode",
            TrainEvent::Update(_) => "update",
            _ => "other",
        })
        .collect();
    assert_eq!(kinds, ["episode", "update"].repeat(4));
}
