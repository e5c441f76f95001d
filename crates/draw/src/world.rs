//! A picture of the AUV site: walls, obstacles with their safety halos, the targets with
//! their l_max circles, the sonar fan and, optionally, a path.
//!
//! The SVG is written by hand (it is a few dozen elements) so that it needs no fonts or
//! libraries to produce, and opens in any browser.

use super::svg::escape;
use crate::env::Env;
use crate::env::auv::AuvEnv;
use crate::env::auv::world::Obstacle;
use std::fmt::Write;

/// Everything drawn in one picture of the site, in world coordinates (m, y up).
#[derive(Debug, Clone)]
pub struct Scene {
    /// Title line above the site.
    pub title: String,
    /// Site width and height.
    pub size: [f64; 2],
    /// Obstacles.
    pub obstacles: Vec<Obstacle>,
    /// Safe distance drawn around each obstacle.
    pub l_safe: f64,
    /// Target radius drawn around each target.
    pub l_max: f64,
    /// Targets in visiting order.
    pub targets: Vec<[f64; 2]>,
    /// Vehicle pose [x, y, ψ] at which the sonar fan is drawn.
    pub pose: [f64; 3],
    /// Sonar detection radius r_m.
    pub detection_range: f64,
    /// Each beam as (angle relative to the heading, reading).
    pub beams: Vec<(f64, f64)>,
    /// Paths to draw, in order (none for a bare site).
    pub paths: Vec<ScenePath>,
    /// Labels of the targets, in order (`T1`, `T2`, … where empty or short).
    pub target_labels: Vec<String>,
}

/// A path through a scene: its points from the start, its colour and what the legend
/// calls it (paths sharing a colour and label share an entry).
#[derive(Debug, Clone, PartialEq)]
pub struct ScenePath {
    /// Positions (x, y), the start first.
    pub points: Vec<[f64; 2]>,
    /// Stroke colour.
    pub colour: &'static str,
    /// Legend label.
    pub label: String,
    /// A mark at the path's start (Fig. 4's several starts; the vehicle marks one).
    pub start_mark: bool,
}

/// The colour of a single path (`farm env render`).
pub const PATH_COLOUR: &str = "#f4a261";

impl Scene {
    /// The scene of `env` as it stands (call after a reset).
    pub fn from_env(env: &AuvEnv, title: String) -> Scene {
        let config = env.config();
        let state = env.state();
        Scene {
            title,
            size: [config.world.width, config.world.height],
            obstacles: env.obstacles().to_vec(),
            l_safe: config.l_safe,
            l_max: config.l_max,
            targets: env.episode_layout().targets.clone(),
            pose: [state[0], state[1], state[2]],
            detection_range: env.detection_range(),
            beams: env
                .beam_directions()
                .iter()
                .zip(env.beam_readings())
                .map(|(d, &reading)| (crate::math::atan2(d[1], d[0]), reading))
                .collect(),
            paths: Vec::new(),
            target_labels: Vec::new(),
        }
    }
}

const SCALE: f64 = 20.0;
const MARGIN: f64 = 40.0;
const HEADER: f64 = 36.0;
const TITLE_LINE: f64 = 20.0;
const LEGEND: f64 = 64.0;

/// The height above the site: one line per line of the title.
fn header(scene: &Scene) -> f64 {
    HEADER + TITLE_LINE * (scene.title.lines().count().max(1) - 1) as f64
}

/// The pixel size of `scene`'s picture.
pub fn scene_size(scene: &Scene) -> (f64, f64) {
    let [w, h] = scene.size;
    let legend_rows = legend_items(scene).len().div_ceil(3).max(2);
    (
        2.0 * MARGIN + w * SCALE,
        header(scene) + 2.0 * MARGIN + h * SCALE + LEGEND + 22.0 * (legend_rows - 2) as f64,
    )
}

