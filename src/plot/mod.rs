//! Pictures, rendered to strings (SVG); writing them to disk is the caller's job.

pub mod world;
