//! The farm: experiment manifests expanded into jobs, the SQLite store, the runner that
//! trains jobs on a thread pool, and what takes a sweep past one machine (shards, merge,
//! Slurm job arrays).
//!
//! **Architecture invariant:** a job's identity is its [`manifest::Job::key`], a hash of
//! its canonical resolved `RunConfig`. It does not depend on the order of keys in the
//! manifest, on which axis or variant produced the job, or on the manifest's name, so
//! editing a manifest to add seeds leaves the existing jobs' keys unchanged.

pub mod checkpoint;
pub mod manifest;
pub mod runner;
pub mod shard;
pub mod slurm;
pub mod store;
