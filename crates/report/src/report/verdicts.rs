//! The paper's claims as data, and the one rule that decides them (`farm verdicts`).
//!
//! A claims file lists readings; each reading lists claims, each a comparison of two
//! groups of a sweep in a window of a measure, the direction the paper states, and the
//! family it is corrected with. [`decide`] is the rule, written once:
//!
//! * fewer than [`MIN_PAIRS`] pairs: **more seeds** — no interval method holds 95 % there
//!   on the stores' own shapes (docs/REPORTING.md, "Interval coverage");
//! * **holds** when the studentised-bootstrap interval of X − Y excludes 0 on the side
//!   the claim states *and* the exact paired permutation p, Holm-adjusted across the
//!   claim's family in its reading, is below α;
//! * **fails** when the same evidence points the other way: the interval excludes 0 on
//!   the other side and the adjusted p is below α;
//! * **inconclusive** otherwise.
//!
//! "Holds" and "fails" need the same evidence, each in its own direction.

use serde::{Deserialize, Serialize};

/// Pairs below which the rule decides nothing.
pub const MIN_PAIRS: usize = 10;

/// The level of the rule's tests.
pub const ALPHA: f64 = 0.05;

/// A claims file (`experiments/claims/*.json`, docs/REPORTING.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClaimsFile {
    /// What the file checks.
    #[serde(default)]
    pub description: String,
    /// Readings of the paper, each a row of the table.
    pub readings: Vec<Reading>,
}

/// One reading of the paper: its claims over its sweeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reading {
    /// The row's name.
    pub name: String,
    /// The store its sweeps are in (relative to the working directory).
    pub db: String,
    /// Its claims, in column order.
    pub claims: Vec<Claim>,
}

/// One claim: X against Y.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    /// The column (`C1 early`, `C2`, …); two claims may share one, each its own line.
    pub claim: String,
    /// The store the sweep is in, if not the reading's (relative to the working
    /// directory).
    #[serde(default)]
    pub db: Option<String>,
    /// The sweep the groups are in.
    pub sweep: String,
    /// Group by these (as `farm compare --group-by`; default: the variant, the algorithm
    /// and every non-seed axis); the other axes are tasks.
    #[serde(default)]
    pub group_by: Option<Vec<String>>,
    /// Group X's label (as `farm report --stats` prints it).
    pub x: String,
    /// Group Y's label.
    pub y: String,
    /// `A-B` (0-based episodes, inclusive), `last100`, or `held-out:OFFSET` (the runs'
    /// stored held-out evaluations on layouts from their seed + OFFSET).
    pub window: String,
    /// What is compared.
    pub measure: Measure,
    /// What the paper says of X − Y.
    pub direction: Direction,
    /// Claims of one family in one reading are Holm-corrected together.
    pub family: String,
}

/// What of a run a claim compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Measure {
    /// The mean return in the window.
    Return,
    /// The success rate in the window.
    Success,
    /// The population variance of the returns in the window (the paper's C4).
    Variance,
}

impl Measure {
    /// The index of the measure in [`crate::report::compare::Comparison::studentized`].
    pub fn index(self) -> usize {
        match self {
            Measure::Return => 0,
            Measure::Success => 1,
            Measure::Variance => 2,
        }
    }

    /// The lowercase name.
    pub fn as_str(self) -> &'static str {
        match self {
            Measure::Return => "return",
            Measure::Success => "success",
            Measure::Variance => "variance",
        }
    }
}

/// The sign the paper gives X − Y.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// X − Y > 0.
    Greater,
    /// X − Y < 0.
    Less,
}

/// A claim's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The evidence says what the paper says.
    Holds,
    /// The evidence says the opposite.
    Fails,
    /// The evidence says neither.
    Inconclusive,
    /// Too few pairs for any interval to hold its level.
    MoreSeeds,
}

impl Verdict {
    /// As the table writes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Holds => "holds",
            Verdict::Fails => "fails",
            Verdict::Inconclusive => "inconclusive",
            Verdict::MoreSeeds => "more seeds",
        }
    }
}

/// The rule: `pairs` paired runs, the interval `[low, high]` of X − Y, the family-adjusted
/// paired p, and the claimed direction.
pub fn decide(pairs: usize, low: f64, high: f64, p_adjusted: f64, direction: Direction) -> Verdict {
    if pairs < MIN_PAIRS {
        return Verdict::MoreSeeds;
    }
    let significant = p_adjusted < ALPHA;
    let (claimed, opposite) = match direction {
        Direction::Greater => (low > 0.0, high < 0.0),
        Direction::Less => (high < 0.0, low > 0.0),
    };
    match (claimed, opposite, significant) {
        (true, _, true) => Verdict::Holds,
        (_, true, true) => Verdict::Fails,
        _ => Verdict::Inconclusive,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_is_the_same_in_both_directions() {
        use Direction::*;
        use Verdict::*;
        assert_eq!(decide(10, 1.0, 3.0, 0.01, Greater), Holds);
        assert_eq!(decide(10, -3.0, -1.0, 0.01, Less), Holds);
        assert_eq!(decide(10, -3.0, -1.0, 0.01, Greater), Fails);
        assert_eq!(decide(10, 1.0, 3.0, 0.01, Less), Fails);
        // An interval clear of 0 is not enough without the test, nor the test without it.
        assert_eq!(decide(10, 1.0, 3.0, 0.06, Greater), Inconclusive);
        assert_eq!(decide(10, -3.0, -1.0, 0.06, Greater), Inconclusive);
        assert_eq!(decide(10, -1.0, 3.0, 0.001, Greater), Inconclusive);
        // Below ten pairs nothing is decided, however clear.
        assert_eq!(decide(9, 1.0, 3.0, 0.001, Greater), MoreSeeds);
        assert_eq!(decide(5, -3.0, -1.0, 0.001, Greater), MoreSeeds);
    }

    #[test]
    fn a_claims_file_names_its_bad_field() {
        let text = r#"{"readings": [{"name": "first", "db": "s.sqlite", "claims": [
            {"claim": "C1", "sweep": "s", "x": "APPO", "y": "PPO", "window": "last100",
             "measure": "return", "direction": "bigger", "family": "C1"}]}]}"#;
        let error = serde_json::from_str::<ClaimsFile>(text)
            .unwrap_err()
            .to_string();
        assert!(error.contains("bigger"), "{error}");
    }
}
