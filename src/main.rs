//! The `saltation` command line: parse, build, dispatch, report errors.
//! The only place that prints.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use saltation::scene::{self, Scene};
use saltation::sim::{self, driver::Progress};
use std::path::PathBuf;
use std::process::ExitCode;

/// An LES run's mean step is judged against the grains' response time
/// (`sim::coarse_step_warning`) once it has taken this many steps and run
/// [`TIME_TO_JUDGE_THE_STEP_S`] of simulated time (or reached its end): its
/// first steps are shorter than the developed flow's (a 50 µm bed on the
/// laptop grid: 0.5 ms at first, 2.5 ms on average over its first 0.3 s).
const STEPS_TO_JUDGE_THE_STEP: u64 = 20;
/// See [`STEPS_TO_JUDGE_THE_STEP`] [s].
const TIME_TO_JUDGE_THE_STEP_S: f64 = 1.0;

/// println! that ignores a closed pipe (`saltation fit ... | head`) instead of panicking.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

/// print! that ignores a closed pipe.
macro_rules! say_raw {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout().lock(), $($arg)*);
    }};
}

#[derive(Parser)]
#[command(
    name = "saltation",
    version,
    about = "Snow saltation: LES and column model sharing one grain engine"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one scene (none: the built-in default scene) and write a run directory.
    Run {
        /// Scene file (TOML); omitted: the built-in default scene.
        scene: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
        /// Override a scene key, e.g. --set forcing.u_star=0.6 (repeatable).
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        set: Vec<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Continue from OUT/checkpoint.bin (written when run.checkpoint_interval > 0;
        /// with --mpi each rank from its own, on the same rank count). The scene
        /// must be the checkpoint's, but run.duration may be longer: a finished
        /// record is then lengthened.
        #[arg(long)]
        resume: bool,
        /// Split the LES over the ranks of an MPI job in z-slabs
        /// (`mpirun -np P saltation run --mpi ...`; needs a binary built with
        /// `--features mpi` and numerics.random = "keyed", docs/distributed.md).
        /// Rank 0 writes the run directory; each rank its own checkpoint,
        /// OUT/checkpoint.rank-R-of-P.bin.
        #[arg(long)]
        mpi: bool,
    },
    /// Run a sweep (a table of cases) in parallel; rerun the same command to resume.
    Sweep {
        /// Sweep file (TOML): base scene, fixed overrides, axes, beds.
        sweep: PathBuf,
        #[arg(long, default_value = "out/sweep")]
        out: PathBuf,
        /// Run only cases with index ≡ i (mod n), e.g. --shard 0/4 (cluster array jobs).
        #[arg(long)]
        shard: Option<String>,
        /// Override a key of every case's scene.
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        set: Vec<String>,
        #[arg(long)]
        quiet: bool,
        /// Run nothing: list each case of the sweep in --out as done (with
        /// its Q, u*,eq and steady flag), in progress (how far its last
        /// checkpoint got, and its record so far: Q and u*,eq over the
        /// record's longest steady tail, whether that is steady, and the
        /// standard error of Q; docs/model.md §7.5a), failed or pending.
        #[arg(long)]
        status: bool,
    },
    /// Join the directories of sweep shards into one table.
    Merge {
        /// Sweep directories (shards of one sweep).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long, default_value = "out/merged")]
        out: PathBuf,
        /// Write the table even if cases are missing.
        #[arg(long)]
        partial: bool,
        /// Take each case's statistics again over the long part of its
        /// record (series/<id>.csv) instead of its run's last window: from
        /// T0 seconds after erosion to the end, or `auto` for the start that
        /// leaves the most independent samples (Chodera 2016). Standard
        /// errors count the record's correlation; the steady flag tests the
        /// window's drift (docs/model.md §7.5a).
        #[arg(long, value_name = "auto|T0")]
        window: Option<String>,
        /// With --window: the sweep file the directories were made from
        /// (default: the one their sweep.json names).
        #[arg(long, value_name = "FILE")]
        sweep: Option<PathBuf>,
        /// With --window: the --set the sweep was run with.
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        set: Vec<String>,
    },
    /// Fit the mass-flux laws to a sweep table, per bed.
    Fit {
        /// A sweep's table.csv; several are fitted as one table (they must
        /// vary the same scene keys; case ids get their table's directory name)
        #[arg(required = true, num_args = 1..)]
        tables: Vec<PathBuf>,
        #[arg(long, default_value = "out/fit")]
        out: PathBuf,
        /// Fit a bed whose rows mix flow models or column turbulence on and off
        /// (refused otherwise: its points come from two models).
        #[arg(long)]
        allow_mixed: bool,
        /// How each bed's u*,it is read off its rows: "reference" (u*,eq at
        /// u* = 0.4 m s-1, or interpolated between rows around it; a bed with
        /// neither is refused) or "nearest" (also: u*,eq at the u* nearest 0.4,
        /// for a partial table; each bed's u_star_it_source says which).
        #[arg(long, default_value = "reference")]
        threshold: saltation::fit::ThresholdRule,
    },
    /// Fit closed forms of u*,it(<d>, sd_d, phi) and the flux coefficient across
    /// all beds of a sweep table; compare them by leave-one-bed-out
    /// cross-validation; write the JSON, the residuals and the host-model exports.
    Parameterise {
        /// A sweep's table.csv (one flow model); several are parameterised as
        /// one table, as for `fit`
        #[arg(required = true, num_args = 1..)]
        tables: Vec<PathBuf>,
        #[arg(long, default_value = "out/parameterisation")]
        out: PathBuf,
        /// How each bed's observed u*,it is read off its rows: "reference" or
        /// "nearest", as for `fit`.
        #[arg(long, default_value = "reference")]
        threshold: saltation::fit::ThresholdRule,
    },
    /// Fit one column-only scene key (one global value) so that the column
    /// reproduces an LES table case by case, by a uniform scan and argmin's
    /// Brent method; score the result on LES cases held back from the fit.
    /// Rerun the same command to resume: finished column runs are kept.
    Calibrate(CalibrateArgs),
    /// Tabulate the literature mass-flux laws (CSV on standard output).
    Models {
        /// Friction velocities [m s-1], comma separated.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "0.2,0.3,0.4,0.5,0.6,0.7,0.8"
        )]
        u_star: Vec<f64>,
        /// Impact threshold friction velocity u*,it [m s-1].
        #[arg(long, default_value_t = 0.175)]
        u_star_it: f64,
        /// Mean grain diameter [m].
        #[arg(long, default_value_t = 200e-6)]
        diameter: f64,
        /// Use Bagnold's constant for highly non-uniform grains (2.8 instead of 1.5).
        #[arg(long)]
        non_uniform: bool,
        /// Add the Doorschot & Lehning (2002) steady-state model.
        #[arg(long)]
        doorschot_lehning: bool,
    },
    /// Build the validation report (HTML + Markdown + SVG plots) from run and sweep directories.
    Report {
        /// Run directories (with summary.json) and sweep directories (with
        /// table.csv); A+B reads the sweep directories A and B as one table
        /// (the same keys, no case twice, as `fit TABLE...` joins them).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        #[arg(long, default_value = "out/report")]
        out: PathBuf,
    },
    /// Run one scene at rising fidelity and tabulate wall time against error.
    Tradeoff {
        /// Scene file (TOML); omitted: the built-in default scene.
        scene: Option<PathBuf>,
        #[arg(long, default_value = "out/tradeoff")]
        out: PathBuf,
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        set: Vec<String>,
        /// Add LES levels (coarse, medium, fine grids; the fine one is the reference).
        #[arg(long)]
        les: bool,
    },
    /// Run the matrix of extreme scenes; each must end bounded or stop with a diagnosis.
    CheckExtremes {
        #[arg(long, default_value = "out/extremes")]
        out: PathBuf,
    },
    /// Build the particle-free turbulent LES field (precursor) of a scene's grid
    /// and write it; `les.precursor = "auto"` finds it in the cache, or name the file.
    Precursor {
        /// Scene file (TOML); omitted: the built-in default scene with flow.model = les.
        scene: Option<PathBuf>,
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        set: Vec<String>,
        /// Precursor file to write; omitted: the user cache, where `auto` looks.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Build nothing: describe this precursor file (grid, the name `auto`
        /// looks for, how its turbulence equilibrated).
        #[arg(long, value_name = "FILE", conflicts_with_all = ["scene", "out", "set", "mpi"])]
        inspect: Option<PathBuf>,
        /// Build on the ranks of an MPI job, one z-slab each, the same file
        /// bit for bit (`mpirun -np P saltation precursor --mpi ...`; needs a
        /// binary built with `--features mpi`, docs/distributed.md).
        #[arg(long)]
        mpi: bool,
    },
    /// Print the default scene as commented TOML (every key, unit, default, range).
    Scene {
        /// Override keys before printing.
        #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
        set: Vec<String>,
    },
}

