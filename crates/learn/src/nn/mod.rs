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
pub mod simd;

pub use adam::{Adam, clip_grad_norm, polyak};

/// Whether the selected [`simd`] path is an AVX2 one: hot element-wise loops (activations,
/// Adam) then run in a copy compiled for AVX2, twice as wide as the crate's SSE2
/// baseline. It changes no result — every element sees the same IEEE operations in the
/// same order, and these loops have no fma to contract (Rust never fuses a·b + c).
#[inline]
pub(crate) fn has_avx2() -> bool {
    simd::path().wide_x86()
}

/// While alive, the thread treats subnormal f32/f64 values as zero, inputs and results
/// (x86: MXCSR's FTZ and DAZ; aarch64: FPCR.FZ, which flushes both); dropping it restores
/// the previous mode.
///
/// Gradients of ReLU networks and Adam's moments drift into subnormal numbers, which cost
/// ~100 cycles per operation on x86: measured on SAC (256-256, batch 256), setting this
/// took a gradient step from 7.9 ms to 5.7 ms. The mode is part of the numerics of every
/// run (set by `algo::train` and evaluations): a CPU that kept subnormals would compute
/// other bits, so both architectures flush, inputs and outputs alike.
pub struct FlushSubnormals {
    #[cfg(target_arch = "x86_64")]
    previous: u32,
    #[cfg(target_arch = "aarch64")]
    previous: u64,
}

impl FlushSubnormals {
    /// Sets flush-to-zero (and denormals-are-zero) on this thread.
    #[allow(deprecated)] // _mm_getcsr/_mm_setcsr: the only stable way to reach MXCSR
    pub fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_getcsr, _mm_setcsr};
            const FTZ_DAZ: u32 = 0x8040;
            // SAFETY: only the flush-to-zero and denormals-are-zero bits change.
            let previous = unsafe { _mm_getcsr() };
            unsafe { _mm_setcsr(previous | FTZ_DAZ) };
            FlushSubnormals { previous }
        }
        #[cfg(target_arch = "aarch64")]
        {
            // FPCR.FZ, bit 24: subnormal inputs and results of single- and
            // double-precision operations, NEON's included, become zero.
            const FZ: u64 = 1 << 24;
            let previous: u64;
            // SAFETY: reads and writes the FP control register; only FZ changes.
            unsafe {
                std::arch::asm!("mrs {}, fpcr", out(reg) previous, options(nomem, nostack, preserves_flags));
                std::arch::asm!("msr fpcr, {}", in(reg) previous | FZ, options(nomem, nostack, preserves_flags));
            }
            FlushSubnormals { previous }
        }
        #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
        FlushSubnormals {}
    }
}

impl Default for FlushSubnormals {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for FlushSubnormals {
    #[allow(deprecated)]
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: restores the mode saved in `new`.
        unsafe {
            std::arch::x86_64::_mm_setcsr(self.previous)
        };
        #[cfg(target_arch = "aarch64")]
        // SAFETY: restores the FP control register saved in `new`.
        unsafe {
            std::arch::asm!("msr fpcr, {}", in(reg) self.previous, options(nomem, nostack, preserves_flags))
        };
    }
}
pub use mlp::{Activation, Mlp, MlpScratch};
pub use normalize::{RewardScaler, RunningMeanStd};
