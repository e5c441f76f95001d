//! The AUV navigation task of the paper (§2–3): dynamics, controller, sonar, world, reward.
//!
//! One step of [`AuvEnv`]:
//! 1. clip the action to the command [v, ω] ∈ [v_min, v_max] × [−ω_max, ω_max] (Eq. 12, 17d);
//! 2. the [`controller`] turns it into thrust τ, held for Δt;
//! 3. the [`vehicle`] model integrates Δt in RK4 substeps;
//! 4. the [`sonar`] beams are cast against the [`world`];
//! 5. the [`reward`] terms are computed and the episode ends on a collision, at the last
//!    target, or (truncation) at the step limit.
//!
//! **Observation** (Eq. 11), each component normalised to a fixed range, for `n` beams:
//!
//! | index | name | formula | range |
//! |---|---|---|---|
//! | 0..n | `beam_k` | l_k / r_m | [0, 1] |
//! | n | `target_distance` | l_{A↔T} / √(W² + H²) | [0, 1] |
//! | n+1 | `yaw` | wrap(ψ) / π | [−1, 1] |
//! | n+2 | `target_bearing` | wrap(atan2(y_T − y, x_T − x) − ψ) / π, positive to port | [−1, 1] |
//! | n+3 | `done` | χ: 1 on the last observation of an episode, else 0 | [0, 1] |
//!
//! χ is an [`EnvSpec::episode_flags`] component: learners zero it before their networks
//! see an observation, so it never reaches a network (docs/ENVIRONMENT.md).

pub mod controller;
pub mod reward;
pub mod sonar;
pub mod vehicle;
pub mod world;

use self::controller::{ControllerConfig, VelocityController};
use self::reward::RewardConfig;
use self::sonar::{SonarConfig, ray_circle, ray_walls};
use self::vehicle::{State, Vehicle, VehicleChoice};
use self::world::{Difficulty, EpisodeLayout, FreeSpace, Obstacle, WorldConfig};
use super::{Env, EnvError, EnvSpec, Info, MAX_REWARD_TERMS, Outcome, Step, wrap_angle};
use crate::config::{ConfigError, check_positive, check_range};
use crate::rng::{self, ChaCha8Rng, Purpose};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Everything that defines the AUV task; defaults are the paper's Table 1 and docs/DESIGN.md §3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AuvConfig {
    /// The vehicle: `"bluerov2"` (default), `"remus100"` or `{"custom": {…}}`.
    pub vehicle: VehicleChoice,
    /// Gains of the velocity controller.
    pub controller: ControllerConfig,
    /// Sonar equation parameters and the beam fan.
    pub sonar: SonarConfig,
    /// Site, obstacles, targets and the layout schedule.
    pub world: WorldConfig,
    /// Reward magnitudes and weights δ.
    pub reward: RewardConfig,
    /// How often the obstacle layout changes.
    pub difficulty: Difficulty,
    /// Agent time step Δt (s), Table 1: 0.25.
    pub dt: f64,
    /// RK4 substeps per Δt.
    pub substeps: u32,
    /// Steps before truncation, Table 1: 2000.
    pub max_episode_steps: u32,
    /// Least commanded speed v_min (m/s).
    pub v_min: f64,
    /// Greatest commanded speed v_max (m/s), Table 1: 1.0.
    pub v_max: f64,
    /// Greatest commanded turn rate ω_max (rad/s), Table 1: 1.6.
    pub omega_max: f64,
    /// Safe distance l_safe (m), Table 1: 1.6. A beam shorter than this is a collision.
    pub l_safe: f64,
    /// Target distance l_max (m), Table 1: 2.5. Closer than this, a target is reached.
    pub l_max: f64,
}

impl Default for AuvConfig {
    fn default() -> Self {
        AuvConfig {
            vehicle: VehicleChoice::default(),
            controller: ControllerConfig::default(),
            sonar: SonarConfig::default(),
            world: WorldConfig::default(),
            reward: RewardConfig::default(),
            difficulty: Difficulty::default(),
            dt: 0.25,
            substeps: 10,
            max_episode_steps: 2000,
            v_min: 0.0,
            v_max: 1.0,
            omega_max: 1.6,
            l_safe: 1.6,
            l_max: 2.5,
        }
    }
}

