//! The saltation LES split over ranks in z-slabs (`sim::run_scene_on_ranks`,
//! docs/distributed.md) against the whole LES, on thread ranks (tests/mpi.rs
//! repeats it on MPI ranks): the grains and their migration between slabs,
//! the surface on the lowest rank, the statistics reduced over the ranks,
//! per-rank checkpoints, and what a split run refuses.

use saltation::comm::Threads;
use saltation::les::slab::Slabs;
use saltation::les::LesFlow;
use saltation::scene::Scene;
use saltation::sim::callbacks::{Checkpointer, CHECKPOINTS};
use saltation::sim::{self, RunOutput, Scheduled, SimError, Trigger};

mod common;
use common::scene;

/// A small column-primed saltation LES with keyed draws, 16 × 8 × 16 cells
/// under a 0.4 m lid, so that with 8 ranks the slab edges lie within the
/// saltation layer and grains cross them; `extra` on top.
fn small_les(extra: &[&str]) -> Scene {
    let mut o = vec![
        "flow.model=les",
        "domain.lz=0.4",
        "les.nx=16",
        "les.ny=8",
        "les.nz=16",
        "les.precursor=none",
        "numerics.random=keyed",
        "numerics.parcel_mass=2e-4",
        "run.duration=0.4",
        "run.window=0.2",
        "output.sample_interval=0.01",
        "run.stop_when_steady=false",
    ];
    o.extend_from_slice(extra);
    scene(&o)
}

fn on_ranks(s: &Scene, ranks: usize) -> Vec<RunOutput> {
    Threads::run(ranks, |c| {
        sim::run_scene_on_ranks(s, c, Vec::new(), None).expect("the split run")
    })
}

/// The outputs that do not depend on the wall clock, as bits.
fn fingerprint(o: &RunOutput) -> Vec<u64> {
    let s = &o.summary;
    let mut v: Vec<u64> = [
        s.q,
        s.q_sd,
        s.u_star_eq,
        s.u_star_eq_sd,
        s.u_star_eq_log,
        s.mass_aloft,
        s.parcels,
        s.grain_stress_bed,
        s.mass_budget_residual,
    ]
    .map(f64::to_bits)
    .to_vec();
    for x in &o.series {
        v.extend([x.q_integrated, x.u_star_s, x.mass_aloft, x.parcels as f64].map(f64::to_bits));
    }
    v
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
}

#[test]
fn a_split_les_gives_the_whole_les_results() {
    let s = small_les(&[]);
    let whole = sim::run_scene(&s, &mut |_| {}).unwrap();
    assert!(whole.summary.q > 0.0 && whole.summary.parcels > 100.0);
    // Grains live above the lowest of 8 slabs, and cross its edge.
    let g = LesFlow::from_scene(&s).unwrap().grid().clone();
    let edge = g.z_w[Slabs::even(&g, 8).unwrap().levels_of(0).end];
    let p = &whole.profiles;
    let above: f64 = (0..p.z.len())
        .filter(|&k| p.z[k] > edge)
        .map(|k| p.concentration[k] * p.dz[k])
        .sum();
    assert!(
        above > 0.02 * whole.summary.mass_aloft,
        "too few grains above the first slab edge ({edge} m) to test migration: {above:e} of {:e} kg m-2",
        whole.summary.mass_aloft
    );
    for ranks in [1, 2, 8] {
        let outs = on_ranks(&s, ranks);
        let first = fingerprint(&outs[0]);
        assert!(
            outs.iter().all(|o| fingerprint(o) == first),
            "{ranks} ranks: every rank holds the same statistics"
        );
        let (a, b) = (&outs[0].summary, &whole.summary);
        if ranks == 1 {
            // One rank keeps the whole run's parcel order: bit for bit.
            assert_eq!(first, fingerprint(&whole), "1 rank against the whole LES");
        }
        // More ranks sum the forces of the parcels at a slab edge in
        // another order, at round-off (docs/distributed.md).
        for (name, x, y) in [
            ("Q", a.q, b.q),
            ("u*,eq", a.u_star_eq, b.u_star_eq),
            ("mass aloft", a.mass_aloft, b.mass_aloft),
        ] {
            assert!(
                relative(x, y) <= 1e-12,
                "{ranks} ranks: {name} {x:e} against {y:e}"
            );
        }
        assert_eq!(a.parcels, b.parcels, "{ranks} ranks: mean parcel count");
        // The air's stress and closure profile, gathered from the slabs.
        let (pa, pb) = (
            outs[0]
                .flow_profile
                .as_ref()
                .expect("a split run's flow profile"),
            whole.flow_profile.as_ref().unwrap(),
        );
        assert_eq!(pa.z, pb.z, "{ranks} ranks: the faces");
        for (name, x, y) in [
            ("resolved", &pa.resolved_stress, &pb.resolved_stress),
            ("modelled", &pa.modelled_stress, &pb.modelled_stress),
            ("shear", &pa.wind_shear, &pb.wind_shear),
            ("length", &pa.mixing_length, &pb.mixing_length),
        ] {
            if ranks == 1 {
                assert_eq!(x, y, "1 rank: {name} stress profile");
            }
            let scale = y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            for (u, v) in x.iter().zip(y) {
                assert!(
                    (u - v).abs() <= 1e-9 * scale,
                    "{ranks} ranks: {name} {u:e} against {v:e}"
                );
            }
        }
        assert!(
            a.mass_budget_residual.abs() <= 1e-12,
            "{ranks} ranks: mass budget {:e}",
            a.mass_budget_residual
        );
    }
}

