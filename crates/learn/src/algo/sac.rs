//! Soft actor-critic (Haarnoja et al. 2018), as CleanRL's `sac_continuous_action.py`:
//! twin Q networks with Polyak-averaged targets, a tanh-squashed Gaussian actor, automatic
//! entropy tuning towards −|A|, delayed policy updates, a preallocated replay ring.
//!
//! Read in order: [`SacConfig`]; [`ReplayBuffer`]; [`Sac::new`] (networks, optimisers);
//! [`Sac::gradient_step`] (critic, then actor and α); [`train`], the loop.

use super::policy::Policy;
use super::{
    Checkpoints, Diagnostics, EpisodeRecord, EventSink, LearnerState, RunConfig, SacDiagnostics,
    TrainError, TrainEvent, TrainOutcome, UpdateRecord,
};
use crate::config::{ConfigError, check_hidden, check_positive, check_range};
use crate::env::{Env, EnvKind, MAX_REWARD_TERMS};
use crate::nn::dist::squashed::{self, SampleCache};
use crate::nn::mlp::standard_normal;
use crate::nn::{Activation, Adam, Mlp, MlpScratch, polyak};
use crate::rng::{self, ChaCha8Rng, Purpose};
use rand::RngExt;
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

/// Transitions in a ring of fixed capacity, allocated once.
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<f32>,
}

impl ReplayBuffer {
    /// An empty buffer for `capacity` transitions.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        ReplayBuffer {
            obs_dim,
            act_dim,
            capacity,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * obs_dim],
            next_obs: vec![0.0; capacity * obs_dim],
            actions: vec![0.0; capacity * act_dim],
            rewards: vec![0.0; capacity],
            terminated: vec![0.0; capacity],
        }
    }

    /// Stores a transition, overwriting the oldest when full. `next_obs` is the real next
    /// observation (the final one at an episode's end); `terminated` excludes truncation,
    /// so time limits are bootstrapped.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f64,
        next_obs: &[f32],
        terminated: bool,
    ) {
        let (i, d, a) = (self.next, self.obs_dim, self.act_dim);
        self.obs[i * d..(i + 1) * d].copy_from_slice(obs);
        self.next_obs[i * d..(i + 1) * d].copy_from_slice(next_obs);
        self.actions[i * a..(i + 1) * a].copy_from_slice(action);
        self.rewards[i] = reward as f32;
        self.terminated[i] = if terminated { 1.0 } else { 0.0 };
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Transitions stored.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The stored transitions only (the ring is allocated at full capacity up front).
    fn state(&self) -> BufferState {
        let (n, d, a) = (self.len, self.obs_dim, self.act_dim);
        BufferState {
            len: self.len,
            next: self.next,
            obs: self.obs[..n * d].to_vec(),
            next_obs: self.next_obs[..n * d].to_vec(),
            actions: self.actions[..n * a].to_vec(),
            rewards: self.rewards[..n].to_vec(),
            terminated: self.terminated[..n].to_vec(),
        }
    }

    fn restore(&mut self, state: &BufferState) -> Result<(), TrainError> {
        let (n, d, a) = (state.len, self.obs_dim, self.act_dim);
        let fits = n <= self.capacity
            && state.next < self.capacity
            && state.obs.len() == n * d
            && state.next_obs.len() == n * d
            && state.actions.len() == n * a
            && state.rewards.len() == n
            && state.terminated.len() == n;
        if !fits {
            return Err(TrainError::Resume(
                "the replay buffer's sizes differ from this config's".into(),
            ));
        }
        self.len = n;
        self.next = state.next;
        self.obs[..n * d].copy_from_slice(&state.obs);
        self.next_obs[..n * d].copy_from_slice(&state.next_obs);
        self.actions[..n * a].copy_from_slice(&state.actions);
        self.rewards[..n].copy_from_slice(&state.rewards);
        self.terminated[..n].copy_from_slice(&state.terminated);
        Ok(())
    }
}

/// A [`ReplayBuffer`]'s stored transitions, for a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct BufferState {
    len: usize,
    next: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<f32>,
}

