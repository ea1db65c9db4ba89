//! Grain step on the prescribed flow and inside the LES: drag, integration,
//! impact test, force hand-off, in ns per parcel-step. Run on one core:
//! `RAYON_NUM_THREADS=1 cargo bench --bench grains`.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use saltation::flow::{Domain, Flow, PrescribedFlow};
use saltation::grains::{
    step_parcels, DragParams, GrainStep, Launch, Parcels, StepEvents, StepScratch,
};
use saltation::scene::Integrator;

const PARCELS: usize = 20_000;

fn parcels(drag: &DragParams) -> Parcels {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
    let mut p = Parcels::default();
    for i in 0..PARCELS {
        let d = 200e-6;
        let l = Launch {
            position: [
                rng.random::<f64>() * 6.4,
                rng.random::<f64>() * 6.4,
                0.01 + 0.1 * rng.random::<f64>(),
            ],
            velocity: [2.0 * rng.random::<f64>(), 0.0, rng.random::<f64>() - 0.5],
            diameter: d,
            count: 100.0,
            id: saltation::random::placed_id(i as u64),
        };
        p.push(&l, 918.4 * std::f64::consts::PI / 6.0 * d * d * d, drag);
    }
    p
}

fn bench_step(c: &mut Criterion) {
    let drag = DragParams {
        fluid_density: 1.34,
        viscosity: 1.24e-5,
        grain_density: 918.4,
        gravity: 9.81,
    };
    let domain = Domain {
        lx: 6.4,
        ly: 6.4,
        lz: 6.4,
    };
    let initial = parcels(&drag);
    let mut group = c.benchmark_group("grain_step");
    group.throughput(Throughput::Elements(PARCELS as u64));
    for (name, scheme) in [
        ("exponential", Integrator::Exponential),
        ("euler", Integrator::Euler),
    ] {
        let cfg = GrainStep {
            scheme,
            drag,
            dt: 1e-3,
        };
        let mut flow = PrescribedFlow::new(domain, 0.4, 1e-5);
        let mut scratch = StepScratch::default();
        let mut events = StepEvents::default();
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                || initial.clone(),
                |p| step_parcels(&mut flow, p, &mut scratch, &mut events, &cfg),
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
    // The same step inside the LES (trilinear sampling, 8-node force spreading).
    let scene = saltation::scene::Scene::default()
        .with_overrides(&["flow.model=les".to_string()])
        .expect("LES scene");
    let mut les = saltation::les::LesFlow::from_scene(&scene).expect("LES flow");
    let cfg = GrainStep {
        scheme: Integrator::Exponential,
        drag,
        dt: 1e-3,
    };
    let mut scratch = StepScratch::default();
    let mut events = StepEvents::default();
    let mut group = c.benchmark_group("grain_step_les");
    group.throughput(Throughput::Elements(PARCELS as u64));
    group.bench_function("exponential_32x32x64", |b| {
        b.iter_batched_ref(
            || initial.clone(),
            |p| step_parcels(&mut les, p, &mut scratch, &mut events, &cfg),
            BatchSize::LargeInput,
        )
    });
    group.finish();
    // Force spreading alone: 20 000 parcels onto the 32×32×64 grid's nodes,
    // with float sums (serial) and exact sums (on the pool's threads).
    let mut group = c.benchmark_group("spread_forces_les");
    group.throughput(Throughput::Elements(PARCELS as u64));
    let n = initial.len();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
    let force: Vec<Vec<f64>> = (0..3)
        .map(|_| (0..n).map(|_| 1e-6 * (rng.random::<f64>() - 0.5)).collect())
        .collect();
    for sums in ["float", "exact"] {
        let scene = saltation::scene::Scene::default()
            .with_overrides(&[
                "flow.model=les".to_string(),
                format!("les.force_sums={sums}"),
            ])
            .expect("LES scene");
        let mut les = saltation::les::LesFlow::from_scene(&scene).expect("LES flow");
        group.bench_function(format!("32x32x64_{sums}"), |b| {
            b.iter(|| {
                les.add_particle_forces(
                    &initial.x, &initial.y, &initial.z, &force[0], &force[1], &force[2],
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