fn progress_bar(quiet: bool, duration: f64) -> ProgressBar {
    if quiet || std::env::var_os("CI").is_some() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new((duration * 1000.0) as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {msg} (ETA {eta})")
            .expect("valid template"),
    );
    bar
}

/// The MPI job of `--mpi`: rsmpi's world, with the `mpi` feature.
#[cfg(feature = "mpi")]
use saltation::comm::mpi::World as MpiWorld;

/// Without the `mpi` feature there is no MPI job: a type with no values, so
/// that the code that runs on one reads the same in both builds.
#[cfg(not(feature = "mpi"))]
enum MpiWorld {}

#[cfg(not(feature = "mpi"))]
impl saltation::comm::Comm for MpiWorld {
    fn rank(&self) -> usize {
        match *self {}
    }
    fn size(&self) -> usize {
        match *self {}
    }
    fn all_to_all_v(&self, _: &[f64], _: &[usize], _: &mut [f64], _: &[usize]) {
        match *self {}
    }
    fn shift(&self, _: Option<usize>, _: &[f64], _: Option<usize>, _: &mut [f64]) {
        match *self {}
    }
    fn all_gather_into(&self, _: &[f64], _: &mut [f64]) {
        match *self {}
    }
}

/// The MPI job `--mpi` asks for, joined here (`None` without the flag); a
/// build without the `mpi` feature refuses the flag in one line.
fn mpi_world(mpi: bool) -> Result<Option<MpiWorld>> {
    if !mpi {
        return Ok(None);
    }
    #[cfg(feature = "mpi")]
    return Ok(Some(MpiWorld::init()?));
    #[cfg(not(feature = "mpi"))]
    anyhow::bail!(
        "--mpi: this saltation was built without the mpi feature; rebuild with `cargo build --release --features mpi` (needs Debian's libopenmpi-dev, openmpi-bin and libclang-dev) and start it under mpirun"
    )
}

/// This process's rank and the job's rank count (0 of 1 without a job).
fn rank_and_size(world: &Option<MpiWorld>) -> (usize, usize) {
    use saltation::comm::Comm;
    world.as_ref().map_or((0, 1), |w| (w.rank(), w.size()))
}

