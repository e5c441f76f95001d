//! Which copy of the numeric kernels runs: chosen once per process from the CPU, or forced
//! with `FARM_SIMD=scalar|avx2|avx512|neon` (refused where the CPU lacks it).
//!
//! The choice changes speed only, never a result: every path computes the same IEEE
//! operations in the same order (`linalg`'s numerics invariant), and `tests/numerics.rs`
//! runs training under every path the machine has and requires identical bits.

use std::sync::OnceLock;

/// A code path of the numeric kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdPath {
    /// Portable code, fma in software: any CPU (slow; for checking the others).
    Scalar,
    /// x86-64 with AVX2 and FMA.
    Avx2,
    /// x86-64 with AVX-512F (and AVX2, FMA).
    Avx512,
    /// aarch64 (NEON and FMA are part of the base architecture).
    Neon,
}

impl SimdPath {
    /// Every path, in the order `FARM_SIMD` names them.
    pub const ALL: [SimdPath; 4] = [
        SimdPath::Scalar,
        SimdPath::Avx2,
        SimdPath::Avx512,
        SimdPath::Neon,
    ];

    /// The name `FARM_SIMD` takes.
    pub fn name(self) -> &'static str {
        match self {
            SimdPath::Scalar => "scalar",
            SimdPath::Avx2 => "avx2",
            SimdPath::Avx512 => "avx512",
            SimdPath::Neon => "neon",
        }
    }

    /// Whether this CPU can run the path.
    pub fn supported(self) -> bool {
        match self {
            SimdPath::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            SimdPath::Avx2 => {
                std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            SimdPath::Avx512 => {
                std::is_x86_feature_detected!("avx512f")
                    && std::is_x86_feature_detected!("avx2")
                    && std::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "aarch64")]
            SimdPath::Neon => true,
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }

    /// The fastest path this CPU has.
    pub fn best() -> SimdPath {
        [SimdPath::Avx512, SimdPath::Avx2, SimdPath::Neon]
            .into_iter()
            .find(|p| p.supported())
            .unwrap_or(SimdPath::Scalar)
    }

    /// The paths this CPU can run.
    pub fn available() -> Vec<SimdPath> {
        SimdPath::ALL
            .into_iter()
            .filter(|p| p.supported())
            .collect()
    }

    /// The path `FARM_SIMD`'s value names, if this CPU has it.
    pub fn parse(value: &str) -> Result<SimdPath, String> {
        let path = SimdPath::ALL
            .into_iter()
            .find(|p| p.name() == value)
            .ok_or_else(|| {
                format!("FARM_SIMD={value}: unknown path (scalar, avx2, avx512 or neon)")
            })?;
        if !path.supported() {
            let here: Vec<_> = SimdPath::available().iter().map(|p| p.name()).collect();
            return Err(format!(
                "FARM_SIMD={value}: this CPU cannot run it (it can: {})",
                here.join(", ")
            ));
        }
        Ok(path)
    }

    /// Whether the wide element-wise copies (AVX2) may run.
    pub(crate) fn wide_x86(self) -> bool {
        matches!(self, SimdPath::Avx2 | SimdPath::Avx512)
    }
}

static PATH: OnceLock<Result<SimdPath, String>> = OnceLock::new();

/// The path of this process: `FARM_SIMD`'s if set (an error if it is invalid or
/// unsupported), else [`SimdPath::best`].
pub fn selected() -> Result<SimdPath, String> {
    PATH.get_or_init(|| match std::env::var("FARM_SIMD") {
        Ok(value) if !value.is_empty() => SimdPath::parse(&value),
        _ => Ok(SimdPath::best()),
    })
    .clone()
}

/// The path the kernels run. The binary checks [`selected`] at start-up (a bad
/// `FARM_SIMD` is exit 2); a library user who sets a bad one gets this panic.
#[inline]
pub fn path() -> SimdPath {
    match PATH.get() {
        Some(Ok(path)) => *path,
        _ => selected().unwrap_or_else(|message| panic!("{message}")),
    }
}