/// Everything a SAC run's future depends on at the start of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SacState {
    actor: Mlp,
    qf1: Mlp,
    qf2: Mlp,
    qf1_target: Mlp,
    qf2_target: Mlp,
    actor_opt: Adam,
    qf1_opt: Adam,
    qf2_opt: Adam,
    log_alpha: f32,
    alpha_opt: Adam,
    buffer: BufferState,
    reset_rng: ChaCha8Rng,
    action_rng: ChaCha8Rng,
    batch_rng: ChaCha8Rng,
    env: serde_json::Value,
    obs: Vec<f32>,
    /// The losses of gradient steps since the last update record.
    sums: LossSums,
    /// Episodes finished.
    pub episodes: u64,
    /// Training env steps taken.
    pub env_steps: u64,
    /// Update records sent.
    pub updates: u64,
}

/// A sampled minibatch, gathered into contiguous buffers.
struct Batch {
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<f32>,
}

struct Sac {
    config: SacConfig,
    env: Box<dyn Env>,
    reset_rng: ChaCha8Rng,
    action_rng: ChaCha8Rng,
    batch_rng: ChaCha8Rng,
    obs_dim: usize,
    act_dim: usize,
    action_scale: Vec<f32>,
    action_bias: Vec<f32>,
    action_low: Vec<f32>,
    action_high: Vec<f32>,

    actor: Mlp,
    qf1: Mlp,
    qf2: Mlp,
    qf1_target: Mlp,
    qf2_target: Mlp,
    actor_opt: Adam,
    qf1_opt: Adam,
    qf2_opt: Adam,
    log_alpha: [f32; 1],
    alpha_opt: Adam,
    target_entropy: f32,

    buffer: ReplayBuffer,
    batch: Batch,

    // Scratch.
    actor_scratch: MlpScratch,
    q1_scratch: MlpScratch,
    q2_scratch: MlpScratch,
    q_input: Vec<f32>,
    d_q_input: Vec<f32>,
    noise: Vec<f32>,
    sampled_actions: Vec<f32>,
    log_probs: Vec<f32>,
    cache: Vec<SampleCache>,
    targets: Vec<f32>,
    q1_values: Vec<f32>,
    d_q: Vec<f32>,
    d_q2: Vec<f32>,
    d_actions: Vec<f32>,
    d_actor_out: Vec<f32>,
    actor_grads: Vec<f32>,
    q1_grads: Vec<f32>,
    q2_grads: Vec<f32>,
}

/// Running sums of losses between two [`UpdateRecord`]s.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct LossSums {
    qf1: f64,
    qf2: f64,
    mean_q: f64,
    actor: f64,
    log_prob: f64,
    alpha_loss: f64,
    actor_steps: u64,
    steps: u64,
}

impl LossSums {
    /// Their means, as the record sent at `alpha`.
    fn diagnostics(&self, alpha: f32) -> SacDiagnostics {
        let (steps, actor_steps) = (self.steps.max(1) as f64, self.actor_steps.max(1) as f64);
        SacDiagnostics {
            qf1_loss: self.qf1 / steps,
            qf2_loss: self.qf2 / steps,
            actor_loss: self.actor / actor_steps,
            alpha: alpha as f64,
            alpha_loss: self.alpha_loss / actor_steps,
            mean_q: self.mean_q / steps,
            mean_log_prob: self.log_prob / actor_steps,
            gradient_steps: self.steps,
            actor_steps: self.actor_steps,
        }
    }
}

/// The critic step's mean squared errors and its mean Q on the replayed (s, a).
struct CriticLosses {
    qf1: f64,
    qf2: f64,
    mean_q: f64,
}

/// SB3's entropy-coefficient loss −log α · (mean log π + H̄) and its gradient with
/// respect to log α, −(mean log π + H̄): α grows while the policy's entropy is below the
/// target H̄ and shrinks while it is above.
pub fn alpha_loss(log_alpha: f32, mean_log_prob: f32, target_entropy: f32) -> (f32, f32) {
    let gap = mean_log_prob + target_entropy;
    (-log_alpha * gap, -gap)
}

