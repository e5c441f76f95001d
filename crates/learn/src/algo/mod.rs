//! The learners of the paper (§4): PPO, APPO (PPO with a UCB bandit over clip bounds) and
//! SAC, behind one entry point, [`train`].
//!
//! A run is a [`RunConfig`] (algorithm, env, seed, budget, hyperparameters). Training
//! reports what happens through [`TrainEvent`]s sent to a sink the caller owns; the sink
//! may ask the run to stop at the next episode boundary. Each algorithm lives in its own
//! file, written to be read top to bottom in CleanRL's order (config, networks, rollout
//! or replay, update).
//!
//! **Architecture invariant:** a run's events and final policy depend only on its
//! `RunConfig` (seed included): every random draw comes from a [`crate::rng`] stream of
//! the run seed, and nothing reads a clock, a thread id or global state.

pub mod appo;
pub mod bandit;
pub mod eval;
// The central-difference checker of the hand-written gradients: the learners' unit tests
// and tests/gradients.rs (through the `gradient-check` feature) share it.
#[cfg(any(test, feature = "gradient-check"))]
pub mod gradient_check;
pub mod policy;
pub mod ppo;
pub mod sac;
pub mod synthetic;
pub mod trajectory;

pub use policy::Policy;

use crate::config::{ConfigError, from_value};
use crate::env::{EnvConfig, EnvKind, Outcome};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::cell::Cell;
use std::ops::ControlFlow;

/// Which learner to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// Proximal policy optimisation with a fixed clip bound.
    Ppo,
    /// PPO whose clip bound is chosen per update by a UCB bandit (the paper's method).
    Appo,
    /// Soft actor-critic.
    Sac,
    /// A fake learner with a known optimum, for testing searches ([`synthetic`]).
    Synthetic,
}

/// The learner sections of a [`RunConfig`], each read by some algorithm.
pub const LEARNER_SECTIONS: [&str; 4] = ["ppo", "appo", "sac", "synthetic"];

impl Algorithm {
    /// Every learner, in the order the command line lists them.
    pub const ALL: [Algorithm; 4] = [
        Algorithm::Ppo,
        Algorithm::Appo,
        Algorithm::Sac,
        Algorithm::Synthetic,
    ];

    /// The learner sections of a [`RunConfig`] this algorithm reads (APPO is PPO with a
    /// bandit). The others never touch its run: they are not validated for it and stay
    /// out of its job key.
    pub fn sections(self) -> &'static [&'static str] {
        match self {
            Algorithm::Ppo => &["ppo"],
            Algorithm::Appo => &["ppo", "appo"],
            Algorithm::Sac => &["sac"],
            Algorithm::Synthetic => &["synthetic"],
        }
    }

    /// The lowercase name.
    pub fn as_str(self) -> &'static str {
        match self {
            Algorithm::Ppo => "ppo",
            Algorithm::Appo => "appo",
            Algorithm::Sac => "sac",
            Algorithm::Synthetic => "synthetic",
        }
    }
}

/// How long to train: stop at whichever limit comes first (at least one must be set).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Budget {
    /// Training episodes (Table 1: 1000).
    pub episodes: Option<u64>,
    /// Training env steps (evaluation steps are not counted).
    pub env_steps: Option<u64>,
}

impl Budget {
    /// Rejects a budget with no limit or a zero one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match (self.episodes, self.env_steps) {
            (None, None) => Err(ConfigError::new(
                "",
                "set `episodes` or `env_steps` (or both)",
            )),
            (Some(0), _) => Err(ConfigError::new("episodes", "must be positive")),
            (_, Some(0)) => Err(ConfigError::new("env_steps", "must be positive")),
            _ => Ok(()),
        }
    }

    /// Whether a run with this much done has used the budget up.
    pub fn exhausted(&self, episodes: u64, env_steps: u64) -> bool {
        self.episodes.is_some_and(|e| episodes >= e)
            || self.env_steps.is_some_and(|s| env_steps >= s)
    }

    /// The fraction of the budget still left, for learning-rate annealing.
    pub fn remaining_fraction(&self, episodes: u64, env_steps: u64) -> f64 {
        let by_episodes = self.episodes.map(|e| 1.0 - episodes as f64 / e as f64);
        let by_steps = self.env_steps.map(|s| 1.0 - env_steps as f64 / s as f64);
        by_episodes
            .into_iter()
            .chain(by_steps)
            .fold(1.0, f64::min)
            .max(0.0)
    }
}

