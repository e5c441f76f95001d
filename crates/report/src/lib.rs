//! `farm-report`, the reading half of the face layer of `farm`: [`report`] (a store's
//! jobs as groups with statistics), [`plot`] (the figures, as strings, drawing on
//! `report`) and [`page`] (the HTML report of both, a string). Nothing here writes files;
//! the `farm` binary does.

// The layers below under the names this crate's code has always used (`crate::farm`,
// `crate::algo`, …); the dependencies point down only.
use farm_learn::algo;
use farm_sim::{env, math, rng};
use farm_sweep as farm;

pub mod page;
pub mod plot;
pub mod report;
