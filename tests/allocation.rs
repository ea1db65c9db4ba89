//! Hot loops allocate nothing: an LES step (advection, LASD closure update,
//! pressure projection, wall model), with its scratch and FFT plans made
//! once, makes no heap allocation, on one thread or on a pool of two.

use saltation::flow::Flow;
use saltation::les::LesFlow;
use saltation::scene::Scene;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

/// Counts heap allocations (and reallocations) of the whole process.
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for _ in 0..steps {
            let dt = flow.max_stable_dt().min(1e-3);
            flow.step(dt).unwrap();
        }
        ALLOCATIONS.load(Ordering::Relaxed) - before
    })
}

#[test]
fn an_les_step_allocates_nothing() {
    // Nine steps hold three closure updates.
    assert_eq!(allocations_in_steps(1, 9), 0, "on one thread");
    assert_eq!(allocations_in_steps(2, 9), 0, "on two threads");
}
