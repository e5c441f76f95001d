//! The site: walls, circular obstacles, where episodes start and where the targets are.
//!
//! The site is the rectangle [0, width] × [0, height]; its walls are obstacles. Obstacle
//! layouts are drawn from the env's *layout* stream on the difficulty schedule
//! ([`layout_epoch`]); start poses and targets are drawn from the *reset* stream at every
//! episode, in free space (clearance ≥ l_safe + margin from every obstacle and wall) and
//! reachable: start and targets lie in one connected component of the free-space grid
//! ([`FreeSpace`]), where a cell is free if its centre has clearance > l_safe.

use crate::config::{ConfigError, check_positive, check_range};
use crate::rng::ChaCha8Rng;
use rand::RngExt;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::f64::consts::PI;

/// How often the obstacle layout changes (the paper's three environments, §5.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Difficulty {
    /// One layout for the whole run.
    #[default]
    Easy,
    /// A new layout every `world.redraw_every.medium` episodes.
    Medium,
    /// A new layout every `world.redraw_every.hard` episodes (more often than medium).
    Hard,
}

impl Difficulty {
    /// Every difficulty, easiest first.
    pub const ALL: [Difficulty; 3] = [Difficulty::Easy, Difficulty::Medium, Difficulty::Hard];

    /// The lowercase name.
    pub fn as_str(self) -> &'static str {
        match self {
            Difficulty::Easy => "easy",
            Difficulty::Medium => "medium",
            Difficulty::Hard => "hard",
        }
    }
}

/// Episodes between layout re-draws for the medium and hard difficulties.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RedrawEvery {
    /// K: medium re-draws every K episodes (default 50, twenty layouts in 1000 episodes).
    pub medium: u32,
    /// K′ < K: hard re-draws every K′ episodes (default 10, a hundred layouts).
    pub hard: u32,
}

impl Default for RedrawEvery {
    fn default() -> Self {
        RedrawEvery {
            medium: 50,
            hard: 10,
        }
    }
}

/// Circular obstacles: how many and how large.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObstacleConfig {
    /// Number of obstacles per layout.
    pub count: u32,
    /// Smallest radius (m).
    pub radius_min: f64,
    /// Largest radius (m); radii are uniform in [radius_min, radius_max].
    pub radius_max: f64,
    /// Least free distance between two obstacle surfaces (m).
    pub gap: f64,
}

impl Default for ObstacleConfig {
    fn default() -> Self {
        ObstacleConfig {
            count: 8,
            radius_min: 1.0,
            radius_max: 2.5,
            gap: 1.0,
        }
    }
}

/// The site and what is placed in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Site width along x (m), Table 1: 40.
    pub width: f64,
    /// Site height along y (m), Table 1: 40.
    pub height: f64,
    /// Obstacles (of every layout, unless a difficulty has its own below).
    pub obstacles: ObstacleConfig,
    /// The obstacles of medium layouts, when the difficulty changes them and not only how
    /// often the layout is re-drawn (the paper's §5.2: "we changed the environmental
    /// parameters of obstacles"). `None`: `obstacles`. Left out of the stored config when
    /// unset, so the configs and job keys of runs without it stay what they were.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub medium_obstacles: Option<ObstacleConfig>,
    /// The obstacles of hard layouts, as `medium_obstacles`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hard_obstacles: Option<ObstacleConfig>,
    /// Number of targets visited in order per episode.
    pub targets: u32,
    /// Extra clearance beyond l_safe for the start and the targets (m).
    pub clearance_margin: f64,
    /// Least distance from the start to the first target and between consecutive
    /// targets (m): no episode is won in a couple of steps.
    pub min_target_distance: f64,
    /// Layout schedule for medium and hard.
    pub redraw_every: RedrawEvery,
    /// Cell size of the reachability grid (m).
    pub grid_resolution: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            width: 40.0,
            height: 40.0,
            obstacles: ObstacleConfig::default(),
            medium_obstacles: None,
            hard_obstacles: None,
            targets: 1,
            clearance_margin: 0.5,
            min_target_distance: 10.0,
            redraw_every: RedrawEvery::default(),
            grid_resolution: 0.25,
        }
    }
}

