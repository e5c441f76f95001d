//! The neural-network core: f32 MLPs with hand-written backprop, Adam, the policy
//! distributions, and running normalisers.
//!
//! Parameters live in one flat `Vec<f32>` per network, so the optimiser, gradient
//! clipping, Polyak averaging and serialisation are loops over a slice.
//!
//! **Architecture invariant:** nothing here allocates once its scratch buffers are warm;
//! a forward or backward pass writes into a caller-owned [`MlpScratch`].
//!
//! **Architecture invariant:** no IO, no threads, no global RNG: initialisation takes the
//! caller's stream.

pub mod adam;
pub mod dist;
pub mod linalg;
pub mod mlp;
pub mod normalize;

pub use adam::{Adam, clip_grad_norm, polyak};
pub use mlp::{Activation, Mlp, MlpScratch};
pub use normalize::{RewardScaler, RunningMeanStd};
