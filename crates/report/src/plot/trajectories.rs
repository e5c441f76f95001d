//! Fig. 4: final policies driven on their difficulty's own layouts. Per group, a panel
//! for the last layout its run trained on and one for a layout it never saw, each with
//! several starts; every path is coloured by how it ended and captioned with its return
//! and length (a policy that stands still says so).

use super::svg::{Canvas, FONT_FAMILY};
use super::world::{Scene, ScenePath, scene_elements, scene_size};
use crate::algo::trajectory::TrajectoryRecord;
use crate::env::Outcome;

/// One panel: one group's episodes on one obstacle layout.
#[derive(Debug, Clone)]
pub struct TrajectoryPanel {
    /// The group (legend name), shown above the panel.
    pub group: String,
    /// Which run it is.
    pub seed: i64,
    /// Which layout, in words ("last layout trained on (episode 999)").
    pub layout: String,
    /// The episodes, all on the same obstacles.
    pub trajectories: Vec<TrajectoryRecord>,
}

/// A path's colour by outcome (Tableau: green, red, grey).
pub fn outcome_colour(outcome: Outcome) -> &'static str {
    match outcome {
        Outcome::Goal => "#2ca02c",
        Outcome::Collision => "#d62728",
        Outcome::Timeout | Outcome::Running => "#7f7f7f",
    }
}

/// Panels per row, and the size they are drawn at relative to a single-site picture.
const COLUMNS: usize = 2;
const PANEL_SCALE: f64 = 0.55;

/// A path shorter than this (m) is a policy that did not move.
const STILL_METRES: f64 = 0.5;

/// The length of a path of points (m).
pub fn path_length(path: &[[f64; 2]]) -> f64 {
    path.windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .sum()
}

/// Each episode's letter: a, b, c, … (its start mark and its targets a1, a2, …).
fn letter(i: usize) -> char {
    (b'a' + (i % 26) as u8) as char
}

/// What a path did, for the caption: outcome, return, and length or "never moved".
fn path_caption(t: &TrajectoryRecord) -> String {
    let length = path_length(&t.path);
    if length < STILL_METRES {
        format!(
            "{} {:.0}, never moved ({length:.1} m in {} steps)",
            t.outcome,
            t.episode_return,
            t.path.len().saturating_sub(1)
        )
    } else {
        format!("{} {:.0}, path {length:.1} m", t.outcome, t.episode_return)
    }
}

/// The figure as SVG.
pub fn render(title: &str, panels: &[TrajectoryPanel]) -> String {
    let scenes: Vec<Scene> = panels
        .iter()
        .filter_map(|p| {
            let first = p.trajectories.first()?;
            let several = p.trajectories.len() > 1;
            let captions: Vec<String> = p
                .trajectories
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    if several {
                        format!("{}: {}", letter(i), path_caption(t))
                    } else {
                        path_caption(t)
                    }
                })
                .collect();
            let (mut targets, mut target_labels) = (Vec::new(), Vec::new());
            for (i, t) in p.trajectories.iter().enumerate() {
                for (k, &target) in t.site.targets.iter().enumerate() {
                    targets.push(target);
                    target_labels.push(match (several, t.site.targets.len()) {
                        (true, 1) => letter(i).to_string(),
                        (true, _) => format!("{}{}", letter(i), k + 1),
                        (false, _) => format!("T{}", k + 1),
                    });
                }
            }
            Some(Scene {
                title: format!(
                    "{} · seed {} · {}\n{}",
                    p.group,
                    p.seed,
                    p.layout,
                    captions.join("\n")
                ),
                size: first.site.size,
                obstacles: first.site.obstacles.clone(),
                l_safe: first.site.l_safe,
                l_max: first.site.l_max,
                targets,
                target_labels,
                pose: first.site.start,
                detection_range: 0.0,
                beams: Vec::new(),
                paths: p
                    .trajectories
                    .iter()
                    .map(|t| ScenePath {
                        points: t.path.clone(),
                        colour: outcome_colour(t.outcome),
                        label: format!("path: {}", t.outcome),
                        start_mark: several,
                    })
                    .collect(),
            })
        })
        .collect();
    let (panel_w, panel_h) = scenes
        .iter()
        .map(scene_size)
        .fold((0.0f64, 0.0f64), |(w, h), (sw, sh)| (w.max(sw), h.max(sh)));
    let (panel_w, panel_h) = (panel_w * PANEL_SCALE, panel_h * PANEL_SCALE);
    let columns = scenes.len().clamp(1, COLUMNS);
    let rows = scenes.len().div_ceil(COLUMNS).max(1);
    let mut canvas = Canvas::new(
        columns as f64 * panel_w + 20.0,
        50.0 + rows as f64 * panel_h,
    );
    canvas.text(20.0, 30.0, 17.0, "start", "#111", title);
    for (i, scene) in scenes.iter().enumerate() {
        let (x, y) = (
            10.0 + (i % COLUMNS) as f64 * panel_w,
            50.0 + (i / COLUMNS) as f64 * panel_h,
        );
        canvas.raw(&format!(
            "<g transform=\"translate({x:.1} {y:.1}) scale({PANEL_SCALE})\" font-family=\"{FONT_FAMILY}, sans-serif\">\n{}</g>\n",
            scene_elements(scene)
        ));
    }
    canvas.finish()
}
