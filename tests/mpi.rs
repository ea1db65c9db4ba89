//! The distributed LES on real MPI ranks (the `mpi` feature): each test,
//! started by the test harness, relaunches this same test binary under
//! `mpirun -np 2`, where every rank runs the test body for real and checks
//! its share against the serial result. Without the feature there is
//! nothing to launch, and one test says so.
//!
//!   cargo test --release --features mpi --test mpi

mod common;

#[cfg(not(feature = "mpi"))]
#[test]
fn mpi_tests_need_the_mpi_feature() {
    eprintln!(
        "skipped: built without the `mpi` feature; run `cargo test --release --features mpi --test mpi` \
         (needs Debian's libopenmpi-dev, openmpi-bin and libclang-dev)"
    );
}

#[cfg(feature = "mpi")]
mod on_mpi {
    use rustfft::num_complex::Complex64;
    use saltation::comm::mpi::World;
    use saltation::comm::Comm;
    use saltation::les::grid::Grid;
    use saltation::les::pressure::Pressure;
    use saltation::les::slab::{SlabPressure, Slabs};
    use std::process::Command;

    /// Under `mpirun` Open MPI names the job's size in the environment.
    fn under_mpirun() -> bool {
        std::env::var_os("OMPI_COMM_WORLD_SIZE").is_some()
    }

    /// One mpirun at a time: two starting together race to create Open
    /// MPI's session directory (/tmp/ompi.<host>.<uid>) and one fails
    /// ("mkdir ... File exists", seen once in five runs).
    fn mpirun_turn() -> std::sync::MutexGuard<'static, ()> {
        static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
        ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Run test `name` of this binary on `ranks` MPI ranks; panics with the
    /// ranks' output if any of them failed.
    fn launch(name: &str, ranks: usize) {
        if Command::new("mpirun").arg("--version").output().is_err() {
            panic!(
                "the mpi feature is on but `mpirun` is not on PATH: install Debian's openmpi-bin"
            );
        }
        let _turn = mpirun_turn();
        let exe = std::env::current_exe().expect("the test binary's path");
        // Each rank's output to its own file: on one stream the ranks'
        // writes interleave within lines (a summary split in two was seen).
        let logs = std::env::temp_dir().join(format!(
            "saltation-mpi-{}-{}",
            std::process::id(),
            name.replace("::", "-")
        ));
        std::fs::remove_dir_all(&logs).ok();
        // Under `timeout`: a rank that fails while its partner waits in a
        // collective would otherwise hang the test for ever.
        let out = Command::new("timeout")
            .args([
                "300",
                "mpirun",
                "-np",
                &ranks.to_string(),
                "--oversubscribe",
                "--output-filename",
            ])
            .arg(&logs)
            // The CI and these machines run as root, which Open MPI refuses
            // unless told twice.
            .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
            .arg(&exe)
            .args([name, "--exact", "--test-threads=1", "--nocapture"])
            .output()
            .unwrap_or_else(|e| panic!("`timeout` (coreutils) cannot be started ({e})"));
        // Open MPI 4 writes <dir>/1/rank.<r>/stdout (and stderr).
        let rank_output = |r: usize, stream: &str| {
            std::fs::read_to_string(logs.join(format!("1/rank.{r}/{stream}"))).unwrap_or_default()
        };
        let all = (0..ranks)
            .map(|r| {
                format!(
                    "rank {r} stdout:\n{}\nrank {r} stderr:\n{}",
                    rank_output(r, "stdout"),
                    rank_output(r, "stderr")
                )
            })
            .collect::<Vec<_>>()
            .join("\n");
        assert!(
            out.status.success(),
            "{ranks} ranks of {name} failed:\n{}\n{}\n{all}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        for r in 0..ranks {
            assert!(
                rank_output(r, "stdout").contains("test result: ok. 1 passed"),
                "rank {r} did not run the test:\n{all}"
            );
        }
        std::fs::remove_dir_all(&logs).ok();
    }

    /// Random velocities as the LES keeps them, the same on every rank.
    fn fields(g: &Grid) -> [Vec<Complex64>; 3] {
        let f = |seed, bed| saltation::les::spectral::random_spectral_field(g, seed, bed);
        [f(42, false), f(43, false), f(44, true)]
    }

