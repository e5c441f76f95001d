//! Beyond the paper: what APPO's bandit did. A heat-strip per run of the clip bound it
//! pulled at each update, and each arm's final value estimate per group.

use super::svg::{Canvas, Chart, Scale, colour, escape, group_items, legend, legend_rows};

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
    let (left, width, row) = (230.0, 1000.0, 18.0);
    let updates = longest_history(runs);
    let colours: Vec<String> = levels.iter().map(|&l| level_colour(l)).collect();
    let items: Vec<(&str, String)> = levels
        .iter()
        .zip(&colours)
        .map(|(l, c)| (c.as_str(), format!("ε = {l}")))
        .collect();
    let legend_height = 20.0 * legend_rows(width - 40.0, &items) as f64;
    let strip_height = row * runs.len() as f64;
    let height = 50.0 + strip_height + 50.0 + legend_height + 10.0;
    let mut canvas = Canvas::new(left + width - 40.0 + 30.0, height);
    canvas.text(left, 30.0, 17.0, "start", "#111", title);
    let plot_width = width - 40.0;
    let cell = plot_width / updates as f64;
    for (r, run) in runs.iter().enumerate() {
        let y = 50.0 + r as f64 * row;
        canvas.text(
            left - 8.0,
            y + row * 0.7,
            11.0,
            "end",
            "#222",
            &format!("{} · seed {}", run.group, run.seed),
        );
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
        (left, 50.0, plot_width, strip_height.max(row)),
        updates,
        "PPO update (clip bound pulled by the bandit)",
        &items,
    )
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
    let (left, width, row) = (230.0, 1000.0, 60.0);
    let plot_width = width - 40.0;
    let items: Vec<(&str, String)> = levels
        .iter()
        .zip(&colours)
        .map(|(l, c)| (c.as_str(), format!("ε = {l}")))
        .collect();
    let legend_height = 20.0 * legend_rows(plot_width, &items) as f64;
    let strip_height = row * groups.len() as f64;
    let height = 50.0 + strip_height + 50.0 + legend_height + 10.0;
    let mut canvas = Canvas::new(left + width - 40.0 + 30.0, height);
    canvas.text(left, 30.0, 17.0, "start", "#111", title);
    let cell = plot_width / bins as f64;
    let mut counts = vec![0usize; levels.len()];
    for (g, (name, members)) in groups.iter().enumerate() {
        let top = 50.0 + g as f64 * row;
        canvas.text(left - 8.0, top + row * 0.45, 11.0, "end", "#222", name);
        canvas.text(
            left - 8.0,
            top + row * 0.45 + 14.0,
            11.0,
            "end",
            "#555",
            &format!("{} runs, share of pulls", members.len()),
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
        (left, 50.0, plot_width, strip_height.max(row)),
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
    items: &[(&str, String)],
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
        canvas.text(x, bottom + 16.0, 11.0, "middle", "#444", &format!("{v:.0}"));
    }
    canvas.text(
        left + plot_width / 2.0,
        bottom + 34.0,
        13.0,
        "middle",
        "#222",
        label,
    );
    legend(&mut canvas, left, bottom + 46.0, plot_width, items);
    canvas.finish()
}

/// Each group's final arm values (mean over its runs) against the arm's clip bound.
pub fn render_values(title: &str, runs: &[BanditRun]) -> String {
    let groups = by_group(runs);
    let lines: Vec<Vec<(f64, f64)>> = groups
        .iter()
        .map(|(_, members)| {
            let clips = &members[0].clips;
            clips
                .iter()
                .enumerate()
                .filter(|(_, clip)| clip.is_finite())
                .filter_map(|(arm, &clip)| {
                    let values: Vec<f64> = members
                        .iter()
                        .filter(|m| m.clips == *clips)
                        .filter_map(|m| m.final_values.get(arm).copied().flatten())
                        .collect();
                    (!values.is_empty())
                        .then(|| (clip, values.iter().sum::<f64>() / values.len() as f64))
                })
                .collect()
        })
        .collect();
    let points = lines.iter().flatten();
    let (x_hi, y_lo, y_hi) = points.fold(
        (0.0f64, f64::INFINITY, f64::NEG_INFINITY),
        |(x, lo, hi), p| (x.max(p.0), lo.min(p.1), hi.max(p.1)),
    );
    let mut chart = Chart::new(
        title,
        380.0,
        ((0.0, x_hi), (y_lo, y_hi)),
        (
            "clip bound ε of the arm",
            "final value estimate (mean over seeds)",
        ),
        group_items(groups.iter().map(|(g, m)| (*g, m.len()))),
    );
    let (canvas, axes) = (&mut chart.canvas, &chart.axes);
    for (i, line) in lines.iter().enumerate() {
        let pixels: Vec<(f64, f64)> = line.iter().map(|p| axes.at(p.0, p.1)).collect();
        canvas.polyline(&pixels, colour(i), 2.0);
        for &p in &pixels {
            canvas.circle(p, 4.0, colour(i));
        }
    }
    chart.finish()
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
