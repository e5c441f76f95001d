//! A picture of the AUV site: walls, obstacles with their safety halos, the targets with
//! their l_max circles, the sonar fan and, optionally, a path.
//!
//! The SVG is written by hand (it is a few dozen elements) so that it needs no fonts or
//! libraries to produce, and opens in any browser.

use super::marks::{self, Anchor, Frame, Mark, Paint, Style, solid};
use crate::env::Env;
use crate::env::auv::AuvEnv;
use crate::env::auv::world::Obstacle;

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
    marks::to_svg(&scene_marks(scene))
}

/// `scene` as an RGB frame of the site and its walls (the title, grid labels and legend
/// are text and stay in the SVG), at `scale` pixels per drawing pixel: Gymnasium's
/// `rgb_array` frames.
pub fn render_frame(scene: &Scene, scale: f32) -> Result<Frame, String> {
    let [w, h] = scene.size;
    // The walls are drawn 4 px wide on the site's edge: keep their outer half.
    let wall = 2.0;
    let region = [
        MARGIN - wall,
        header(scene) + MARGIN - wall,
        w * SCALE + 2.0 * wall,
        h * SCALE + 2.0 * wall,
    ];
    marks::paint(&scene_marks(scene), region, scale)
}

const INK: Paint = solid("#1d3557");
const TEAL: Paint = solid("#2a9d8f");

