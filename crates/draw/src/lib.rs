//! `farm-draw`: pictures of the AUV task ([`world`]: a site with its obstacles, targets,
//! vehicle, sonar and paths) as marks ([`marks`]) written out as SVG or painted into RGB
//! frames, and the SVG primitives every figure of `farm plot` is made of ([`svg`]). It
//! reads nothing but its arguments and sits on the simulation layer alone, so the Python
//! package renders frames without the farm and without a font (PNG figures, which need
//! one, are farm-report's).

use farm_sim::{env, math};

pub mod marks;
pub mod svg;
pub mod world;
