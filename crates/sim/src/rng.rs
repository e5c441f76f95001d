//! Seeded random streams: one independent ChaCha8 stream per purpose.
//!
//! A run's randomness is derived from one seed, split by purpose, so that adding a draw
//! in one place (say, one more evaluation episode) never shifts the numbers another part
//! of the run sees. ChaCha8 is portable: the same seed gives the same numbers on every
//! platform, which `StdRng` does not promise.

use rand::SeedableRng;
pub use rand_chacha::ChaCha8Rng;

/// What a random stream is used for; each purpose gets its own ChaCha stream id.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u64)]
pub enum Purpose {
    /// Obstacle layouts (re-drawn on the difficulty schedule).
    EnvLayout = 1,
    /// Episode resets: start pose, targets, Pendulum's initial state.
    EnvReset = 2,
    /// Network initialisation.
    PolicyInit = 3,
    /// Sampling actions from a stochastic policy.
    ActionSampling = 4,
    /// Shuffling minibatches.
    Minibatch = 5,
    /// Evaluation episodes.
    Evaluation = 6,
    /// Start poses and targets of the final policy's recorded trajectories.
    Trajectory = 7,
    /// The bandit's own draws: its first-round order and the random-clip control's choices.
    Bandit = 8,
    /// A search's trials: the values each trial's config takes (from the search seed).
    Search = 9,
    /// The synthetic learner's per-episode noise and success draws.
    Synthetic = 10,
}

/// The stream for `purpose` under `seed`.
///
/// Streams of different purposes never overlap (ChaCha's stream id is part of the
/// nonce), and the mapping is fixed forever: changing it changes every stored result.
pub fn stream(seed: u64, purpose: Purpose) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(purpose as u64);
    rng
}

/// The `index`-th sub-stream of `purpose`, for per-env or per-worker streams.
///
/// Sub-streams are distinct from each other and from [`stream`] because the index is
/// folded into the seed through SplitMix64, not added to the stream id.
pub fn substream(seed: u64, purpose: Purpose, index: u64) -> ChaCha8Rng {
    stream(
        splitmix64(seed ^ splitmix64(index.wrapping_add(1))),
        purpose,
    )
}

/// SplitMix64's finaliser: a bijective mixer with good avalanche.
fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn purposes_give_different_streams() {
        let a = stream(7, Purpose::EnvLayout).next_u64();
        let b = stream(7, Purpose::EnvReset).next_u64();
        assert_ne!(a, b);
        assert_eq!(a, stream(7, Purpose::EnvLayout).next_u64());
    }

    #[test]
    fn substreams_differ_by_index() {
        let a = substream(7, Purpose::EnvReset, 0).next_u64();
        let b = substream(7, Purpose::EnvReset, 1).next_u64();
        let c = stream(7, Purpose::EnvReset).next_u64();
        assert_ne!(a, b);
        assert_ne!(a, c);
    }
}
