//! `farm-sweep`, the farm layer of `farm`: experiment manifests expanded into jobs, the SQLite store, the runner that
//! trains jobs on a thread pool, and what takes a sweep past one machine (shards, merge,
//! Slurm job arrays).
//!
//! **Architecture invariant:** a job's identity is its [`manifest::Job::key`], a hash of
//! its canonical resolved `RunConfig`. It does not depend on the order of keys in the
//! manifest, on which axis or variant produced the job, or on the manifest's name, so
//! editing a manifest to add seeds leaves the existing jobs' keys unchanged.

// The layers below under the names this crate's code has always used (`crate::algo`,
// `crate::env`, …); the dependencies point down only.
use farm_learn::algo;
use farm_sim::{NUMERICS_REVISION, config, env};

pub mod audit;
pub mod checkpoint;
pub mod manifest;
pub mod pbt;
pub mod runner;
pub mod search;
pub mod shard;
pub mod slurm;
pub mod store;
pub mod tensorboard;

pub use farm_sim::host::available_memory;
