//! The learners' diagnostics over training: small multiples, one panel per quantity,
//! one line per group (the mean over its runs at each update record; runs of one group
//! share a config, so their k-th records fall at about the same env step). A line stops
//! where its shortest run does, so every point averages the same runs, and is smoothed
//! over a fiftieth of its length; each axis spans the 1st to 99th percentile of what it
//! shows, so that one spike does not flatten the rest.

use super::svg::{self, Axes, Canvas};
use crate::algo::UpdateRecord;
use crate::report::diagnostics::Learner;

/// One group's runs, each its update records in order.
#[derive(Debug, Clone)]
pub struct DiagnosticsGroup {
    /// Legend label.
    pub label: String,
    /// The records of each run.
    pub runs: Vec<Vec<UpdateRecord>>,
}

/// The quantities drawn for each learner, with their panel titles.
pub fn panels(learner: Learner) -> &'static [(&'static str, &'static str)] {
    match learner {
        Learner::Ppo => &[
            ("approx_kl", "approx. KL (last minibatch)"),
            ("clip_fraction", "clip fraction"),
            ("entropy", "policy entropy"),
            ("explained_variance", "explained variance"),
            ("value_loss", "value loss"),
            ("clip", "clip bound ε"),
        ],
        Learner::Sac => &[
            ("qf1_loss", "Q1 loss"),
            ("actor_loss", "actor loss"),
            ("alpha", "entropy coefficient α"),
            ("mean_q", "mean Q"),
            ("mean_log_prob", "mean log π"),
            ("alpha_loss", "α loss"),
        ],
    }
}

/// A group's curve of `name`: (mean env steps, mean value) at each record index up to
/// the end of its shortest run (runs without records aside), over the runs with a
/// defined value there.
pub fn mean_curve(runs: &[Vec<UpdateRecord>], name: &str) -> Vec<(f64, f64)> {
    let shortest = runs
        .iter()
        .map(Vec::len)
        .filter(|&n| n > 0)
        .min()
        .unwrap_or(0);
    (0..shortest)
        .filter_map(|k| {
            let points: Vec<(f64, f64)> = runs
                .iter()
                .filter_map(|run| run.get(k))
                .filter_map(|r| {
                    let value = r.diagnostics.scalars().into_iter().find(|s| s.0 == name)?.1;
                    value.is_finite().then_some((r.env_steps as f64, value))
                })
                .collect();
            (!points.is_empty()).then(|| {
                let n = points.len() as f64;
                (
                    points.iter().map(|p| p.0).sum::<f64>() / n,
                    points.iter().map(|p| p.1).sum::<f64>() / n,
                )
            })
        })
        .collect()
}

/// Trailing moving average of a curve's values over `window` points.
fn smooth_curve(curve: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    let values: Vec<f64> = curve.iter().map(|p| p.1).collect();
    curve
        .iter()
        .zip(super::curves::smooth(&values, window))
        .map(|(p, v)| (p.0, v))
        .collect()
}

