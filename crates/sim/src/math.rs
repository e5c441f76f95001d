//! The transcendental functions of every computation whose result is stored: the `libm`
//! crate's pure-Rust implementations, one source on every platform.
//!
//! **Numerics invariant:** nothing in the crate calls the platform's libm (`f64::sin`,
//! `f32::exp`, …): glibc, musl and macOS differ in the last bits, and glibc itself picks
//! FMA or non-FMA variants by CPU. `clippy.toml` disallows those methods crate-wide.
//! (`powi` stays: it is repeated multiplication, the same IEEE operations everywhere.)

/// sin x.
#[inline]
pub fn sin(x: f64) -> f64 {
    libm::sin(x)
}

/// cos x.
#[inline]
pub fn cos(x: f64) -> f64 {
    libm::cos(x)
}

/// (sin x, cos x).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// The angle of (x, y), in (−π, π].
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// eˣ.
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// eˣ in f32.
#[inline]
pub fn expf(x: f32) -> f32 {
    libm::expf(x)
}

/// ln x.
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}

/// ln x in f32.
#[inline]
pub fn lnf(x: f32) -> f32 {
    libm::logf(x)
}

/// log₁₀ x.
#[inline]
pub fn log10(x: f64) -> f64 {
    libm::log10(x)
}

/// log₂ x.
#[inline]
pub fn log2(x: f64) -> f64 {
    libm::log2(x)
}

/// xʸ.
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    libm::pow(x, y)
}
