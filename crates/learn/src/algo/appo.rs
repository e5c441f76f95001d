//! Adaptive PPO (the paper's Algorithm 1): PPO whose clip bound for each update is chosen
//! by a UCB bandit, paid from deterministic evaluations of the policy.
//!
//! Per update: collect a rollout as PPO does → ε* = bandit.select() (Eq. 24) → [evaluate
//! the policy before the update] → update with ε* → evaluate the updated policy → pay the
//! arm. An evaluation runs `eval_episodes` deterministic episodes in lockstep on envs of
//! its own (their steps are never training steps), on the layout the first training env
//! is on, from starts drawn once per update: the before and after evaluations of one
//! update start from the same poses and targets, so their difference is the update's
//! effect and not the luck of the starts.
//!
//! The arm's reward is `appo.reward`: `improvement` (default), the mean return after the
//! update minus before; or `level`, the mean return after (the paper's). Evaluation is
//! paid for in env steps: with `eval_cost` c, each evaluation episode is cut after
//! ⌊c · rollout steps / (evaluations per update · eval_episodes)⌋ steps, so evaluation never
//! costs more than c times the training steps.

use super::bandit::{BanditConfig, UcbBandit};
use super::eval::{Evaluator, mean_std};
use super::ppo::{Collected, Ppo, PpoState};
use super::{
    BanditPullRecord, Checkpoints, EvaluationRecord, EventSink, LearnerState, RunConfig,
    TrainError, TrainEvent, TrainOutcome,
};
use crate::config::ConfigError;
use crate::rng::ChaCha8Rng;
use crate::rng::{self, Purpose};
use serde::{Deserialize, Serialize};

/// The candidate clip bounds.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Arms {
    /// A named set: `"arms6"`, `"arms9"` or `"arms12"`.
    Named(ArmSet),
    /// Any list of clip bounds.
    List(Vec<f64>),
}

/// The paper's arm sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ArmSet {
    /// [0.005, 0.05, 0.12, 0.16, 0.20, 0.24] (paper §5.2).
    Arms6,
    /// Our choice, as the paper never lists its 9 arms: the 6-arm set with 0.03, 0.08 and
    /// 0.28 from the 12-arm set added, spanning both without the 12-arm set's crowding
    /// near 0.16–0.17.
    Arms9,
    /// [0.005, 0.01, 0.03, 0.05, 0.08, 0.12, 0.16, 0.17, 0.20, 0.24, 0.28, 0.32] (paper §5.2).
    Arms12,
}

impl<'de> Deserialize<'de> for Arms {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        // By hand: serde's untagged enums only say "did not match any variant".
        match serde_json::Value::deserialize(deserializer)? {
            serde_json::Value::String(name) => match name.as_str() {
                "arms6" => Ok(Arms::Named(ArmSet::Arms6)),
                "arms9" => Ok(Arms::Named(ArmSet::Arms9)),
                "arms12" => Ok(Arms::Named(ArmSet::Arms12)),
                other => Err(D::Error::custom(format!(
                    "unknown arm set `{other}`: expected arms6, arms9, arms12 or a list of clip bounds"
                ))),
            },
            value @ serde_json::Value::Array(_) => serde_json::from_value(value)
                .map(Arms::List)
                .map_err(|e| D::Error::custom(format!("arms: {e}"))),
            _ => Err(D::Error::custom(
                "expected arms6, arms9, arms12 or a list of clip bounds",
            )),
        }
    }
}

impl Arms {
    /// The clip bounds.
    pub fn values(&self) -> Vec<f64> {
        match self {
            Arms::Named(ArmSet::Arms6) => vec![0.005, 0.05, 0.12, 0.16, 0.20, 0.24],
            Arms::Named(ArmSet::Arms9) => {
                vec![0.005, 0.03, 0.05, 0.08, 0.12, 0.16, 0.20, 0.24, 0.28]
            }
            Arms::Named(ArmSet::Arms12) => {
                vec![
                    0.005, 0.01, 0.03, 0.05, 0.08, 0.12, 0.16, 0.17, 0.20, 0.24, 0.28, 0.32,
                ]
            }
            Arms::List(values) => values.clone(),
        }
    }
}

/// What pays the arm that made an update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BanditReward {
    /// The mean evaluation return after the update (paper §4.3).
    Level,
    /// The mean evaluation return after the update minus before it, from the same starts.
    Improvement,
}

/// APPO's own settings; the rest is `ppo`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AppoConfig {
    /// Candidate clip bounds (default `arms9`, the paper's headline setting).
    pub arms: Arms,
    /// What pays an arm.
    pub reward: BanditReward,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Evaluation env steps per update at most this fraction of the update's training
    /// steps, by cutting evaluation episodes short; `null`: whole episodes.
    pub eval_cost: Option<f64>,
    /// The bandit.
    pub bandit: BanditConfig,
}

impl Default for AppoConfig {
    fn default() -> Self {
        AppoConfig {
            arms: Arms::Named(ArmSet::Arms9),
            reward: BanditReward::Improvement,
            eval_episodes: 3,
            eval_cost: Some(1.0),
            bandit: BanditConfig::default(),
        }
    }
}

impl AppoConfig {
    /// APPO as the paper writes it: arms paid the evaluation return after the update
    /// (5 whole episodes; the paper gives no count), Eq. (21)–(24) as written.
    pub fn as_written() -> Self {
        AppoConfig {
            arms: Arms::Named(ArmSet::Arms9),
            reward: BanditReward::Level,
            eval_episodes: 5,
            eval_cost: None,
            bandit: BanditConfig::as_written(),
        }
    }

