//! A small SVG writer for charts: a canvas, linear scales with round ticks, axes, legends.
//!
//! Text is set in DejaVu Sans, which farm-report's `plot::png` bundles, so a chart looks the same as
//! SVG in a browser and as PNG on a machine without fonts.

use std::fmt::Write;

/// The font family every figure asks for (bundled for PNG rendering).
pub const FONT_FAMILY: &str = "DejaVu Sans";

/// Line and fill colours for groups, in order (Tableau 10: distinct in print and for the
/// common colour-vision deficiencies).
pub const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

/// The colour of the `index`-th group.
pub fn colour(index: usize) -> &'static str {
    PALETTE[index % PALETTE.len()]
}

/// An SVG document being drawn; coordinates in pixels, y down.
pub struct Canvas {
    width: f64,
    height: f64,
    body: String,
}

impl Canvas {
    /// An empty white canvas.
    pub fn new(width: f64, height: f64) -> Canvas {
        Canvas {
            width,
            height,
            body: String::new(),
        }
    }

    /// Appends raw SVG elements.
    pub fn raw(&mut self, elements: &str) {
        self.body.push_str(elements);
    }

    /// Text at (x, y) (the baseline), anchored `start`, `middle` or `end`.
    pub fn text(&mut self, x: f64, y: f64, size: f64, anchor: &str, fill: &str, text: &str) {
        let _ = writeln!(
            self.body,
            r#"<text x="{x:.1}" y="{y:.1}" font-size="{size}" text-anchor="{anchor}" fill="{fill}">{}</text>"#,
            escape(text)
        );
    }

    /// Text turned 90° counter-clockwise about (x, y), for a y-axis label.
    pub fn vertical_text(&mut self, x: f64, y: f64, size: f64, text: &str) {
        let _ = writeln!(
            self.body,
            r##"<text x="{x:.1}" y="{y:.1}" font-size="{size}" text-anchor="middle" fill="#222" transform="rotate(-90 {x:.1} {y:.1})">{}</text>"##,
            escape(text)
        );
    }

    /// A straight line.
    pub fn line(&mut self, from: (f64, f64), to: (f64, f64), stroke: &str, width: f64) {
        let _ = writeln!(
            self.body,
            r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{stroke}" stroke-width="{width}"/>"#,
            from.0, from.1, to.0, to.1
        );
    }

    /// A filled rectangle.
    pub fn rect(&mut self, x: f64, y: f64, width: f64, height: f64, fill: &str) {
        let _ = writeln!(
            self.body,
            r#"<rect x="{x:.1}" y="{y:.1}" width="{width:.1}" height="{height:.1}" fill="{fill}"/>"#
        );
    }

    /// A dot.
    pub fn circle(&mut self, center: (f64, f64), radius: f64, fill: &str) {
        let _ = writeln!(
            self.body,
            r#"<circle cx="{:.1}" cy="{:.1}" r="{radius}" fill="{fill}"/>"#,
            center.0, center.1
        );
    }

    /// An open line through `points`.
    pub fn polyline(&mut self, points: &[(f64, f64)], stroke: &str, width: f64) {
        let _ = writeln!(
            self.body,
            r#"<polyline points="{}" fill="none" stroke="{stroke}" stroke-width="{width}" stroke-linejoin="round"/>"#,
            point_list(points)
        );
    }

    /// A closed, translucent area.
    pub fn polygon(&mut self, points: &[(f64, f64)], fill: &str, opacity: f64) {
        let _ = writeln!(
            self.body,
            r#"<polygon points="{}" fill="{fill}" fill-opacity="{opacity}" stroke="none"/>"#,
            point_list(points)
        );
    }

    /// The finished document.
    pub fn finish(self) -> String {
        let (w, h) = (self.width, self.height);
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" viewBox=\"0 0 {w:.0} {h:.0}\" font-family=\"{FONT_FAMILY}, sans-serif\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n{}</svg>\n",
            self.body
        )
    }
}

fn point_list(points: &[(f64, f64)]) -> String {
    let mut list = String::with_capacity(points.len() * 12);
    for (i, (x, y)) in points.iter().enumerate() {
        if i > 0 {
            list.push(' ');
        }
        let _ = write!(list, "{x:.1},{y:.1}");
    }
    list
}

/// Escapes text for SVG and HTML.
pub fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A linear map from data values to pixels.
#[derive(Debug, Clone, Copy)]
pub struct Scale {
    /// Data interval.
    pub domain: (f64, f64),
    /// Pixel interval (may be reversed, as for y).
    pub range: (f64, f64),
}

