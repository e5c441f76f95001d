//! Statistics across seeds, after rliable (Agarwal et al., 2021, "Deep RL at the edge of
//! the statistical precipice"): point estimates of a group's final scores with stratified
//! percentile-bootstrap confidence intervals, and the probability of improvement.
//!
//! Scores are laid out as `scores[task][run]`: a *task* is one setting the group was run
//! on (say, one difficulty when comparing algorithms), a *run* one seed. Stratified
//! bootstrap resamples runs with replacement within each task, never across tasks, so
//! every resample keeps the design of the experiment.
//!
//! The aggregates are taken over all runs of all tasks pooled. With one task (the common
//! case) they are the plain mean, median and interquartile mean of the seeds. rliable's
//! own median is the median of the per-task means; pooled, the median stays meaningful
//! when a group has a single task.

use crate::rng::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// A point estimate with a confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// The statistic on the data as observed.
    pub estimate: f64,
    /// Lower end of the interval.
    pub low: f64,
    /// Upper end of the interval.
    pub high: f64,
}

/// How to bootstrap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bootstrap {
    /// Resamples drawn.
    pub resamples: usize,
    /// Coverage of the interval, e.g. 0.95.
    pub confidence: f64,
    /// Seed of the resampling stream: the same seed gives the same intervals.
    pub seed: u64,
}

impl Default for Bootstrap {
    fn default() -> Self {
        Bootstrap {
            resamples: 2000,
            confidence: 0.95,
            seed: 0,
        }
    }
}

/// An aggregate of scores pooled over tasks.
pub type Aggregate = fn(&[f64]) -> f64;

/// Arithmetic mean (NaN when empty).
pub fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// Median, the mean of the two middle values for an even count (NaN when empty).
pub fn median(values: &[f64]) -> f64 {
    let sorted = sorted(values);
    let n = sorted.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => sorted[n / 2],
        _ => 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]),
    }
}

/// Interquartile mean: the mean of the values left after cutting ⌊n/4⌋ from each end, as
/// `scipy.stats.trim_mean(values, 0.25)`, which rliable uses.
pub fn iqm(values: &[f64]) -> f64 {
    let sorted = sorted(values);
    let cut = sorted.len() / 4;
    mean(&sorted[cut..sorted.len() - cut])
}

fn sorted(values: &[f64]) -> Vec<f64> {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted
}

/// The `q`-quantile (0 ≤ q ≤ 1) of `sorted`, interpolating linearly between order
/// statistics as NumPy's default `percentile` does.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let position = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let below = position.floor() as usize;
    let above = position.ceil() as usize;
    sorted[below] + (sorted[above] - sorted[below]) * (position - below as f64)
}

/// `aggregate` of the pooled `scores`, with a stratified percentile-bootstrap interval.
pub fn aggregate_interval(
    scores: &[Vec<f64>],
    aggregate: Aggregate,
    bootstrap: &Bootstrap,
) -> Interval {
    let pooled: Vec<f64> = scores.iter().flatten().copied().collect();
    let estimate = aggregate(&pooled);
    let mut rng = ChaCha8Rng::seed_from_u64(bootstrap.seed);
    let mut resample = Vec::with_capacity(pooled.len());
    let mut statistics: Vec<f64> = (0..bootstrap.resamples)
        .map(|_| {
            resample.clear();
            for task in scores {
                resample_into(task, &mut rng, &mut resample);
            }
            aggregate(&resample)
        })
        .collect();
    percentile_interval(estimate, &mut statistics, bootstrap.confidence)
}

/// P(X > Y): the probability that a run of group X on a task scores higher than a run of
/// group Y on the same task, ties counting one half, averaged over the tasks (rliable's
/// `probability_of_improvement`, the Mann–Whitney U statistic over n·m). `x[t]` and
/// `y[t]` are the runs of both groups on task `t`.
pub fn probability_of_improvement(x: &[Vec<f64>], y: &[Vec<f64>]) -> f64 {
    assert_eq!(x.len(), y.len(), "both groups need the same tasks");
    let mut sorted = Vec::new();
    let per_task: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(xs, ys)| {
            // A rank count, O((n + m) log m) instead of comparing all n·m pairs: for each
            // x, the y below it and the y equal to it, by binary search in sorted y. A NaN
            // on either side wins nothing, as it compares with nothing.
            sorted.clear();
            sorted.extend(ys.iter().copied().filter(|b| !b.is_nan()));
            sorted.sort_by(f64::total_cmp);
            let wins: f64 = xs
                .iter()
                .filter(|a| !a.is_nan())
                .map(|&a| {
                    let below = sorted.partition_point(|&b| b < a);
                    let not_above = sorted.partition_point(|&b| b <= a);
                    below as f64 + 0.5 * (not_above - below) as f64
                })
                .sum();
            wins / (xs.len() * ys.len()) as f64
        })
        .collect();
    mean(&per_task)
}

/// [`probability_of_improvement`] with a stratified bootstrap interval: the runs of both
/// groups are resampled, independently, within each task.
pub fn probability_of_improvement_interval(
    x: &[Vec<f64>],
    y: &[Vec<f64>],
    bootstrap: &Bootstrap,
) -> Interval {
    let estimate = probability_of_improvement(x, y);
    let mut rng = ChaCha8Rng::seed_from_u64(bootstrap.seed);
    let mut xs: Vec<Vec<f64>> = x.iter().map(|t| Vec::with_capacity(t.len())).collect();
    let mut ys: Vec<Vec<f64>> = y.iter().map(|t| Vec::with_capacity(t.len())).collect();
    let mut statistics: Vec<f64> = (0..bootstrap.resamples)
        .map(|_| {
            for (task, out) in x.iter().zip(&mut xs).chain(y.iter().zip(&mut ys)) {
                out.clear();
                resample_into(task, &mut rng, out);
            }
            probability_of_improvement(&xs, &ys)
        })
        .collect();
    percentile_interval(estimate, &mut statistics, bootstrap.confidence)
}

/// Mean across runs at one point with a percentile-bootstrap interval (one task): the
/// band around a learning curve.
pub fn mean_interval(runs: &[f64], bootstrap: &Bootstrap, rng: &mut ChaCha8Rng) -> Interval {
    let estimate = mean(runs);
    let mut resample = Vec::with_capacity(runs.len());
    let mut statistics: Vec<f64> = (0..bootstrap.resamples)
        .map(|_| {
            resample.clear();
            resample_into(runs, rng, &mut resample);
            mean(&resample)
        })
        .collect();
    percentile_interval(estimate, &mut statistics, bootstrap.confidence)
}

fn resample_into(values: &[f64], rng: &mut ChaCha8Rng, out: &mut Vec<f64>) {
    for _ in 0..values.len() {
        out.push(values[rng.random_range(0..values.len())]);
    }
}

fn percentile_interval(estimate: f64, statistics: &mut [f64], confidence: f64) -> Interval {
    statistics.sort_by(f64::total_cmp);
    let tail = (1.0 - confidence) / 2.0;
    Interval {
        estimate,
        low: quantile(statistics, tail),
        high: quantile(statistics, 1.0 - tail),
    }
}
