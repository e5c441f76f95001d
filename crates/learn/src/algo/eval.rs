//! Deterministic evaluation of a policy: K episodes stepped in lockstep, so the policy
//! runs on a batch of K observations per step instead of K single rows.

use super::policy::{PolicyRef, PolicyScratch};
use crate::config::ConfigError;
use crate::env::{Env, EnvConfig, Outcome};
use crate::rng::ChaCha8Rng;
use rand::{Rng, SeedableRng};

/// Evaluation envs with their own reset stream; reused across evaluations.
pub struct Evaluator {
    envs: Vec<Box<dyn Env>>,
    rng: ChaCha8Rng,
    observations: Vec<f32>,
    actions: Vec<f32>,
    active: Vec<bool>,
    returns: Vec<f64>,
    outcomes: Vec<Outcome>,
    scratch: PolicyScratch,
}

impl Evaluator {
    /// `episodes` envs of `env`, with layouts from `layout_seed` (the run's, so an `easy`
    /// evaluation sees the training layout) and starts from `rng` (the run's evaluation
    /// stream, never the training one).
    pub fn new(
        env: &EnvConfig,
        layout_seed: u64,
        episodes: usize,
        rng: ChaCha8Rng,
    ) -> Result<Self, ConfigError> {
        let envs: Vec<Box<dyn Env>> = (0..episodes)
            .map(|_| env.build(layout_seed))
            .collect::<Result<_, _>>()?;
        let (obs_dim, act_dim) = (
            envs[0].spec().observation_dim(),
            envs[0].spec().action_dim(),
        );
        Ok(Evaluator {
            observations: vec![0.0; episodes * obs_dim],
            actions: vec![0.0; episodes * act_dim],
            active: vec![false; episodes],
            returns: vec![0.0; episodes],
            outcomes: vec![Outcome::Running; episodes],
            envs,
            rng,
            scratch: PolicyScratch::default(),
        })
    }

    /// Runs one episode per env with `policy`, starts drawn from the evaluator's stream;
    /// returns the episode returns and the env steps taken.
    pub fn run(&mut self, policy: PolicyRef<'_>) -> (&[f64], u64) {
        let mut starts = self.rng.clone();
        let result = self.run_episodes(policy, &mut starts, None, None);
        self.rng = starts;
        (&self.returns, result)
    }

    /// Like [`Evaluator::run`], but env i plays the layout of schedule position
    /// `first + i·stride` (a layout of its own on `medium` and `hard` for a stride of a
    /// redraw period or more; `easy` has one layout).
    pub fn run_on_layouts(
        &mut self,
        policy: PolicyRef<'_>,
        first: u64,
        stride: u64,
    ) -> (&[f64], u64) {
        let mut starts = self.rng.clone();
        let result = self.run_episodes(policy, &mut starts, Some((first, stride)), None);
        self.rng = starts;
        (&self.returns, result)
    }

    /// Draws the starts of one comparison: every [`Evaluator::run_from`] given the same
    /// starts resets its episodes to the same poses and targets (common random numbers).
    pub fn next_starts(&mut self) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(self.rng.next_u64())
    }

    /// Runs one episode per env from `starts` (left untouched), on the layout of
    /// `schedule_position`'s episode, each cut after `horizon` steps if given (its return
    /// is then the partial sum); returns the returns and the env steps taken.
    pub fn run_from(
        &mut self,
        policy: PolicyRef<'_>,
        starts: &ChaCha8Rng,
        schedule_position: u64,
        horizon: Option<u32>,
    ) -> (&[f64], u64) {
        let mut starts = starts.clone();
        let steps = self.run_episodes(policy, &mut starts, Some((schedule_position, 0)), horizon);
        (&self.returns, steps)
    }

    fn run_episodes(
        &mut self,
        policy: PolicyRef<'_>,
        starts: &mut ChaCha8Rng,
        schedule: Option<(u64, u64)>,
        horizon: Option<u32>,
    ) -> u64 {
        let _flush = crate::nn::FlushSubnormals::new();
        let k = self.envs.len();
        let obs_dim = self.envs[0].spec().observation_dim();
        let act_dim = self.envs[0].spec().action_dim();
        for (i, env) in self.envs.iter_mut().enumerate() {
            if let Some((first, stride)) = schedule {
                env.set_schedule_position(first + i as u64 * stride);
            }
            env.reset(
                starts,
                &mut self.observations[i * obs_dim..(i + 1) * obs_dim],
            );
        }
        self.active.fill(true);
        self.returns.fill(0.0);
        self.outcomes.fill(Outcome::Running);
        let horizon = horizon.map_or(u64::MAX, u64::from);
        let mut steps = 0;
        let mut t = 0;
        while self.active.iter().any(|&a| a) {
            if t == horizon {
                break;
            }
            t += 1;
            policy.act(&self.observations, k, &mut self.scratch, &mut self.actions);
            for (i, env) in self.envs.iter_mut().enumerate() {
                if !self.active[i] {
                    continue;
                }
                let step = env.step(
                    &self.actions[i * act_dim..(i + 1) * act_dim],
                    &mut self.observations[i * obs_dim..(i + 1) * obs_dim],
                );
                steps += 1;
                self.returns[i] += step.reward;
                if step.done() {
                    self.active[i] = false;
                    self.outcomes[i] = step.info.outcome;
                }
            }
        }
        steps
    }

    /// The stream the evaluator draws its starts from (a checkpoint's part of it).
    pub fn rng_mut(&mut self) -> &mut ChaCha8Rng {
        &mut self.rng
    }

    /// How each episode of the last [`Evaluator::run`] ended.
    pub fn outcomes(&self) -> &[Outcome] {
        &self.outcomes
    }
}

