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
#[derive(Debug, Clone, Copy, Default, PartialEq)]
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

/// The mean of the pooled `scores` with a stratified studentised-bootstrap (bootstrap-t)
/// interval: each resample (drawn within tasks, as [`aggregate_interval`]'s) gives
/// t* = (mean* − mean) / se*, se the pooled sample standard deviation over √n, and the
/// interval is [mean − t*₁₋α/₂·se, mean − t*α/₂·se]. At 10–15 pairs shaped like the
/// stores' paired differences it covers at its nominal 95 % where the percentile
/// interval covers 89–91 % (`scripts/interval_coverage.py`, docs/REPORTING.md).
/// Resamples with no spread (se* = 0) say nothing of t and are skipped; with no spread
/// at all the interval is the estimate alone.
pub fn studentized_interval(scores: &[Vec<f64>], bootstrap: &Bootstrap) -> Interval {
    let pooled: Vec<f64> = scores.iter().flatten().copied().collect();
    let estimate = mean(&pooled);
    let standard_error = |values: &[f64], centre: f64| {
        let n = values.len() as f64;
        if values.len() < 2 {
            return 0.0;
        }
        (values.iter().map(|v| (v - centre).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() / n.sqrt()
    };
    let se = standard_error(&pooled, estimate);
    let degenerate = Interval {
        estimate,
        low: estimate,
        high: estimate,
    };
    if se == 0.0 || !se.is_finite() {
        return degenerate;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(bootstrap.seed);
    let mut resample = Vec::with_capacity(pooled.len());
    let mut t: Vec<f64> = Vec::with_capacity(bootstrap.resamples);
    for _ in 0..bootstrap.resamples {
        resample.clear();
        for task in scores {
            resample_into(task, &mut rng, &mut resample);
        }
        let m = mean(&resample);
        let se_star = standard_error(&resample, m);
        if se_star > 0.0 {
            t.push((m - estimate) / se_star);
        }
    }
    if t.is_empty() {
        return degenerate;
    }
    t.sort_by(f64::total_cmp);
    let tail = (1.0 - bootstrap.confidence) / 2.0;
    Interval {
        estimate,
        low: estimate - quantile(&t, 1.0 - tail) * se,
        high: estimate - quantile(&t, tail) * se,
    }
}

/// P(X > Y): the probability that a run of group X on a task scores higher than a run of
/// group Y on the same task, ties counting one half, averaged over the tasks (rliable's
/// `probability_of_improvement`, the Mann–Whitney U statistic over n·m). `x[t]` and
/// `y[t]` are the runs of both groups on task `t`.
pub fn probability_of_improvement(x: &[Vec<f64>], y: &[Vec<f64>]) -> f64 {
    assert_eq!(x.len(), y.len(), "both groups need the same tasks");
    let (mut sorted_x, mut sorted_y) = (Vec::new(), Vec::new());
    let per_task: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(xs, ys)| {
            // A rank count, O((n + m) log(n + m)) instead of comparing all n·m pairs: both
            // sorted, one walk counts for each x the y below it and the y equal to it. A
            // NaN on either side wins nothing, as it compares with nothing. The counts are
            // integers and halves, so their sum is exact in any order.
            for (values, sorted) in [(xs, &mut sorted_x), (ys, &mut sorted_y)] {
                sorted.clear();
                sorted.extend(values.iter().copied().filter(|v| !v.is_nan()));
                sorted.sort_unstable_by(f64::total_cmp);
            }
            let (mut below, mut not_above) = (0, 0);
            let mut wins = 0.0;
            for &a in &sorted_x {
                while below < sorted_y.len() && sorted_y[below] < a {
                    below += 1;
                }
                not_above = not_above.max(below);
                while not_above < sorted_y.len() && sorted_y[not_above] <= a {
                    not_above += 1;
                }
                wins += below as f64 + 0.5 * (not_above - below) as f64;
            }
            wins / (xs.len() * ys.len()) as f64
        })
        .collect();
    mean(&per_task)
}

/// [`probability_of_improvement`] with a stratified bootstrap interval: the runs of both
/// groups are resampled, independently, within each task.
///
/// A resample is drawn as [`resample_into`] draws it (same stream, same order: every x
/// task, then every y task), but kept as a count per run in sorted order, so P(X > Y) of a
/// resample is one walk over the counts instead of two sorts: at 2000 runs a group that
/// was most of `report --stats`'s time.
pub fn probability_of_improvement_interval(
    x: &[Vec<f64>],
    y: &[Vec<f64>],
    bootstrap: &Bootstrap,
) -> Interval {
    assert_eq!(x.len(), y.len(), "both groups need the same tasks");
    let estimate = probability_of_improvement(x, y);
    let mut rng = ChaCha8Rng::seed_from_u64(bootstrap.seed);
    let (xs, ys): (Vec<Ranked>, Vec<Ranked>) = (
        x.iter().map(|t| Ranked::new(t)).collect(),
        y.iter().map(|t| Ranked::new(t)).collect(),
    );
    let mut x_counts: Vec<Vec<u32>> = xs.iter().map(|t| vec![0; t.sorted.len()]).collect();
    let mut y_counts: Vec<Vec<u32>> = ys.iter().map(|t| vec![0; t.sorted.len()]).collect();
    let mut statistics: Vec<f64> = (0..bootstrap.resamples)
        .map(|_| {
            for (task, counts) in xs
                .iter()
                .zip(&mut x_counts)
                .chain(ys.iter().zip(&mut y_counts))
            {
                task.resample_counts(&mut rng, counts);
            }
            let per_task: Vec<f64> = (0..xs.len())
                .map(|t| {
                    let wins =
                        wins_of_counts(&xs[t].sorted, &x_counts[t], &ys[t].sorted, &y_counts[t]);
                    wins / (xs[t].len * ys[t].len) as f64
                })
                .collect();
            mean(&per_task)
        })
        .collect();
    percentile_interval(estimate, &mut statistics, bootstrap.confidence)
}

/// One task's runs, ready for counted resampling: the non-NaN values sorted, and for
/// each run its place among them (`None` for a NaN, which wins nothing).
struct Ranked {
    sorted: Vec<f64>,
    place: Vec<Option<usize>>,
    len: usize,
}

impl Ranked {
    fn new(values: &[f64]) -> Ranked {
        let mut order: Vec<usize> = (0..values.len()).filter(|&i| !values[i].is_nan()).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        let mut place = vec![None; values.len()];
        for (rank, &i) in order.iter().enumerate() {
            place[i] = Some(rank);
        }
        Ranked {
            sorted: order.iter().map(|&i| values[i]).collect(),
            place,
            len: values.len(),
        }
    }

    /// How often each sorted value is drawn in one resample of `len` runs.
    fn resample_counts(&self, rng: &mut ChaCha8Rng, counts: &mut [u32]) {
        counts.fill(0);
        for _ in 0..self.len {
            if let Some(rank) = self.place[rng.random_range(0..self.len)] {
                counts[rank] += 1;
            }
        }
    }
}

/// Σ over drawn x of (drawn y below it + ½ drawn y equal to it), from sorted values and
/// their counts. Integers and halves: exact in f64, in any order of summation.
fn wins_of_counts(x: &[f64], x_counts: &[u32], y: &[f64], y_counts: &[u32]) -> f64 {
    let (mut j, mut below) = (0, 0u64);
    let mut wins = 0.0;
    for (&a, &n) in x.iter().zip(x_counts) {
        if n == 0 {
            continue;
        }
        while j < y.len() && y[j] < a {
            below += y_counts[j] as u64;
            j += 1;
        }
        let mut equal = 0u64;
        let mut k = j;
        while k < y.len() && y[k] <= a {
            equal += y_counts[k] as u64;
            k += 1;
        }
        wins += n as f64 * (below as f64 + 0.5 * equal as f64);
    }
    wins
}

/// Runs above which [`mean_interval`] uses the normal interval instead of the bootstrap.
pub const BOOTSTRAP_RUNS_MAX: usize = 200;

/// Mean across runs at one point with a percentile-bootstrap interval (one task): the
/// band around a learning curve. Beyond [`BOOTSTRAP_RUNS_MAX`] runs it is the normal
/// interval mean ± z·s/√n instead: the bootstrap of a mean converges to it, and at 2000
/// runs × 400 points × 1000 resamples the bootstrap was a minute of every `farm plot`
/// (issue 15). `rng` is not drawn from then.
pub fn mean_interval(runs: &[f64], bootstrap: &Bootstrap, rng: &mut ChaCha8Rng) -> Interval {
    let estimate = mean(runs);
    if runs.len() > BOOTSTRAP_RUNS_MAX {
        return normal_mean_interval(runs, bootstrap.confidence);
    }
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

/// The normal (Wald) interval of the mean of `runs`: mean ± z·s/√n, s the sample std.
pub fn normal_mean_interval(runs: &[f64], confidence: f64) -> Interval {
    let n = runs.len() as f64;
    let estimate = mean(runs);
    let s = if runs.len() > 1 {
        (runs.iter().map(|v| (v - estimate).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    let half = normal_quantile(0.5 + confidence / 2.0) * s / n.sqrt();
    Interval {
        estimate,
        low: estimate - half,
        high: estimate + half,
    }
}

/// The standard normal quantile Φ⁻¹(p), 0 < p < 1 (Acklam's rational approximation,
/// relative error below 1.2e-9).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p <= 0.0 {
        f64::NEG_INFINITY
    } else if p >= 1.0 {
        f64::INFINITY
    } else if p < 0.02425 {
        tail((-2.0 * crate::math::ln(p)).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * crate::math::ln(1.0 - p)).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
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

/// A p-value and whether it is exact (every permutation counted) or a Monte-Carlo
/// estimate over [`PERMUTATIONS_SAMPLED`] random ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PValue {
    /// The probability, under "no difference", of a statistic at least as extreme.
    pub p: f64,
    /// Every permutation was enumerated.
    pub exact: bool,
}

/// Permutations a Monte-Carlo p-value draws when there are too many to enumerate.
pub const PERMUTATIONS_SAMPLED: usize = 1 << 20;

/// Differences two statistics may differ by and still count as equally extreme: the
/// same sum taken in another order differs in its last bits.
fn at_least(statistic: f64, observed: f64) -> bool {
    statistic >= observed - 1e-9 * observed.abs().max(1.0)
}

/// The two-sided paired permutation (sign-flip) test of `differences` (x − y of each
/// pair, e.g. one seed's two runs): under "no difference" each pair's sign is a fair
/// coin, and p is the share of the 2ⁿ sign patterns whose |Σ d| is at least the
/// observed one. Exact up to n = 24 pairs; beyond, a Monte-Carlo estimate from `seed`
/// ((hits + 1) / (draws + 1), never 0). With n pairs the smallest exact p is 2 / 2ⁿ: five
/// seeds cannot go below 0.0625.
pub fn paired_permutation_p(differences: &[f64], seed: u64) -> PValue {
    let d: Vec<f64> = differences
        .iter()
        .copied()
        .filter(|v| !v.is_nan())
        .collect();
    let n = d.len();
    if n == 0 {
        return PValue {
            p: f64::NAN,
            exact: true,
        };
    }
    let observed = d.iter().sum::<f64>().abs();
    if n <= 24 {
        // Gray-code walk: each step flips one sign, so the sum is updated, not recomputed.
        let mut sum: f64 = d.iter().sum();
        let mut hits = u64::from(at_least(sum.abs(), observed));
        let mut signs = vec![1.0f64; n];
        for step in 1u64..(1 << n) {
            let i = step.trailing_zeros() as usize;
            sum -= 2.0 * signs[i] * d[i];
            signs[i] = -signs[i];
            hits += u64::from(at_least(sum.abs(), observed));
        }
        return PValue {
            p: hits as f64 / (1u64 << n) as f64,
            exact: true,
        };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let hits = (0..PERMUTATIONS_SAMPLED)
        .filter(|_| {
            let sum: f64 = d
                .iter()
                .map(|&v| if rng.random_bool(0.5) { v } else { -v })
                .sum();
            at_least(sum.abs(), observed)
        })
        .count();
    PValue {
        p: (hits + 1) as f64 / (PERMUTATIONS_SAMPLED + 1) as f64,
        exact: false,
    }
}

/// The two-sided unpaired permutation test of mean(x) − mean(y): p is the share of the
/// C(n + m, n) ways to split the pooled runs into groups of n and m whose |difference of
/// means| is at least the observed one. Exact up to a million splits (10 + 10 runs is
/// 184,756); beyond, a Monte-Carlo estimate from `seed`, as [`paired_permutation_p`].
pub fn unpaired_permutation_p(x: &[f64], y: &[f64], seed: u64) -> PValue {
    let x: Vec<f64> = x.iter().copied().filter(|v| !v.is_nan()).collect();
    let y: Vec<f64> = y.iter().copied().filter(|v| !v.is_nan()).collect();
    let (n, m) = (x.len(), y.len());
    if n == 0 || m == 0 {
        return PValue {
            p: f64::NAN,
            exact: true,
        };
    }
    let pooled: Vec<f64> = x.iter().chain(&y).copied().collect();
    let total: f64 = pooled.iter().sum();
    // |mean(A) − mean(B)| from the sum of A alone.
    let statistic = |sum_a: f64| (sum_a / n as f64 - (total - sum_a) / m as f64).abs();
    let observed = statistic(x.iter().sum());
    let splits = binomial(n + m, n);
    if splits.is_some_and(|s| s <= 1_000_000) {
        let (mut hits, mut count) = (0u64, 0u64);
        // Every n-subset of the pooled runs, in lexicographic order.
        let mut chosen: Vec<usize> = (0..n).collect();
        loop {
            let sum: f64 = chosen.iter().map(|&i| pooled[i]).sum();
            hits += u64::from(at_least(statistic(sum), observed));
            count += 1;
            let Some(i) = (0..n).rev().find(|&i| chosen[i] < i + m) else {
                break;
            };
            chosen[i] += 1;
            for j in i + 1..n {
                chosen[j] = chosen[j - 1] + 1;
            }
        }
        return PValue {
            p: hits as f64 / count as f64,
            exact: true,
        };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut shuffled = pooled.clone();
    let hits = (0..PERMUTATIONS_SAMPLED)
        .filter(|_| {
            // A partial Fisher–Yates shuffle draws the n runs of A.
            for i in 0..n {
                let j = rng.random_range(i..n + m);
                shuffled.swap(i, j);
            }
            at_least(statistic(shuffled[..n].iter().sum()), observed)
        })
        .count();
    PValue {
        p: (hits + 1) as f64 / (PERMUTATIONS_SAMPLED + 1) as f64,
        exact: false,
    }
}

/// C(n, k), or `None` past u64.
fn binomial(n: usize, k: usize) -> Option<u64> {
    let k = k.min(n - k);
    let mut c: u64 = 1;
    for i in 0..k {
        c = c.checked_mul((n - i) as u64)? / (i as u64 + 1);
    }
    Some(c)
}

/// Holm's step-down adjustment of a family of p-values (same order as given): the i-th
/// smallest is multiplied by (m − i + 1), the running maximum keeps the order, capped at
/// one. Rejecting every hypothesis whose adjusted p is below α holds the family-wise error
/// rate at α. NaN p-values (comparisons without data) are left out of the family.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..p.len()).filter(|&i| !p[i].is_nan()).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let m = order.len();
    let mut adjusted = vec![f64::NAN; p.len()];
    let mut running: f64 = 0.0;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}