impl Sac {
    fn new(run: &RunConfig) -> Result<Self, ConfigError> {
        let config = run.sac.clone();
        let env = run.env.build(run.seed)?;
        let spec = env.spec().clone();
        let (d, a) = (spec.observation_dim(), spec.action_dim());
        let (action_scale, action_bias) = spec.action_scale_bias();

        let mut init_rng = rng::stream(run.seed, Purpose::PolicyInit);
        let hidden = &config.hidden;
        let actor = Mlp::new_uniform(
            &[&[d][..], hidden, &[2 * a]].concat(),
            config.activation,
            &mut init_rng,
        );
        let q_sizes = [&[d + a][..], hidden, &[1]].concat();
        let qf1 = Mlp::new_uniform(&q_sizes, config.activation, &mut init_rng);
        let qf2 = Mlp::new_uniform(&q_sizes, config.activation, &mut init_rng);

        let upper_bound = match (run.budget.env_steps, run.budget.episodes) {
            (Some(steps), _) => steps as usize,
            (None, Some(episodes)) => episodes as usize * spec.max_episode_steps as usize,
            (None, None) => config.buffer_size,
        };
        let capacity = config.buffer_size.min(upper_bound).max(1);
        let b = config.batch_size;
        let eps = config.adam_eps;
        Ok(Sac {
            reset_rng: rng::substream(run.seed, Purpose::EnvReset, 0),
            action_rng: rng::stream(run.seed, Purpose::ActionSampling),
            batch_rng: rng::stream(run.seed, Purpose::Minibatch),
            actor_opt: Adam::new(actor.num_params(), config.policy_lr, eps),
            qf1_opt: Adam::new(qf1.num_params(), config.q_lr, eps),
            qf2_opt: Adam::new(qf2.num_params(), config.q_lr, eps),
            log_alpha: [crate::math::lnf(config.alpha)],
            alpha_opt: Adam::new(1, config.q_lr, eps),
            target_entropy: config.target_entropy.unwrap_or(-(a as f32)),
            buffer: ReplayBuffer::new(capacity, d, a),
            batch: Batch {
                obs: vec![0.0; b * d],
                next_obs: vec![0.0; b * d],
                actions: vec![0.0; b * a],
                rewards: vec![0.0; b],
                terminated: vec![0.0; b],
            },
            actor_scratch: MlpScratch::new(&actor, b),
            q1_scratch: MlpScratch::new(&qf1, b),
            q2_scratch: MlpScratch::new(&qf2, b),
            q_input: vec![0.0; b * (d + a)],
            d_q_input: vec![0.0; b * (d + a)],
            noise: vec![0.0; b * a],
            sampled_actions: vec![0.0; b * a],
            log_probs: vec![0.0; b],
            cache: vec![SampleCache::default(); b * a],
            targets: vec![0.0; b],
            q1_values: vec![0.0; b],
            d_q: vec![0.0; b],
            d_q2: vec![0.0; b],
            d_actions: vec![0.0; b * a],
            d_actor_out: vec![0.0; b * 2 * a],
            actor_grads: vec![0.0; actor.num_params()],
            q1_grads: vec![0.0; qf1.num_params()],
            q2_grads: vec![0.0; qf2.num_params()],
            qf1_target: qf1.clone(),
            qf2_target: qf2.clone(),
            action_low: spec.action_low.clone(),
            action_high: spec.action_high.clone(),
            env,
            obs_dim: d,
            act_dim: a,
            action_scale,
            action_bias,
            actor,
            qf1,
            qf2,
            config,
        })
    }

    fn alpha(&self) -> f32 {
        crate::math::expf(self.log_alpha[0])
    }

    /// Draws the standard-normal noise of `rows` reparameterised samples.
    fn draw_noise(&mut self, rows: usize) {
        for eps in &mut self.noise[..rows * self.act_dim] {
            *eps = standard_normal(&mut self.action_rng) as f32;
        }
    }

