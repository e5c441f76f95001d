//! The learners' diagnostics over training: small multiples, one panel per quantity,
//! one line per group (the mean over its runs at each update record; runs of one group
//! share a config, so their k-th records fall at about the same env step).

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

/// A group's curve of `name`: (mean env steps, mean value) at each record index, over
/// the runs that have that record and a defined value there.
pub fn mean_curve(runs: &[Vec<UpdateRecord>], name: &str) -> Vec<(f64, f64)> {
    let longest = runs.iter().map(Vec::len).max().unwrap_or(0);
    (0..longest)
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

/// The figure: a 3 × 2 grid of panels, the legend under it.
pub fn render(title: &str, learner: Learner, groups: &[DiagnosticsGroup]) -> String {
    const WIDTH: f64 = 900.0;
    const PANEL_W: f64 = 330.0;
    const PANEL_H: f64 = 170.0;
    const COLUMNS: usize = 2;
    let items = svg::group_items(groups.iter().map(|g| (g.label.as_str(), g.runs.len())));
    let panels = panels(learner);
    let rows = panels.len().div_ceil(COLUMNS);
    let legend_top = 60.0 + rows as f64 * (PANEL_H + 80.0);
    let legend_height = 20.0 * svg::legend_rows(WIDTH - 120.0, &items) as f64;
    let mut canvas = Canvas::new(WIDTH, legend_top + legend_height + 10.0);
    canvas.text(80.0, 30.0, 17.0, "start", "#111", title);
    for (i, (name, panel_title)) in panels.iter().enumerate() {
        let curves: Vec<Vec<(f64, f64)>> =
            groups.iter().map(|g| mean_curve(&g.runs, name)).collect();
        let all = curves.iter().flatten();
        let (x_hi, y_lo, y_hi) = all.fold(
            (1.0f64, f64::INFINITY, f64::NEG_INFINITY),
            |(x, lo, hi), p| (x.max(p.0), lo.min(p.1), hi.max(p.1)),
        );
        let (y_lo, y_hi) = match (y_lo.is_finite(), y_lo == y_hi) {
            (false, _) => (0.0, 1.0),
            (true, true) => (
                y_lo - 0.5 * y_lo.abs().max(1e-3),
                y_hi + 0.5 * y_hi.abs().max(1e-3),
            ),
            (true, false) => (y_lo, y_hi),
        };
        let (column, row) = (i % COLUMNS, i / COLUMNS);
        let left = 90.0 + column as f64 * (PANEL_W + 120.0);
        let top = 60.0 + row as f64 * (PANEL_H + 80.0);
        let axes = Axes::new((left, top, PANEL_W, PANEL_H), (0.0, x_hi), (y_lo, y_hi));
        axes.draw(&mut canvas, "env steps", "", true);
        canvas.text(left, top - 8.0, 13.0, "start", "#222", panel_title);
        for (g, curve) in curves.iter().enumerate() {
            let points: Vec<(f64, f64)> = curve.iter().map(|&(x, y)| axes.at(x, y)).collect();
            canvas.polyline(&points, svg::colour(g), 1.5);
        }
    }
    svg::legend(&mut canvas, 80.0, legend_top, WIDTH - 120.0, &items);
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
    fn a_curve_is_the_mean_over_the_runs_that_reached_each_record() {
        let runs = [run(&[1.0, 2.0, 5.0]), run(&[3.0, f64::NAN])];
        assert_eq!(
            mean_curve(&runs, "approx_kl"),
            [(100.0, 2.0), (200.0, 2.0), (300.0, 5.0)]
        );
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
        assert_eq!(
            svg.matches("<polyline").count(),
            2 * panels(Learner::Ppo).len()
        );
        assert!(svg.contains("PPO (1 seeds)") || svg.contains("PPO (1 seed)"));
    }
}
