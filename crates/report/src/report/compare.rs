//! Paired comparisons between groups, as a reviewer asks for them: the runs of two groups
//! are paired by task and seed (one seed gives every algorithm the same sites, starts and
//! initial layouts), and each comparison gets the mean paired difference with a
//! stratified bootstrap interval, the exact paired permutation p-value, the unpaired one
//! beside it, and Holm's correction across the family of comparisons asked for together.
//!
//! A *window* says which score of a run is compared: the mean return, success rate and
//! return variance (the paper's "variance", C4) over a range of its training episodes
//! (e.g. 0–149 for "improves faster early"), its last 100, or an evaluation of its final
//! policy on layouts it never trained on.

use super::stats::{self, Bootstrap, Interval, PValue};

/// One finished run's score in one window.
#[derive(Debug, Clone, PartialEq)]
pub struct RunScore {
    /// The task (values of the ungrouped axes), as text.
    pub task: String,
    /// The run's seed: runs of two groups with the same task and seed are a pair.
    pub seed: i64,
    /// What the window says of the run.
    pub score: WindowScore,
}

/// What one window says of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowScore {
    /// Mean return.
    pub mean_return: f64,
    /// Share of episodes that reached the (last) target.
    pub success: f64,
    /// Population variance of the returns (as the summaries' `last100_var`).
    pub variance: f64,
}

impl WindowScore {
    /// The score of these episodes' returns and goals (`None` without episodes).
    pub fn of(returns: &[f64], successes: impl IntoIterator<Item = bool>) -> Option<Self> {
        if returns.is_empty() {
            return None;
        }
        let count = returns.len() as f64;
        let mean_return = returns.iter().sum::<f64>() / count;
        let variance = returns
            .iter()
            .map(|r| (r - mean_return).powi(2))
            .sum::<f64>()
            / count;
        let success = successes.into_iter().filter(|&s| s).count() as f64 / count;
        Some(WindowScore {
            mean_return,
            success,
            variance,
        })
    }
}

/// A group's runs in one window.
#[derive(Debug, Clone)]
pub struct GroupScores {
    /// The group's label.
    pub label: String,
    /// Its runs.
    pub runs: Vec<RunScore>,
}

/// X against Y in one window.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// The window's name (`0-149`, `last100`, `held-out`).
    pub window: String,
    /// Label of X.
    pub x: String,
    /// Label of Y.
    pub y: String,
    /// Pairs (same task and seed, both finished).
    pub pairs: usize,
    /// Pairs in which X's return is higher.
    pub x_wins: usize,
    /// Pairs in which X's return, success rate and variance are higher.
    pub x_ahead: [usize; 3],
    /// Mean of X − Y over the pairs (return), with its interval.
    pub return_difference: Interval,
    /// The same mean with a studentised-bootstrap interval, and the same for the success
    /// rate and the variance: what `farm verdicts` decides on (docs/REPORTING.md,
    /// "Interval coverage").
    pub studentized: [Interval; 3],
    /// Paired permutation p of the return difference.
    pub return_p: PValue,
    /// Unpaired permutation p of the same difference (the pairing ignored).
    pub return_p_unpaired: PValue,
    /// `return_p` after Holm's correction across the family.
    pub return_p_holm: f64,
    /// Mean of X − Y over the pairs (success rate, 0–1), with its interval.
    pub success_difference: Interval,
    /// Paired permutation p of the success difference.
    pub success_p: PValue,
    /// `success_p` after Holm's correction across the family.
    pub success_p_holm: f64,
    /// Mean of X − Y over the pairs (return variance), with its interval.
    pub variance_difference: Interval,
    /// Paired permutation p of the variance difference.
    pub variance_p: PValue,
    /// Unpaired permutation p of the variance difference.
    pub variance_p_unpaired: PValue,
    /// `variance_p` after Holm's correction across the family.
    pub variance_p_holm: f64,
}