    /// The reparameterised actions of the drawn noise for the observations `obs` with the
    /// actor, into `sampled_actions`, `log_probs` and `cache` (the actor's scratch keeps
    /// the forward pass for a backward).
    fn sample_actions(&mut self, obs_are_next: bool, rows: usize) {
        let a = self.act_dim;
        let obs = if obs_are_next {
            &self.batch.next_obs
        } else {
            &self.batch.obs
        };
        let out = self
            .actor
            .forward(&obs[..rows * self.obs_dim], rows, &mut self.actor_scratch);
        for j in 0..rows {
            self.log_probs[j] = squashed::sample(
                &out[j * 2 * a..(j + 1) * 2 * a],
                &self.noise[j * a..(j + 1) * a],
                &self.action_scale,
                &self.action_bias,
                &mut self.sampled_actions[j * a..(j + 1) * a],
                &mut self.cache[j * a..(j + 1) * a],
            );
        }
    }

    /// Writes rows [obs, action] of the Q networks' input.
    fn fill_q_input(&mut self, obs_are_next: bool, use_sampled: bool, rows: usize) {
        let (d, a) = (self.obs_dim, self.act_dim);
        let obs = if obs_are_next {
            &self.batch.next_obs
        } else {
            &self.batch.obs
        };
        let actions = if use_sampled {
            &self.sampled_actions
        } else {
            &self.batch.actions
        };
        for j in 0..rows {
            let row = &mut self.q_input[j * (d + a)..(j + 1) * (d + a)];
            row[..d].copy_from_slice(&obs[j * d..(j + 1) * d]);
            row[d..].copy_from_slice(&actions[j * a..(j + 1) * a]);
        }
    }

    fn sample_batch(&mut self) {
        let (d, a, b) = (self.obs_dim, self.act_dim, self.config.batch_size);
        let buffer = &self.buffer;
        for j in 0..b {
            let i = self.batch_rng.random_range(0..buffer.len);
            self.batch.obs[j * d..(j + 1) * d].copy_from_slice(&buffer.obs[i * d..(i + 1) * d]);
            self.batch.next_obs[j * d..(j + 1) * d]
                .copy_from_slice(&buffer.next_obs[i * d..(i + 1) * d]);
            self.batch.actions[j * a..(j + 1) * a]
                .copy_from_slice(&buffer.actions[i * a..(i + 1) * a]);
            self.batch.rewards[j] = buffer.rewards[i];
            self.batch.terminated[j] = buffer.terminated[i];
        }
    }

    /// One SAC gradient step at env step `global_step`.
    fn gradient_step(&mut self, global_step: u64, sums: &mut LossSums) -> Result<(), TrainError> {
        let b = self.config.batch_size;
        let gamma = self.config.gamma as f32;
        self.sample_batch();

        // Critic target: y = r + (1 − terminated)·γ·(min Q'(s', a') − α log π(a'|s')).
        self.draw_noise(b);
        self.sample_actions(true, b);
        self.fill_q_input(true, true, b);
        let alpha = self.alpha();
        let q1_next = self
            .qf1_target
            .forward(&self.q_input, b, &mut self.q1_scratch);
        self.q1_values.copy_from_slice(q1_next);
        let q2_next = self
            .qf2_target
            .forward(&self.q_input, b, &mut self.q2_scratch);
        for j in 0..b {
            let min_q = self.q1_values[j].min(q2_next[j]) - alpha * self.log_probs[j];
            self.targets[j] =
                self.batch.rewards[j] + (1.0 - self.batch.terminated[j]) * gamma * min_q;
        }

        let losses = self.critic_gradients();
        self.qf1_opt.step(&mut self.qf1.params, &self.q1_grads);
        self.qf2_opt.step(&mut self.qf2.params, &self.q2_grads);
        if !(losses.qf1 + losses.qf2).is_finite() {
            return Err(TrainError::NonFinite {
                what: "SAC critic loss",
                update: global_step,
                env_steps: global_step,
            });
        }
        sums.qf1 += losses.qf1;
        sums.qf2 += losses.qf2;
        sums.mean_q += losses.mean_q;
        sums.steps += 1;

        // Delayed policy updates, compensated by doing `policy_frequency` of them.
        if global_step.is_multiple_of(self.config.policy_frequency) {
            for _ in 0..self.config.policy_frequency {
                self.actor_step(sums)?;
            }
        }
        if global_step.is_multiple_of(self.config.target_network_frequency) {
            polyak(
                &mut self.qf1_target.params,
                &self.qf1.params,
                self.config.tau,
            );
            polyak(
                &mut self.qf2_target.params,
                &self.qf2.params,
                self.config.tau,
            );
        }
        Ok(())
    }