/// Everything that defines a training run. Fields that do not apply to the chosen
/// algorithm (e.g. `sac` for PPO) are kept at their defaults and ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The learner.
    pub algorithm: Algorithm,
    /// The environment and its parameters.
    pub env: EnvConfig,
    /// The run seed; every random stream of the run derives from it.
    pub seed: u64,
    /// When to stop.
    pub budget: Budget,
    /// PPO hyperparameters (also APPO's).
    pub ppo: ppo::PpoConfig,
    /// The bandit of APPO.
    pub appo: appo::AppoConfig,
    /// SAC hyperparameters.
    pub sac: sac::SacConfig,
    /// The synthetic learner's curve (absent from configs stored before it existed).
    #[serde(default)]
    pub synthetic: synthetic::SyntheticConfig,
    /// Changes of learner settings during the run, in order (empty: none; then it is
    /// left out of the config's JSON, so a job key without one never changed).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub schedule: Vec<ScheduleStep>,
}

/// A change of settings during a run: from the first point the run can continue from
/// once `episodes` episodes are done, it goes on under its settings with `set` applied,
/// as a PBT member goes on from a checkpoint under new values. Points are counted in
/// episodes only: a resumed run knows how many episodes it finished, not at which env
/// step its last one ended, which a point in env steps would need.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleStep {
    /// Episodes finished before the change.
    pub episodes: u64,
    /// Dotted paths into the learner sections (`ppo.clip_coef`, …) and their new values.
    pub set: serde_json::Map<String, Value>,
}

impl ScheduleStep {
    /// Whether a run that finished `episodes` episodes is at or past the change.
    fn reached(&self, episodes: u64) -> bool {
        episodes >= self.episodes
    }
}

/// [`RunConfig::defaults`] as JSON, converted once per (algorithm, env) and cloned after:
/// a 100,000-job expansion resolved each job from a fresh conversion.
fn defaults_value(algorithm: Algorithm, env: EnvKind) -> Value {
    use std::sync::OnceLock;
    static CACHE: [[OnceLock<Value>; 2]; 4] = [const { [const { OnceLock::new() }; 2] }; 4];
    let a = match algorithm {
        Algorithm::Ppo => 0,
        Algorithm::Appo => 1,
        Algorithm::Sac => 2,
        Algorithm::Synthetic => 3,
    };
    let e = match env {
        EnvKind::Auv => 0,
        EnvKind::Pendulum => 1,
    };
    CACHE[a][e]
        .get_or_init(|| {
            serde_json::to_value(RunConfig::defaults(algorithm, env)).expect("configs serialise")
        })
        .clone()
}

