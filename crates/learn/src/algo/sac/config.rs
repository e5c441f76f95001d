//! SAC's settings: [`SacConfig`] with CleanRL's defaults and the checks that name a bad
//! field.

use crate::config::{ConfigError, check_hidden, check_positive, check_range};
use crate::env::EnvKind;
use crate::nn::Activation;
use serde::{Deserialize, Serialize};

/// SAC hyperparameters; defaults are CleanRL's, [`SacConfig::for_env`] gives Pendulum
/// rl-baselines3-zoo's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Hidden widths of the actor and both Q networks (Table 1: 256).
    pub hidden: Vec<usize>,
    /// Hidden activation (ReLU).
    pub activation: Activation,
    /// Replay capacity (1e6; never more than the budget can fill).
    pub buffer_size: usize,
    /// Discount γ (Table 1: 0.99).
    pub gamma: f64,
    /// Polyak coefficient τ of the target networks (0.005).
    pub tau: f32,
    /// Minibatch size (256).
    pub batch_size: usize,
    /// Uniformly random actions for this many steps before learning (CleanRL: 5000).
    pub learning_starts: u64,
    /// Actor step size (3e-4).
    pub policy_lr: f32,
    /// Q-network and α step size (1e-3).
    pub q_lr: f32,
    /// Actor (and α) updates happen every this many steps, that many at a time (2).
    pub policy_frequency: u64,
    /// Target networks are averaged every this many steps (1).
    pub target_network_frequency: u64,
    /// Gradient steps per env step (the update-to-data ratio, 1).
    pub gradient_steps: usize,
    /// The entropy coefficient α if `autotune` is off, its initial value if on (1.0).
    pub alpha: f32,
    /// Tune α towards the target entropy.
    pub autotune: bool,
    /// Target entropy; `None` means −|A|.
    pub target_entropy: Option<f32>,
    /// Adam ε (PyTorch's default 1e-8).
    pub adam_eps: f32,
    /// A diagnostics record ([`SacDiagnostics`]) every this many env steps; unset means
    /// [`DEFAULT_LOG_EVERY`]. It changes what is stored, never what is learned; left out of
    /// the config (and so of the job key) while unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub log_every: Option<u64>,
}

/// Env steps between two SAC diagnostics records by default: a 1000-episode AUV run
/// (≈ 0.3–1 M steps) stores a few thousand, a Pendulum run one per episode or so.
pub const DEFAULT_LOG_EVERY: u64 = 250;

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            hidden: vec![256, 256],
            activation: Activation::Relu,
            buffer_size: 1_000_000,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            learning_starts: 5000,
            policy_lr: 3e-4,
            q_lr: 1e-3,
            policy_frequency: 2,
            target_network_frequency: 1,
            gradient_steps: 1,
            alpha: 1.0,
            autotune: true,
            target_entropy: None,
            adam_eps: 1e-8,
            log_every: None,
        }
    }
}

impl SacConfig {
    /// Defaults for `env`. Pendulum follows rl-baselines3-zoo's SAC Pendulum-v1 (lr 1e-3
    /// everywhere, learning from step 100, one actor update per step).
    pub fn for_env(env: EnvKind) -> Self {
        match env {
            EnvKind::Auv => SacConfig::default(),
            EnvKind::Pendulum => SacConfig {
                learning_starts: 100,
                policy_lr: 1e-3,
                policy_frequency: 1,
                ..Default::default()
            },
        }
    }

    /// Rejects out-of-range values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_hidden("hidden", &self.hidden)?;
        // Both are allocated before training.
        if self.buffer_size > 10_000_000 || self.batch_size > 65_536 {
            return Err(ConfigError::new(
                "buffer_size",
                "buffer_size must be at most 10000000 and batch_size at most 65536",
            ));
        }
        if self.buffer_size == 0 || self.batch_size == 0 {
            return Err(ConfigError::new(
                "batch_size",
                "buffer_size and batch_size must be positive",
            ));
        }
        check_range("gamma", self.gamma, 0.0, 1.0)?;
        check_range("tau", self.tau as f64, 0.0, 1.0)?;
        check_positive("policy_lr", self.policy_lr as f64)?;
        check_positive("q_lr", self.q_lr as f64)?;
        if self.policy_frequency == 0
            || self.target_network_frequency == 0
            || self.gradient_steps == 0
        {
            return Err(ConfigError::new(
                "policy_frequency",
                "policy_frequency, target_network_frequency and gradient_steps must be positive",
            ));
        }
        check_positive("alpha", self.alpha as f64)?;
        check_positive("adam_eps", self.adam_eps as f64)?;
        if self.log_every == Some(0) {
            return Err(ConfigError::new(
                "log_every",
                "log_every must be a positive number of env steps",
            ));
        }
        Ok(())
    }
}
