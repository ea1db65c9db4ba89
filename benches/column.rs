//! Whole column run: S1 at u* = 0.4 m s-1 (the built-in default scene) from
//! rest to steady statistics, on one core:
//! `RAYON_NUM_THREADS=1 cargo bench --bench column`.

use criterion::{criterion_group, criterion_main, Criterion};
use saltation::scene::Scene;
use saltation::sim::run_scene;

fn bench_default_scene(c: &mut Criterion) {
    let scene = Scene::default();
    let mut group = c.benchmark_group("column_run");
    group.sample_size(10);
    group.bench_function("s1_u0.4_to_steady", |b| {
        b.iter(|| {
            let out = run_scene(&scene, &mut |_| {}).expect("default scene runs");
            assert!(out.summary.steady);
            out.summary.q
        })
    });
    group.finish();
}

criterion_group!(benches, bench_default_scene);
criterion_main!(benches);
