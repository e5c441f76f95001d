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

// The layers, each its own crate (ARCHITECTURE.md), under the paths the code and its
// users have always written: `farm::env`, `farm::algo`, `farm::farm::store`, …
pub use farm_learn::{algo, nn};
pub use farm_report::{page, plot, report};
pub use farm_sim::{NUMERICS_REVISION, config, env, math, rng};
pub use farm_sweep as farm;
pub use farm_sweep::tensorboard;

pub mod cli;
