//! Hot loops allocate nothing: an LES step (advection, LASD closure update,
//! pressure projection, wall model), with its scratch and FFT plans made
//! once, makes no heap allocation, on one thread or on a pool of two; nor
//! does spreading the grains' forces onto it, with float or exact sums.

use saltation::flow::Flow;
use saltation::les::LesFlow;
use saltation::scene::Scene;

#[path = "common/counting_alloc.rs"]
mod counting_alloc;

use counting_alloc::allocations;

/// The allocation counter is the process's: the tests of this file measure
/// one at a time.
static MEASURING: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Heap allocations made by `steps` LES steps after a warm-up, on a pool of
/// `threads`, with `les.grain_subgrid_turbulence = subgrid`. The steps run inside one `install`, so the pool's job injection
/// is not counted, and the warm-up of 12 steps also absorbs the few
/// allocations made once in the first steps on a fresh pool (1–4 of them,
/// seen at steps 0–8 of 100 over 28 fresh pools, never later: a one-time
/// cost, not one per step).
fn allocations_in_steps(threads: usize, steps: usize, subgrid: bool) -> u64 {
    let overrides: Vec<String> = [
        "les.nx=16",
        "les.ny=16",
        "les.nz=16",
        "les.closure=lasd",
        "les.closure_interval=3",
        &format!("les.grain_subgrid_turbulence={subgrid}"),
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
    let _one_at_a_time = MEASURING.lock().unwrap();
    // Nine steps hold three closure updates; with the grains' sub-grid
    // velocity on, each step also takes the plane moments of what they sample.
    for subgrid in [false, true] {
        assert_eq!(
            allocations_in_steps(1, 9, subgrid),
            0,
            "on one thread, {subgrid}"
        );
        assert_eq!(
            allocations_in_steps(2, 9, subgrid),
            0,
            "on two threads, {subgrid}"
        );
    }
}

/// Heap allocations made by `calls` spreads of 10 000 parcels' forces onto a
/// 16³ LES after a warm-up of 3 (and of every worker of the pool), with `les.force_sums = sums`, on a pool of
/// `threads`.
fn allocations_in_spreads(sums: &str, threads: usize, calls: usize) -> u64 {
    let overrides: Vec<String> = [
        "les.nx=16",
        "les.ny=16",
        "les.nz=16",
        &format!("les.force_sums={sums}"),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let scene = Scene::default().with_overrides(&overrides).unwrap();
    let mut flow = LesFlow::from_scene(&scene).unwrap();
    let n = 10_000;
    let at = |i: usize, m: usize, l: f64| (i * 7919 % m) as f64 / m as f64 * l;
    let x: Vec<f64> = (0..n).map(|i| at(i, 1009, 6.4)).collect();
    let y: Vec<f64> = (0..n).map(|i| at(i, 997, 6.4)).collect();
    let z: Vec<f64> = (0..n).map(|i| at(i, 983, 0.2)).collect();
    let f: Vec<f64> = (0..n).map(|i| at(i, 991, 1e-5) - 5e-6).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        // Every worker of the fresh pool started (their start allocates).
        rayon::broadcast(|_| ());
        for _ in 0..3 {
            flow.add_particle_forces(&x, &y, &z, &f, &f, &f);
        }
        let before = allocations();
        for _ in 0..calls {
            flow.add_particle_forces(&x, &y, &z, &f, &f, &f);
        }
        allocations() - before
    })
}

#[test]
fn spreading_grain_forces_allocates_nothing() {
    let _one_at_a_time = MEASURING.lock().unwrap();
    for sums in ["float", "exact"] {
        assert_eq!(allocations_in_spreads(sums, 1, 5), 0, "{sums}, one thread");
        assert_eq!(allocations_in_spreads(sums, 2, 5), 0, "{sums}, two threads");
    }
}
