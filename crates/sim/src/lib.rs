//! `farm-sim`: the simulation layer of `farm` — the [`env::Env`] trait, the AUV
//! navigation task ([`env::auv::AuvEnv`]) and Gymnasium's Pendulum-v1
//! ([`env::pendulum::Pendulum`]), with what every layer above shares: seeded random
//! streams ([`rng`]), serde configs whose errors name the field ([`config`]) and the one
//! source of transcendentals ([`math`]).
//!
//! It depends on nothing of the farm: the Python package (`python/`) links this crate
//! alone for its Gymnasium environments. `env` does no IO, spawns no threads, reads no
//! clock and has no global state; [`host`] (what memory the machine leaves) is the one
//! module that reads the system.

/// The revision of the numerics: bumped whenever any computation that reaches a stored
/// result changes its bits (a kernel, a transcendental, a learner's arithmetic). Stored
/// with every finished job and checkpoint and checked on resume and merge, so a store
/// never holds results of two numerics under one key; `tests/fingerprints.rs` fails on
/// any change of bits until this and the fingerprints are updated together.
///
/// * 1 — the gemm crate's CPU-chosen kernels and the platform's libm: bits depended on
///   the CPU family (stores made before schema 6 hold NULL for it).
/// * 2 — every product a fixed chain of fused multiply-adds, transcendentals from the
///   `libm` crate: the same bits on every CPU (`nn::linalg`, `math`).
pub const NUMERICS_REVISION: u32 = 2;

pub mod config;
pub mod env;
pub mod host;
pub mod math;
pub mod rng;
