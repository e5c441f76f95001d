//! Soft actor-critic (Haarnoja et al. 2018), as CleanRL's `sac_continuous_action.py`:
//! twin Q networks with Polyak-averaged targets, a tanh-squashed Gaussian actor, automatic
//! entropy tuning towards −|A|, delayed policy updates, a preallocated replay ring.
//!
//! Read in order: [`SacConfig`] (`sac/config.rs`); [`ReplayBuffer`] (`sac/replay.rs`);
//! [`Sac::new`] (networks, optimisers); [`Sac::gradient_step`] (critic, then actor and
//! α); [`train`], the loop. What a checkpoint keeps is one struct the learner owns,
//! [`SacState`], as with PPO.

use super::policy::Policy;
use super::{
    Checkpoints, Diagnostics, EpisodeRecord, EventSink, LearnerState, RunConfig, SacDiagnostics,
    TrainError, TrainEvent, TrainOutcome, UpdateRecord,
};
use crate::config::ConfigError;
use crate::env::{Env, MAX_REWARD_TERMS};
use crate::nn::dist::squashed::{self, SampleCache};
use crate::nn::mlp::standard_normal;
use crate::nn::{Adam, Mlp, MlpScratch, polyak};
use crate::rng::{self, ChaCha8Rng, Purpose};
use rand::RngExt;
use serde::{Deserialize, Serialize};

mod config;
mod replay;

pub use config::{DEFAULT_LOG_EVERY, SacConfig};
use replay::BufferState;
pub use replay::ReplayBuffer;