fn cmd_run(
    scene_path: Option<PathBuf>,
    out: PathBuf,
    set: Vec<String>,
    quiet: bool,
    resume: bool,
    mpi: bool,
) -> Result<()> {
    // Before anything is read or written.
    let world = mpi_world(mpi)?;
    let (rank, ranks) = rank_and_size(&world);
    // The lowest rank speaks and writes the run directory; the others keep
    // only their checkpoints.
    let lead = rank == 0;
    let quiet = quiet || !lead;
    let scene = saltation::run_files::load_scene(scene_path.as_deref(), &set)?;
    let checkpoint_path = if mpi {
        out.join(format!("checkpoint.rank-{rank}-of-{ranks}.bin"))
    } else {
        out.join("checkpoint.bin")
    };
    if resume {
        if let Some(s) = saltation::run_files::finished_run(&out, &scene)? {
            if lead {
                say!(
                    "complete           {} already holds this finished run; nothing to resume, nothing changed",
                    out.display()
                );
                print_summary(&s, &out);
            }
            return Ok(());
        }
    }
    check_memory(&scene)?;
    // The column steps by numerics.dt; the LES's CFL and diffusion limits
    // usually take a much smaller step, so its step is judged once it runs.
    let step_known_later = sim::driver::resolve_model(&scene) == scene::FlowModel::Les;
    if !step_known_later {
        if let Some(w) = sim::coarse_step_warning(&scene, scene.numerics.dt).filter(|_| lead) {
            eprintln!("warning: {w}");
        }
    }
    let step_judged = std::cell::Cell::new(!(step_known_later && lead));
    saltation::io::check_writable(&out)?;
    let resume_bytes = if resume {
        let bytes = std::fs::read(&checkpoint_path)
            .with_context(|| format!("--resume: {}", checkpoint_path.display()))?;
        // Refuse a damaged checkpoint before anything is built or computed.
        sim::checkpoint::verify(&bytes)
            .with_context(|| format!("--resume: {}", checkpoint_path.display()))?;
        Some(bytes)
    } else {
        None
    };
    prepare_precursor(&scene, quiet)?;
    // Said once the run is under way, so that a run refused on building its
    // flow (a precursor of another grid, say) shows only its error line.
    let parcel_warning = std::cell::RefCell::new(if resume_bytes.is_none() && lead {
        sim::les_parcel_warning(&scene)?
    } else {
        None
    });
    let warn_parcels = |bar: &ProgressBar| {
        if let Some(w) = parcel_warning.borrow_mut().take() {
            bar.suspend(|| eprintln!("warning: {w}"));
        }
    };
    if resume_bytes.is_none() && lead {
        saltation::run_files::clear_snapshots(&out)?;
    }
    let bar = progress_bar(quiet, scene.run.duration);
    let started = std::time::Instant::now();
    // Where this segment started (a resumed run starts at its checkpoint).
    let first = std::cell::Cell::new(None::<(f64, u64)>);
    let mut on_progress = |p: &Progress| {
        warn_parcels(&bar);
        bar.set_position((p.time.max(0.0) * 1000.0) as u64);
        let elapsed = started.elapsed().as_secs_f64().max(1e-9);
        let (t0, s0) = first.get().unwrap_or((p.time, p.steps));
        first.set(Some((t0, s0)));
        let steps_per_s = (p.steps - s0) as f64 / elapsed;
        // Mean step so far (the LES's CFL step may be below numerics.dt).
        let mean_dt = (p.time - t0) / (p.steps - s0).max(1) as f64;
        let judged_over = p.time - t0 >= TIME_TO_JUDGE_THE_STEP_S || p.time >= p.duration - mean_dt;
        if !step_judged.get() && p.steps - s0 >= STEPS_TO_JUDGE_THE_STEP && judged_over {
            step_judged.set(true);
            if let Some(w) = sim::coarse_step_warning(&scene, mean_dt) {
                bar.suspend(|| eprintln!("warning: {w}"));
            }
        }
        bar.set_message(format!(
            "t = {:.2} s, {:.0} steps/s, {} parcels, u*s = {:.3} m/s, {}",
            p.time,
            steps_per_s,
            p.parcels,
            p.u_star_s,
            wall_time_left(p.duration - p.time, mean_dt, steps_per_s)
        ));
    };
    let mut write_checkpoint = |bytes: &[u8]| -> Result<(), sim::SinkError> {
        Ok(saltation::io::write_atomic(&checkpoint_path, bytes)?)
    };
    // A split run gathers each snapshot to the lowest rank, which writes it.
    let mut write_snapshot = |s: &sim::Snapshot| -> Result<(), sim::SinkError> {
        if lead {
            saltation::run_files::write_snapshot(&out, s)?;
        }
        Ok(())
    };
    // Progress by wall clock: the bar moves every quarter second however slow
    // a step is (an LES step can take a second of wall time).
    let mut callbacks = vec![sim::Scheduled::new(
        "progress",
        sim::Trigger::wall_clock(std::time::Duration::from_millis(250)),
        sim::callbacks::ProgressReporter {
            report: &mut on_progress,
        },
    )];
    if scene.run.checkpoint_interval > 0.0 {
        callbacks.push(sim::Scheduled::new(
            sim::callbacks::CHECKPOINTS,
            sim::Trigger::run_time(scene.run.checkpoint_interval),
            sim::callbacks::Checkpointer {
                sink: &mut write_checkpoint,
            },
        ));
    }
    if scene.output.snapshot_interval > 0.0 {
        callbacks.push(sim::Scheduled::new(
            sim::callbacks::SNAPSHOTS,
            sim::Trigger::erosion_time(scene.output.snapshot_interval),
            sim::callbacks::Snapshotter {
                sink: &mut write_snapshot,
            },
        ));
    }
    let result = match &world {
        Some(w) => sim::driver::run_scene_on_ranks(&scene, w, callbacks, resume_bytes),
        None => sim::run_scene_with_callbacks(&scene, callbacks, resume_bytes),
    };
    let output = match result {
        // Every rank of a split run meets the same error (each is decided on
        // values the ranks share); the lowest reports it, once, and its exit
        // status fails the job. The others end quietly: one that exited with
        // an error first would have mpirun kill the lowest before it says why.
        Err(_) if !lead => return Ok(()),
        Err(e @ sim::SimError::Interrupted { checkpointed, .. }) => {
            bar.finish_and_clear();
            if checkpointed && mpi {
                anyhow::bail!(
                    "{e}: {}, one per rank; continue with the same command plus --resume on {ranks} ranks",
                    out.join("checkpoint.rank-*.bin").display()
                );
            }
            if checkpointed {
                anyhow::bail!(
                    "{e}: {}; continue with the same command plus --resume",
                    checkpoint_path.display()
                );
            }
            anyhow::bail!("{e}; nothing was written");
        }
        other => other?,
    };
    bar.finish_and_clear();
    warn_parcels(&bar);
    if !lead {
        return Ok(());
    }
    saltation::run_files::write_run(&out, &scene, &output)
        .with_context(|| format!("writing run directory {}", out.display()))?;
    print_summary(&output.summary, &out);
    if let Some(w) = sim::les_parcel_count_warning(&scene, &output.summary) {
        eprintln!("warning: {w}");
    }
    Ok(())
}

/// `saltation sweep --status`: one line per case, then the counts.
fn print_sweep_status(sweep: &saltation::sweep::Sweep, out: &std::path::Path) -> Result<()> {
    use saltation::sweep::dir::CaseStatus;
    let cases = saltation::sweep::dir::status(sweep, out)?;
    say!(
        "{:<8} {:<8} {:>9} {:>10} {:>14} {:>13} {:>6}",
        "case",
        "status",
        "t_s",
        "wall_s",
        "Q_kg_m_s",
        "u_star_eq_m_s",
        "steady"
    );
    let mut counts = [0usize; 4];
    for (id, state) in &cases {
        match state {
            CaseStatus::Done(o) => {
                counts[0] += 1;
                let steady = match o.steady {
                    Some(true) => "yes",
                    Some(false) => "no",
                    None => "-",
                };
                say!(
                    "{id:<8} {:<8} {:>9.1} {:>10.0} {:>14.5e} {:>13.4} {steady:>6}",
                    "done",
                    o.simulated_s,
                    o.wall_time_s,
                    o.q,
                    o.u_star_eq
                );
            }
            CaseStatus::Running(p) => {
                counts[1] += 1;
                // The record so far: its mean over its longest steady tail.
                let record = match &p.record {
                    Some(r) => format!(
                        " {:>14.5e} {:>13.4} {:>6}   (record from {:.0} s, se(Q) {:.1} %; ",
                        r.q.mean,
                        r.u_star_s.mean,
                        if r.steady { "yes" } else { "no" },
                        r.start_s,
                        100.0 * r.q.se / r.q.mean.abs().max(f64::MIN_POSITIVE),
                    ),
                    None => "   (".to_string(),
                };
                say!(
                    "{id:<8} {:<8} {:>9.1} {:>10.0}{record}{} parcels, step {})",
                    "running",
                    p.time_since_erosion,
                    p.wall_time_s,
                    p.parcels,
                    p.steps
                );
            }
            CaseStatus::Failed(e) => {
                counts[2] += 1;
                say!("{id:<8} {:<8}   {e}", "failed");
            }
            CaseStatus::Pending => {
                counts[3] += 1;
                say!("{id:<8} pending");
            }
        }
    }
    say!(
        "{} cases in {}: {} done, {} in progress (as of their last checkpoint), {} failed, {} pending",
        cases.len(),
        out.display(),
        counts[0],
        counts[1],
        counts[2],
        counts[3]
    );
    let first: Vec<&str> = sweep
        .run_first
        .iter()
        .filter(|id| {
            cases
                .iter()
                .any(|(c, state)| c == *id && !matches!(state, CaseStatus::Done(_)))
        })
        .map(String::as_str)
        .collect();
    if !first.is_empty() {
        say!(
            "runs first (the sweep's run_first, unfinished): {}; then the rest in index order",
            first.join(", ")
        );
    }
    let times: Vec<_> = cases
        .iter()
        .zip(&sweep.cases)
        .map(|((_, state), case)| state.time(case.scene.run.duration))
        .collect();
    if let Some(left) = saltation::sweep::dir::remaining_case_time(&times) {
        say!(
            "left: at most {:.1} h of case wall time at the finished cases' pace (shared by the sweep's parallel workers; less where cases stop when steady)",
            left / 3600.0
        );
    }
    Ok(())
}