/// The figure: a 3 × 2 grid of panels, the legend under it.
pub fn render(title: &str, learner: Learner, groups: &[DiagnosticsGroup]) -> String {
    const PANEL_H: f64 = 170.0;
    const COLUMNS: usize = 2;
    const GAP: f64 = 110.0;
    let left0 = svg::CHART_LEFT;
    let panel_w = (svg::WIDTH - left0 - 30.0 - GAP) / COLUMNS as f64;
    let with_records = |g: &DiagnosticsGroup| g.runs.iter().filter(|r| !r.is_empty()).count();
    let items = svg::group_items(groups.iter().map(|g| (g.label.as_str(), with_records(g))));
    let panels = panels(learner);
    let rows = panels.len().div_ceil(COLUMNS);
    let row_h = svg::LABEL + 12.0 + PANEL_H + svg::X_LABEL_DROP + 16.0;
    let longest = groups
        .iter()
        .flat_map(|g| g.runs.iter().map(Vec::len))
        .max()
        .unwrap_or(0);
    let window = (longest / 50).max(1);
    let note = format!(
        "Mean over each group's runs with records, to its shortest run; moving average over {window} record{}",
        if window == 1 { "" } else { "s" }
    );
    let mut canvas = Canvas::new(svg::WIDTH, 0.0);
    let top0 = svg::heading(&mut canvas, left0, title, &note);
    let legend_top = top0 + rows as f64 * row_h;
    let legend_height =
        svg::LEGEND_ROW * svg::legend_rows(svg::WIDTH - left0 - 30.0, &items) as f64;
    canvas.set_height(legend_top + legend_height + 10.0);
    for (i, (name, panel_title)) in panels.iter().enumerate() {
        let curves: Vec<Vec<(f64, f64)>> = groups
            .iter()
            .map(|g| smooth_curve(&mean_curve(&g.runs, name), window))
            .collect();
        let mut values: Vec<f64> = curves.iter().flatten().map(|p| p.1).collect();
        values.sort_by(f64::total_cmp);
        let x_hi = curves.iter().flatten().map(|p| p.0).fold(1.0, f64::max);
        let (y_lo, y_hi) = if values.is_empty() {
            (0.0, 1.0)
        } else {
            let (lo, hi) = (
                crate::report::stats::quantile(&values, 0.01),
                crate::report::stats::quantile(&values, 0.99),
            );
            if lo == hi {
                (lo - 0.5 * lo.abs().max(1e-3), hi + 0.5 * hi.abs().max(1e-3))
            } else {
                (lo, hi)
            }
        };
        let (column, row) = (i % COLUMNS, i / COLUMNS);
        let left = left0 + column as f64 * (panel_w + GAP);
        let top = top0 + row as f64 * row_h;
        canvas.panel_label(left, top, panel_title);
        let axes = Axes::new(
            (left, top + svg::LABEL + 12.0, panel_w, PANEL_H),
            (0.0, x_hi),
            (y_lo, y_hi),
        );
        axes.draw(&mut canvas, "env steps", "", true);
        let (lo, hi) = axes.y.domain;
        for (g, curve) in curves.iter().enumerate() {
            // Beyond the axis (a spike past the 99th percentile) a line runs along its edge.
            let points: Vec<(f64, f64)> = curve
                .iter()
                .map(|&(x, y)| axes.at(x, y.clamp(lo, hi)))
                .collect();
            let style = &items[g];
            canvas.dashed_polyline(&points, &style.colour, 1.8, style.dash.unwrap_or(""));
        }
    }
    svg::legend(
        &mut canvas,
        left0,
        legend_top,
        svg::WIDTH - left0 - 30.0,
        &items,
    );
    canvas.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::{Diagnostics, PpoDiagnostics};

    fn run(kls: &[f64]) -> Vec<UpdateRecord> {
        kls.iter()
            .enumerate()
            .map(|(i, &approx_kl)| UpdateRecord {
                update: i as u64,
                env_steps: 100 * (i as u64 + 1),
                diagnostics: Diagnostics::Ppo(PpoDiagnostics {
                    approx_kl,
                    ..Default::default()
                }),
            })
            .collect()
    }

    #[test]
    fn a_curve_averages_every_run_and_stops_where_the_shortest_ends() {
        let runs = [run(&[1.0, 2.0, 5.0]), run(&[3.0, f64::NAN]), Vec::new()];
        // Record 1: the second run's value is undefined, so the first's alone.
        assert_eq!(mean_curve(&runs, "approx_kl"), [(100.0, 2.0), (200.0, 2.0)]);
    }

    #[test]
    fn every_panel_is_titled_and_every_group_drawn() {
        let groups = [
            DiagnosticsGroup {
                label: "PPO".into(),
                runs: vec![run(&[1.0, 2.0])],
            },
            DiagnosticsGroup {
                label: "APPO".into(),
                runs: vec![run(&[2.0, 1.0])],
            },
        ];
        let svg = render("t", Learner::Ppo, &groups);
        for (_, title) in panels(Learner::Ppo) {
            assert!(svg.contains(&svg::escape(title)), "{title}");
        }
        // A line per group and panel, and a legend sample per group.
        assert_eq!(
            svg.matches("<polyline").count(),
            2 * panels(Learner::Ppo).len() + 2
        );
        assert!(svg.contains("PPO (1 seed)"));
    }
}
