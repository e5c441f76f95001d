//! The final policy's paths on fixed evaluation layouts (the paper's Fig. 4).
//!
//! After training, a run drives its final policy deterministically through
//! [`TRAJECTORY_LAYOUTS`] episodes of its own world: the run's first obstacle layout (for
//! `easy`, the only one it trained on) with start poses and targets from the run's
//! trajectory stream. The layouts therefore depend only on the env config and the seed:
//! PPO, APPO and SAC runs of one seed are drawn on the same sites.

use super::RunConfig;
use super::policy::{Policy, PolicyScratch};
use crate::config::ConfigError;
use crate::env::auv::world::Obstacle;
use crate::env::auv::{AuvConfig, AuvEnv};
use crate::env::{Env, EnvConfig, Outcome};
use crate::rng::{self, ChaCha8Rng, Purpose};
use serde::{Deserialize, Serialize};

/// Evaluation layouts each AUV run records a path on.
pub const TRAJECTORY_LAYOUTS: u32 = 3;

/// What is drawn under a path: the site, its obstacles and the episode's targets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Site {
    /// Width and height (m).
    pub size: [f64; 2],
    /// Obstacles of the layout.
    pub obstacles: Vec<Obstacle>,
    /// Safe distance l_safe (m).
    pub l_safe: f64,
    /// Target radius l_max (m).
    pub l_max: f64,
    /// Start pose [x, y, ψ].
    pub start: [f64; 3],
    /// Targets in visiting order.
    pub targets: Vec<[f64; 2]>,
}

/// One deterministic episode of the final policy on an evaluation layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRecord {
    /// Index of the evaluation layout (0-based).
    pub layout: u32,
    /// The site the path was driven on.
    pub site: Site,
    /// Positions (x, y) from the start, one per step.
    pub path: Vec<[f64; 2]>,
    /// How the episode ended.
    pub outcome: Outcome,
    /// Undiscounted return.
    pub episode_return: f64,
    /// Targets reached.
    pub targets_reached: u32,
}

/// The paths of `policy` on the run's evaluation layouts; none for envs without a site.
pub fn record(run: &RunConfig, policy: &Policy) -> Result<Vec<TrajectoryRecord>, ConfigError> {
    let EnvConfig::Auv(auv) = &run.env else {
        return Ok(Vec::new());
    };
    let mut env = AuvEnv::new(auv.clone(), run.seed)?;
    let mut rng = rng::stream(run.seed, Purpose::Trajectory);
    // Every layout is drawn in the first epoch of the schedule: the obstacles the run
    // started on.
    Ok((0..TRAJECTORY_LAYOUTS)
        .map(|layout| drive_episode(&mut env, &mut rng, policy, layout))
        .collect())
}

/// `episodes` deterministic episodes of `policy` on the obstacles an env of layout seed
/// `layout_seed` has at episode `position` of its schedule (the layout a run with that
/// seed trained on there), each from a start and targets drawn from `starts`. A policy
/// that does not fit the env is refused.
pub fn drive(
    auv: &AuvConfig,
    layout_seed: u64,
    position: u64,
    starts: &mut ChaCha8Rng,
    policy: &Policy,
    episodes: u32,
) -> Result<Vec<TrajectoryRecord>, ConfigError> {
    let mut env = AuvEnv::new(auv.clone(), layout_seed)?;
    let spec = env.spec();
    policy
        .check_fits(spec.observation_dim(), spec.action_dim())
        .map_err(|e| ConfigError::new("policy", e))?;
    Ok((0..episodes)
        .map(|episode| {
            env.set_schedule_position(position);
            drive_episode(&mut env, starts, policy, episode)
        })
        .collect())
}

/// One episode from a reset drawn from `rng`, recorded as layout `layout`.
fn drive_episode(
    env: &mut AuvEnv,
    rng: &mut ChaCha8Rng,
    policy: &Policy,
    layout: u32,
) -> TrajectoryRecord {
    let spec = env.spec().clone();
    let mut observation = vec![0.0; spec.observation_dim()];
    let mut action = vec![0.0; spec.action_dim()];
    let mut scratch = PolicyScratch::default();
    env.reset(rng, &mut observation);
    let config = env.config();
    let episode = env.episode_layout().clone();
    let site = Site {
        size: [config.world.width, config.world.height],
        obstacles: env.obstacles().to_vec(),
        l_safe: config.l_safe,
        l_max: config.l_max,
        start: episode.start,
        targets: episode.targets,
    };
    let mut path = vec![[site.start[0], site.start[1]]];
    let mut episode_return = 0.0;
    loop {
        policy
            .as_ref()
            .act(&observation, 1, &mut scratch, &mut action);
        let step = env.step(&action, &mut observation);
        episode_return += step.reward;
        path.push(step.info.position);
        if step.done() {
            return TrajectoryRecord {
                layout,
                site,
                path,
                outcome: step.info.outcome,
                episode_return,
                targets_reached: step.info.targets_reached,
            };
        }
    }
}