impl Scale {
    /// The pixel position of `value`.
    pub fn at(&self, value: f64) -> f64 {
        let (d0, d1) = self.domain;
        let (r0, r1) = self.range;
        let span = if d1 > d0 { d1 - d0 } else { 1.0 };
        r0 + (value - d0) / span * (r1 - r0)
    }
}

/// Round tick values covering [lo, hi], about `count` of them, at 1, 2, 2.5 or 5 × 10^k
/// steps.
/// The first and last tick enclose the data, so they can serve as the axis ends.
pub fn nice_ticks(lo: f64, hi: f64, count: usize) -> Vec<f64> {
    let (lo, hi) = if !(lo.is_finite() && hi.is_finite()) {
        (0.0, 1.0)
    } else if hi - lo < 1e-12 {
        let pad = if lo.abs() > 1e-12 {
            lo.abs() * 0.1
        } else {
            1.0
        };
        (lo - pad, hi + pad)
    } else {
        (lo, hi)
    };
    let rough = (hi - lo) / count.max(1) as f64;
    let magnitude = crate::math::powf(10f64, crate::math::log10(rough).floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * magnitude)
        .find(|s| *s >= rough)
        .unwrap_or(10.0 * magnitude);
    let first = (lo / step).floor() as i64;
    let last = (hi / step).ceil() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A tick label without float noise: as many decimals as the step needs, in millions
/// ("1.5 M") or thousands ("20 k") when the step is that large (a variance axis printed
/// 1000000 and ran into its axis label).
pub fn tick_label(value: f64, step: f64) -> String {
    let (unit, suffix) = if step >= 1e5 {
        (1e6, " M")
    } else if step >= 5e3 {
        (1e3, " k")
    } else {
        (1.0, "")
    };
    let (value, step) = (value / unit, step / unit);
    // The fewest decimals that write the step exactly (0.25 needs two).
    let decimals = (0..10)
        .find(|&d| {
            let scaled = step * 10f64.powi(d as i32);
            (scaled - scaled.round()).abs() < 1e-6 * scaled.abs().max(1.0)
        })
        .unwrap_or(10);
    let text = format!("{value:.decimals$}");
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        "0".into()
    } else {
        format!("{text}{suffix}")
    }
}

/// A plotting area on a canvas with its two scales.
#[derive(Debug, Clone)]
pub struct Axes {
    /// Left, top, width, height of the area in pixels.
    pub area: (f64, f64, f64, f64),
    /// Horizontal scale.
    pub x: Scale,
    /// Vertical scale.
    pub y: Scale,
    x_ticks: Vec<f64>,
    y_ticks: Vec<f64>,
}

impl Axes {
    /// An area at `area` showing `x` and `y` data ranges, widened to round ticks.
    pub fn new(area: (f64, f64, f64, f64), x: (f64, f64), y: (f64, f64)) -> Axes {
        let (left, top, width, height) = area;
        let x_ticks = nice_ticks(x.0, x.1, 6);
        let y_ticks = nice_ticks(y.0, y.1, 5);
        let end = |t: &[f64]| (t[0], t[t.len() - 1]);
        Axes {
            area,
            x: Scale {
                domain: end(&x_ticks),
                range: (left, left + width),
            },
            y: Scale {
                domain: end(&y_ticks),
                range: (top + height, top),
            },
            x_ticks,
            y_ticks,
        }
    }

    /// The pixel position of a data point.
    pub fn at(&self, x: f64, y: f64) -> (f64, f64) {
        (self.x.at(x), self.y.at(y))
    }

    /// Grid, ticks, tick labels and axis labels; `x_labels` false leaves the x ticks
    /// unlabelled (bar charts label their bars instead).
    pub fn draw(&self, canvas: &mut Canvas, x_label: &str, y_label: &str, x_labels: bool) {
        let (left, top, width, height) = self.area;
        let bottom = top + height;
        let step = |t: &[f64]| if t.len() > 1 { t[1] - t[0] } else { 1.0 };
        for &v in &self.y_ticks {
            let y = self.y.at(v);
            canvas.line((left, y), (left + width, y), "#e6e6e6", 1.0);
            canvas.text(
                left - 6.0,
                y + 4.0,
                11.0,
                "end",
                "#444",
                &tick_label(v, step(&self.y_ticks)),
            );
        }
        if x_labels {
            for &v in &self.x_ticks {
                let x = self.x.at(v);
                canvas.line((x, bottom), (x, bottom + 4.0), "#444", 1.0);
                canvas.text(
                    x,
                    bottom + 17.0,
                    11.0,
                    "middle",
                    "#444",
                    &tick_label(v, step(&self.x_ticks)),
                );
            }
        }
        canvas.line((left, bottom), (left + width, bottom), "#444", 1.0);
        canvas.line((left, top), (left, bottom), "#444", 1.0);
        canvas.text(
            left + width / 2.0,
            bottom + 36.0,
            13.0,
            "middle",
            "#222",
            x_label,
        );
        canvas.vertical_text(left - 52.0, top + height / 2.0, 13.0, y_label);
    }
}

