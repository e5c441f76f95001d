//! A trained policy as it is saved: the actor, and whatever it needs to act.

use crate::nn::dist::squashed;
use crate::nn::{Mlp, MlpScratch, RunningMeanStd};
use serde::{Deserialize, Serialize};

/// A saved policy. Acting with it is deterministic (the distribution's mean).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Policy {
    /// PPO/APPO: a Gaussian over unit actions u ∈ [−1, 1] whose mean is the actor's
    /// output; the command is bias + scale·clamp(u, −1, 1). The observation normaliser's
    /// statistics at the end of training are part of the policy.
    Gaussian {
        /// The mean network.
        actor: Mlp,
        /// Half the action range per component.
        action_scale: Vec<f32>,
        /// The action range's midpoint per component.
        action_bias: Vec<f32>,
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
        /// Half the action range.
        action_scale: &'a [f32],
        /// The range's midpoint.
        action_bias: &'a [f32],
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

/// Why bytes are not a policy blob.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyBlobError {
    /// The bytes do not start with [`POLICY_BLOB_MAGIC`].
    #[error("not a farm policy blob (no FARMPOL magic)")]
    NotABlob,
    /// A blob of a format this farm does not read.
    #[error("policy blob format {0}, but this farm reads format {POLICY_BLOB_FORMAT}")]
    Format(u32),
    /// The blob is cut short or its parts disagree.
    #[error("corrupt policy blob: {0}")]
    Corrupt(String),
}

/// The first bytes of every policy blob.
pub const POLICY_BLOB_MAGIC: &[u8; 8] = b"FARMPOL\0";
/// The blob format version; a change of layout bumps it.
pub const POLICY_BLOB_FORMAT: u32 = 1;

impl Policy {
    /// The compact binary form kept in the store (docs/STORE.md, `policies`):
    /// [`POLICY_BLOB_MAGIC`], the format (u32 LE), the header length (u32 LE), the header
    /// — this policy as JSON with the actor's `params` emptied (its layer sizes, action
    /// scaling and normaliser statistics, floats exactly) — then the actor's parameters as
    /// f32 LE. About a third of the JSON's size, and exact.
    pub fn to_blob(&self) -> Vec<u8> {
        let mut header = self.clone();
        let params = std::mem::take(&mut header.actor_mut().params);
        let header = serde_json::to_vec(&header).expect("policies serialise");
        let mut blob = Vec::with_capacity(16 + header.len() + 4 * params.len());
        blob.extend_from_slice(POLICY_BLOB_MAGIC);
        blob.extend_from_slice(&POLICY_BLOB_FORMAT.to_le_bytes());
        blob.extend_from_slice(&(header.len() as u32).to_le_bytes());
        blob.extend_from_slice(&header);
        for p in params {
            blob.extend_from_slice(&p.to_le_bytes());
        }
        blob
    }

    /// Reads [`Policy::to_blob`]'s bytes back, bit for bit.
    pub fn from_blob(blob: &[u8]) -> Result<Policy, PolicyBlobError> {
        let corrupt = |what: &str| PolicyBlobError::Corrupt(what.into());
        let rest = blob
            .strip_prefix(POLICY_BLOB_MAGIC)
            .ok_or(PolicyBlobError::NotABlob)?;
        let word = |bytes: &[u8]| u32::from_le_bytes(bytes.try_into().expect("4 bytes"));
        if rest.len() < 8 {
            return Err(corrupt("cut short in the preamble"));
        }
        let format = word(&rest[..4]);
        if format != POLICY_BLOB_FORMAT {
            return Err(PolicyBlobError::Format(format));
        }
        let header_len = word(&rest[4..8]) as usize;
        let rest = &rest[8..];
        if rest.len() < header_len {
            return Err(corrupt("cut short in the header"));
        }
        let mut policy: Policy = serde_json::from_slice(&rest[..header_len])
            .map_err(|e| PolicyBlobError::Corrupt(format!("header: {e}")))?;
        let params = &rest[header_len..];
        let expected = policy.actor_mut().expected_params();
        if params.len() % 4 != 0 || params.len() / 4 != expected {
            return Err(PolicyBlobError::Corrupt(format!(
                "{} parameter bytes for an actor of {expected} parameters",
                params.len()
            )));
        }
        policy.actor_mut().params = params
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")))
            .collect();
        Ok(policy)
    }

