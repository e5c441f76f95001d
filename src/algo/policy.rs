//! A trained policy as it is saved: the actor, and whatever it needs to act.

use crate::nn::dist::squashed;
use crate::nn::{Mlp, MlpScratch, RunningMeanStd};
use serde::{Deserialize, Serialize};

/// A saved policy. Acting with it is deterministic (the distribution's mean).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Policy {
    /// PPO/APPO: a Gaussian whose mean is the actor's output; the observation normaliser's
    /// statistics at the end of training are part of the policy.
    Gaussian {
        /// The mean network.
        actor: Mlp,
        /// The state-independent log-std (kept for completeness; acting uses the mean).
        log_std: Vec<f32>,
        /// Observation statistics, if the run normalised observations.
        obs_norm: Option<RunningMeanStd>,
        /// Statistics of the discounted return that scaled the rewards, if the run
        /// scaled them (not needed to act; kept so training can resume).
        reward_norm: Option<RunningMeanStd>,
    },
    /// SAC: a tanh-squashed Gaussian; the mean action is scale·tanh(μ) + bias.
    Squashed {
        /// Outputs [μ, raw log-std].
        actor: Mlp,
        /// Half the action range per component.
        action_scale: Vec<f32>,
        /// The action range's midpoint per component.
        action_bias: Vec<f32>,
    },
}

/// A borrowed view of a policy, so a learner can act with its live networks.
#[derive(Debug, Clone, Copy)]
pub enum PolicyRef<'a> {
    /// See [`Policy::Gaussian`].
    Gaussian {
        /// The mean network.
        actor: &'a Mlp,
        /// Observation statistics.
        obs_norm: Option<&'a RunningMeanStd>,
    },
    /// See [`Policy::Squashed`].
    Squashed {
        /// Outputs [μ, raw log-std].
        actor: &'a Mlp,
        /// Half the action range.
        action_scale: &'a [f32],
        /// The range's midpoint.
        action_bias: &'a [f32],
    },
}

/// Buffers for acting.
#[derive(Debug, Clone, Default)]
pub struct PolicyScratch {
    mlp: MlpScratch,
    normalized: Vec<f32>,
}

impl Policy {
    /// The borrowed view.
    pub fn as_ref(&self) -> PolicyRef<'_> {
        match self {
            Policy::Gaussian {
                actor, obs_norm, ..
            } => PolicyRef::Gaussian {
                actor,
                obs_norm: obs_norm.as_ref(),
            },
            Policy::Squashed {
                actor,
                action_scale,
                action_bias,
            } => PolicyRef::Squashed {
                actor,
                action_scale,
                action_bias,
            },
        }
    }
}

impl PolicyRef<'_> {
    /// Deterministic actions for `batch` raw observations (B×obs_dim) into `actions`.
    pub fn act(
        &self,
        observations: &[f32],
        batch: usize,
        scratch: &mut PolicyScratch,
        actions: &mut [f32],
    ) {
        match *self {
            PolicyRef::Gaussian { actor, obs_norm } => {
                let input = match obs_norm {
                    Some(stats) => {
                        scratch.normalized.resize(observations.len(), 0.0);
                        stats.normalize(observations, &mut scratch.normalized);
                        &scratch.normalized[..]
                    }
                    None => observations,
                };
                let mean = actor.forward(input, batch, &mut scratch.mlp);
                actions[..mean.len()].copy_from_slice(mean);
            }
            PolicyRef::Squashed {
                actor,
                action_scale,
                action_bias,
            } => {
                let out = actor.forward(observations, batch, &mut scratch.mlp);
                let dim = action_scale.len();
                for (row, action) in out.chunks_exact(2 * dim).zip(actions.chunks_exact_mut(dim)) {
                    squashed::mean_action(row, action_scale, action_bias, action);
                }
            }
        }
    }
}
