//! Strong scaling of the LES on z-slabs over MPI ranks (docs/distributed.md):
//! wall time per step and per point-step, and the bytes each rank sends per
//! step, of the flow alone (LASD, coefficients every 5 steps).
//!
//! Build, then run the same binary on 1 and 2 ranks, one thread each:
//!   cargo bench --features mpi --bench slab_scaling --no-run
//!   B=$(ls -t target/release/deps/slab_scaling-* | grep -v '\.d$' | head -1)
//!   RAYON_NUM_THREADS=1 mpirun -np 1 $B --bench
//!   RAYON_NUM_THREADS=1 mpirun -np 2 $B --bench
//! `LES_BENCH_GRID` (default 64x64x128) sets the grid, `LES_BENCH_STEPS`
//! (default 20) the measured steps. Under root, Open MPI also wants
//! OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1.

use saltation::comm::mpi::World;
use saltation::comm::Comm;
use saltation::flow::Flow;
use saltation::les::slab::Slabs;
use saltation::les::slab_flow::SlabLes;
use saltation::les::LesFlow;
use saltation::scene::Scene;
use std::cell::Cell;
use std::time::Instant;

/// A [`Comm`] that counts the reals this rank sends to others.
struct Counted<'a> {
    inner: &'a dyn Comm,
    sent: Cell<usize>,
}

impl Comm for Counted<'_> {
    fn rank(&self) -> usize {
        self.inner.rank()
    }
    fn size(&self) -> usize {
        self.inner.size()
    }
    fn all_to_all_v(&self, send: &[f64], sc: &[usize], recv: &mut [f64], rc: &[usize]) {
        let own = sc[self.rank()];
        self.sent
            .set(self.sent.get() + sc.iter().sum::<usize>() - own);
        self.inner.all_to_all_v(send, sc, recv, rc);
    }
    fn shift(&self, dest: Option<usize>, send: &[f64], source: Option<usize>, recv: &mut [f64]) {
        if dest.is_some() {
            self.sent.set(self.sent.get() + send.len());
        }
        self.inner.shift(dest, send, source, recv);
    }
    fn all_gather_into(&self, values: &[f64], out: &mut [f64]) {
        self.sent
            .set(self.sent.get() + values.len() * (self.size() - 1));
        self.inner.all_gather_into(values, out);
    }
}

fn main() {
    let grid = std::env::var("LES_BENCH_GRID").unwrap_or_else(|_| "64x64x128".into());
    let n: Vec<usize> = grid
        .split('x')
        .map(|s| s.parse().expect("LES_BENCH_GRID is NXxNYxNZ"))
        .collect();
    let steps: usize = std::env::var("LES_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let world = World::init().expect("MPI starts");
    let o: Vec<String> = vec![
        format!("les.nx={}", n[0]),
        format!("les.ny={}", n[1]),
        format!("les.nz={}", n[2]),
        "les.closure=lasd".into(),
        "les.closure_interval=5".into(),
    ];
    let scene = Scene::default().with_overrides(&o).expect("bench scene");
    // Every rank builds the same whole initial field and keeps its slab.
    let whole = LesFlow::from_scene(&scene).expect("bench flow");
    let slabs = match Slabs::even(whole.grid(), world.size()) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let dt = 0.5 * whole.max_stable_dt().min(1e-3);
    let mut slab = SlabLes::from_whole(&whole, &slabs, world.rank());
    drop(whole);
    let counted = Counted {
        inner: &world,
        sent: Cell::new(0),
    };
    // Warm-up: past the first (Euler) step and one closure update.
    for _ in 0..6 {
        slab.step(&counted, dt).expect("stable");
    }
    counted.sent.set(0);
    let t0 = Instant::now();
    for _ in 0..steps {
        slab.step(&counted, dt).expect("stable");
    }
    let wall = t0.elapsed().as_secs_f64();
    let sent = counted.sent.get() as f64 * 8.0 / steps as f64;
    let walls = world.all_gather(&[wall, sent]);
    if world.rank() == 0 {
        let points = (n[0] * n[1] * n[2]) as f64;
        let slowest = walls.chunks(2).map(|r| r[0]).fold(0.0, f64::max);
        let per_step = slowest / steps as f64;
        println!(
            "{grid}, {} rank(s) x {} thread(s): {:.1} ms per step, {:.1} ns per point-step (slowest rank), {steps} steps",
            world.size(),
            rayon::current_num_threads(),
            1e3 * per_step,
            1e9 * per_step / points
        );
        for (r, w) in walls.chunks(2).enumerate() {
            println!(
                "  rank {r}: levels {:?}, {:.1} ms per step, sends {:.2} MB per step",
                slabs.levels_of(r),
                1e3 * w[0] / steps as f64,
                w[1] / 1e6
            );
        }
    }
}