impl AuvConfig {
    /// Rejects out-of-range values, naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let VehicleChoice::Custom(params) = &self.vehicle {
            params.validate().map_err(|e| e.within("vehicle.custom"))?;
        }
        check_range("dt", self.dt, 1e-4, 10.0)?;
        self.controller
            .validate(self.dt)
            .map_err(|e| e.within("controller"))?;
        self.sonar.validate().map_err(|e| e.within("sonar"))?;
        check_positive("l_safe", self.l_safe)?;
        check_positive("l_max", self.l_max)?;
        self.world
            .validate(self.l_safe)
            .map_err(|e| e.within("world"))?;
        self.reward.validate().map_err(|e| e.within("reward"))?;
        if !(1..=10_000).contains(&self.substeps) {
            return Err(ConfigError::new(
                "substeps",
                format!("must be in [1, 10000], got {}", self.substeps),
            ));
        }
        if self.max_episode_steps == 0 {
            return Err(ConfigError::new("max_episode_steps", "must be at least 1"));
        }
        check_positive("v_max", self.v_max)?;
        check_range("v_min", self.v_min, 0.0, self.v_max)?;
        check_positive("omega_max", self.omega_max)?;
        Ok(())
    }
}

/// The AUV navigation environment.
#[derive(Debug, Clone)]
pub struct AuvEnv {
    config: AuvConfig,
    spec: EnvSpec,
    vehicle: Vehicle,
    controller: VelocityController,
    detection_range: f64,
    /// (cos, sin) of each beam's angle relative to the heading.
    beam_directions: Vec<[f64; 2]>,
    layout_seed: u64,
    layout_rng: ChaCha8Rng,
    layout_epoch: u64,
    episodes_started: u64,
    obstacles: Vec<Obstacle>,
    free_space: FreeSpace,
    episode: EpisodeLayout,
    current_target: usize,
    state: State,
    beams: Vec<f64>,
    /// Broad-phase scratch: obstacles within sonar range this step.
    near_obstacles: Vec<usize>,
    steps: u32,
    target_distance: f64,
    heading_error: f64,
}

impl AuvEnv {
    /// An environment whose layouts come from `layout_seed`'s layout stream.
    pub fn new(config: AuvConfig, layout_seed: u64) -> Result<Self, ConfigError> {
        config.validate()?;
        let n = config.sonar.beams as usize;
        let mut observation_names: Vec<String> = (0..n).map(|k| format!("beam_{k:02}")).collect();
        observation_names
            .extend(["target_distance", "yaw", "target_bearing", "done"].map(String::from));
        let mut observation_low = vec![0.0; n];
        observation_low.extend([0.0, -1.0, -1.0, 0.0]);
        let spec = EnvSpec {
            observation_names,
            observation_low,
            observation_high: vec![1.0; n + 4],
            action_names: vec!["v".into(), "omega".into()],
            action_low: vec![config.v_min as f32, -config.omega_max as f32],
            action_high: vec![config.v_max as f32, config.omega_max as f32],
            reward_terms: vec!["collision".into(), "goal".into(), "progress".into()],
            state_names: ["x", "y", "theta", "u", "v", "r"]
                .map(String::from)
                .to_vec(),
            max_episode_steps: config.max_episode_steps,
            episode_flags: vec![n + 3],
        };
        let beam_directions = config
            .sonar
            .beam_angles()
            .iter()
            .map(|&a| [crate::math::cos(a), crate::math::sin(a)])
            .collect();
        let mut env = AuvEnv {
            spec,
            vehicle: Vehicle::new(config.vehicle.params()),
            controller: VelocityController::new(config.controller),
            detection_range: config.sonar.detection_range(),
            beam_directions,
            layout_seed,
            layout_rng: rng::stream(layout_seed, Purpose::EnvLayout),
            layout_epoch: 0,
            episodes_started: 0,
            obstacles: Vec::with_capacity(config.world.max_obstacles()),
            free_space: FreeSpace::default(),
            episode: EpisodeLayout {
                start: [0.0; 3],
                targets: Vec::with_capacity(config.world.targets as usize),
            },
            current_target: 0,
            state: [0.0; 6],
            beams: vec![0.0; n],
            near_obstacles: Vec::with_capacity(config.world.max_obstacles()),
            steps: 0,
            target_distance: 0.0,
            heading_error: 0.0,
            config,
        };
        env.redraw_obstacles();
        Ok(env)
    }

