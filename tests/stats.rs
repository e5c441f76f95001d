//! The estimators of `farm report --stats` against values worked out by hand (or by
//! exhaustive enumeration, written out below) for small fixed inputs.

use farm::report::stats::{
    Bootstrap, aggregate_interval, iqm, mean, median, probability_of_improvement,
    probability_of_improvement_interval, quantile, studentized_interval,
};

fn bootstrap(resamples: usize) -> Bootstrap {
    Bootstrap {
        resamples,
        confidence: 0.95,
        seed: 7,
    }
}

#[test]
fn point_estimates_match_hand_computed_values() {
    // IQM cuts floor(n/4) from each end, as scipy.stats.trim_mean(x, 0.25):
    // n = 8 cuts 2: mean(3, 4, 5, 6) = 4.5.
    assert_eq!(iqm(&[8.0, 1.0, 7.0, 2.0, 6.0, 3.0, 5.0, 4.0]), 4.5);
    // n = 5 cuts 1: sorted 1, 2, 3, 10, 100 -> mean(2, 3, 10) = 5.
    assert_eq!(iqm(&[10.0, 1.0, 3.0, 2.0, 100.0]), 5.0);
    // n = 3 cuts nothing: the IQM is the mean.
    assert_eq!(iqm(&[1.0, 2.0, 6.0]), 3.0);
    assert_eq!(median(&[3.0, 1.0, 10.0, 2.0]), 2.5);
    assert_eq!(median(&[3.0, 1.0, 10.0]), 3.0);
    assert_eq!(mean(&[1.0, 2.0, 6.0]), 3.0);
    // NumPy's default percentile interpolates linearly: np.percentile([1,2,3,4], 25) = 1.75.
    assert_eq!(quantile(&[1.0, 2.0, 3.0, 4.0], 0.25), 1.75);
    assert_eq!(quantile(&[1.0, 2.0, 3.0, 4.0], 0.5), 2.5);
}

#[test]
fn probability_of_improvement_matches_hand_computed_values() {
    // X = 1, 3, 5 against Y = 2, 3, 4: the 9 pairs score 0 0 0 | 1 ½ 0 | 1 1 1 = 4.5 / 9.
    let x = vec![vec![1.0, 3.0, 5.0]];
    let y = vec![vec![2.0, 3.0, 4.0]];
    assert_eq!(probability_of_improvement(&x, &y), 0.5);
    // Two tasks averaged: task 1 X always wins (1), task 2 X always loses (0) -> 0.5.
    let x = vec![vec![3.0, 4.0], vec![0.0]];
    let y = vec![vec![1.0, 2.0], vec![1.0]];
    assert_eq!(probability_of_improvement(&x, &y), 0.5);
    // X = 2, 4 against Y = 1, 3: pairs 1 0 1 1 -> 0.75; and P(Y > X) = 0.25.
    let x = vec![vec![2.0, 4.0]];
    let y = vec![vec![1.0, 3.0]];
    assert_eq!(probability_of_improvement(&x, &y), 0.75);
    assert_eq!(probability_of_improvement(&y, &x), 0.25);
}

#[test]
fn percentile_bootstrap_of_the_mean_matches_the_exact_bootstrap_distribution() {
    // Runs 0, 1, 2, 3: the exact bootstrap distribution of the mean is that of the sum of
    // four draws from {0..3} over 4^4 = 256 equally likely resamples. Enumerated, its CDF
    // is 0.0195 at mean 0.25 and 0.0586 at 0.5, so the 2.5 % quantile is 0.5; it is
    // 0.9414 at 2.25 and 0.9805 at 2.5, so the 97.5 % quantile is 2.5. With 20 000
    // resamples the empirical fractions sit more than five standard errors inside those
    // blocks, so the interval is exactly [0.5, 2.5].
    let interval = aggregate_interval(&[vec![0.0, 1.0, 2.0, 3.0]], mean, &bootstrap(20_000));
    assert_eq!(interval.estimate, 1.5);
    assert_eq!((interval.low, interval.high), (0.5, 2.5));
}