/// The marks of `scene`'s picture, from (0, 0) to [`scene_size`].
pub fn scene_marks(scene: &Scene) -> Vec<Mark> {
    let [w, h] = scene.size;
    let (width, height) = scene_size(scene);
    let px = |x: f64| MARGIN + x * SCALE;
    let header = header(scene);
    let py = |y: f64| header + MARGIN + (h - y) * SCALE;
    let at = |x: f64, y: f64| [px(x), py(y)];
    let mut marks = vec![Mark::Rect {
        rect: [0.0, 0.0, width, height],
        style: Style::filled(solid("white")),
    }];
    for (i, line) in scene.title.lines().enumerate() {
        marks.push(Mark::Text {
            at: [MARGIN, 24.0 + TITLE_LINE * i as f64],
            size: 16.0,
            anchor: Anchor::Start,
            fill: "#1d3557",
            text: line.to_string(),
        });
    }

    let site = [px(0.0), py(h), w * SCALE, h * SCALE];
    marks.push(Mark::Rect {
        rect: site,
        style: Style::filled(solid("#eaf4fa")),
    });
    // Grid lines every 5 m, labelled every 10 m, first along x then along y.
    for (extent, vertical) in [(w, true), (h, false)] {
        let mut along = 0.0;
        while along <= extent + 1e-9 {
            let (from, to) = if vertical {
                (at(along, 0.0), at(along, h))
            } else {
                (at(0.0, along), at(w, along))
            };
            marks.push(Mark::Line {
                from,
                to,
                style: Style::stroked(solid("#c9dde8"), 0.5),
            });
            if (along / 10.0).fract().abs() < 1e-9 {
                let (label_at, anchor) = if vertical {
                    ([px(along), py(0.0) + 16.0], Anchor::Middle)
                } else {
                    ([px(0.0) - 6.0, py(along) + 4.0], Anchor::End)
                };
                marks.push(Mark::Text {
                    at: label_at,
                    size: 11.0,
                    anchor,
                    fill: "#555",
                    text: format!("{along:.0}"),
                });
            }
            along += 5.0;
        }
    }
    marks.push(Mark::Rect {
        rect: site,
        style: Style::stroked(INK, 4.0),
    });

    // Sonar fan under everything else, clipped to the site like the sound it stands for.
    let [vx, vy, psi] = scene.pose;
    if !scene.beams.is_empty() {
        let blue = solid("#457b9d");
        marks.push(Mark::Circle {
            centre: at(vx, vy),
            radius: scene.detection_range * SCALE,
            style: Style {
                clip: Some(site),
                ..Style::filled(Paint {
                    opacity: 0.06,
                    ..blue
                })
                .with_stroke(blue, 1.0)
                .dashed(2.0, 4.0)
            },
        });
        for &(angle, reading) in &scene.beams {
            let a = psi + angle;
            let end = at(
                vx + reading * crate::math::cos(a),
                vy + reading * crate::math::sin(a),
            );
            let hit = reading < scene.detection_range - 1e-9;
            let colour = solid(if hit { "#e76f51" } else { "#8ecae6" });
            marks.push(Mark::Line {
                from: at(vx, vy),
                to: end,
                style: Style::stroked(colour, 1.0),
            });
            if hit {
                marks.push(Mark::Circle {
                    centre: end,
                    radius: 2.0,
                    style: Style::filled(colour),
                });
            }
        }
    }

    for o in &scene.obstacles {
        let centre = at(o.center[0], o.center[1]);
        marks.push(Mark::Circle {
            centre,
            radius: (o.radius + scene.l_safe) * SCALE,
            style: Style::stroked(
                Paint {
                    colour: "#e63946",
                    opacity: 0.5,
                },
                1.0,
            )
            .dashed(4.0, 3.0),
        });
        marks.push(Mark::Circle {
            centre,
            radius: o.radius * SCALE,
            style: Style::filled(solid("#6c757d")).with_stroke(solid("#343a40"), 1.0),
        });
    }

    for (i, t) in scene.targets.iter().enumerate() {
        let centre = at(t[0], t[1]);
        marks.push(Mark::Circle {
            centre,
            radius: scene.l_max * SCALE,
            style: Style::filled(Paint {
                opacity: 0.12,
                ..TEAL
            })
            .with_stroke(TEAL, 2.0)
            .dashed(6.0, 3.0),
        });
        marks.push(Mark::Circle {
            centre,
            radius: 4.0,
            style: Style::filled(TEAL),
        });
        marks.push(Mark::Text {
            at: [centre[0] + 7.0, centre[1] - 7.0],
            size: 13.0,
            anchor: Anchor::Start,
            fill: "#1b6f65",
            text: scene
                .target_labels
                .get(i)
                .cloned()
                .unwrap_or_else(|| format!("T{}", i + 1)),
        });
    }

    for path in &scene.paths {
        let colour = solid(path.colour);
        if path.points.len() > 1 {
            marks.push(Mark::Polyline {
                points: path.points.iter().map(|p| at(p[0], p[1])).collect(),
                style: Style {
                    round_join: true,
                    ..Style::stroked(colour, 2.5)
                },
            });
        }
        if let (true, Some(start)) = (path.start_mark, path.points.first()) {
            marks.push(Mark::Circle {
                centre: at(start[0], start[1]),
                radius: 5.0,
                style: Style::filled(solid("white")).with_stroke(colour, 2.5),
            });
        }
    }

    // The vehicle: a triangle along its heading, 1.2 m long.
    let corner = |length: f64, angle: f64| {
        at(
            vx + length * crate::math::cos(angle),
            vy + length * crate::math::sin(angle),
        )
    };
    marks.push(Mark::Polygon {
        points: vec![
            corner(0.8, psi),
            corner(0.5, psi + 2.5),
            corner(0.5, psi - 2.5),
        ],
        style: Style::filled(INK).with_stroke(solid("white"), 1.0),
    });

    // Legend.
    let ly = header + 2.0 * MARGIN + h * SCALE + 10.0;
    let items = legend_items(scene);
    for (i, (colour, label)) in items.into_iter().enumerate() {
        let (lx, row) = (MARGIN + (i % 3) as f64 * 270.0, ly + (i / 3) as f64 * 22.0);
        marks.push(Mark::Rect {
            rect: [lx, row, 14.0, 14.0],
            style: Style::filled(solid(colour)),
        });
        marks.push(Mark::Text {
            at: [lx + 20.0, row + 12.0],
            size: 12.0,
            anchor: Anchor::Start,
            fill: "#333",
            text: label,
        });
    }
    marks
}
