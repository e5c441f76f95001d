//! Beyond the paper: what APPO's bandit did. A heat-strip per run of the clip bound it
//! pulled at each update, and each arm's final value estimate per group.

use super::svg::{
    self, Canvas, LEGEND_DROP, LEGEND_ROW, LegendItem, Scale, escape, group_items, heading, legend,
    legend_rows,
};

/// One APPO run's bandit history.
#[derive(Debug, Clone)]
pub struct BanditRun {
    /// The run's group (legend name).
    pub group: String,
    /// Its seed.
    pub seed: i64,
    /// The clip bound ε pulled at each update, in update order.
    pub pulled: Vec<f64>,
    /// The arm set's clip bounds, in arm order.
    pub clips: Vec<f64>,
    /// Each arm's value estimate after the last pull (`None`: never tried).
    pub final_values: Vec<Option<f64>>,
}

/// Viridis, sampled: dark for small clip bounds, yellow for large ones.
const VIRIDIS: [(f64, f64, f64); 6] = [
    (68.0, 1.0, 84.0),
    (65.0, 68.0, 135.0),
    (42.0, 120.0, 142.0),
    (34.0, 168.0, 132.0),
    (122.0, 209.0, 81.0),
    (253.0, 231.0, 37.0),
];

fn viridis(t: f64) -> String {
    let t = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f64;
    let i = (t.floor() as usize).min(VIRIDIS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(a.0, b.0),
        mix(a.1, b.1),
        mix(a.2, b.2)
    )
}

/// Every clip bound that occurs in `runs`, ascending.
fn clip_levels(runs: &[BanditRun]) -> Vec<f64> {
    let mut levels: Vec<f64> = runs
        .iter()
        .flat_map(|r| r.clips.iter().copied())
        .filter(|c| c.is_finite())
        .collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    levels
}

/// Runs up to which [`render_pulls`] draws a strip per run; beyond, a row per group.
pub const STRIPS_MAX: usize = 48;

/// Columns of the per-group figure: updates are binned down to this many.
const SHARE_BINS: usize = 100;

/// The heat-strip figure: one row per run, one column per update, coloured by ε. Beyond
/// [`STRIPS_MAX`] runs (a strip per run would be unreadable, and at 10,000 runs the SVG
/// too large to rasterise) it is [`render_pull_shares`] instead.
pub fn render_pulls(title: &str, runs: &[BanditRun]) -> String {
    if runs.len() > STRIPS_MAX {
        return render_pull_shares(title, runs);
    }
    let levels = clip_levels(runs);
    let level_colour = |clip: f64| {
        let rank = levels.iter().position(|&l| l == clip).unwrap_or(0);
        viridis(rank as f64 / (levels.len().max(2) - 1) as f64)
    };
    let row = svg::TICK + 7.0;
    let names: Vec<String> = runs
        .iter()
        .map(|run| format!("{} · seed {}", run.group, run.seed))
        .collect();
    let left = strip_left(names.iter().map(String::as_str));
    let plot_width = svg::WIDTH - left - 30.0;
    let updates = longest_history(runs);
    let items: Vec<LegendItem> = levels
        .iter()
        .map(|&l| LegendItem::swatch(level_colour(l), format!("ε = {l}")))
        .collect();
    let legend_height = LEGEND_ROW * legend_rows(plot_width, &items) as f64;
    let strip_height = row * runs.len() as f64;
    let mut canvas = Canvas::new(svg::WIDTH, 0.0);
    let top = heading(&mut canvas, svg::CHART_LEFT.min(left), title, "");
    canvas.set_height(top + strip_height + LEGEND_DROP + legend_height + 10.0);
    let cell = plot_width / updates as f64;
    for (r, (run, name)) in runs.iter().zip(&names).enumerate() {
        let y = top + r as f64 * row;
        canvas.text(left - 8.0, y + row * 0.72, svg::TICK, "end", "#222", name);
        // Runs of equal pulls become one rectangle: a run of 1000 updates stays small.
        let mut start = 0;
        while start < run.pulled.len() {
            let clip = run.pulled[start];
            let mut end = start + 1;
            while end < run.pulled.len() && run.pulled[end] == clip {
                end += 1;
            }
            canvas.raw(&format!(
                "<rect x=\"{:.2}\" y=\"{y:.1}\" width=\"{:.2}\" height=\"{:.1}\" fill=\"{}\"><title>updates {}–{}: ε = {}</title></rect>\n",
                left + start as f64 * cell,
                (end - start) as f64 * cell,
                row - 2.0,
                level_colour(clip),
                start,
                end - 1,
                escape(&clip.to_string())
            ));
            start = end;
        }
    }
    finish_strips(
        canvas,
        (left, top, plot_width, strip_height.max(row)),
        updates,
        "PPO update",
        &items,
    )
}