/// The bytes a job's largest allocations take, from its config alone (no env is built):
/// the rollout or replay storage, the networks with their gradients and Adam moments, and
/// the MLP scratch of the largest batch. A lower bound of what the run needs (envs, the
/// sonar's buffers and the allocator's slack come on top); `farm run` checks it against
/// the memory the machine has before it claims anything.
pub fn memory_estimate(config: &RunConfig) -> u64 {
    let (d, a, max_steps) = match &config.env {
        EnvConfig::Auv(c) => (c.sonar.beams as u64 + 4, 2u64, c.max_episode_steps as u64),
        EnvConfig::Pendulum(c) => (3, 1, c.max_episode_steps as u64),
    };
    const F32: u64 = 4;
    // An MLP's parameters, and its scratch for `batch` rows (activations of every layer,
    // two delta buffers of the widest layer).
    let params = |sizes: &[u64]| -> u64 { sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum() };
    let mlp = |sizes: &[u64], batch: u64| {
        let params = params(sizes);
        let widest = sizes.iter().copied().max().unwrap_or(0);
        let scratch = batch * (sizes.iter().sum::<u64>() + 2 * widest);
        // params, gradients, Adam's two moments; then the scratch.
        (4 * params + scratch) * F32
    };
    let hidden = |h: &[usize]| h.iter().map(|&w| w as u64).collect::<Vec<u64>>();
    match config.algorithm {
        Algorithm::Ppo | Algorithm::Appo => {
            let p = &config.ppo;
            let n = p.num_envs as u64;
            let horizon = match p.rollout {
                ppo::Rollout::Steps(steps) => steps as u64,
                ppo::Rollout::Episode => max_steps,
            };
            let capacity = horizon * n;
            let batch = capacity.max(p.minibatch_size as u64).max(n);
            let h = hidden(&p.hidden);
            let actor = [&[d][..], &h, &[a]].concat();
            let critic = [&[d][..], &h, &[1]].concat();
            // Per transition: observation, action, and log-prob, reward, value, done,
            // advantage, return, index.
            let rollout = capacity * (d + a + 7) * F32;
            let minibatch = p.minibatch_size as u64 * (d + a + 5) * F32;
            rollout + minibatch + mlp(&actor, batch) + mlp(&critic, batch)
        }
        Algorithm::Sac => {
            let c = &config.sac;
            let bound = match (config.budget.env_steps, config.budget.episodes) {
                (Some(steps), _) => steps,
                (None, Some(episodes)) => episodes.saturating_mul(max_steps),
                (None, None) => c.buffer_size as u64,
            };
            let capacity = (c.buffer_size as u64).min(bound).max(1);
            let b = c.batch_size as u64;
            let h = hidden(&c.hidden);
            let actor = [&[d][..], &h, &[2 * a]].concat();
            let q = [&[d + a][..], &h, &[1]].concat();
            // Per transition: observation, next observation, action, reward, terminated.
            let replay = capacity * (2 * d + a + 2) * F32;
            // Two Q networks, each with a target copy (parameters only).
            replay + mlp(&actor, b) + 2 * mlp(&q, b) + 2 * params(&q) * F32
        }
        Algorithm::Synthetic => mlp(&[d, a], 1),
    }
}

impl RunConfig {
    /// The defaults for `algorithm` on `env`: the paper's values on the AUV, and
    /// documented, validated settings on Pendulum (see each config's `for_env`).
    pub fn defaults(algorithm: Algorithm, env: EnvKind) -> Self {
        let budget = match (env, algorithm) {
            (EnvKind::Auv, _) => Budget {
                episodes: Some(1000),
                env_steps: None,
            },
            (EnvKind::Pendulum, Algorithm::Sac) => Budget {
                episodes: None,
                env_steps: Some(20_000),
            },
            (EnvKind::Pendulum, _) => Budget {
                episodes: None,
                env_steps: Some(200_000),
            },
        };
        RunConfig {
            algorithm,
            env: EnvConfig::default_for(env),
            seed: 0,
            budget,
            ppo: ppo::PpoConfig::for_env(env),
            appo: appo::AppoConfig::default(),
            sac: sac::SacConfig::for_env(env),
            synthetic: synthetic::SyntheticConfig::default(),
            schedule: Vec::new(),
        }
    }