    /// Whether the policy can act on an env with these observation and action widths:
    /// every vector it holds has the width it must have. A stored policy is checked
    /// before it acts — an empty `action_bias` panicked, a normaliser of the wrong width
    /// evaluated silently wrong.
    pub fn check_fits(&self, obs_dim: usize, act_dim: usize) -> Result<(), String> {
        let width = |what: &str, got: usize, want: usize| {
            if got == want {
                Ok(())
            } else {
                Err(format!("{what} has {got} components, the env needs {want}"))
            }
        };
        match self {
            Policy::Gaussian {
                actor,
                action_scale,
                action_bias,
                log_std,
                obs_norm,
                ..
            } => {
                width("the actor's input", actor.input_dim(), obs_dim)?;
                width("the actor's output", actor.output_dim(), act_dim)?;
                width("action_scale", action_scale.len(), act_dim)?;
                width("action_bias", action_bias.len(), act_dim)?;
                width("log_std", log_std.len(), act_dim)?;
                if let Some(norm) = obs_norm {
                    width("obs_norm.mean", norm.mean.len(), obs_dim)?;
                    width("obs_norm.var", norm.var.len(), obs_dim)?;
                }
            }
            Policy::Squashed {
                actor,
                action_scale,
                action_bias,
            } => {
                width("the actor's input", actor.input_dim(), obs_dim)?;
                width("the actor's output", actor.output_dim(), 2 * act_dim)?;
                width("action_scale", action_scale.len(), act_dim)?;
                width("action_bias", action_bias.len(), act_dim)?;
            }
        }
        Ok(())
    }

    /// The network that acts (its [`Mlp::sizes`] are the config's widths).
    pub fn actor(&self) -> &Mlp {
        match self {
            Policy::Gaussian { actor, .. } | Policy::Squashed { actor, .. } => actor,
        }
    }

    fn actor_mut(&mut self) -> &mut Mlp {
        match self {
            Policy::Gaussian { actor, .. } | Policy::Squashed { actor, .. } => actor,
        }
    }

    /// The borrowed view.
    pub fn as_ref(&self) -> PolicyRef<'_> {
        match self {
            Policy::Gaussian {
                actor,
                action_scale,
                action_bias,
                obs_norm,
                ..
            } => PolicyRef::Gaussian {
                actor,
                action_scale,
                action_bias,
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
            PolicyRef::Gaussian {
                actor,
                action_scale,
                action_bias,
                obs_norm,
            } => {
                let input = match obs_norm {
                    Some(stats) => {
                        scratch.normalized.resize(observations.len(), 0.0);
                        stats.normalize(observations, &mut scratch.normalized);
                        &scratch.normalized[..]
                    }
                    None => observations,
                };
                let mean = actor.forward(input, batch, &mut scratch.mlp);
                command_from_unit(mean, action_scale, action_bias, &mut actions[..mean.len()]);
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

/// The env commands of unit actions (rows of `scale.len()` values): bias + scale·clamp(u,
/// −1, 1). A Gaussian's samples outside [−1, 1] clip to the bounds, as the env would clip
/// them; their log-probability stays that of the unclipped sample (CleanRL, SB3).
pub fn command_from_unit(unit: &[f32], scale: &[f32], bias: &[f32], commands: &mut [f32]) {
    let dim = scale.len();
    for (u, command) in unit.chunks_exact(dim).zip(commands.chunks_exact_mut(dim)) {
        for i in 0..dim {
            command[i] = bias[i] + scale[i] * u[i].clamp(-1.0, 1.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Activation;
    use crate::rng::{self, Purpose};

    fn policy() -> Policy {
        let mut init = rng::stream(3, Purpose::PolicyInit);
        let mut stats = RunningMeanStd::new(3);
        stats.update_batch(&[0.5, -1.25, 3.0, 0.1, 0.2, 0.3], 2);
        Policy::Gaussian {
            actor: Mlp::new(&[3, 5, 2], Activation::Tanh, 1.4, 0.01, &mut init),
            action_scale: vec![0.5, 1.6],
            action_bias: vec![0.5, 0.0],
            log_std: vec![-0.3, 0.1],
            obs_norm: Some(stats),
            reward_norm: None,
        }
    }

    #[test]
    fn blobs_round_trip_bit_for_bit() {
        let policy = policy();
        let blob = policy.to_blob();
        assert_eq!(&blob[..8], POLICY_BLOB_MAGIC);
        assert_eq!(Policy::from_blob(&blob).unwrap(), policy);
    }

    #[test]
    fn foreign_truncated_and_future_blobs_are_refused() {
        let blob = policy().to_blob();
        assert_eq!(
            Policy::from_blob(b"{\"type\":"),
            Err(PolicyBlobError::NotABlob)
        );
        for cut in [10, 20, blob.len() - 1] {
            assert!(
                matches!(
                    Policy::from_blob(&blob[..cut]),
                    Err(PolicyBlobError::Corrupt(_))
                ),
                "cut at {cut}"
            );
        }
        let mut future = blob.clone();
        future[8..12].copy_from_slice(&2u32.to_le_bytes());
        assert_eq!(Policy::from_blob(&future), Err(PolicyBlobError::Format(2)));
        let mut longer = blob;
        longer.extend_from_slice(&[0; 4]);
        assert!(matches!(
            Policy::from_blob(&longer),
            Err(PolicyBlobError::Corrupt(_))
        ));
    }

    #[test]
    fn unit_actions_map_to_the_bounds_and_clip_outside_them() {
        let mut commands = [0.0; 4];
        command_from_unit(
            &[0.0, 0.0, -3.0, 1.5],
            &[0.5, 1.6],
            &[0.5, 0.0],
            &mut commands,
        );
        assert_eq!(commands, [0.5, 0.0, 0.0, 1.6]);
    }
}