/// Where strips start: right of the widest of their row labels.
fn strip_left<'a>(names: impl Iterator<Item = &'a str>) -> f64 {
    let widest = names
        .map(|n| svg::text_width(n, svg::TICK))
        .fold(0.0, f64::max);
    (widest + 20.0).clamp(120.0, 420.0)
}

/// One row per group: at each stretch of updates (at most [`SHARE_BINS`] columns), the
/// share of its runs' pulls that went to each clip bound, stacked from the smallest ε at
/// the top. Its size depends on groups, columns and arms, not on runs.
pub fn render_pull_shares(title: &str, runs: &[BanditRun]) -> String {
    let levels = clip_levels(runs);
    let colours: Vec<String> = levels
        .iter()
        .enumerate()
        .map(|(rank, _)| viridis(rank as f64 / (levels.len().max(2) - 1) as f64))
        .collect();
    let groups = by_group(runs);
    let updates = longest_history(runs);
    let bins = updates.min(SHARE_BINS);
    let row = 60.0;
    let shares: Vec<String> = groups
        .iter()
        .map(|(_, members)| format!("{} runs, share of pulls", members.len()))
        .collect();
    let left = strip_left(
        groups
            .iter()
            .map(|(n, _)| *n)
            .chain(shares.iter().map(String::as_str)),
    );
    let plot_width = svg::WIDTH - left - 30.0;
    let items: Vec<LegendItem> = levels
        .iter()
        .zip(&colours)
        .map(|(l, c)| LegendItem::swatch(c.as_str(), format!("ε = {l}")))
        .collect();
    let legend_height = LEGEND_ROW * legend_rows(plot_width, &items) as f64;
    let strip_height = row * groups.len() as f64;
    let mut canvas = Canvas::new(svg::WIDTH, 0.0);
    let strips_top = heading(&mut canvas, svg::CHART_LEFT.min(left), title, "");
    canvas.set_height(strips_top + strip_height + LEGEND_DROP + legend_height + 10.0);
    let cell = plot_width / bins as f64;
    let mut counts = vec![0usize; levels.len()];
    for (g, ((name, members), share)) in groups.iter().zip(&shares).enumerate() {
        let top = strips_top + g as f64 * row;
        canvas.text(left - 8.0, top + row * 0.4, svg::TICK, "end", "#222", name);
        canvas.text(
            left - 8.0,
            top + row * 0.4 + svg::TICK + 4.0,
            svg::TICK,
            "end",
            "#555",
            share,
        );
        for bin in 0..bins {
            let (from, to) = (bin * updates / bins, (bin + 1) * updates / bins);
            counts.fill(0);
            for run in members {
                for &clip in run
                    .pulled
                    .get(from..to.min(run.pulled.len()))
                    .unwrap_or(&[])
                {
                    if let Some(level) = levels.iter().position(|&l| l == clip) {
                        counts[level] += 1;
                    }
                }
            }
            let total: usize = counts.iter().sum();
            if total == 0 {
                continue;
            }
            let mut y = top;
            for (level, &count) in counts.iter().enumerate().filter(|(_, c)| **c > 0) {
                let share = count as f64 / total as f64;
                let h = share * (row - 4.0);
                canvas.raw(&format!(
                    "<rect x=\"{:.2}\" y=\"{y:.2}\" width=\"{:.2}\" height=\"{h:.2}\" fill=\"{}\"><title>updates {}–{}: ε = {}, {:.0} % of pulls</title></rect>\n",
                    left + bin as f64 * cell,
                    cell,
                    colours[level],
                    from,
                    to - 1,
                    escape(&levels[level].to_string()),
                    100.0 * share
                ));
                y += h;
            }
        }
    }
    finish_strips(
        canvas,
        (left, strips_top, plot_width, strip_height.max(row)),
        updates,
        "PPO update (share of each group's pulls per clip bound)",
        &items,
    )
}