    /// The resolved config.
    pub fn config(&self) -> &AuvConfig {
        &self.config
    }

    /// The vehicle model.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// Sonar detection radius r_m (m), Eq. (9).
    pub fn detection_range(&self) -> f64 {
        self.detection_range
    }

    /// The current obstacle layout.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Which layout of the schedule is in force (see [`world::layout_epoch`]).
    pub fn layout_epoch(&self) -> u64 {
        self.layout_epoch
    }

    /// Episodes started so far (resets and scenarios).
    pub fn episodes_started(&self) -> u64 {
        self.episodes_started
    }

    /// The current episode's start pose and targets.
    pub fn episode_layout(&self) -> &EpisodeLayout {
        &self.episode
    }

    /// Index of the target being sought.
    pub fn current_target(&self) -> usize {
        self.current_target
    }

    /// The latest beam readings (m), in beam order.
    pub fn beam_readings(&self) -> &[f64] {
        &self.beams
    }

    /// (cos, sin) of each beam's angle relative to the heading.
    pub fn beam_directions(&self) -> &[[f64; 2]] {
        &self.beam_directions
    }

    /// Replaces the obstacle layout and starts an episode from `episode` (for tests,
    /// fixed evaluation layouts and pictures). The layout schedule resumes at the next
    /// [`Env::reset`].
    pub fn start_scenario(
        &mut self,
        obstacles: &[Obstacle],
        episode: &EpisodeLayout,
        observation: &mut [f32],
    ) {
        self.obstacles.clear();
        self.obstacles.extend_from_slice(obstacles);
        self.rebuild_free_space();
        self.episode.clone_from(episode);
        self.episodes_started += 1;
        self.begin_episode(observation);
    }

    /// Moves to layout `epoch` of the schedule. Layouts are the successive draws of the
    /// layout stream, so an env that jumps (an evaluator following training) draws the
    /// ones it skipped, rewinding the stream to go back; the free-space grid is rebuilt
    /// for the last only.
    fn advance_layout(&mut self, epoch: u64) {
        if epoch < self.layout_epoch {
            self.layout_rng = rng::stream(self.layout_seed, Purpose::EnvLayout);
            self.layout_epoch = 0;
            world::draw_obstacles(
                &mut self.layout_rng,
                &self.config.world,
                self.config.difficulty,
                &mut self.obstacles,
            );
        }
        while self.layout_epoch < epoch {
            world::draw_obstacles(
                &mut self.layout_rng,
                &self.config.world,
                self.config.difficulty,
                &mut self.obstacles,
            );
            self.layout_epoch += 1;
        }
        self.rebuild_free_space();
    }

    fn redraw_obstacles(&mut self) {
        world::draw_obstacles(
            &mut self.layout_rng,
            &self.config.world,
            self.config.difficulty,
            &mut self.obstacles,
        );
        self.rebuild_free_space();
    }

    fn rebuild_free_space(&mut self) {
        let w = &self.config.world;
        self.free_space.rebuild(
            &self.obstacles,
            [w.width, w.height],
            self.config.l_safe,
            w.grid_resolution,
        );
    }

    fn begin_episode(&mut self, observation: &mut [f32]) {
        let [x, y, psi] = self.episode.start;
        self.state = [x, y, wrap_angle(psi), 0.0, 0.0, 0.0];
        self.controller.reset();
        self.current_target = 0;
        self.steps = 0;
        self.sense();
        self.observe(observation, false);
    }