/// The lines a finished run prints.
fn print_summary(s: &sim::Summary, out: &std::path::Path) {
    say!("model              {}", s.model);
    say!("u*                 {:.3} m s-1", s.u_star);
    say!(
        "Q                  {:.5} ± {:.5} kg m-1 s-1 (window sd; SE of the mean {:.5})",
        s.q,
        s.q_sd,
        s.q_se
    );
    say!(
        "u*,eq              {:.4} ± {:.4} m s-1 (window sd; SE of the mean {:.4})",
        s.u_star_eq,
        s.u_star_eq_sd,
        s.u_star_eq_se
    );
    say!("mass aloft         {:.4e} kg m-2", s.mass_aloft);
    if let (Some(r), "les") = (s.seen_wind_ratio, s.model.as_str()) {
        say!("wind seen          {r:.3} of the plane mean by the grains below output.flux_top (mass-weighted; below 1: parcels too heavy, docs/model.md §5.8)");
    }
    match s.time_to_steady_s {
        Some(t) => say!("steady after       {t:.2} s of saltation"),
        None => say!("steady             no (ran {:.2} s)", s.simulated_s),
    }
    if s.wall_time_last_segment_s > 0.0 && s.wall_time_last_segment_s < s.wall_time_s {
        say!(
            "wall time          {:.2} s (last segment {:.2} s)",
            s.wall_time_s,
            s.wall_time_last_segment_s
        );
    } else {
        say!("wall time          {:.2} s", s.wall_time_s);
    }
    say!("written            {}", out.display());
}

/// The wall time a run still needs to reach run.duration: steps per second
/// so far × the simulated time left / the mean step so far. (The bar's own
/// ETA follows simulated time through spin-up, whose cost per simulated
/// second differs.) A run that stops when steady may end sooner.
fn wall_time_left(left_s: f64, mean_dt: f64, steps_per_s: f64) -> String {
    let secs = left_s.max(0.0) / mean_dt / steps_per_s;
    if !(mean_dt > 0.0 && steps_per_s > 0.0 && secs.is_finite()) {
        return "wall time left: estimating".into();
    }
    let text = if secs < 120.0 {
        format!("{secs:.0} s")
    } else if secs < 7200.0 {
        format!("{:.0} min", secs / 60.0)
    } else {
        format!("{:.1} h", secs / 3600.0)
    };
    format!("~{text} wall left to run.duration")
}

/// Refuse a scene whose flow would not fit in the memory available (the
/// allocator would abort the process instead), and say what it needs.
fn check_memory(scene: &Scene) -> Result<()> {
    let need = sim::memory::estimate_memory_bytes(scene);
    let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
    let grid = format!(
        "les.nx × les.ny × les.nz = {} × {} × {}",
        scene.les.nx, scene.les.ny, scene.les.nz
    );
    let is_les = sim::driver::resolve_model(scene) == scene::FlowModel::Les;
    match saltation::io::available_memory_bytes() {
        Some(avail) if need > avail => anyhow::bail!(
            "the flow of this scene needs about {:.1} GiB{} but {:.1} GiB is available (MemAvailable): use a smaller grid",
            gib(need),
            if is_les { format!(" ({grid})") } else { String::new() },
            gib(avail)
        ),
        Some(avail) => say!(
            "memory             about {:.3} GiB for the flow ({:.1} GiB available)",
            gib(need),
            gib(avail)
        ),
        None => say!("memory             about {:.3} GiB for the flow", gib(need)),
    }
    Ok(())
}

/// Load (or build and cache) the LES precursor a scene asks for, saying so
/// when it must be built: that takes minutes, once per grid.
fn prepare_precursor(scene: &Scene, quiet: bool) -> Result<()> {
    // Shown only once a build starts (the bar is hidden until then).
    let bar = progress_bar(quiet, scene.les.precursor_time);
    let shown = std::cell::Cell::new(false);
    saltation::run_files::precursor::prepare(
        scene,
        &mut |msg| {
            eprintln!("{msg}");
            shown.set(true);
        },
        &mut |t| {
            if shown.get() {
                bar.set_position((t * 1000.0) as u64);
                bar.set_message(format!("precursor t = {t:.0} s"));
            }
        },
    )?;
    bar.finish_and_clear();
    Ok(())
}

