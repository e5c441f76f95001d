//! Proximal policy optimisation (Schulman et al. 2017), as CleanRL's
//! `ppo_continuous_action.py` and SB3's `PPO`, with SB3's value bootstrap at time-limit
//! truncation.
//!
//! Read in order: [`PpoConfig`]; the networks (a tanh MLP for the Gaussian mean with a
//! state-independent log-std, a tanh MLP for the value); [`Ppo::collect`] (the rollout
//! into `[T × N]` storage); [`Ppo::update`] (GAE, then epochs of shuffled minibatches with
//! the clipped surrogate of paper Eq. 20); [`train`], the loop. The losses are the free
//! functions [`clipped_surrogate`] and [`value_loss`], written with their gradients.

use super::policy::{Policy, PolicyRef, command_from_unit};
use super::{
    Budget, Checkpoints, Diagnostics, EpisodeRecord, EventSink, LearnerState, PpoDiagnostics,
    RunConfig, TrainError, TrainEvent, TrainOutcome, UpdateRecord,
};
use crate::config::{ConfigError, check_hidden, check_positive, check_range};
use crate::env::{Env, EnvKind, MAX_REWARD_TERMS};
use crate::nn::dist::gaussian;
use crate::nn::mlp::standard_normal;
use crate::nn::{Activation, Adam, Mlp, MlpScratch, RewardScaler, RunningMeanStd, clip_grad_norm};
use crate::rng::{self, ChaCha8Rng, Purpose};
use rand::RngExt;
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

/// Loss and diagnostics of the clipped surrogate on one minibatch.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SurrogateStats {
    /// mean_i max(−Aᵢ rᵢ, −Aᵢ clip(rᵢ, 1 − ε, 1 + ε)), the negated Eq. (20).
    pub loss: f32,
    /// mean((r − 1) − log r), the low-variance KL estimator CleanRL reports.
    pub approx_kl: f32,
    /// mean(−log r), CleanRL's `old_approx_kl`.
    pub old_approx_kl: f32,
    /// Fraction of samples with |r − 1| > ε.
    pub clip_fraction: f32,
}

/// The clipped surrogate (to minimise) and its gradient with respect to each sample's new
/// log-probability, written into `d_new_log_prob`.
///
/// With r = exp(log π_new − log π_old): when the unclipped term is the larger of the two,
/// ∂/∂log π_new = −A·r/B; otherwise the clipped term is active and constant in r.
pub fn clipped_surrogate(
    new_log_prob: &[f32],
    old_log_prob: &[f32],
    advantages: &[f32],
    clip: f32,
    d_new_log_prob: &mut [f32],
) -> SurrogateStats {
    let batch = new_log_prob.len() as f32;
    let (mut loss, mut kl, mut naive_kl, mut clipped) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for i in 0..new_log_prob.len() {
        let log_ratio = new_log_prob[i] - old_log_prob[i];
        let ratio = crate::math::expf(log_ratio);
        let a = advantages[i];
        let pg_loss1 = -a * ratio;
        let pg_loss2 = -a * ratio.clamp(1.0 - clip, 1.0 + clip);
        loss += pg_loss1.max(pg_loss2) as f64;
        d_new_log_prob[i] = if pg_loss1 >= pg_loss2 {
            -a * ratio / batch
        } else {
            0.0
        };
        kl += ((ratio - 1.0) - log_ratio) as f64;
        naive_kl -= log_ratio as f64;
        clipped += ((ratio - 1.0).abs() > clip) as usize;
    }
    SurrogateStats {
        loss: (loss / batch as f64) as f32,
        approx_kl: (kl / batch as f64) as f32,
        old_approx_kl: (naive_kl / batch as f64) as f32,
        clip_fraction: clipped as f32 / batch,
    }
}

/// 1 − Var(R − V) / Var(R), CleanRL's explained variance of the critic's V against the
/// GAE returns R (1: perfect; 0: no better than a constant; NaN when R is constant).
pub fn explained_variance(values: &[f32], returns: &[f32]) -> f64 {
    let n = values.len() as f64;
    let (mut sum_r, mut sum_e) = (0.0f64, 0.0f64);
    for (&v, &r) in values.iter().zip(returns) {
        sum_r += r as f64;
        sum_e += (r - v) as f64;
    }
    let (mean_r, mean_e) = (sum_r / n, sum_e / n);
    let (mut var_r, mut var_e) = (0.0f64, 0.0f64);
    for (&v, &r) in values.iter().zip(returns) {
        var_r += (r as f64 - mean_r).powi(2);
        var_e += ((r - v) as f64 - mean_e).powi(2);
    }
    if var_r == 0.0 {
        return f64::NAN;
    }
    1.0 - var_e / var_r
}

/// The value loss ½·mean((V − R)²), or with `clip` = Some(ε) SB3's clipped form
/// ½·mean(max((V − R)², (V_old + clip(V − V_old, ±ε) − R)²)); writes ∂loss/∂V.
pub fn value_loss(
    values: &[f32],
    returns: &[f32],
    old_values: &[f32],
    clip: Option<f32>,
    d_values: &mut [f32],
) -> f32 {
    let batch = values.len() as f32;
    let mut loss = 0.0f64;
    for i in 0..values.len() {
        let unclipped = values[i] - returns[i];
        match clip {
            None => {
                loss += 0.5 * (unclipped * unclipped) as f64;
                d_values[i] = unclipped / batch;
            }
            Some(eps) => {
                let delta = values[i] - old_values[i];
                let clipped = old_values[i] + delta.clamp(-eps, eps) - returns[i];
                if unclipped * unclipped >= clipped * clipped {
                    loss += 0.5 * (unclipped * unclipped) as f64;
                    d_values[i] = unclipped / batch;
                } else {
                    loss += 0.5 * (clipped * clipped) as f64;
                    d_values[i] = if delta.abs() < eps {
                        clipped / batch
                    } else {
                        0.0
                    };
                }
            }
        }
    }
    (loss / batch as f64) as f32
}

