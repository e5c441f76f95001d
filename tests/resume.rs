//! A run resumed from a checkpoint continues bit for bit as if it had never stopped:
//! every event after the checkpoint and the final policy are identical.

use farm::algo::{self, Algorithm, Checkpoints, LearnerState, RunConfig, TrainEvent};
use farm::env::EnvKind;
use farm::farm::checkpoint::{self, Checkpoint, CheckpointError};
use std::cell::Cell;
use std::ops::ControlFlow;

const KEY: &str = "0123456789abcdef0123456789abcdef";

fn small(algorithm: Algorithm, env: EnvKind) -> RunConfig {
    let mut config = RunConfig::defaults(algorithm, env);
    config.seed = 5;
    match env {
        EnvKind::Pendulum => {
            config.budget.env_steps = Some(if algorithm == Algorithm::Sac {
                1_400
            } else {
                3_000
            })
        }
        EnvKind::Auv => {
            config.budget.episodes = Some(8);
            config.env = farm::env::EnvConfig::from_value(serde_json::json!({
                "kind": "auv", "difficulty": "hard", "world": {"redraw_every": {"hard": 2}}
            }))
            .unwrap();
            config.ppo.hidden = vec![32, 32];
            config.ppo.rollout = farm::algo::ppo::Rollout::Steps(256);
        }
    }
    config.sac.hidden = vec![32, 32];
    config.sac.batch_size = 32;
    config.sac.learning_starts = 300;
    config.appo.arms = farm::algo::appo::Arms::List(vec![0.1, 0.2, 0.3]);
    config
}

/// Keeps every `every`-th state offered, with the number of events sent before it.
struct KeepAll<'a> {
    sent: &'a Cell<usize>,
    states: Vec<(usize, LearnerState)>,
    every: usize,
    offered: usize,
}

impl Checkpoints for KeepAll<'_> {
    fn due(&mut self) -> bool {
        self.offered += 1;
        self.offered.is_multiple_of(self.every)
    }
    fn save(&mut self, state: LearnerState) -> ControlFlow<()> {
        self.states.push((self.sent.get(), state));
        ControlFlow::Continue(())
    }
}

#[test]
fn a_resumed_run_equals_the_uninterrupted_one() {
    for (algorithm, env) in [
        (Algorithm::Ppo, EnvKind::Pendulum),
        (Algorithm::Appo, EnvKind::Pendulum),
        (Algorithm::Sac, EnvKind::Pendulum),
        (Algorithm::Ppo, EnvKind::Auv),
        (Algorithm::Appo, EnvKind::Auv),
        (Algorithm::Sac, EnvKind::Auv),
    ] {
        let config = small(algorithm, env);
        let sent = Cell::new(0);
        let mut events = Vec::new();
        // SAC can stop at every step: keep every 97th, so that most fall mid-episode.
        let every = if algorithm == Algorithm::Sac { 97 } else { 1 };
        let mut keep = KeepAll {
            sent: &sent,
            states: Vec::new(),
            every,
            offered: 0,
        };
        let outcome = algo::train_resumable(
            &config,
            None,
            &mut |event| {
                events.push(event);
                sent.set(sent.get() + 1);
                ControlFlow::Continue(())
            },
            &mut keep,
        )
        .unwrap();
        let states = keep.states;
        assert!(
            states.len() >= 3,
            "{algorithm:?}/{env:?}: only {} resumable points",
            states.len()
        );
        // The first point, one in the middle and the last, each through the file format.
        for index in [0, states.len() / 2, states.len() - 1] {
            let (before, state) = &states[index];
            if algorithm == Algorithm::Sac && index == states.len() / 2 {
                // SAC stops at any step: this one is inside an episode.
                let steps = state.env_steps();
                let boundary = events[..*before]
                    .iter()
                    .any(|e| matches!(e, TrainEvent::EpisodeFinished(r) if r.env_steps == steps));
                assert!(
                    !boundary && steps > 0,
                    "{env:?}: SAC's point at step {steps} is between episodes"
                );
            }
            let saved = Checkpoint {
                state: state.clone(),
                events: events[..*before].to_vec(),
                wall_seconds: 1.5,
            };
            let read = checkpoint::decode(&checkpoint::encode(KEY, &saved), KEY).unwrap();
            assert!(read == saved, "the checkpoint bytes are exact");
            let state = read.state;
            let mut resumed = Vec::new();
            let resumed_outcome = algo::train_resumable(
                &config,
                Some(state),
                &mut |event| {
                    resumed.push(event);
                    ControlFlow::Continue(())
                },
                &mut algo::NoCheckpoints,
            )
            .unwrap();
            assert!(
                resumed == events[*before..],
                "{algorithm:?}/{env:?}: resumed at event {before} of {}, {} events differ",
                events.len(),
                resumed
                    .iter()
                    .zip(&events[*before..])
                    .filter(|(a, b)| a != b)
                    .count()
                    + resumed.len().abs_diff(events.len() - before)
            );
            assert_eq!(
                resumed_outcome.policy, outcome.policy,
                "{algorithm:?}/{env:?}: final policy"
            );
            assert_eq!(resumed_outcome.eval_steps, outcome.eval_steps);
            assert_eq!(resumed_outcome.env_steps, outcome.env_steps);
        }
        assert!(
            events
                .iter()
                .any(|e| matches!(e, TrainEvent::EpisodeFinished(_))),
            "{algorithm:?}/{env:?} ran episodes"
        );
    }
}

