//! Proximal policy optimisation (Schulman et al. 2017), as CleanRL's
//! `ppo_continuous_action.py` and SB3's `PPO`, with SB3's value bootstrap at time-limit
//! truncation.
//!
//! Read in order: [`PpoConfig`] (`ppo/config.rs`); the networks (a tanh MLP for the
//! Gaussian mean with a state-independent log-std, a tanh MLP for the value);
//! [`Ppo::collect`] (the rollout into `[T × N]` storage); [`Ppo::update`] (GAE, then
//! epochs of shuffled minibatches with the clipped surrogate of paper Eq. 20); [`train`],
//! the loop. The losses are the free functions [`clipped_surrogate`] and [`value_loss`]
//! (`ppo/loss.rs`), written with their gradients. What a checkpoint keeps is one struct
//! the learner owns, [`PpoState`].

use super::policy::{Policy, PolicyRef, command_from_unit};
use super::{
    Budget, Checkpoints, Diagnostics, EpisodeRecord, EventSink, LearnerState, PpoDiagnostics,
    RunConfig, TrainError, TrainEvent, TrainOutcome, UpdateRecord,
};
use crate::config::ConfigError;
use crate::env::{Env, MAX_REWARD_TERMS};
use crate::nn::dist::gaussian;
use crate::nn::mlp::standard_normal;
use crate::nn::{Adam, Mlp, MlpScratch, RewardScaler, RunningMeanStd, clip_grad_norm};
use crate::rng::{self, ChaCha8Rng, Purpose};
use rand::RngExt;
use serde::{Deserialize, Serialize};

mod config;
mod loss;

pub use config::{MAX_ROLLOUT, PpoConfig, Rollout};
pub use loss::{SurrogateStats, clipped_surrogate, explained_variance, value_loss};