/// Everything a [`Ppo`] learner's future depends on between two updates. The rollout
/// storage is empty there (the next rollout overwrites it), so only the networks,
/// optimisers, normalisers, streams, envs and the episodes in progress are kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PpoState {
    actor: Mlp,
    log_std: Vec<f32>,
    critic: Mlp,
    actor_opt: Adam,
    log_std_opt: Adam,
    critic_opt: Adam,
    obs_rms: RunningMeanStd,
    reward_scaler: RewardScaler,
    reset_rngs: Vec<ChaCha8Rng>,
    action_rng: ChaCha8Rng,
    minibatch_rng: ChaCha8Rng,
    /// The minibatch permutation, shuffled in place update after update.
    indices: Vec<u32>,
    envs: Vec<serde_json::Value>,
    raw_obs: Vec<f32>,
    next_obs: Vec<f32>,
    episode_return: Vec<f64>,
    episode_length: Vec<u32>,
    episode_terms: Vec<[f64; MAX_REWARD_TERMS]>,
    /// Episodes finished.
    pub episodes: u64,
    /// Training env steps taken.
    pub env_steps: u64,
    /// Updates made.
    pub updates: u64,
}

/// What stopped a rollout.
pub(crate) enum Collected {
    /// The rollout is full.
    Full,
    /// The budget is used up (the rollout may be partial).
    BudgetDone,
    /// The sink asked to stop.
    Stopped,
}

/// The PPO learner: envs, networks, optimisers, normalisers and rollout storage.
/// APPO drives the same learner with a bandit choosing `clip` for each [`Ppo::update`].
pub(crate) struct Ppo {
    config: PpoConfig,
    envs: Vec<Box<dyn Env>>,
    reset_rngs: Vec<ChaCha8Rng>,
    action_rng: ChaCha8Rng,
    minibatch_rng: ChaCha8Rng,
    obs_dim: usize,
    act_dim: usize,
    /// The actor acts in [−1, 1] per dimension; commands are bias + scale·u.
    action_scale: Vec<f32>,
    action_bias: Vec<f32>,

    actor: Mlp,
    log_std: Vec<f32>,
    critic: Mlp,
    actor_opt: Adam,
    log_std_opt: Adam,
    critic_opt: Adam,
    obs_rms: RunningMeanStd,
    reward_scaler: RewardScaler,

    // Rollout storage, [T × N] row-major (time-major), allocated once.
    capacity: usize,
    steps: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    rewards: Vec<f32>,
    dones: Vec<f32>,
    values: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    /// (flat index, normalised final observation) of each truncated transition.
    truncations: Vec<usize>,
    truncated_obs: Vec<f32>,

    // The live state of the N envs.
    raw_obs: Vec<f32>,
    next_obs: Vec<f32>,
    next_values: Vec<f32>,
    episode_return: Vec<f64>,
    episode_length: Vec<u32>,
    episode_terms: Vec<[f64; MAX_REWARD_TERMS]>,

    // Scratch.
    actor_scratch: MlpScratch,
    critic_scratch: MlpScratch,
    noise: Vec<f32>,
    step_actions: Vec<f32>,
    step_commands: Vec<f32>,
    indices: Vec<u32>,
    mb_obs: Vec<f32>,
    mb_actions: Vec<f32>,
    mb_log_probs: Vec<f32>,
    mb_advantages: Vec<f32>,
    mb_returns: Vec<f32>,
    mb_values: Vec<f32>,
    new_log_probs: Vec<f32>,
    d_log_probs: Vec<f32>,
    d_means: Vec<f32>,
    d_values: Vec<f32>,
    actor_grads: Vec<f32>,
    log_std_grads: Vec<f32>,
    critic_grads: Vec<f32>,

    pub(crate) episodes: u64,
    pub(crate) env_steps: u64,
    pub(crate) updates: u64,
}

