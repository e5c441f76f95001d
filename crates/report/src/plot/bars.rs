//! Fig. 5: the mean and the variance of the last-100-episode return per group, as bars
//! (the mean over seeds) with bootstrap error bars (95 % by default) and each seed as a dot.

use super::svg::{Axes, Canvas, colour, group_items, legend, legend_rows};
use crate::report::stats::{self, Bootstrap};
use crate::rng::ChaCha8Rng;
use rand::SeedableRng;

/// One group's finished runs.
#[derive(Debug, Clone)]
pub struct BarGroup {
    /// Legend name.
    pub label: String,
    /// Per seed: mean of the last 100 episode returns.
    pub means: Vec<f64>,
    /// Per seed: variance of the last 100 episode returns.
    pub variances: Vec<f64>,
}

/// Runs per group above which the per-seed dots become a box of their quartiles with a
/// 5–95 % whisker.
pub const DOTS_MAX: usize = 200;

/// Which per-seed values a panel shows.
type Column = fn(&BarGroup) -> &[f64];

/// The figure as SVG: two panels, mean (left) and variance (right).
pub fn render(title: &str, groups: &[BarGroup], bootstrap: &Bootstrap) -> String {
    let (panel_width, panel_height, gap) = (420.0, 360.0, 110.0);
    let width = 90.0 + 2.0 * panel_width + gap + 30.0;
    let items = group_items(groups.iter().map(|g| (g.label.as_str(), g.means.len())));
    let legend_height = 20.0 * legend_rows(width - 120.0, &items) as f64;
    // Each bar's label under it, wrapped at its commas, so no group is told by colour alone.
    let label_lines: Vec<Vec<&str>> = groups
        .iter()
        .map(|g| g.label.split_inclusive(", ").map(str::trim_end).collect())
        .collect();
    let label_height = 13.0 * label_lines.iter().map(Vec::len).max().unwrap_or(1) as f64;
    let height = 60.0 + panel_height + 24.0 + label_height + 40.0 + legend_height + 10.0;
    let mut canvas = Canvas::new(width, height);
    canvas.text(90.0, 30.0, 17.0, "start", "#111", title);
    canvas.text(
        90.0,
        46.0,
        11.0,
        "start",
        "#444",
        &format!(
            "bars: mean over seeds; error bars: {:.0} % bootstrap interval of that mean; {}",
            100.0 * bootstrap.confidence,
            if groups.iter().any(|g| g.means.len() > DOTS_MAX) {
                format!("dots: one seed each (beyond {DOTS_MAX} seeds, a box of their quartiles and a 5–95 % whisker)")
            } else {
                "dots: one seed each".to_string()
            }
        ),
    );
    let panels: [(&str, Column); 2] = [
        ("mean of last-100 return", |g| &g.means),
        ("variance of last-100 return", |g| &g.variances),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(bootstrap.seed);
    for (p, (label, values)) in panels.iter().enumerate() {
        let left = 90.0 + p as f64 * (panel_width + gap);
        let intervals: Vec<stats::Interval> = groups
            .iter()
            .map(|g| stats::mean_interval(values(g), bootstrap, &mut rng))
            .collect();
        // Bars start at zero, so zero is always on the axis.
        let (lo, hi) = groups
            .iter()
            .zip(&intervals)
            .flat_map(|(g, i)| values(g).iter().copied().chain([i.low, i.high]))
            .filter(|v| v.is_finite())
            .fold((0.0f64, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        let n = groups.len().max(1) as f64;
        let axes = Axes::new((left, 60.0, panel_width, panel_height), (0.0, n), (lo, hi));
        axes.draw(&mut canvas, "", label, false);
        let slot = panel_width / n;
        for (i, (g, interval)) in groups.iter().zip(&intervals).enumerate() {
            let centre = left + slot * (i as f64 + 0.5);
            for (line, text) in label_lines[i].iter().enumerate() {
                canvas.text(
                    centre,
                    60.0 + panel_height + 20.0 + 13.0 * line as f64,
                    10.0,
                    "middle",
                    "#222",
                    text,
                );
            }
            let bar = slot * 0.6;
            let (zero, top) = (axes.y.at(0.0), axes.y.at(interval.estimate));
            canvas.rect(
                centre - bar / 2.0,
                top.min(zero),
                bar,
                (zero - top).abs(),
                colour(i),
            );
            if interval.low.is_finite() {
                let (y0, y1) = (axes.y.at(interval.low), axes.y.at(interval.high));
                canvas.line((centre, y0), (centre, y1), "#111", 1.5);
                canvas.line((centre - 8.0, y0), (centre + 8.0, y0), "#111", 1.5);
                canvas.line((centre - 8.0, y1), (centre + 8.0, y1), "#111", 1.5);
            }
            let seeds = values(g);
            if seeds.len() > DOTS_MAX {
                // Thousands of dots say no more than their spread and weigh megabytes in
                // the HTML page: the 5–95 % range as a whisker, the quartiles as a box.
                let mut sorted: Vec<f64> =
                    seeds.iter().copied().filter(|v| v.is_finite()).collect();
                sorted.sort_by(f64::total_cmp);
                let q = |p: f64| axes.y.at(stats::quantile(&sorted, p));
                let x = centre + bar * 0.3;
                canvas.line((x, q(0.05)), (x, q(0.95)), "#222", 1.0);
                canvas.rect(x - 3.0, q(0.75), 6.0, q(0.25) - q(0.75), "#222");
                continue;
            }
            for (k, &v) in seeds.iter().enumerate() {
                // Spread the dots across the bar so equal values stay visible.
                let offset = if seeds.len() > 1 {
                    (k as f64 / (seeds.len() - 1) as f64 - 0.5) * bar * 0.6
                } else {
                    0.0
                };
                canvas.circle((centre + offset, axes.y.at(v)), 2.5, "#222");
            }
        }
    }
    legend(
        &mut canvas,
        90.0,
        60.0 + panel_height + 24.0 + label_height + 40.0,
        width - 120.0,
        &items,
    );
    canvas.finish()
}
