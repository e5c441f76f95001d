//! A fake learner with a known optimum, for testing searches and the machinery around
//! them (docs/SEARCH.md, "A learner with a known answer").
//!
//! It trains nothing and steps no env. Episode t (0-based) of a run returns a fixed
//! learning curve of its hyperparameters plus seeded noise:
//!
//! ```text
//! plateau(x, y) = PEAK − SCALE · ((x − X_OPT)² + (y − Y_OPT)²)
//! return_t      = plateau · (1 − (1 − rate)^(t+1))  +  noise · N(0, 1)
//! ```
//!
//! so the best config is known (x = X_OPT, y = Y_OPT, and any rate given a budget long
//! enough), and `rate` makes the trap successive halving is known for: a fast learner
//! with a low plateau leads a slow one with a high plateau at small budgets. An episode
//! succeeds (outcome `goal`) with probability `clamp(curve / PEAK, 0, 1)`, so the success
//! metric has the same optimum. Each episode lasts the env's `max_episode_steps` steps,
//! so budgets in env steps work too.
//!
//! Everything else is a real learner's: the same entry point, events, checkpoints at
//! every episode boundary that continue bit for bit, budgets, a stop at the sink's
//! request, and a final policy (a zero linear Gaussian actor, which acts with the env's
//! mid-range action). A search over it runs in milliseconds per trial.

use super::{
    Checkpoints, EpisodeRecord, EventSink, LearnerState, Policy, RunConfig, TrainError, TrainEvent,
    TrainOutcome,
};
use crate::config::ConfigError;
use crate::env::{MAX_REWARD_TERMS, Outcome};
use crate::nn::mlp::standard_normal;
use crate::nn::{Activation, Mlp};
use crate::rng::{Purpose, substream};
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// The best plateau, reached at (X_OPT, Y_OPT).
pub const PEAK: f64 = 100.0;
/// How fast the plateau falls away from the optimum, per squared unit of distance.
pub const SCALE: f64 = 100.0;
/// The optimum's `x`.
pub const X_OPT: f64 = 0.3;
/// The optimum's `y`.
pub const Y_OPT: f64 = -0.2;

/// The fake learner's hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SyntheticConfig {
    /// The plateau's first coordinate (best at [`X_OPT`]).
    pub x: f64,
    /// The plateau's second coordinate (best at [`Y_OPT`]).
    pub y: f64,
    /// The fraction of the gap to the plateau closed per episode, in (0, 1].
    pub rate: f64,
    /// The standard deviation of each episode's noise (0: the noiseless curve).
    pub noise: f64,
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        SyntheticConfig {
            x: 0.0,
            y: 0.0,
            rate: 0.01,
            noise: 5.0,
        }
    }
}

impl SyntheticConfig {
    /// Rejects values the curve is not defined for, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, value) in [("x", self.x), ("y", self.y)] {
            if !value.is_finite() {
                return Err(ConfigError::new(name, "must be a finite number"));
            }
        }
        if !(self.rate > 0.0 && self.rate <= 1.0) {
            return Err(ConfigError::new("rate", "must be in (0, 1]"));
        }
        if !(self.noise >= 0.0 && self.noise.is_finite()) {
            return Err(ConfigError::new("noise", "must be finite and at least 0"));
        }
        Ok(())
    }

    /// The return the curve approaches.
    pub fn plateau(&self) -> f64 {
        PEAK - SCALE * ((self.x - X_OPT).powi(2) + (self.y - Y_OPT).powi(2))
    }

    /// The noiseless return of episode `index` (0-based).
    pub fn curve(&self, index: u64) -> f64 {
        let remaining = crate::math::powf(1.0 - self.rate, (index + 1) as f64);
        self.plateau() * (1.0 - remaining)
    }
}

/// Where a synthetic run is: between two episodes, all it needs is how far it got (each
/// episode's noise comes from a sub-stream of its own index).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SyntheticState {
    /// Episodes finished.
    pub episodes: u64,
    /// Env steps "taken": episodes × the episode length.
    pub env_steps: u64,
}

