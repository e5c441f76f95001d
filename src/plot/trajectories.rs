//! Fig. 4: the final policy's path on an evaluation layout, one panel per group, drawn on
//! the site it was driven on (obstacles with their l_safe halos, targets with l_max).

use super::svg::{Canvas, FONT_FAMILY};
use super::world::{Scene, scene_elements, scene_size};
use crate::algo::trajectory::TrajectoryRecord;

/// One panel: a group's path.
#[derive(Debug, Clone)]
pub struct TrajectoryPanel {
    /// The group (legend name), shown above the panel.
    pub group: String,
    /// Which run it is.
    pub seed: i64,
    /// The recorded episode.
    pub trajectory: TrajectoryRecord,
}

/// Panels per row, and the size they are drawn at relative to a single-site picture.
const COLUMNS: usize = 3;
const PANEL_SCALE: f64 = 0.55;

/// A path shorter than this (m) is a policy that did not move.
const STILL_METRES: f64 = 0.5;

/// The length of a path of points (m).
pub fn path_length(path: &[[f64; 2]]) -> f64 {
    path.windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .sum()
}

/// The figure as SVG.
pub fn render(title: &str, panels: &[TrajectoryPanel]) -> String {
    let scenes: Vec<Scene> = panels
        .iter()
        .map(|p| {
            let t = &p.trajectory;
            let length = path_length(&t.path);
            // A policy that stands still draws no path at all: say so, or the panel
            // reads as a missing line.
            let moved = if length < STILL_METRES {
                format!(
                    ", never moved ({length:.1} m in {} steps)",
                    t.path.len().saturating_sub(1)
                )
            } else {
                format!(", path {length:.1} m")
            };
            Scene {
                title: format!(
                    "{} · seed {} · layout {}: {}, return {:.1}{moved}",
                    p.group, p.seed, t.layout, t.outcome, t.episode_return
                ),
                size: t.site.size,
                obstacles: t.site.obstacles.clone(),
                l_safe: t.site.l_safe,
                l_max: t.site.l_max,
                targets: t.site.targets.clone(),
                pose: t.site.start,
                detection_range: 0.0,
                beams: Vec::new(),
                path: t.path.clone(),
            }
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