/// The legend under a scene: what every mark means, a path kind once.
fn legend_items(scene: &Scene) -> Vec<(&'static str, String)> {
    let mut items: Vec<(&'static str, String)> = vec![
        ("#1d3557", "vehicle (start pose)".into()),
        (
            "#6c757d",
            format!("obstacle, dashed: + l_safe {} m", scene.l_safe),
        ),
        (
            "#2a9d8f",
            format!("target, dashed: l_max {} m", scene.l_max),
        ),
    ];
    if !scene.beams.is_empty() {
        items.push((
            "#e76f51",
            format!("sonar beam hit (r_m {:.2} m)", scene.detection_range),
        ));
    }
    for path in &scene.paths {
        if !items
            .iter()
            .any(|(c, l)| *c == path.colour && *l == path.label)
        {
            items.push((path.colour, path.label.clone()));
        }
    }
    items
}

/// Renders `scene` as a standalone SVG document.
pub fn render_svg(scene: &Scene) -> String {
    let (width, height) = scene_size(scene);
    format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="{}, sans-serif">
{}</svg>
"#,
        super::svg::FONT_FAMILY,
        scene_elements(scene)
    )
}

/// The elements of `scene`'s picture, from (0, 0) to [`scene_size`], for a document of
/// its own or a panel of a larger one.
pub fn scene_elements(scene: &Scene) -> String {
    let [w, h] = scene.size;
    let (width, height) = scene_size(scene);
    let px = |x: f64| MARGIN + x * SCALE;
    let header = header(scene);
    let py = |y: f64| header + MARGIN + (h - y) * SCALE;
    let mut svg = String::new();
    let out = &mut svg;
    let _ = writeln!(
        out,
        r#"<rect width="{width:.0}" height="{height:.0}" fill="white"/>"#
    );
    for (i, line) in scene.title.lines().enumerate() {
        let _ = writeln!(
            out,
            r##"<text x="{MARGIN}" y="{:.0}" font-size="16" fill="#1d3557">{}</text>"##,
            24.0 + TITLE_LINE * i as f64,
            escape(line)
        );
    }

    // Water and grid, 5 m apart, labelled every 10 m.
    let _ = writeln!(
        out,
        r##"<rect x="{}" y="{}" width="{}" height="{}" fill="#eaf4fa"/>"##,
        px(0.0),
        py(h),
        w * SCALE,
        h * SCALE
    );
    // Grid lines every 5 m, labelled every 10 m, first along x then along y.
    for (extent, vertical) in [(w, true), (h, false)] {
        let mut at = 0.0;
        while at <= extent + 1e-9 {
            let ((x1, y1), (x2, y2)) = if vertical {
                ((px(at), py(0.0)), (px(at), py(h)))
            } else {
                ((px(0.0), py(at)), (px(w), py(at)))
            };
            let _ = writeln!(
                out,
                r##"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="#c9dde8" stroke-width="0.5"/>"##
            );
            if (at / 10.0).fract().abs() < 1e-9 {
                let (tx, ty, anchor) = if vertical {
                    (px(at), py(0.0) + 16.0, "middle")
                } else {
                    (px(0.0) - 6.0, py(at) + 4.0, "end")
                };
                let _ = writeln!(
                    out,
                    r##"<text x="{tx:.1}" y="{ty:.1}" font-size="11" text-anchor="{anchor}" fill="#555">{at:.0}</text>"##
                );
            }
            at += 5.0;
        }
    }
    let _ = writeln!(
        out,
        r##"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#1d3557" stroke-width="4"/>"##,
        px(0.0),
        py(h),
        w * SCALE,
        h * SCALE
    );

    // Sonar fan under everything else, clipped to the site like the sound it stands for.
    let [vx, vy, psi] = scene.pose;
    if !scene.beams.is_empty() {
        let _ = writeln!(
            out,
            r#"<clipPath id="site"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath>"#,
            px(0.0),
            py(h),
            w * SCALE,
            h * SCALE
        );
        let _ = writeln!(
            out,
            r##"<circle cx="{:.1}" cy="{:.1}" r="{:.1}" fill="#457b9d" fill-opacity="0.06" stroke="#457b9d" stroke-dasharray="2 4" clip-path="url(#site)"/>"##,
            px(vx),
            py(vy),
            scene.detection_range * SCALE
        );
        for &(angle, reading) in &scene.beams {
            let a = psi + angle;
            let (ex, ey) = (
                vx + reading * crate::math::cos(a),
                vy + reading * crate::math::sin(a),
            );
            let hit = reading < scene.detection_range - 1e-9;
            let colour = if hit { "#e76f51" } else { "#8ecae6" };
            let _ = writeln!(
                out,
                r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{colour}" stroke-width="1"/>"#,
                px(vx),
                py(vy),
                px(ex),
                py(ey)
            );
            if hit {
                let _ = writeln!(
                    out,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="2" fill="{colour}"/>"#,
                    px(ex),
                    py(ey)
                );
            }
        }
    }

    for o in &scene.obstacles {
        let (cx, cy) = (px(o.center[0]), py(o.center[1]));
        let _ = writeln!(
            out,
            r##"<circle cx="{cx:.1}" cy="{cy:.1}" r="{:.1}" fill="none" stroke="#e63946" stroke-opacity="0.5" stroke-dasharray="4 3"/>"##,
            (o.radius + scene.l_safe) * SCALE
        );
        let _ = writeln!(
            out,
            r##"<circle cx="{cx:.1}" cy="{cy:.1}" r="{:.1}" fill="#6c757d" stroke="#343a40"/>"##,
            o.radius * SCALE
        );
    }

    for (i, t) in scene.targets.iter().enumerate() {
        let (cx, cy) = (px(t[0]), py(t[1]));
        let _ = writeln!(
            out,
            r##"<circle cx="{cx:.1}" cy="{cy:.1}" r="{:.1}" fill="#2a9d8f" fill-opacity="0.12" stroke="#2a9d8f" stroke-width="2" stroke-dasharray="6 3"/>"##,
            scene.l_max * SCALE
        );
        let _ = writeln!(
            out,
            r##"<circle cx="{cx:.1}" cy="{cy:.1}" r="4" fill="#2a9d8f"/>"##
        );
        let _ = writeln!(
            out,
            r##"<text x="{:.1}" y="{:.1}" font-size="13" fill="#1b6f65">{}</text>"##,
            cx + 7.0,
            cy - 7.0,
            escape(
                &scene
                    .target_labels
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| format!("T{}", i + 1))
            )
        );
    }

    for path in &scene.paths {
        if path.points.len() > 1 {
            let points: Vec<String> = path
                .points
                .iter()
                .map(|p| format!("{:.1},{:.1}", px(p[0]), py(p[1])))
                .collect();
            let _ = writeln!(
                out,
                r##"<polyline points="{}" fill="none" stroke="{}" stroke-width="2.5" stroke-linejoin="round"/>"##,
                points.join(" "),
                path.colour
            );
        }
        if let (true, Some(start)) = (path.start_mark, path.points.first()) {
            let _ = writeln!(
                out,
                r##"<circle cx="{:.1}" cy="{:.1}" r="5" fill="white" stroke="{}" stroke-width="2.5"/>"##,
                px(start[0]),
                py(start[1]),
                path.colour
            );
        }
    }

    // The vehicle: a triangle along its heading, 1.2 m long.
    let nose = (
        vx + 0.8 * crate::math::cos(psi),
        vy + 0.8 * crate::math::sin(psi),
    );
    let left = (
        vx + 0.5 * crate::math::cos(psi + 2.5),
        vy + 0.5 * crate::math::sin(psi + 2.5),
    );
    let right = (
        vx + 0.5 * crate::math::cos(psi - 2.5),
        vy + 0.5 * crate::math::sin(psi - 2.5),
    );
    let _ = writeln!(
        out,
        r##"<polygon points="{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}" fill="#1d3557" stroke="white" stroke-width="1"/>"##,
        px(nose.0),
        py(nose.1),
        px(left.0),
        py(left.1),
        px(right.0),
        py(right.1)
    );

    // Legend.
    let ly = header + 2.0 * MARGIN + h * SCALE + 10.0;
    let items = legend_items(scene);
    for (i, (colour, label)) in items.iter().enumerate() {
        let (lx, row) = (MARGIN + (i % 3) as f64 * 270.0, ly + (i / 3) as f64 * 22.0);
        let _ = writeln!(
            out,
            r#"<rect x="{lx:.1}" y="{row:.1}" width="14" height="14" fill="{colour}"/>"#
        );
        let _ = writeln!(
            out,
            r##"<text x="{:.1}" y="{:.1}" font-size="12" fill="#333">{}</text>"##,
            lx + 20.0,
            row + 12.0,
            escape(label)
        );
    }
    svg
}
