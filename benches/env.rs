//! Environment throughput: AUV and Pendulum steps per second on one core.
//!
//! `cargo bench --bench env`. Each iteration is a block of 1000 steps with a fixed
//! pseudo-random action sequence, resetting when an episode ends, so resets and layout
//! re-draws are included in their natural proportion.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use farm::env::Env;
use farm::env::auv::world::Difficulty;
use farm::env::auv::{AuvConfig, AuvEnv};
use farm::env::pendulum::{Pendulum, PendulumConfig};
use farm::rng::{Purpose, stream};
use rand::RngExt;
use std::hint::black_box;

const BLOCK: usize = 1000;

fn actions(env: &dyn Env) -> Vec<f32> {
    let spec = env.spec();
    let mut rng = stream(0, Purpose::ActionSampling);
    (0..BLOCK * spec.action_dim())
        .map(|i| {
            let k = i % spec.action_dim();
            rng.random_range(spec.action_low[k]..=spec.action_high[k])
        })
        .collect()
}

fn bench_env(c: &mut Criterion, name: &str, mut env: Box<dyn Env>) {
    let actions = actions(env.as_ref());
    let dim = env.spec().action_dim();
    let mut obs = vec![0.0f32; env.spec().observation_dim()];
    let mut rng = stream(0, Purpose::EnvReset);
    env.reset(&mut rng, &mut obs);
    let mut group = c.benchmark_group("env");
    group.throughput(Throughput::Elements(BLOCK as u64));
    group.bench_function(name, |b| {
        b.iter(|| {
            for action in actions.chunks_exact(dim) {
                let step = env.step(action, &mut obs);
                if step.done() {
                    env.reset(&mut rng, &mut obs);
                }
                black_box(step.reward);
            }
        })
    });
    group.finish();
}

fn env_steps(c: &mut Criterion) {
    bench_env(
        c,
        "auv_step_default",
        Box::new(AuvEnv::new(AuvConfig::default(), 0).unwrap()),
    );
    let hard = AuvConfig {
        difficulty: Difficulty::Hard,
        ..Default::default()
    };
    bench_env(c, "auv_step_hard", Box::new(AuvEnv::new(hard, 0).unwrap()));
    bench_env(
        c,
        "pendulum_step",
        Box::new(Pendulum::new(PendulumConfig::default()).unwrap()),
    );
}

criterion_group!(benches, env_steps);
criterion_main!(benches);