    /// Resolves a (partial) JSON config: the defaults for its `algorithm` (default
    /// `appo`) and `env.kind` (default `auv`), overridden field by field by `overrides`,
    /// then validated. Errors name the dotted path of the offending field.
    pub fn resolve(overrides: &Value) -> Result<Self, ConfigError> {
        let Value::Object(fields) = overrides else {
            return Err(ConfigError::new("", "a run config must be a JSON object"));
        };
        let algorithm = match fields.get("algorithm") {
            Some(a) => from_value::<Algorithm>(a.clone()).map_err(|e| e.within("algorithm"))?,
            None => Algorithm::Appo,
        };
        let env_kind = match fields.get("env").and_then(|e| e.get("kind")) {
            Some(k) => from_value::<EnvKind>(k.clone()).map_err(|e| e.within("env.kind"))?,
            None => EnvKind::Auv,
        };
        let mut merged = defaults_value(algorithm, env_kind);
        merge(&mut merged, overrides);
        // The env goes through its own parser so that its errors keep their paths.
        let env_value = merged
            .as_object_mut()
            .expect("object")
            .remove("env")
            .unwrap_or(Value::Null);
        let env = EnvConfig::from_value(env_value).map_err(|e| e.within("env"))?;
        merged.as_object_mut().expect("object").insert(
            "env".into(),
            serde_json::to_value(&env).expect("serialises"),
        );
        let config: RunConfig = from_value(merged)?;
        config.validate()?;
        Ok(config)
    }

    /// Rejects out-of-range values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !self.schedule.is_empty() {
            // Every phase resolves and validates on its own; this checks the first.
            self.phases()?;
        }
        self.validate_settings()
    }

    /// The run as a sequence of phases: the settings without a schedule, then those
    /// after each change of `schedule`, each with the change that starts it (`None` for
    /// the first). Refuses a change outside the learner sections, out of order, past the
    /// budget, or to settings that do not validate.
    pub fn phases(&self) -> Result<Vec<(Option<&ScheduleStep>, RunConfig)>, ConfigError> {
        let mut first = self.clone();
        first.schedule.clear();
        let mut phases = vec![(None, first)];
        for (i, step) in self.schedule.iter().enumerate() {
            let at = format!("schedule[{i}].episodes");
            if step.episodes == 0 {
                return Err(ConfigError::new(
                    at,
                    "must be positive (settings from the start belong in the config itself)",
                ));
            }
            let before = i.checked_sub(1).map(|j| &self.schedule[j]);
            if let Some(before) = before.filter(|b| step.episodes <= b.episodes) {
                return Err(ConfigError::new(
                    at,
                    format!(
                        "changes must come in order: after episode {}",
                        before.episodes
                    ),
                ));
            }
            if self.budget.episodes.is_some_and(|b| step.episodes >= b) {
                return Err(ConfigError::new(
                    at,
                    format!("{} is not before the budget's end", step.episodes),
                ));
            }
            let mut value = serde_json::to_value(&phases.last().expect("one phase").1)
                .expect("configs serialise");
            for (path, new) in &step.set {
                let section = path.split('.').next().unwrap_or_default();
                if !LEARNER_SECTIONS.contains(&section) || !path.contains('.') {
                    return Err(ConfigError::new(
                        format!("schedule[{i}].set.{path}"),
                        format!(
                            "a schedule changes learner settings only ({} sections); the algorithm, env, seed and budget stay",
                            LEARNER_SECTIONS.join(", ")
                        ),
                    ));
                }
                crate::config::set_path(&mut value, path, new.clone());
            }
            let phase: RunConfig =
                from_value(value).map_err(|e| e.within(&format!("schedule[{i}].set")))?;
            phase
                .validate_settings()
                .map_err(|e| e.within(&format!("schedule[{i}].set")))?;
            phases.push((Some(step), phase));
        }
        Ok(phases)
    }

    fn validate_settings(&self) -> Result<(), ConfigError> {
        self.env.validate().map_err(|e| e.within("env"))?;
        self.budget.validate().map_err(|e| e.within("budget"))?;
        for &section in self.algorithm.sections() {
            match section {
                "ppo" => self.ppo.validate(),
                "appo" => self.appo.validate(),
                "sac" => self.sac.validate(),
                "synthetic" => self.synthetic.validate(),
                other => unreachable!("no learner section `{other}`"),
            }
            .map_err(|e| e.within(section))?;
        }
        Ok(())
    }
}