fn cmd_precursor(
    scene_path: Option<PathBuf>,
    set: Vec<String>,
    out: Option<PathBuf>,
    mpi: bool,
) -> Result<()> {
    use saltation::les::precursor::{Precursor, PrecursorKey};
    // Before anything is read or written.
    let world = mpi_world(mpi)?;
    let mut set = set;
    if scene_path.is_none() {
        set.insert(0, "flow.model=les".to_string());
    }
    let scene = saltation::run_files::load_scene(scene_path.as_deref(), &set)?;
    let cfg = saltation::les::LesConfig::from_scene(&scene)?;
    let key = PrecursorKey::of(&cfg, scene.les.precursor_time);
    let path = match out {
        Some(p) => p,
        None => saltation::run_files::precursor::cache_dir()
            .context("no cache directory: give --out or set SALTATION_CACHE_DIR")?
            .join(key.file_name()),
    };
    saltation::run_files::precursor::check_writable(&path)?;
    let lead = rank_and_size(&world).0 == 0;
    if lead {
        eprintln!(
            "building the LES precursor for {} into {}",
            key.describe(),
            path.display()
        );
    }
    let bar = progress_bar(!lead, scene.les.precursor_time);
    let started = std::time::Instant::now();
    let plain = lead && bar.is_hidden();
    let mut progress = |t: f64| {
        bar.set_position((t * 1000.0) as u64);
        // Without a terminal, a line every 10 s of simulated time.
        if plain && (t.round() as i64) % 10 == 0 {
            eprintln!(
                "  t = {t:.0} s simulated, {:.0} s wall",
                started.elapsed().as_secs_f64()
            );
        }
    };
    let built = match &world {
        Some(w) => {
            match Precursor::build_on_slabs(&cfg, scene.les.precursor_time, w, &mut progress) {
                Ok(p) => p,
                // Every rank meets the same error (a rank count the grid
                // cannot hold, an unstable step: both decided on values
                // all ranks share); the lowest reports it, once, and its
                // exit status fails the job. The others end quietly: one
                // that exited with an error first would have mpirun kill
                // the lowest before it says why.
                Err(e) if lead => return Err(e.into()),
                Err(_) => return Ok(()),
            }
        }
        None => Some(Precursor::build(
            &cfg,
            scene.les.precursor_time,
            &mut progress,
        )?),
    };
    bar.finish_and_clear();
    // On an MPI job, only the lowest rank holds the field and writes.
    let Some(p) = built else {
        return Ok(());
    };
    saltation::run_files::precursor::write(&path, &p)?;
    let record = path.with_extension("spinup.csv");
    saltation::run_files::precursor::write_spinup(&record, &p)?;
    describe_precursor(&p);
    say!(
        "wall time          {:.1} s",
        started.elapsed().as_secs_f64()
    );
    say!(
        "written            {} and {}",
        path.display(),
        record.display()
    );
    Ok(())
}

fn cmd_inspect_precursor(file: PathBuf) -> Result<()> {
    let p = saltation::run_files::precursor::read(&file)?;
    say!("grid               {}", p.key.describe());
    say!("auto looks for     {}", p.key.file_name());
    say!("u*,ref             {} m s-1", p.u_star_ref);
    describe_precursor(&p);
    Ok(())
}

/// How a precursor's turbulence equilibrated from noise.
fn describe_precursor(p: &saltation::les::precursor::Precursor) {
    let eq = saltation::les::precursor::equilibration(&p.spinup);
    say!("steps              {}", p.steps);
    say!(
        "resolved TKE       {:.4e} m2 s-2 (last quarter); 10 s running mean within 15 % of it from t = {:.0} s",
        eq.final_tke,
        eq.tke_time
    );
    say!(
        "stress profile     RMS deviation from u*^2 (1 - z/lz) {:.3} (last quarter); 10 s running mean within 0.1 of it from t = {:.0} s",
        eq.final_stress_deviation,
        eq.stress_time
    );
}

fn cmd_tradeoff(
    scene_path: Option<PathBuf>,
    out: PathBuf,
    set: Vec<String>,
    les: bool,
) -> Result<()> {
    let scene = saltation::run_files::load_scene(scene_path.as_deref(), &set)?;
    saltation::io::check_writable(&out)?;
    let levels =
        saltation::tradeoff::levels(&scene, saltation::tradeoff::LevelSet { column: true, les });
    let n = levels.len();
    // LES levels need their grids' precursors: load or build (and cache) them
    // now, with a message, rather than silently inside each level's run.
    for l in &levels {
        prepare_precursor(&scene.with_overrides(&l.overrides)?, false)?;
    }
    let results = saltation::tradeoff::run_levels(&scene, &levels, &mut |i, l| {
        eprintln!("[{}/{n}] {}", i + 1, l.name);
    })?;
    saltation::tradeoff::write_study(&out, &results)?;
    let reference = results.last().expect("at least one level");
    say!(
        "{:<38} {:>9} {:>11} {:>9} {:>9} {:>9}",
        "level",
        "wall [s]",
        "Q [kg/m/s]",
        "err Q",
        "err u*eq",
        "err q(z)"
    );
    for r in &results {
        let d = saltation::tradeoff::deviation(&r.output, &reference.output);
        let s = &r.output.summary;
        say!(
            "{:<38} {:>9.2} {:>11.5} {:>8.2}% {:>8.2}% {:>8.2}%",
            r.level.name,
            s.wall_time_s,
            s.q,
            100.0 * d.q,
            100.0 * d.u_star_eq,
            100.0 * d.q_profile
        );
    }
    say!("written            {}", out.join("table.csv").display());
    Ok(())
}

fn cmd_sweep(
    path: PathBuf,
    out: PathBuf,
    shard: Option<String>,
    set: Vec<String>,
    quiet: bool,
    status: bool,
) -> Result<()> {
    use saltation::sweep::{self, Sweep};
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("sweep file {}", path.display()))?;
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    let sweep = Sweep::parse(&text, &path.display().to_string(), dir, &set)?;
    if status {
        return print_sweep_status(&sweep, &out);
    }
    let (index, count) = match &shard {
        Some(s) => sweep::parse_shard(s)?,
        None => (0, 1),
    };
    let plan = sweep::dir::plan(&sweep, &out, index, count)?;
    for case in &plan.pending {
        prepare_precursor(&case.scene, quiet)?;
        if let Some(w) = sim::les_parcel_warning(&case.scene)? {
            eprintln!("warning: case {}: {w}", case.id);
        }
    }
    let bar = if quiet || std::env::var_os("CI").is_some() {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(plan.pending.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "[{elapsed_precise}] {bar:30} {pos}/{len} cases (ETA {eta}) {msg}",
        )
        .expect("valid template"),
    );
    let started = std::time::Instant::now();
    let result = sweep::dir::run(&sweep, &out, &plan, &|case| {
        bar.inc(1);
        bar.set_message(case.id.clone());
    })?;
    bar.finish_and_clear();
    if !result.interrupted.is_empty() {
        anyhow::bail!(
            "interrupted: cases {} did not finish{}; rerun the same command to resume them",
            result.interrupted.join(", "),
            if sweep
                .cases
                .iter()
                .any(|c| c.scene.run.checkpoint_interval > 0.0)
            {
                " (those in progress wrote a checkpoint of their last step)"
            } else {
                ""
            }
        );
    }
    if let Some(first) = result.failures.first() {
        anyhow::bail!(
            "{} of {} case(s) failed (first: {}{}); all failures in {}; the {} finished case(s) are kept in {}: rerun to retry the failed ones, or `saltation merge {} --out DIR --partial` for a table of the finished cases",
            result.failures.len(),
            plan.mine.len(),
            first.error,
            if result.failures.len() > 1 { "; ..." } else { "" },
            out.join("failed.csv").display(),
            plan.mine.len() - result.failures.len(),
            out.join("cases").display(),
            out.display()
        );
    }
    anyhow::ensure!(
        result.missing.is_empty(),
        "cases {} did not finish",
        result.missing.join(", ")
    );
    say!(
        "{} cases ({} run now, {} already done) in {:.1} s; table {}",
        plan.mine.len(),
        plan.pending.len(),
        plan.mine.len() - plan.pending.len(),
        started.elapsed().as_secs_f64(),
        out.join("table.csv").display()
    );
    Ok(())
}

