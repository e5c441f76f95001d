//! A small SVG writer for charts: a canvas, linear scales with round ticks, axes, legends.
//!
//! Text is set in DejaVu Sans, which farm-report's `plot::png` bundles, so a chart looks the same as
//! SVG in a browser and as PNG on a machine without fonts.

use std::fmt::Write;

/// The font family every figure asks for (bundled for PNG rendering).
pub const FONT_FAMILY: &str = "DejaVu Sans";

/// Line and fill colours for groups, in order: Okabe and Ito's palette, told apart under
/// the common colour-vision deficiencies (its black is left for text and its yellow,
/// too light on white, comes last). Group *i* also gets [`DASHES`]`[i]`, so no two
/// groups are told apart by colour alone.
pub const PALETTE: [&str; 7] = [
    "#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442",
];

/// Line styles for groups, in the palette's order (SVG `stroke-dasharray`; empty:
/// solid).
pub const DASHES: [&str; 7] = ["", "7 4", "2 3", "10 3 2 3", "4 2", "12 4", "1 2"];

/// Groups that keep one palette slot in every figure and on the report page, whichever
/// other groups they are drawn with: a reader learns "SAC is green" once.
pub const FIXED_SLOTS: [(&str, usize); 5] = [
    ("APPO", 0),
    ("PPO", 1),
    ("SAC", 2),
    ("APPO, random clip", 3),
    ("APPO as written", 4),
];

/// Each group's palette slot, by its label: a label of [`FIXED_SLOTS`] has its own; the
/// others take the free slots in order (after the palette, slots go on, and
/// [`colour`]/[`dash`] wrap).
pub fn slots<'a>(labels: impl IntoIterator<Item = &'a str>) -> Vec<usize> {
    let labels: Vec<&str> = labels.into_iter().collect();
    let fixed = |label: &str| {
        FIXED_SLOTS
            .iter()
            .find(|(name, _)| *name == label)
            .map(|&(_, slot)| slot)
    };
    let mut taken: Vec<usize> = labels.iter().filter_map(|l| fixed(l)).collect();
    labels
        .iter()
        .map(|label| {
            fixed(label).unwrap_or_else(|| {
                let free = (0..).find(|s| !taken.contains(s)).expect("a free slot");
                taken.push(free);
                free
            })
        })
        .collect()
}

/// The colour of palette slot `index`.
pub fn colour(index: usize) -> &'static str {
    PALETTE[index % PALETTE.len()]
}

/// The line style of palette slot `index` (after the palette wraps, the style shifts, so
/// group 7 does not look like group 0).
pub fn dash(index: usize) -> &'static str {
    DASHES[(index + index / PALETTE.len()) % DASHES.len()]
}

/// Text sizes in canvas pixels. Figures are [`WIDTH`] px wide and meant to be printed
/// two columns wide (7 in, `plot::print_width`), where 8 pt is 14.3 px.
pub const TICK: f64 = 15.0;
/// Axis labels.
pub const LABEL: f64 = 16.0;
/// Legend entries.
pub const LEGEND: f64 = 15.0;
/// A figure's title.
pub const TITLE: f64 = 19.0;
/// The line under a title that says how to read the figure.
pub const NOTE: f64 = 15.0;

/// The width of every figure's canvas.
pub const WIDTH: f64 = 900.0;

