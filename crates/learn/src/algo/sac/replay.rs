//! SAC's replay buffer: a ring of transitions allocated once, and its stored part for
//! a checkpoint.

use super::TrainError;
use serde::{Deserialize, Serialize};

/// Transitions in a ring of fixed capacity, allocated once.
pub struct ReplayBuffer {
    pub(super) obs_dim: usize,
    pub(super) act_dim: usize,
    pub(super) capacity: usize,
    pub(super) len: usize,
    pub(super) next: usize,
    pub(super) obs: Vec<f32>,
    pub(super) next_obs: Vec<f32>,
    pub(super) actions: Vec<f32>,
    pub(super) rewards: Vec<f32>,
    pub(super) terminated: Vec<f32>,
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
    pub(super) fn state(&self) -> BufferState {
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

    pub(super) fn restore(&mut self, state: &BufferState) -> Result<(), TrainError> {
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
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub(super) struct BufferState {
    pub(super) len: usize,
    pub(super) next: usize,
    pub(super) obs: Vec<f32>,
    pub(super) next_obs: Vec<f32>,
    pub(super) actions: Vec<f32>,
    pub(super) rewards: Vec<f32>,
    pub(super) terminated: Vec<f32>,
}