/// Everything a [`Ppo`] learner's future depends on between two updates. The rollout
/// storage is empty there (the next rollout overwrites it), so only the networks,
/// optimisers, normalisers, streams, envs and the episodes in progress are kept.
///
/// The learner owns its state as this one struct ([`Ppo::state`] is a copy of it), so
/// a field added here is saved and restored without another line.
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
    /// The envs' snapshots ([`Env::snapshot`]): empty while the learner runs, whose live
    /// envs are trait objects beside this struct; filled in a copy by [`Ppo::state`].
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
    /// Networks, optimisers, normalisers, streams, the live episodes and the counters:
    /// what a checkpoint keeps.
    pub(crate) state: PpoState,
    obs_dim: usize,
    act_dim: usize,
    /// The actor acts in [−1, 1] per dimension; commands are bias + scale·u.
    action_scale: Vec<f32>,
    action_bias: Vec<f32>,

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

    /// The critic's values of the live observations.
    next_values: Vec<f32>,

    // Scratch.
    actor_scratch: MlpScratch,
    critic_scratch: MlpScratch,
    noise: Vec<f32>,
    step_actions: Vec<f32>,
    step_commands: Vec<f32>,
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
            actor_scratch: MlpScratch::new(&actor, batch_capacity),
            critic_scratch: MlpScratch::new(&critic, batch_capacity),
            actor_grads: vec![0.0; actor.num_params()],
            critic_grads: vec![0.0; critic.num_params()],
            log_std_grads: vec![0.0; act_dim],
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
            next_values: vec![0.0; n],
            noise: vec![0.0; n * act_dim],
            step_actions: vec![0.0; n * act_dim],
            step_commands: vec![0.0; n * act_dim],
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
            envs,
            obs_dim,
            act_dim,
            action_scale,
            action_bias,
            state: PpoState {
                log_std: vec![config.log_std_init; act_dim],
                actor_opt: Adam::new(actor.num_params(), lr, eps),
                log_std_opt: Adam::new(act_dim, lr, eps),
                critic_opt: Adam::new(critic.num_params(), lr, eps),
                obs_rms: RunningMeanStd::new(obs_dim),
                reward_scaler: RewardScaler::new(n, config.gamma),
                reset_rngs: (0..n as u64)
                    .map(|i| rng::substream(run.seed, Purpose::EnvReset, i))
                    .collect(),
                action_rng: rng::stream(run.seed, Purpose::ActionSampling),
                minibatch_rng: rng::stream(run.seed, Purpose::Minibatch),
                indices: (0..capacity as u32).collect(),
                envs: Vec::new(),
                raw_obs: vec![0.0; n * obs_dim],
                next_obs: vec![0.0; n * obs_dim],
                episode_return: vec![0.0; n],
                episode_length: vec![0; n],
                episode_terms: vec![[0.0; MAX_REWARD_TERMS]; n],
                episodes: 0,
                env_steps: 0,
                updates: 0,
                // After the optimisers, which take their sizes.
                actor,
                critic,
            },
            config,
        })
    }

    /// The learner's state between updates (see [`PpoState`]), its envs' snapshots
    /// included.
    pub(crate) fn state(&self) -> PpoState {
        PpoState {
            envs: self.envs.iter().map(|e| e.snapshot()).collect(),
            ..self.state.clone()
        }
    }

    /// Continues from `state` instead of [`Ppo::start`]; refuses a state whose shapes do
    /// not fit this learner's config.
    pub(crate) fn restore(&mut self, mut state: PpoState) -> Result<(), TrainError> {
        let live = &self.state;
        let fits = state.actor.num_params() == live.actor.num_params()
            && state.critic.num_params() == live.critic.num_params()
            && state.log_std.len() == live.log_std.len()
            && state.indices.len() == live.indices.len()
            && state.envs.len() == self.envs.len()
            && state.raw_obs.len() == live.raw_obs.len()
            && state.next_obs.len() == live.next_obs.len()
            && state.reset_rngs.len() == live.reset_rngs.len();
        if !fits {
            return Err(TrainError::Resume(
                "the PPO state's sizes differ from this config's networks or envs".into(),
            ));
        }
        for (env, snapshot) in self.envs.iter_mut().zip(&state.envs) {
            env.restore(snapshot)
                .map_err(|e| TrainError::Resume(e.to_string()))?;
        }
        state.envs.clear();
        self.state = state;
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
                &mut self.state.reset_rngs[i],
                &mut self.state.raw_obs[i * d..(i + 1) * d],
            );
        }
        self.observe();
    }

    /// Merges the live raw observations into the statistics and normalises them.
    fn observe(&mut self) {
        if self.config.normalize_obs {
            self.state
                .obs_rms
                .update_batch(&self.state.raw_obs, self.envs.len());
            self.state
                .obs_rms
                .normalize(&self.state.raw_obs, &mut self.state.next_obs);
        } else {
            self.state.next_obs.copy_from_slice(&self.state.raw_obs);
        }
    }

    /// The current policy, borrowed.
    pub(crate) fn policy(&self) -> PolicyRef<'_> {
        PolicyRef::Gaussian {
            actor: &self.state.actor,
            action_scale: &self.action_scale,
            action_bias: &self.action_bias,
            obs_norm: self.config.normalize_obs.then_some(&self.state.obs_rms),
        }
    }

    /// The current policy, owned, for saving.
    pub(crate) fn to_policy(&self) -> Policy {
        Policy::Gaussian {
            actor: self.state.actor.clone(),
            action_scale: self.action_scale.clone(),
            action_bias: self.action_bias.clone(),
            log_std: self.state.log_std.clone(),
            obs_norm: self
                .config
                .normalize_obs
                .then(|| self.state.obs_rms.clone()),
            reward_norm: self
                .config
                .normalize_reward
                .then(|| self.state.reward_scaler.return_stats.clone()),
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
            self.obs[row * d..(row + n) * d].copy_from_slice(&self.state.next_obs);

            // Sample a ~ N(μ(s), σ²) for every env at once.
            let means = self
                .state
                .actor
                .forward(&self.state.next_obs, n, &mut self.actor_scratch);
            for eps in self.noise.iter_mut() {
                *eps = standard_normal(&mut self.state.action_rng) as f32;
            }
            for i in 0..n {
                let (mean, noise) = (&means[i * a..(i + 1) * a], &self.noise[i * a..(i + 1) * a]);
                let action = &mut self.step_actions[i * a..(i + 1) * a];
                gaussian::sample(mean, &self.state.log_std, noise, action);
                self.log_probs[row + i] = gaussian::log_prob(mean, &self.state.log_std, action);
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
                let obs = &mut self.state.raw_obs[i * d..(i + 1) * d];
                let step = self.envs[i].step(&self.step_commands[i * a..(i + 1) * a], obs);
                self.envs[i].spec().hide_episode_flags(obs);
                self.state.env_steps += 1;
                self.state.episode_return[i] += step.reward;
                self.state.episode_length[i] += 1;
                for (sum, term) in self.state.episode_terms[i]
                    .iter_mut()
                    .zip(step.info.reward_terms)
                {
                    *sum += term;
                }
                let reward = if self.config.normalize_reward {
                    self.state.reward_scaler.scale(i, step.reward, step.done())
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
                        index: self.state.episodes,
                        env_steps: self.state.env_steps,
                        episode_return: self.state.episode_return[i],
                        length: self.state.episode_length[i],
                        outcome: step.info.outcome,
                        reward_terms: self.state.episode_terms[i],
                        targets_reached: step.info.targets_reached,
                    };
                    self.state.episodes += 1;
                    self.state.episode_return[i] = 0.0;
                    self.state.episode_length[i] = 0;
                    self.state.episode_terms[i] = [0.0; MAX_REWARD_TERMS];
                    episode_ended = true;
                    stop |= sink(TrainEvent::EpisodeFinished(record)).is_break();
                    self.envs[i].reset(&mut self.state.reset_rngs[i], obs);
                }
            }
            // Terminal observations are normalised with the statistics of this step, as
            // SB3's VecNormalize does; their raw copies waited in `truncated_obs`.
            let first_new = self.truncations.partition_point(|&idx| idx < row);
            self.observe();
            if self.config.normalize_obs {
                for k in first_new..self.truncations.len() {
                    self.state
                        .obs_rms
                        .normalize_in_place(&mut self.truncated_obs[k * d..(k + 1) * d]);
                }
            }
            self.steps += 1;
            if stop {
                return Collected::Stopped;
            }
            if budget.exhausted(self.state.episodes, self.state.env_steps) {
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
            .state
            .critic
            .forward(&self.obs[..len * d], len, &mut self.critic_scratch);
        self.values[..len].copy_from_slice(values);
        // Time-limit truncation is not a terminal state: add γ·V(s_final) to its reward.
        let truncated = self.truncations.len();
        if truncated > 0 {
            let v = self.state.critic.forward(
                &self.truncated_obs[..truncated * d],
                truncated,
                &mut self.critic_scratch,
            );
            for (k, &idx) in self.truncations.iter().enumerate() {
                self.rewards[idx] += gamma * v[k];
            }
        }
        let next_values =
            self.state
                .critic
                .forward(&self.state.next_obs, n, &mut self.critic_scratch);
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
            (budget.remaining_fraction(self.state.episodes, self.state.env_steps) as f32)
                * config.learning_rate
        } else {
            config.learning_rate
        };
        for opt in [
            &mut self.state.actor_opt,
            &mut self.state.log_std_opt,
            &mut self.state.critic_opt,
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
        let mut all_indices = std::mem::take(&mut self.state.indices);
        let indices = &mut all_indices[..len];
        for (i, slot) in indices.iter_mut().enumerate() {
            *slot = i as u32;
        }
        for _ in 0..epochs {
            epochs_run += 1;
            shuffle(indices, &mut self.state.minibatch_rng);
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
                    self.state.indices = all_indices;
                    return Err(TrainError::NonFinite {
                        what: "PPO loss",
                        update: self.state.updates,
                        env_steps: self.state.env_steps,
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
                self.state
                    .actor_opt
                    .step(&mut self.state.actor.params, &self.actor_grads);
                self.state
                    .log_std_opt
                    .step(&mut self.state.log_std, &self.log_std_grads);
                self.state
                    .critic_opt
                    .step(&mut self.state.critic.params, &self.critic_grads);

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
        self.state.indices = all_indices;
        let steps = minibatches.max(1) as f64;
        let record = UpdateRecord {
            update: self.state.updates,
            env_steps: self.state.env_steps,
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
        self.state.updates += 1;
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
            .state
            .actor
            .forward(&self.mb_obs[..m * d], m, &mut self.actor_scratch);
        for j in 0..m {
            let mean = &means[j * a..(j + 1) * a];
            self.new_log_probs[j] = gaussian::log_prob(
                mean,
                &self.state.log_std,
                &self.mb_actions[j * a..(j + 1) * a],
            );
        }
        let surrogate = clipped_surrogate(
            &self.new_log_probs[..m],
            &self.mb_log_probs[..m],
            &self.mb_advantages[..m],
            clip,
            &mut self.d_log_probs[..m],
        );
        let entropy = gaussian::entropy(&self.state.log_std);
        self.d_means[..m * a].fill(0.0);
        self.log_std_grads.fill(-self.config.ent_coef);
        for j in 0..m {
            gaussian::add_log_prob_grad(
                &means[j * a..(j + 1) * a],
                &self.state.log_std,
                &self.mb_actions[j * a..(j + 1) * a],
                self.d_log_probs[j],
                &mut self.d_means[j * a..(j + 1) * a],
                &mut self.log_std_grads,
            );
        }
        self.state.actor.backward(
            &mut self.actor_scratch,
            &self.d_means[..m * a],
            Some(&mut self.actor_grads),
            None,
        );

        // Value loss, weighted by vf_coef.
        let new_values =
            self.state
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
        self.state.critic.backward(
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
            episodes: self.state.episodes,
            env_steps: self.state.env_steps,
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
mod tests;