#[test]
fn a_state_of_another_algorithm_or_shape_is_refused() {
    let sent = Cell::new(0);
    let mut keep = KeepAll {
        sent: &sent,
        states: Vec::new(),
        every: 1,
        offered: 0,
    };
    let ppo = small(Algorithm::Ppo, EnvKind::Pendulum);
    algo::train_resumable(&ppo, None, &mut |_| ControlFlow::Continue(()), &mut keep).unwrap();
    let state = keep.states.pop().unwrap().1;
    let sac = small(Algorithm::Sac, EnvKind::Pendulum);
    let refusal = |config: &RunConfig, state: LearnerState| match algo::train_resumable(
        config,
        Some(state),
        &mut |_| ControlFlow::Continue(()),
        &mut algo::NoCheckpoints,
    ) {
        Ok(_) => panic!("a state that does not fit was accepted"),
        Err(e) => e.to_string(),
    };
    let error = refusal(&sac, state.clone());
    assert!(error.contains("holds a ppo run"), "{error}");
    let mut wider = ppo.clone();
    wider.ppo.hidden = vec![128, 128];
    let error = refusal(&wider, state);
    assert!(error.contains("sizes differ"), "{error}");
}

#[test]
fn damaged_or_foreign_checkpoint_bytes_are_refused_with_the_reason() {
    let sent = Cell::new(0);
    let mut keep = KeepAll {
        sent: &sent,
        states: Vec::new(),
        every: 1,
        offered: 0,
    };
    let config = small(Algorithm::Ppo, EnvKind::Pendulum);
    algo::train_resumable(&config, None, &mut |_| ControlFlow::Continue(()), &mut keep).unwrap();
    let saved = Checkpoint {
        state: keep.states[1].1.clone(),
        events: Vec::new(),
        wall_seconds: 0.0,
    };
    let bytes = checkpoint::encode(KEY, &saved);

    assert_eq!(
        checkpoint::decode(b"PK\x03\x04 a zip file", KEY),
        Err(CheckpointError::NotACheckpoint)
    );
    assert!(matches!(
        checkpoint::decode(&bytes[..bytes.len() - 1], KEY),
        Err(CheckpointError::Truncated(_))
    ));
    assert!(matches!(
        checkpoint::decode(&bytes[..20], KEY),
        Err(CheckpointError::Truncated(_))
    ));
    let mut flipped = bytes.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 0x10;
    assert_eq!(
        checkpoint::decode(&flipped, KEY),
        Err(CheckpointError::Corrupt("checksum mismatch".into()))
    );
    let mut future = bytes.clone();
    future[8..12].copy_from_slice(&(checkpoint::FORMAT + 1).to_le_bytes());
    assert_eq!(
        checkpoint::decode(&future, KEY),
        Err(CheckpointError::Format {
            found: checkpoint::FORMAT + 1
        })
    );
    let other = "f".repeat(32);
    assert!(matches!(
        checkpoint::decode(&bytes, &other),
        Err(CheckpointError::OtherJob { .. })
    ));

    // On disk: written atomically, read back, removed; a damaged file reads as an error.
    let dir = std::env::temp_dir().join(format!("farm-ckpt-{}", std::process::id()));
    checkpoint::write(&dir, KEY, &saved).unwrap();
    assert!(checkpoint::read(&dir, KEY).unwrap() == Some(saved));
    std::fs::write(checkpoint::path(&dir, KEY), &bytes[..100]).unwrap();
    assert!(checkpoint::read(&dir, KEY).is_err());
    checkpoint::remove(&dir, KEY).unwrap();
    assert_eq!(checkpoint::read(&dir, KEY), Ok(None));
    checkpoint::remove(&dir, KEY).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}
