//! Dense products on row-major f32 matrices with one fixed arithmetic on every CPU.
//!
//! Three shapes cover an MLP's forward and backward passes without copying a transpose:
//! `C = A·B` (forward), `C = Aᵀ·B` (weight gradients) and `C = A·Bᵀ` (input gradients);
//! the transposes are expressed as strides. Single-threaded: parallelism is across runs,
//! never inside one.
//!
//! **Numerics invariant** (what makes a run's bits independent of the CPU): every output
//! element is one chain of fused multiply-adds in increasing k,
//!
//! ```text
//! c ← (accumulate ? C[i,j] : 0);   for p in 0..k { c ← fma(A[i,p], B[p,j], c) };   C[i,j] ← c
//! ```
//!
//! Vector code runs this chain for 16 adjacent output columns at once, one column per
//! lane; no sum is ever split across lanes, blocks or threads. An IEEE fma is correctly
//! rounded, so the scalar, AVX2, AVX-512 and NEON copies of the one generic body below
//! (compiled with different target features) give the same bits, whatever their width
//! or blocking — `tests/numerics.rs` checks it on every path the machine has.

use super::simd::{self, SimdPath};
use std::cell::RefCell;

/// Output columns per micro-kernel: one AVX-512 register, two AVX2, four NEON.
const NR: usize = 16;
/// Output rows per micro-kernel: 12 AVX2 accumulators, leaving registers for B and A.
const MR: usize = 6;
/// Below this many rows, a row-major B is read in place, row by row, instead of packed
/// (packing copies all of B, which at one row costs as much as the product).
const PACK_MIN_ROWS: usize = 8;
/// Nor is anything packed for a short k (an input layer of three observations, the
/// outer product of a one-output head's gradient): B's few rows stay in L1 anyway.
const PACK_MIN_K: usize = 16;

/// C (m×n) = A (m×k) · B (k×n), or C += … when `accumulate`.
pub fn matmul(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], c: &mut [f32], accumulate: bool) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    product(m, k, n, a, (k, 1), b, (n, 1), c, accumulate);
}

/// C (m×n) = Aᵀ · B where A is stored k×m and B is k×n, or C += … when `accumulate`.
pub fn matmul_at_b(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    b: &[f32],
    c: &mut [f32],
    accumulate: bool,
) {
    assert!(a.len() >= k * m && b.len() >= k * n && c.len() >= m * n);
    // Element (i, p) of Aᵀ is a[p·m + i].
    product(m, k, n, a, (1, m), b, (n, 1), c, accumulate);
}

/// C (m×n) = A · Bᵀ where A is m×k and B is stored n×k, or C += … when `accumulate`.
pub fn matmul_a_bt(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    b: &[f32],
    c: &mut [f32],
    accumulate: bool,
) {
    assert!(a.len() >= m * k && b.len() >= n * k && c.len() >= m * n);
    // Element (p, j) of Bᵀ is b[j·k + p].
    product(m, k, n, a, (k, 1), b, (1, k), c, accumulate);
}

/// A matrix operand: element (r, c) is `data[r·strides.0 + c·strides.1]`.
#[derive(Clone, Copy)]
struct Operand<'a> {
    data: &'a [f32],
    strides: (usize, usize),
}

impl Operand<'_> {
    #[inline(always)]
    fn at(&self, row: usize, col: usize) -> f32 {
        self.data[row * self.strides.0 + col * self.strides.1]
    }

    /// The same values read as the transpose.
    fn transposed(self) -> Self {
        Operand {
            data: self.data,
            strides: (self.strides.1, self.strides.0),
        }
    }
}

