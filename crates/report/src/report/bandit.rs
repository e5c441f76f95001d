//! What APPO's bandit did, and on what evidence: how concentrated its pulls were, and the
//! reward each arm earned (under the random-clip control, whose arms are assigned at
//! random, those rewards measure the arms' differences without selection bias).

use super::stats::{self, Bootstrap, Interval};
use crate::rng::ChaCha8Rng;
use rand::SeedableRng;

/// One run's pulls, in update order.
#[derive(Debug, Clone, Default)]
pub struct RunPulls {
    /// The clip bound pulled at each update.
    pub clips: Vec<f64>,
    /// The reward each pull was paid.
    pub rewards: Vec<f64>,
}

/// How concentrated a run's pulls were over the second half of its updates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Concentration {
    /// Pulls in the second half.
    pub pulls: usize,
    /// The clip bound pulled most (the smallest on ties).
    pub top_clip: f64,
    /// Its share of the second half's pulls.
    pub top_share: f64,
    /// Shannon entropy of the second half's pull distribution, in bits (log₂ of the arm
    /// count when uniform, 0 when one arm takes every pull).
    pub entropy_bits: f64,
}

/// Concentration over the second half of `clips` (`None` when there are fewer than two
/// pulls).
pub fn concentration(clips: &[f64]) -> Option<Concentration> {
    if clips.len() < 2 {
        return None;
    }
    let half = &clips[clips.len() / 2..];
    let mut sorted = half.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mut counts: Vec<(f64, usize)> = Vec::new();
    for clip in sorted {
        match counts.last_mut() {
            Some((c, n)) if *c == clip => *n += 1,
            _ => counts.push((clip, 1)),
        }
    }
    let n = half.len() as f64;
    let (top_clip, top) = counts.iter().fold(
        (f64::NAN, 0),
        |best, &(c, k)| if k > best.1 { (c, k) } else { best },
    );
    let entropy_bits = -counts
        .iter()
        .map(|&(_, k)| {
            let p = k as f64 / n;
            p * crate::math::log2(p)
        })
        .sum::<f64>();
    Some(Concentration {
        pulls: half.len(),
        top_clip,
        top_share: top as f64 / n,
        entropy_bits: entropy_bits.max(0.0),
    })
}

/// The evidence on one arm, pooled over a group's runs.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmEvidence {
    /// The clip bound.
    pub clip: f64,
    /// Its pulls over all runs.
    pub pulls: usize,
    /// Its share of all pulls.
    pub share: f64,
    /// Its share of the second halves' pulls.
    pub share_second_half: f64,
    /// The mean reward of its pulls with a bootstrap interval (pulls resampled as if
    /// independent, which consecutive updates of one run are not quite).
    pub reward: Interval,
}

/// Per arm (ascending clip bound), the pulls and rewards of `runs` pooled.
pub fn arm_evidence(runs: &[RunPulls], bootstrap: &Bootstrap) -> Vec<ArmEvidence> {
    let mut clips: Vec<f64> = runs.iter().flat_map(|r| r.clips.iter().copied()).collect();
    clips.sort_by(f64::total_cmp);
    clips.dedup();
    let total: usize = runs.iter().map(|r| r.clips.len()).sum();
    let second_half = |r: &RunPulls| r.clips.len() / 2..r.clips.len();
    let total_second: usize = runs.iter().map(|r| second_half(r).len()).sum();
    let mut rng = ChaCha8Rng::seed_from_u64(bootstrap.seed);
    clips
        .into_iter()
        .map(|clip| {
            let rewards: Vec<f64> = runs
                .iter()
                .flat_map(|r| r.clips.iter().zip(&r.rewards))
                .filter(|(c, _)| **c == clip)
                .map(|(_, &reward)| reward)
                .collect();
            let late = runs
                .iter()
                .map(|r| {
                    r.clips[second_half(r)]
                        .iter()
                        .filter(|&&c| c == clip)
                        .count()
                })
                .sum::<usize>();
            ArmEvidence {
                clip,
                pulls: rewards.len(),
                share: rewards.len() as f64 / total as f64,
                share_second_half: late as f64 / total_second.max(1) as f64,
                reward: stats::mean_interval(&rewards, bootstrap, &mut rng),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concentration_reads_the_second_half() {
        // First half all 0.1; second half three 0.2 and one 0.3.
        let clips = [0.1, 0.1, 0.1, 0.1, 0.2, 0.3, 0.2, 0.2];
        let c = concentration(&clips).unwrap();
        assert_eq!((c.pulls, c.top_clip), (4, 0.2));
        assert!((c.top_share - 0.75).abs() < 1e-12);
        let h = -(0.75f64 * crate::math::log2(0.75f64) + 0.25 * crate::math::log2(0.25f64));
        assert!((c.entropy_bits - h).abs() < 1e-12);
        let uniform = concentration(&[0.1, 0.2, 0.3, 0.4, 0.1, 0.2, 0.3, 0.4]).unwrap();
        assert!((uniform.entropy_bits - 2.0).abs() < 1e-12);
        assert!(concentration(&[0.1]).is_none());
    }

    #[test]
    fn arm_evidence_pools_runs() {
        let runs = [
            RunPulls {
                clips: vec![0.1, 0.2, 0.2, 0.2],
                rewards: vec![1.0, 3.0, 5.0, 7.0],
            },
            RunPulls {
                clips: vec![0.1, 0.1],
                rewards: vec![3.0, 5.0],
            },
        ];
        let evidence = arm_evidence(&runs, &Bootstrap::default());
        assert_eq!(evidence.len(), 2);
        assert_eq!((evidence[0].clip, evidence[0].pulls), (0.1, 3));
        assert!((evidence[0].reward.estimate - 3.0).abs() < 1e-12);
        assert!((evidence[1].reward.estimate - 5.0).abs() < 1e-12);
        assert!((evidence[0].share - 0.5).abs() < 1e-12);
        // Second halves: run 1's [0.2, 0.2], run 2's [0.1].
        assert!((evidence[0].share_second_half - 1.0 / 3.0).abs() < 1e-12);
        let r = evidence[1].reward;
        assert!(r.low <= r.estimate && r.estimate <= r.high && r.low >= 3.0 && r.high <= 7.0);
    }
}
