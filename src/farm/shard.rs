//! Shards: a stable partition of a sweep's jobs for running it on many machines.
//!
//! A job's shard is a function of its key alone (the key is already a well-mixed hash of
//! its config), so a job stays in its shard whatever else the manifest gains or loses, and
//! every job is in exactly one shard — the `hash:M/N` partition of cargo-nextest, with
//! 0-based M to match Slurm's array task ids and Kubernetes' completion indexes.

use std::fmt;
use std::str::FromStr;

/// Shard `index` of `count` (0 ≤ index < count).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: u64,
    /// How many shards there are.
    pub count: u64,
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

    /// Whether job `key` is in this shard.
    pub fn contains(&self, key: &str) -> bool {
        Shard::of(key, self.count) == self.index
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = String;

    fn from_str(text: &str) -> Result<Shard, String> {
        let usage = || format!("a shard is M/N with 0 ≤ M < N, e.g. 0/4; got `{text}`");
        let (index, count) = text.split_once('/').ok_or_else(usage)?;
        let (index, count): (u64, u64) = (
            index.trim().parse().map_err(|_| usage())?,
            count.trim().parse().map_err(|_| usage())?,
        );
        if count == 0 || index >= count {
            return Err(usage());
        }
        Ok(Shard { index, count })
    }
}