fn cmd_merge(
    dirs: Vec<PathBuf>,
    out: PathBuf,
    partial: bool,
    window: Option<String>,
    sweep_file: Option<PathBuf>,
    set: Vec<String>,
) -> Result<()> {
    use saltation::stats::record::WindowStart;
    use saltation::sweep::{self, Sweep};
    if window.is_none() && (sweep_file.is_some() || !set.is_empty()) {
        anyhow::bail!(
            "--sweep and --set name the sweep for --window; without --window they do nothing"
        );
    }
    let rewindow = match &window {
        None => None,
        Some(text) => {
            let start: WindowStart = text.parse().map_err(anyhow::Error::msg)?;
            let path = match sweep_file {
                Some(p) => p,
                None => PathBuf::from(sweep::dir::sweep_source(&dirs[0])?),
            };
            let text = std::fs::read_to_string(&path).with_context(|| {
                format!(
                    "sweep file {} (for --window; name another with --sweep)",
                    path.display()
                )
            })?;
            let dir = path.parent().unwrap_or(std::path::Path::new("."));
            let parsed = Sweep::parse(&text, &path.display().to_string(), dir, &set)?;
            Some((parsed, start))
        }
    };
    let rewindow = rewindow
        .as_ref()
        .map(|(sweep, start)| sweep::dir::Rewindow {
            sweep,
            start: *start,
        });
    let (n, missing) = sweep::dir::merge_sweeps(&dirs, &out, rewindow.as_ref())?;
    if !missing.is_empty() && !partial {
        anyhow::bail!(
            "{} case(s) missing ({}{}): run their shards, or pass --partial",
            missing.len(),
            missing
                .iter()
                .take(5)
                .cloned()
                .collect::<Vec<_>>()
                .join(", "),
            if missing.len() > 5 { ", ..." } else { "" }
        );
    }
    say!("{n} cases merged into {}", out.join("table.csv").display());
    Ok(())
}

fn cmd_fit(
    tables: Vec<PathBuf>,
    out: PathBuf,
    allow_mixed: bool,
    threshold: saltation::fit::ThresholdRule,
) -> Result<()> {
    let t = saltation::fit::read_tables(&tables)?;
    let options = saltation::fit::FitOptions {
        allow_mixed,
        threshold,
    };
    let mut report = saltation::fit::fit_table_with(&t, &t.source, options)?;
    report.grid = saltation::fit::sweep_grids(&tables);
    saltation::io::write_atomic(
        &out.join("coefficients.csv"),
        saltation::fit::coefficients_csv(&report).as_bytes(),
    )?;
    saltation::io::write_atomic(
        &out.join("coefficients.json"),
        saltation::fit::coefficients_json(&report).as_bytes(),
    )?;
    for bed in &report.beds {
        let key: Vec<String> = bed.key.iter().map(|(k, v)| format!("{k}={v}")).collect();
        let nearest = match bed.u_star_it_source {
            saltation::fit::ThresholdSource::Nearest { u_star } => {
                format!(": u*,eq at u* = {u_star}, the nearest to 0.4")
            }
            _ => String::new(),
        };
        say!(
            "bed {} ({} points, u*,it = {:.4} m s-1{nearest})",
            key.join(" "),
            bed.points,
            bed.u_star_it_m_s
        );
        for f in &bed.fits {
            let coeffs: Vec<String> = f
                .coefficients
                .iter()
                .map(|c| match c.standard_error {
                    Some(se) => format!("{} = {:.4} ± {:.4}", c.spec.name, c.value, se),
                    None => format!("{} = {:.4}", c.spec.name, c.value),
                })
                .collect();
            say!(
                "  {:<14} {:<44} RMSE {:.5} kg m-1 s-1",
                f.law.name(),
                coeffs.join(", "),
                f.fitted.rmse_kg_m_s
            );
        }
        for failure in &bed.failures {
            say!(
                "  {:<14} not fitted: {}",
                failure.law.name(),
                failure.reason
            );
        }
    }
    say!(
        "written            {}",
        out.join("coefficients.csv").display()
    );
    Ok(())
}

#[derive(clap::Args)]
struct CalibrateArgs {
    /// The LES sweep's table.csv (model = les in every row).
    les_table: PathBuf,
    /// Column sweep file whose cases stand for the LES cases (matched by
    /// their inputs), e.g. validation/sweeps/column-on-les-grid.toml.
    #[arg(long)]
    sweep: PathBuf,
    /// The scene key to calibrate (sections flow and column only).
    #[arg(long, default_value = "flow.turbulence_intensity")]
    key: String,
    /// LOWER,UPPER of the search.
    #[arg(long, default_value = "0,1", value_name = "LOWER,UPPER")]
    bounds: String,
    /// Points of the uniform scan, both bounds included (>= 2).
    #[arg(long, default_value_t = 5)]
    scan: usize,
    /// Absolute tolerance of the Brent refinement on the key.
    #[arg(long, default_value_t = 0.02)]
    tolerance: f64,
    /// Most evaluations of the Brent refinement.
    #[arg(long, default_value_t = 12)]
    max_refinements: u64,
    /// KEY=VALUE: LES cases whose input KEY equals VALUE train the fit
    /// (all filters must match; repeatable); the others are held back.
    /// Default: bed.diameter_sd=0 and bed.cohesion_energy=0 (S1 and S2).
    #[arg(long, value_name = "KEY=VALUE")]
    train: Vec<String>,
    /// LES case ids left out of the fit and the test (comma separated).
    #[arg(long, value_delimiter = ',')]
    exclude: Vec<String>,
    /// Override a key of every column case.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
    /// Which u*,eq is compared: surface, each model's own (u_star_eq_m_s;
    /// in the LES the wall model's, which counts the resolved fluctuations
    /// at z1), or log-law, that of the mean wind at the reference height
    /// (u_star_eq_log_m_s, the same definition in both models).
    #[arg(long, default_value = "surface", value_parser = ["surface", "log-law"])]
    friction: String,
    #[arg(long, default_value = "out/calibration")]
    out: PathBuf,
}

