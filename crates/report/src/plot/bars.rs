//! Fig. 5: the mean and the variance of the last-100-episode return per group, as bars
//! (the mean over seeds) with bootstrap error bars (95 % by default) and each seed as a dot.

use super::svg::{self, Axes, Canvas, LEGEND_ROW, group_swatches, heading, legend, legend_rows};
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

/// `label` in lines of at most `width` px: broken after its commas, then at spaces.
fn wrap(label: &str, width: f64) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for part in label.split_inclusive(", ").map(str::trim_end) {
        for word in part.split(' ') {
            match lines.last_mut() {
                Some(line)
                    if !line.ends_with(',')
                        && svg::text_width(&format!("{line} {word}"), svg::TICK) <= width =>
                {
                    line.push(' ');
                    line.push_str(word);
                }
                _ => lines.push(word.to_string()),
            }
        }
    }
    lines
}

/// The figure as SVG: two panels, the mean above the variance, each bar labelled under
/// it (so no group is told by colour alone).
pub fn render(title: &str, groups: &[BarGroup], bootstrap: &Bootstrap) -> String {
    let left = svg::CHART_LEFT;
    let (panel_width, panel_height) = (svg::WIDTH - left - 30.0, 280.0);
    let items = group_swatches(groups.iter().map(|g| (g.label.as_str(), g.means.len())));
    let legend_height = LEGEND_ROW * legend_rows(panel_width, &items) as f64;
    let slot = panel_width / groups.len().max(1) as f64;
    let label_lines: Vec<Vec<String>> = groups.iter().map(|g| wrap(&g.label, slot - 8.0)).collect();
    let line_height = svg::TICK + 3.0;
    let label_height = line_height * label_lines.iter().map(Vec::len).max().unwrap_or(1) as f64;
    let panel_step = panel_height + 10.0 + label_height + 30.0;
    let note = format!(
        "Bar: mean over seeds; whisker: its {:.0} % bootstrap interval; {}",
        100.0 * bootstrap.confidence,
        if groups.iter().any(|g| g.means.len() > DOTS_MAX) {
            "box: seeds' quartiles and 5–95 %"
        } else {
            "dots: seeds"
        }
    );
    let mut canvas = Canvas::new(svg::WIDTH, 0.0);
    let first_top = heading(&mut canvas, left, title, &note);
    canvas.set_height(first_top + 2.0 * panel_step + legend_height + 10.0);
    let panels: [(&str, Column); 2] = [
        ("mean of last-100 return", |g| &g.means),
        ("variance of last-100 return", |g| &g.variances),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(bootstrap.seed);
    for (p, (label, values)) in panels.iter().enumerate() {
        let top = first_top + p as f64 * panel_step;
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
        let axes = Axes::new((left, top, panel_width, panel_height), (0.0, n), (lo, hi));
        axes.draw(&mut canvas, "", label, false);
        for (i, (g, interval)) in groups.iter().zip(&intervals).enumerate() {
            let centre = left + slot * (i as f64 + 0.5);
            for (line, text) in label_lines[i].iter().enumerate() {
                canvas.text(
                    centre,
                    top + panel_height + 6.0 + svg::TICK + line_height * line as f64,
                    svg::TICK,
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
                &items[i].colour,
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
        left,
        first_top + 2.0 * panel_step,
        panel_width,
        &items,
    );
    canvas.finish()
}