/// Compares group `x` with group `y` in `window`: pairs by (task, seed), the paired
/// differences resampled within tasks for the intervals. `None` when no pair exists.
pub fn compare(
    window: &str,
    x: &GroupScores,
    y: &GroupScores,
    bootstrap: &Bootstrap,
) -> Option<Comparison> {
    let pairs: Vec<(&RunScore, &RunScore)> = x
        .runs
        .iter()
        .filter_map(|a| {
            let b = y
                .runs
                .iter()
                .find(|b| b.task == a.task && b.seed == a.seed)?;
            Some((a, b))
        })
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let xs: Vec<f64> = pairs.iter().map(|(a, _)| a.score.mean_return).collect();
    let ys: Vec<f64> = pairs.iter().map(|(_, b)| b.score.mean_return).collect();
    // Per task, in X's order: the paired differences of return, success and variance.
    let [returns, successes, variances] = by_task(pairs.iter().map(|(a, b)| {
        (
            a.task.as_str(),
            [
                a.score.mean_return - b.score.mean_return,
                a.score.success - b.score.success,
                a.score.variance - b.score.variance,
            ],
        )
    }));
    let ahead = |score: fn(&WindowScore) -> f64| {
        pairs
            .iter()
            .filter(|(a, b)| score(&a.score) > score(&b.score))
            .count()
    };
    let x_ahead = [
        ahead(|s| s.mean_return),
        ahead(|s| s.success),
        ahead(|s| s.variance),
    ];
    let x_variances: Vec<f64> = pairs.iter().map(|(a, _)| a.score.variance).collect();
    let y_variances: Vec<f64> = pairs.iter().map(|(_, b)| b.score.variance).collect();
    let flat = |v: &[Vec<f64>]| v.iter().flatten().copied().collect::<Vec<f64>>();
    Some(Comparison {
        window: window.to_string(),
        x: x.label.clone(),
        y: y.label.clone(),
        pairs: xs.len(),
        x_wins: x_ahead[0],
        x_ahead,
        return_difference: stats::aggregate_interval(&returns, stats::mean, bootstrap),
        studentized: [&returns, &successes, &variances]
            .map(|scores| stats::studentized_interval(scores, bootstrap)),
        return_p: stats::paired_permutation_p(&flat(&returns), bootstrap.seed),
        return_p_unpaired: stats::unpaired_permutation_p(&xs, &ys, bootstrap.seed),
        return_p_holm: f64::NAN,
        success_difference: stats::aggregate_interval(&successes, stats::mean, bootstrap),
        success_p: stats::paired_permutation_p(&flat(&successes), bootstrap.seed),
        success_p_holm: f64::NAN,
        variance_difference: stats::aggregate_interval(&variances, stats::mean, bootstrap),
        variance_p: stats::paired_permutation_p(&flat(&variances), bootstrap.seed),
        variance_p_unpaired: stats::unpaired_permutation_p(
            &x_variances,
            &y_variances,
            bootstrap.seed,
        ),
        variance_p_holm: f64::NAN,
    })
}

/// One group's level in one window: mean return, success rate and return variance over
/// its runs, with stratified bootstrap intervals (runs resampled within tasks).
#[derive(Debug, Clone)]
pub struct Level {
    /// The window's name.
    pub window: String,
    /// The group's label.
    pub label: String,
    /// Runs scored.
    pub runs: usize,
    /// Mean of the runs' mean returns.
    pub mean_return: Interval,
    /// Mean of the runs' success rates.
    pub success: Interval,
    /// Mean of the runs' return variances.
    pub variance: Interval,
}