    /// Evaluations per update: one after, and one before if the arm is paid the change.
    fn evaluations_per_update(&self) -> usize {
        match self.reward {
            BanditReward::Level => 1,
            BanditReward::Improvement => 2,
        }
    }

    /// The step limit of an evaluation episode after a rollout of `rollout_steps`.
    fn eval_horizon(&self, rollout_steps: usize) -> Option<u32> {
        self.eval_cost.map(|cost| {
            let share = cost * rollout_steps as f64
                / (self.evaluations_per_update() * self.eval_episodes) as f64;
            (share.floor() as u32).max(1)
        })
    }
}

impl AppoConfig {
    /// Rejects empty or out-of-range arm sets and a zero evaluation count.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let arms = self.arms.values();
        if arms.is_empty() || arms.len() > 64 {
            return Err(ConfigError::new(
                "arms",
                "must hold 1 to 64 clip bounds, or be arms6, arms9 or arms12",
            ));
        }
        if let Some(bad) = arms.iter().find(|&&a| !(a > 0.0 && a <= 10.0)) {
            return Err(ConfigError::new(
                "arms",
                format!("clip bounds must be in (0, 10], got {bad}"),
            ));
        }
        if !(1..=1000).contains(&self.eval_episodes) {
            return Err(ConfigError::new("eval_episodes", "must be in [1, 1000]"));
        }
        if let Some(cost) = self.eval_cost {
            crate::config::check_range("eval_cost", cost, 1e-3, 1e3)?;
        }
        self.bandit.validate().map_err(|e| e.within("bandit"))
    }
}

/// An APPO run's state between updates: its PPO learner's, the bandit's and the
/// evaluation stream's (the evaluation envs are reset and put on training's layout before
/// every evaluation, so they carry nothing over).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AppoState {
    /// The PPO learner.
    pub ppo: PpoState,
    bandit: UcbBandit,
    evaluation_rng: ChaCha8Rng,
    eval_steps: u64,
}

/// APPO: PPO with a bandit over `appo.arms` choosing the clip bound of every update.
pub fn train(
    run: &RunConfig,
    resume: Option<AppoState>,
    sink: &mut EventSink<'_>,
    checkpoints: &mut dyn Checkpoints,
) -> Result<TrainOutcome, TrainError> {
    let mut ppo = Ppo::new(run)?;
    let appo = &run.appo;
    let mut bandit = UcbBandit::new(appo.arms.values(), appo.bandit.clone(), run.seed);
    let mut evaluator = Evaluator::new(
        &run.env,
        run.seed,
        appo.eval_episodes,
        rng::stream(run.seed, Purpose::Evaluation),
    )?;
    let mut eval_steps = 0;
    match resume {
        Some(state) => {
            if state.bandit.arms() != bandit.arms() {
                return Err(TrainError::Resume(
                    "the bandit's arms differ from this config's".into(),
                ));
            }
            ppo.restore(state.ppo)?;
            bandit = state.bandit;
            *evaluator.rng_mut() = state.evaluation_rng;
            eval_steps = state.eval_steps;
        }
        None => ppo.start(),
    }
    loop {
        if checkpoints.due() {
            let state = AppoState {
                ppo: ppo.state(),
                bandit: bandit.clone(),
                evaluation_rng: evaluator.rng_mut().clone(),
                eval_steps,
            };
            if checkpoints
                .save(LearnerState::Appo(Box::new(state)))
                .is_break()
            {
                return Ok(ppo.outcome(eval_steps, true));
            }
        }
        let collected = ppo.collect(&run.budget, sink);
        if let Collected::Stopped = collected {
            return Ok(ppo.outcome(eval_steps, true));
        }
        if ppo.collected() > 0 {
            let update = ppo.state.updates;
            let arm = bandit.select();
            let clip = bandit.arms()[arm];
            let starts = evaluator.next_starts();
            let position = ppo.schedule_position();
            let horizon = appo.eval_horizon(ppo.collected());
            let mut steps = 0;
            let before = match appo.reward {
                BanditReward::Level => 0.0,
                BanditReward::Improvement => {
                    let (returns, before_steps) =
                        evaluator.run_from(ppo.policy(), &starts, position, horizon);
                    steps += before_steps;
                    mean_std(returns).0
                }
            };
            let record = ppo.update(clip as f32, &run.budget)?;
            let (returns, after_steps) =
                evaluator.run_from(ppo.policy(), &starts, position, horizon);
            steps += after_steps;
            eval_steps += steps;
            let (mean_return, std_return) = mean_std(returns);
            let reward = mean_return - before;
            if !reward.is_finite() {
                return Err(TrainError::NonFinite {
                    what: "evaluation return",
                    update,
                    env_steps: ppo.state.env_steps,
                });
            }
            bandit.update(arm, reward);
            let events = [
                TrainEvent::Update(record),
                TrainEvent::Evaluation(EvaluationRecord {
                    update,
                    env_steps: ppo.state.env_steps,
                    mean_return,
                    std_return,
                    episodes: appo.eval_episodes as u32,
                    eval_steps: steps,
                }),
                TrainEvent::BanditPull(BanditPullRecord {
                    update,
                    arm,
                    clip,
                    reward,
                    values: bandit.values(),
                    counts: bandit.counts().to_vec(),
                }),
            ];
            let mut stop = false;
            for event in events {
                stop |= sink(event).is_break();
            }
            if stop {
                return Ok(ppo.outcome(eval_steps, true));
            }
        }
        if let Collected::BudgetDone = collected {
            return Ok(ppo.outcome(eval_steps, false));
        }
    }
}
