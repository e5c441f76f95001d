//! What the learners' own diagnostics say per group (`farm report --diagnostics`): each
//! run's means over the last part of its update records, then their mean over the
//! group's runs — where a researcher looks first when PPO misbehaves (approx-KL, clip
//! fraction, entropy, explained variance) or SAC does (Q losses, α, mean Q).

use crate::algo::{Diagnostics, UpdateRecord};

/// The share of a run's last update records summarised (at least one record).
pub const TAIL: f64 = 0.1;

/// Which learner's diagnostics a group has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Learner {
    /// PPO and APPO.
    Ppo,
    /// SAC.
    Sac,
}

impl Learner {
    /// Of a record.
    pub fn of(diagnostics: &Diagnostics) -> Learner {
        match diagnostics {
            Diagnostics::Ppo(_) => Learner::Ppo,
            Diagnostics::Sac(_) => Learner::Sac,
        }
    }
}

/// The mean of each diagnostic over the last `fraction` of `records` (at least one), in
/// [`Diagnostics::scalars`]' order; a NaN (an undefined value) is left out of its mean.
/// `None` without records.
pub fn tail_means(
    records: &[UpdateRecord],
    fraction: f64,
) -> Option<(Learner, Vec<(&'static str, f64)>)> {
    let last = records.last()?;
    let take = ((records.len() as f64 * fraction).ceil() as usize).clamp(1, records.len());
    let tail = &records[records.len() - take..];
    let names: Vec<&'static str> = last.diagnostics.scalars().iter().map(|s| s.0).collect();
    let mut sums = vec![(0.0, 0usize); names.len()];
    for record in tail
        .iter()
        .filter(|r| Learner::of(&r.diagnostics) == Learner::of(&last.diagnostics))
    {
        for (slot, (_, value)) in sums.iter_mut().zip(record.diagnostics.scalars()) {
            if !value.is_nan() {
                *slot = (slot.0 + value, slot.1 + 1);
            }
        }
    }
    let means = names
        .into_iter()
        .zip(sums)
        .map(|(name, (sum, n))| (name, if n == 0 { f64::NAN } else { sum / n as f64 }))
        .collect();
    Some((Learner::of(&last.diagnostics), means))
}

/// A group's diagnostics: the mean over its runs of each run's [`tail_means`].
#[derive(Debug, Clone, PartialEq)]
pub struct GroupDiagnostics {
    /// The learner.
    pub learner: Learner,
    /// Runs with records.
    pub runs: usize,
    /// Mean update records per run.
    pub records_per_run: f64,
    /// Each diagnostic's mean over runs (NaN where no run has a value).
    pub means: Vec<(&'static str, f64)>,
}

/// [`GroupDiagnostics`] of the runs' records (`runs[i]` one run's, in order); `None` when
/// no run has records or the runs are of different learners.
pub fn group_diagnostics(runs: &[Vec<UpdateRecord>], fraction: f64) -> Option<GroupDiagnostics> {
    let per_run: Vec<_> = runs
        .iter()
        .filter_map(|r| tail_means(r, fraction))
        .collect();
    let (learner, first) = per_run.first()?.clone();
    if per_run.iter().any(|(l, _)| *l != learner) {
        return None;
    }
    let means = first
        .iter()
        .enumerate()
        .map(|(i, (name, _))| {
            let values: Vec<f64> = per_run
                .iter()
                .map(|(_, m)| m[i].1)
                .filter(|v| !v.is_nan())
                .collect();
            let mean = if values.is_empty() {
                f64::NAN
            } else {
                values.iter().sum::<f64>() / values.len() as f64
            };
            (*name, mean)
        })
        .collect();
    let with_records: Vec<&Vec<UpdateRecord>> = runs.iter().filter(|r| !r.is_empty()).collect();
    Some(GroupDiagnostics {
        learner,
        runs: per_run.len(),
        records_per_run: with_records.iter().map(|r| r.len()).sum::<usize>() as f64
            / with_records.len() as f64,
        means,
    })
}

/// `x` to `digits` significant digits (what a table of quantities from 1e-5 to 1e4 can
/// print without a column of zeros).
pub fn significant(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let magnitude = crate::math::log10(x.abs()).floor() as i32;
    let scale = 10f64.powi(digits - 1 - magnitude);
    (x * scale).round() / scale
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::{PpoDiagnostics, SacDiagnostics};

    fn ppo(update: u64, approx_kl: f64, explained_variance: f64) -> UpdateRecord {
        UpdateRecord {
            update,
            env_steps: 100 * update,
            diagnostics: Diagnostics::Ppo(PpoDiagnostics {
                approx_kl,
                explained_variance,
                epochs: 10,
                ..Default::default()
            }),
        }
    }

    fn value(means: &[(&str, f64)], name: &str) -> f64 {
        means.iter().find(|(n, _)| *n == name).unwrap().1
    }

    /// 20 records: the last 10 % are records 18 and 19.
    #[test]
    fn a_run_is_summarised_by_its_last_tenth_of_updates_skipping_undefined_values() {
        let records: Vec<_> = (0..20)
            .map(|i| ppo(i, i as f64, if i == 19 { f64::NAN } else { 0.5 }))
            .collect();
        let (learner, means) = tail_means(&records, TAIL).unwrap();
        assert_eq!(learner, Learner::Ppo);
        assert_eq!(value(&means, "approx_kl"), 18.5);
        assert_eq!(value(&means, "explained_variance"), 0.5);
        assert_eq!(value(&means, "epochs"), 10.0);
        // Three records: ceil(0.3) = 1, the last one alone.
        let (_, means) = tail_means(&records[..3], TAIL).unwrap();
        assert_eq!(value(&means, "approx_kl"), 2.0);
        assert!(tail_means(&[], TAIL).is_none());
    }

    #[test]
    fn a_group_averages_its_runs_and_refuses_to_mix_learners() {
        let a: Vec<_> = (0..10).map(|i| ppo(i, 1.0, 0.2)).collect();
        let b: Vec<_> = (0..30).map(|i| ppo(i, 3.0, f64::NAN)).collect();
        let g = group_diagnostics(&[a.clone(), b, Vec::new()], TAIL).unwrap();
        assert_eq!((g.runs, g.records_per_run), (2, 20.0));
        assert_eq!(value(&g.means, "approx_kl"), 2.0);
        assert_eq!(value(&g.means, "explained_variance"), 0.2);
        let sac = vec![UpdateRecord {
            update: 0,
            env_steps: 250,
            diagnostics: Diagnostics::Sac(SacDiagnostics::default()),
        }];
        assert!(group_diagnostics(&[a, sac], TAIL).is_none());
    }

    #[test]
    fn significant_digits_keep_small_and_large_values_readable() {
        assert_eq!(significant(0.000_288_117, 3), 0.000_288);
        assert_eq!(significant(1234.5678, 3), 1230.0);
        assert_eq!(significant(-0.015_55, 2), -0.016);
        assert_eq!(significant(0.0, 3), 0.0);
    }
}
