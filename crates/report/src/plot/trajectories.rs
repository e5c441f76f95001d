//! Fig. 4: final policies driven on their difficulty's own layouts. Per group, a panel
//! for the last layout its run trained on and one for a layout it never saw, each with
//! several starts; every path is coloured by how it ended and captioned with its return
//! and length (a policy that stands still says so).

use super::svg::{self, Axes, Canvas, LegendItem};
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

/// How a path that ended in `outcome` is drawn: colour (Okabe–Ito, none of them the
/// obstacles' grey or the targets' colour), dash and the name of its end mark — so the
/// outcome reads without colour too.
pub fn outcome_style(outcome: Outcome) -> (&'static str, &'static str, &'static str) {
    match outcome {
        Outcome::Goal => ("#009E73", "", "dot"),
        Outcome::Collision => ("#D55E00", "6 3", "cross"),
        Outcome::Timeout | Outcome::Running => ("#0072B2", "2 3", "square"),
    }
}

/// Panels per row of [`render`].
const COLUMNS: usize = 2;

const OBSTACLE: &str = "#6c757d";
const TARGET: &str = "#332288";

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
            "{}, return {:.0}, never moved ({} steps)",
            t.outcome,
            t.episode_return,
            t.path.len().saturating_sub(1)
        )
    } else {
        format!(
            "{}, return {:.0}, path {length:.1} m",
            t.outcome, t.episode_return
        )
    }
}

/// [`path_caption`] for a narrow panel: "collision, −968, 32 m" (the figure's note names
/// the three).
fn short_caption(t: &TrajectoryRecord) -> String {
    let length = path_length(&t.path);
    if length < STILL_METRES {
        format!("{}, {:.0}, never moved", t.outcome, t.episode_return)
    } else {
        format!("{}, {:.0}, {length:.0} m", t.outcome, t.episode_return)
    }
}

/// Each target's label, targets at one place (two starts sharing a target) joined into
/// one ("b, c"), so no two labels are drawn on each other.
fn target_labels(panel: &TrajectoryPanel) -> Vec<([f64; 2], String)> {
    let several = panel.trajectories.len() > 1;
    let mut labels: Vec<([f64; 2], String)> = Vec::new();
    for (i, t) in panel.trajectories.iter().enumerate() {
        for (k, &target) in t.site.targets.iter().enumerate() {
            let name = match (several, t.site.targets.len()) {
                (true, 1) => letter(i).to_string(),
                (true, _) => format!("{}{}", letter(i), k + 1),
                (false, _) => format!("T{}", k + 1),
            };
            match labels
                .iter_mut()
                .find(|(at, _)| (at[0] - target[0]).abs() < 1.0 && (at[1] - target[1]).abs() < 1.0)
            {
                Some((_, label)) => {
                    label.push_str(", ");
                    label.push_str(&name);
                }
                None => labels.push((target, name)),
            }
        }
    }
    labels
}

/// A path's end mark, `kind` as [`outcome_style`] names it.
fn end_mark(canvas: &mut Canvas, (x, y): (f64, f64), kind: &str, colour: &str) {
    match kind {
        "dot" => canvas.circle((x, y), 5.0, colour),
        "cross" => {
            canvas.line((x - 5.0, y - 5.0), (x + 5.0, y + 5.0), colour, 3.0);
            canvas.line((x - 5.0, y + 5.0), (x + 5.0, y - 5.0), colour, 3.0);
        }
        _ => canvas.rect(x - 4.5, y - 4.5, 9.0, 9.0, colour),
    }
}

/// The figure as SVG: a panel per layout, two per row, each with axes in metres, its
/// obstacles (dashed: + l_safe), targets (dashed: l_max), the paths from lettered starts
/// styled by outcome, and a caption per path; one legend for all.
pub fn render(title: &str, panels: &[TrajectoryPanel]) -> String {
    render_columns(title, panels, COLUMNS)
}

/// [`render`] with all `panels` in one row, as the paper lays out its three difficulties.
pub fn render_row(title: &str, panels: &[TrajectoryPanel]) -> String {
    render_columns(title, panels, panels.len().max(1))
}