/// Sharing the bed rank's grain work over the ranks (`les.share_grain_work`,
/// on by default) changes no bit: each parcel's step depends only on its
/// own fields and the air it samples, and both travel exactly.
#[test]
fn sharing_the_bed_ranks_parcels_changes_no_bit() {
    let shared = small_les(&[]);
    let alone = small_les(&["les.share_grain_work=false"]);
    assert!(shared.les.share_grain_work);
    for ranks in [2, 3] {
        let (a, b) = (on_ranks(&shared, ranks), on_ranks(&alone, ranks));
        assert!(a[0].summary.parcels > 100.0);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(fingerprint(x), fingerprint(y), "{ranks} ranks");
            let (px, py) = (
                x.flow_profile.as_ref().unwrap(),
                y.flow_profile.as_ref().unwrap(),
            );
            assert_eq!(px.resolved_stress, py.resolved_stress, "{ranks} ranks");
            assert_eq!(px.wind_shear, py.wind_shear, "{ranks} ranks");
        }
    }
}

/// Each rank's first checkpoint (at 0.2 s) and its output of the whole run.
fn run_keeping_checkpoints(s: &Scene, ranks: usize) -> Vec<(Vec<u8>, RunOutput)> {
    Threads::run(ranks, |c| {
        let mut first: Option<Vec<u8>> = None;
        let mut keep = |bytes: &[u8]| -> Result<(), sim::SinkError> {
            first.get_or_insert_with(|| bytes.to_vec());
            Ok(())
        };
        let callbacks = vec![Scheduled::new(
            CHECKPOINTS,
            Trigger::run_time(0.2),
            Checkpointer { sink: &mut keep },
        )];
        let out = sim::run_scene_on_ranks(s, c, callbacks, None).expect("the split run");
        (first.expect("a checkpoint at 0.2 s"), out)
    })
}

#[test]
fn a_split_checkpoint_resumes_bit_for_bit_on_its_ranks_and_no_other() {
    let s = small_les(&[]);
    let kept = run_keeping_checkpoints(&s, 2);
    let resumed = Threads::run(2, |c| {
        let bytes = kept[saltation::comm::Comm::rank(c)].0.clone();
        sim::run_scene_on_ranks(&s, c, Vec::new(), Some(bytes)).expect("resumed")
    });
    for (r, ((_, whole), again)) in kept.iter().zip(&resumed).enumerate() {
        assert_eq!(fingerprint(again), fingerprint(whole), "rank {r}");
    }
    // Each rank given the other's checkpoint: refused on both, in one line.
    let swapped = Threads::run(2, |c| {
        let other = 1 - saltation::comm::Comm::rank(c);
        sim::run_scene_on_ranks(&s, c, Vec::new(), Some(kept[other].0.clone()))
            .err()
            .map(|e| e.to_string())
    });
    for (r, e) in swapped.iter().enumerate() {
        let e = e.as_deref().expect("another rank's checkpoint is refused");
        assert!(e.contains("rank") && !e.contains('\n'), "rank {r}: {e}");
    }
}

#[test]
fn a_split_run_refuses_what_it_cannot_keep_in_one_line() {
    let cases: [(Scene, usize, &str); 4] = [
        (
            small_les(&["numerics.random=sequential"]),
            2,
            "numerics.random",
        ),
        (small_les(&["les.grain_air=mean"]), 2, "les.grain_air"),
        // 16 levels hold at most 8 ranks of 2 levels each.
        (small_les(&[]), 9, "les.nz = 16"),
        (small_les(&["flow.model=column"]), 2, "flow.model"),
    ];
    for (s, ranks, key) in cases {
        let errors = Threads::run(ranks, |c| {
            match sim::run_scene_on_ranks(&s, c, Vec::new(), None) {
                Err(e @ SimError::Setup(_)) => e.to_string(),
                other => panic!(
                    "expected a setup error naming {key}, got {:?}",
                    other.map(|o| o.summary.q)
                ),
            }
        });
        for e in errors {
            assert!(e.contains(key) && !e.contains('\n'), "{key}: {e}");
        }
    }
}

