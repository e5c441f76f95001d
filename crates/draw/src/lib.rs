//! `farm-draw`: pictures of the AUV task as SVG strings ([`world`]: a site with its
//! obstacles, targets, vehicle, sonar and paths), the SVG primitives every figure of
//! `farm plot` is made of ([`svg`]), and their rasterisation to PNG with a bundled font
//! ([`png`]). It reads nothing but its arguments and sits on the simulation layer alone,
//! so the Python package can render frames without the farm.

use farm_sim::{env, math};

pub mod png;
pub mod svg;
pub mod world;