fn render_columns(title: &str, panels: &[TrajectoryPanel], columns: usize) -> String {
    let panels: Vec<&TrajectoryPanel> = panels
        .iter()
        .filter(|p| !p.trajectories.is_empty())
        .collect();
    let left = svg::CHART_LEFT - 30.0;
    // Three or more to a row: short captions, and the layout is the figure's title's.
    let narrow = columns > 2;
    let gap = if narrow { 64.0 } else { 80.0 };
    let panel_w = (svg::WIDTH - left - 20.0 - gap * (columns - 1) as f64) / columns as f64;
    let line = svg::TICK + 4.0;
    let site_h = |p: &TrajectoryPanel| {
        let [w, h] = p.trajectories[0].site.size;
        panel_w * h / w.max(1e-9)
    };
    let caption_lines = panels
        .iter()
        .map(|p| p.trajectories.len())
        .max()
        .unwrap_or(1);
    let row_h = |row: &[&TrajectoryPanel]| {
        2.0 * (svg::LABEL + 4.0)
            + 8.0
            + row.iter().map(|p| site_h(p)).fold(0.0, f64::max)
            + svg::X_LABEL_DROP
            + 8.0
            + line * caption_lines as f64
            + 16.0
    };
    let rows: Vec<&[&TrajectoryPanel]> = panels.chunks(columns).collect();
    let mut items: Vec<LegendItem> = vec![
        LegendItem::swatch(OBSTACLE, "obstacle (dashed: + l_safe)"),
        LegendItem::swatch(TARGET, "target (dashed: l_max)"),
    ];
    for outcome in [Outcome::Goal, Outcome::Collision, Outcome::Timeout] {
        let (colour, dash, mark) = outcome_style(outcome);
        items.push(LegendItem {
            colour: colour.into(),
            dash: Some(dash),
            label: format!("{outcome} (ends in a {mark})"),
        });
    }
    let legend_w = svg::WIDTH - left - 20.0;
    let legend_h = svg::LEGEND_ROW * svg::legend_rows(legend_w, &items) as f64;
    let mut canvas = Canvas::new(svg::WIDTH, 0.0);
    let mut top = svg::heading(
        &mut canvas,
        left,
        title,
        if narrow {
            "Letters mark each start and its target; captions: outcome, return, path length"
        } else {
            "Letters mark each start and its target; a path's style says how it ended"
        },
    );
    for row in &rows {
        for (c, panel) in row.iter().enumerate() {
            let mut inner = Canvas::new(panel_w, 0.0);
            draw_panel(&mut inner, panel, panel_w, narrow);
            canvas.place(left + c as f64 * (panel_w + gap), top, inner);
        }
        top += row_h(row);
    }
    svg::legend(&mut canvas, left, top, legend_w, &items);
    canvas.set_height(top + legend_h + 10.0);
    canvas.finish()
}