/// Runs `run` (whose algorithm is `synthetic`) from `resume` or from the start.
pub fn train(
    run: &RunConfig,
    resume: Option<SyntheticState>,
    sink: &mut EventSink<'_>,
    checkpoints: &mut dyn Checkpoints,
) -> Result<TrainOutcome, TrainError> {
    let config = &run.synthetic;
    let spec = run.env.build(run.seed)?.spec().clone();
    let length = spec.max_episode_steps;
    let mut state = resume.unwrap_or(SyntheticState {
        episodes: 0,
        env_steps: 0,
    });
    if state.env_steps != state.episodes * u64::from(length) {
        return Err(TrainError::Resume(format!(
            "{} episodes of {length} steps are not {} env steps",
            state.episodes, state.env_steps
        )));
    }
    let (action_scale, action_bias) = spec.action_scale_bias();
    let policy = Policy::Gaussian {
        actor: Mlp::zeros(
            &[spec.observation_dim(), spec.action_dim()],
            Activation::Tanh,
        ),
        action_scale,
        action_bias,
        log_std: vec![0.0; spec.action_dim()],
        obs_norm: None,
        reward_norm: None,
    };
    let outcome = |state: &SyntheticState, stopped| TrainOutcome {
        policy: policy.clone(),
        episodes: state.episodes,
        env_steps: state.env_steps,
        eval_steps: 0,
        stopped,
    };
    while !run.budget.exhausted(state.episodes, state.env_steps) {
        if checkpoints.due()
            && checkpoints
                .save(LearnerState::Synthetic(state.clone()))
                .is_break()
        {
            return Ok(outcome(&state, true));
        }
        let index = state.episodes;
        let mut rng = substream(run.seed, Purpose::Synthetic, index);
        let curve = config.curve(index);
        let episode_return = curve + config.noise * standard_normal(&mut rng);
        let success = rng.random::<f64>() < (curve / PEAK).clamp(0.0, 1.0);
        state.episodes += 1;
        state.env_steps += u64::from(length);
        let record = EpisodeRecord {
            index,
            env_steps: state.env_steps,
            episode_return,
            length,
            outcome: if success {
                Outcome::Goal
            } else {
                Outcome::Timeout
            },
            reward_terms: [0.0; MAX_REWARD_TERMS],
            targets_reached: u32::from(success),
        };
        if sink(TrainEvent::EpisodeFinished(record)).is_break()
            && !run.budget.exhausted(state.episodes, state.env_steps)
        {
            return Ok(outcome(&state, true));
        }
    }
    Ok(outcome(&state, false))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::{Algorithm, NoCheckpoints, train_resumable};
    use std::ops::ControlFlow;

    fn run(overrides: serde_json::Value) -> RunConfig {
        let mut value = serde_json::json!({"algorithm": "synthetic", "env": {"kind": "pendulum"}});
        crate::algo::merge(&mut value, &overrides);
        RunConfig::resolve(&value).unwrap()
    }

    fn returns(config: &RunConfig) -> Vec<f64> {
        let mut out = Vec::new();
        crate::algo::train(config, &mut |e| {
            if let TrainEvent::EpisodeFinished(e) = e {
                out.push(e.episode_return);
            }
            ControlFlow::Continue(())
        })
        .unwrap();
        out
    }

    /// Takes the state offered after `.0` points and stops the run there.
    struct At(u64, Option<LearnerState>);

    impl Checkpoints for At {
        fn due(&mut self) -> bool {
            self.0 == 0 || {
                self.0 -= 1;
                false
            }
        }
        fn save(&mut self, state: LearnerState) -> ControlFlow<()> {
            self.1 = Some(state);
            ControlFlow::Break(())
        }
    }

    /// The returns of `config` run until the state offered after `at` points is taken,
    /// then resumed from that state to the end; the episodes that state had, and whether
    /// the first run said it was stopped.
    fn stopped_and_resumed(config: &RunConfig, at: u64) -> (Vec<f64>, u64, bool) {
        let mut seen = Vec::new();
        let mut collect = |e| {
            if let TrainEvent::EpisodeFinished(e) = e {
                seen.push(e.episode_return);
            }
            ControlFlow::Continue(())
        };
        let mut saved = At(at, None);
        let outcome = train_resumable(config, None, &mut collect, &mut saved).unwrap();
        let state = saved.1.expect("a checkpoint was taken");
        let episodes = state.episodes();
        train_resumable(config, Some(state), &mut collect, &mut NoCheckpoints).unwrap();
        (seen, episodes, outcome.stopped)
    }

    #[test]
    fn the_noiseless_curve_rises_to_the_plateau_and_peaks_at_the_optimum() {
        let best = run(
            serde_json::json!({"synthetic": {"x": X_OPT, "y": Y_OPT, "noise": 0.0,
            "rate": 0.05}, "budget": {"episodes": 400}}),
        );
        assert_eq!(best.algorithm, Algorithm::Synthetic);
        let curve = returns(&best);
        assert_eq!(curve.len(), 400);
        assert!(curve.windows(2).all(|w| w[0] < w[1]));
        assert!((curve[399] - PEAK).abs() < 1e-6, "{}", curve[399]);
        let off = run(
            serde_json::json!({"synthetic": {"x": 0.4, "y": Y_OPT, "noise": 0.0,
            "rate": 0.05}, "budget": {"episodes": 400}}),
        );
        assert!((returns(&off)[399] - (PEAK - 1.0)).abs() < 1e-6);
    }

    #[test]
    fn a_run_stopped_at_any_checkpoint_continues_to_the_same_episodes() {
        let config = run(serde_json::json!({"budget": {"episodes": 50}, "seed": 7}));
        let straight = returns(&config);
        for at in [0, 1, 23, 49] {
            let (returns, episodes, stopped) = stopped_and_resumed(&config, at);
            assert!(stopped);
            assert_eq!(episodes, at);
            assert_eq!(returns, straight, "stopped after {at} episodes");
        }
    }

    #[test]
    fn a_schedule_switches_the_curve_at_the_first_episode_boundary_past_its_point() {
        let first = run(serde_json::json!({"budget": {"episodes": 60}, "seed": 3}));
        let second = run(serde_json::json!({"budget": {"episodes": 60}, "seed": 3,
            "synthetic": {"x": 0.3, "rate": 0.2}}));
        let scheduled = run(serde_json::json!({"budget": {"episodes": 60}, "seed": 3,
            "schedule": [{"episodes": 25, "set": {"synthetic.x": 0.3, "synthetic.rate": 0.2}}]}));
        let (a, b, both) = (returns(&first), returns(&second), returns(&scheduled));
        assert_eq!(both[..25], a[..25]);
        assert_eq!(both[25..], b[25..]);
        assert_ne!(a[25..], b[25..]);
        // Stopped at any point and resumed, it runs on under the right phase.
        for at in [10, 25, 26, 40] {
            let (returns, ..) = stopped_and_resumed(&scheduled, at);
            assert_eq!(returns, both, "stopped after {at} episodes");
        }
    }

    #[test]
    fn a_schedule_out_of_order_past_the_budget_or_outside_the_learner_is_refused() {
        for (schedule, says) in [
            (
                serde_json::json!([{"episodes": 30, "set": {"synthetic.x": 1.0}},
                                {"episodes": 20, "set": {"synthetic.x": 0.0}}]),
                "in order",
            ),
            (
                serde_json::json!([{"episodes": 100, "set": {"synthetic.x": 1.0}}]),
                "budget",
            ),
            (
                serde_json::json!([{"episodes": 10, "set": {"seed": 4}}]),
                "learner settings only",
            ),
            (
                serde_json::json!([{"env_steps": 2000, "set": {}}]),
                "env_steps",
            ),
            (
                serde_json::json!([{"episodes": 10, "set": {"synthetic.rate": 2.0}}]),
                "schedule[0].set.synthetic.rate",
            ),
        ] {
            let value = serde_json::json!({"algorithm": "synthetic", "env": {"kind": "pendulum"},
                "budget": {"episodes": 50}, "schedule": schedule});
            let error = RunConfig::resolve(&value).unwrap_err().to_string();
            assert!(error.contains(says), "{error}");
        }
    }

    #[test]
    fn bad_values_are_refused_by_name() {
        let value = serde_json::json!({"algorithm": "synthetic", "synthetic": {"rate": 0.0}});
        let error = RunConfig::resolve(&value).unwrap_err().to_string();
        assert!(error.contains("synthetic.rate"), "{error}");
    }
}