/// Overwrites `base` with `overrides`, recursing into objects (other values replace).
pub fn merge(base: &mut Value, overrides: &Value) {
    match (base, overrides) {
        (Value::Object(base), Value::Object(overrides)) => {
            for (key, value) in overrides {
                match base.get_mut(key) {
                    Some(slot) => merge(slot, value),
                    None => {
                        base.insert(key.clone(), value.clone());
                    }
                }
            }
        }
        (slot, value) => *slot = value.clone(),
    }
}

/// One finished training episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// 0-based index among the run's training episodes.
    pub index: u64,
    /// Training env steps taken by the end of this episode (all envs of the run).
    pub env_steps: u64,
    /// Undiscounted, unscaled return.
    pub episode_return: f64,
    /// Steps in the episode.
    pub length: u32,
    /// How it ended.
    pub outcome: Outcome,
    /// Sum of each unweighted reward term over the episode.
    pub reward_terms: [f64; crate::env::MAX_REWARD_TERMS],
    /// Targets reached.
    pub targets_reached: u32,
}

/// An evaluation of the current policy (deterministic actions, own seeds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluationRecord {
    /// The update after which it ran.
    pub update: u64,
    /// Training env steps at that point.
    pub env_steps: u64,
    /// Mean return.
    pub mean_return: f64,
    /// Standard deviation of the returns.
    pub std_return: f64,
    /// Episodes evaluated.
    pub episodes: u32,
    /// Evaluation env steps taken (never counted as training steps).
    pub eval_steps: u64,
}

/// One choice of the APPO bandit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BanditPullRecord {
    /// The PPO update the arm was used for (0-based).
    pub update: u64,
    /// Arm index.
    pub arm: usize,
    /// Its clip bound ε.
    pub clip: f64,
    /// The reward it got: the mean evaluation return after the update.
    pub reward: f64,
    /// Every arm's value estimate after this pull (`None` while untried).
    pub values: Vec<Option<f64>>,
    /// Every arm's pull count after this pull.
    pub counts: Vec<u64>,
}

/// What acting with a stored policy needs of its job's stored config: the algorithm, the
/// env and the seed (the policy blob carries the rest). Read on its own, it survives a
/// learner section an older farm stored in another shape.
#[derive(Debug, Clone, Deserialize)]
pub struct ActingConfig {
    /// The learner.
    pub algorithm: Algorithm,
    /// The env it trained on.
    pub env: EnvConfig,
    /// The run seed (also the layout seed).
    pub seed: u64,
}

/// Diagnostics of one policy update (PPO, APPO) or of the SAC gradient steps since the
/// last record: what a researcher looks at first when a learner misbehaves. Computing
/// them reads the update's numbers and never feeds back into training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UpdateRecord {
    /// 0-based record index.
    pub update: u64,
    /// Training env steps so far.
    pub env_steps: u64,
    /// The learner's own diagnostics.
    pub diagnostics: Diagnostics,
}

/// A learner's diagnostics, by learner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Diagnostics {
    /// PPO and APPO: one update of `epochs` passes over the rollout.
    Ppo(PpoDiagnostics),
    /// SAC: means over the gradient steps since the previous record.
    Sac(SacDiagnostics),
}

impl Diagnostics {
    /// Every quantity by name (the store's column names), in a fixed order.
    pub fn scalars(&self) -> Vec<(&'static str, f64)> {
        match self {
            Diagnostics::Ppo(d) => vec![
                ("policy_loss", d.policy_loss),
                ("value_loss", d.value_loss),
                ("entropy", d.entropy),
                ("approx_kl", d.approx_kl),
                ("old_approx_kl", d.old_approx_kl),
                ("clip_fraction", d.clip_fraction),
                ("explained_variance", d.explained_variance),
                ("grad_norm", d.grad_norm),
                ("learning_rate", d.learning_rate),
                ("clip", d.clip),
                ("epochs", d.epochs as f64),
                ("minibatches", d.minibatches as f64),
            ],
            Diagnostics::Sac(d) => vec![
                ("qf1_loss", d.qf1_loss),
                ("qf2_loss", d.qf2_loss),
                ("actor_loss", d.actor_loss),
                ("alpha", d.alpha),
                ("alpha_loss", d.alpha_loss),
                ("mean_q", d.mean_q),
                ("mean_log_prob", d.mean_log_prob),
                ("gradient_steps", d.gradient_steps as f64),
                ("actor_steps", d.actor_steps as f64),
            ],
        }
    }
}