    /// Casts the beams and measures the current target; returns the shortest beam.
    fn sense(&mut self) -> f64 {
        let [x, y, psi] = [self.state[0], self.state[1], self.state[2]];
        let origin = [x, y];
        let r_m = self.detection_range;
        self.near_obstacles.clear();
        for (i, o) in self.obstacles.iter().enumerate() {
            let d = ((o.center[0] - x).powi(2) + (o.center[1] - y).powi(2)).sqrt();
            if d - o.radius < r_m {
                self.near_obstacles.push(i);
            }
        }
        let size = [self.config.world.width, self.config.world.height];
        let (s, c) = crate::math::sin_cos(psi);
        let mut shortest = f64::INFINITY;
        for (reading, rel) in self.beams.iter_mut().zip(&self.beam_directions) {
            let direction = [c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]];
            let mut t = ray_walls(origin, direction, size).min(r_m);
            for &i in &self.near_obstacles {
                let o = &self.obstacles[i];
                if let Some(hit) = ray_circle(origin, direction, o.center, o.radius) {
                    t = t.min(hit);
                }
            }
            *reading = t;
            shortest = shortest.min(t);
        }
        let (distance, bearing) = self.target_geometry();
        self.target_distance = distance;
        self.heading_error = bearing.abs();
        shortest
    }

    /// Distance and bearing (relative to the heading, in (−π, π]) to the current target.
    fn target_geometry(&self) -> (f64, f64) {
        let target = self.episode.targets[self.current_target];
        let (dx, dy) = (target[0] - self.state[0], target[1] - self.state[1]);
        (
            (dx * dx + dy * dy).sqrt(),
            wrap_angle(crate::math::atan2(dy, dx) - self.state[2]),
        )
    }

    fn observe(&self, observation: &mut [f32], done: bool) {
        let n = self.beams.len();
        let r_m = self.detection_range;
        for (o, &l) in observation[..n].iter_mut().zip(&self.beams) {
            *o = (l / r_m) as f32;
        }
        let w = &self.config.world;
        let (distance, bearing) = self.target_geometry();
        observation[n] = (distance / (w.width.powi(2) + w.height.powi(2)).sqrt()) as f32;
        observation[n + 1] = (wrap_angle(self.state[2]) / PI) as f32;
        observation[n + 2] = (bearing / PI) as f32;
        observation[n + 3] = if done { 1.0 } else { 0.0 };
    }
}