/// Updates of the longest run (at least 1, so an axis always has a width).
fn longest_history(runs: &[BanditRun]) -> usize {
    runs.iter()
        .map(|r| r.pulled.len())
        .max()
        .unwrap_or(0)
        .max(1)
}

/// The runs of each group, groups in order of first appearance.
fn by_group(runs: &[BanditRun]) -> Vec<(&str, Vec<&BanditRun>)> {
    let mut groups: Vec<(&str, Vec<&BanditRun>)> = Vec::new();
    for run in runs {
        match groups.iter_mut().find(|(g, _)| *g == run.group) {
            Some((_, members)) => members.push(run),
            None => groups.push((&run.group, vec![run])),
        }
    }
    groups
}

/// The update axis under the strips in `area` (x, y, width, height) — ticks and `label` —
/// then the clip bounds' legend, and the finished SVG.
fn finish_strips(
    mut canvas: Canvas,
    area: (f64, f64, f64, f64),
    updates: usize,
    label: &str,
    items: &[LegendItem],
) -> String {
    let (left, top, plot_width, height) = area;
    // The strips put update u at left + u·plot_width/updates: the axis must use that
    // exact domain, not one widened to round ticks (0–300 for 269 updates put every
    // label ~11 % too far right).
    let scale = Scale {
        domain: (0.0, updates as f64),
        range: (left, left + plot_width),
    };
    let bottom = top + height;
    for &v in &super::svg::nice_ticks(0.0, updates as f64, 8) {
        if v > updates as f64 {
            continue;
        }
        let x = scale.at(v);
        canvas.line((x, bottom), (x, bottom + 4.0), "#444", 1.0);
        canvas.text(
            x,
            bottom + 6.0 + svg::TICK,
            svg::TICK,
            "middle",
            "#444",
            &format!("{v:.0}"),
        );
    }
    canvas.text(
        left + plot_width / 2.0,
        bottom + svg::X_LABEL_DROP,
        svg::LABEL,
        "middle",
        "#222",
        label,
    );
    legend(&mut canvas, left, bottom + LEGEND_DROP, plot_width, items);
    canvas.finish()
}

