//! N environments stepped together in one thread, with automatic reset.

use super::{Env, Step};
use crate::rng::ChaCha8Rng;

/// A batch of environments of one kind, stepped in lockstep.
///
/// Observations live in one `[n × obs_dim]` buffer, so a policy can run on the whole
/// batch at once. When an env's episode ends, its terminal observation is copied to
/// [`VecEnv::final_observations`] (needed to bootstrap at truncation) and the env is reset
/// at once from its own reset stream.
pub struct VecEnv<E: Env> {
    envs: Vec<E>,
    reset_rngs: Vec<ChaCha8Rng>,
    observations: Vec<f32>,
    final_observations: Vec<f32>,
    steps: Vec<Step>,
    observation_dim: usize,
    action_dim: usize,
}

impl<E: Env> VecEnv<E> {
    /// Wraps `envs`, each with its own reset stream; panics if the counts differ or the
    /// envs disagree on their dimensions.
    pub fn new(envs: Vec<E>, reset_rngs: Vec<ChaCha8Rng>) -> Self {
        assert_eq!(envs.len(), reset_rngs.len(), "one reset stream per env");
        assert!(!envs.is_empty(), "a VecEnv needs at least one env");
        let observation_dim = envs[0].spec().observation_dim();
        let action_dim = envs[0].spec().action_dim();
        assert!(
            envs.iter()
                .all(|e| e.spec().observation_dim() == observation_dim
                    && e.spec().action_dim() == action_dim)
        );
        let n = envs.len();
        let idle = Step {
            reward: 0.0,
            terminated: false,
            truncated: false,
            info: super::Info {
                outcome: super::Outcome::Running,
                reward_terms: [0.0; super::MAX_REWARD_TERMS],
                position: [0.0; 2],
                targets_reached: 0,
            },
        };
        VecEnv {
            envs,
            reset_rngs,
            observations: vec![0.0; n * observation_dim],
            final_observations: vec![0.0; n * observation_dim],
            steps: vec![idle; n],
            observation_dim,
            action_dim,
        }
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: a `VecEnv` holds at least one env.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Resets every env; the observations are then in [`VecEnv::observations`].
    pub fn reset(&mut self) {
        let d = self.observation_dim;
        for (i, env) in self.envs.iter_mut().enumerate() {
            env.reset(
                &mut self.reset_rngs[i],
                &mut self.observations[i * d..(i + 1) * d],
            );
        }
    }

    /// Steps every env with its slice of `actions` (`[n × action_dim]`), resetting the
    /// ones whose episode ended. Returns the step results, one per env.
    pub fn step(&mut self, actions: &[f32]) -> &[Step] {
        let (d, a) = (self.observation_dim, self.action_dim);
        assert_eq!(
            actions.len(),
            self.envs.len() * a,
            "actions must be [n × action_dim]"
        );
        for (i, env) in self.envs.iter_mut().enumerate() {
            let obs = &mut self.observations[i * d..(i + 1) * d];
            let step = env.step(&actions[i * a..(i + 1) * a], obs);
            if step.done() {
                self.final_observations[i * d..(i + 1) * d].copy_from_slice(obs);
                env.reset(&mut self.reset_rngs[i], obs);
            }
            self.steps[i] = step;
        }
        &self.steps
    }

    /// Current observations, `[n × obs_dim]`.
    pub fn observations(&self) -> &[f32] {
        &self.observations
    }

    /// Terminal observations of the envs whose last step ended an episode.
    pub fn final_observations(&self) -> &[f32] {
        &self.final_observations
    }

    /// The wrapped environments.
    pub fn envs(&self) -> &[E] {
        &self.envs
    }
}
