//! Hot loops allocate nothing: an LES step (advection, LASD closure update,
//! pressure projection, wall model), with its scratch and FFT plans made
//! once, makes no heap allocation, on one thread or on a pool of two.

use saltation::flow::Flow;
use saltation::les::LesFlow;
use saltation::scene::Scene;

#[path = "common/counting_alloc.rs"]
mod counting_alloc;

use counting_alloc::allocations;

/// Heap allocations made by `steps` LES steps after a warm-up, on a pool of
/// `threads`. The steps run inside one `install`, so the pool's job injection
/// is not counted, and the warm-up of 12 steps also absorbs the few
/// allocations made once in the first steps on a fresh pool (1–4 of them,
/// seen at steps 0–8 of 100 over 28 fresh pools, never later: a one-time
/// cost, not one per step).
fn allocations_in_steps(threads: usize, steps: usize) -> u64 {
    let overrides: Vec<String> = [
        "les.nx=16",
        "les.ny=16",
        "les.nz=16",
        "les.closure=lasd",
        "les.closure_interval=3",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let scene = Scene::default().with_overrides(&overrides).unwrap();
    let mut flow = LesFlow::from_scene(&scene).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        // Warm-up: past the first (Euler) step and closure updates.
        for _ in 0..12 {
            let dt = flow.max_stable_dt().min(1e-3);
            flow.step(dt).unwrap();
        }
        let before = allocations();
        for _ in 0..steps {
            let dt = flow.max_stable_dt().min(1e-3);
            flow.step(dt).unwrap();
        }
        allocations() - before
    })
}

#[test]
fn an_les_step_allocates_nothing() {
    // Nine steps hold three closure updates.
    assert_eq!(allocations_in_steps(1, 9), 0, "on one thread");
    assert_eq!(allocations_in_steps(2, 9), 0, "on two threads");
}