    #[test]
    fn two_ranks_project_bit_for_bit_as_one() {
        if !under_mpirun() {
            return launch("on_mpi::two_ranks_project_bit_for_bit_as_one", 2);
        }
        let world = World::init().expect("MPI starts");
        assert_eq!(world.size(), 2);
        let g = Grid::new(16, 12, 14, 2.0, 1.5, 1.0, 2.0);
        let ns = g.splane();
        let [mut u, mut v, mut w] = fields(&g);
        let cut = |f: &[Complex64], r: std::ops::Range<usize>| f[r.start * ns..r.end * ns].to_vec();
        let slabs = Slabs::even(&g, world.size()).unwrap();
        let mine = slabs.levels_of(world.rank());
        let (mut us, mut vs, mut ws) = (
            cut(&u, mine.clone()),
            cut(&v, mine.clone()),
            cut(&w, mine.clone()),
        );
        let mut phis = vec![Complex64::new(0.0, 0.0); us.len()];
        SlabPressure::new(&g, &slabs, world.rank())
            .project(&g, &world, &mut us, &mut vs, &mut ws, &mut phis);
        let mut phi = vec![Complex64::new(0.0, 0.0); u.len()];
        Pressure::new(&g).project(&g, &mut u, &mut v, &mut w, &mut phi);
        assert_eq!(us, cut(&u, mine.clone()), "u on rank {}", world.rank());
        assert_eq!(vs, cut(&v, mine.clone()), "v on rank {}", world.rank());
        assert_eq!(ws, cut(&w, mine.clone()), "w on rank {}", world.rank());
        assert_eq!(phis, cut(&phi, mine), "phi on rank {}", world.rank());
    }

    #[test]
    fn two_ranks_step_the_les_bit_for_bit_as_one_and_resume_their_checkpoints() {
        if !under_mpirun() {
            return launch(
                "on_mpi::two_ranks_step_the_les_bit_for_bit_as_one_and_resume_their_checkpoints",
                2,
            );
        }
        use saltation::flow::Flow;
        use saltation::les::slab_flow::SlabLes;
        use saltation::les::LesFlow;
        let world = World::init().expect("MPI starts");
        let mut o = crate::common::STRETCHED_TEST_LES.to_vec();
        o.push("les.closure_interval=2");
        let scene = crate::common::scene(&o);
        let start = LesFlow::from_scene(&scene).unwrap();
        let mut whole = LesFlow::from_scene(&scene).unwrap();
        let slabs = Slabs::even(start.grid(), world.size()).unwrap();
        let mut slab = SlabLes::from_whole(&start, &slabs, world.rank());
        let mut saved = Vec::new();
        let mut later = Vec::new();
        for n in 0..5 {
            let dt = whole.max_stable_dt();
            whole.step(dt).unwrap();
            slab.step(&world, dt).unwrap();
            if n == 2 {
                saved = slab.save_state();
            } else if n > 2 {
                later.push(dt);
            }
        }
        // Each rank's checkpoint after 3 steps resumes bit for bit.
        let mut resumed = SlabLes::from_whole(&start, &slabs, world.rank());
        resumed.restore_state(&world, &saved).unwrap();
        for &dt in &later {
            resumed.step(&world, dt).unwrap();
        }
        assert_eq!(resumed.owned_velocity(), slab.owned_velocity(), "resumed");
        let ns = start.grid().splane();
        let r = slab.levels();
        let (u, v, w) = whole.spectral_velocity();
        let [su, sv, sw] = slab.owned_velocity();
        let cut = |f: &[Complex64]| f[r.start * ns..r.end * ns].to_vec();
        assert_eq!(su, cut(u), "u on rank {}", world.rank());
        assert_eq!(sv, cut(v), "v on rank {}", world.rank());
        assert_eq!(sw, cut(w), "w on rank {}", world.rank());
        assert_eq!(slab.cfl_rate(), whole.cfl_rate());
        assert_eq!(
            slab.mean_surface_friction_velocity(),
            whole.mean_surface_friction_velocity()
        );
    }

    /// Run the Slurm recipe `name` of validation/cluster as a job of `ranks`
    /// tasks would run it (mpirun as the launcher), for `scene` into `out`.
    fn run_recipe(
        name: &str,
        scene: &std::path::Path,
        out: impl AsRef<std::ffi::OsStr>,
        ranks: usize,
    ) -> std::process::Output {
        let recipe = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("validation/cluster")
            .join(name);
        Command::new("timeout")
            .args(["300", "bash"])
            .arg(recipe)
            .env("SCENE", scene)
            .env("OUT", out)
            .env("SALTATION", env!("CARGO_BIN_EXE_saltation"))
            .env("SLURM_NTASKS", ranks.to_string())
            .env(
                "MPI_LAUNCHER",
                format!("mpirun --oversubscribe -np {ranks}"),
            )
            .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
            .env("CI", "1")
            .output()
            .unwrap()
    }