/// The studentised bootstrap against its exact distribution: for runs 0, 1, 2, 9 every one
/// of the 4⁴ = 256 resamples is enumerated here, t* = (mean* − mean) / se* for the 252
/// with a spread (se the sample std over √n), and the interval mean − t*[q]·se read off
/// that distribution's 2.5 % and 97.5 % points; 40 000 resamples land within a small
/// fraction of se of it. The skewed runs make it lopsided, as it should be: the upper end
/// reaches further from the mean than the lower.
#[test]
fn studentized_bootstrap_matches_its_exact_distribution() {
    let runs = [0.0, 1.0, 2.0, 9.0];
    let se = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0)).sqrt()
            / (v.len() as f64).sqrt()
    };
    let centre = 3.0;
    let mut t = Vec::new();
    for i in 0..256usize {
        let draw: Vec<f64> = (0..4).map(|k| runs[(i >> (2 * k)) & 3]).collect();
        let s = se(&draw);
        if s > 0.0 {
            t.push((draw.iter().sum::<f64>() / 4.0 - centre) / s);
        }
    }
    assert_eq!(t.len(), 252);
    t.sort_by(f64::total_cmp);
    // The quantile of an equally weighted distribution: the smallest value whose CDF
    // reaches q.
    let exact = |q: f64| t[((q * t.len() as f64).ceil() as usize).max(1) - 1];
    let s = se(&runs);
    let (low, high) = (centre - exact(0.975) * s, centre - exact(0.025) * s);
    let interval = studentized_interval(&[runs.to_vec()], &bootstrap(40_000));
    assert_eq!(interval.estimate, centre);
    assert!(
        (interval.low - low).abs() < 0.1 * s,
        "{interval:?} against [{low}, {high}]"
    );
    assert!(
        (interval.high - high).abs() < 0.1 * s,
        "{interval:?} against [{low}, {high}]"
    );
    assert!(
        interval.high - centre > centre - interval.low,
        "{interval:?}"
    );
    // Mirrored runs give the mirrored interval; runs without spread, the estimate alone.
    let mirrored = studentized_interval(&[runs.map(|x| -x).to_vec()], &bootstrap(40_000));
    assert!(
        (mirrored.low + interval.high).abs() < 0.1 * s,
        "{mirrored:?}"
    );
    let flat = studentized_interval(&[vec![4.0; 6]], &bootstrap(100));
    assert_eq!((flat.low, flat.estimate, flat.high), (4.0, 4.0, 4.0));
}

#[test]
fn stratified_bootstrap_resamples_within_each_task() {
    // Task A is 5, 5, 5 and task B 0, 1, 2, 3. Resampled within tasks, A always
    // contributes 15, so the pooled mean is (15 + sum of B's resample) / 7 and its interval
    // is (15 + 4·[0.5, 2.5]) / 7 = [17/7, 25/7] by the enumeration above. Resampling the
    // seven values together would let A's fives crowd out B's and give another interval.
    let scores = vec![vec![5.0, 5.0, 5.0], vec![0.0, 1.0, 2.0, 3.0]];
    let interval = aggregate_interval(&scores, mean, &bootstrap(20_000));
    assert!((interval.estimate - 21.0 / 7.0).abs() < 1e-12);
    assert!((interval.low - 17.0 / 7.0).abs() < 1e-12, "{interval:?}");
    assert!((interval.high - 25.0 / 7.0).abs() < 1e-12, "{interval:?}");
}

#[test]
fn intervals_are_reproducible_by_seed_and_degenerate_when_the_data_is() {
    let scores = vec![vec![1.0, 4.0, 2.0, 8.0, 5.0, 7.0]];
    let a = aggregate_interval(&scores, iqm, &bootstrap(500));
    let b = aggregate_interval(&scores, iqm, &bootstrap(500));
    assert_eq!(a, b);
    let other_seed = Bootstrap {
        seed: 8,
        ..bootstrap(500)
    };
    assert_ne!(a, aggregate_interval(&scores, iqm, &other_seed));
    assert!(a.low <= a.estimate && a.estimate <= a.high, "{a:?}");
    // Every X beats every Y: each resample says 1, so the interval is [1, 1].
    let p =
        probability_of_improvement_interval(&[vec![3.0, 4.0]], &[vec![1.0, 2.0]], &bootstrap(200));
    assert_eq!((p.estimate, p.low, p.high), (1.0, 1.0, 1.0));
    // One value: nothing to resample.
    let single = aggregate_interval(&[vec![2.5]], median, &bootstrap(100));
    assert_eq!((single.estimate, single.low, single.high), (2.5, 2.5, 2.5));
}

/// The rank count gives exactly the pairwise definition: ties count one half, a NaN
/// (either side) wins nothing, over tasks of unequal sizes.
#[test]
fn probability_of_improvement_equals_the_pairwise_count_exactly() {
    use rand::SeedableRng;
    let mut rng = farm::rng::ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        let mut task = |n: usize| tie_heavy_task(&mut rng, n);
        let tasks = 3;
        let x: Vec<Vec<f64>> = (0..tasks).map(|t| task(1 + t * 4)).collect();
        let y: Vec<Vec<f64>> = (0..tasks).map(|t| task(7 - t * 2)).collect();
        let fast = probability_of_improvement(&x, &y);
        let slow = pairwise_probability(&x, &y);
        assert_eq!(fast.to_bits(), slow.to_bits(), "{x:?} vs {y:?}");
    }
}