/// About how wide `text` is at `size` in DejaVu Sans: its advances average under 0.6 em,
/// and the estimate errs wide.
pub fn text_width(text: &str, size: f64) -> f64 {
    0.62 * size * text.chars().count() as f64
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

    /// Sets the height, for a canvas sized after its content is laid out.
    pub fn set_height(&mut self, height: f64) {
        self.height = height;
    }

    /// Appends what was drawn on `inner` as a group moved to (x, y): a panel drawn in its
    /// own coordinates.
    pub fn place(&mut self, x: f64, y: f64, inner: Canvas) {
        let _ = writeln!(self.body, r#"<g transform="translate({x:.1} {y:.1})">"#);
        self.body.push_str(&inner.body);
        self.body.push_str("</g>\n");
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

    /// A panel's title: label-sized, dark, left-aligned, its baseline a label's height
    /// below the panel's `top`.
    pub fn panel_label(&mut self, x: f64, top: f64, text: &str) {
        self.text(x, top + LABEL, LABEL, "start", "#222", text);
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
        self.dashed_polyline(points, stroke, width, "");
    }

    /// An open line through `points`, dashed by `dash` (SVG `stroke-dasharray`; empty:
    /// solid).
    pub fn dashed_polyline(&mut self, points: &[(f64, f64)], stroke: &str, width: f64, dash: &str) {
        let dash = if dash.is_empty() {
            String::new()
        } else {
            format!(r#" stroke-dasharray="{dash}""#)
        };
        let _ = writeln!(
            self.body,
            r#"<polyline points="{}" fill="none" stroke="{stroke}" stroke-width="{width}" stroke-linejoin="round"{dash}/>"#,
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
    // Of the round steps that give at most `count` + 3 intervals, the one whose ticks
    // waste the least room beyond the data (−1050…2100 by 500s is −1500…2500; by 1000s
    // it was −2000…3000, a third of the axis empty); of equal ones, the one nearest
    // `count` intervals.
    let span = |step: f64| ((hi / step).ceil() - (lo / step).floor()) * step;
    let off_count = |step: f64| (span(step) / step - count as f64).abs();
    let step = [0.5, 1.0, 2.0, 2.5, 5.0, 10.0, 20.0]
        .iter()
        .map(|m| m * magnitude)
        .filter(|&s| span(s) / s <= (count + 3) as f64 + 1e-9)
        .min_by(|a, b| {
            let wider = span(*a).total_cmp(&span(*b));
            // Spans a rounding apart are equal.
            let wider = if (span(*a) - span(*b)).abs() <= 1e-9 * span(*a).abs().max(1.0) {
                std::cmp::Ordering::Equal
            } else {
                wider
            };
            wider.then(off_count(*a).total_cmp(&off_count(*b)))
        })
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
        // As many x ticks as labels like "0.25 M" fit side by side, with room between.
        let x_ticks = nice_ticks(x.0, x.1, ((width / 100.0) as usize).clamp(2, 6));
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

    /// The room left of the plotting area that its y tick labels and axis label take.
    pub fn left_room(&self) -> f64 {
        14.0 + self.widest_y_tick() + LABEL + 4.0
    }

    fn widest_y_tick(&self) -> f64 {
        let step = tick_step(&self.y_ticks);
        self.y_ticks
            .iter()
            .map(|&v| text_width(&tick_label(v, step), TICK))
            .fold(0.0, f64::max)
    }

    /// Grid, ticks, tick labels and axis labels; `x_labels` false leaves the x ticks
    /// unlabelled (bar charts label their bars instead). The x label's baseline is
    /// [`X_LABEL_DROP`] below the area, the y label left of the widest tick label.
    pub fn draw(&self, canvas: &mut Canvas, x_label: &str, y_label: &str, x_labels: bool) {
        let (left, top, width, height) = self.area;
        let bottom = top + height;
        for &v in &self.y_ticks {
            let y = self.y.at(v);
            canvas.line((left, y), (left + width, y), "#e6e6e6", 1.0);
            canvas.text(
                left - 8.0,
                y + 0.35 * TICK,
                TICK,
                "end",
                "#444",
                &tick_label(v, tick_step(&self.y_ticks)),
            );
        }
        if x_labels {
            for &v in &self.x_ticks {
                let x = self.x.at(v);
                canvas.line((x, bottom), (x, bottom + 4.0), "#444", 1.0);
                canvas.text(
                    x,
                    bottom + 6.0 + TICK,
                    TICK,
                    "middle",
                    "#444",
                    &tick_label(v, tick_step(&self.x_ticks)),
                );
            }
        }
        canvas.line((left, bottom), (left + width, bottom), "#444", 1.0);
        canvas.line((left, top), (left, bottom), "#444", 1.0);
        if !x_label.is_empty() {
            canvas.text(
                left + width / 2.0,
                bottom + X_LABEL_DROP,
                LABEL,
                "middle",
                "#222",
                x_label,
            );
        }
        if !y_label.is_empty() {
            // Rotated, the glyphs sit left of the baseline (ascent) and a little right of
            // it (descent): the baseline goes a descent's depth left of the tick labels.
            let x = left - 14.0 - self.widest_y_tick() - 0.25 * LABEL;
            canvas.vertical_text(x, top + height / 2.0, LABEL, y_label);
        }
    }
}

/// How far below a plotting area its x-axis label's baseline is.
pub const X_LABEL_DROP: f64 = 2.0 * TICK + 18.0;

/// How far below a plotting area a legend under it starts.
pub const LEGEND_DROP: f64 = X_LABEL_DROP + 16.0;

fn tick_step(ticks: &[f64]) -> f64 {
    if ticks.len() > 1 {
        ticks[1] - ticks[0]
    } else {
        1.0
    }
}

/// One legend entry.
#[derive(Debug, Clone, PartialEq)]
pub struct LegendItem {
    /// The group's colour.
    pub colour: String,
    /// Its line style (SVG dash array), or `None` for a filled swatch (bars, areas).
    pub dash: Option<&'static str>,
    /// What the legend says.
    pub label: String,
}

impl LegendItem {
    /// A filled swatch of `colour`.
    pub fn swatch(colour: impl Into<String>, label: impl Into<String>) -> LegendItem {
        LegendItem {
            colour: colour.into(),
            dash: None,
            label: label.into(),
        }
    }
}

/// A legend row's height.
pub const LEGEND_ROW: f64 = LEGEND + 9.0;

/// Legend entries in rows under a chart, starting at (x, y) (the top of the first row);
/// returns the height used. Labels wrap to the next row when `width` is reached. A line
/// entry shows a stretch of the line in its colour and dash, so the legend tells groups
/// apart as the lines do.
pub fn legend(canvas: &mut Canvas, x: f64, y: f64, width: f64, items: &[LegendItem]) -> f64 {
    let (mut cx, mut cy) = (x, y);
    for LegendItem {
        colour,
        dash,
        label,
    } in items
    {
        let item_width = 34.0 + text_width(label, LEGEND) + 20.0;
        if cx > x && cx + item_width > x + width {
            cx = x;
            cy += LEGEND_ROW;
        }
        let middle = cy + 0.45 * LEGEND;
        match dash {
            Some(dash) => {
                canvas.dashed_polyline(&[(cx, middle), (cx + 28.0, middle)], colour, 2.5, dash)
            }
            None => canvas.rect(cx, middle - 6.0, 28.0, 12.0, colour),
        }
        canvas.text(cx + 34.0, cy + 0.8 * LEGEND, LEGEND, "start", "#222", label);
        cx += item_width;
    }
    cy + LEGEND_ROW - y
}

/// Rows a legend of `items` needs at `width` (to size a canvas before drawing).
pub fn legend_rows(width: f64, items: &[LegendItem]) -> usize {
    let mut scratch = Canvas::new(0.0, 0.0);
    (legend(&mut scratch, 0.0, 0.0, width, items) / LEGEND_ROW).round() as usize
}

/// Legend entries for groups in palette order, drawn as lines: "label (n seeds)".
pub fn group_items<'a>(groups: impl IntoIterator<Item = (&'a str, usize)>) -> Vec<LegendItem> {
    let groups: Vec<(&str, usize)> = groups.into_iter().collect();
    let slots = slots(groups.iter().map(|g| g.0));
    groups
        .iter()
        .zip(slots)
        .map(|(&(label, seeds), slot)| LegendItem {
            colour: colour(slot).into(),
            dash: Some(dash(slot)),
            label: seeds_label(label, seeds),
        })
        .collect()
}

/// Legend entries for groups in palette order, drawn as filled swatches (bars).
pub fn group_swatches<'a>(groups: impl IntoIterator<Item = (&'a str, usize)>) -> Vec<LegendItem> {
    let groups: Vec<(&str, usize)> = groups.into_iter().collect();
    let slots = slots(groups.iter().map(|g| g.0));
    groups
        .iter()
        .zip(slots)
        .map(|(&(label, seeds), slot)| LegendItem::swatch(colour(slot), seeds_label(label, seeds)))
        .collect()
}

/// "label (n seeds)", "label (1 seed)".
pub fn seeds_label(label: &str, seeds: usize) -> String {
    let noun = if seeds == 1 { "seed" } else { "seeds" };
    format!("{label} ({seeds} {noun})")
}

/// A titled chart with one plotting area and a legend under it, [`WIDTH`] px wide.
pub struct Chart {
    /// The canvas, title and axes drawn.
    pub canvas: Canvas,
    /// The plotting area.
    pub axes: Axes,
    items: Vec<LegendItem>,
    legend_top: f64,
}

/// Left of a chart's plotting area: room for tick labels and the y label.
pub const CHART_LEFT: f64 = 100.0;

/// A title and, if `note` is not empty, a line under it; returns where the content
/// below may start.
pub fn heading(canvas: &mut Canvas, left: f64, title: &str, note: &str) -> f64 {
    canvas.text(left, 10.0 + TITLE, TITLE, "start", "#111", title);
    if note.is_empty() {
        return 22.0 + TITLE + 12.0;
    }
    canvas.text(left, 18.0 + TITLE + NOTE, NOTE, "start", "#444", note);
    22.0 + TITLE + NOTE + 20.0
}

impl Chart {
    /// The legend's entries, one per group in order: each group's colour and line style.
    pub fn legend_items(&self) -> &[LegendItem] {
        &self.items
    }

    /// A chart of data ranges `x` and `y`, `plot_height` px tall, with axis labels, a
    /// title and a note under it that says how to read it (empty: none).
    pub fn new(
        (title, note): (&str, &str),
        plot_height: f64,
        (x, y): ((f64, f64), (f64, f64)),
        (x_label, y_label): (&str, &str),
        items: Vec<LegendItem>,
    ) -> Chart {
        let plot_width = WIDTH - CHART_LEFT - 30.0;
        let legend_height = LEGEND_ROW * legend_rows(plot_width, &items) as f64;
        let mut canvas = Canvas::new(WIDTH, 0.0);
        let top = heading(&mut canvas, CHART_LEFT, title, note);
        canvas.set_height(top + plot_height + LEGEND_DROP + legend_height + 10.0);
        let axes = Axes::new((CHART_LEFT, top, plot_width, plot_height), x, y);
        axes.draw(&mut canvas, x_label, y_label, true);
        Chart {
            canvas,
            axes,
            items,
            legend_top: top + plot_height + LEGEND_DROP,
        }
    }

    /// The document, legend drawn.
    pub fn finish(mut self) -> String {
        let width = self.axes.area.2;
        legend(
            &mut self.canvas,
            CHART_LEFT,
            self.legend_top,
            width,
            &self.items,
        );
        self.canvas.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::{colour, dash, group_items, slots, tick_label};

    #[test]
    fn the_named_groups_keep_their_colour_whatever_they_are_drawn_with() {
        assert_eq!(slots(["APPO", "PPO", "SAC"]), vec![0, 1, 2]);
        assert_eq!(slots(["PPO", "SAC"]), vec![1, 2]);
        // Other labels take the free slots in order, around the fixed ones.
        assert_eq!(
            slots(["SAC", "APPO, 9 arms", "APPO", "APPO, 12 arms"]),
            vec![2, 1, 0, 3]
        );
        let items = group_items([("SAC", 5), ("PPO", 5)]);
        assert_eq!(items[0].colour, colour(2));
        assert_eq!(items[1].dash, Some(dash(1)));
    }

    /// CIELAB (D65) of an sRGB colour seen through a colour-vision-deficiency matrix (Machado,
    /// Oliveira & Fernandes 2009, severity 1, applied in linear RGB).
    fn seen(hex: &str, deficiency: &[[f64; 3]; 3]) -> [f64; 3] {
        use farm_sim::math::powf;
        let channel = |i: usize| {
            let c = u8::from_str_radix(&hex[1 + 2 * i..3 + 2 * i], 16).unwrap() as f64 / 255.0;
            if c <= 0.04045 {
                c / 12.92
            } else {
                powf((c + 0.055) / 1.055, 2.4)
            }
        };
        let linear = [channel(0), channel(1), channel(2)];
        let [r, g, b] = std::array::from_fn(|i| {
            (0..3)
                .map(|j| deficiency[i][j] * linear[j])
                .sum::<f64>()
                .clamp(0.0, 1.0)
        });
        let xyz = [
            (0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047,
            0.2126 * r + 0.7152 * g + 0.0722 * b,
            (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883,
        ];
        let f = |t: f64| {
            if t > 0.008856 {
                powf(t, 1.0 / 3.0)
            } else {
                7.787 * t + 16.0 / 116.0
            }
        };
        let [fx, fy, fz] = xyz.map(f);
        [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
    }

    #[test]
    fn the_palette_stays_apart_under_colour_blindness() {
        const DEFICIENCIES: [(&str, [[f64; 3]; 3]); 4] = [
            (
                "normal vision",
                [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            ),
            (
                "deuteranopia",
                [
                    [0.367322, 0.860646, -0.227968],
                    [0.280085, 0.672501, 0.047413],
                    [-0.011820, 0.042940, 0.968881],
                ],
            ),
            (
                "protanopia",
                [
                    [0.152286, 1.052583, -0.204868],
                    [0.114503, 0.786281, 0.099216],
                    [-0.003882, -0.048116, 1.051998],
                ],
            ),
            (
                "tritanopia",
                [
                    [1.255528, -0.076749, -0.178779],
                    [-0.078411, 0.930809, 0.147602],
                    [0.004733, 0.691367, 0.303900],
                ],
            ),
        ];
        // ΔE76 ≥ 15 between every two palette colours, under every simulation (the
        // Okabe–Ito palette gives 16.1 at its closest, tritanopia's green and sky blue;
        // deuteranopia's closest is 17.0). Lines differ by dash as well (DASHES).
        for (name, deficiency) in DEFICIENCIES {
            for (i, a) in super::PALETTE.iter().enumerate() {
                for b in &super::PALETTE[i + 1..] {
                    let (x, y) = (seen(a, &deficiency), seen(b, &deficiency));
                    let distance = (0..3).map(|k| (x[k] - y[k]).powi(2)).sum::<f64>().sqrt();
                    assert!(
                        distance >= 15.0,
                        "{name}: {a} and {b} are ΔE {distance:.1} apart"
                    );
                }
            }
        }
        let dashes: std::collections::BTreeSet<&str> = super::DASHES.iter().copied().collect();
        assert_eq!(
            dashes.len(),
            super::DASHES.len(),
            "every slot has its own dash"
        );
    }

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