/// The snapshots a run takes every 0.1 s: `run` is given the callbacks.
fn snapshots_of(run: impl FnOnce(Vec<Scheduled>)) -> Vec<sim::Snapshot> {
    use saltation::sim::callbacks::{Snapshotter, SNAPSHOTS};
    let mut taken = Vec::new();
    let mut sink = |snap: &sim::Snapshot| -> Result<(), sim::SinkError> {
        taken.push(snap.clone());
        Ok(())
    };
    run(vec![Scheduled::new(
        SNAPSHOTS,
        Trigger::erosion_time(0.1),
        Snapshotter { sink: &mut sink },
    )]);
    taken
}

/// The snapshots of `s` on `ranks` thread ranks (every rank's, in order).
fn snapshots_on_ranks(s: &Scene, ranks: usize) -> Vec<Vec<sim::Snapshot>> {
    Threads::run(ranks, |c| {
        snapshots_of(|callbacks| {
            sim::run_scene_on_ranks(s, c, callbacks, None).expect("the split run");
        })
    })
}

/// A split run's snapshots are gathered to the lowest rank: on one rank
/// they are the whole LES's bit for bit; on 8, whose slab edges the grains
/// cross, the lowest rank's hold every parcel (the whole run's mass and
/// count) and the whole field, as the whole LES's to round-off; the other
/// ranks' hold neither.
#[test]
fn a_split_runs_snapshots_are_the_whole_les_gathered_to_the_lowest_rank() {
    let s = small_les(&[]);
    let whole = snapshots_of(|callbacks| {
        sim::run_scene_with_callbacks(&s, callbacks, None).unwrap();
    });
    assert_eq!(whole.len(), 4);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let one = snapshots_on_ranks(&s, 1);
    for (a, b) in one[0].iter().zip(&whole) {
        assert_eq!((a.index, a.time.to_bits()), (b.index, b.time.to_bits()));
        for (x, y) in [(&a.x, &b.x), (&a.z, &b.z), (&a.u, &b.u), (&a.mass, &b.mass)] {
            assert_eq!(bits(x), bits(y), "1 rank: parcels");
        }
        let (fa, fb) = (a.field.as_ref().unwrap(), b.field.as_ref().unwrap());
        assert_eq!(bits(&fa.u), bits(&fb.u), "1 rank: field");
        assert_eq!(bits(&fa.w), bits(&fb.w), "1 rank: field");
        assert_eq!(
            bits(a.grain_concentration.as_ref().unwrap()),
            bits(b.grain_concentration.as_ref().unwrap())
        );
    }
    let eight = snapshots_on_ranks(&s, 8);
    for (a, b) in eight[0].iter().zip(&whole) {
        assert_eq!(a.index, b.index);
        assert_eq!(a.x.len(), b.x.len(), "every parcel, at {} s", b.time);
        let (ma, mb) = (a.mass.iter().sum::<f64>(), b.mass.iter().sum::<f64>());
        assert!(relative(ma, mb) <= 1e-12, "mass {ma:e} against {mb:e}");
        let (fa, fb) = (a.field.as_ref().unwrap(), b.field.as_ref().unwrap());
        assert_eq!(fa.z_centre, fb.z_centre);
        assert_eq!(fa.z_face, fb.z_face);
        for (x, y) in [(&fa.u, &fb.u), (&fa.v, &fb.v), (&fa.w, &fb.w)] {
            let scale = y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            assert!(x.iter().zip(y).all(|(p, q)| (p - q).abs() <= 1e-9 * scale));
        }
        // Parcels above the lowest slab came from other ranks.
        let top = fb.z_face[2];
        assert!(a.z.iter().any(|&z| z > top), "parcels gathered from above");
    }
    for (r, taken) in eight.iter().enumerate().skip(1) {
        assert_eq!(taken.len(), whole.len(), "rank {r} takes them too");
        assert!(taken.iter().all(|s| s.field.is_none() && s.x.is_empty()));
    }
}