/// Each group's final arm values against the arm's clip bound: a panel per group with a
/// scale of its own (one group's values can be a thousand times another's), each run's
/// value a dot and the mean over runs a bar across them; arms are points, not a line,
/// since no arm lies between two.
pub fn render_values(title: &str, runs: &[BanditRun]) -> String {
    const COLUMNS: usize = 2;
    const PANEL_H: f64 = 170.0;
    let groups = by_group(runs);
    // Per group, per arm: (clip, each run's final value).
    let values: Vec<Vec<(f64, Vec<f64>)>> = groups
        .iter()
        .map(|(_, members)| {
            let clips = &members[0].clips;
            clips
                .iter()
                .enumerate()
                .filter(|(_, clip)| clip.is_finite())
                .map(|(arm, &clip)| {
                    let per_run = members
                        .iter()
                        .filter(|m| m.clips == *clips)
                        .filter_map(|m| m.final_values.get(arm).copied().flatten())
                        .filter(|v| v.is_finite())
                        .collect();
                    (clip, per_run)
                })
                .collect()
        })
        .collect();
    let items = group_items(groups.iter().map(|(g, m)| (*g, m.len())));
    let gap = 110.0;
    let panel_w =
        (svg::WIDTH - svg::CHART_LEFT - 30.0 - gap * (COLUMNS - 1) as f64) / COLUMNS as f64;
    let rows = groups.len().div_ceil(COLUMNS).max(1);
    let row_h = svg::LABEL + 14.0 + PANEL_H + svg::X_LABEL_DROP + 14.0;
    let legend_height =
        LEGEND_ROW * legend_rows(svg::WIDTH - svg::CHART_LEFT - 30.0, &items) as f64;
    let mut canvas = Canvas::new(svg::WIDTH, 0.0);
    let top = heading(
        &mut canvas,
        svg::CHART_LEFT,
        title,
        "Dots: each run's final estimate; bar: their mean; each panel its own scale",
    );
    let legend_top = top + rows as f64 * row_h + 6.0;
    canvas.set_height(legend_top + legend_height + 10.0);
    for (g, ((name, _), arms)) in groups.iter().zip(&values).enumerate() {
        let (column, row) = (g % COLUMNS, g / COLUMNS);
        let left = svg::CHART_LEFT + column as f64 * (panel_w + gap);
        let panel_top = top + row as f64 * row_h;
        canvas.panel_label(left, panel_top, name);
        let all = arms.iter().flat_map(|(_, v)| v.iter().copied());
        let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        let x_hi = arms.iter().map(|a| a.0).fold(0.0, f64::max);
        let axes = svg::Axes::new(
            (left, panel_top + svg::LABEL + 14.0, panel_w, PANEL_H),
            (0.0, x_hi),
            (lo, hi),
        );
        axes.draw(
            &mut canvas,
            "clip bound ε",
            if column == 0 { "final value" } else { "" },
            true,
        );
        for (clip, per_run) in arms {
            let x = axes.x.at(*clip);
            for (k, &v) in per_run.iter().enumerate() {
                // Runs side by side, so equal values stay visible.
                let offset = if per_run.len() > 1 {
                    (k as f64 / (per_run.len() - 1) as f64 - 0.5) * 10.0
                } else {
                    0.0
                };
                canvas.circle((x + offset, axes.y.at(v)), 2.5, &items[g].colour);
            }
            if !per_run.is_empty() {
                let mean = per_run.iter().sum::<f64>() / per_run.len() as f64;
                let y = axes.y.at(mean);
                canvas.line((x - 9.0, y), (x + 9.0, y), "#111", 2.0);
            }
        }
    }
    legend(
        &mut canvas,
        svg::CHART_LEFT,
        legend_top,
        svg::WIDTH - svg::CHART_LEFT - 30.0,
        &items,
    );
    canvas.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn runs(count: usize, updates: usize) -> Vec<BanditRun> {
        let clips = vec![0.1, 0.2, 0.3];
        (0..count)
            .map(|i| BanditRun {
                group: format!("g{}", i % 3),
                seed: i as i64,
                // Group g0 pulls only 0.1 in its first half, then everything in turn.
                pulled: (0..updates)
                    .map(|u| {
                        if i % 3 == 0 && u < updates / 2 {
                            0.1
                        } else {
                            clips[(u + i) % 3]
                        }
                    })
                    .collect(),
                clips: clips.clone(),
                final_values: vec![Some(1.0), None, Some(2.0)],
            })
            .collect()
    }

    #[test]
    fn many_runs_become_one_row_per_group_of_bounded_size() {
        let few = render_pulls("t", &runs(STRIPS_MAX, 40));
        assert!(few.contains("seed 0"), "a strip per run up to STRIPS_MAX");
        let many = render_pulls("t", &runs(3000, 300));
        assert!(!many.contains("seed 0"));
        assert!(many.contains("1000 runs, share of pulls"));
        let rects = many.matches("<rect").count();
        // 3 groups x 100 columns x 3 arms at most, plus the canvas's own.
        assert!(rects <= 3 * SHARE_BINS * 3 + 5, "{rects} rects");
        // g0's first column is all ε = 0.1; a later one splits in thirds.
        assert!(many.contains("updates 0–2: ε = 0.1, 100 % of pulls"));
        assert!(many.contains("updates 297–299: ε = 0.1, 33 % of pulls"));
    }
}
