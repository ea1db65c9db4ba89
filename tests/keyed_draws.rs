//! `numerics.random = keyed`: each parcel, impact and bed patch draws from its
//! own generator, keyed by (seed, step, id), so what happens to a parcel does
//! not depend on where it sits in the parcel arrays — the property a split of
//! the parcels over threads or ranks needs (docs/distributed.md). The
//! sequential generator, drawn in array order, lacks it; both tests show that
//! too, so that they can fail.

use saltation::column::ColumnFlow;
use saltation::flow::{Domain, Flow, PrescribedFlow};
use saltation::grains::Parcels;
use saltation::scene::Scene;
use saltation::sim::Simulation;

mod common;
use common::scene;

/// Every parcel as (id, its 13 fields), sorted by id.
type Rows = Vec<(u64, [f64; 13])>;

fn rows(p: &Parcels) -> Rows {
    let mut r: Rows = (0..p.len())
        .map(|i| {
            (
                p.id[i],
                [
                    p.x[i],
                    p.y[i],
                    p.z[i],
                    p.u[i],
                    p.v[i],
                    p.w[i],
                    p.diameter[i],
                    p.count[i],
                    p.grain_mass[i],
                    p.stokes_rate[i],
                    p.turb_u[i],
                    p.turb_v[i],
                    p.turb_w[i],
                ],
            )
        })
        .collect();
    r.sort_by_key(|row| row.0);
    r
}

/// The parcels in reverse order (every field alike).
fn reverse(p: &mut Parcels) {
    for f in [
        &mut p.x,
        &mut p.y,
        &mut p.z,
        &mut p.u,
        &mut p.v,
        &mut p.w,
        &mut p.diameter,
        &mut p.count,
        &mut p.grain_mass,
        &mut p.stokes_rate,
        &mut p.turb_u,
        &mut p.turb_v,
        &mut p.turb_w,
    ] {
        f.reverse();
    }
    p.id.reverse();
}

/// Run `warm` steps, then continue two copies of that state for `steps`
/// steps, the second with its parcels in reverse order; the parcels of both
/// at the end, sorted by id.
fn twins<F: Flow>(s: &Scene, flow: impl Fn() -> F, warm: usize, steps: usize) -> (Rows, Rows) {
    let mut a = Simulation::new(s, flow()).unwrap();
    for _ in 0..warm {
        a.step().unwrap();
    }
    assert!(a.parcels.len() > 200, "{} parcels aloft", a.parcels.len());
    let mut b = Simulation::new(s, flow()).unwrap();
    b.restore(a.state());
    b.flow.restore_state(&a.flow.save_state()).unwrap();
    reverse(&mut b.parcels);
    for _ in 0..steps {
        a.step().unwrap();
        b.step().unwrap();
    }
    (rows(&a.parcels), rows(&b.parcels))
}

#[test]
fn keyed_draws_do_not_depend_on_the_order_of_the_parcels_one_way() {
    // A prescribed wind does not feel the grains, so nothing is summed over
    // parcels: with keyed draws the two orders give the same parcels, bit
    // for bit, rebounds, splash and entrainment included.
    for (random, same) in [("keyed", true), ("sequential", false)] {
        let s = scene(&[
            "flow.model=prescribed",
            &format!("numerics.random={random}"),
        ]);
        let flow = || {
            let d = &s.domain;
            PrescribedFlow::new(
                Domain {
                    lx: d.lx,
                    ly: d.ly,
                    lz: d.lz,
                },
                s.forcing.u_star,
                s.bed.roughness_length,
            )
        };
        let (a, b) = twins(&s, flow, 250, 150);
        assert!(a.len() > 1000, "{} parcels", a.len());
        let equal = a.len() == b.len()
            && a.iter()
                .zip(&b)
                .all(|(p, q)| p.0 == q.0 && p.1.map(f64::to_bits) == q.1.map(f64::to_bits));
        assert_eq!(
            equal,
            same,
            "{random}: {} against {} parcels",
            a.len(),
            b.len()
        );
    }
}

#[test]
fn keyed_draws_do_not_depend_on_the_order_of_the_parcels_two_way() {
    // The column sums the grains' forces per cell in parcel order, so the two
    // orders differ at round-off; the draws, turbulence included, follow the
    // parcels. After 30 steps the parcels agree to 1e-9 with keyed draws and
    // differ at the size of the turbulence with sequential ones.
    for (random, same) in [("keyed", true), ("sequential", false)] {
        let s = scene(&["flow.turbulence=on", &format!("numerics.random={random}")]);
        let flow = || ColumnFlow::from_scene(&s);
        let (a, b) = twins(&s, flow, 600, 30);
        let ids_agree = a.len() == b.len() && a.iter().zip(&b).all(|(p, q)| p.0 == q.0);
        let worst = if ids_agree {
            a.iter()
                .zip(&b)
                .flat_map(|(p, q)| p.1.iter().zip(q.1.iter()))
                .map(|(x, y)| (x - y).abs() / x.abs().max(1e-3))
                .fold(0.0, f64::max)
        } else {
            f64::INFINITY
        };
        if same {
            assert!(worst < 1e-9, "{random}: worst relative difference {worst}");
        } else {
            assert!(worst > 1e-3, "{random}: worst relative difference {worst}");
        }
    }
}

#[test]
fn parcel_ids_are_unique_and_follow_the_parcels_through_a_checkpoint() {
    let s = scene(&["flow.turbulence=on", "numerics.random=keyed"]);
    let mut sim = Simulation::new(&s, ColumnFlow::from_scene(&s)).unwrap();
    for _ in 0..1500 {
        sim.step().unwrap();
    }
    let ids: std::collections::HashSet<u64> = sim.parcels.id.iter().copied().collect();
    assert_eq!(ids.len(), sim.parcels.len());
    assert!(sim.parcels.len() > 500);
    // The ids are part of the saved state: a copy continues bit for bit.
    let mut copy = Simulation::new(&s, ColumnFlow::from_scene(&s)).unwrap();
    copy.restore(sim.state());
    copy.flow.restore_state(&sim.flow.save_state()).unwrap();
    for _ in 0..50 {
        sim.step().unwrap();
        copy.step().unwrap();
    }
    assert_eq!(rows(&sim.parcels), rows(&copy.parcels));
}