impl Ppo {
    /// A learner for `run` (whose `ppo` section is used), all streams from `run.seed`.
    pub(crate) fn new(run: &RunConfig) -> Result<Self, ConfigError> {
        let config = run.ppo.clone();
        let n = config.num_envs;
        let envs: Vec<Box<dyn Env>> = (0..n)
            // One layout seed: every env walks the run's layout schedule (for `easy`, the
            // one site); their starts come from their own reset streams.
            .map(|_| run.env.build(run.seed))
            .collect::<Result<_, _>>()?;
        let spec = envs[0].spec().clone();
        let (action_scale, action_bias) = spec.action_scale_bias();
        let (obs_dim, act_dim) = (spec.observation_dim(), spec.action_dim());
        let horizon = match config.rollout {
            Rollout::Steps(steps) => steps,
            Rollout::Episode => spec.max_episode_steps as usize,
        };
        let capacity = horizon * n;

        let mut init_rng = rng::stream(run.seed, Purpose::PolicyInit);
        let sqrt2 = std::f64::consts::SQRT_2;
        let mut sizes = vec![obs_dim];
        sizes.extend(&config.hidden);
        let actor = Mlp::new(
            &[&sizes[..], &[act_dim]].concat(),
            config.activation,
            sqrt2,
            0.01,
            &mut init_rng,
        );
        let critic = Mlp::new(
            &[&sizes[..], &[1]].concat(),
            config.activation,
            sqrt2,
            1.0,
            &mut init_rng,
        );
        let lr = config.learning_rate;
        let eps = config.adam_eps;
        let batch_capacity = capacity.max(config.minibatch_size).max(n);
        Ok(Ppo {
            actor_opt: Adam::new(actor.num_params(), lr, eps),
            log_std_opt: Adam::new(act_dim, lr, eps),
            critic_opt: Adam::new(critic.num_params(), lr, eps),
            actor_scratch: MlpScratch::new(&actor, batch_capacity),
            critic_scratch: MlpScratch::new(&critic, batch_capacity),
            actor_grads: vec![0.0; actor.num_params()],
            critic_grads: vec![0.0; critic.num_params()],
            log_std: vec![config.log_std_init; act_dim],
            log_std_grads: vec![0.0; act_dim],
            obs_rms: RunningMeanStd::new(obs_dim),
            reward_scaler: RewardScaler::new(n, config.gamma),
            reset_rngs: (0..n as u64)
                .map(|i| rng::substream(run.seed, Purpose::EnvReset, i))
                .collect(),
            action_rng: rng::stream(run.seed, Purpose::ActionSampling),
            minibatch_rng: rng::stream(run.seed, Purpose::Minibatch),
            capacity,
            steps: 0,
            obs: vec![0.0; capacity * obs_dim],
            actions: vec![0.0; capacity * act_dim],
            log_probs: vec![0.0; capacity],
            rewards: vec![0.0; capacity],
            dones: vec![0.0; capacity],
            values: vec![0.0; capacity],
            advantages: vec![0.0; capacity],
            returns: vec![0.0; capacity],
            truncations: Vec::with_capacity(capacity),
            truncated_obs: vec![0.0; capacity * obs_dim],
            raw_obs: vec![0.0; n * obs_dim],
            next_obs: vec![0.0; n * obs_dim],
            next_values: vec![0.0; n],
            episode_return: vec![0.0; n],
            episode_length: vec![0; n],
            episode_terms: vec![[0.0; MAX_REWARD_TERMS]; n],
            noise: vec![0.0; n * act_dim],
            step_actions: vec![0.0; n * act_dim],
            step_commands: vec![0.0; n * act_dim],
            indices: (0..capacity as u32).collect(),
            mb_obs: vec![0.0; config.minibatch_size * obs_dim],
            mb_actions: vec![0.0; config.minibatch_size * act_dim],
            mb_log_probs: vec![0.0; config.minibatch_size],
            mb_advantages: vec![0.0; config.minibatch_size],
            mb_returns: vec![0.0; config.minibatch_size],
            mb_values: vec![0.0; config.minibatch_size],
            new_log_probs: vec![0.0; config.minibatch_size],
            d_log_probs: vec![0.0; config.minibatch_size],
            d_means: vec![0.0; config.minibatch_size * act_dim],
            d_values: vec![0.0; config.minibatch_size],
            episodes: 0,
            env_steps: 0,
            updates: 0,
            envs,
            obs_dim,
            act_dim,
            action_scale,
            action_bias,
            actor,
            critic,
            config,
        })
    }

    /// The learner's state between updates (see [`PpoState`]).
    pub(crate) fn state(&self) -> PpoState {
        PpoState {
            actor: self.actor.clone(),
            log_std: self.log_std.clone(),
            critic: self.critic.clone(),
            actor_opt: self.actor_opt.clone(),
            log_std_opt: self.log_std_opt.clone(),
            critic_opt: self.critic_opt.clone(),
            obs_rms: self.obs_rms.clone(),
            reward_scaler: self.reward_scaler.clone(),
            reset_rngs: self.reset_rngs.clone(),
            action_rng: self.action_rng.clone(),
            minibatch_rng: self.minibatch_rng.clone(),
            indices: self.indices.clone(),
            envs: self.envs.iter().map(|e| e.snapshot()).collect(),
            raw_obs: self.raw_obs.clone(),
            next_obs: self.next_obs.clone(),
            episode_return: self.episode_return.clone(),
            episode_length: self.episode_length.clone(),
            episode_terms: self.episode_terms.clone(),
            episodes: self.episodes,
            env_steps: self.env_steps,
            updates: self.updates,
        }
    }

    /// Continues from `state` instead of [`Ppo::start`]; refuses a state whose shapes do
    /// not fit this learner's config.
    pub(crate) fn restore(&mut self, state: PpoState) -> Result<(), TrainError> {
        let fits = state.actor.num_params() == self.actor.num_params()
            && state.critic.num_params() == self.critic.num_params()
            && state.log_std.len() == self.log_std.len()
            && state.indices.len() == self.indices.len()
            && state.envs.len() == self.envs.len()
            && state.raw_obs.len() == self.raw_obs.len()
            && state.next_obs.len() == self.next_obs.len()
            && state.reset_rngs.len() == self.reset_rngs.len();
        if !fits {
            return Err(TrainError::Resume(
                "the PPO state's sizes differ from this config's networks or envs".into(),
            ));
        }
        for (env, snapshot) in self.envs.iter_mut().zip(&state.envs) {
            env.restore(snapshot)
                .map_err(|e| TrainError::Resume(e.to_string()))?;
        }
        self.actor = state.actor;
        self.log_std = state.log_std;
        self.critic = state.critic;
        self.actor_opt = state.actor_opt;
        self.log_std_opt = state.log_std_opt;
        self.critic_opt = state.critic_opt;
        self.obs_rms = state.obs_rms;
        self.reward_scaler = state.reward_scaler;
        self.reset_rngs = state.reset_rngs;
        self.action_rng = state.action_rng;
        self.minibatch_rng = state.minibatch_rng;
        self.indices = state.indices;
        self.raw_obs = state.raw_obs;
        self.next_obs = state.next_obs;
        self.episode_return = state.episode_return;
        self.episode_length = state.episode_length;
        self.episode_terms = state.episode_terms;
        self.episodes = state.episodes;
        self.env_steps = state.env_steps;
        self.updates = state.updates;
        Ok(())
    }

