//! Fig. 3: episode return against training episode, one line per group: the mean over
//! seeds with a shaded percentile-bootstrap interval.

use super::svg::{
    self, Axes, Canvas, Chart, LEGEND_DROP, LEGEND_ROW, LegendItem, group_items, legend,
    legend_rows,
};
use crate::report::stats::{self, Bootstrap};
use crate::rng::ChaCha8Rng;
use rand::SeedableRng;

/// The training curves of one group: each run's episode returns in episode order.
#[derive(Debug, Clone)]
pub struct CurveGroup {
    /// Legend name.
    pub label: String,
    /// One return series per seed.
    pub runs: Vec<Vec<f64>>,
}

/// How the curves are drawn.
#[derive(Debug, Clone, Copy)]
pub struct CurveOptions {
    /// Trailing moving-average window over episodes (1: none), applied per run.
    pub smoothing: usize,
    /// The band's bootstrap (across seeds at each episode).
    pub bootstrap: Bootstrap,
    /// Episodes drawn at most per line; longer curves are sampled evenly.
    pub max_points: usize,
}

impl Default for CurveOptions {
    fn default() -> Self {
        CurveOptions {
            smoothing: 20,
            bootstrap: Bootstrap {
                resamples: 1000,
                ..Bootstrap::default()
            },
            max_points: 400,
        }
    }
}

/// Trailing moving average of `values` over `window` (fewer at the start).
pub fn smooth(values: &[f64], window: usize) -> Vec<f64> {
    let window = window.max(1);
    let mut sum = 0.0;
    values
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            sum += v;
            if i >= window {
                sum -= values[i - window];
            }
            sum / (i + 1).min(window) as f64
        })
        .collect()
}

/// One drawn line: (episode, mean, low, high) at each sampled episode.
type Band = Vec<(f64, f64, f64, f64)>;

/// The mean and band of `group` over the episodes every one of its runs reached.
fn band(group: &CurveGroup, options: &CurveOptions, seed: u64) -> Band {
    let smoothed: Vec<Vec<f64>> = group
        .runs
        .iter()
        .map(|r| smooth(r, options.smoothing))
        .collect();
    let length = smoothed.iter().map(Vec::len).min().unwrap_or(0);
    if length == 0 {
        return Vec::new();
    }
    // The curve starts where the moving average's window is full: before, its first
    // points averaged one, two, … episodes (the spike at episode 0).
    let first = options.smoothing.max(1).min(length) - 1;
    let span = length - first;
    let points = span.min(options.max_points.max(2));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut at_episode = Vec::with_capacity(smoothed.len());
    (0..points)
        .map(|k| {
            let episode = first
                + if points == 1 {
                    0
                } else {
                    (k * (span - 1) + (points - 1) / 2) / (points - 1)
                };
            at_episode.clear();
            at_episode.extend(smoothed.iter().map(|r| r[episode]));
            let interval = stats::mean_interval(&at_episode, &options.bootstrap, &mut rng);
            (
                (episode + 1) as f64,
                interval.estimate,
                interval.low,
                interval.high,
            )
        })
        .collect()
}

/// How to read the curves, for the line under the title.
fn note(options: &CurveOptions) -> String {
    let smoothing = if options.smoothing > 1 {
        format!("; moving average over {} episodes", options.smoothing)
    } else {
        String::new()
    };
    format!(
        "Mean over seeds, {:.0} % bootstrap band{smoothing}",
        100.0 * options.bootstrap.confidence
    )
}

/// The figure as SVG.
pub fn render(title: &str, groups: &[CurveGroup], options: &CurveOptions) -> String {
    let (bands, x_max, (y_lo, y_hi)) = bands_and_range(groups, options);
    let mut chart = Chart::new(
        (title, &note(options)),
        440.0,
        ((0.0, x_max), (y_lo, y_hi)),
        ("training episode", "episode return"),
        group_items(groups.iter().map(|g| (g.label.as_str(), g.runs.len()))),
    );
    let styles = chart.legend_items().to_vec();
    draw_bands(&mut chart.canvas, &chart.axes, &bands, &styles);
    chart.finish()
}

