//! PPO's settings: [`PpoConfig`] with SB3's defaults and the checks that name a bad
//! field, and how much experience one update uses ([`Rollout`]).

use crate::config::{ConfigError, check_hidden, check_positive, check_range};
use crate::env::EnvKind;
use crate::nn::Activation;
use serde::{Deserialize, Serialize};

/// How much experience one update uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Rollout {
    /// A fixed number of steps per env (SB3's `n_steps`, CleanRL's `num_steps`).
    Steps(usize),
    /// One update per finished episode (paper §5.2); needs `num_envs` = 1.
    Episode,
}

/// PPO hyperparameters. Defaults: CleanRL/SB3, with the paper's Table 1 where it has a
/// value (γ 0.99, hidden 256); [`PpoConfig::for_env`] gives Pendulum its own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Hidden layer widths of both networks (Table 1: 256).
    pub hidden: Vec<usize>,
    /// Hidden activation (CleanRL: tanh).
    pub activation: Activation,
    /// Adam step size (CleanRL: 3e-4).
    pub learning_rate: f32,
    /// Anneal the step size linearly to 0 over the budget (CleanRL: on; here off).
    pub anneal_lr: bool,
    /// Envs stepped in lockstep by one learner.
    pub num_envs: usize,
    /// Experience per update (default 2048 steps per env).
    pub rollout: Rollout,
    /// Discount γ (Table 1: 0.99).
    pub gamma: f64,
    /// GAE λ (0.95).
    pub gae_lambda: f64,
    /// Minibatch size (SB3: 64).
    pub minibatch_size: usize,
    /// Epochs over each rollout (10).
    pub update_epochs: usize,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// The clip bound ε of Eq. (20) (0.2); APPO's bandit replaces it per update.
    pub clip_coef: f32,
    /// Clip the value update to ±ε around the old value (SB3: off).
    pub clip_vloss: bool,
    /// Entropy bonus coefficient (0).
    pub ent_coef: f32,
    /// Value loss coefficient (0.5).
    pub vf_coef: f32,
    /// Global gradient-norm clip (0.5).
    pub max_grad_norm: f32,
    /// Adam ε (CleanRL and SB3: 1e-5).
    pub adam_eps: f32,
    /// Initial log-std of the Gaussian (0).
    pub log_std_init: f32,
    /// Running mean/std normalisation of observations (SB3's VecNormalize).
    pub normalize_obs: bool,
    /// Scale rewards by the std of the discounted return.
    pub normalize_reward: bool,
    /// Stop an update's epochs early when the approximate KL exceeds this.
    pub target_kl: Option<f32>,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            hidden: vec![256, 256],
            activation: Activation::Tanh,
            learning_rate: 3e-4,
            anneal_lr: false,
            num_envs: 1,
            rollout: Rollout::Steps(2048),
            gamma: 0.99,
            gae_lambda: 0.95,
            minibatch_size: 64,
            update_epochs: 10,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: false,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            adam_eps: 1e-5,
            log_std_init: 0.0,
            normalize_obs: true,
            normalize_reward: true,
            target_kl: None,
        }
    }
}

impl PpoConfig {
    /// Defaults for `env`. Pendulum starts from rl-baselines3-zoo's Pendulum-v1 settings
    /// with a plain Gaussian (no gSDE) — 4 envs, γ 0.9, λ 0.95, lr 1e-3, 10 epochs,
    /// minibatch 64, 64-64 tanh networks — and changes two things, measured by
    /// deterministic 10-episode evaluations after 200k steps (docs/LEARNERS.md):
    /// * linear LR annealing (CleanRL's default): without it the plain Gaussian is
    ///   unreliable across seeds (seeds 0–4: mean −404 without, −172 with);
    /// * 256 steps per env per rollout instead of 1024: as good for PPO (seeds 0–3: −173)
    ///   and four times the updates, hence bandit pulls, for APPO (arms6: −170 against −270).
    ///
    /// The AUV keeps CleanRL/SB3's values but stops an update's epochs once the
    /// approximate KL passes 0.02 (`experiments/ppo_auv_hypotheses.json`, five seeds,
    /// docs/LEARNERS.md): without it runs lost their exploration (σ ≈ 0.03–0.1) and fell
    /// 17–71 points below their best 100-episode success; with it every seed ended at
    /// 82–85 % success (mean 83 %, against 68 %) and none fell more than 9 points.
    pub fn for_env(env: EnvKind) -> Self {
        match env {
            EnvKind::Auv => PpoConfig {
                target_kl: Some(0.02),
                ..PpoConfig::default()
            },
            EnvKind::Pendulum => PpoConfig {
                hidden: vec![64, 64],
                learning_rate: 1e-3,
                num_envs: 4,
                rollout: Rollout::Steps(256),
                gamma: 0.9,
                anneal_lr: true,
                ..PpoConfig::default()
            },
        }
    }

    /// Rejects out-of-range values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_hidden("hidden", &self.hidden)?;
        check_positive("learning_rate", self.learning_rate as f64)?;
        if !(1..=1024).contains(&self.num_envs) {
            return Err(ConfigError::new("num_envs", "must be in [1, 1024]"));
        }
        match self.rollout {
            Rollout::Steps(0) => return Err(ConfigError::new("rollout.steps", "must be positive")),
            // The rollout storage is allocated up front: rollout × envs transitions.
            Rollout::Steps(steps) if steps.saturating_mul(self.num_envs) > MAX_ROLLOUT => {
                return Err(ConfigError::new(
                    "rollout.steps",
                    format!(
                        "rollout.steps × num_envs must be at most {MAX_ROLLOUT} transitions, got {steps} × {}",
                        self.num_envs
                    ),
                ));
            }
            Rollout::Episode if self.num_envs != 1 => {
                return Err(ConfigError::new(
                    "rollout",
                    "\"episode\" rollouts need num_envs = 1",
                ));
            }
            _ => {}
        }
        check_range("gamma", self.gamma, 0.0, 1.0)?;
        check_range("gae_lambda", self.gae_lambda, 0.0, 1.0)?;
        if self.minibatch_size > MAX_ROLLOUT || self.update_epochs > 10_000 {
            return Err(ConfigError::new(
                "minibatch_size",
                format!(
                    "minibatch_size must be at most {MAX_ROLLOUT} and update_epochs at most 10000"
                ),
            ));
        }
        if self.minibatch_size == 0 || self.update_epochs == 0 {
            return Err(ConfigError::new(
                "minibatch_size",
                "minibatch_size and update_epochs must be positive",
            ));
        }
        check_range("clip_coef", self.clip_coef as f64, 1e-6, 10.0)?;
        check_range("ent_coef", self.ent_coef as f64, 0.0, 10.0)?;
        check_range("vf_coef", self.vf_coef as f64, 0.0, 100.0)?;
        check_positive("max_grad_norm", self.max_grad_norm as f64)?;
        check_positive("adam_eps", self.adam_eps as f64)?;
        check_range("log_std_init", self.log_std_init as f64, -20.0, 5.0)?;
        if let Some(kl) = self.target_kl {
            check_positive("target_kl", kl as f64)?;
        }
        Ok(())
    }
}

/// The most transitions one rollout may hold (its storage is allocated before training).
pub const MAX_ROLLOUT: usize = 1_000_000;