/// With exact force sums (`les.force_sums = "exact"`) the grains' forces
/// reach every node with the same bits whichever rank holds each parcel, so
/// a split LES is the whole LES bit for bit: on 2 and 8 ranks (whose slab
/// edges the grains cross) every snapshot holds the same field and the same
/// parcels, in another order; only the statistics, summed over the ranks in
/// rank order, may differ in their last bits.
/// The split run's snapshot `a` on `ranks` ranks holds the parcels of the
/// whole run's `b` (which has grains aloft), bit for bit.
fn assert_same_parcels(a: &sim::Snapshot, b: &sim::Snapshot, ranks: usize) {
    assert!(b.x.len() > 100, "grains aloft");
    assert_eq!(
        parcel_set(a),
        parcel_set(b),
        "{ranks} ranks: the parcels at {} s",
        b.time
    );
}

/// Every parcel of a snapshot as the bits of its fields, sorted: the set of
/// parcels, whichever rank or slot holds each.
fn parcel_set(p: &sim::Snapshot) -> Vec<Vec<u64>> {
    let mut rows: Vec<Vec<u64>> = (0..p.x.len())
        .map(|i| {
            [p.x[i], p.y[i], p.z[i], p.u[i], p.v[i], p.w[i], p.mass[i]]
                .map(f64::to_bits)
                .to_vec()
        })
        .collect();
    rows.sort();
    rows
}

#[test]
fn with_exact_force_sums_a_split_les_is_the_whole_les_bit_for_bit() {
    let s = small_les(&["les.force_sums=exact"]);
    let whole = snapshots_of(|callbacks| {
        sim::run_scene_with_callbacks(&s, callbacks, None).unwrap();
    });
    assert_eq!(whole.len(), 4);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for ranks in [2, 8] {
        let split = snapshots_on_ranks(&s, ranks);
        for (a, b) in split[0].iter().zip(&whole) {
            assert_eq!(a.index, b.index);
            let (fa, fb) = (a.field.as_ref().unwrap(), b.field.as_ref().unwrap());
            for (x, y) in [(&fa.u, &fb.u), (&fa.v, &fb.v), (&fa.w, &fb.w)] {
                assert_eq!(bits(x), bits(y), "{ranks} ranks: the field at {} s", b.time);
            }
            assert_same_parcels(a, b, ranks);
        }
    }
    let whole_run = sim::run_scene(&s, &mut |_| {}).unwrap();
    for ranks in [2, 8] {
        let split = on_ranks(&s, ranks);
        let (a, b) = (&split[0].summary, &whole_run.summary);
        assert_eq!(a.parcels, b.parcels, "{ranks} ranks: mean parcel count");
        for (name, x, y) in [
            ("Q", a.q, b.q),
            ("u*,eq", a.u_star_eq, b.u_star_eq),
            ("mass aloft", a.mass_aloft, b.mass_aloft),
        ] {
            assert!(
                relative(x, y) <= 1e-13,
                "{ranks} ranks: {name} {x:e} against {y:e}"
            );
        }
    }
}

/// With the grains' sub-grid velocity on (`les.grain_subgrid_turbulence`,
/// keyed draws, exact force sums) a split LES is still the whole LES bit for
/// bit: each slab holds the planes its parcels sample, so the resolved
/// spread they are given is the whole grid's, and the draws follow the
/// parcels' ids. With `les.grain_subgrid_split = "flux"` the resolved share
/// of the stress that caps it is the whole grid's as well.
#[test]
fn with_the_grains_sub_grid_velocity_a_split_les_is_the_whole_les_bit_for_bit() {
    for split in ["variance", "flux"] {
        split_les_is_the_whole_les_with_the_sub_grid_velocity(split);
    }
}

fn split_les_is_the_whole_les_with_the_sub_grid_velocity(split: &str) {
    let split_key = format!("les.grain_subgrid_split={split}");
    let s = small_les(&[
        "les.force_sums=exact",
        "les.grain_subgrid_turbulence=true",
        &split_key,
        "flow.turbulence=on",
    ]);
    let whole = snapshots_of(|callbacks| {
        sim::run_scene_with_callbacks(&s, callbacks, None).unwrap();
    });
    // The sub-grid velocity changes the run: the same scene without it
    // ends elsewhere.
    let plain = snapshots_of(|callbacks| {
        let off = small_les(&["les.force_sums=exact", "flow.turbulence=on"]);
        sim::run_scene_with_callbacks(&off, callbacks, None).unwrap();
    });
    assert_ne!(
        parcel_set(whole.last().unwrap()),
        parcel_set(plain.last().unwrap())
    );
    for ranks in [2, 8] {
        let on_ranks = snapshots_on_ranks(&s, ranks);
        assert_eq!(on_ranks[0].len(), whole.len());
        for (a, b) in on_ranks[0].iter().zip(&whole) {
            assert_same_parcels(a, b, ranks);
        }
    }
}
