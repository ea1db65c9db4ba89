//! Cost of the LES flow alone: nanoseconds per grid point per step, and the
//! split of the time by phase (advection, closure, pressure, other; and the
//! part of all of them spent in FFTs).
//!
//! Run: `RAYON_NUM_THREADS=1 cargo bench --bench les` (the bench itself runs
//! on a pool of `RAYON_NUM_THREADS` threads, default 1). `LES_BENCH_N`
//! (default 64) sets the grid n × n × n, `LES_BENCH_STEPS` (default 30) the
//! measured steps.

use saltation::flow::Flow;
use saltation::les::LesFlow;
use saltation::scene::Scene;
use std::time::Instant;

#[path = "../tests/common/counting_alloc.rs"]
mod counting_alloc;

use counting_alloc::allocations;

fn env_usize(key: &str, default: usize) -> usize {
    std::env::var(key)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn measure(closure: &str, n: usize, steps: usize) {
    let o: Vec<String> = [
        format!("les.nx={n}"),
        format!("les.ny={n}"),
        format!("les.nz={n}"),
        format!("les.closure={closure}"),
        "les.closure_interval=5".to_string(),
    ]
    .to_vec();
    let scene = Scene::default().with_overrides(&o).expect("bench scene");
    let t_build = Instant::now();
    let mut f = LesFlow::from_scene(&scene).expect("bench flow");
    let build = t_build.elapsed().as_secs_f64();
    // warm-up: past the first (Euler) step and one closure update
    for _ in 0..6 {
        let dt = f.max_stable_dt().min(1e-3);
        f.step(dt).expect("stable");
    }
    f.set_profiling(true);
    let a0 = allocations();
    let t0 = Instant::now();
    for _ in 0..steps {
        let dt = f.max_stable_dt().min(1e-3);
        f.step(dt).expect("stable");
    }
    let wall = t0.elapsed().as_secs_f64();
    let allocs = allocations() - a0;
    let p = f.phase_times();
    let pts = (n * n * n) as f64;
    let per = |t: f64| t / (steps as f64 * pts) * 1e9;
    println!(
        "{closure:>11} {n}^3, {} thread(s): {:.1} ns per point-step ({:.1} ms per step; built in {build:.2} s)",
        rayon::current_num_threads(),
        per(wall),
        wall / steps as f64 * 1e3
    );
    println!(
        "             advection {:.1}, closure {:.1} (LASD update {:.1}), pressure+AB2 {:.1}, other {:.1} ns; \
         of which FFT {:.1} ns ({:.0} %); {allocs} heap allocations in {steps} steps",
        per(p.advection),
        per(p.closure),
        per(p.lasd_update),
        per(p.pressure),
        per(p.other),
        per(p.fft),
        100.0 * p.fft / wall
    );
}

fn main() {
    let threads = env_usize("RAYON_NUM_THREADS", 1);
    let n = env_usize("LES_BENCH_N", 64);
    let steps = env_usize("LES_BENCH_STEPS", 30);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    pool.install(|| {
        measure("lasd", n, steps);
        measure("smagorinsky", n, steps);
    });
}