fn cmd_calibrate(a: CalibrateArgs) -> Result<()> {
    use saltation::calibrate::{self, search::SearchSettings, Filter};
    let bounds: Vec<f64> = a
        .bounds
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|b: &Vec<f64>| b.len() == 2)
        .with_context(|| {
            format!(
                "--bounds {}: expected LOWER,UPPER, two numbers, e.g. 0,1",
                a.bounds
            )
        })?;
    anyhow::ensure!(
        a.scan >= 2,
        "--scan {}: expected at least 2 points (both bounds)",
        a.scan
    );
    anyhow::ensure!(
        a.tolerance.is_finite() && a.tolerance > 0.0,
        "--tolerance {}: expected a positive number",
        a.tolerance
    );
    let train = if a.train.is_empty() {
        calibrate::default_train_filters()
    } else {
        a.train
            .iter()
            .map(|t| Filter::parse(t))
            .collect::<Result<Vec<_>, _>>()?
    };
    let les = saltation::fit::read_table(&a.les_table)?;
    let text = std::fs::read_to_string(&a.sweep)
        .with_context(|| format!("sweep file {}", a.sweep.display()))?;
    let runner = calibrate::SweepRunner {
        text,
        source: a.sweep.display().to_string(),
        dir: a
            .sweep
            .parent()
            .unwrap_or(std::path::Path::new("."))
            .to_path_buf(),
        set: a.set,
        key: a.key,
        out: a.out.clone(),
        friction: if a.friction == "log-law" {
            calibrate::Friction::LogLaw
        } else {
            calibrate::Friction::Surface
        },
    };
    let settings = SearchSettings {
        lower: bounds[0],
        upper: bounds[1],
        scan_points: a.scan,
        tolerance: a.tolerance,
        max_refinements: a.max_refinements,
    };
    saltation::io::check_writable(&a.out)?;
    say!(
        "{:>4} {:<6} {:>14} {:>10} {:>10} {:>12}",
        "",
        "stage",
        runner.key,
        "cost",
        "RMS dQ",
        "RMS du*,eq"
    );
    let mut n = 0;
    let c = calibrate::calibrate(&runner, &les, &settings, &train, &a.exclude, &mut |e, s| {
        n += 1;
        say!(
            "{n:>4} {:<6} {:>14.6} {:>10.5} {:>9.1}% {:>11.1}%",
            e.stage,
            e.value,
            s.objective,
            100.0 * s.rms_q,
            100.0 * s.rms_u_star_eq
        );
    })?;
    calibrate::write(&a.out, &c)?;
    let line = |what: &str, s: &Option<calibrate::Score>| {
        if let Some(s) = s {
            say!(
                "{what:<26} {:>2} cases: RMS dQ {:5.1}% (max {:5.1}%), RMS du*,eq {:5.1}% (max {:5.1}%)",
                s.cases,
                100.0 * s.rms_q,
                100.0 * s.max_abs_q,
                100.0 * s.rms_u_star_eq,
                100.0 * s.max_abs_u_star_eq
            );
        }
    };
    say!(
        "calibrated         {} = {} ({} evaluations; column runs {:.0} s of wall time, {:.0} s of it now)",
        c.key,
        c.value,
        c.evaluations,
        c.column_runs_wall_time_s,
        c.wall_time_s
    );
    line("train, calibrated", &Some(c.train));
    line("held back, calibrated", &c.held_back);
    if let Some(r) = c.reference_value {
        say!("at the scene's value       {} = {r}:", c.key);
        line("  train", &c.train_at_reference);
        line("  held back", &c.held_back_at_reference);
    }
    if c.held_back.is_none() {
        say!("no LES case is held back: the fit is untested");
    }
    say!(
        "written            {}/calibration.json, cases.csv, evaluations.csv",
        a.out.display()
    );
    Ok(())
}

fn cmd_parameterise(
    tables: Vec<PathBuf>,
    out: PathBuf,
    threshold: saltation::fit::ThresholdRule,
) -> Result<()> {
    use saltation::parameterise;
    let t = saltation::fit::read_tables(&tables)?;
    let mut p = parameterise::parameterise_with(&t, &t.source, threshold)?;
    p.provenance.flow_grid = saltation::fit::sweep_grids(&tables);
    parameterise::write_outputs(&out, &p)?;
    say!(
        "{} beds, {} rows{}",
        p.beds.len(),
        p.beds.iter().map(|b| b.points.len()).sum::<usize>(),
        if p.weighted {
            ", weighted by 1/Q_sd^2"
        } else {
            ""
        }
    );
    say!(
        "{:<29} {:<44} {:>12} {:>12} {:>12} {:>7} {:>12} {:>7} {:>8}",
        "form",
        "constants",
        "fit RMSE",
        "LOBO RMSE",
        "per-bed RMSE",
        "ratio",
        "per-bed s",
        "ratio",
        "LOBO/se"
    );
    for c in &p.candidates {
        let Some(fit) = &c.fit else {
            say!(
                "{:<29} not fitted: {}",
                c.candidate.name,
                c.failure.clone().unwrap_or_default()
            );
            continue;
        };
        let k: Vec<String> = fit
            .constants
            .iter()
            .map(|k| match k.standard_error {
                Some(se) if k.fixed.is_none() => format!("{}={:.4}±{:.2}", k.name, k.value, se),
                _ if k.fixed.is_some() => format!("{}=0 fixed", k.name),
                _ => format!("{}={:.4}", k.name, k.value),
            })
            .collect();
        let num = |x: Option<f64>| x.map_or("-".to_string(), |x| format!("{x:.5}"));
        let l = c.lobo.as_ref();
        say!(
            "{:<29} {:<44} {:>12} {:>12} {:>12} {:>7} {:>12} {:>7} {:>8}",
            c.candidate.name,
            k.join(" "),
            num(Some(fit.rmse_kg_m_s)),
            num(l.map(|l| l.rmse_kg_m_s)),
            num(l.and_then(|l| l.per_bed_fit_rmse_kg_m_s)),
            l.and_then(|l| l.ratio_to_per_bed)
                .map_or("-".to_string(), |r| format!("{r:.2}")),
            num(l.and_then(|l| l.per_bed_residual_se_kg_m_s)),
            l.and_then(|l| l.ratio_to_per_bed_residual_se)
                .map_or("-".to_string(), |r| format!("{r:.2}")),
            l.and_then(|l| l.rms_in_standard_errors)
                .map_or("-".to_string(), |r| format!("{r:.2}"))
        );
        if let Some(reason) = &c.failure {
            say!("  LOBO failed: {reason}");
        }
    }
    let chosen = &p.candidates[p.chosen];
    for n in &p.chosen_fit().notes {
        say!("note: {n}");
    }
    say!(
        "chosen: {} (LOBO RMSE / per-bed RMSE = {}; target <= {}: {}; LOBO RMSE / per-bed residual s = {})",
        chosen.candidate.name,
        chosen
            .lobo
            .as_ref()
            .and_then(|l| l.ratio_to_per_bed)
            .map_or("-".to_string(), |r| format!("{r:.3}")),
        parameterise::TARGET_RATIO,
        match chosen.lobo.as_ref().and_then(|l| l.target_met) {
            Some(true) => "met",
            Some(false) => "not met",
            None => "not known",
        },
        chosen
            .lobo
            .as_ref()
            .and_then(|l| l.ratio_to_per_bed_residual_se)
            .map_or("- (no bed has more u* than the per-bed law has constants, or its per-bed fit failed)".to_string(), |r| format!("{r:.3}"))
    );
    match &p.selection_lobo {
        Some(sel) => {
            let mut counts: Vec<(&str, usize)> = Vec::new();
            for f in &sel.folds {
                match counts.iter_mut().find(|(name, _)| *name == f.chosen) {
                    Some((_, k)) => *k += 1,
                    None => counts.push((f.chosen, 1)),
                }
            }
            let picks: Vec<String> = counts.iter().map(|(n, k)| format!("{n} x{k}")).collect();
            say!(
                "with the choice of form inside each fold: LOBO RMSE {:.5} kg m-1 s-1 ({:.1} % of RMS Q); chosen in the folds: {}",
                sel.rmse_kg_m_s,
                100.0 * sel.relative_rmse,
                picks.join(", ")
            );
        }
        None => say!(
            "with the choice of form inside each fold: not known (fewer than 3 beds, or a fold without a choice)"
        ),
    }
    say!(
        "written            {}",
        out.join("parameterisation.json").display()
    );
    Ok(())
}