/// The counted bootstrap of P(X > Y) gives bit for bit what resampling the values and
/// counting pairs gives, with ties, signed zeros and NaNs, over tasks of unequal sizes.
#[test]
fn probability_of_improvement_interval_equals_the_resampled_pairwise_bootstrap() {
    use rand::{RngExt, SeedableRng};
    // The reference: resample values as the bootstrap's stream does (x tasks, then y).
    let reference = |x: &[Vec<f64>], y: &[Vec<f64>], b: &Bootstrap| {
        let mut rng = farm::rng::ChaCha8Rng::seed_from_u64(b.seed);
        let mut stats: Vec<f64> = (0..b.resamples)
            .map(|_| {
                let mut draw = |tasks: &[Vec<f64>]| -> Vec<Vec<f64>> {
                    tasks
                        .iter()
                        .map(|t| {
                            (0..t.len())
                                .map(|_| t[rng.random_range(0..t.len())])
                                .collect()
                        })
                        .collect()
                };
                let xs = draw(x);
                let ys = draw(y);
                pairwise_probability(&xs, &ys)
            })
            .collect();
        stats.sort_by(f64::total_cmp);
        let tail = (1.0 - b.confidence) / 2.0;
        (quantile(&stats, tail), quantile(&stats, 1.0 - tail))
    };
    let mut rng = farm::rng::ChaCha8Rng::seed_from_u64(11);
    for case in 0..30 {
        let mut task = |n: usize| tie_heavy_task(&mut rng, n);
        let x: Vec<Vec<f64>> = (0..3).map(|t| task(1 + t * 4)).collect();
        let y: Vec<Vec<f64>> = (0..3).map(|t| task(7 - t * 2)).collect();
        let b = Bootstrap {
            resamples: 300,
            confidence: 0.9,
            seed: case,
        };
        let fast = probability_of_improvement_interval(&x, &y, &b);
        let (low, high) = reference(&x, &y, &b);
        assert_eq!(
            (fast.low.to_bits(), fast.high.to_bits()),
            (low.to_bits(), high.to_bits()),
            "{x:?} vs {y:?}"
        );
    }
}

/// Φ⁻¹ at the quantiles intervals use, against tabulated values.
#[test]
fn normal_quantile_matches_the_table() {
    use farm::report::stats::normal_quantile;
    for (p, z) in [
        (0.975, 1.959963984540054),
        (0.95, 1.644853626951472),
        (0.995, 2.575829303548901),
        (0.5, 0.0),
        (0.01, -2.326347874040841),
    ] {
        assert!(
            (normal_quantile(p) - z).abs() < 1e-8,
            "{p}: {}",
            normal_quantile(p)
        );
    }
}

/// Above BOOTSTRAP_RUNS_MAX runs the band is the normal interval, and it agrees with the
/// percentile bootstrap it replaces: at 250 skewed runs the ends differ by < 5 % of the
/// width.
#[test]
fn a_large_groups_band_is_the_normal_interval_and_agrees_with_the_bootstrap() {
    use farm::report::stats::{BOOTSTRAP_RUNS_MAX, mean_interval, normal_mean_interval};
    use rand::{RngExt, SeedableRng};
    let mut rng = farm::rng::ChaCha8Rng::seed_from_u64(5);
    let runs: Vec<f64> = (0..BOOTSTRAP_RUNS_MAX + 50)
        .map(|_| {
            let u: f64 = rng.random_range(0.0..1.0);
            -1000.0 * farm::math::ln(1.0 - u) // exponential: skewed, as returns are
        })
        .collect();
    let b = Bootstrap {
        resamples: 4000,
        confidence: 0.95,
        seed: 1,
    };
    let band = mean_interval(&runs, &b, &mut rng);
    let normal = normal_mean_interval(&runs, 0.95);
    assert_eq!((band.low, band.high), (normal.low, normal.high));
    // The bootstrap the band would have been.
    let mut draws = farm::rng::ChaCha8Rng::seed_from_u64(2);
    let mut means: Vec<f64> = (0..b.resamples)
        .map(|_| {
            let resample: Vec<f64> = (0..runs.len())
                .map(|_| runs[draws.random_range(0..runs.len())])
                .collect();
            mean(&resample)
        })
        .collect();
    means.sort_by(f64::total_cmp);
    let (low, high) = (quantile(&means, 0.025), quantile(&means, 0.975));
    let width = high - low;
    assert!(
        (normal.low - low).abs() < 0.05 * width,
        "{normal:?} vs [{low}, {high}]"
    );
    assert!(
        (normal.high - high).abs() < 0.05 * width,
        "{normal:?} vs [{low}, {high}]"
    );
}