    /// The critic loss mse(Q1(s, a), y) + mse(Q2(s, a), y) of the batch against the
    /// targets y, its gradients in `q1_grads` and `q2_grads`; ∂/∂Qᵢ = 2(Qᵢ − y)/B.
    fn critic_gradients(&mut self) -> CriticLosses {
        let b = self.config.batch_size;
        self.fill_q_input(false, false, b);
        let mut losses = [0.0f64; 2];
        let mut q_sum = 0.0f64;
        for ((q, grads, scratch), loss) in [
            (&self.qf1, &mut self.q1_grads, &mut self.q1_scratch),
            (&self.qf2, &mut self.q2_grads, &mut self.q2_scratch),
        ]
        .into_iter()
        .zip(&mut losses)
        {
            let values = q.forward(&self.q_input, b, scratch);
            for j in 0..b {
                let error = values[j] - self.targets[j];
                *loss += (error * error) as f64 / b as f64;
                q_sum += values[j] as f64;
                self.d_q[j] = 2.0 * error / b as f32;
            }
            q.backward(scratch, &self.d_q, Some(grads), None);
        }
        CriticLosses {
            qf1: losses[0],
            qf2: losses[1],
            mean_q: q_sum / (2 * b) as f64,
        }
    }

    /// One actor step on fresh noise, then α.
    fn actor_step(&mut self, sums: &mut LossSums) -> Result<(), TrainError> {
        self.draw_noise(self.config.batch_size);
        let (actor_loss, mean_log_prob) = self.actor_gradients();
        self.actor_opt
            .step(&mut self.actor.params, &self.actor_grads);
        if !actor_loss.is_finite() {
            return Err(TrainError::NonFinite {
                what: "SAC actor loss",
                update: sums.steps,
                env_steps: sums.steps,
            });
        }
        sums.actor += actor_loss;
        sums.log_prob += mean_log_prob;
        sums.actor_steps += 1;
        if self.config.autotune {
            let (loss, grad) =
                alpha_loss(self.log_alpha[0], mean_log_prob as f32, self.target_entropy);
            sums.alpha_loss += loss as f64;
            self.alpha_opt.step(&mut self.log_alpha, &[grad]);
        }
        Ok(())
    }

    /// The actor loss mean(α log π(ã|s) − min Q(s, ã)) on the drawn noise, ã
    /// reparameterised, its gradient in `actor_grads`; returns it and mean log π.
    fn actor_gradients(&mut self) -> (f64, f64) {
        let (d, a, b) = (self.obs_dim, self.act_dim, self.config.batch_size);
        let alpha = self.alpha();
        self.sample_actions(false, b);
        self.fill_q_input(false, true, b);
        let q1 = self.qf1.forward(&self.q_input, b, &mut self.q1_scratch);
        self.q1_values.copy_from_slice(q1);
        let q2 = self.qf2.forward(&self.q_input, b, &mut self.q2_scratch);
        let mut actor_loss = 0.0f64;
        // ∂L/∂Q is −1/B on the smaller of the twins and 0 on the other.
        for j in 0..b {
            let (v1, v2) = (self.q1_values[j], q2[j]);
            actor_loss += (alpha * self.log_probs[j] - v1.min(v2)) as f64 / b as f64;
            self.d_q[j] = if v1 <= v2 { -1.0 / b as f32 } else { 0.0 };
            self.d_q2[j] = if v1 <= v2 { 0.0 } else { -1.0 / b as f32 };
        }
        // ∂L/∂ã through each Q network's input (only the action columns matter).
        self.d_actions[..b * a].fill(0.0);
        for (q, scratch, d_out) in [
            (&self.qf1, &mut self.q1_scratch, &self.d_q),
            (&self.qf2, &mut self.q2_scratch, &self.d_q2),
        ] {
            q.backward(scratch, d_out, None, Some(&mut self.d_q_input));
            for j in 0..b {
                let row = &self.d_q_input[j * (d + a) + d..(j + 1) * (d + a)];
                for (acc, &g) in self.d_actions[j * a..(j + 1) * a].iter_mut().zip(row) {
                    *acc += g;
                }
            }
        }
        // Back through the squashed Gaussian into the actor's outputs; ∂L/∂log π = α/B.
        let d_log_prob = alpha / b as f32;
        for j in 0..b {
            squashed::backward(
                &self.cache[j * a..(j + 1) * a],
                &self.action_scale,
                &self.d_actions[j * a..(j + 1) * a],
                d_log_prob,
                &mut self.d_actor_out[j * 2 * a..(j + 1) * 2 * a],
            );
        }
        self.actor.backward(
            &mut self.actor_scratch,
            &self.d_actor_out,
            Some(&mut self.actor_grads),
            None,
        );
        let mean_log_prob = self.log_probs[..b].iter().map(|&l| l as f64).sum::<f64>() / b as f64;
        (actor_loss, mean_log_prob)
    }