impl WorldConfig {
    /// The obstacles of `difficulty`'s layouts.
    pub fn obstacles_for(&self, difficulty: Difficulty) -> &ObstacleConfig {
        let own = match difficulty {
            Difficulty::Easy => None,
            Difficulty::Medium => self.medium_obstacles.as_ref(),
            Difficulty::Hard => self.hard_obstacles.as_ref(),
        };
        own.unwrap_or(&self.obstacles)
    }

    /// The most obstacles a layout of any difficulty has.
    pub fn max_obstacles(&self) -> usize {
        [
            Some(&self.obstacles),
            self.medium_obstacles.as_ref(),
            self.hard_obstacles.as_ref(),
        ]
        .into_iter()
        .flatten()
        .map(|o| o.count as usize)
        .max()
        .unwrap_or(0)
    }

    /// Rejects obstacles that cannot be placed, naming the field (`field` is its path).
    fn validate_obstacles(&self, field: &str, o: &ObstacleConfig) -> Result<(), ConfigError> {
        let name = |leaf: &str| format!("{field}.{leaf}");
        if o.count > 1000 {
            return Err(ConfigError::new(
                name("count"),
                format!("must be at most 1000, got {}", o.count),
            ));
        }
        check_positive(&name("radius_min"), o.radius_min)?;
        check_range(
            &name("radius_max"),
            o.radius_max,
            o.radius_min,
            self.width.min(self.height) / 4.0,
        )?;
        check_range(&name("gap"), o.gap, 0.0, self.width.min(self.height))?;
        // Rejection sampling of discs stalls well before the packing limit; keep the
        // discs with half their gap under 40 % of the site.
        let footprint = o.count as f64 * PI * (o.radius_max + o.gap / 2.0).powi(2);
        if footprint > 0.4 * self.width * self.height {
            return Err(ConfigError::new(
                field,
                format!(
                    "{} obstacles of radius up to {} m with gap {} m cover {:.0} m², more than 40 % of \
                     the {} m² site: use fewer or smaller obstacles",
                    o.count,
                    o.radius_max,
                    o.gap,
                    footprint,
                    self.width * self.height
                ),
            ));
        }
        Ok(())
    }

    /// Rejects impossible or out-of-range sites, naming the field.
    pub fn validate(&self, l_safe: f64) -> Result<(), ConfigError> {
        check_range("width", self.width, 5.0, 10_000.0)?;
        check_range("height", self.height, 5.0, 10_000.0)?;
        self.validate_obstacles("obstacles", &self.obstacles)?;
        if let Some(o) = &self.medium_obstacles {
            self.validate_obstacles("medium_obstacles", o)?;
        }
        if let Some(o) = &self.hard_obstacles {
            self.validate_obstacles("hard_obstacles", o)?;
        }
        if !(1..=100).contains(&self.targets) {
            return Err(ConfigError::new(
                "targets",
                format!("must be in [1, 100], got {}", self.targets),
            ));
        }
        check_range("clearance_margin", self.clearance_margin, 0.0, 10.0)?;
        let diagonal = (self.width.powi(2) + self.height.powi(2)).sqrt();
        let usable = diagonal - 2.0 * std::f64::consts::SQRT_2 * (l_safe + self.clearance_margin);
        check_range(
            "min_target_distance",
            self.min_target_distance,
            0.0,
            0.8 * usable,
        )?;
        if self.redraw_every.medium == 0 || self.redraw_every.hard == 0 {
            return Err(ConfigError::new(
                "redraw_every",
                "periods must be at least 1 episode",
            ));
        }
        if self.redraw_every.hard >= self.redraw_every.medium {
            return Err(ConfigError::new(
                "redraw_every.hard",
                format!(
                    "must be smaller than redraw_every.medium ({}), got {}",
                    self.redraw_every.medium, self.redraw_every.hard
                ),
            ));
        }
        check_range("grid_resolution", self.grid_resolution, 0.01, 5.0)?;
        if (self.width / self.grid_resolution) * (self.height / self.grid_resolution) > 4.0e6 {
            return Err(ConfigError::new(
                "grid_resolution",
                "gives more than 4 million cells: make it coarser",
            ));
        }
        Ok(())
    }
}

