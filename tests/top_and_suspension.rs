//! What the domain top does to grains (they leave, in every model, and are
//! accounted for), and the reported flux of grains above the saltation layer.

use saltation::column::ColumnFlow;
use saltation::grains::Launch;
use saltation::les::LesFlow;
use saltation::scene::Scene;
use saltation::sim::Simulation;

mod common;
use common::scene;

fn leaves_through_the_top<F: saltation::flow::Flow>(s: &Scene, flow: F) {
    let mut sim = Simulation::new(s, flow).unwrap();
    let lz = s.domain.lz;
    sim.launch(&Launch {
        position: [1.0, 1.0, lz - 1e-3],
        velocity: [3.0, 0.0, 5.0],
        diameter: 200e-6,
        count: 10.0,
        id: saltation::random::placed_id(0),
    });
    let mass = sim.parcels.total_mass();
    sim.step().unwrap();
    assert_eq!(sim.parcels.len(), 0, "the parcel left through the top");
    assert_eq!(sim.exited_mass.value(), mass, "and is counted as exited");
    assert!(sim.mass_budget_residual(mass).abs() <= 1e-15 * mass);
}

#[test]
fn grains_crossing_the_top_leave_in_the_column_and_the_les() {
    let s = scene(&["run.spinup=1"]);
    leaves_through_the_top(&s, ColumnFlow::from_scene(&s));
    let s = scene(&[
        "run.spinup=1",
        "flow.model=les",
        "les.nx=8",
        "les.ny=8",
        "les.nz=12",
        "les.precursor=none",
    ]);
    leaves_through_the_top(&s, LesFlow::from_scene(&s).unwrap());
}

#[test]
fn the_total_flux_counts_grains_above_the_saltation_layer() {
    // 100 um grains at u* = 0.8 with turbulence: many fly above H_Q = 0.15 m.
    let susp = saltation::sim::run_scene(
        &scene(&[
            "bed.mean_diameter=100e-6",
            "forcing.u_star=0.8",
            "flow.turbulence=on",
            "run.duration=6",
            "run.window=2",
            "run.stop_when_steady=false",
        ]),
        &mut |_| {},
    )
    .unwrap()
    .summary;
    assert!(
        susp.q_total > 1.05 * susp.q,
        "{} vs {}",
        susp.q_total,
        susp.q
    );
    assert!(susp.suspended_fraction > 0.02 && susp.suspended_fraction < 1.0);
    // 200 um grains at u* = 0.4, no turbulence: saltation only, the two agree.
    let salt = saltation::sim::run_scene(
        &scene(&[
            "flow.turbulence=off",
            "run.duration=6",
            "run.window=2",
            "run.stop_when_steady=false",
        ]),
        &mut |_| {},
    )
    .unwrap()
    .summary;
    assert!(salt.q_total >= salt.q);
    assert!(
        (salt.q_total - salt.q) < 0.01 * salt.q,
        "{} vs {}",
        salt.q_total,
        salt.q
    );
    assert!(salt.suspended_fraction < 0.01);
}
