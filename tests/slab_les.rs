//! The LES stepped on z-slabs (src/les/slab_flow.rs) against the serial LES:
//! bit for bit, on thread ranks (tests/mpi.rs repeats it on MPI ranks).

use rustfft::num_complex::Complex64;
use saltation::comm::Threads;
use saltation::flow::Flow;
use saltation::les::slab::Slabs;
use saltation::les::slab_flow::SlabLes;
use saltation::les::LesFlow;
use saltation::scene::Scene;

/// The 16 × 12 × 20 stretched test LES of tests/les.rs, with the closure
/// given (the LASD coefficients updated every `interval` steps).
fn small(closure: &str, interval: u32) -> LesFlow {
    let o: Vec<String> = [
        "domain.lx=2.0",
        "domain.ly=1.5",
        "domain.lz=1.0",
        "les.nx=16",
        "les.ny=12",
        "les.nz=20",
        "les.stretching=2.0",
        "les.noise=0.3",
        "les.cfl=0.3",
        &format!("les.closure={closure}"),
        &format!("les.closure_interval={interval}"),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let s = Scene::default()
        .with_overrides(&o)
        .expect("valid test scene");
    LesFlow::from_scene(&s).unwrap()
}

/// The serial run: its steps and final state.
fn serial(start: &LesFlow, steps: usize) -> (Vec<f64>, LesFlow) {
    let mut f = LesFlow::new(start.config().clone());
    let mut dts = Vec::new();
    for _ in 0..steps {
        let dt = f.max_stable_dt();
        f.step(dt).expect("stable serial step");
        dts.push(dt);
    }
    (dts, f)
}

/// What a slab run gives on each rank: its levels' u, v, w, and the global
/// CFL rate, diffusion rate and mean u*,s.
type RankResult = (std::ops::Range<usize>, [Vec<Complex64>; 3], [f64; 3]);

fn on_slabs(start: &LesFlow, ranks: usize, dts: &[f64]) -> Vec<RankResult> {
    let slabs = Slabs::even(start.grid(), ranks).unwrap();
    Threads::run(ranks, |comm| {
        use saltation::comm::Comm;
        let mut slab = SlabLes::from_whole(start, &slabs, comm.rank());
        for &dt in dts {
            slab.step(comm, dt).expect("stable slab step");
        }
        let [u, v, w] = slab.owned_velocity();
        (
            slab.levels(),
            [u.to_vec(), v.to_vec(), w.to_vec()],
            [
                slab.cfl_rate(),
                slab.diffusion_rate(),
                slab.mean_surface_friction_velocity(),
            ],
        )
    })
}

fn bits(c: &[Complex64]) -> Vec<(u64, u64)> {
    c.iter().map(|z| (z.re.to_bits(), z.im.to_bits())).collect()
}

fn assert_slabs_match_serial(closure: &str, interval: u32, steps: usize, ranks: &[usize]) {
    let start = small(closure, interval);
    let (dts, whole) = serial(&start, steps);
    let ns = whole.grid().splane();
    let (u, v, w) = whole.spectral_velocity();
    for &p in ranks {
        for (levels, [su, sv, sw], rates) in on_slabs(&start, p, &dts) {
            let r = levels.start * ns..levels.end * ns;
            for (name, mine, theirs) in [
                ("u", &su, &u[r.clone()]),
                ("v", &sv, &v[r.clone()]),
                ("w", &sw, &w[r.clone()]),
            ] {
                assert!(
                    bits(mine) == bits(theirs),
                    "{closure}, {p} ranks, levels {levels:?}: {name} differs from the serial run"
                );
            }
            assert_eq!(rates[0].to_bits(), whole.cfl_rate().to_bits(), "CFL rate");
            assert_eq!(
                rates[1].to_bits(),
                whole.diffusion_rate().to_bits(),
                "diffusion rate"
            );
            assert_eq!(
                rates[2].to_bits(),
                whole.mean_surface_friction_velocity().to_bits(),
                "mean u*,s"
            );
        }
    }
}

#[test]
fn slabs_step_the_lasd_les_bit_for_bit_as_the_serial_one() {
    // Coefficients updated every other step: steps with and without an
    // update, the first (Euler) step and Adams-Bashforth ones.
    assert_slabs_match_serial("lasd", 2, 7, &[1, 2, 3, 5]);
}

#[test]
fn slabs_step_the_smagorinsky_les_bit_for_bit_as_the_serial_one() {
    assert_slabs_match_serial("smagorinsky", 1, 5, &[2, 4]);
}

#[test]
fn a_slab_checkpoint_resumes_bit_for_bit_on_the_same_ranks_and_only_there() {
    use saltation::comm::Comm;
    let start = small("lasd", 2);
    let slabs = Slabs::even(start.grid(), 3).unwrap();
    let dt = start.max_stable_dt();
    let first_dts = [0.4 * dt, 0.4 * dt, 0.3 * dt];
    let then = [0.3 * dt, 0.4 * dt, 0.4 * dt, 0.4 * dt];
    let results = Threads::run(3, |comm| {
        let mut slab = SlabLes::from_whole(&start, &slabs, comm.rank());
        for &dt in &first_dts {
            slab.step(comm, dt).unwrap();
        }
        let saved = slab.save_state();
        for &dt in &then {
            slab.step(comm, dt).unwrap();
        }
        // A fresh slab (of the start) restored from the checkpoint.
        let mut resumed = SlabLes::from_whole(&start, &slabs, comm.rank());
        resumed.restore_state(comm, &saved).unwrap();
        for &dt in &then {
            resumed.step(comm, dt).unwrap();
        }
        let same = slab
            .owned_velocity()
            .iter()
            .zip(resumed.owned_velocity())
            .all(|(a, b)| bits(a) == bits(b))
            && slab.cfl_rate().to_bits() == resumed.cfl_rate().to_bits()
            && slab.diffusion_rate().to_bits() == resumed.diffusion_rate().to_bits();
        // A truncated checkpoint is refused, on every rank at once.
        let mut other = SlabLes::from_whole(&start, &slabs, comm.rank());
        let refused = other
            .restore_state(comm, &saved[..saved.len() - 8])
            .unwrap_err()
            .to_string();
        (same, refused, saved)
    });
    for (r, (same, refused, _)) in results.iter().enumerate() {
        assert!(same, "rank {r} resumed bit for bit");
        assert!(
            refused.contains("length") || refused.contains("truncated"),
            "{refused}"
        );
    }
    // A checkpoint of rank 1 of 3 on rank 0 of 2: one clear line.
    let two = Slabs::even(start.grid(), 2).unwrap();
    let e = Threads::run(2, |comm| {
        let mut s = SlabLes::from_whole(&start, &two, comm.rank());
        s.restore_state(comm, &results[1].2)
            .map(|_| ())
            .unwrap_err()
            .to_string()
    });
    assert!(
        e[0].contains("rank 1 of 3") && e[0].contains("rank 0 of 2") && !e[0].contains('\n'),
        "{}",
        e[0]
    );
}