/// Which layout is in force in `episode` (0-based): layouts change exactly when this does.
pub fn layout_epoch(difficulty: Difficulty, redraw: RedrawEvery, episode: u64) -> u64 {
    match difficulty {
        Difficulty::Easy => 0,
        Difficulty::Medium => episode / redraw.medium as u64,
        Difficulty::Hard => episode / redraw.hard as u64,
    }
}

/// A circular obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    /// Centre (m).
    pub center: [f64; 2],
    /// Radius (m).
    pub radius: f64,
}

/// Distance from `point` to the nearest obstacle surface or wall (negative inside one).
pub fn clearance(point: [f64; 2], obstacles: &[Obstacle], size: [f64; 2]) -> f64 {
    let walls = point[0]
        .min(size[0] - point[0])
        .min(point[1])
        .min(size[1] - point[1]);
    obstacles.iter().fold(walls, |nearest, o| {
        let d = ((point[0] - o.center[0]).powi(2) + (point[1] - o.center[1]).powi(2)).sqrt();
        nearest.min(d - o.radius)
    })
}

/// Draws a fresh obstacle layout into `out` by rejection sampling.
///
/// Panics with advice if the config is too dense to place (validation keeps the footprint
/// under 40 %, where this does not happen in practice).
pub fn draw_obstacles(
    rng: &mut ChaCha8Rng,
    config: &WorldConfig,
    difficulty: Difficulty,
    out: &mut Vec<Obstacle>,
) {
    let o = config.obstacles_for(difficulty);
    const RESTARTS: usize = 100;
    for _ in 0..RESTARTS {
        out.clear();
        let mut attempts = 0;
        while out.len() < o.count as usize && attempts < 1000 * (o.count as usize).max(1) {
            attempts += 1;
            let radius = if o.radius_max > o.radius_min {
                rng.random_range(o.radius_min..=o.radius_max)
            } else {
                o.radius_min
            };
            let margin = radius + o.gap;
            if 2.0 * margin >= config.width || 2.0 * margin >= config.height {
                continue;
            }
            let center = [
                rng.random_range(margin..config.width - margin),
                rng.random_range(margin..config.height - margin),
            ];
            let fits = out.iter().all(|other| {
                let d = ((center[0] - other.center[0]).powi(2)
                    + (center[1] - other.center[1]).powi(2))
                .sqrt();
                d >= radius + other.radius + o.gap
            });
            if fits {
                out.push(Obstacle { center, radius });
            }
        }
        if out.len() == o.count as usize {
            return;
        }
    }
    panic!(
        "could not place {} obstacles in a {}×{} m site: lower the obstacles' count, radius_max or gap",
        o.count, config.width, config.height
    );
}

/// The free-space grid and its connected components, rebuilt when the layout changes.
#[derive(Debug, Clone, Default)]
pub struct FreeSpace {
    resolution: f64,
    columns: usize,
    rows: usize,
    /// Component id per cell, row-major; 0 marks a blocked cell.
    component: Vec<u32>,
    queue: VecDeque<usize>,
}