/// Every group's band (each bootstrapped from its own seed) and the data range they span:
/// the last episode drawn and the lowest and highest band edge.
fn bands_and_range(groups: &[CurveGroup], options: &CurveOptions) -> (Vec<Band>, f64, (f64, f64)) {
    let bands: Vec<Band> = groups
        .iter()
        .enumerate()
        .map(|(i, g)| band(g, options, options.bootstrap.seed.wrapping_add(i as u64)))
        .collect();
    let points = bands.iter().flatten();
    let x_max = points.clone().map(|p| p.0).fold(1.0, f64::max);
    let y = points.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(p.2), hi.max(p.3))
    });
    (bands, x_max, y)
}

/// Each band as a light shaded interval under a thin mean line (five overlapping bands
/// must stay readable).
fn draw_bands(canvas: &mut Canvas, axes: &Axes, bands: &[Band], styles: &[LegendItem]) {
    for (band, style) in bands.iter().zip(styles) {
        if band.is_empty() {
            continue;
        }
        let mut outline: Vec<(f64, f64)> = band.iter().map(|p| axes.at(p.0, p.3)).collect();
        outline.extend(band.iter().rev().map(|p| axes.at(p.0, p.2)));
        canvas.polygon(&outline, &style.colour, 0.12);
        let line: Vec<(f64, f64)> = band.iter().map(|p| axes.at(p.0, p.1)).collect();
        canvas.dashed_polyline(&line, &style.colour, 2.0, style.dash.unwrap_or(""));
    }
}

/// The paper's Fig. 3 layout: panels (a), (b), (c), … stacked, each a caption and its
/// own groups (algorithms, arm counts, difficulties — one sweep each), with its legend.
/// The panels share one y range, so their heights compare.
pub fn render_panels(
    title: &str,
    panels: &[(String, Vec<CurveGroup>)],
    options: &CurveOptions,
) -> String {
    const PLOT_H: f64 = 260.0;
    let left = svg::CHART_LEFT;
    let plot_width = svg::WIDTH - left - 30.0;
    let legends: Vec<_> = panels
        .iter()
        .map(|(_, groups)| group_items(groups.iter().map(|g| (g.label.as_str(), g.runs.len()))))
        .collect();
    let drawn: Vec<_> = panels
        .iter()
        .map(|(_, groups)| bands_and_range(groups, options))
        .collect();
    let x_max = drawn.iter().map(|d| d.1).fold(1.0, f64::max);
    let (y_lo, y_hi) = drawn
        .iter()
        .map(|d| d.2)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (l, h)| {
            (lo.min(l), hi.max(h))
        });
    let (y_lo, y_hi) = if y_lo.is_finite() {
        (y_lo, y_hi)
    } else {
        (0.0, 1.0)
    };
    let heights: Vec<f64> = legends
        .iter()
        .map(|items| {
            svg::LABEL
                + 14.0
                + PLOT_H
                + LEGEND_DROP
                + LEGEND_ROW * legend_rows(plot_width, items) as f64
                + 18.0
        })
        .collect();
    let mut canvas = Canvas::new(svg::WIDTH, 0.0);
    let mut top = svg::heading(&mut canvas, left, title, &note(options));
    canvas.set_height(top + heights.iter().sum::<f64>());
    for (((caption, _), items), ((bands, _, _), height)) in
        panels.iter().zip(&legends).zip(drawn.iter().zip(&heights))
    {
        canvas.text(left, top + svg::LABEL, svg::LABEL, "start", "#222", caption);
        let plot_top = top + svg::LABEL + 14.0;
        let axes = Axes::new(
            (left, plot_top, plot_width, PLOT_H),
            (0.0, x_max),
            (y_lo, y_hi),
        );
        axes.draw(&mut canvas, "training episode", "episode return", true);
        draw_bands(&mut canvas, &axes, bands, items);
        legend(
            &mut canvas,
            left,
            plot_top + PLOT_H + LEGEND_DROP,
            plot_width,
            items,
        );
        top += height;
    }
    canvas.finish()
}