/// P(X > Y) by its definition: every pair of runs of a task compared, ties one half, a
/// NaN on either side winning nothing.
fn pairwise_probability(x: &[Vec<f64>], y: &[Vec<f64>]) -> f64 {
    let per_task: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(xs, ys)| {
            let mut wins = 0.0;
            for a in xs {
                for b in ys {
                    wins += match a.partial_cmp(b) {
                        Some(std::cmp::Ordering::Greater) => 1.0,
                        Some(std::cmp::Ordering::Equal) => 0.5,
                        _ => 0.0,
                    };
                }
            }
            wins / (xs.len() * ys.len()) as f64
        })
        .collect();
    mean(&per_task)
}

/// `n` runs with NaNs, signed zeros and few distinct values (many ties).
fn tie_heavy_task(rng: &mut farm::rng::ChaCha8Rng, n: usize) -> Vec<f64> {
    use rand::RngExt;
    (0..n)
        .map(|_| match rng.random_range(0..10) {
            0 => f64::NAN,
            1 => -0.0,
            2 => 0.0,
            _ => rng.random_range(-3..4) as f64,
        })
        .collect()
}

/// Worked by hand: differences 1, 2, 3 have sum 6; of the 8 sign patterns only +++ and
/// −−− reach |Σ| ≥ 6, so p = 2/8. With 2, −1, 3 (sum 4): |Σ| over the patterns is
/// 4, 0, 2, 6, 6, 2, 0, 4 → four of eight reach 4.
#[test]
fn the_paired_permutation_test_counts_sign_patterns() {
    use farm::report::stats::paired_permutation_p;
    let p = paired_permutation_p(&[1.0, 2.0, 3.0], 0);
    assert!(p.exact);
    assert_eq!(p.p, 0.25);
    assert_eq!(paired_permutation_p(&[2.0, -1.0, 3.0], 0).p, 0.5);
    // Five seeds all one way: the smallest two-sided p five pairs allow.
    assert_eq!(
        paired_permutation_p(&[5.0, 1.0, 2.0, 9.0, 3.0], 0).p,
        2.0 / 32.0
    );
    // Past 24 pairs it samples, and a consistent difference is tiny but never 0.
    let many: Vec<f64> = (0..30).map(|i| 1.0 + i as f64).collect();
    let sampled = paired_permutation_p(&many, 3);
    assert!(!sampled.exact);
    assert!(sampled.p > 0.0 && sampled.p < 1e-5, "{sampled:?}");
}

/// 5 runs against 5, every x above every y: of the C(10, 5) = 252 splits only the
/// observed one and its mirror are as extreme, p = 2/252 (scipy.stats.permutation_test
/// with `alternative="two-sided"` gives the same).
#[test]
fn the_unpaired_permutation_test_enumerates_splits() {
    use farm::report::stats::unpaired_permutation_p;
    let x = [10.0, 11.0, 12.0, 13.0, 14.0];
    let y = [1.0, 2.0, 3.0, 4.0, 5.0];
    let p = unpaired_permutation_p(&x, &y, 0);
    assert!(p.exact);
    assert!((p.p - 2.0 / 252.0).abs() < 1e-15, "{p:?}");
    // x = {1, 3}, y = {2}: splits {1,3}|2 (|2 − 2| = 0), {1,2}|3 (1.5), {2,3}|1 (1.5):
    // all three reach 0.
    assert_eq!(unpaired_permutation_p(&[1.0, 3.0], &[2.0], 0).p, 1.0);
    assert_eq!(unpaired_permutation_p(&[1.0, 2.0], &[3.0], 0).p, 2.0 / 3.0);
}

/// Holm by hand: p = 0.01, 0.04, 0.03 (m = 3) → sorted 0.01·3 = 0.03, 0.03·2 = 0.06,
/// 0.04·1 = 0.04 → running maximum 0.06; back in the given order 0.03, 0.06, 0.06.
#[test]
fn holm_adjusts_step_down_and_keeps_the_order() {
    use farm::report::stats::holm;
    let adjusted = holm(&[0.01, 0.04, 0.03]);
    let expected = [0.03, 0.06, 0.06];
    for (a, e) in adjusted.iter().zip(expected) {
        assert!((a - e).abs() < 1e-15, "{adjusted:?}");
    }
    assert_eq!(holm(&[0.5, 0.9]), vec![1.0, 1.0]);
    let with_gap = holm(&[f64::NAN, 0.02]);
    assert!(with_gap[0].is_nan());
    assert_eq!(with_gap[1], 0.02);
}