    /// Starts the run afresh, or from `resume`.
    pub(crate) fn begin(&mut self, resume: Option<PpoState>) -> Result<(), TrainError> {
        match resume {
            Some(state) => self.restore(state),
            None => {
                self.start();
                Ok(())
            }
        }
    }

    /// Resets every env and normalises the first observations.
    pub(crate) fn start(&mut self) {
        let d = self.obs_dim;
        for (i, env) in self.envs.iter_mut().enumerate() {
            env.reset(
                &mut self.reset_rngs[i],
                &mut self.raw_obs[i * d..(i + 1) * d],
            );
        }
        self.observe();
    }

    /// Merges the live raw observations into the statistics and normalises them.
    fn observe(&mut self) {
        if self.config.normalize_obs {
            self.obs_rms.update_batch(&self.raw_obs, self.envs.len());
            self.obs_rms.normalize(&self.raw_obs, &mut self.next_obs);
        } else {
            self.next_obs.copy_from_slice(&self.raw_obs);
        }
    }

    /// The current policy, borrowed.
    pub(crate) fn policy(&self) -> PolicyRef<'_> {
        PolicyRef::Gaussian {
            actor: &self.actor,
            action_scale: &self.action_scale,
            action_bias: &self.action_bias,
            obs_norm: self.config.normalize_obs.then_some(&self.obs_rms),
        }
    }

    /// The current policy, owned, for saving.
    pub(crate) fn to_policy(&self) -> Policy {
        Policy::Gaussian {
            actor: self.actor.clone(),
            action_scale: self.action_scale.clone(),
            action_bias: self.action_bias.clone(),
            log_std: self.log_std.clone(),
            obs_norm: self.config.normalize_obs.then(|| self.obs_rms.clone()),
            reward_norm: self
                .config
                .normalize_reward
                .then(|| self.reward_scaler.return_stats.clone()),
        }
    }

    /// Collects experience until the rollout is full, the budget is used up, or the sink
    /// stops the run.
    pub(crate) fn collect(&mut self, budget: &Budget, sink: &mut EventSink<'_>) -> Collected {
        let (n, d, a) = (self.envs.len(), self.obs_dim, self.act_dim);
        self.steps = 0;
        self.truncations.clear();
        loop {
            let t = self.steps;
            let row = t * n;
            self.obs[row * d..(row + n) * d].copy_from_slice(&self.next_obs);

            // Sample a ~ N(μ(s), σ²) for every env at once.
            let means = self
                .actor
                .forward(&self.next_obs, n, &mut self.actor_scratch);
            for eps in self.noise.iter_mut() {
                *eps = standard_normal(&mut self.action_rng) as f32;
            }
            for i in 0..n {
                let (mean, noise) = (&means[i * a..(i + 1) * a], &self.noise[i * a..(i + 1) * a]);
                let action = &mut self.step_actions[i * a..(i + 1) * a];
                gaussian::sample(mean, &self.log_std, noise, action);
                self.log_probs[row + i] = gaussian::log_prob(mean, &self.log_std, action);
            }
            self.actions[row * a..(row + n) * a].copy_from_slice(&self.step_actions);
            command_from_unit(
                &self.step_actions,
                &self.action_scale,
                &self.action_bias,
                &mut self.step_commands,
            );

            let mut episode_ended = false;
            let mut stop = false;
            for i in 0..n {
                let obs = &mut self.raw_obs[i * d..(i + 1) * d];
                let step = self.envs[i].step(&self.step_commands[i * a..(i + 1) * a], obs);
                self.envs[i].spec().hide_episode_flags(obs);
                self.env_steps += 1;
                self.episode_return[i] += step.reward;
                self.episode_length[i] += 1;
                for (sum, term) in self.episode_terms[i].iter_mut().zip(step.info.reward_terms) {
                    *sum += term;
                }
                let reward = if self.config.normalize_reward {
                    self.reward_scaler.scale(i, step.reward, step.done())
                } else {
                    step.reward
                };
                self.rewards[row + i] = reward as f32;
                self.dones[row + i] = if step.done() { 1.0 } else { 0.0 };
                if step.done() {
                    if step.truncated {
                        // Bootstrap from the final observation (normalised in `update`).
                        let k = self.truncations.len();
                        self.truncated_obs[k * d..(k + 1) * d].copy_from_slice(obs);
                        self.truncations.push(row + i);
                    }
                    let record = EpisodeRecord {
                        index: self.episodes,
                        env_steps: self.env_steps,
                        episode_return: self.episode_return[i],
                        length: self.episode_length[i],
                        outcome: step.info.outcome,
                        reward_terms: self.episode_terms[i],
                        targets_reached: step.info.targets_reached,
                    };
                    self.episodes += 1;
                    self.episode_return[i] = 0.0;
                    self.episode_length[i] = 0;
                    self.episode_terms[i] = [0.0; MAX_REWARD_TERMS];
                    episode_ended = true;
                    stop |= sink(TrainEvent::EpisodeFinished(record)).is_break();
                    self.envs[i].reset(&mut self.reset_rngs[i], obs);
                }
            }
            // Terminal observations are normalised with the statistics of this step, as
            // SB3's VecNormalize does; their raw copies waited in `truncated_obs`.
            let first_new = self.truncations.partition_point(|&idx| idx < row);
            self.observe();
            if self.config.normalize_obs {
                for k in first_new..self.truncations.len() {
                    self.obs_rms
                        .normalize_in_place(&mut self.truncated_obs[k * d..(k + 1) * d]);
                }
            }
            self.steps += 1;
            if stop {
                return Collected::Stopped;
            }
            if budget.exhausted(self.episodes, self.env_steps) {
                return Collected::BudgetDone;
            }
            let full = match self.config.rollout {
                Rollout::Steps(_) => self.steps * n >= self.capacity,
                Rollout::Episode => episode_ended || self.steps * n >= self.capacity,
            };
            if full {
                return Collected::Full;
            }
        }
    }

    /// GAE over the collected rollout, then `update_epochs` epochs of minibatch steps
    /// with clip bound `clip` (Eq. 20).
    pub(crate) fn update(
        &mut self,
        clip: f32,
        budget: &Budget,
    ) -> Result<UpdateRecord, TrainError> {
        let (n, d, a) = (self.envs.len(), self.obs_dim, self.act_dim);
        let len = self.steps * n;
        let config = &self.config;
        let gamma = config.gamma as f32;

        // V(s_t) for the whole rollout in one batch: the critic has not changed since the
        // observations were stored.
        let values = self
            .critic
            .forward(&self.obs[..len * d], len, &mut self.critic_scratch);
        self.values[..len].copy_from_slice(values);
        // Time-limit truncation is not a terminal state: add γ·V(s_final) to its reward.
        let truncated = self.truncations.len();
        if truncated > 0 {
            let v = self.critic.forward(
                &self.truncated_obs[..truncated * d],
                truncated,
                &mut self.critic_scratch,
            );
            for (k, &idx) in self.truncations.iter().enumerate() {
                self.rewards[idx] += gamma * v[k];
            }
        }
        let next_values = self
            .critic
            .forward(&self.next_obs, n, &mut self.critic_scratch);
        self.next_values.copy_from_slice(next_values);

        // GAE(λ), reversed over time (Schulman et al. 2016).
        let lambda = config.gae_lambda as f32;
        for i in 0..n {
            let mut last_gae_lam = 0.0;
            for t in (0..self.steps).rev() {
                let idx = t * n + i;
                let next_non_terminal = 1.0 - self.dones[idx];
                let next_value = if t + 1 == self.steps {
                    self.next_values[i]
                } else {
                    self.values[idx + n]
                };
                let delta =
                    self.rewards[idx] + gamma * next_value * next_non_terminal - self.values[idx];
                last_gae_lam = delta + gamma * lambda * next_non_terminal * last_gae_lam;
                self.advantages[idx] = last_gae_lam;
                self.returns[idx] = last_gae_lam + self.values[idx];
            }
        }

        let lr = if config.anneal_lr {
            (budget.remaining_fraction(self.episodes, self.env_steps) as f32) * config.learning_rate
        } else {
            config.learning_rate
        };
        for opt in [
            &mut self.actor_opt,
            &mut self.log_std_opt,
            &mut self.critic_opt,
        ] {
            opt.lr = lr;
        }

        let (mb_size, epochs, norm_adv) =
            (config.minibatch_size, config.update_epochs, config.norm_adv);
        let (max_grad_norm, target_kl) = (config.max_grad_norm, config.target_kl);
        let explained_variance = explained_variance(&self.values[..len], &self.returns[..len]);
        let (mut pg_sum, mut v_sum, mut ent_sum, mut clipped_sum, mut norm_sum) =
            (0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut last, mut minibatches, mut epochs_run) = (SurrogateStats::default(), 0u32, 0u32);
        // Taken out while the minibatch steps borrow the learner; put back below.
        let mut all_indices = std::mem::take(&mut self.indices);
        let indices = &mut all_indices[..len];
        for (i, slot) in indices.iter_mut().enumerate() {
            *slot = i as u32;
        }
        for _ in 0..epochs {
            epochs_run += 1;
            shuffle(indices, &mut self.minibatch_rng);
            for chunk in indices.chunks(mb_size) {
                let m = chunk.len();
                for (j, &idx) in chunk.iter().enumerate() {
                    let idx = idx as usize;
                    self.mb_obs[j * d..(j + 1) * d]
                        .copy_from_slice(&self.obs[idx * d..(idx + 1) * d]);
                    self.mb_actions[j * a..(j + 1) * a]
                        .copy_from_slice(&self.actions[idx * a..(idx + 1) * a]);
                    self.mb_log_probs[j] = self.log_probs[idx];
                    self.mb_advantages[j] = self.advantages[idx];
                    self.mb_returns[j] = self.returns[idx];
                    self.mb_values[j] = self.values[idx];
                }
                if norm_adv && m > 1 {
                    let adv = &mut self.mb_advantages[..m];
                    let mean = adv.iter().sum::<f32>() / m as f32;
                    // torch.std is the unbiased estimate.
                    let std = (adv.iter().map(|x| (x - mean).powi(2)).sum::<f32>()
                        / (m - 1) as f32)
                        .sqrt();
                    adv.iter_mut().for_each(|x| *x = (*x - mean) / (std + 1e-8));
                }

                let (surrogate, v_loss, entropy) = self.minibatch_gradients(m, clip);
                if !(surrogate.loss.is_finite() && v_loss.is_finite()) {
                    self.indices = all_indices;
                    return Err(TrainError::NonFinite {
                        what: "PPO loss",
                        update: self.updates,
                        env_steps: self.env_steps,
                    });
                }
                let grad_norm = clip_grad_norm(
                    &mut [
                        &mut self.actor_grads,
                        &mut self.log_std_grads,
                        &mut self.critic_grads,
                    ],
                    max_grad_norm,
                );
                self.actor_opt
                    .step(&mut self.actor.params, &self.actor_grads);
                self.log_std_opt
                    .step(&mut self.log_std, &self.log_std_grads);
                self.critic_opt
                    .step(&mut self.critic.params, &self.critic_grads);

                pg_sum += surrogate.loss as f64;
                v_sum += v_loss as f64;
                ent_sum += entropy as f64;
                clipped_sum += surrogate.clip_fraction as f64;
                norm_sum += grad_norm as f64;
                last = surrogate;
                minibatches += 1;
            }
            if target_kl.is_some_and(|target| last.approx_kl > target) {
                break;
            }
        }
        self.indices = all_indices;
        let steps = minibatches.max(1) as f64;
        let record = UpdateRecord {
            update: self.updates,
            env_steps: self.env_steps,
            diagnostics: Diagnostics::Ppo(PpoDiagnostics {
                policy_loss: pg_sum / steps,
                value_loss: v_sum / steps,
                entropy: ent_sum / steps,
                approx_kl: last.approx_kl as f64,
                old_approx_kl: last.old_approx_kl as f64,
                clip_fraction: clipped_sum / steps,
                explained_variance,
                grad_norm: norm_sum / steps,
                learning_rate: as_written(lr),
                clip: as_written(clip),
                epochs: epochs_run,
                minibatches,
            }),
        };
        self.updates += 1;
        Ok(record)
    }

    /// The minibatch step's loss and gradients on the first `m` rows of the `mb_*`
    /// buffers: L = −clipped surrogate(ε = `clip`) − ent_coef·H + vf_coef·value loss, its
    /// gradient written into `actor_grads`, `log_std_grads` and `critic_grads` (before
    /// the joint norm clip). Returns the surrogate's statistics, the value loss and H.
    fn minibatch_gradients(&mut self, m: usize, clip: f32) -> (SurrogateStats, f32, f32) {
        let (d, a) = (self.obs_dim, self.act_dim);
        // Policy loss: the clipped surrogate, minus the entropy bonus.
        let means = self
            .actor
            .forward(&self.mb_obs[..m * d], m, &mut self.actor_scratch);
        for j in 0..m {
            let mean = &means[j * a..(j + 1) * a];
            self.new_log_probs[j] =
                gaussian::log_prob(mean, &self.log_std, &self.mb_actions[j * a..(j + 1) * a]);
        }
        let surrogate = clipped_surrogate(
            &self.new_log_probs[..m],
            &self.mb_log_probs[..m],
            &self.mb_advantages[..m],
            clip,
            &mut self.d_log_probs[..m],
        );
        let entropy = gaussian::entropy(&self.log_std);
        self.d_means[..m * a].fill(0.0);
        self.log_std_grads.fill(-self.config.ent_coef);
        for j in 0..m {
            gaussian::add_log_prob_grad(
                &means[j * a..(j + 1) * a],
                &self.log_std,
                &self.mb_actions[j * a..(j + 1) * a],
                self.d_log_probs[j],
                &mut self.d_means[j * a..(j + 1) * a],
                &mut self.log_std_grads,
            );
        }
        self.actor.backward(
            &mut self.actor_scratch,
            &self.d_means[..m * a],
            Some(&mut self.actor_grads),
            None,
        );

        // Value loss, weighted by vf_coef.
        let new_values = self
            .critic
            .forward(&self.mb_obs[..m * d], m, &mut self.critic_scratch);
        let v_loss = value_loss(
            new_values,
            &self.mb_returns[..m],
            &self.mb_values[..m],
            self.config.clip_vloss.then_some(clip),
            &mut self.d_values[..m],
        );
        self.d_values[..m]
            .iter_mut()
            .for_each(|g| *g *= self.config.vf_coef);
        self.critic.backward(
            &mut self.critic_scratch,
            &self.d_values[..m],
            Some(&mut self.critic_grads),
            None,
        );
        (surrogate, v_loss, entropy)
    }

    /// The outcome so far.
    pub(crate) fn outcome(&self, eval_steps: u64, stopped: bool) -> TrainOutcome {
        TrainOutcome {
            policy: self.to_policy(),
            episodes: self.episodes,
            env_steps: self.env_steps,
            eval_steps,
            stopped,
        }
    }

    /// Transitions in the current rollout.
    pub(crate) fn collected(&self) -> usize {
        self.steps * self.envs.len()
    }

    /// The episode the first training env is in, on its layout schedule: what an
    /// evaluation of the current policy should be run on.
    pub(crate) fn schedule_position(&self) -> u64 {
        self.envs[0].schedule_position()
    }
}