impl FreeSpace {
    /// Labels the 4-connected components of cells whose centre has clearance > `l_safe`.
    pub fn rebuild(
        &mut self,
        obstacles: &[Obstacle],
        size: [f64; 2],
        l_safe: f64,
        resolution: f64,
    ) {
        self.resolution = resolution;
        self.columns = (size[0] / resolution).ceil() as usize;
        self.rows = (size[1] / resolution).ceil() as usize;
        self.component.clear();
        self.component.resize(self.columns * self.rows, u32::MAX);
        for row in 0..self.rows {
            for col in 0..self.columns {
                let center = [
                    (col as f64 + 0.5) * resolution,
                    (row as f64 + 0.5) * resolution,
                ];
                if clearance(center, obstacles, size) <= l_safe {
                    self.component[row * self.columns + col] = 0;
                }
            }
        }
        let mut next_label = 1;
        for seed in 0..self.component.len() {
            if self.component[seed] != u32::MAX {
                continue;
            }
            self.component[seed] = next_label;
            self.queue.push_back(seed);
            while let Some(cell) = self.queue.pop_front() {
                let (row, col) = (cell / self.columns, cell % self.columns);
                let neighbours = [
                    (row > 0).then(|| cell - self.columns),
                    (row + 1 < self.rows).then(|| cell + self.columns),
                    (col > 0).then(|| cell - 1),
                    (col + 1 < self.columns).then(|| cell + 1),
                ];
                for next in neighbours.into_iter().flatten() {
                    if self.component[next] == u32::MAX {
                        self.component[next] = next_label;
                        self.queue.push_back(next);
                    }
                }
            }
            next_label += 1;
        }
    }

    /// The component of the cell holding `point`, or 0 if it is blocked or off the grid.
    pub fn component_at(&self, point: [f64; 2]) -> u32 {
        let col = (point[0] / self.resolution).floor();
        let row = (point[1] / self.resolution).floor();
        if col < 0.0 || row < 0.0 || col as usize >= self.columns || row as usize >= self.rows {
            return 0;
        }
        self.component[row as usize * self.columns + col as usize]
    }
}

/// Where an episode starts and the targets it must visit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeLayout {
    /// Start pose [x, y, ψ].
    pub start: [f64; 3],
    /// Targets in visiting order.
    pub targets: Vec<[f64; 2]>,
}

/// Draws a start pose and targets, reachable from each other, into `out`.
pub fn draw_episode(
    rng: &mut ChaCha8Rng,
    config: &WorldConfig,
    obstacles: &[Obstacle],
    free_space: &FreeSpace,
    l_safe: f64,
    out: &mut EpisodeLayout,
) {
    let size = [config.width, config.height];
    let min_clearance = l_safe + config.clearance_margin;
    let placeable = |rng: &mut ChaCha8Rng| -> ([f64; 2], u32) {
        for _ in 0..100_000 {
            let p = [
                rng.random_range(0.0..config.width),
                rng.random_range(0.0..config.height),
            ];
            let component = free_space.component_at(p);
            if component != 0 && clearance(p, obstacles, size) >= min_clearance {
                return (p, component);
            }
        }
        panic!(
            "no free space with clearance {min_clearance} m: lower world.obstacles.count or l_safe"
        );
    };
    'restart: for _ in 0..1000 {
        let (start, component) = placeable(rng);
        let heading = rng.random_range(-PI..PI);
        out.start = [start[0], start[1], heading];
        out.targets.clear();
        let mut previous = start;
        while out.targets.len() < config.targets as usize {
            let found = (0..10_000).map(|_| placeable(rng)).find(|&(p, c)| {
                c == component
                    && ((p[0] - previous[0]).powi(2) + (p[1] - previous[1]).powi(2)).sqrt()
                        >= config.min_target_distance
            });
            match found {
                Some((p, _)) => {
                    out.targets.push(p);
                    previous = p;
                }
                None => continue 'restart,
            }
        }
        return;
    }
    panic!(
        "could not place {} reachable targets at least {} m apart: lower world.min_target_distance",
        config.targets, config.min_target_distance
    );
}