/// Legend entries (colour, label) in rows under a chart, starting at (x, y); returns the
/// height used. Labels wrap to the next row when `width` is reached.
pub fn legend(canvas: &mut Canvas, x: f64, y: f64, width: f64, items: &[(&str, String)]) -> f64 {
    const ROW: f64 = 20.0;
    let (mut cx, mut cy) = (x, y);
    for (colour, label) in items {
        // DejaVu Sans at 12 px averages about 7 px per character.
        let item_width = 24.0 + 7.0 * label.chars().count() as f64 + 18.0;
        if cx > x && cx + item_width > x + width {
            cx = x;
            cy += ROW;
        }
        canvas.rect(cx, cy, 16.0, 10.0, colour);
        canvas.text(cx + 22.0, cy + 10.0, 12.0, "start", "#222", label);
        cx += item_width;
    }
    cy + ROW - y
}

/// Rows a legend of `items` needs at `width` (to size a canvas before drawing).
pub fn legend_rows(width: f64, items: &[(&str, String)]) -> usize {
    let mut scratch = Canvas::new(0.0, 0.0);
    (legend(&mut scratch, 0.0, 0.0, width, items) / 20.0).round() as usize
}

/// Legend entries for groups in palette order: "label (n seeds)".
pub fn group_items<'a>(
    groups: impl IntoIterator<Item = (&'a str, usize)>,
) -> Vec<(&'static str, String)> {
    groups
        .into_iter()
        .enumerate()
        .map(|(i, (label, seeds))| (colour(i), format!("{label} ({seeds} seeds)")))
        .collect()
}

/// A titled chart with one plotting area and a legend under it, 900 px wide.
pub struct Chart {
    /// The canvas, title and axes drawn.
    pub canvas: Canvas,
    /// The plotting area.
    pub axes: Axes,
    items: Vec<(&'static str, String)>,
    legend_top: f64,
}

impl Chart {
    /// A chart of data ranges `x` and `y`, `plot_height` px tall, with axis labels.
    pub fn new(
        title: &str,
        plot_height: f64,
        (x, y): ((f64, f64), (f64, f64)),
        (x_label, y_label): (&str, &str),
        items: Vec<(&'static str, String)>,
    ) -> Chart {
        const WIDTH: f64 = 900.0;
        let legend_height = 20.0 * legend_rows(WIDTH - 120.0, &items) as f64;
        let mut canvas = Canvas::new(WIDTH, 50.0 + plot_height + 60.0 + legend_height + 10.0);
        canvas.text(80.0, 30.0, 17.0, "start", "#111", title);
        let axes = Axes::new((80.0, 50.0, WIDTH - 120.0, plot_height), x, y);
        axes.draw(&mut canvas, x_label, y_label, true);
        Chart {
            canvas,
            axes,
            items,
            legend_top: 50.0 + plot_height + 56.0,
        }
    }

    /// The document, legend drawn.
    pub fn finish(mut self) -> String {
        let width = self.canvas.width - 120.0;
        legend(&mut self.canvas, 80.0, self.legend_top, width, &self.items);
        self.canvas.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::tick_label;

    #[test]
    fn large_ticks_are_written_in_thousands_or_millions() {
        assert_eq!(tick_label(1_000_000.0, 500_000.0), "1.0 M");
        assert_eq!(tick_label(1_500_000.0, 500_000.0), "1.5 M");
        assert_eq!(tick_label(2_000_000.0, 1_000_000.0), "2 M");
        assert_eq!(tick_label(20_000.0, 10_000.0), "20 k");
        assert_eq!(tick_label(1500.0, 500.0), "1500");
        assert_eq!(tick_label(0.25, 0.25), "0.25");
        assert_eq!(tick_label(0.0, 500_000.0), "0");
    }
}
