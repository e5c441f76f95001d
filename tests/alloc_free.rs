//! `Env::step` must not allocate: a counting global allocator proves it.

use farm::env::Env;
use farm::env::auv::world::Difficulty;
use farm::env::auv::{AuvConfig, AuvEnv};
use farm::env::pendulum::{Pendulum, PendulumConfig};
use farm::rng::{Purpose, stream};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Per thread, so tests running in parallel do not count each other's allocations.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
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
            let before = allocations();
            let step = env.step(&action, obs);
            counted += allocations() - before;
            if step.done() {
                let before = allocations();
                env.reset(&mut rng, obs);
                if count_resets {
                    counted += allocations() - before;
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

/// A one-row forward (how a policy acts during rollouts) allocates nothing. Batched
/// passes go through the gemm crate, which allocates its packing buffer on every product
/// (`gemm-common`'s `MemBuffer::new` in `gemm_basic_generic`): one or two malloc/free
/// pairs per product, not ours to remove. What we own — scratch, gradients, Adam, clipping — must
/// add nothing, so a warm minibatch step allocates exactly as often as the first warm one,
/// and never more than twice per product.
#[test]
fn mlp_passes_and_adam_allocate_nothing_of_their_own_once_warm() {
    use farm::nn::{Activation, Adam, Mlp, MlpScratch, clip_grad_norm};
    let mut rng = stream(0, Purpose::PolicyInit);
    let mut mlp = Mlp::new(&[36, 256, 256, 2], Activation::Tanh, 1.4, 0.01, &mut rng);
    let mut scratch = MlpScratch::new(&mlp, 64);
    let mut grads = vec![0.0; mlp.num_params()];
    let mut adam = Adam::new(mlp.num_params(), 3e-4, 1e-5);
    let input = vec![0.1f32; 64 * 36];
    let d_output = vec![0.01f32; 64 * 2];

    mlp.forward(&input[..36], 1, &mut scratch);
    let before = allocations();
    for _ in 0..100 {
        mlp.forward(&input[..36], 1, &mut scratch);
    }
    assert_eq!(allocations() - before, 0, "one-row forward");

    let mut step = |mlp: &mut Mlp| {
        let before = allocations();
        mlp.forward(&input, 64, &mut scratch);
        mlp.backward(&mut scratch, &d_output, Some(&mut grads), None);
        clip_grad_norm(&mut [&mut grads], 0.5);
        adam.step(&mut mlp.params, &grads);
        allocations() - before
    };
    step(&mut mlp);
    let warm = step(&mut mlp);
    // 3 forward products, 3 weight-gradient and 2 input-gradient products.
    assert!(
        warm <= 16,
        "{warm} allocations in a minibatch step of 8 products"
    );
    for _ in 0..20 {
        assert_eq!(step(&mut mlp), warm);
    }
}