    /// The run's outcome at this point (SAC takes no evaluation steps).
    fn outcome(&self, episodes: u64, env_steps: u64, stopped: bool) -> TrainOutcome {
        TrainOutcome {
            policy: self.policy(),
            episodes,
            env_steps,
            eval_steps: 0,
            stopped,
        }
    }

    fn policy(&self) -> Policy {
        Policy::Squashed {
            actor: self.actor.clone(),
            action_scale: self.action_scale.clone(),
            action_bias: self.action_bias.clone(),
        }
    }
}

/// SAC to the budget.
pub fn train(
    run: &RunConfig,
    resume: Option<SacState>,
    sink: &mut EventSink<'_>,
    checkpoints: &mut dyn Checkpoints,
) -> Result<TrainOutcome, TrainError> {
    let mut sac = Sac::new(run)?;
    let (d, a) = (sac.obs_dim, sac.act_dim);
    let mut obs = vec![0.0f32; d];
    let mut next_obs = vec![0.0f32; d];
    let mut action = vec![0.0f32; a];
    let (mut episodes, mut env_steps, mut updates) = (0u64, 0u64, 0u64);
    let (mut episode_return, mut episode_length) = (0.0f64, 0u32);
    let mut episode_terms = [0.0; MAX_REWARD_TERMS];
    let mut sums = LossSums::default();
    let log_every = sac.config.log_every.unwrap_or(DEFAULT_LOG_EVERY);
    match resume {
        Some(state) => {
            let fits = state.actor.num_params() == sac.actor.num_params()
                && state.qf1.num_params() == sac.qf1.num_params()
                && state.obs.len() == d;
            if !fits {
                return Err(TrainError::Resume(
                    "the SAC state's sizes differ from this config's networks or env".into(),
                ));
            }
            sac.buffer.restore(&state.buffer)?;
            sac.env
                .restore(&state.env)
                .map_err(|e| TrainError::Resume(e.to_string()))?;
            sac.actor = state.actor;
            sac.qf1 = state.qf1;
            sac.qf2 = state.qf2;
            sac.qf1_target = state.qf1_target;
            sac.qf2_target = state.qf2_target;
            sac.actor_opt = state.actor_opt;
            sac.qf1_opt = state.qf1_opt;
            sac.qf2_opt = state.qf2_opt;
            sac.log_alpha = [state.log_alpha];
            sac.alpha_opt = state.alpha_opt;
            sac.reset_rng = state.reset_rng;
            sac.action_rng = state.action_rng;
            sac.batch_rng = state.batch_rng;
            obs.copy_from_slice(&state.obs);
            sums = state.sums;
            (episodes, env_steps, updates) = (state.episodes, state.env_steps, state.updates);
        }
        None => sac.env.reset(&mut sac.reset_rng, &mut obs),
    }
    loop {
        // Between episodes every step's work is done: a point to resume from.
        if episode_length == 0 && checkpoints.due() {
            let saved = checkpoints.save(LearnerState::Sac(Box::new(SacState {
                actor: sac.actor.clone(),
                qf1: sac.qf1.clone(),
                qf2: sac.qf2.clone(),
                qf1_target: sac.qf1_target.clone(),
                qf2_target: sac.qf2_target.clone(),
                actor_opt: sac.actor_opt.clone(),
                qf1_opt: sac.qf1_opt.clone(),
                qf2_opt: sac.qf2_opt.clone(),
                log_alpha: sac.log_alpha[0],
                alpha_opt: sac.alpha_opt.clone(),
                buffer: sac.buffer.state(),
                reset_rng: sac.reset_rng.clone(),
                action_rng: sac.action_rng.clone(),
                batch_rng: sac.batch_rng.clone(),
                env: sac.env.snapshot(),
                obs: obs.clone(),
                sums: sums.clone(),
                episodes,
                env_steps,
                updates,
            })));
            if saved.is_break() {
                return Ok(sac.outcome(episodes, env_steps, true));
            }
        }
        let global_step = env_steps;
        if global_step < sac.config.learning_starts {
            for i in 0..a {
                action[i] = sac
                    .action_rng
                    .random_range(sac.action_low[i]..=sac.action_high[i]);
            }
        } else {
            let out = sac.actor.forward(&obs, 1, &mut sac.actor_scratch);
            for eps in &mut sac.noise[..a] {
                *eps = standard_normal(&mut sac.action_rng) as f32;
            }
            squashed::sample(
                out,
                &sac.noise[..a],
                &sac.action_scale,
                &sac.action_bias,
                &mut action,
                &mut sac.cache[..a],
            );
        }
        let step = sac.env.step(&action, &mut next_obs);
        sac.env.spec().hide_episode_flags(&mut next_obs);
        env_steps += 1;
        episode_return += step.reward;
        episode_length += 1;
        for (sum, term) in episode_terms.iter_mut().zip(step.info.reward_terms) {
            *sum += term;
        }
        sac.buffer
            .push(&obs, &action, step.reward, &next_obs, step.terminated);
        let mut stop = false;
        if step.done() {
            let record = EpisodeRecord {
                index: episodes,
                env_steps,
                episode_return,
                length: episode_length,
                outcome: step.info.outcome,
                reward_terms: episode_terms,
                targets_reached: step.info.targets_reached,
            };
            episodes += 1;
            (episode_return, episode_length, episode_terms) = (0.0, 0, [0.0; MAX_REWARD_TERMS]);
            stop |= sink(TrainEvent::EpisodeFinished(record)).is_break();
            sac.env.reset(&mut sac.reset_rng, &mut obs);
        } else {
            obs.copy_from_slice(&next_obs);
        }
        if stop {
            return Ok(sac.outcome(episodes, env_steps, true));
        }
        if global_step >= sac.config.learning_starts {
            for _ in 0..sac.config.gradient_steps {
                sac.gradient_step(global_step, &mut sums)?;
            }
        }
        let exhausted = run.budget.exhausted(episodes, env_steps);
        if sums.steps > 0 && (exhausted || env_steps.is_multiple_of(log_every)) {
            let record = UpdateRecord {
                update: updates,
                env_steps,
                diagnostics: Diagnostics::Sac(sums.diagnostics(sac.alpha())),
            };
            updates += 1;
            sums = LossSums::default();
            if sink(TrainEvent::Update(record)).is_break() && !exhausted {
                return Ok(sac.outcome(episodes, env_steps, true));
            }
        }
        if exhausted {
            return Ok(sac.outcome(episodes, env_steps, false));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::Algorithm;
    use crate::algo::gradient_check::{STEP, assert_mostly_checked, check_gradient};
    use crate::env::EnvKind;

    /// A SAC learner with small ReLU networks and a synthetic batch: random observations,
    /// actions and targets, noise drawn.
    fn learner_with_a_batch() -> Sac {
        let mut run = RunConfig::defaults(Algorithm::Sac, EnvKind::Auv);
        run.sac.hidden = vec![8, 8];
        run.sac.batch_size = 16;
        let mut sac = Sac::new(&run).unwrap();
        let mut rng = rng::stream(5, Purpose::Minibatch);
        let mut normal = || standard_normal(&mut rng) as f32;
        for x in sac.batch.obs.iter_mut().chain(&mut sac.batch.actions) {
            *x = normal();
        }
        for y in &mut sac.targets {
            *y = 3.0 * normal();
        }
        sac.log_alpha[0] = crate::math::lnf(0.3f32);
        sac.draw_noise(16);
        sac
    }

    /// Picks one parameter vector of the learner.
    type ParamsOf = fn(&mut Sac) -> &mut Vec<f32>;

    /// `check_gradient` of `loss` against `analytic` for every `stride`-th entry of the
    /// parameter vector `params` picks.
    fn check(
        sac: &mut Sac,
        analytic: &[f32],
        params: ParamsOf,
        loss: fn(&mut Sac) -> f64,
        what: &str,
    ) -> (usize, usize) {
        check_gradient(analytic, 3, what, |i, shift| {
            let saved = params(sac)[i];
            params(sac)[i] = saved + shift;
            let value = loss(sac);
            params(sac)[i] = saved;
            value
        })
    }

    /// The actor step of sac.rs — through the squashed Gaussian, the smaller of the twin
    /// Q networks and the action columns of their input — is the gradient of its loss.
    #[test]
    fn the_actor_gradient_is_the_gradient_of_the_actor_loss() {
        let mut sac = learner_with_a_batch();
        // A small α and steep critics (output layers ×50), so the Q path, not α log π,
        // dominates ∂L/∂actor: a wrong route through the twins or the action columns of
        // their input then fails the check.
        sac.log_alpha[0] = crate::math::lnf(0.05f32);
        for q in [&mut sac.qf1, &mut sac.qf2] {
            let n = q.params.len();
            q.params[n - 9..].iter_mut().for_each(|w| *w *= 50.0);
        }
        // Shift Q2 so that each twin is the smaller on about half the rows: both routes
        // of the min get checked.
        sac.actor_gradients();
        let b = 16;
        let q2 = sac.qf2.forward(&sac.q_input, b, &mut sac.q2_scratch);
        let mut gaps: Vec<f32> = (0..b).map(|j| q2[j] - sac.q1_values[j]).collect();
        gaps.sort_by(f32::total_cmp);
        *sac.qf2.params.last_mut().expect("an output bias") -= 0.5 * (gaps[7] + gaps[8]);
        sac.actor_gradients();
        let q1_smaller = (0..b).filter(|&j| sac.d_q[j] != 0.0).count();
        assert!(
            (4..=12).contains(&q1_smaller),
            "Q1 smaller in {q1_smaller} of {b}"
        );

        let analytic = sac.actor_grads.clone();
        let tally = check(
            &mut sac,
            &analytic,
            |s| &mut s.actor.params,
            |s| s.actor_gradients().0,
            "actor",
        );
        assert_mostly_checked(tally, [3, 4], "actor");
    }

    /// The critic step of sac.rs is the gradient of the twin mean-squared errors.
    #[test]
    fn the_critic_gradients_are_the_gradients_of_the_critic_loss() {
        let mut sac = learner_with_a_batch();
        sac.critic_gradients();
        let (q1, q2) = (sac.q1_grads.clone(), sac.q2_grads.clone());
        let twins: [(&[f32], ParamsOf, &str); 2] = [
            (&q1, |s| &mut s.qf1.params, "Q1"),
            (&q2, |s| &mut s.qf2.params, "Q2"),
        ];
        for (analytic, params, what) in twins {
            let loss = |s: &mut Sac| {
                let losses = s.critic_gradients();
                losses.qf1 + losses.qf2
            };
            let tally = check(&mut sac, analytic, params, loss, what);
            assert_mostly_checked(tally, [3, 4], what);
        }
    }

    /// The α step of sac.rs is the gradient of its loss in log α.
    #[test]
    fn the_alpha_gradient_is_the_gradient_of_the_alpha_loss() {
        for (log_alpha, mean_log_prob, target) in [(0.1, -0.4, -2.0), (-1.5, 1.3, -2.0)] {
            let (_, analytic) = alpha_loss(log_alpha, mean_log_prob, target);
            let loss = |la: f32| alpha_loss(la, mean_log_prob, target).0 as f64;
            let numeric = (loss(log_alpha + STEP) - loss(log_alpha - STEP)) / (2.0 * STEP as f64);
            assert!(
                (analytic as f64 - numeric).abs() < 1e-4,
                "{analytic} vs {numeric}"
            );
        }
    }
}
