//! `farm-learn`: the learning layer of `farm` — [`nn`] (MLPs with hand-written
//! backprop, the fixed-order matrix products, Adam, policy distributions, normalisers)
//! and [`algo`] (PPO, APPO, SAC behind [`algo::train`]). No IO, no threads: everything a
//! learner reports goes through its sink.

// The simulation layer's modules under the names this crate's code has always used
// (`crate::env`, `crate::math`, …); the dependency points down only.
use farm_sim::{config, env, math, rng};

pub mod algo;
pub mod nn;