impl Env for AuvEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut ChaCha8Rng, observation: &mut [f32]) {
        let epoch = world::layout_epoch(
            self.config.difficulty,
            self.config.world.redraw_every,
            self.episodes_started,
        );
        if epoch != self.layout_epoch {
            self.advance_layout(epoch);
        }
        world::draw_episode(
            rng,
            &self.config.world,
            &self.obstacles,
            &self.free_space,
            self.config.l_safe,
            &mut self.episode,
        );
        self.episodes_started += 1;
        self.begin_episode(observation);
    }

    fn step(&mut self, action: &[f32], observation: &mut [f32]) -> Step {
        let mut command = [0.0; 2];
        super::clip_action(
            action,
            &self.spec.action_low,
            &self.spec.action_high,
            &mut command,
        );
        let dt = self.config.dt;
        let nu = Vector3::new(self.state[3], self.state[4], self.state[5]);
        let tau = self.controller.thrust(&self.vehicle, &nu, command, dt);
        self.vehicle
            .integrate(&mut self.state, &tau, dt, self.config.substeps);
        self.state[2] = wrap_angle(self.state[2]);
        self.steps += 1;

        let (distance_before, heading_before) = (self.target_distance, self.heading_error);
        let shortest_beam = self.sense();
        let reward = &self.config.reward;
        let progress = reward.progress_term(
            distance_before,
            self.target_distance,
            heading_before,
            self.heading_error,
        );
        let (mut collision, mut goal) = (0.0, 0.0);
        let mut target_reached = false;
        let mut outcome = Outcome::Running;
        // A collision ends the episode before a target within reach can pay.
        if shortest_beam < self.config.l_safe {
            collision = reward.collision_term(self.config.l_safe, shortest_beam);
            outcome = Outcome::Collision;
        } else if self.target_distance <= self.config.l_max {
            goal = reward.goal_term(self.config.l_max, self.target_distance);
            target_reached = true;
            if self.current_target + 1 == self.episode.targets.len() {
                outcome = Outcome::Goal;
            }
            self.current_target += 1;
        }
        let terminated = outcome != Outcome::Running;
        // Keyed on reaching, not on the payment: with `goal_reward` 0 a target still counts.
        if target_reached && self.current_target < self.episode.targets.len() {
            // The next target is now the one whose distance and heading error count.
            let (distance, bearing) = self.target_geometry();
            self.target_distance = distance;
            self.heading_error = bearing.abs();
        }
        let truncated = !terminated && self.steps >= self.config.max_episode_steps;
        if truncated {
            outcome = Outcome::Timeout;
        }
        let targets_reached = self.current_target as u32;
        if outcome == Outcome::Goal {
            // Observe relative to the last target, which the episode ended on.
            self.current_target -= 1;
        }
        self.observe(observation, terminated || truncated);
        let mut reward_terms = [0.0; MAX_REWARD_TERMS];
        reward_terms[..3].copy_from_slice(&[collision, goal, progress]);
        Step {
            reward: reward.total(collision, goal, progress),
            terminated,
            truncated,
            info: Info {
                outcome,
                reward_terms,
                position: [self.state[0], self.state[1]],
                targets_reached,
            },
        }
    }

    fn state(&self) -> &[f64] {
        &self.state
    }

    fn set_state(&mut self, state: &[f64], observation: &mut [f32]) -> Result<(), EnvError> {
        if state.len() != 3 && state.len() != 6 {
            return Err(EnvError::StateLength {
                expected: 6,
                got: state.len(),
                names: "x, y, theta[, u, v, r]".into(),
            });
        }
        if !state.iter().all(|v| v.is_finite()) {
            return Err(EnvError::InvalidState(
                "every state value must be finite".into(),
            ));
        }
        let w = &self.config.world;
        if !(0.0..=w.width).contains(&state[0]) || !(0.0..=w.height).contains(&state[1]) {
            return Err(EnvError::InvalidState(format!(
                "position ({}, {}) is outside the {}×{} m site",
                state[0], state[1], w.width, w.height
            )));
        }
        self.state = [state[0], state[1], wrap_angle(state[2]), 0.0, 0.0, 0.0];
        if state.len() == 6 {
            self.state[3..].copy_from_slice(&state[3..]);
        }
        self.sense();
        self.observe(observation, false);
        Ok(())
    }

    fn schedule_position(&self) -> u64 {
        self.episodes_started.saturating_sub(1)
    }

    fn set_schedule_position(&mut self, episode: u64) {
        self.episodes_started = episode;
    }

    fn snapshot(&self) -> serde_json::Value {
        serde_json::to_value(AuvSnapshot {
            layout_rng: self.layout_rng.clone(),
            layout_epoch: self.layout_epoch,
            episodes_started: self.episodes_started,
            obstacles: self.obstacles.clone(),
            episode: self.episode.clone(),
            current_target: self.current_target,
            state: self.state,
            controller_integral: self.controller.integral(),
            steps: self.steps,
            target_distance: self.target_distance,
            heading_error: self.heading_error,
            beams: self.beams.clone(),
        })
        .expect("snapshots serialise")
    }

    fn restore(&mut self, snapshot: &serde_json::Value) -> Result<(), EnvError> {
        let s: AuvSnapshot = serde_json::from_value(snapshot.clone())
            .map_err(|e| EnvError::Snapshot(e.to_string()))?;
        if s.beams.len() != self.beams.len() {
            return Err(EnvError::Snapshot(format!(
                "{} sonar beams, the env has {}",
                s.beams.len(),
                self.beams.len()
            )));
        }
        self.layout_rng = s.layout_rng;
        self.layout_epoch = s.layout_epoch;
        self.episodes_started = s.episodes_started;
        self.obstacles = s.obstacles;
        self.rebuild_free_space();
        self.episode = s.episode;
        self.current_target = s.current_target;
        self.state = s.state;
        self.controller.set_integral(s.controller_integral);
        self.steps = s.steps;
        self.target_distance = s.target_distance;
        self.heading_error = s.heading_error;
        self.beams = s.beams;
        Ok(())
    }
}

/// [`AuvEnv`]'s state for a checkpoint: what is not fixed by its config and layout seed
/// (the free-space grid is rebuilt from the obstacles).
#[derive(Serialize, Deserialize)]
struct AuvSnapshot {
    layout_rng: ChaCha8Rng,
    layout_epoch: u64,
    episodes_started: u64,
    obstacles: Vec<Obstacle>,
    episode: EpisodeLayout,
    current_target: usize,
    state: State,
    controller_integral: [f64; 3],
    steps: u32,
    target_distance: f64,
    heading_error: f64,
    beams: Vec<f64>,
}
