//! A search's trials (`search.svg`): every trial's smoothed return up to the budget the
//! search gave it, the rung budgets as vertical lines, and at each rung the score every
//! trial entering it was ranked by — filled if it went on, open if it stopped there. One
//! panel per bracket (Hyperband), sharing one y range.

use super::svg::{self, Axes, Canvas, LEGEND_DROP, LEGEND_ROW, LegendItem, legend, legend_rows};

/// One trial as drawn.
#[derive(Debug, Clone)]
pub struct TrialCurve {
    /// Its bracket.
    pub bracket: usize,
    /// (units at each episode's end, return), up to the budget it got.
    pub episodes: Vec<(f64, f64)>,
    /// The budget the search gave it (its highest rung's).
    pub budget: f64,
    /// Whether it won the search.
    pub winner: bool,
}

/// One rung as drawn.
#[derive(Debug, Clone)]
pub struct RungMarks {
    /// Its bracket.
    pub bracket: usize,
    /// Its place in the bracket.
    pub index: usize,
    /// Its budget.
    pub budget: f64,
    /// (score, went on) of every trial with a score there.
    pub scores: Vec<(f64, bool)>,
    /// Trials that entered it, and how many went on.
    pub entered: usize,
    pub promoted: usize,
}

/// A moving average over `window` episodes, from the first full window (or all of them,
/// if fewer).
pub(super) fn smoothed(episodes: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    let window = window.clamp(1, episodes.len().max(1));
    let mut sum = 0.0;
    let mut out = Vec::new();
    for (i, &(x, y)) in episodes.iter().enumerate() {
        sum += y;
        if i >= window {
            sum -= episodes[i - window].1;
        }
        if i + 1 >= window {
            out.push((x, sum / window as f64));
        }
    }
    out
}

/// The figure; `unit` names the x axis ("training episode" or "training env steps").
pub fn render(
    title: &str,
    unit: &str,
    trials: &[TrialCurve],
    rungs: &[RungMarks],
    smoothing: usize,
) -> String {
    const PLOT_H: f64 = 300.0;
    let left = svg::CHART_LEFT;
    let plot_width = svg::WIDTH - left - 30.0;
    // No wider than the first rung, so even the trials stopped there have a line.
    let first_rung = rungs.iter().map(|r| r.budget).fold(f64::INFINITY, f64::min);
    let smoothing = if unit.contains("episode") && first_rung.is_finite() {
        smoothing.min(first_rung as usize).max(1)
    } else {
        smoothing
    };
    let curves: Vec<Vec<(f64, f64)>> = trials
        .iter()
        .map(|t| smoothed(&t.episodes, smoothing))
        .collect();
    let values = curves
        .iter()
        .flatten()
        .map(|p| p.1)
        .chain(rungs.iter().flat_map(|r| r.scores.iter().map(|s| s.0)));
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let (lo, hi) = if lo.is_finite() {
        (lo, hi.max(lo + 1.0))
    } else {
        (0.0, 1.0)
    };
    let x_max = rungs.iter().map(|r| r.budget).fold(1.0, f64::max);
    let brackets = trials.iter().map(|t| t.bracket + 1).max().unwrap_or(1);
    // Styles by the budget a trial got, the same in every bracket; the winner in black.
    let mut budgets: Vec<f64> = trials
        .iter()
        .filter(|t| !t.winner)
        .map(|t| t.budget)
        .collect();
    budgets.sort_by(f64::total_cmp);
    budgets.dedup();
    let slot = |budget: f64| budgets.iter().position(|&b| b == budget).unwrap_or(0);
    let mut items: Vec<LegendItem> = budgets
        .iter()
        .enumerate()
        .map(|(r, &b)| LegendItem {
            colour: svg::colour(r).into(),
            dash: Some(svg::dash(r)),
            label: if b == x_max {
                format!("ran to the full {b}")
            } else {
                format!("stopped at {b}")
            },
        })
        .collect();
    items.push(LegendItem {
        colour: "#111".into(),
        dash: Some(""),
        label: "winner".into(),
    });
    let legend_height = LEGEND_ROW * legend_rows(plot_width, &items) as f64;
    let panel_h = svg::LABEL + 14.0 + PLOT_H + svg::X_LABEL_DROP + 16.0;
    let mut canvas = Canvas::new(svg::WIDTH, 0.0);
    let top = svg::heading(
        &mut canvas,
        left,
        title,
        &format!(
            "Lines: each trial's return, moving average over {smoothing}; dots: its score at a rung (filled: went on)"
        ),
    );
    let legend_top = top + brackets as f64 * panel_h + LEGEND_DROP - 16.0;
    canvas.set_height(legend_top + legend_height + 10.0);
    for bracket in 0..brackets {
        let panel_top = top + bracket as f64 * panel_h;
        if brackets > 1 {
            canvas.panel_label(left, panel_top, &format!("bracket {bracket}"));
        }
        let axes = Axes::new(
            (left, panel_top + svg::LABEL + 14.0, plot_width, PLOT_H),
            (0.0, x_max),
            (lo, hi),
        );
        axes.draw(&mut canvas, unit, "episode return", true);
        let (_, y_top, _, height) = axes.area;
        for rung in rungs.iter().filter(|r| r.bracket == bracket) {
            let x = axes.x.at(rung.budget);
            canvas.dashed_polyline(&[(x, y_top), (x, y_top + height)], "#999", 1.0, "3 3");
        }
        // Stopped trials first, so the ones that went further are drawn over them.
        let mut order: Vec<usize> = (0..trials.len())
            .filter(|&t| trials[t].bracket == bracket)
            .collect();
        order.sort_by(|&a, &b| {
            (trials[a].winner, trials[a].budget)
                .partial_cmp(&(trials[b].winner, trials[b].budget))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        for t in order {
            let points: Vec<(f64, f64)> = curves[t].iter().map(|&(x, y)| axes.at(x, y)).collect();
            let (colour, width, dash) = if trials[t].winner {
                ("#111".to_string(), 2.4, "")
            } else {
                let r = slot(trials[t].budget);
                (svg::colour(r).to_string(), 1.2, svg::dash(r))
            };
            canvas.dashed_polyline(&points, &colour, width, dash);
        }
        for rung in rungs.iter().filter(|r| r.bracket == bracket) {
            let x = axes.x.at(rung.budget);
            for &(score, on) in &rung.scores {
                let y = axes.y.at(score);
                if on {
                    canvas.circle((x, y), 3.5, "#111");
                } else {
                    canvas.circle((x, y), 3.5, "#111");
                    canvas.circle((x, y), 2.0, "#fff");
                }
            }
        }
    }
    legend(&mut canvas, left, legend_top, plot_width, &items);
    canvas.finish()
}