/// What [`evaluate_again`] found: one return and outcome per episode, and the steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Reevaluation {
    /// Undiscounted return of each episode.
    pub returns: Vec<f64>,
    /// How each episode ended.
    pub outcomes: Vec<Outcome>,
    /// Env steps taken.
    pub eval_steps: u64,
}

impl Reevaluation {
    /// The share of episodes that ended with `outcome`.
    pub fn share(&self, outcome: Outcome) -> f64 {
        self.outcomes.iter().filter(|&&o| o == outcome).count() as f64 / self.outcomes.len() as f64
    }
}

/// A finished run's policy evaluated again, `episodes` deterministic episodes on `env`
/// with layouts from `layout_seed` (the run's seed: for `easy`, the site it trained on;
/// another: layouts it never saw) and starts from an evaluation substream of `run_seed`
/// that no training run or APPO evaluation uses. In batches of 100, so that 100,000
/// episodes need no 100,000 envs at once; on `medium` and `hard` every episode gets a
/// layout of its own (schedule positions 1000 apart, past any redraw period), as the
/// difficulty promises.
pub fn evaluate_again(
    env: &EnvConfig,
    run_seed: u64,
    layout_seed: u64,
    policy: PolicyRef<'_>,
    episodes: usize,
) -> Result<Reevaluation, ConfigError> {
    const BATCH: usize = 100;
    const STRIDE: u64 = 1000;
    let varied = matches!(env, EnvConfig::Auv(auv) if auv.difficulty != crate::env::auv::world::Difficulty::Easy);
    let mut evaluator = Evaluator::new(
        env,
        layout_seed,
        episodes.clamp(1, BATCH),
        crate::rng::substream(run_seed, crate::rng::Purpose::Evaluation, 2),
    )?;
    let mut result = Reevaluation {
        returns: Vec::with_capacity(episodes),
        outcomes: Vec::with_capacity(episodes),
        eval_steps: 0,
    };
    while result.returns.len() < episodes {
        let first = result.returns.len() as u64 * STRIDE;
        let (batch, steps) = if varied {
            evaluator.run_on_layouts(policy, first, STRIDE)
        } else {
            evaluator.run(policy)
        };
        let take = (episodes - result.returns.len()).min(batch.len());
        result.returns.extend_from_slice(&batch[..take]);
        result
            .outcomes
            .extend_from_slice(&evaluator.outcomes()[..take]);
        result.eval_steps += steps;
    }
    Ok(result)
}

/// Mean and population standard deviation (the sum of squares ÷ n): the spread of one
/// run's evaluation episodes, as stored with every evaluation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    mean_and_spread(values, 0)
}

/// Mean and sample standard deviation (÷ n − 1; 0 for a single value): the spread of a
/// group's seeds in `farm report`.
pub fn mean_sample_std(values: &[f64]) -> (f64, f64) {
    mean_and_spread(values, 1)
}

/// Mean and √(Σ(v − mean)² ÷ (n − `lost`)), NaN for no values.
fn mean_and_spread(values: &[f64], lost: usize) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() <= lost {
        return (mean, 0.0);
    }
    let squares = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
    (mean, (squares / (values.len() - lost) as f64).sqrt())
}