/// One PPO update, in CleanRL's names where it has them. Means are over the update's
/// minibatch steps; the KL estimators are the last minibatch's (what `target_kl` checks).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PpoDiagnostics {
    /// Mean clipped-surrogate loss (negated Eq. 20).
    pub policy_loss: f64,
    /// Mean value loss.
    pub value_loss: f64,
    /// Mean entropy of the Gaussian policy.
    pub entropy: f64,
    /// mean((r − 1) − log r) of the last minibatch: the low-variance estimator.
    pub approx_kl: f64,
    /// mean(−log r) of the last minibatch: the naive estimator.
    pub old_approx_kl: f64,
    /// Fraction of samples with |r − 1| > ε, over every minibatch step.
    pub clip_fraction: f64,
    /// 1 − Var(R − V) / Var(R) over the rollout, with V before the update (NaN if Var(R) = 0).
    pub explained_variance: f64,
    /// Mean joint gradient norm (actor, log σ, critic) before `max_grad_norm` clipping.
    pub grad_norm: f64,
    /// Adam's learning rate for this update (after annealing).
    pub learning_rate: f64,
    /// The clip bound ε used (APPO: the bandit's arm).
    pub clip: f64,
    /// Epochs run (fewer than `update_epochs` when `target_kl` stopped them).
    pub epochs: u32,
    /// Minibatch steps taken.
    pub minibatches: u32,
}

/// SAC's losses and estimates, means over `gradient_steps` critic steps (and the actor
/// steps among them, every `policy_frequency`-th).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SacDiagnostics {
    /// Mean squared TD error of Q1.
    pub qf1_loss: f64,
    /// Mean squared TD error of Q2.
    pub qf2_loss: f64,
    /// Mean actor loss α·log π − min(Q1, Q2).
    pub actor_loss: f64,
    /// The entropy coefficient α at the record.
    pub alpha: f64,
    /// Mean α loss −log α·(log π + H̄) (0 without autotuning).
    pub alpha_loss: f64,
    /// Mean of (Q1 + Q2)/2 on the replayed (s, a).
    pub mean_q: f64,
    /// Mean log π(a|s) of the actor's fresh actions.
    pub mean_log_prob: f64,
    /// Critic gradient steps covered.
    pub gradient_steps: u64,
    /// Actor gradient steps covered.
    pub actor_steps: u64,
}

/// What a run reports while it trains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TrainEvent {
    /// A training episode ended.
    EpisodeFinished(EpisodeRecord),
    /// An evaluation ran.
    Evaluation(EvaluationRecord),
    /// The APPO bandit chose and was paid.
    BanditPull(BanditPullRecord),
    /// A policy update finished.
    Update(UpdateRecord),
    /// After training: the final policy's path on one evaluation layout (AUV only).
    Trajectory(trajectory::TrajectoryRecord),
}

/// Why a run could not go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrainError {
    /// The config was rejected.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A loss or parameter became NaN or infinite.
    #[error(
        "non-finite {what} at update {update} (env step {env_steps}): lower the learning rate or check the reward scale"
    )]
    NonFinite {
        /// Which quantity.
        what: &'static str,
        /// Update index.
        update: u64,
        /// Env steps so far.
        env_steps: u64,
    },
    /// A checkpoint's state does not fit the run it was given to.
    #[error("cannot resume from this checkpoint: {0}")]
    Resume(String),
}

