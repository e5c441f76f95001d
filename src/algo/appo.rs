//! Adaptive PPO (the paper's Algorithm 1): PPO whose clip bound for each update is chosen
//! by a UCB bandit, paid with the evaluation return of the updated policy.
//!
//! Per update: collect a rollout as PPO does → ε* = bandit.select() (Eq. 24) → update with
//! ε* → evaluate the new policy for `eval_episodes` deterministic episodes, stepped in
//! lockstep, on envs with their own reset stream (their steps are never training steps)
//! → the mean return is the arm's reward.

use super::bandit::{BanditConfig, UcbBandit};
use super::eval::{Evaluator, mean_std};
use super::ppo::{Collected, Ppo};
use super::{
    BanditPullRecord, EvaluationRecord, EventSink, RunConfig, TrainError, TrainEvent, TrainOutcome,
};
use crate::config::ConfigError;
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

/// APPO's own settings; the rest is `ppo`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AppoConfig {
    /// Candidate clip bounds (default `arms9`, the paper's headline setting).
    pub arms: Arms,
    /// Evaluation episodes after each update; their mean return pays the arm.
    pub eval_episodes: usize,
    /// The bandit.
    pub bandit: BanditConfig,
}

impl Default for AppoConfig {
    fn default() -> Self {
        AppoConfig {
            arms: Arms::Named(ArmSet::Arms9),
            eval_episodes: 5,
            bandit: BanditConfig::default(),
        }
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
        self.bandit.validate().map_err(|e| e.within("bandit"))
    }
}

/// APPO: PPO with a bandit over `appo.arms` choosing the clip bound of every update.
pub fn train(run: &RunConfig, sink: &mut EventSink<'_>) -> Result<TrainOutcome, TrainError> {
    let mut ppo = Ppo::new(run)?;
    let mut bandit = UcbBandit::new(run.appo.arms.values(), run.appo.bandit.clone());
    let mut evaluator = Evaluator::new(
        &run.env,
        run.seed,
        run.appo.eval_episodes,
        rng::stream(run.seed, Purpose::Evaluation),
    )?;
    let mut eval_steps = 0;
    ppo.start();
    loop {
        let collected = ppo.collect(&run.budget, sink);
        if let Collected::Stopped = collected {
            return Ok(ppo.outcome(eval_steps, true));
        }
        if ppo.collected() > 0 {
            let update = ppo.updates;
            let arm = bandit.select();
            let clip = bandit.arms()[arm];
            let record = ppo.update(clip as f32, &run.budget)?;
            let (returns, steps) = evaluator.run(ppo.policy());
            eval_steps += steps;
            let (mean_return, std_return) = mean_std(returns);
            if !mean_return.is_finite() {
                return Err(TrainError::NonFinite {
                    what: "evaluation return",
                    update,
                    env_steps: ppo.env_steps,
                });
            }
            bandit.update(arm, mean_return);
            let events = [
                TrainEvent::Update(record),
                TrainEvent::Evaluation(EvaluationRecord {
                    update,
                    env_steps: ppo.env_steps,
                    mean_return,
                    std_return,
                    episodes: run.appo.eval_episodes as u32,
                    eval_steps: steps,
                }),
                TrainEvent::BanditPull(BanditPullRecord {
                    update,
                    arm,
                    clip,
                    reward: mean_return,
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