/// The level of `group` in `window` (`None` without runs).
pub fn level(window: &str, group: &GroupScores, bootstrap: &Bootstrap) -> Option<Level> {
    if group.runs.is_empty() {
        return None;
    }
    let [returns, successes, variances] = by_task(group.runs.iter().map(|r| {
        (
            r.task.as_str(),
            [r.score.mean_return, r.score.success, r.score.variance],
        )
    }));
    Some(Level {
        window: window.to_string(),
        label: group.label.clone(),
        runs: group.runs.len(),
        mean_return: stats::aggregate_interval(&returns, stats::mean, bootstrap),
        success: stats::aggregate_interval(&successes, stats::mean, bootstrap),
        variance: stats::aggregate_interval(&variances, stats::mean, bootstrap),
    })
}

/// (task, measures) values laid out as `[measure][task][run]`, tasks in order of first
/// appearance: the layout the stratified bootstrap resamples.
fn by_task<'a, const N: usize>(
    values: impl Iterator<Item = (&'a str, [f64; N])>,
) -> [Vec<Vec<f64>>; N] {
    let mut tasks: Vec<&str> = Vec::new();
    let mut measures: [Vec<Vec<f64>>; N] = std::array::from_fn(|_| Vec::new());
    for (task, values) in values {
        let index = tasks.iter().position(|&t| t == task).unwrap_or_else(|| {
            tasks.push(task);
            measures.iter_mut().for_each(|m| m.push(Vec::new()));
            tasks.len() - 1
        });
        for (measure, value) in measures.iter_mut().zip(values) {
            measure[index].push(value);
        }
    }
    measures
}

/// Holm's correction across `family` (every comparison asked for together), for the
/// return, the success and the variance p-values separately.
pub fn adjust(family: &mut [Comparison]) {
    let holm = |p: fn(&Comparison) -> f64| stats::holm(&family.iter().map(p).collect::<Vec<_>>());
    let returns = holm(|c| c.return_p.p);
    let successes = holm(|c| c.success_p.p);
    let variances = holm(|c| c.variance_p.p);
    for (((c, r), s), v) in family.iter_mut().zip(returns).zip(successes).zip(variances) {
        c.return_p_holm = r;
        c.success_p_holm = s;
        c.variance_p_holm = v;
    }
}

/// A window of training episodes, `first..=last` (0-based), or the last 100.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Window {
    /// Episodes `first..=last`.
    Episodes { first: u64, last: u64 },
    /// The last 100 episodes of each run (its final score).
    Last100,
    /// The run's stored held-out evaluation on layouts from its seed + `offset`
    /// (`farm eval --held-out OFFSET --store`): every episode of it.
    HeldOut { offset: u64 },
}

impl Window {
    /// Parses `A-B` (episodes A to B inclusive), `last100` or `held-out:OFFSET`.
    pub fn parse(text: &str) -> Result<Window, String> {
        if text == "last100" {
            return Ok(Window::Last100);
        }
        if let Some(offset) = text.strip_prefix("held-out:") {
            return match offset.trim().parse::<u64>() {
                Ok(offset) if offset > 0 => Ok(Window::HeldOut { offset }),
                _ => Err(format!(
                    "window `{text}`: give the held-out layouts' offset as held-out:OFFSET with OFFSET ≥ 1 (as `farm eval --held-out OFFSET --store` stored them)"
                )),
            };
        }
        let parsed = text.split_once('-').and_then(|(a, b)| {
            Some((a.trim().parse::<u64>().ok()?, b.trim().parse::<u64>().ok()?))
        });
        match parsed {
            Some((first, last)) if first <= last => Ok(Window::Episodes { first, last }),
            _ => Err(format!(
                "window `{text}`: give episodes as A-B with A ≤ B (0-based, inclusive, e.g. 0-149), last100, or held-out:OFFSET"
            )),
        }
    }

    /// The window's name in tables.
    pub fn name(&self) -> String {
        match self {
            Window::Episodes { first, last } => format!("{first}-{last}"),
            Window::Last100 => "last100".into(),
            Window::HeldOut { offset } => format!("held-out:{offset}"),
        }
    }