/// Everything a SAC run's future depends on between two of its steps.
///
/// The learner owns its state as this one struct ([`Sac::state`] is a copy of it), so a
/// field added here is saved and restored without another line.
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
    /// The replay buffer's transitions: empty while the learner runs (the live ring is
    /// [`Sac`]'s), filled in a copy by [`Sac::state`].
    buffer: BufferState,
    reset_rng: ChaCha8Rng,
    action_rng: ChaCha8Rng,
    batch_rng: ChaCha8Rng,
    /// The env's snapshot ([`Env::snapshot`]): null while the learner runs, filled in a
    /// copy by [`Sac::state`].
    env: serde_json::Value,
    /// The observation the next action is chosen from.
    obs: Vec<f32>,
    /// The losses of gradient steps since the last update record.
    sums: LossSums,
    /// The episode in progress: its return, length and summed reward terms so far, so
    /// that a run can stop at any step and not only between episodes (a 2000-step
    /// episode with a gradient step each took minutes under the scalar path). Absent from
    /// checkpoints made between episodes only: zero there.
    #[serde(default)]
    episode_return: f64,
    #[serde(default)]
    episode_length: u32,
    #[serde(default)]
    episode_terms: [f64; MAX_REWARD_TERMS],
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
    /// Networks, optimisers, α, streams, the observation and the counters: what a
    /// checkpoint keeps.
    state: SacState,
    obs_dim: usize,
    act_dim: usize,
    action_scale: Vec<f32>,
    action_bias: Vec<f32>,
    action_low: Vec<f32>,
    action_high: Vec<f32>,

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
            action_low: spec.action_low.clone(),
            action_high: spec.action_high.clone(),
            env,
            obs_dim: d,
            act_dim: a,
            action_scale,
            action_bias,
            state: SacState {
                actor_opt: Adam::new(actor.num_params(), config.policy_lr, eps),
                qf1_opt: Adam::new(qf1.num_params(), config.q_lr, eps),
                qf2_opt: Adam::new(qf2.num_params(), config.q_lr, eps),
                log_alpha: crate::math::lnf(config.alpha),
                alpha_opt: Adam::new(1, config.q_lr, eps),
                reset_rng: rng::substream(run.seed, Purpose::EnvReset, 0),
                action_rng: rng::stream(run.seed, Purpose::ActionSampling),
                batch_rng: rng::stream(run.seed, Purpose::Minibatch),
                buffer: BufferState::default(),
                env: serde_json::Value::Null,
                obs: vec![0.0; d],
                sums: LossSums::default(),
                episode_return: 0.0,
                episode_length: 0,
                episode_terms: [0.0; MAX_REWARD_TERMS],
                episodes: 0,
                env_steps: 0,
                updates: 0,
                // Last: the optimisers and the scratch above take their sizes.
                qf1_target: qf1.clone(),
                qf2_target: qf2.clone(),
                actor,
                qf1,
                qf2,
            },
            config,
        })
    }

    fn alpha(&self) -> f32 {
        crate::math::expf(self.state.log_alpha)
    }

    /// Draws the standard-normal noise of `rows` reparameterised samples.
    fn draw_noise(&mut self, rows: usize) {
        for eps in &mut self.noise[..rows * self.act_dim] {
            *eps = standard_normal(&mut self.state.action_rng) as f32;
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
        let out =
            self.state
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
            let i = self.state.batch_rng.random_range(0..buffer.len);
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
    fn gradient_step(&mut self, global_step: u64) -> Result<(), TrainError> {
        let b = self.config.batch_size;
        let gamma = self.config.gamma as f32;
        self.sample_batch();

        // Critic target: y = r + (1 − terminated)·γ·(min Q'(s', a') − α log π(a'|s')).
        self.draw_noise(b);
        self.sample_actions(true, b);
        self.fill_q_input(true, true, b);
        let alpha = self.alpha();
        let q1_next = self
            .state
            .qf1_target
            .forward(&self.q_input, b, &mut self.q1_scratch);
        self.q1_values.copy_from_slice(q1_next);
        let q2_next = self
            .state
            .qf2_target
            .forward(&self.q_input, b, &mut self.q2_scratch);
        for j in 0..b {
            let min_q = self.q1_values[j].min(q2_next[j]) - alpha * self.log_probs[j];
            self.targets[j] =
                self.batch.rewards[j] + (1.0 - self.batch.terminated[j]) * gamma * min_q;
        }

        let losses = self.critic_gradients();
        self.state
            .qf1_opt
            .step(&mut self.state.qf1.params, &self.q1_grads);
        self.state
            .qf2_opt
            .step(&mut self.state.qf2.params, &self.q2_grads);
        if !(losses.qf1 + losses.qf2).is_finite() {
            return Err(TrainError::NonFinite {
                what: "SAC critic loss",
                update: global_step,
                env_steps: global_step,
            });
        }
        self.state.sums.qf1 += losses.qf1;
        self.state.sums.qf2 += losses.qf2;
        self.state.sums.mean_q += losses.mean_q;
        self.state.sums.steps += 1;

        // Delayed policy updates, compensated by doing `policy_frequency` of them.
        if global_step.is_multiple_of(self.config.policy_frequency) {
            for _ in 0..self.config.policy_frequency {
                self.actor_step()?;
            }
        }
        if global_step.is_multiple_of(self.config.target_network_frequency) {
            polyak(
                &mut self.state.qf1_target.params,
                &self.state.qf1.params,
                self.config.tau,
            );
            polyak(
                &mut self.state.qf2_target.params,
                &self.state.qf2.params,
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
            (&self.state.qf1, &mut self.q1_grads, &mut self.q1_scratch),
            (&self.state.qf2, &mut self.q2_grads, &mut self.q2_scratch),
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
    fn actor_step(&mut self) -> Result<(), TrainError> {
        self.draw_noise(self.config.batch_size);
        let (actor_loss, mean_log_prob) = self.actor_gradients();
        self.state
            .actor_opt
            .step(&mut self.state.actor.params, &self.actor_grads);
        if !actor_loss.is_finite() {
            return Err(TrainError::NonFinite {
                what: "SAC actor loss",
                update: self.state.sums.steps,
                env_steps: self.state.sums.steps,
            });
        }
        self.state.sums.actor += actor_loss;
        self.state.sums.log_prob += mean_log_prob;
        self.state.sums.actor_steps += 1;
        if self.config.autotune {
            let (loss, grad) = alpha_loss(
                self.state.log_alpha,
                mean_log_prob as f32,
                self.target_entropy,
            );
            self.state.sums.alpha_loss += loss as f64;
            self.state
                .alpha_opt
                .step(std::slice::from_mut(&mut self.state.log_alpha), &[grad]);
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
        let q1 = self
            .state
            .qf1
            .forward(&self.q_input, b, &mut self.q1_scratch);
        self.q1_values.copy_from_slice(q1);
        let q2 = self
            .state
            .qf2
            .forward(&self.q_input, b, &mut self.q2_scratch);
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
            (&self.state.qf1, &mut self.q1_scratch, &self.d_q),
            (&self.state.qf2, &mut self.q2_scratch, &self.d_q2),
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
        self.state.actor.backward(
            &mut self.actor_scratch,
            &self.d_actor_out,
            Some(&mut self.actor_grads),
            None,
        );
        let mean_log_prob = self.log_probs[..b].iter().map(|&l| l as f64).sum::<f64>() / b as f64;
        (actor_loss, mean_log_prob)
    }

    /// The run's outcome at this point (SAC takes no evaluation steps).
    fn outcome(&self, stopped: bool) -> TrainOutcome {
        TrainOutcome {
            policy: self.policy(),
            episodes: self.state.episodes,
            env_steps: self.state.env_steps,
            eval_steps: 0,
            stopped,
        }
    }

    /// The learner's state between two steps (see [`SacState`]), with its replay
    /// buffer's transitions and its env's snapshot.
    fn state(&self) -> SacState {
        SacState {
            buffer: self.buffer.state(),
            env: self.env.snapshot(),
            ..self.state.clone()
        }
    }

    /// Continues from `state`; refuses a state whose shapes do not fit this learner's
    /// config.
    fn restore(&mut self, mut state: SacState) -> Result<(), TrainError> {
        let live = &self.state;
        let fits = state.actor.num_params() == live.actor.num_params()
            && state.qf1.num_params() == live.qf1.num_params()
            && state.obs.len() == live.obs.len();
        if !fits {
            return Err(TrainError::Resume(
                "the SAC state's sizes differ from this config's networks or env".into(),
            ));
        }
        self.buffer.restore(&state.buffer)?;
        self.env
            .restore(&state.env)
            .map_err(|e| TrainError::Resume(e.to_string()))?;
        (state.buffer, state.env) = (BufferState::default(), serde_json::Value::Null);
        self.state = state;
        Ok(())
    }

    /// Starts the run afresh (the env reset for the first observation), or from `resume`.
    fn begin(&mut self, resume: Option<SacState>) -> Result<(), TrainError> {
        match resume {
            Some(state) => self.restore(state),
            None => {
                self.env
                    .reset(&mut self.state.reset_rng, &mut self.state.obs);
                Ok(())
            }
        }
    }

    fn policy(&self) -> Policy {
        Policy::Squashed {
            actor: self.state.actor.clone(),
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
    sac.begin(resume)?;
    let (d, a) = (sac.obs_dim, sac.act_dim);
    let mut next_obs = vec![0.0f32; d];
    let mut action = vec![0.0f32; a];
    let log_every = sac.config.log_every.unwrap_or(DEFAULT_LOG_EVERY);
    loop {
        // Between two steps every step's work is done, and the episode in progress is in
        // the state with the env's snapshot: a point to resume from.
        if checkpoints.due() {
            let saved = checkpoints.save(LearnerState::Sac(Box::new(sac.state())));
            if saved.is_break() {
                return Ok(sac.outcome(true));
            }
        }
        let global_step = sac.state.env_steps;
        if global_step < sac.config.learning_starts {
            for i in 0..a {
                action[i] = sac
                    .state
                    .action_rng
                    .random_range(sac.action_low[i]..=sac.action_high[i]);
            }
        } else {
            let out = sac
                .state
                .actor
                .forward(&sac.state.obs, 1, &mut sac.actor_scratch);
            for eps in &mut sac.noise[..a] {
                *eps = standard_normal(&mut sac.state.action_rng) as f32;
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
        sac.state.env_steps += 1;
        sac.state.episode_return += step.reward;
        sac.state.episode_length += 1;
        for (sum, term) in sac
            .state
            .episode_terms
            .iter_mut()
            .zip(step.info.reward_terms)
        {
            *sum += term;
        }
        sac.buffer.push(
            &sac.state.obs,
            &action,
            step.reward,
            &next_obs,
            step.terminated,
        );
        let mut stop = false;
        if step.done() {
            let record = EpisodeRecord {
                index: sac.state.episodes,
                env_steps: sac.state.env_steps,
                episode_return: sac.state.episode_return,
                length: sac.state.episode_length,
                outcome: step.info.outcome,
                reward_terms: sac.state.episode_terms,
                targets_reached: step.info.targets_reached,
            };
            sac.state.episodes += 1;
            sac.state.episode_return = 0.0;
            sac.state.episode_length = 0;
            sac.state.episode_terms = [0.0; MAX_REWARD_TERMS];
            stop |= sink(TrainEvent::EpisodeFinished(record)).is_break();
            sac.env.reset(&mut sac.state.reset_rng, &mut sac.state.obs);
        } else {
            sac.state.obs.copy_from_slice(&next_obs);
        }
        if stop {
            return Ok(sac.outcome(true));
        }
        if global_step >= sac.config.learning_starts {
            for _ in 0..sac.config.gradient_steps {
                sac.gradient_step(global_step)?;
            }
        }
        let exhausted = run
            .budget
            .exhausted(sac.state.episodes, sac.state.env_steps);
        if sac.state.sums.steps > 0 && (exhausted || sac.state.env_steps.is_multiple_of(log_every))
        {
            let record = UpdateRecord {
                update: sac.state.updates,
                env_steps: sac.state.env_steps,
                diagnostics: Diagnostics::Sac(sac.state.sums.diagnostics(sac.alpha())),
            };
            sac.state.updates += 1;
            sac.state.sums = LossSums::default();
            if sink(TrainEvent::Update(record)).is_break() && !exhausted {
                return Ok(sac.outcome(true));
            }
        }
        if exhausted {
            return Ok(sac.outcome(false));
        }
    }
}

#[cfg(test)]
mod tests;
