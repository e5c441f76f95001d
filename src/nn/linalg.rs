//! Dense products on row-major f32 matrices, through the `gemm` crate.
//!
//! Three shapes cover an MLP's forward and backward passes without copying a transpose:
//! `C = A·B` (forward), `C = Aᵀ·B` (weight gradients) and `C = A·Bᵀ` (input gradients);
//! the transposes are expressed as strides. Single-threaded (`Parallelism::None`):
//! parallelism is across runs, never inside one.

/// C (m×n) = A (m×k) · B (k×n), or C += … when `accumulate`.
pub fn matmul(m: usize, k: usize, n: usize, a: &[f32], b: &[f32], c: &mut [f32], accumulate: bool) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n);
    // SAFETY: the asserts bound every index the strides reach.
    unsafe {
        raw(
            m,
            k,
            n,
            a,
            (k as isize, 1),
            b,
            (n as isize, 1),
            c,
            accumulate,
        )
    }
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
    // SAFETY: as above; element (i, j) of Aᵀ is a[j·m + i].
    unsafe {
        raw(
            m,
            k,
            n,
            a,
            (1, m as isize),
            b,
            (n as isize, 1),
            c,
            accumulate,
        )
    }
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
    // SAFETY: as above; element (i, j) of Bᵀ is b[j·k + i].
    unsafe {
        raw(
            m,
            k,
            n,
            a,
            (k as isize, 1),
            b,
            (1, k as isize),
            c,
            accumulate,
        )
    }
}

/// `a_strides` and `b_strides` are (row stride, column stride).
#[allow(clippy::too_many_arguments)]
unsafe fn raw(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    a_strides: (isize, isize),
    b: &[f32],
    b_strides: (isize, isize),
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
    // gemm computes dst := alpha·dst + beta·lhs·rhs, reading dst only if asked to.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_strides.1,
            a_strides.0,
            b.as_ptr(),
            b_strides.1,
            b_strides.0,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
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
                c[i * n + j] = (0..k).map(|p| a(i, p) * b(p, j)).sum();
            }
        }
        c
    }

    fn close(x: &[f32], y: &[f32]) -> bool {
        x.iter()
            .zip(y)
            .all(|(a, b)| (a - b).abs() < 1e-4 * (1.0 + b.abs()))
    }

    #[test]
    fn the_three_products_agree_with_the_definition() {
        let (m, k, n) = (5, 7, 3);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
        let mut c = vec![0.0; m * n];
        matmul(m, k, n, &a, &b, &mut c, false);
        assert!(close(
            &c,
            &naive(m, k, n, |i, p| a[i * k + p], |p, j| b[p * n + j])
        ));

        // Aᵀ·B with A stored k×m.
        let at: Vec<f32> = (0..k * m).map(|i| (i as f32 * 0.23).sin()).collect();
        matmul_at_b(m, k, n, &at, &b, &mut c, false);
        assert!(close(
            &c,
            &naive(m, k, n, |i, p| at[p * m + i], |p, j| b[p * n + j])
        ));

        // A·Bᵀ with B stored n×k, accumulated onto what is there.
        let bt: Vec<f32> = (0..n * k).map(|i| (i as f32 * 0.71).cos()).collect();
        let before = c.clone();
        matmul_a_bt(m, k, n, &a, &bt, &mut c, true);
        let product = naive(m, k, n, |i, p| a[i * k + p], |p, j| bt[j * k + p]);
        let expected: Vec<f32> = before.iter().zip(&product).map(|(x, y)| x + y).collect();
        assert!(close(&c, &expected));
    }
}