    /// The score of the episodes in the window, from a run's episodes in order (`None`
    /// if the window holds none of them).
    pub fn score(&self, returns: &[f64], successes: &[bool]) -> Option<WindowScore> {
        let n = returns.len() as u64;
        let (first, end) = match *self {
            Window::Episodes { first, last } => (first, (last + 1).min(n)),
            Window::Last100 => (n.saturating_sub(100), n),
            Window::HeldOut { .. } => (0, n),
        };
        if first >= end {
            return None;
        }
        let range = first as usize..end as usize;
        WindowScore::of(&returns[range.clone()], successes[range].iter().copied())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(task: &str, seed: i64, mean_return: f64, success: f64) -> RunScore {
        RunScore {
            task: task.into(),
            seed,
            score: WindowScore {
                mean_return,
                success,
                // Distinct from the return, so a mix-up of the measures shows.
                variance: 2.0 * mean_return,
            },
        }
    }

    #[test]
    fn runs_pair_by_task_and_seed_and_unpaired_runs_are_left_out() {
        let x = GroupScores {
            label: "X".into(),
            runs: vec![
                run("easy", 0, 10.0, 1.0),
                run("easy", 1, 12.0, 0.5),
                run("hard", 0, 5.0, 0.0),
                run("hard", 7, 99.0, 1.0),
            ],
        };
        let y = GroupScores {
            label: "Y".into(),
            runs: vec![
                run("hard", 0, 6.0, 0.5),
                run("easy", 1, 10.0, 0.5),
                run("easy", 0, 7.0, 0.0),
            ],
        };
        let c = compare("last100", &x, &y, &Bootstrap::default()).unwrap();
        assert_eq!(c.pairs, 3);
        assert_eq!(c.x_wins, 2);
        // Differences 3, 2, −1.
        assert!((c.return_difference.estimate - 4.0 / 3.0).abs() < 1e-12);
        assert!((c.success_difference.estimate - (1.0 + 0.0 - 0.5) / 3.0).abs() < 1e-12);
        assert!((c.variance_difference.estimate - 8.0 / 3.0).abs() < 1e-12);
        assert_eq!(c.variance_p.p, 0.5);
        // |Σ| = 4 over patterns of (3, 2, −1): 4, 6, 0, 2 and their mirrors → 4 of 8.
        assert_eq!(c.return_p.p, 0.5);
        let none = GroupScores {
            label: "Z".into(),
            runs: vec![run("medium", 0, 1.0, 1.0)],
        };
        assert!(compare("last100", &x, &none, &Bootstrap::default()).is_none());
    }

    #[test]
    fn windows_parse_and_score_the_episodes_they_name() {
        assert_eq!(
            Window::parse("0-149"),
            Ok(Window::Episodes {
                first: 0,
                last: 149
            })
        );
        assert_eq!(Window::parse("last100"), Ok(Window::Last100));
        for bad in ["149-0", "0_149", "a-b", ""] {
            assert!(Window::parse(bad).is_err(), "{bad}");
        }
        let returns: Vec<f64> = (0..300).map(f64::from).collect();
        let successes: Vec<bool> = (0..300).map(|i| i % 2 == 0).collect();
        let early = Window::parse("0-149").unwrap();
        let early_score = early.score(&returns, &successes).unwrap();
        assert_eq!((early_score.mean_return, early_score.success), (74.5, 0.5));
        // 0, 1, …, 149: the population variance of n consecutive integers is (n² − 1)/12.
        assert!((early_score.variance - (150.0f64.powi(2) - 1.0) / 12.0).abs() < 1e-9);
        let last = Window::Last100.score(&returns, &successes).unwrap();
        assert_eq!((last.mean_return, last.success), (249.5, 0.5));
        // A window past the run's end holds what the run has of it, or nothing.
        let late = Window::parse("250-400").unwrap();
        assert_eq!(late.score(&returns, &successes).unwrap().mean_return, 274.5);
        assert_eq!(
            Window::parse("300-400")
                .unwrap()
                .score(&returns, &successes),
            None
        );
    }
}
