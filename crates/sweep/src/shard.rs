//! Shards: a stable partition of a sweep's jobs for running it on many machines.
//!
//! Two partitions, as cargo-nextest offers them, with 0-based M to match Slurm's array task
//! ids and Kubernetes' completion indexes; every job is in exactly one shard of either:
//!
//! * `hash:M/N` (or just `M/N`): a job's shard is a function of its key alone (the key is
//!   already a well-mixed hash of its config), so a job stays in its shard whatever else
//!   the manifest gains or loses; shards are balanced only on average.
//! * `count:M/N`: the job at position p of the manifest's expansion is in shard p mod N,
//!   so shard sizes differ by at most one; a job keeps its shard as long as the manifest
//!   expands the same (editing it may move jobs, which then run again elsewhere and merge
//!   as equal results).

use std::fmt;
use std::str::FromStr;

/// How jobs are dealt to shards.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Partition {
    /// By job key: stable under any manifest edit, balanced on average.
    #[default]
    Hash,
    /// By position in the manifest's expansion: balanced to one job.
    Count,
}

impl Partition {
    /// Both ways of dealing.
    pub const ALL: [Partition; 2] = [Partition::Hash, Partition::Count];

    /// The lowercase name (what `--by` and `M/N`'s prefix spell).
    pub fn as_str(self) -> &'static str {
        match self {
            Partition::Hash => "hash",
            Partition::Count => "count",
        }
    }
}

/// Shard `index` of `count` (0 ≤ index < count).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: u64,
    /// How many shards there are.
    pub count: u64,
    /// How jobs are dealt.
    pub by: Partition,
}

impl Shard {
    /// The shard of `count` that job `key` belongs to.
    pub fn of(key: &str, count: u64) -> u64 {
        // The first 16 hex digits of the key (64 bits); a non-hex key (never made by
        // `job_key`) still gets a stable shard through FNV-1a.
        let bits = key
            .get(..16)
            .and_then(|prefix| u64::from_str_radix(prefix, 16).ok())
            .unwrap_or_else(|| {
                key.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
                    (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
                })
            });
        bits % count
    }

    /// Whether job `key`, at `position` in its sweep's expansion, is in this shard.
    pub fn contains(&self, key: &str, position: u64) -> bool {
        match self.by {
            Partition::Hash => Shard::of(key, self.count) == self.index,
            Partition::Count => position % self.count == self.index,
        }
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.by {
            Partition::Hash => write!(f, "{}/{}", self.index, self.count),
            Partition::Count => write!(f, "count:{}/{}", self.index, self.count),
        }
    }
}

impl FromStr for Shard {
    type Err = String;

    fn from_str(text: &str) -> Result<Shard, String> {
        let usage = || {
            format!("a shard is M/N, hash:M/N or count:M/N with 0 ≤ M < N, e.g. 0/4; got `{text}`")
        };
        let (by, rest) = match text.split_once(':') {
            None => (Partition::Hash, text),
            Some(("hash", rest)) => (Partition::Hash, rest),
            Some(("count", rest)) => (Partition::Count, rest),
            Some(_) => return Err(usage()),
        };
        let (index, count) = rest.split_once('/').ok_or_else(usage)?;
        let (index, count): (u64, u64) = (
            index.trim().parse().map_err(|_| usage())?,
            count.trim().parse().map_err(|_| usage())?,
        );
        if count == 0 || index >= count {
            return Err(usage());
        }
        Ok(Shard { index, count, by })
    }
}