/// A learner's whole state at a point its run can continue from, bit for bit: PPO and
/// APPO between updates (the rollout storage is empty; envs may be mid-episode), SAC
/// between episodes. What a checkpoint file holds (`farm::checkpoint`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum LearnerState {
    /// A PPO run.
    Ppo(Box<ppo::PpoState>),
    /// An APPO run: its PPO learner, bandit and evaluation stream.
    Appo(Box<appo::AppoState>),
    /// A SAC run.
    Sac(Box<sac::SacState>),
    /// A synthetic run.
    Synthetic(synthetic::SyntheticState),
}

impl LearnerState {
    /// Episodes finished at this point: the store's rows of later episodes are redone.
    pub fn episodes(&self) -> u64 {
        match self {
            LearnerState::Ppo(s) => s.episodes,
            LearnerState::Appo(s) => s.ppo.episodes,
            LearnerState::Sac(s) => s.episodes,
            LearnerState::Synthetic(s) => s.episodes,
        }
    }

    /// Training env steps taken at this point.
    pub fn env_steps(&self) -> u64 {
        match self {
            LearnerState::Ppo(s) => s.env_steps,
            LearnerState::Appo(s) => s.ppo.env_steps,
            LearnerState::Sac(s) => s.env_steps,
            LearnerState::Synthetic(s) => s.env_steps,
        }
    }

    /// Updates made at this point (events of later updates are redone).
    pub fn updates(&self) -> u64 {
        match self {
            LearnerState::Ppo(s) => s.updates,
            LearnerState::Appo(s) => s.ppo.updates,
            LearnerState::Sac(s) => s.updates,
            LearnerState::Synthetic(_) => 0,
        }
    }
}

/// Where a run offers its checkpoints. At every point it could resume from, the learner
/// asks [`Checkpoints::due`]; if yes it hands over its state, and stops there (a stopped
/// outcome) if [`Checkpoints::save`] says so.
pub trait Checkpoints {
    /// Whether a checkpoint is wanted now.
    fn due(&mut self) -> bool;
    /// Receives the state asked for; `Break` stops the run at this point.
    fn save(&mut self, state: LearnerState) -> ControlFlow<()>;
}

/// No checkpoints.
pub struct NoCheckpoints;

impl Checkpoints for NoCheckpoints {
    fn due(&mut self) -> bool {
        false
    }
    fn save(&mut self, _: LearnerState) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// How a run ended.
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The final policy.
    pub policy: Policy,
    /// Training episodes finished.
    pub episodes: u64,
    /// Training env steps taken.
    pub env_steps: u64,
    /// Evaluation env steps taken (APPO's bandit rewards).
    pub eval_steps: u64,
    /// Whether the sink asked to stop before the budget was used.
    pub stopped: bool,
}

/// Receives a run's events; `ControlFlow::Break` stops the run at the next episode end.
pub type EventSink<'a> = dyn FnMut(TrainEvent) -> ControlFlow<()> + 'a;

/// Trains `config` to its budget, reporting to `sink`; a run that was not stopped then
/// reports its final policy's [`trajectory`]s.
pub fn train(config: &RunConfig, sink: &mut EventSink<'_>) -> Result<TrainOutcome, TrainError> {
    train_resumable(config, None, sink, &mut NoCheckpoints)
}

