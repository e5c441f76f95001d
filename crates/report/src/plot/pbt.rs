//! A PBT search (`search.svg` of a PBT sweep): every member's return along its lineage,
//! the generations' ends as vertical lines and a dot where a member took another's
//! weights; under it, each searched number's value per member, generation by
//! generation (its schedule).

use super::svg::{self, Axes, Canvas, LEGEND_DROP, LEGEND_ROW, LegendItem, legend, legend_rows};

/// One member as drawn.
#[derive(Debug, Clone)]
pub struct MemberCurve {
    /// (units at each episode's end, return) of its last segment, which holds its whole
    /// lineage's episodes.
    pub episodes: Vec<(f64, f64)>,
    /// Where it took another member's weights: (units, that member).
    pub copies: Vec<(f64, usize)>,
    /// Whether it won.
    pub winner: bool,
}

/// One searched number's values.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// The config path.
    pub path: String,
    /// Drawn on a log scale (a log-uniform dimension).
    pub log: bool,
    /// Per member: (generation start, value), generation by generation.
    pub values: Vec<Vec<(f64, f64)>>,
}

/// The figure; `unit` names the x axis, `ends` are the generations' ends.
pub fn render(
    title: &str,
    unit: &str,
    members: &[MemberCurve],
    ends: &[f64],
    schedules: &[Schedule],
    smoothing: usize,
) -> String {
    const PLOT_H: f64 = 280.0;
    const SCHEDULE_H: f64 = 110.0;
    let left = svg::CHART_LEFT;
    let plot_width = svg::WIDTH - left - 30.0;
    let first = ends.first().copied().unwrap_or(1.0);
    let smoothing = if unit.contains("episode") {
        smoothing.min(first as usize).max(1)
    } else {
        smoothing
    };
    let curves: Vec<Vec<(f64, f64)>> = members
        .iter()
        .map(|m| super::search::smoothed(&m.episodes, smoothing))
        .collect();
    let range = |values: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        if lo.is_finite() {
            (lo, if hi > lo { hi } else { lo + 1.0 })
        } else {
            (0.0, 1.0)
        }
    };
    let (lo, hi) = range(&mut curves.iter().flatten().map(|p| p.1));
    let x_max = ends.iter().copied().fold(1.0, f64::max);
    let style = |m: usize| {
        if members[m].winner {
            ("#111".to_string(), 2.4, "")
        } else {
            (svg::colour(m % 7).to_string(), 1.2, svg::dash(m % 7))
        }
    };
    let items: Vec<LegendItem> = (0..members.len())
        .map(|m| {
            let (colour, _, dash) = style(m);
            LegendItem {
                colour,
                dash: Some(dash),
                label: if members[m].winner {
                    format!("member {m} (winner)")
                } else {
                    format!("member {m}")
                },
            }
        })
        .collect();
    let legend_height = LEGEND_ROW * legend_rows(plot_width, &items) as f64;
    let schedule_h = svg::LABEL + 10.0 + SCHEDULE_H + svg::X_LABEL_DROP + 6.0;
    let mut canvas = Canvas::new(svg::WIDTH, 0.0);
    let top = svg::heading(
        &mut canvas,
        left,
        title,
        &format!(
            "Lines: each member's return (its lineage), moving average over {smoothing}; dots: copied a top member"
        ),
    );
    let main_h = PLOT_H + svg::X_LABEL_DROP + 10.0;
    let legend_top = top + 14.0 + main_h + LEGEND_DROP - svg::X_LABEL_DROP - 10.0;
    let schedules_top = legend_top + legend_height + 10.0;
    canvas.set_height(schedules_top + schedules.len() as f64 * schedule_h + 10.0);
    let axes = Axes::new(
        (left, top + 14.0, plot_width, PLOT_H),
        (0.0, x_max),
        (lo, hi),
    );
    axes.draw(&mut canvas, unit, "episode return", true);
    let (_, y_top, _, height) = axes.area;
    for &end in ends {
        let x = axes.x.at(end);
        canvas.dashed_polyline(&[(x, y_top), (x, y_top + height)], "#999", 1.0, "3 3");
    }
    // The winner last, over the others.
    let mut order: Vec<usize> = (0..members.len()).collect();
    order.sort_by_key(|&m| members[m].winner);
    for &m in &order {
        let points: Vec<(f64, f64)> = curves[m].iter().map(|&(x, y)| axes.at(x, y)).collect();
        let (colour, width, dash) = style(m);
        canvas.dashed_polyline(&points, &colour, width, dash);
        for &(at, _) in &members[m].copies {
            if let Some(&(x, y)) = curves[m].iter().find(|p| p.0 >= at) {
                canvas.circle(axes.at(x, y), 3.5, &colour);
            }
        }
    }
    legend(&mut canvas, left, legend_top, plot_width, &items);
    for (i, schedule) in schedules.iter().enumerate() {
        let panel_top = schedules_top + i as f64 * schedule_h;
        let value = |v: f64| {
            if schedule.log {
                crate::math::log10(v)
            } else {
                v
            }
        };
        let (lo, hi) = range(&mut schedule.values.iter().flatten().map(|p| value(p.1)));
        let axes = Axes::new(
            (left, panel_top + svg::LABEL + 10.0, plot_width, SCHEDULE_H),
            (0.0, x_max),
            (lo, hi),
        );
        let label = if schedule.log {
            format!("log10 {}", schedule.path)
        } else {
            schedule.path.clone()
        };
        canvas.panel_label(left, panel_top, &label);
        axes.draw(&mut canvas, unit, "", true);
        for &m in &order {
            let steps = &schedule.values[m];
            let mut points = Vec::new();
            for (g, &(start, v)) in steps.iter().enumerate() {
                let end = steps.get(g + 1).map_or(x_max, |next| next.0);
                points.push(axes.at(start, value(v)));
                points.push(axes.at(end, value(v)));
            }
            let (colour, width, dash) = style(m);
            canvas.dashed_polyline(&points, &colour, width, dash);
        }
    }
    canvas.finish()
}
