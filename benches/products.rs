//! Microseconds per product at the shapes PPO runs on Pendulum with 256-256 networks and
//! 64-row minibatches (forward, weight gradients Aᵀ·B, input gradients A·Bᵀ) and when
//! acting on one observation; best of 5 timings. `cargo bench --bench products`.
//! Written to find which shapes a kernel change moves (docs/PERFORMANCE.md).

use farm::nn::linalg::{matmul, matmul_a_bt, matmul_at_b};
use std::hint::black_box;
use std::time::Instant;
/// One of `linalg`'s three products.
type P = fn(usize, usize, usize, &[f32], &[f32], &mut [f32], bool);
fn time(m: usize, k: usize, n: usize, f: P) -> f64 {
    let a: Vec<f32> = (0..m * k).map(|i| (i % 7) as f32 * 0.1).collect();
    let b: Vec<f32> = (0..k * n).map(|i| (i % 5) as f32 * 0.1).collect();
    let mut c = vec![0.0f32; m * n];
    let iters = (20_000_000 / (m * k * n).max(1)).clamp(200, 200_000);
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t = Instant::now();
        for _ in 0..iters {
            f(m, k, n, &a, &b, &mut c, false);
            black_box(&c);
        }
        best = best.min(t.elapsed().as_secs_f64() / iters as f64);
    }
    best * 1e6
}
fn main() {
    let shapes: [(&str, usize, usize, usize, P); 11] = [
        ("fwd 64x3x256", 64, 3, 256, matmul),
        ("fwd 64x256x256", 64, 256, 256, matmul),
        ("fwd 64x256x1", 64, 256, 1, matmul),
        ("wgrad 3x64x256", 3, 64, 256, matmul_at_b),
        ("wgrad 256x64x256", 256, 64, 256, matmul_at_b),
        ("wgrad 256x64x1", 256, 64, 1, matmul_at_b),
        ("igrad 64x256x256", 64, 256, 256, matmul_a_bt),
        ("igrad 64x1x256", 64, 1, 256, matmul_a_bt),
        ("act 1x3x256", 1, 3, 256, matmul),
        ("act 1x256x256", 1, 256, 256, matmul),
        ("act 1x256x1", 1, 256, 1, matmul),
    ];
    for (name, m, k, n, f) in shapes {
        println!("{name:20} {:8.2} us", time(m, k, n, f));
    }
}
