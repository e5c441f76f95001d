//! `farm`: an experiment farm for reinforcement-learning research on AUV navigation.
//!
//! The crate reproduces "AUV Efficient Navigation Relying on Adaptive Proximal Policy
//! Optimization" and lets researchers run their own sweeps. It is layered, and lower
//! layers never import higher ones:
//!
//! * **sim** — [`env`]: the [`env::Env`] trait, the AUV navigation environment
//!   ([`env::auv::AuvEnv`]) and Gymnasium's Pendulum-v1 ([`env::pendulum::Pendulum`]).
//!   No IO, no threads, no global state.
//! * **learn** — [`nn`] (MLPs with hand-written backprop, Adam, policy distributions,
//!   normalisers) and [`algo`] (PPO, APPO, SAC behind [`algo::train`]). No IO.
//! * **farm** — [`farm`]: manifests expanded into jobs with stable keys.
//! * **face** — [`report`] (groups and statistics), [`plot`] (pictures, returned as
//!   strings, drawing on `report`), [`page`] (the HTML report of both, a string) and
//!   [`cli`] (the `farm` command, the only part that writes files).
//!
//! [`rng`] and [`config`] are shared utilities of every layer.
//!
//! See `ARCHITECTURE.md` for the map and the invariants.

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

pub mod algo;
pub mod cli;
pub mod config;
pub mod env;
pub mod farm;
pub mod math;
pub mod nn;
pub mod page;
pub mod plot;
pub mod report;
pub mod rng;
pub mod tensorboard;