thread_local! {
    /// Packed operands: A's rows in blocks of MR (k×MR each, zero-padded) and one panel of
    /// B (k×NR, zero-padded). Grown once per thread, then reused, so a warm product
    /// allocates nothing.
    static SCRATCH: RefCell<(Vec<f32>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// Dispatches to the copy of [`product_body`] compiled for the selected [`SimdPath`].
#[allow(clippy::too_many_arguments)]
fn product(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    a_strides: (usize, usize),
    b: &[f32],
    b_strides: (usize, usize),
    c: &mut [f32],
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(0.0);
        }
        return;
    }
    let mut a = Operand {
        data: a,
        strides: a_strides,
    };
    let mut b = Operand {
        data: b,
        strides: b_strides,
    };
    let (mut m, mut n, mut c_strides) = (m, n, (n, 1));
    // Some shapes are cheaper as Cᵀ = Bᵀ·Aᵀ, with C written by stride. The chains are the
    // same, since fma(a, b, c) = fma(b, a, c) exactly.
    let transpose = if n < NR / 2 {
        // A narrow C (a value head, one action) would fill one of NR lanes: lanes across
        // C's rows instead — unless A's rows are in memory, where `product_body` runs the
        // chains scalar, many at once, with no packing.
        a.strides.1 != 1 && m > n
    } else {
        // A·Bᵀ with B the larger (a minibatch's input gradient through a weight matrix):
        // packing transposes B value by value, k·n of them; transposed, the product
        // packs A's k·m and writes C's m·n by stride, fewer scattered moves when m < n.
        b.strides.1 != 1 && a.strides.1 == 1 && m < n && m >= PACK_MIN_ROWS
    };
    if transpose {
        (a, b) = (b.transposed(), a.transposed());
        (m, n, c_strides) = (n, m, (1, n));
    }
    SCRATCH.with_borrow_mut(|(a_packed, panel)| {
        let blocks = m.div_ceil(MR);
        if a_packed.len() < blocks * MR * k {
            a_packed.resize(blocks * MR * k, 0.0);
        }
        let panels = n.div_ceil(NR);
        if panel.len() < panels * k * NR {
            panel.resize(panels * k * NR, 0.0);
        }
        let (a_packed, panel) = (
            &mut a_packed[..blocks * MR * k],
            &mut panel[..panels * k * NR],
        );
        match simd::path() {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `simd::path` selects AVX-512 only where the CPU has it.
            SimdPath::Avx512 => unsafe {
                product_avx512(m, k, n, a, b, c, c_strides, accumulate, a_packed, panel)
            },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `simd::path` selects AVX2 only where the CPU has AVX2 and FMA.
            SimdPath::Avx2 => unsafe {
                product_avx2(m, k, n, a, b, c, c_strides, accumulate, a_packed, panel)
            },
            // NEON and FMA are baseline on aarch64: the plain build is the NEON copy.
            SimdPath::Neon => product_body::<HardwareFma>(
                m, k, n, a, b, c, c_strides, accumulate, a_packed, panel,
            ),
            _ => product_body::<SoftwareFma>(
                m, k, n, a, b, c, c_strides, accumulate, a_packed, panel,
            ),
        }
    });
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn product_avx512(
    m: usize,
    k: usize,
    n: usize,
    a: Operand,
    b: Operand,
    c: &mut [f32],
    c_strides: (usize, usize),
    accumulate: bool,
    a_packed: &mut [f32],
    panel: &mut [f32],
) {
    product_body::<HardwareFma>(m, k, n, a, b, c, c_strides, accumulate, a_packed, panel)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn product_avx2(
    m: usize,
    k: usize,
    n: usize,
    a: Operand,
    b: Operand,
    c: &mut [f32],
    c_strides: (usize, usize),
    accumulate: bool,
    a_packed: &mut [f32],
    panel: &mut [f32],
) {
    product_body::<HardwareFma>(m, k, n, a, b, c, c_strides, accumulate, a_packed, panel)
}

/// How a fused multiply-add is computed; both give the correctly rounded a·b + c.
trait Fma {
    fn fma(a: f32, b: f32, c: f32) -> f32;
}

/// The instruction (`vfmadd`, `fmla`), in copies compiled with FMA enabled.
struct HardwareFma;
impl Fma for HardwareFma {
    #[inline(always)]
    #[allow(clippy::disallowed_methods)] // an instruction here, never a libm call
    fn fma(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

/// Pure-Rust fma for CPUs without the instruction (never the platform's libm).
struct SoftwareFma;
impl Fma for SoftwareFma {
    #[inline(always)]
    fn fma(a: f32, b: f32, c: f32) -> f32 {
        libm::fmaf(a, b, c)
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn product_body<F: Fma>(
    m: usize,
    k: usize,
    n: usize,
    a: Operand,
    b: Operand,
    c: &mut [f32],
    c_strides: (usize, usize),
    accumulate: bool,
    a_packed: &mut [f32],
    panel: &mut [f32],
) {
    if n < NR / 2 && a.strides.1 == 1 && c_strides.1 == 1 {
        narrow::<F>(m, k, n, a, b, c, c_strides.0, accumulate);
        return;
    }
    if (m < PACK_MIN_ROWS || k < PACK_MIN_K) && b.strides.1 == 1 && c_strides.1 == 1 {
        few_rows::<F>(m, k, n, a, b, c, c_strides.0, accumulate);
        return;
    }
    // A in blocks of MR rows, each k×MR: the kernel reads MR values per k step, adjacent.
    for (block, packed) in a_packed.chunks_exact_mut(MR * k).enumerate() {
        let i0 = block * MR;
        if i0 + MR <= m && a.strides.1 == 1 {
            // Row-major A: MR rows of memory, each cut to exactly k (no bounds checks).
            let rows: [&[f32]; MR] =
                std::array::from_fn(|r| &a.data[(i0 + r) * a.strides.0..][..k]);
            for (p, column) in packed.chunks_exact_mut(MR).enumerate() {
                for (value, row) in column.iter_mut().zip(&rows) {
                    *value = row[p];
                }
            }
        } else if i0 + MR <= m && a.strides.0 == 1 {
            // Aᵀ stored row-major (a weight gradient's inputs): MR adjacent values per k.
            for (p, column) in packed.chunks_exact_mut(MR).enumerate() {
                let from = p * a.strides.1 + i0;
                column.copy_from_slice(<&[f32; MR]>::try_from(&a.data[from..from + MR]).unwrap());
            }
        } else {
            for p in 0..k {
                for r in 0..MR {
                    let i = i0 + r;
                    packed[p * MR + r] = if i < m { a.at(i, p) } else { 0.0 };
                }
            }
        }
    }
    // B in panels of NR columns, each k×NR (zero-padded past n), packed with reads that run
    // along B's memory. Read in place, B's rows lie a power-of-two stride apart and fall
    // into a few L1 sets; packed, each panel streams through in order.
    for (index, packed) in panel.chunks_exact_mut(NR * k).enumerate() {
        let j0 = index * NR;
        let width = NR.min(n - j0);
        if width < NR {
            packed.fill(0.0);
        }
        if b.strides.1 == 1 && width == NR {
            // Fixed-size copies: a runtime length would make each a call to memcpy.
            for p in 0..k {
                let from = p * b.strides.0 + j0;
                let row: &[f32; NR] = b.data[from..from + NR].try_into().unwrap();
                packed[p * NR..(p + 1) * NR].copy_from_slice(row);
            }
        } else if b.strides.1 == 1 {
            for p in 0..k {
                let from = p * b.strides.0 + j0;
                packed[p * NR..p * NR + width].copy_from_slice(&b.data[from..from + width]);
            }
        } else if b.strides.0 == 1 && width == NR {
            // Bᵀ stored row-major (an input gradient's weights): the panel's NR columns are
            // NR rows of memory, each cut to exactly k so the reads need no bounds checks.
            let columns: [&[f32]; NR] =
                std::array::from_fn(|col| &b.data[(j0 + col) * b.strides.1..][..k]);
            for (p, row) in packed.chunks_exact_mut(NR).enumerate() {
                for (value, column) in row.iter_mut().zip(&columns) {
                    *value = column[p];
                }
            }
        } else {
            for col in 0..width {
                let column = &b.data[(j0 + col) * b.strides.1..];
                for p in 0..k {
                    packed[p * NR + col] = column[p * b.strides.0];
                }
            }
        }
    }
    // Each block of A (k×MR, in L1) against every panel of B in turn.
    for (block, a_block) in a_packed.chunks_exact(MR * k).enumerate() {
        let i0 = block * MR;
        let rows = MR.min(m - i0);
        for (index, b_panel) in panel.chunks_exact(NR * k).enumerate() {
            let j0 = index * NR;
            let out = &mut c[i0 * c_strides.0 + j0 * c_strides.1..];
            let block = Block {
                a: a_block,
                b: b_panel,
                b_stride: NR,
                k,
                width: NR.min(n - j0),
            };
            match rows {
                6 => block.run::<F, 6>(out, c_strides, accumulate),
                5 => block.run::<F, 5>(out, c_strides, accumulate),
                4 => block.run::<F, 4>(out, c_strides, accumulate),
                3 => block.run::<F, 3>(out, c_strides, accumulate),
                2 => block.run::<F, 2>(out, c_strides, accumulate),
                _ => block.run::<F, 1>(out, c_strides, accumulate),
            }
        }
    }
}

/// A narrow C (fewer than NR/2 columns: a value head, one action) with A's rows in
/// memory: each element's chain in scalar FMAs, eight rows at a time so that eight
/// independent chains hide the latency, A's rows read in place. Lanes across C's few
/// columns would sit mostly empty, and lanes across its rows would need A transposed,
/// as many moves as there are multiply-adds.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn narrow<F: Fma>(
    m: usize,
    k: usize,
    n: usize,
    a: Operand,
    b: Operand,
    c: &mut [f32],
    c_row: usize,
    accumulate: bool,
) {
    let mut i0 = 0;
    while i0 < m {
        if i0 + NARROW_ROWS <= m {
            narrow_rows::<F, NARROW_ROWS>(i0, k, n, a, b, c, c_row, accumulate);
            i0 += NARROW_ROWS;
        } else {
            narrow_rows::<F, 1>(i0, k, n, a, b, c, c_row, accumulate);
            i0 += 1;
        }
    }
}

/// Rows of A per [`narrow`] step: eight chains in flight, two FMA units of latency four.
const NARROW_ROWS: usize = 8;

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn narrow_rows<F: Fma, const ROWS: usize>(
    i0: usize,
    k: usize,
    n: usize,
    a: Operand,
    b: Operand,
    c: &mut [f32],
    c_row: usize,
    accumulate: bool,
) {
    let rows: [*const f32; ROWS] =
        std::array::from_fn(|r| a.data[(i0 + r) * a.strides.0..][..k].as_ptr());
    for j in 0..n {
        let mut acc: [f32; ROWS] = if accumulate {
            std::array::from_fn(|r| c[(i0 + r) * c_row + j])
        } else {
            [0.0; ROWS]
        };
        let column = &b.data[j * b.strides.1..];
        assert!(column.len() > (k - 1) * b.strides.0);
        for p in 0..k {
            // SAFETY: asserted above (B's column j holds k values at its stride) and
            // each row pointer starts a slice of exactly k values.
            let w = unsafe { *column.get_unchecked(p * b.strides.0) };
            for (value, row) in acc.iter_mut().zip(&rows) {
                *value = F::fma(unsafe { *row.add(p) }, w, *value);
            }
        }
        for (r, &value) in acc.iter().enumerate() {
            c[(i0 + r) * c_row + j] = value;
        }
    }
}

/// Few rows (acting on one observation, a lockstep evaluation), B and C row-major: the
/// same chains with nothing packed, in tiles of ROWS rows × BLOCKS·NR columns held in
/// registers across all of k. A tile has 8–12 AVX2 registers of independent chains, enough
/// to hide the FMA latency, and each row of B it loads serves all its rows (the axpy
/// order this replaces loaded and stored C at every k step). Columns past the last whole
/// NR run in axpy order.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn few_rows<F: Fma>(
    m: usize,
    k: usize,
    n: usize,
    a: Operand,
    b: Operand,
    c: &mut [f32],
    c_row: usize,
    accumulate: bool,
) {
    let whole = n / NR * NR;
    let mut i0 = 0;
    while i0 < m {
        let rows = (m - i0).min(MR);
        let tiles = Tiles {
            k,
            a,
            i0,
            b,
            c_row,
            accumulate,
        };
        // Wide tiles where the rows are few, then single blocks up to the last whole NR.
        let mut j0 = match rows {
            1 => tiles.run::<F, 1, 4>(c, 0, whole),
            2 => tiles.run::<F, 2, 2>(c, 0, whole),
            3 => tiles.run::<F, 3, 2>(c, 0, whole),
            _ => 0,
        };
        j0 = match rows {
            1 => tiles.run::<F, 1, 1>(c, j0, whole),
            2 => tiles.run::<F, 2, 1>(c, j0, whole),
            3 => tiles.run::<F, 3, 1>(c, j0, whole),
            4 => tiles.run::<F, 4, 1>(c, j0, whole),
            5 => tiles.run::<F, 5, 1>(c, j0, whole),
            _ => tiles.run::<F, 6, 1>(c, j0, whole),
        };
        debug_assert_eq!(j0, whole);
        for i in i0..i0 + rows {
            let row = &mut c[i * c_row + whole..i * c_row + n];
            if !accumulate {
                row.fill(0.0);
            }
            for p in 0..k {
                let x = a.at(i, p);
                let weights = &b.data[p * b.strides.0 + whole..p * b.strides.0 + n];
                for (value, &w) in row.iter_mut().zip(weights) {
                    *value = F::fma(x, w, *value);
                }
            }
        }
        i0 += rows;
    }
}

/// The rows from `i0` of [`few_rows`]' product, tiled along C's columns.
struct Tiles<'a> {
    k: usize,
    a: Operand<'a>,
    i0: usize,
    b: Operand<'a>,
    c_row: usize,
    accumulate: bool,
}

impl Tiles<'_> {
    /// Tiles of ROWS × BLOCKS·NR from column `j0` while one fits before `end`; returns
    /// the first column not computed.
    #[inline(always)]
    fn run<F: Fma, const ROWS: usize, const BLOCKS: usize>(
        &self,
        c: &mut [f32],
        mut j0: usize,
        end: usize,
    ) -> usize {
        let (k, b_row) = (self.k, self.b.strides.0);
        while j0 + BLOCKS * NR <= end {
            assert!((k - 1) * b_row + j0 + BLOCKS * NR <= self.b.data.len());
            let mut acc = [[[0.0f32; NR]; BLOCKS]; ROWS];
            for (r, row) in acc.iter_mut().enumerate() {
                let start = (self.i0 + r) * self.c_row + j0;
                let out: &[f32] = &c[start..start + BLOCKS * NR];
                if self.accumulate {
                    for (block, values) in row.iter_mut().zip(out.chunks_exact(NR)) {
                        *block = values.try_into().unwrap();
                    }
                }
            }
            let b = self.b.data.as_ptr();
            for p in 0..k {
                // SAFETY: asserted above: row p of B holds BLOCKS·NR values from j0.
                let b_values: [[f32; NR]; BLOCKS] = unsafe {
                    b.add(p * b_row + j0)
                        .cast::<[[f32; NR]; BLOCKS]>()
                        .read_unaligned()
                };
                for (r, row) in acc.iter_mut().enumerate() {
                    let x = self.a.at(self.i0 + r, p);
                    for (block, weights) in row.iter_mut().zip(&b_values) {
                        for (value, &w) in block.iter_mut().zip(weights) {
                            *value = F::fma(x, w, *value);
                        }
                    }
                }
            }
            for (r, row) in acc.iter().enumerate() {
                let start = (self.i0 + r) * self.c_row + j0;
                for (out, block) in c[start..start + BLOCKS * NR].chunks_exact_mut(NR).zip(row) {
                    let out: &mut [f32; NR] = out.try_into().unwrap();
                    *out = *block;
                }
            }
            j0 += BLOCKS * NR;
        }
        j0
    }
}

/// A ROWS×NR block of C: a packed block of A (k×MR) against `width` columns of B, read
/// as rows of NR values `b_stride` apart (a packed panel, or B itself when row-major).
struct Block<'a> {
    a: &'a [f32],
    b: &'a [f32],
    b_stride: usize,
    k: usize,
    width: usize,
}

impl Block<'_> {
    #[inline(always)]
    fn run<F: Fma, const ROWS: usize>(
        &self,
        c: &mut [f32],
        (row_stride, col_stride): (usize, usize),
        accumulate: bool,
    ) {
        assert!(ROWS <= MR && self.a.len() >= self.k * MR);
        assert!(c.len() > (ROWS - 1) * row_stride + (self.width - 1) * col_stride);
        let mut acc = [[0.0f32; NR]; ROWS];
        if accumulate && col_stride == 1 && self.width == NR {
            for (r, row) in acc.iter_mut().enumerate() {
                let start = r * row_stride;
                *row = c[start..start + NR].try_into().unwrap();
            }
        } else if accumulate {
            for (r, row) in acc.iter_mut().enumerate() {
                for (col, value) in row[..self.width].iter_mut().enumerate() {
                    *value = c[r * row_stride + col * col_stride];
                }
            }
        }
        let (a, b) = (self.a.as_ptr(), self.b.as_ptr());
        for p in 0..self.k {
            // SAFETY: `product_body` asserts B holds k rows of NR at `b_stride`, and the
            // packed A block k×MR (asserted above).
            let b_row: [f32; NR] = unsafe {
                b.add(p * self.b_stride)
                    .cast::<[f32; NR]>()
                    .read_unaligned()
            };
            for (r, row) in acc.iter_mut().enumerate() {
                // SAFETY: r < ROWS ≤ MR and p < k.
                let a = unsafe { *a.add(p * MR + r) };
                for (value, &b) in row.iter_mut().zip(&b_row) {
                    *value = F::fma(a, b, *value);
                }
            }
        }
        for (r, row) in acc.iter().enumerate() {
            if col_stride == 1 && self.width == NR {
                let start = r * row_stride;
                let out: &mut [f32; NR] = (&mut c[start..start + NR]).try_into().unwrap();
                *out = *row;
            } else if col_stride == 1 {
                let start = r * row_stride;
                c[start..start + self.width].copy_from_slice(&row[..self.width]);
            } else {
                for (col, &value) in row[..self.width].iter().enumerate() {
                    c[r * row_stride + col * col_stride] = value;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(
        m: usize,
        k: usize,
        n: usize,
        a: impl Fn(usize, usize) -> f32,
        b: impl Fn(usize, usize) -> f32,
    ) -> Vec<f32> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).fold(0.0f32, |acc, p| libm::fmaf(a(i, p), b(p, j), acc));
            }
        }
        c
    }

    fn wave(len: usize, step: f32) -> Vec<f32> {
        (0..len).map(|i| libm::sinf(i as f32 * step)).collect()
    }

    #[test]
    fn the_three_products_are_the_definitions_fma_chain_bit_for_bit() {
        // Shapes on both sides of the block sizes, one-row and packed, with remainders.
        for (m, k, n) in [
            (5, 7, 3),
            (1, 33, 40),
            (7, 5, 17),
            (13, 64, 35),
            (64, 9, 16),
            (64, 20, 1),
            (37, 11, 5),
            (3, 4, 1),
            // The few-rows tiles: wide ones, single blocks, a tail under NR.
            (1, 33, 140),
            (2, 9, 70),
            (3, 6, 99),
            (4, 5, 40),
            (6, 12, 33),
            (7, 8, 81),
            // A·Bᵀ computed as (B·Aᵀ)ᵀ: m ≥ 8 rows and fewer rows than columns.
            (9, 17, 40),
            // Narrow C from row-major A: eight-row steps and single rows.
            (19, 30, 1),
            (8, 3, 7),
            (1, 40, 2),
            // Short k, many rows: the few-rows tiles without packing.
            (20, 3, 50),
            (13, 1, 33),
            // Packed blocks with a last panel under NR on either side of 64 rows.
            (64, 20, 40),
            (65, 20, 40),
        ] {
            let a = wave(m * k, 0.37);
            let b = wave(k * n, 0.11);
            let mut c = vec![0.0; m * n];
            matmul(m, k, n, &a, &b, &mut c, false);
            assert_eq!(c, naive(m, k, n, |i, p| a[i * k + p], |p, j| b[p * n + j]));

            // Aᵀ·B with A stored k×m.
            let at = wave(k * m, 0.23);
            matmul_at_b(m, k, n, &at, &b, &mut c, false);
            assert_eq!(c, naive(m, k, n, |i, p| at[p * m + i], |p, j| b[p * n + j]));

            // A·Bᵀ with B stored n×k, accumulated onto what is there: the chain starts
            // from C's value.
            let bt = wave(n * k, 0.71);
            let before = c.clone();
            matmul_a_bt(m, k, n, &a, &bt, &mut c, true);
            let expected: Vec<f32> = (0..m * n)
                .map(|e| {
                    let (i, j) = (e / n, e % n);
                    (0..k).fold(before[e], |acc, p| {
                        libm::fmaf(a[i * k + p], bt[j * k + p], acc)
                    })
                })
                .collect();
            assert_eq!(c, expected);
        }
    }
}