/// An f32 setting as the f64 its shortest decimal form denotes (0.2, not 0.200000003),
/// for diagnostics a reader compares with the config.
fn as_written(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(x as f64)
}

/// Fisher–Yates, from the run's minibatch stream.
fn shuffle(indices: &mut [u32], rng: &mut ChaCha8Rng) {
    for i in (1..indices.len()).rev() {
        let j = rng.random_range(0..=i);
        indices.swap(i, j);
    }
}

/// PPO with the fixed clip bound `ppo.clip_coef`.
pub fn train(
    run: &RunConfig,
    resume: Option<PpoState>,
    sink: &mut EventSink<'_>,
    checkpoints: &mut dyn Checkpoints,
) -> Result<TrainOutcome, TrainError> {
    let mut ppo = Ppo::new(run)?;
    ppo.begin(resume)?;
    loop {
        if checkpoints.due()
            && checkpoints
                .save(LearnerState::Ppo(Box::new(ppo.state())))
                .is_break()
        {
            return Ok(ppo.outcome(0, true));
        }
        let collected = ppo.collect(&run.budget, sink);
        if let Collected::Stopped = collected {
            return Ok(ppo.outcome(0, true));
        }
        if ppo.collected() > 0 {
            let record = ppo.update(run.ppo.clip_coef, &run.budget)?;
            if sink(TrainEvent::Update(record)).is_break() {
                return Ok(ppo.outcome(0, true));
            }
        }
        if let Collected::BudgetDone = collected {
            return Ok(ppo.outcome(0, false));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::Algorithm;
    use crate::algo::gradient_check::{assert_mostly_checked, check_gradient};
    use crate::env::{EnvConfig, EnvKind};
    use std::ops::ControlFlow;

    fn auv_run(edit: impl FnOnce(&mut RunConfig)) -> RunConfig {
        let mut run = RunConfig::defaults(Algorithm::Ppo, EnvKind::Auv);
        run.ppo.hidden = vec![16, 16];
        run.ppo.rollout = Rollout::Steps(64);
        edit(&mut run);
        run
    }

    fn collect_once(ppo: &mut Ppo, budget: &Budget) {
        ppo.start();
        let mut sink = |_| ControlFlow::Continue(());
        ppo.collect(budget, &mut sink);
    }

    /// χ = 1 only on final observations, which the normaliser never sees: a bootstrap
    /// from such an observation fed the critic a clipped +10 it never trained on.
    #[test]
    fn truncation_bootstraps_see_the_done_flag_hidden() {
        let run = auv_run(|run| {
            let EnvConfig::Auv(auv) = &mut run.env else {
                unreachable!()
            };
            auv.max_episode_steps = 5;
        });
        let mut ppo = Ppo::new(&run).unwrap();
        collect_once(&mut ppo, &run.budget);
        let d = ppo.obs_dim;
        let done_index = ppo.envs[0].spec().episode_flags[0];
        let truncated = ppo.truncations.len();
        assert!(
            truncated > 0,
            "5-step episodes truncate in a 64-step rollout"
        );
        for k in 0..truncated {
            assert_eq!(ppo.truncated_obs[k * d + done_index], 0.0, "bootstrap {k}");
        }
    }

    /// The actor starts with a mean near 0; unscaled, that commanded v = 0, the lower
    /// bound, and half of all exploratory speeds clipped to standing still.
    #[test]
    fn a_fresh_policy_commands_mid_range_speed() {
        let run = auv_run(|_| {});
        let mut ppo = Ppo::new(&run).unwrap();
        ppo.start();
        let mut scratch = super::super::policy::PolicyScratch::default();
        let mut command = [0.0; 2];
        let raw = ppo.raw_obs.clone();
        ppo.policy().act(&raw, 1, &mut scratch, &mut command);
        assert!((command[0] - 0.5).abs() < 0.05, "v = {}", command[0]);
        assert!(command[1].abs() < 0.05, "ω = {}", command[1]);

        collect_once(&mut ppo, &run.budget);
        let stopped = ppo.actions[..ppo.collected() * 2]
            .chunks_exact(2)
            .filter(|u| u[0] <= -1.0)
            .count();
        let share = stopped as f64 / ppo.collected() as f64;
        assert!(share < 0.3, "{share} of speed samples clip to v_min");
    }

    /// A minibatch of `m` synthetic rows: observations, actions, advantages, returns and
    /// old values at random, old log-probabilities within `spread` of the current ones.
    fn synthetic_minibatch(ppo: &mut Ppo, m: usize, spread: f32) {
        let mut rng = rng::stream(11, Purpose::Minibatch);
        let mut normal = |scale: f32| scale * standard_normal(&mut rng) as f32;
        let (d, a) = (ppo.obs_dim, ppo.act_dim);
        for x in &mut ppo.mb_obs[..m * d] {
            *x = normal(1.0);
        }
        for x in &mut ppo.mb_actions[..m * a] {
            *x = normal(1.0);
        }
        for j in 0..m {
            ppo.mb_advantages[j] = normal(1.0);
            ppo.mb_returns[j] = normal(3.0);
            ppo.mb_values[j] = normal(3.0);
        }
        let means = ppo
            .actor
            .forward(&ppo.mb_obs[..m * d], m, &mut ppo.actor_scratch);
        for j in 0..m {
            let current = gaussian::log_prob(
                &means[j * a..(j + 1) * a],
                &ppo.log_std,
                &ppo.mb_actions[j * a..(j + 1) * a],
            );
            ppo.mb_log_probs[j] = current + normal(spread);
        }
    }

    /// L = −surrogate − ent_coef·H + vf_coef·value loss, as `minibatch_gradients` defines it.
    fn minibatch_loss(ppo: &mut Ppo, m: usize, clip: f32) -> f64 {
        let (surrogate, v_loss, entropy) = ppo.minibatch_gradients(m, clip);
        surrogate.loss as f64 - ppo.config.ent_coef as f64 * entropy as f64
            + ppo.config.vf_coef as f64 * v_loss as f64
    }

    /// Which parameter vector of the learner a check perturbs.
    #[derive(Debug, Clone, Copy)]
    enum Params {
        Actor,
        LogStd,
        Critic,
    }

    fn params(ppo: &mut Ppo, which: Params) -> &mut Vec<f32> {
        match which {
            Params::Actor => &mut ppo.actor.params,
            Params::LogStd => &mut ppo.log_std,
            Params::Critic => &mut ppo.critic.params,
        }
    }

    /// Central differences of the real minibatch loss against `minibatch_gradients`, for
    /// every `stride`-th parameter of the actor and critic and every log-std.
    fn check_against_differences(
        ppo: &mut Ppo,
        m: usize,
        clip: f32,
        stride: usize,
    ) -> (usize, usize) {
        minibatch_loss(ppo, m, clip);
        let analytic = [
            (Params::Actor, ppo.actor_grads.clone(), stride),
            (Params::LogStd, ppo.log_std_grads.clone(), 1),
            (Params::Critic, ppo.critic_grads.clone(), stride),
        ];
        let (mut checked, mut skipped) = (0, 0);
        for (which, grads, stride) in analytic {
            let what = format!("{which:?} (clip {clip})");
            let (c, s) = check_gradient(&grads, stride, &what, |i, shift| {
                let saved = params(ppo, which)[i];
                params(ppo, which)[i] = saved + shift;
                let loss = minibatch_loss(ppo, m, clip);
                params(ppo, which)[i] = saved;
                loss
            });
            (checked, skipped) = (checked + c, skipped + s);
        }
        (checked, skipped)
    }

    /// The composed PPO step — surrogate through the Gaussian into the actor and the
    /// log-std, the entropy bonus, the value loss weighted by vf_coef — is the gradient of
    /// its loss, checked on the learner's own code path, clipped and unclipped.
    #[test]
    fn the_minibatch_gradient_is_the_gradient_of_the_minibatch_loss() {
        let mut run = RunConfig::defaults(Algorithm::Ppo, EnvKind::Pendulum);
        run.ppo.hidden = vec![8, 8];
        run.ppo.ent_coef = 0.05;
        run.ppo.vf_coef = 0.7;
        run.ppo.log_std_init = -0.4;
        let m = 16;
        for (clip, spread, clip_vloss) in [(10.0, 0.05, false), (0.1, 0.3, true)] {
            run.ppo.clip_vloss = clip_vloss;
            let mut ppo = Ppo::new(&run).unwrap();
            synthetic_minibatch(&mut ppo, m, spread);
            let tally = check_against_differences(&mut ppo, m, clip, 5);
            assert_mostly_checked(tally, [4, 5], &format!("clip {clip}"));
        }
    }

    /// The norm clip scales the actor, log-std and critic gradients by one factor, so the
    /// joint norm is max_grad_norm and the direction is kept.
    #[test]
    fn the_gradient_norm_is_clipped_jointly() {
        let mut run = RunConfig::defaults(Algorithm::Ppo, EnvKind::Pendulum);
        run.ppo.hidden = vec![8, 8];
        let mut ppo = Ppo::new(&run).unwrap();
        synthetic_minibatch(&mut ppo, 16, 0.05);
        ppo.minibatch_gradients(16, 0.2);
        let joint = |ppo: &Ppo| -> Vec<f32> {
            [&ppo.actor_grads, &ppo.log_std_grads, &ppo.critic_grads]
                .into_iter()
                .flatten()
                .copied()
                .collect()
        };
        let norm_of = |g: &[f32]| g.iter().map(|g| (*g as f64).powi(2)).sum::<f64>().sqrt();
        let before = joint(&ppo);
        let norm = norm_of(&before);
        let max_norm = (norm / 4.0) as f32;
        clip_grad_norm(
            &mut [
                &mut ppo.actor_grads,
                &mut ppo.log_std_grads,
                &mut ppo.critic_grads,
            ],
            max_norm,
        );
        let after = joint(&ppo);
        let clipped = norm_of(&after);
        assert!(
            (clipped - max_norm as f64).abs() < 1e-4 * norm,
            "{clipped} vs {max_norm}"
        );
        for (b, a) in before.iter().zip(&after) {
            assert!((*a as f64 - *b as f64 * max_norm as f64 / norm).abs() < 1e-5 * norm);
        }
    }

    /// With several envs, `easy` must still be one site: every env gets the run's layout.
    #[test]
    fn every_env_of_a_learner_shares_the_run_layout() {
        let run = auv_run(|run| run.ppo.num_envs = 3);
        let mut ppo = Ppo::new(&run).unwrap();
        let d = ppo.obs_dim;
        let mut observations = vec![vec![0.0f32; d]; 3];
        // The same reset stream for each: same site → same start, beams and target.
        for (env, obs) in ppo.envs.iter_mut().zip(&mut observations) {
            env.reset(&mut rng::stream(7, Purpose::EnvReset), obs);
        }
        assert_eq!(observations[0], observations[1]);
        assert_eq!(observations[0], observations[2]);
    }
}
