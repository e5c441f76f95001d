//! `Env::step` must not allocate: a counting global allocator proves it.

use farm::env::Env;
use farm::env::auv::world::Difficulty;
use farm::env::auv::{AuvConfig, AuvEnv};
use farm::env::pendulum::{Pendulum, PendulumConfig};
use farm::rng::{Purpose, stream};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `steps` steps of `env` (with resets between episodes), after a
/// warm-up of the same length.
fn allocations_while_stepping(env: &mut dyn Env, steps: usize, count_resets: bool) -> usize {
    let mut obs = vec![0.0f32; env.spec().observation_dim()];
    let mut rng = stream(0, Purpose::EnvReset);
    let action = vec![0.7f32; env.spec().action_dim()];
    let mut run = |env: &mut dyn Env, obs: &mut [f32]| {
        let mut counted = 0;
        env.reset(&mut rng, obs);
        for _ in 0..steps {
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            let step = env.step(&action, obs);
            counted += ALLOCATIONS.load(Ordering::Relaxed) - before;
            if step.done() {
                let before = ALLOCATIONS.load(Ordering::Relaxed);
                env.reset(&mut rng, obs);
                if count_resets {
                    counted += ALLOCATIONS.load(Ordering::Relaxed) - before;
                }
            }
        }
        counted
    };
    run(env, &mut obs);
    run(env, &mut obs)
}

#[test]
fn auv_step_and_reset_do_not_allocate() {
    // Hard re-draws the layout every 10 episodes, so resets rebuild the world too.
    let config = AuvConfig {
        difficulty: Difficulty::Hard,
        ..Default::default()
    };
    let mut env = AuvEnv::new(config, 3).unwrap();
    assert_eq!(allocations_while_stepping(&mut env, 20_000, true), 0);
}

#[test]
fn pendulum_step_does_not_allocate() {
    let mut env = Pendulum::new(PendulumConfig::default()).unwrap();
    assert_eq!(allocations_while_stepping(&mut env, 2_000, true), 0);
}
