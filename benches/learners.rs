//! Learner throughput on one core, with the FLOP rate it implies.
//!
//! `cargo bench --bench learners`. Prints, for 256-256 networks on Pendulum:
//! * single-thread sgemm GFLOP/s of this machine (our `linalg::matmul`), at 64 and 256
//!   rows and at the few rows of acting (1) and of APPO's lockstep evaluation (5),
//! * PPO env steps/s (1 env, 2048-step rollouts, 10 epochs, minibatch 64) and GFLOP/s,
//! * APPO at the same settings with 5 lockstep evaluation episodes per update, and its
//!   throughput as a fraction of PPO's,
//! * SAC env steps/s (batch 256, one critic and one actor step per env step) and GFLOP/s.
//!
//! Each figure is the best of 3 runs (the least disturbed by the other core's work).

use farm::algo::{self, Algorithm, RunConfig};
use farm::env::EnvKind;
use farm::nn::linalg::{matmul, matmul_a_bt, matmul_at_b};
use std::hint::black_box;
use std::ops::ControlFlow;
use std::time::Instant;

const REPEATS: usize = 3;

fn best_seconds(mut f: impl FnMut()) -> f64 {
    (0..REPEATS)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// One of `linalg`'s three products.
type Product = fn(usize, usize, usize, &[f32], &[f32], &mut [f32], bool);

/// GFLOP/s of one of the three products, C (m×n) from A and B of m·k and k·n values.
fn rate(m: usize, k: usize, n: usize, product: Product) -> f64 {
    let a = vec![0.5f32; m * k];
    let b = vec![0.25f32; k * n];
    let mut c = vec![0.0f32; m * n];
    let iters = 2000;
    let seconds = best_seconds(|| {
        for _ in 0..iters {
            product(m, k, n, &a, &b, &mut c, false);
            black_box(&c);
        }
    });
    2.0 * (m * k * n * iters) as f64 / seconds / 1e9
}

fn sgemm(m: usize, k: usize, n: usize) -> f64 {
    rate(m, k, n, matmul)
}

fn train_seconds(config: &RunConfig) -> f64 {
    best_seconds(|| {
        algo::train(config, &mut |_| ControlFlow::Continue(())).expect("bench run trains");
    })
}

/// Multiply-adds of one forward pass of obs → 256 → 256 → out.
fn macs(input: usize, output: usize) -> f64 {
    (input * 256 + 256 * 256 + 256 * output) as f64
}

fn main() {
    let _flush = farm::nn::FlushSubnormals::new();
    println!(
        "single-thread sgemm:  64x256x256 {:.1} GFLOP/s, 256x256x256 {:.1} GFLOP/s",
        sgemm(64, 256, 256),
        sgemm(256, 256, 256)
    );
    // A minibatch's weight gradients (Aᵀ·B) and input gradients (A·Bᵀ).
    println!(
        "transposed, 64-row minibatch: A^T.B 256x64x256 {:.1} GFLOP/s, A.B^T 64x256x256 {:.1} GFLOP/s",
        rate(256, 64, 256, matmul_at_b),
        rate(64, 256, 256, matmul_a_bt)
    );
    // Acting on one observation and APPO's five lockstep evaluation episodes.
    println!(
        "few rows:  1x256x256 {:.1} GFLOP/s, 5x256x256 {:.1} GFLOP/s",
        sgemm(1, 256, 256),
        sgemm(5, 256, 256)
    );

    // PPO, Pendulum (obs 3, action 1), 256-256, 2048-step rollouts, 10 epochs × 32 minibatches.
    let mut ppo = RunConfig::defaults(Algorithm::Ppo, EnvKind::Pendulum);
    ppo.ppo.hidden = vec![256, 256];
    ppo.ppo.num_envs = 1;
    ppo.ppo.rollout = algo::ppo::Rollout::Steps(2048);
    ppo.ppo.minibatch_size = 64;
    ppo.ppo.update_epochs = 10;
    let rollouts = 3;
    ppo.budget.env_steps = Some(2048 * rollouts);
    let seconds = train_seconds(&ppo);
    let (actor, critic) = (macs(3, 1), macs(3, 1));
    // Per minibatch row: forward, then weight and input gradients (≈ 3 forward passes)
    // for both networks; per env step one actor forward and one batched critic forward.
    let macs_per_rollout = 10.0 * 2048.0 * 3.0 * (actor + critic) + 2048.0 * (actor + critic);
    let ppo_rate = (2048 * rollouts) as f64 / seconds;
    println!(
        "PPO  256-256, 2048-step rollouts, 10 epochs, minibatch 64: {:.0} env steps/s, {:.1} GFLOP/s",
        ppo_rate,
        2.0 * macs_per_rollout * rollouts as f64 / seconds / 1e9
    );

    let mut appo = ppo.clone();
    appo.algorithm = Algorithm::Appo;
    appo.appo.eval_episodes = 5;
    let appo_rate = (2048 * rollouts) as f64 / train_seconds(&appo);
    println!(
        "APPO same settings, 5 evaluation episodes per update: {:.0} env steps/s ({:.0} % of PPO)",
        appo_rate,
        100.0 * appo_rate / ppo_rate
    );

    // SAC, Pendulum, 256-256, batch 256, policy and critic step every env step.
    let mut sac = RunConfig::defaults(Algorithm::Sac, EnvKind::Pendulum);
    sac.sac.learning_starts = 256;
    let gradient_steps = 400;
    sac.budget.env_steps = Some(256 + gradient_steps);
    let seconds = train_seconds(&sac);
    let (actor, q) = (macs(3, 2), macs(4, 1));
    // Target (actor + 2 Q forwards), critic (2 Q forward + backward), actor step (actor
    // forward/backward, 2 Q forwards and input-only backwards), in multiply-adds per row.
    let macs_per_step = 256.0 * (4.0 * actor + 12.0 * q);
    println!(
        "SAC  256-256, batch 256, one gradient step per env step: {:.0} env steps/s, {:.1} GFLOP/s",
        gradient_steps as f64 / seconds,
        2.0 * macs_per_step * gradient_steps as f64 / seconds / 1e9
    );
}