/// One panel, `width` px wide, its top-left corner at (0, 0).
fn draw_panel(canvas: &mut Canvas, panel: &TrajectoryPanel, width: f64, narrow: bool) {
    let site = &panel.trajectories[0].site;
    let [w, h] = site.size;
    let height = width * h / w.max(1e-9);
    canvas.text(
        0.0,
        svg::LABEL,
        svg::LABEL,
        "start",
        "#1d3557",
        &format!("{} · seed {}", panel.group, panel.seed),
    );
    if !narrow {
        canvas.text(
            0.0,
            2.0 * svg::LABEL + 4.0,
            svg::TICK,
            "start",
            "#444",
            &panel.layout,
        );
    }
    let top = 2.0 * (svg::LABEL + 4.0) + 8.0;
    let axes = Axes::new((0.0, top, width, height), (0.0, w), (0.0, h));
    canvas.rect(0.0, top, width, height, "#f3f8fb");
    axes.draw(canvas, "x (m)", "y (m)", true);
    let metres = |r: f64| r * width / (axes.x.domain.1 - axes.x.domain.0);
    for o in &site.obstacles {
        let (cx, cy) = axes.at(o.center[0], o.center[1]);
        canvas.raw(&format!(
            "<circle cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"{:.1}\" fill=\"none\" stroke=\"{OBSTACLE}\" stroke-width=\"1\" stroke-dasharray=\"3 3\"/>\n",
            metres(o.radius + site.l_safe)
        ));
        canvas.raw(&format!(
            "<circle cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"{:.1}\" fill=\"{OBSTACLE}\" stroke=\"#343a40\" stroke-width=\"1\"/>\n",
            metres(o.radius)
        ));
    }
    // Each label at the first corner of its target where it clears the labels and start
    // marks placed before it (targets of two starts can lie a label's width apart).
    // Start marks are drawn over them, so they count as placed.
    let mut placed: Vec<[f64; 4]> = panel
        .trajectories
        .iter()
        .filter_map(|t| t.path.first())
        .map(|p| {
            let (x, y) = axes.at(p[0], p[1]);
            [x - 11.0, y - 11.0, x + 11.0, y + 11.0]
        })
        .collect();
    for (target, label) in target_labels(panel) {
        let (cx, cy) = axes.at(target[0], target[1]);
        let (w, h) = (svg::text_width(&label, svg::TICK), svg::TICK);
        let corners = [
            (cx + 8.0, cy - 8.0, "start"),
            (cx - 8.0, cy - 8.0, "end"),
            (cx + 8.0, cy + 8.0 + h, "start"),
            (cx - 8.0, cy + 8.0 + h, "end"),
        ];
        let boxed = |(x, y, anchor): (f64, f64, &str)| {
            let left = if anchor == "start" { x } else { x - w };
            [left - 3.0, y - h - 3.0, left + w + 3.0, y + 3.0]
        };
        let clear = |b: &[f64; 4]| {
            placed
                .iter()
                .all(|p| b[2] < p[0] || p[2] < b[0] || b[3] < p[1] || p[3] < b[1])
        };
        let corner = corners
            .iter()
            .copied()
            .find(|&c| clear(&boxed(c)))
            .unwrap_or(corners[0]);
        placed.push(boxed(corner));
        canvas.raw(&format!(
            "<circle cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"{:.1}\" fill=\"{TARGET}\" fill-opacity=\"0.08\" stroke=\"{TARGET}\" stroke-width=\"1.5\" stroke-dasharray=\"5 3\"/>\n",
            metres(site.l_max)
        ));
        canvas.circle((cx, cy), 3.5, TARGET);
        canvas.text(corner.0, corner.1, svg::TICK, corner.2, TARGET, &label);
    }
    let several = panel.trajectories.len() > 1;
    for (i, t) in panel.trajectories.iter().enumerate() {
        let (colour, dash, mark) = outcome_style(t.outcome);
        let points: Vec<(f64, f64)> = t.path.iter().map(|p| axes.at(p[0], p[1])).collect();
        if points.len() > 1 {
            canvas.dashed_polyline(&points, colour, 2.5, dash);
        }
        if let Some(&end) = points.last() {
            end_mark(canvas, end, mark, colour);
        }
        if let Some(&start) = points.first() {
            canvas.raw(&format!(
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"10.0\" fill=\"white\" stroke=\"{colour}\" stroke-width=\"2\"/>\n",
                start.0, start.1
            ));
            if several {
                canvas.text(
                    start.0,
                    start.1 + 0.35 * svg::TICK,
                    svg::TICK,
                    "middle",
                    "#111",
                    &letter(i).to_string(),
                );
            }
        }
        let text = if narrow {
            short_caption(t)
        } else {
            path_caption(t)
        };
        let caption = if several {
            format!("{}: {text}", letter(i))
        } else {
            text
        };
        canvas.text(
            0.0,
            top + height + svg::X_LABEL_DROP + 8.0 + (svg::TICK + 4.0) * (i as f64 + 1.0),
            svg::TICK,
            "start",
            "#222",
            &caption,
        );
    }
}