    /// The Slurm recipe for an MPI precursor, run as a job of 2 tasks would
    /// run it (mpirun as the launcher), writes the file a single process
    /// writes, byte for byte.
    #[test]
    fn the_mpi_precursor_recipe_writes_the_serial_file() {
        if under_mpirun() {
            return; // this test starts its own job
        }
        let dir =
            std::env::temp_dir().join(format!("saltation-mpi-precursor-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scene = dir.join("scene.toml");
        std::fs::write(
            &scene,
            "[flow]\nmodel = \"les\"\n[les]\nnx = 16\nny = 16\nnz = 16\nprecursor_time = 2.0\n",
        )
        .unwrap();
        let exe = env!("CARGO_BIN_EXE_saltation");
        let serial = dir.join("serial.bin");
        let o = Command::new(exe)
            .args(["precursor", scene.to_str().unwrap(), "--out"])
            .arg(&serial)
            .env("CI", "1")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let ranks = dir.join("ranks.bin");
        let _turn = mpirun_turn();
        let o = run_recipe("precursor-mpi.sbatch", &scene, &ranks, 2);
        assert!(
            o.status.success(),
            "{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(
            std::fs::read(&serial).unwrap() == std::fs::read(&ranks).unwrap(),
            "the 2-rank precursor differs from the serial one"
        );
        // A job of more ranks than the grid has level pairs: one line.
        let o = run_recipe("precursor-mpi.sbatch", &scene, dir.join("too-many.bin"), 9);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(
            err.contains("9 ranks cannot share the grid's 16 z levels"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    /// The Slurm recipe for one MPI LES run, as a job of 2 tasks would run
    /// it: the saltation LES with grains split over 2 MPI ranks gives the
    /// single process's Q, u*,eq and mean parcel count to 1e-12 (the bound of
    /// tests/ranks.rs), a closed mass budget, and a checkpoint per rank.
    #[test]
    fn the_mpi_les_recipe_gives_the_single_process_run() {
        if under_mpirun() {
            return; // this test starts its own job
        }
        let dir = std::env::temp_dir().join(format!("saltation-mpi-les-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).unwrap();
        let scene = dir.join("scene.toml");
        std::fs::write(
            &scene,
            "[flow]\nmodel = \"les\"\n[domain]\nlz = 0.4\n[les]\nnx = 16\nny = 8\nnz = 16\nprecursor = \"none\"\n\
             [numerics]\nrandom = \"keyed\"\nparcel_mass = 2e-4\n\
             [run]\nduration = 0.4\nwindow = 0.2\nstop_when_steady = false\ncheckpoint_interval = 0.2\n\
             [output]\nsample_interval = 0.01\nsnapshot_interval = 0.2\n",
        )
        .unwrap();
        let exe = env!("CARGO_BIN_EXE_saltation");
        let single = dir.join("single");
        let o = Command::new(exe)
            .args(["run", scene.to_str().unwrap(), "--quiet", "--out"])
            .arg(&single)
            .env("CI", "1")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let split = dir.join("split");
        let _turn = mpirun_turn();
        let o = run_recipe("les-mpi.sbatch", &scene, &split, 2);
        assert!(
            o.status.success(),
            "{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let summary = |d: &std::path::Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
        };
        let (a, b) = (summary(&split), summary(&single));
        assert!(b["Q"].as_f64().unwrap() > 0.0);
        for key in ["Q", "u_star_eq", "mass_aloft"] {
            let (x, y) = (a[key].as_f64().unwrap(), b[key].as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-12 * y.abs(),
                "{key}: {x:e} on 2 ranks, {y:e} on one"
            );
        }
        assert_eq!(a["parcels"], b["parcels"]);
        assert!(a["mass_budget_residual"].as_f64().unwrap().abs() <= 1e-12);
        for r in 0..2 {
            assert!(
                split
                    .join(format!("checkpoint.rank-{r}-of-2.bin"))
                    .is_file(),
                "rank {r}'s checkpoint"
            );
        }
        // Rank 0 writes the snapshots, gathered: as many as the single
        // process, each as large (the same parcel count and field).
        for k in 1..=2 {
            let size = |d: &std::path::Path| {
                std::fs::metadata(saltation::run_files::snapshot_path(d, k))
                    .map(|m| m.len())
                    .unwrap_or_else(|e| panic!("snapshot {k} in {}: {e}", d.display()))
            };
            assert_eq!(size(&split), size(&single), "snapshot {k}");
        }
        assert!(!saltation::run_files::snapshot_path(&split, 3).exists());
        // Sequential draws cannot be split: one line from rank 0, the job fails.
        let o = Command::new("timeout")
            .args(["300", "mpirun", "--oversubscribe", "-np", "2", exe, "run"])
            .arg(&scene)
            .args([
                "--mpi",
                "--quiet",
                "--set",
                "numerics.random=sequential",
                "--out",
            ])
            .arg(dir.join("refused"))
            .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
            .env("CI", "1")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert_eq!(err.matches("error:").count(), 1, "{err}");
        assert!(err.contains("numerics.random = \"sequential\""), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn all_gather_and_all_to_all_on_mpi_match_the_thread_ranks() {
        if !under_mpirun() {
            return launch(
                "on_mpi::all_gather_and_all_to_all_on_mpi_match_the_thread_ranks",
                2,
            );
        }
        let world = World::init().expect("MPI starts");
        let p = world.rank();
        let body = |c: &dyn Comm| {
            let sc = [1, 2];
            let send: Vec<f64> = [(0, 1), (1, 2)]
                .iter()
                .flat_map(|&(q, n)| std::iter::repeat_n((10 * c.rank() + q) as f64, n))
                .collect();
            let rc = [c.rank() + 1; 2];
            let mut recv = vec![0.0; 2 * (c.rank() + 1)];
            c.all_to_all_v(&send, &sc, &mut recv, &rc);
            (recv, c.all_gather(&[c.rank() as f64 + 0.5]))
        };
        let threads = saltation::comm::Threads::run(2, |c| body(c));
        assert_eq!(body(&world), threads[p]);
    }

    #[test]
    fn two_ranks_migrate_parcels_to_their_owners_losing_none() {
        if !under_mpirun() {
            return launch(
                "on_mpi::two_ranks_migrate_parcels_to_their_owners_losing_none",
                2,
            );
        }
        use saltation::grains::migrate::{migrate, MigrationScratch};
        let world = World::init().expect("MPI starts");
        let r = world.rank();
        let mut p = saltation::grains::Parcels::default();
        for i in 0..40 + 7 * r {
            let z = ((i * 37 + 11 * r) % 100) as f64 / 100.0;
            p.x.push(i as f64);
            p.y.push(r as f64);
            p.z.push(z);
            p.u.push(1.0 + z);
            p.v.push(-z);
            p.w.push(0.5 - z);
            p.diameter.push(2e-4);
            p.count.push(1.0 + i as f64);
            p.grain_mass.push(4e-9);
            p.stokes_rate.push(100.0);
            p.turb_u.push(0.0);
            p.turb_v.push(0.0);
            p.turb_w.push(0.0);
            p.id.push((r * 1000 + i) as u64);
        }
        let budget = |p: &saltation::grains::Parcels| {
            let m = |i: usize| p.count[i] * p.grain_mass[i];
            let n = p.len();
            let sum = |f: &dyn Fn(usize) -> f64| (0..n).map(f).sum::<f64>();
            let local = [
                n as f64,
                sum(&m),
                sum(&|i| m(i) * p.u[i]),
                sum(&|i| m(i) * p.w[i]),
            ];
            let all = world.all_gather(&local);
            [0, 1, 2, 3].map(|k| all[k] + all[4 + k])
        };
        let before = budget(&p);
        let edges = [[f64::NEG_INFINITY, 0.45], [0.45, f64::INFINITY]][r];
        migrate(&mut p, &world, edges, &mut MigrationScratch::default());
        // Every collective first, the checks after, so that a failing rank
        // never leaves its partner waiting.
        let after = budget(&p);
        assert!(
            p.z.iter().all(|z| (edges[0]..edges[1]).contains(z)),
            "rank {r} holds only its own"
        );
        assert_eq!(before[0], after[0], "parcel count");
        // Round-off of sums in another order, against the sums of magnitudes
        // (|u|, |w| <= 2 here).
        let scale = [0.0, before[1], 2.0 * before[1], 2.0 * before[1]];
        for k in 1..4 {
            assert!(
                (before[k] - after[k]).abs() <= 1e-14 * scale[k],
                "budget {k}: {} vs {}",
                before[k],
                after[k]
            );
        }
    }
}