fn cmd_models(
    u_star: Vec<f64>,
    u_star_it: f64,
    diameter: f64,
    non_uniform: bool,
    with_dl: bool,
) -> Result<()> {
    use saltation::models::{self, FluxConditions, MassFluxLaw};
    let conditions = FluxConditions::new(u_star_it, diameter);
    let mut laws = models::literature_laws(non_uniform);
    if with_dl {
        laws.push(Box::new(models::DoorschotLehning::default()));
    }
    let refs: Vec<&dyn MassFluxLaw> = laws.iter().map(|l| l.as_ref()).collect();
    let table = models::tabulate(&refs, &u_star, &conditions)?;
    say_raw!("{}", table.to_csv());
    Ok(())
}

fn cmd_check_extremes(out: PathBuf) -> Result<()> {
    saltation::io::check_writable(&out)?;
    let cases = saltation::extremes::matrix();
    let verdicts = saltation::extremes::check_all(&cases);
    saltation::extremes::write_table(&out, &verdicts)?;
    let failed = verdicts.iter().filter(|v| !v.pass).count();
    for v in &verdicts {
        let q = v
            .summary
            .as_ref()
            .map(|s| format!("Q = {:.3e}, u*,eq = {:.3}", s.q, s.u_star_eq))
            .unwrap_or_default();
        let balance = v
            .momentum_residual
            .map(|r| format!(", balance {:+.1} %", 100.0 * r))
            .unwrap_or_default();
        let reference = v
            .reference_difference
            .map(|d| format!(", vs reference Q {:+.1} %", 100.0 * d[0]))
            .unwrap_or_default();
        say!(
            "{} {:<34} {q}{balance}{reference} {}",
            if v.pass { "pass" } else { "FAIL" },
            v.case.name,
            v.note
        );
    }
    say!(
        "{} of {} cases pass; table {}",
        verdicts.len() - failed,
        verdicts.len(),
        out.join("table.csv").display()
    );
    anyhow::ensure!(failed == 0, "{failed} extreme case(s) failed");
    Ok(())
}

fn cmd_report(dirs: Vec<PathBuf>, out: PathBuf) -> Result<()> {
    let (runs, sweeps) = saltation::report::read_inputs(&dirs)?;
    let report = saltation::report::build(&runs, &sweeps);
    saltation::report::write_report(&out, &report)?;
    for c in saltation::report::reference_checks(&runs, &sweeps) {
        let verdict = match c.reproduced {
            Some(true) => "reproduced    ",
            Some(false) => "NOT reproduced",
            None => "not tested    ",
        };
        say!("{verdict} {}: {}", c.claim, c.measured);
    }
    say!("written            {}", out.join("index.html").display());
    Ok(())
}

/// SIGTERM (a scheduler's time limit, `kill`), SIGINT (Ctrl-C) and SIGUSR1
/// (Slurm's `--signal=B:USR1@SECONDS` warning) ask every run to stop after
/// its step and checkpoint it (`sim::request_interrupt`); a second signal
/// ends the process at once, as without the handler.
fn stop_runs_on_signals() {
    use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1};
    let flag = sim::interrupt_flag();
    for sig in [SIGTERM, SIGINT, SIGUSR1] {
        // Registration fails only for signals that cannot be caught.
        let _ = signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, flag.clone());
        let _ = signal_hook::flag::register(sig, flag.clone());
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if matches!(cli.command, Command::Run { .. } | Command::Sweep { .. }) {
        stop_runs_on_signals();
    }
    let result = match cli.command {
        Command::Run {
            scene,
            out,
            set,
            quiet,
            resume,
            mpi,
        } => cmd_run(scene, out, set, quiet, resume, mpi),
        Command::Tradeoff {
            scene,
            out,
            set,
            les,
        } => cmd_tradeoff(scene, out, set, les),
        Command::Sweep {
            sweep,
            out,
            shard,
            set,
            quiet,
            status,
        } => cmd_sweep(sweep, out, shard, set, quiet, status),
        Command::Merge {
            dirs,
            out,
            partial,
            window,
            sweep,
            set,
        } => cmd_merge(dirs, out, partial, window, sweep, set),
        Command::Fit {
            tables,
            out,
            allow_mixed,
            threshold,
        } => cmd_fit(tables, out, allow_mixed, threshold),
        Command::Parameterise {
            tables,
            out,
            threshold,
        } => cmd_parameterise(tables, out, threshold),
        Command::Calibrate(args) => cmd_calibrate(args),
        Command::Report { dirs, out } => cmd_report(dirs, out),
        Command::CheckExtremes { out } => cmd_check_extremes(out),
        Command::Models {
            u_star,
            u_star_it,
            diameter,
            non_uniform,
            doorschot_lehning,
        } => cmd_models(u_star, u_star_it, diameter, non_uniform, doorschot_lehning),
        Command::Precursor {
            scene,
            set,
            out,
            inspect: Some(file),
            mpi,
        } => {
            let _ = (scene, set, out, mpi);
            cmd_inspect_precursor(file)
        }
        Command::Precursor {
            scene,
            set,
            out,
            mpi,
            ..
        } => cmd_precursor(scene, set, out, mpi),
        Command::Scene { set } => {
            if set.is_empty() {
                say_raw!("{}", scene::documented_default());
                Ok(())
            } else {
                Scene::default()
                    .with_overrides(&set)
                    .map(|s| say_raw!("{}", s.to_toml()))
                    .map_err(Into::into)
            }
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            ExitCode::from(2)
        }
    }
}