/// [`train`], continuing from `resume` if given (a state this config's run handed to
/// [`Checkpoints::save`]) and offering `checkpoints` its state along the way. The events
/// after a resume are exactly those the uninterrupted run sent after that point.
pub fn train_resumable(
    config: &RunConfig,
    resume: Option<LearnerState>,
    sink: &mut EventSink<'_>,
    checkpoints: &mut dyn Checkpoints,
) -> Result<TrainOutcome, TrainError> {
    // `phases` validates every phase after the first; the first is the config's own.
    config.validate_settings()?;
    let phases = config.phases()?;
    let _flush = crate::nn::FlushSubnormals::new();
    let progress = Cell::new(resume.as_ref().map_or(0, |s| s.episodes()));
    // A state at or past a change is the next phase's: the one before stops there.
    let mut phase = phases
        .iter()
        .rposition(|(start, _)| start.is_none_or(|s| s.reached(progress.get())))
        .expect("the first phase starts at once");
    let mut state = resume;
    let outcome = loop {
        let Some((Some(next), _)) = phases.get(phase + 1) else {
            break train_phase(&phases[phase].1, state.take(), sink, checkpoints)?;
        };
        let mut counting = |event: TrainEvent| {
            if let TrainEvent::EpisodeFinished(e) = &event {
                progress.set(e.index + 1);
            }
            sink(event)
        };
        let mut boundary = PhaseEnd {
            inner: checkpoints,
            next,
            progress: &progress,
            inner_due: false,
            taken: None,
        };
        let outcome = train_phase(&phases[phase].1, state.take(), &mut counting, &mut boundary)?;
        match boundary.taken {
            Some(taken) => {
                state = Some(taken);
                phase += 1;
            }
            None => break outcome,
        }
    };
    if !outcome.stopped {
        for path in trajectory::record(config, &outcome.policy)? {
            // The run is over: a sink asking to stop now has nothing left to stop.
            let _ = sink(TrainEvent::Trajectory(path));
        }
    }
    Ok(outcome)
}

/// Ends a phase of a scheduled run at the first point it can continue from once the next
/// change is due, handing its state over; the run's own checkpoints are offered every
/// point as before, and one that stops the run there stops it for good.
struct PhaseEnd<'a> {
    inner: &'a mut dyn Checkpoints,
    next: &'a ScheduleStep,
    progress: &'a Cell<u64>,
    inner_due: bool,
    taken: Option<LearnerState>,
}

impl Checkpoints for PhaseEnd<'_> {
    fn due(&mut self) -> bool {
        self.inner_due = self.inner.due();
        self.inner_due || self.next.reached(self.progress.get())
    }

    fn save(&mut self, state: LearnerState) -> ControlFlow<()> {
        if !self.next.reached(self.progress.get()) {
            return self.inner.save(state);
        }
        if self.inner_due && self.inner.save(state.clone()).is_break() {
            return ControlFlow::Break(());
        }
        self.taken = Some(state);
        ControlFlow::Break(())
    }
}

/// One phase of a run: its learner from `resume` (or afresh) to the budget, or until the
/// sink or `checkpoints` stop it.
fn train_phase(
    config: &RunConfig,
    resume: Option<LearnerState>,
    sink: &mut EventSink<'_>,
    checkpoints: &mut dyn Checkpoints,
) -> Result<TrainOutcome, TrainError> {
    let mismatch = |state: &LearnerState| {
        TrainError::Resume(format!(
            "it holds a {} run, the config is {}",
            match state {
                LearnerState::Ppo(_) => "ppo",
                LearnerState::Appo(_) => "appo",
                LearnerState::Sac(_) => "sac",
                LearnerState::Synthetic(_) => "synthetic",
            },
            config.algorithm.as_str()
        ))
    };
    match (config.algorithm, resume) {
        (Algorithm::Ppo, None) => ppo::train(config, None, sink, checkpoints),
        (Algorithm::Ppo, Some(LearnerState::Ppo(s))) => {
            ppo::train(config, Some(*s), sink, checkpoints)
        }
        (Algorithm::Appo, None) => appo::train(config, None, sink, checkpoints),
        (Algorithm::Appo, Some(LearnerState::Appo(s))) => {
            appo::train(config, Some(*s), sink, checkpoints)
        }
        (Algorithm::Sac, None) => sac::train(config, None, sink, checkpoints),
        (Algorithm::Sac, Some(LearnerState::Sac(s))) => {
            sac::train(config, Some(*s), sink, checkpoints)
        }
        (Algorithm::Synthetic, None) => synthetic::train(config, None, sink, checkpoints),
        (Algorithm::Synthetic, Some(LearnerState::Synthetic(s))) => {
            synthetic::train(config, Some(s), sink, checkpoints)
        }
        (_, Some(state)) => Err(mismatch(&state)),
    }
}
