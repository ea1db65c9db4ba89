//! The LES stepped on z-slabs (src/les/slab_flow.rs) against the serial LES:
//! bit for bit, on thread ranks (tests/mpi.rs repeats it on MPI ranks).

use rustfft::num_complex::Complex64;
use saltation::comm::Threads;
use saltation::flow::Flow;
use saltation::les::slab::Slabs;
use saltation::les::slab_flow::SlabLes;
use saltation::les::LesFlow;

mod common;
use common::{scene, STRETCHED_TEST_LES};

/// The 16 × 12 × 20 stretched test LES of tests/les.rs, with the closure
/// given (the LASD coefficients updated every `interval` steps).
fn small(closure: &str, interval: u32) -> LesFlow {
    let (closure, interval) = (
        format!("les.closure={closure}"),
        format!("les.closure_interval={interval}"),
    );
    let mut o = STRETCHED_TEST_LES.to_vec();
    o.extend(["les.cfl=0.3", closure.as_str(), interval.as_str()]);
    LesFlow::from_scene(&scene(&o)).unwrap()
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
type RankResult = (std::ops::Range<usize>, [Vec<Complex64>; 3], [f64; 3], Probe);

/// Points (x, y, z) and the velocity sampled there.
type Probe = ([Vec<f64>; 3], [Vec<f64>; 3]);

/// Points spread over the heights `[bottom, top)` (clipped to the domain),
/// every x and y, ending on the slab's edges' neighbourhood.
fn points_in(bottom: f64, top: f64, lx: f64, ly: f64, lz: f64) -> [Vec<f64>; 3] {
    let (lo, hi) = (bottom.max(1e-4), top.min(lz));
    let n = 23;
    let mut p = [Vec::new(), Vec::new(), Vec::new()];
    for i in 0..n {
        let f = (i as f64 + 0.5) / n as f64;
        p[0].push(lx * ((7.0 * f) % 1.0));
        p[1].push(ly * ((3.0 * f + 0.1) % 1.0));
        p[2].push(lo + (hi - lo) * f);
    }
    // just inside the slab's edges
    for z in [lo, hi - 1e-9 * hi] {
        p[0].push(0.3 * lx);
        p[1].push(0.6 * ly);
        p[2].push(z);
    }
    p
}

fn on_slabs(start: &LesFlow, ranks: usize, dts: &[f64]) -> Vec<RankResult> {
    let slabs = Slabs::even(start.grid(), ranks).unwrap();
    Threads::run(ranks, |comm| {
        use saltation::comm::Comm;
        let mut slab = SlabLes::from_whole(start, &slabs, comm.rank());
        for &dt in dts {
            slab.step(comm, dt).expect("stable slab step");
        }
        let [u, v, w] = slab.owned_velocity();
        let [bottom, top] = slab.owned_heights();
        let d = start.domain();
        let at = points_in(bottom, top, d.lx, d.ly, d.lz);
        let mut vel = [
            vec![0.0; at[0].len()],
            vec![0.0; at[0].len()],
            vec![0.0; at[0].len()],
        ];
        {
            let [a, b, c] = &mut vel;
            slab.sample_velocity([&at[0], &at[1], &at[2]], [a, b, c]);
        }
        (
            slab.levels(),
            [u.to_vec(), v.to_vec(), w.to_vec()],
            [
                slab.cfl_rate(),
                slab.diffusion_rate(),
                slab.mean_surface_friction_velocity(),
            ],
            (at, vel),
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
        for (levels, [su, sv, sw], rates, (at, vel)) in on_slabs(&start, p, &dts) {
            let n = at[0].len();
            let mut want = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
            {
                let [a, b, c] = &mut want;
                whole.sample_velocity(&at[0], &at[1], &at[2], a, b, c);
            }
            for c in 0..3 {
                let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert!(
                    bits(&vel[c]) == bits(&want[c]),
                    "{closure}, {p} ranks, levels {levels:?}: sampled component {c} differs"
                );
            }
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

fn refs(a: &[Vec<f64>; 3]) -> [&[f64]; 3] {
    [a[0].as_slice(), a[1].as_slice(), a[2].as_slice()]
}

/// Parcels at fixed points, among them exactly on faces and centres where
/// slabs meet, each pushing the air with its own force.
fn parcels(start: &LesFlow) -> ([Vec<f64>; 3], [Vec<f64>; 3]) {
    let g = start.grid();
    let d = start.domain();
    let mut heights: Vec<f64> = (0..37).map(|i| 0.002 + 0.0265 * i as f64).collect();
    for k in [5, 6, 7, 10, 13, 14] {
        heights.push(g.z_w[k]);
        heights.push(g.z_c[k]);
    }
    let n = heights.len();
    let mut pos = [Vec::new(), Vec::new(), heights];
    let mut force = [Vec::new(), Vec::new(), Vec::new()];
    for i in 0..n {
        let f = (i as f64 + 0.5) / n as f64;
        pos[0].push(d.lx * ((5.0 * f) % 1.0));
        pos[1].push(d.ly * ((11.0 * f + 0.2) % 1.0));
        force[0].push(-0.2 * (1.0 + f));
        force[1].push(0.05 * (f - 0.5));
        force[2].push(0.03 * (0.5 - f));
    }
    (pos, force)
}

#[test]
fn grain_forces_on_slabs_drive_the_les_as_on_one_rank() {
    use saltation::comm::Comm;
    let start = small("lasd", 2);
    let (pos, force) = parcels(&start);
    let dt = 0.4 * start.max_stable_dt();
    let steps = 4;
    let mut whole = LesFlow::new(start.config().clone());
    let mut free = LesFlow::new(start.config().clone());
    for _ in 0..steps {
        let [x, y, z] = refs(&pos);
        let [fx, fy, fz] = refs(&force);
        whole.add_particle_forces(x, y, z, fx, fy, fz);
        whole.step(dt).unwrap();
        free.step(dt).unwrap();
    }
    let ns = whole.grid().splane();
    let (u, v, w) = whole.spectral_velocity();
    let largest = |f: &[Complex64]| f.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let diff = |a: &[Complex64], b: &[Complex64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).norm())
            .fold(0.0, f64::max)
    };
    // The forces matter: far beyond the tolerance below.
    assert!(diff(u, free.spectral_velocity().0) > 1e-4 * largest(u));
    for ranks in [2, 3, 5] {
        let slabs = Slabs::even(start.grid(), ranks).unwrap();
        let got = Threads::run(ranks, |comm| {
            let mut slab = SlabLes::from_whole(&start, &slabs, comm.rank());
            let [bottom, top] = slab.owned_heights();
            let mine: Vec<usize> = (0..pos[2].len())
                .filter(|&i| (bottom..top).contains(&pos[2][i]))
                .collect();
            let pick = |a: &[Vec<f64>; 3]| {
                a.clone()
                    .map(|c| mine.iter().map(|&i| c[i]).collect::<Vec<f64>>())
            };
            let (p, f) = (pick(&pos), pick(&force));
            for _ in 0..steps {
                slab.add_particle_forces(comm, refs(&p), refs(&f));
                slab.step(comm, dt).unwrap();
            }
            let [u, v, w] = slab.owned_velocity();
            (
                slab.levels(),
                [u.to_vec(), v.to_vec(), w.to_vec()],
                mine.len(),
            )
        });
        assert_eq!(
            got.iter().map(|r| r.2).sum::<usize>(),
            pos[2].len(),
            "every parcel owned once"
        );
        for (levels, [su, sv, sw], _) in got {
            let r = levels.start * ns..levels.end * ns;
            for (name, mine, theirs) in [
                ("u", &su, &u[r.clone()]),
                ("v", &sv, &v[r.clone()]),
                ("w", &sw, &w[r.clone()]),
            ] {
                // The sources differ by the order of two sums at the slab
                // edges (1e-15 of the largest); four steps carry that.
                let bound = 1e-12 * largest(theirs).max(1e-30);
                assert!(
                    diff(mine, theirs) <= bound,
                    "{ranks} ranks, levels {levels:?}: {name} differs by {:e} > {bound:e}",
                    diff(mine, theirs)
                );
            }
        }
    }
}

#[test]
fn a_precursor_built_on_slabs_is_the_serial_one_byte_for_byte() {
    use saltation::comm::Comm;
    use saltation::les::precursor::Precursor;
    let cfg = small("lasd", 5).config().clone();
    // Past one record of the spin-up (every simulated second).
    let duration = 1.1;
    let serial = Precursor::build(&cfg, duration, &mut |_| {}).unwrap();
    assert_eq!(serial.spinup.len(), 2);
    for ranks in [2, 3] {
        let built = Threads::run(ranks, |comm| {
            Precursor::build_on_slabs(&cfg, duration, comm, &mut |_| {})
                .unwrap()
                .map(|p| (comm.rank(), p.to_bytes()))
        });
        assert!(
            built[1..].iter().all(Option::is_none),
            "only rank 0 holds it"
        );
        let (rank, bytes) = built[0].clone().expect("rank 0 holds the precursor");
        assert_eq!(rank, 0);
        assert!(
            bytes == serial.to_bytes(),
            "{ranks} ranks: the file differs"
        );
    }
    // A rank count the grid cannot hold: one line, before any step.
    let e = Threads::run(11, |comm| {
        Precursor::build_on_slabs(&cfg, duration, comm, &mut |_| {})
            .unwrap_err()
            .to_string()
    });
    assert!(
        e[0].contains("11 ranks") && !e[0].contains('\n'),
        "{}",
        e[0]
    );
}

/// A whole state with a source spread but not yet applied splits into slabs
/// that apply it: the next step matches the serial one.
#[test]
fn a_pending_source_is_split_with_the_state() {
    use saltation::comm::Comm;
    let start = small("lasd", 2);
    let (pos, force) = parcels(&start);
    let mut primed = LesFlow::new(start.config().clone());
    let [x, y, z] = refs(&pos);
    let [fx, fy, fz] = refs(&force);
    primed.add_particle_forces(x, y, z, fx, fy, fz);
    let total = primed.particle_force_total();
    let slabs = Slabs::even(start.grid(), 3).unwrap();
    let dt = 0.4 * start.max_stable_dt();
    let got = Threads::run(3, |comm| {
        let mut slab = SlabLes::from_whole(&primed, &slabs, comm.rank());
        let pending = slab.particle_force_total();
        slab.step(comm, dt).unwrap();
        let [u, ..] = slab.owned_velocity();
        (slab.levels(), u.to_vec(), pending)
    });
    let mut whole = LesFlow::new(start.config().clone());
    whole.add_particle_forces(x, y, z, fx, fy, fz);
    whole.step(dt).unwrap();
    let ns = whole.grid().splane();
    let (u, _, _) = whole.spectral_velocity();
    for (r, (levels, su, pending)) in got.iter().enumerate() {
        let want = &u[levels.start * ns..levels.end * ns];
        assert!(bits(su) == bits(want), "rank {r}: u differs");
        assert_eq!(*pending, if r == 0 { total } else { [0.0; 3] });
    }
}

/// One grain step of parcels that all sit on the bed rank, on `ranks`
/// thread ranks with the bed rank's grain work shared or not: each rank's
/// parcels after the step, the forces it spread, and how many parcels it
/// advanced for the bed rank.
fn one_grain_step(
    start: &LesFlow,
    all: &saltation::grains::Parcels,
    ranks: usize,
    share: bool,
) -> Vec<(saltation::grains::Parcels, [f64; 3], usize)> {
    use saltation::comm::Comm;
    use saltation::grains::{step_parcels, StepEvents, StepScratch};
    use saltation::les::slab_flow::RankLes;
    let slabs = Slabs::even(start.grid(), ranks).unwrap();
    Threads::run(ranks, |c| {
        let mut flow = RankLes::new(SlabLes::from_whole(start, &slabs, c.rank()), c);
        if share {
            flow = flow.sharing_bed_parcels(start, &slabs);
        }
        let mut parcels = if c.rank() == 0 {
            all.clone()
        } else {
            Default::default()
        };
        let (mut scratch, mut events) = (StepScratch::default(), StepEvents::default());
        step_parcels(
            &mut flow,
            &mut parcels,
            &mut scratch,
            &mut events,
            &grain_step(),
        );
        (
            parcels,
            flow.particle_force_total(),
            scratch.share.borrowed(),
        )
    })
}

fn drag() -> saltation::grains::DragParams {
    saltation::grains::DragParams::from_scene(&scene(&[]))
}

/// The grain step of these tests: exponential, 2 ms.
fn grain_step() -> saltation::grains::GrainStep {
    saltation::grains::GrainStep {
        scheme: saltation::scene::Integrator::Exponential,
        drag: drag(),
        dt: 2e-3,
    }
}

/// The bed rank's parcels advanced in blocks on every rank, through a copy
/// of its air, end where they end when it advances them all, and where the
/// whole LES moves them: bit for bit, forces included.
#[test]
fn the_bed_ranks_parcels_advanced_on_every_rank_end_where_the_whole_les_moves_them() {
    use saltation::grains::{step_parcels, Launch, Parcels, StepEvents, StepScratch};
    let start = small("lasd", 2);
    let g = start.grid().clone();
    let d = start.domain();
    // 301 parcels in the lowest slab of 3 (the lowest of 2 holds it too),
    // below z1 (the log law) and above, some on its levels and faces.
    let top = g.z_w[Slabs::even(&g, 3).unwrap().levels_of(0).end];
    let mut all = Parcels::default();
    let diameter: f64 = 200e-6;
    let grain_mass = 2650.0 * std::f64::consts::PI / 6.0 * diameter.powi(3);
    let n = 301;
    for i in 0..n {
        let f = (i as f64 + 0.5) / n as f64;
        let mut z = 1e-4 + 0.98 * top * ((7.0 * f) % 1.0);
        let mut w = 0.5 - f;
        if i % 50 == 0 {
            z = g.z_c[i / 50 % 2];
        }
        if i % 10 == 3 {
            // Just above the bed, falling: an impact within the step.
            (z, w) = (2e-4, -0.5);
        }
        let launch = Launch {
            position: [d.lx * ((5.0 * f) % 1.0), d.ly * ((11.0 * f + 0.2) % 1.0), z],
            velocity: [1.0 + 2.0 * f, 0.1 - 0.2 * f, w],
            diameter,
            count: 1.0 + (i % 4) as f64,
            id: i as u64,
        };
        all.push(&launch, grain_mass, &drag());
    }
    // The whole LES's step.
    let mut whole = LesFlow::new(start.config().clone());
    let mut moved = all.clone();
    let (mut scratch, mut events) = (StepScratch::default(), StepEvents::default());
    step_parcels(
        &mut whole,
        &mut moved,
        &mut scratch,
        &mut events,
        &grain_step(),
    );
    assert!(!events.impacts.is_empty(), "some parcels hit the bed");
    let bits = |p: &Parcels| -> Vec<[u64; 6]> {
        (0..p.len())
            .map(|i| [p.x[i], p.y[i], p.z[i], p.u[i], p.v[i], p.w[i]].map(f64::to_bits))
            .collect()
    };
    for ranks in [2, 3] {
        let shared = one_grain_step(&start, &all, ranks, true);
        let alone = one_grain_step(&start, &all, ranks, false);
        let survivors = shared.iter().map(|r| r.0.len()).sum::<usize>();
        assert_eq!(
            survivors,
            moved.len(),
            "{ranks} ranks: the same parcels left"
        );
        for (r, ((p, force, borrowed), (q, force_alone, none))) in
            shared.iter().zip(&alone).enumerate()
        {
            assert_eq!(bits(p), bits(q), "{ranks} ranks, rank {r}: shared or not");
            assert_eq!(force.map(f64::to_bits), force_alone.map(f64::to_bits));
            assert_eq!(*none, 0, "nothing borrowed when not shared");
            let block = (r + 1) * n / ranks - r * n / ranks;
            let expect = if r == 0 { 0 } else { block };
            assert_eq!(*borrowed, expect, "{ranks} ranks, rank {r}: its block");
        }
        // Rank 0 keeps the parcels that stayed in its slab, in the whole
        // LES's order; the others arrived above it (none here).
        assert_eq!(
            bits(&shared[0].0),
            bits(&moved),
            "{ranks} ranks against the whole LES"
        );
    }
}
