//! The run driver: spin-up, erosion until steady or the longest duration,
//! statistics over the final window, and the summary a run directory holds.
//! The scene's model choice is matched once here; the hot loop is monomorphised
//! for the chosen flow.

use super::callbacks::{
    Callback, Checkpointer, Control, ProgressReporter, RunState, RunView, Scheduled, Snapshotter,
    StopWhenSteady, Trigger, CHECKPOINTS, SNAPSHOTS,
};
use super::checkpoint::{self, DriverState};
use super::snapshot::{Schedule, Snapshot};
use super::{SimError, Simulation};
use crate::column::ColumnFlow;
use crate::flow::{Flow, PrescribedFlow};
use crate::les::LesFlow;
use crate::scene::{FlowModel, LesInitial, Scene};
use crate::stats::{height_below, Observer, Profiles, Sample, Statistics};
use serde::Serialize;
use std::time::Instant;

/// Unit (CF spelling; `1` for counts, ratios and flags, empty for text) and
/// long name of every field of `summary.json`, by its key: the metadata of
/// `run.nc`'s scalars and of the sweep table's output columns.
pub const SUMMARY_FIELDS: &[(&str, &str, &str)] = &[
    (
        "Q",
        "kg m-1 s-1",
        "integrated mass flux Q up to output.flux_top, window mean",
    ),
    (
        "Q_sd",
        "kg m-1 s-1",
        "standard deviation of Q over the window",
    ),
    (
        "Q_se",
        "kg m-1 s-1",
        "standard error of the window mean of Q (batch means of the window's 10 blocks; after merge --window, from the autocorrelation time)",
    ),
    (
        "q_total",
        "kg m-1 s-1",
        "mass flux of all grains aloft, window mean",
    ),
    (
        "suspended_fraction",
        "1",
        "fraction of the mass aloft above output.flux_top",
    ),
    ("u_star", "m s-1", "imposed friction velocity"),
    (
        "u_star_eq",
        "m s-1",
        "surface friction velocity u*,s during saltation, window mean",
    ),
    (
        "u_star_eq_sd",
        "m s-1",
        "standard deviation of u*,s over the window",
    ),
    (
        "u_star_eq_se",
        "m s-1",
        "standard error of the window mean of u*,s (batch means of the window's 10 blocks; after merge --window, from the autocorrelation time)",
    ),
    (
        "u_star_eq_log",
        "m s-1",
        "log-law friction velocity kappa U(z_r)/ln(z_r/z0), window mean",
    ),
    (
        "u_star_eq_log_sd",
        "m s-1",
        "standard deviation of u*,log over the window",
    ),
    ("log_law_height_m", "m", "reference height z_r of u*,log"),
    (
        "u_star_ft",
        "m s-1",
        "fluid threshold friction velocity of the mean grain",
    ),
    (
        "mass_aloft",
        "kg m-2",
        "mass of grains aloft per unit bed area, window mean",
    ),
    (
        "mass_aloft_sd",
        "kg m-2",
        "standard deviation of the mass aloft over the window",
    ),
    (
        "time_to_steady_s",
        "s",
        "time after erosion when the run first tested steady",
    ),
    (
        "window_start_s",
        "s",
        "time after erosion at which the averaging window of the means began",
    ),
    (
        "simulated_s",
        "s",
        "simulated time after the bed became erodible",
    ),
    ("z50_m", "m", "height below which half of Q is carried"),
    ("z95_m", "m", "height below which 95 % of Q is carried"),
    (
        "near_bed_speed",
        "m s-1",
        "mass-weighted streamwise grain speed near the bed",
    ),
    (
        "seen_wind_ratio",
        "1",
        "wind seen by the grains below output.flux_top over the plane mean at their heights, mass-weighted, window mean (null without grains)",
    ),
    (
        "grain_stress_bed",
        "Pa",
        "grain-borne shear stress at the bed, window mean",
    ),
    ("parcels", "1", "parcels aloft, window mean"),
    ("steps", "1", "time steps taken"),
    (
        "mass_budget_residual",
        "1",
        "mass budget residual relative to the mass launched",
    ),
    ("seed", "1", "random seed"),
    (
        "parcel_mass",
        "kg",
        "mass of one parcel the run used (numerics.parcel_mass, or set by numerics.parcels_per_column)",
    ),
    (
        "steady",
        "1",
        "the run ended steady (drift test and momentum balance)",
    ),
    (
        "turbulence",
        "1",
        "grains felt the column's stochastic turbulence",
    ),
    ("model", "", "flow model"),
    ("version", "", "saltation version that ran the case"),
    (
        "wall_time_s",
        "s",
        "wall-clock time of the run, all segments",
    ),
    (
        "wall_time_last_segment_s",
        "s",
        "wall-clock time since the last resume",
    ),
];

/// Unit and long name of the summary field `key` ([`SUMMARY_FIELDS`]).
pub fn summary_field(key: &str) -> Option<(&'static str, &'static str)> {
    SUMMARY_FIELDS
        .iter()
        .find(|(k, _, _)| *k == key)
        .map(|(_, u, l)| (*u, *l))
}

/// What a run reports (written as `summary.json`). SI units; names as in the product.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct Summary {
    /// Integrated mass flux up to H_Q, window mean [kg m⁻¹ s⁻¹].
    #[serde(rename = "Q")]
    pub q: f64,
    /// Its standard deviation over the window's samples [kg m⁻¹ s⁻¹].
    #[serde(rename = "Q_sd")]
    pub q_sd: f64,
    /// The standard error of the window mean of Q, by batch means of the
    /// window's blocks (`stats::batch_mean_standard_error`) [kg m⁻¹ s⁻¹]:
    /// the uncertainty of Q itself, where Q_sd is the spread of the samples;
    /// Q_sd itself where the window has fewer than two blocks with samples.
    /// (Absent from summaries written before it existed: read as 0.)
    #[serde(rename = "Q_se", default)]
    pub q_se: f64,
    /// Imposed friction velocity [m s⁻¹].
    pub u_star: f64,
    /// Equilibrium surface friction velocity: window mean of u*,s [m s⁻¹].
    pub u_star_eq: f64,
    pub u_star_eq_sd: f64,
    /// The standard error of the window mean of u*,s, as for `Q_se` [m s⁻¹].
    #[serde(default)]
    pub u_star_eq_se: f64,
    /// Window mean of the log-law friction velocity κ U(z_r)/ln(z_r/z₀) of the
    /// mean wind at `log_law_height_m`: the definition of the LES wall model
    /// (docs/model.md §7.4), on which column and LES compare like for like [m s⁻¹].
    /// (Absent from summaries written before it existed: read as 0.)
    #[serde(default)]
    pub u_star_eq_log: f64,
    #[serde(default)]
    pub u_star_eq_log_sd: f64,
    /// The reference height z_r [m] (default: the first u-node of the scene's LES grid).
    #[serde(default)]
    pub log_law_height_m: f64,
    /// Fluid-threshold friction velocity of the bed [m s⁻¹].
    pub u_star_ft: f64,
    /// Mass aloft per unit bed area, window mean [kg m⁻²].
    pub mass_aloft: f64,
    pub mass_aloft_sd: f64,
    /// Integrated mass flux of all grains aloft, up to the domain top (Q counts
    /// only those below H_Q = output.flux_top), window mean [kg m⁻¹ s⁻¹].
    #[serde(default)]
    pub q_total: f64,
    /// Fraction of the mass aloft above H_Q (suspended rather than saltating).
    #[serde(default)]
    pub suspended_fraction: f64,
    /// Whether the run ended steady: over the last two windows the drift of mass
    /// aloft, Q and u*,s is within `run.steady_tolerance` and the bed momentum
    /// balance closes (docs/model.md §7.5).
    pub steady: bool,
    /// Time after erosion began at which the window was first steady [s]; null if never.
    pub time_to_steady_s: Option<f64>,
    /// Simulated time after erosion began [s].
    pub simulated_s: f64,
    /// Time after erosion at which the window of the means began [s]:
    /// `simulated_s` less the window's completed blocks, or, with
    /// `run.averaging = "record"` (and after `merge --window`), where the
    /// record's window begins. (Absent from summaries written before it
    /// existed: read as 0.)
    #[serde(default)]
    pub window_start_s: f64,
    /// Heights below which 50 % and 95 % of q travels [m].
    pub z50_m: f64,
    pub z95_m: f64,
    /// Mass-weighted streamwise grain speed below 1 cm [m s⁻¹].
    pub near_bed_speed: f64,
    /// Window mean of the wind the grains below H_Q see over the plane-mean
    /// wind at their heights, mass-weighted ([`crate::stats::Sample::seen_wind_ratio`]):
    /// 1 in the column; in the LES below 1 by the parcels' self-interaction
    /// (docs/model.md §5.8). `None` without grains, and in older summaries.
    #[serde(default)]
    pub seen_wind_ratio: Option<f64>,
    /// Net downward flux of grain streamwise momentum at the bed, window mean [Pa].
    pub grain_stress_bed: f64,
    /// Mean parcels aloft over the window.
    pub parcels: f64,
    pub steps: u64,
    /// Stochastic turbulence seen by grains was on.
    pub turbulence: bool,
    /// Mass budget residual Δ(aloft) − (entrained + splashed − deposited − exited),
    /// relative to the total mass launched.
    pub mass_budget_residual: f64,
    pub model: String,
    pub seed: i64,
    /// The mass of one parcel the run used [kg]: `numerics.parcel_mass`, or
    /// what `numerics.parcels_per_column` made of it
    /// ([`super::resolve_parcel_mass`]). (Absent from older summaries: 0.)
    #[serde(default)]
    pub parcel_mass: f64,
    /// Wall time of the whole run [s], summed over the segments of a resumed
    /// run (each counted up to its last checkpoint).
    pub wall_time_s: f64,
    /// Wall time of the last segment alone [s] (equal to `wall_time_s` for a
    /// run that was never resumed); absent from summaries of older versions.
    #[serde(default)]
    pub wall_time_last_segment_s: f64,
    pub version: String,
}

/// Everything a run produces.
#[derive(Debug, Clone)]
pub struct RunOutput {
    pub summary: Summary,
    pub profiles: Profiles,
    pub series: Vec<Sample>,
    /// Heights [m], wind before erosion and at the end [m s⁻¹], up to the domain top.
    pub wind_profile: Vec<[f64; 3]>,
    /// The flow's air-stress profile at the end ([`Flow::flow_profile`]).
    pub flow_profile: Option<crate::flow::FlowProfile>,
}

/// Where a run is, for progress displays.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Time since erosion began [s] (negative during spin-up).
    pub time: f64,
    /// Longest time after erosion [s].
    pub duration: f64,
    pub steps: u64,
    pub parcels: usize,
    pub u_star_s: f64,
}

/// Checkpoints of a long run: every `interval` seconds of simulated time the
/// driver hands the bytes of a complete checkpoint to `sink` (which writes them
/// atomically); `resume` continues a run from such bytes, and it then ends
/// exactly as the uninterrupted run would have.
pub struct Checkpointing<'a> {
    pub interval: f64,
    pub resume: Option<Vec<u8>>,
    pub sink: &'a mut dyn FnMut(&[u8]) -> Result<(), super::SinkError>,
}

/// Run `scene` with the flow it names, reporting progress now and then.
pub fn run_scene(
    scene: &Scene,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunOutput, SimError> {
    run_scene_with_checkpoints(scene, progress, None)
}

/// [`run_scene`], writing and optionally resuming from checkpoints.
pub fn run_scene_with_checkpoints(
    scene: &Scene,
    progress: &mut dyn FnMut(&Progress),
    checkpoints: Option<Checkpointing>,
) -> Result<RunOutput, SimError> {
    run_scene_with_hooks(
        scene,
        progress,
        Hooks {
            checkpoints,
            snapshots: None,
        },
    )
}

/// Snapshots on a schedule: every `interval` seconds of simulated time after
/// the bed becomes erodible the driver hands a [`Snapshot`] to `sink`.
pub struct Snapshotting<'a> {
    pub interval: f64,
    pub sink: &'a mut dyn FnMut(&Snapshot) -> Result<(), super::SinkError>,
}

/// What a run hands out besides its output: checkpoints and snapshots.
#[derive(Default)]
pub struct Hooks<'a> {
    pub checkpoints: Option<Checkpointing<'a>>,
    pub snapshots: Option<Snapshotting<'a>>,
}

/// How often progress is reported by simulated time: 200 reports over the
/// run, at most one per output sample.
fn progress_interval(scene: &Scene) -> f64 {
    (scene.run.duration / 200.0).max(scene.output.sample_interval)
}

/// [`run_scene`] with checkpoints and snapshots: the callbacks they stand for
/// ([`ProgressReporter`], [`Checkpointer`], [`Snapshotter`]) on their usual
/// schedules, through [`run_scene_with_callbacks`].
pub fn run_scene_with_hooks(
    scene: &Scene,
    progress: &mut dyn FnMut(&Progress),
    hooks: Hooks,
) -> Result<RunOutput, SimError> {
    let Hooks {
        checkpoints,
        snapshots,
    } = hooks;
    let mut callbacks = vec![Scheduled::new(
        "progress",
        Trigger::run_time(progress_interval(scene)),
        ProgressReporter { report: progress },
    )];
    let mut resume = None;
    if let Some(c) = checkpoints {
        resume = c.resume;
        callbacks.push(Scheduled::new(
            CHECKPOINTS,
            Trigger::run_time(c.interval),
            Checkpointer { sink: c.sink },
        ));
    }
    if let Some(s) = snapshots {
        callbacks.push(Scheduled::new(
            SNAPSHOTS,
            Trigger::erosion_time(s.interval),
            Snapshotter { sink: s.sink },
        ));
    }
    run_scene_with_callbacks(scene, callbacks, resume)
}

/// Run `scene` with the flow it names and the given scheduled callbacks,
/// resuming from `resume` (the bytes of a checkpoint) when given. The scene's
/// own stop rule (`run.stop_when_steady`) runs first as a [`StopWhenSteady`]
/// callback; the others are called in the order given, after every step at
/// which their trigger fires, and once more at the end ([`Callback::finish`]).
pub fn run_scene_with_callbacks(
    scene: &Scene,
    callbacks: Vec<Scheduled>,
    resume: Option<Vec<u8>>,
) -> Result<RunOutput, SimError> {
    let scene = &*super::resolve_parcel_mass(scene)?;
    match resolve_model(scene) {
        FlowModel::Prescribed => {
            if scene.forcing.seed_u_star > 0.0 {
                return Err(SimError::Setup(
                    "forcing.seed_u_star seeds the column or the LES from the column model; the prescribed flow (flow.model = \"prescribed\") has no column to seed from: set forcing.seed_u_star = 0".into(),
                ));
            }
            let flow = PrescribedFlow::new(
                crate::flow::Domain {
                    lx: scene.domain.lx,
                    ly: scene.domain.ly,
                    lz: scene.domain.lz,
                },
                scene.forcing.u_star,
                scene.bed.roughness_length,
            );
            run_simulation(scene, Simulation::new(scene, flow)?, callbacks, resume)
        }
        FlowModel::Column | FlowModel::Auto => {
            let flow = ColumnFlow::from_scene(scene);
            let sim = Simulation::new(scene, flow)?;
            let mut seed = |sim: &mut Simulation<ColumnFlow>| seed_from_column(scene, sim);
            let seed: Option<Prime<ColumnFlow>> =
                (scene.forcing.seed_u_star > 0.0).then_some(&mut seed);
            run_simulation_primed(scene, sim, callbacks, resume, seed).map(|(o, _)| o)
        }
        FlowModel::Les => {
            let sim = Simulation::new(scene, whole_les(scene)?)?;
            let mut prime = |sim: &mut Simulation<LesFlow>| prime_from_column(scene, sim);
            let prime: Option<Prime<LesFlow>> = match scene.les.initial {
                LesInitial::Column => Some(&mut prime),
                LesInitial::LogLaw => None,
            };
            run_simulation_primed(scene, sim, callbacks, resume, prime).map(|(o, _)| o)
        }
    }
}

/// Run the LES of `scene` split over the ranks of `comm` in z-slabs
/// (docs/distributed.md), this rank's part: every rank of `comm` calls it
/// together, with the same scene, and each gets the same [`RunOutput`] (the
/// statistics are reduced over the ranks in rank order). Every rank builds
/// the whole starting state alike (precursor, column-primed start) and keeps
/// its slab and the parcels at its heights; checkpoints (`resume` and the
/// callbacks') are per rank. With more than one rank the draws must be
/// keyed (`numerics.random = "keyed"`): the run's one generator in item
/// order is an order the split cannot keep. Same scene and seed, the same
/// result on any rank count, up to the order of the force sums at the slab
/// edges (tests/ranks.rs states the bound). Snapshots are gathered to the
/// lowest rank ([`Snapshot::take`]), whose sink should write them.
pub fn run_scene_on_ranks(
    scene: &Scene,
    comm: &dyn crate::comm::Comm,
    callbacks: Vec<Scheduled>,
    resume: Option<Vec<u8>>,
) -> Result<RunOutput, SimError> {
    use crate::les::slab::Slabs;
    use crate::les::slab_flow::{RankLes, SlabLes};
    use crate::scene::RandomDraws;
    let scene = &*super::resolve_parcel_mass(scene)?;
    if resolve_model(scene) != FlowModel::Les {
        return Err(SimError::Setup(format!(
            "flow.model = \"{}\": only the LES is split over ranks; run the column or the prescribed flow on one process (or a sweep's cases on many)",
            scene.flow.model.name()
        )));
    }
    if comm.size() > 1 && scene.numerics.random != RandomDraws::Keyed {
        return Err(SimError::Setup(format!(
            "numerics.random = \"sequential\" draws from one generator in one global order, which a run split over {} ranks cannot keep: set numerics.random = \"keyed\"",
            comm.size()
        )));
    }
    if comm.size() > 1 && scene.les.grain_air == crate::scene::GrainAir::Mean {
        return Err(SimError::Setup(format!(
            "les.grain_air = \"mean\" is a one-process diagnostic: the ranks that advance the bed rank's parcels sample a copy of its resolved air only; run it on one process, not split over {} ranks",
            comm.size()
        )));
    }
    let whole = whole_les(scene)?;
    let slabs = Slabs::even(whole.grid(), comm.size()).map_err(|e| {
        SimError::Setup(format!(
            "les.nz = {}, les.nx = {}: {e}",
            scene.les.nz, scene.les.nx
        ))
    })?;
    let mut flow = RankLes::new(SlabLes::from_whole(&whole, &slabs, comm.rank()), comm);
    if scene.les.share_grain_work {
        flow = flow.sharing_bed_parcels(&whole, &slabs);
    }
    drop(whole);
    let sim = Simulation::new(scene, flow)?;
    let mut prime = |sim: &mut Simulation<RankLes>| prime_slab_from_column(scene, sim);
    let prime: Option<Prime<RankLes>> = match scene.les.initial {
        LesInitial::Column => Some(&mut prime),
        LesInitial::LogLaw => None,
    };
    run_simulation_primed(scene, sim, callbacks, resume, prime).map(|(o, _)| o)
}

/// [`prime_from_column`] on one rank's slab: the column's change to the
/// mean wind on the slab's levels, and of the column's parcels those at the
/// heights the rank owns (every rank runs the same column, so the ranks'
/// parcels together are the column's, once each).
fn prime_slab_from_column(
    scene: &Scene,
    sim: &mut Simulation<crate::les::slab_flow::RankLes>,
) -> Result<(), SimError> {
    let priming = ColumnPriming::of(scene)?;
    sim.flow
        .add_to_mean_wind(|z| priming.wind_change(z))
        .map_err(|e| SimError::Setup(format!("priming the LES from the column: {e}")))?;
    let [bottom, top] = sim.flow.owned_heights();
    let mut parcels = priming.into_parcels(scene);
    parcels.retain_heights(bottom, top);
    sim.parcels = parcels;
    Ok(())
}

/// What the column-primed start hands an LES ([`prime_from_column`]): the
/// steady column of the scene with parcels `copies` times the scene's
/// ([`priming_column`]), and the same column without grains.
struct ColumnPriming {
    column: Simulation<ColumnFlow>,
    particle_free: ColumnFlow,
    copies: usize,
}

impl ColumnPriming {
    fn of(scene: &Scene) -> Result<ColumnPriming, SimError> {
        let (column, copies) = priming_column(scene)?;
        Ok(ColumnPriming {
            column,
            particle_free: ColumnFlow::from_scene(&seeding_scene(scene)),
            copies,
        })
    }

    /// What saltation changes in the column's mean wind at height `z`.
    fn wind_change(&self, z: f64) -> f64 {
        self.column.flow.wind_at(z) - self.particle_free.wind_at(z)
    }

    /// The column's parcels as the LES's ([`primed_parcels`]).
    fn into_parcels(self, scene: &Scene) -> crate::grains::Parcels {
        primed_parcels(scene, self.column.parcels, self.copies)
    }
}

/// The lightest parcels a priming column carries [kg]: the column's steady
/// state hardly depends on its parcel mass (4e-4 against 1e-4 kg changed
/// its Q by 0.3 % and its u*,eq by 0.1 % on S1 at u* = 0.4, README
/// "Parcels per grid column"), while its cost grows as the parcel count: a
/// column of the LES's 1e-5 kg parcels took about 26 s to prime S1 at 0.4
/// and most of an hour for a bed of σ_d = 100 µm at 0.6 (case c0001 of
/// data/les-light).
pub const PRIMING_PARCEL_MASS: f64 = 4e-4;

/// The column that primes an LES, and how many LES parcels each of its
/// parcels becomes: the scene's column with parcels k times the scene's,
/// k the smallest whole number that makes them at least
/// [`PRIMING_PARCEL_MASS`] (k = 1 for parcels that heavy already).
fn priming_column(scene: &Scene) -> Result<(Simulation<ColumnFlow>, usize), SimError> {
    let mass = scene.numerics.parcel_mass;
    // A hair below the ratio, so that 4e-4 / 1e-5 gives 40, not 41.
    let copies = ((PRIMING_PARCEL_MASS / mass) * (1.0 - 1e-9))
        .ceil()
        .max(1.0) as usize;
    let mut s = scene.clone();
    s.numerics.parcel_mass = mass * copies as f64;
    Ok((seeding_column(&s)?, copies))
}

/// The priming column's parcels as the LES's: their turbulence reset, and
/// each split into `copies` parcels of the scene's mass, scattered over the
/// bed (the column has no horizontal structure) by draws keyed by the
/// parcel and the copy, so that every rank of a split run places them alike.
fn primed_parcels(
    scene: &Scene,
    parcels: crate::grains::Parcels,
    copies: usize,
) -> crate::grains::Parcels {
    use crate::random::{keyed_generator, priming_copy_id, Purpose};
    use rand::Rng;
    let parcels = still_parcels(parcels);
    if copies == 1 {
        return parcels;
    }
    let seed = scene.numerics.seed as u64;
    let (lx, ly) = (scene.domain.lx, scene.domain.ly);
    parcels.split_each(copies, |id, copy| {
        // The copy in the key's step word: (seed, copy, purpose, parent).
        let mut g = keyed_generator(seed, copy, Purpose::PrimingCopy, id);
        let x = (g.random::<f64>() * lx).min(lx * (1.0 - f64::EPSILON));
        let y = (g.random::<f64>() * ly).min(ly * (1.0 - f64::EPSILON));
        (x, y, priming_copy_id(id, copy))
    })
}

/// The whole LES of `scene` at its start, with the turbulence
/// `les.precursor` gives it; a seeding u* without the column-primed start
/// that carries it is refused.
fn whole_les(scene: &Scene) -> Result<LesFlow, SimError> {
    if scene.forcing.seed_u_star > 0.0 && scene.les.initial == LesInitial::LogLaw {
        return Err(SimError::Setup(
            "forcing.seed_u_star seeds the LES through its column-primed start: set les.initial = \"column\" (or forcing.seed_u_star = 0)".into(),
        ));
    }
    let mut flow = LesFlow::from_scene(scene)?;
    start_turbulence(scene, &mut flow)?;
    Ok(flow)
}

/// A change made to the simulation at the moment the bed becomes erodible.
type Prime<'a, F> = &'a mut dyn FnMut(&mut Simulation<F>) -> Result<(), SimError>;

/// Give a new LES the turbulence `les.precursor` asks for: a registered
/// precursor (the command line loads or builds them), one built here in
/// memory when `auto` finds none, or the log profile plus noise it already has.
fn start_turbulence(scene: &Scene, flow: &mut LesFlow) -> Result<(), SimError> {
    use crate::les::precursor::{self, Precursor, PrecursorChoice};
    let choice = PrecursorChoice::of(scene, flow.config());
    let Some(name) = choice.name() else {
        return Ok(());
    };
    let p = match (precursor::lookup(&name), &choice) {
        (Some(p), _) => p,
        (None, PrecursorChoice::Auto(key)) => {
            let p = Precursor::build(flow.config(), key.duration, &mut |_| {})?;
            precursor::register(&name, p)
        }
        (None, _) => {
            return Err(SimError::Setup(format!(
                "les.precursor = \"{name}\": no such precursor was loaded (the command line reads the file; a library caller registers it with les::precursor::register)"
            )))
        }
    };
    p.apply(flow, scene.numerics.seed as u64)
        .map_err(|e| SimError::Setup(format!("les.precursor = \"{name}\": {e}")))
}

/// `les.initial = column`: when the bed becomes erodible, give the LES the
/// steady saltation state of the column model of the same scene — the change
/// that saltation makes to the column's mean wind, added to the LES's own
/// mean wind on its levels, and the column's airborne parcels (the two
/// models share the domain, so the mass per bed area is the column's; a
/// scene of parcels lighter than [`PRIMING_PARCEL_MASS`] primes from a
/// column of heavier ones, each split into parcels of the scene's mass,
/// [`primed_parcels`]). The LES then only has to adjust what the column lacks, instead
/// of slowing the whole boundary layer from its particle-free profile
/// (hundreds of seconds). The change, not the column's wind itself: aloft
/// the LES's particle-free mean wind is not the mixing-length profile (on the
/// laptop grid its depth mean was 0.7 m s⁻¹ faster in the run measured, 12.8
/// against 12.1; docs/model.md §5.9), and a
/// start from the column's wind leaves the whole boundary layer to be
/// accelerated by the small excess of the pressure gradient over the drag.
pub fn prime_from_column(scene: &Scene, sim: &mut Simulation<LesFlow>) -> Result<(), SimError> {
    let priming = ColumnPriming::of(scene)?;
    sim.flow
        .add_to_mean_wind(|z| priming.wind_change(z))
        .map_err(|e| SimError::Setup(format!("priming the LES from the column: {e}")))?;
    sim.parcels = priming.into_parcels(scene);
    Ok(())
}

/// The grains aloft of a column, their stochastic turbulence reset (the
/// receiving run draws its own).
fn still_parcels(mut parcels: crate::grains::Parcels) -> crate::grains::Parcels {
    for f in [
        &mut parcels.turb_u,
        &mut parcels.turb_v,
        &mut parcels.turb_w,
    ] {
        f.fill(0.0);
    }
    parcels
}

/// The column's steady state that starts a run's erosion: the column of the
/// scene itself, or with `forcing.seed_u_star` > 0 the column of the scene at
/// that friction velocity.
fn seeding_column(scene: &Scene) -> Result<Simulation<ColumnFlow>, SimError> {
    let seed = scene.forcing.seed_u_star;
    let (column, steady_window) = column_steady_state(&seeding_scene(scene))?;
    if steady_window.is_none() {
        let tried = PRIMING_WINDOWS
            .iter()
            .map(|w| format!("{w} s window within {} s", w * PRIMING_WINDOWS_PER_RUN))
            .collect::<Vec<_>>()
            .join(", ");
        let tolerance = scene.run.steady_tolerance;
        return Err(SimError::Setup(if seed > 0.0 {
            format!(
                "forcing.seed_u_star = {seed}: the column model of this scene at that u* did not reach steady state ({tried}; run.steady_tolerance = {tolerance}); loosen run.steady_tolerance or choose another seed"
            )
        } else {
            format!(
                "les.initial = \"column\": the column model of this scene did not reach steady state ({tried}; run.steady_tolerance = {tolerance}); loosen run.steady_tolerance or use les.initial = \"log-law\""
            )
        }));
    }
    if seed > 0.0 && column.parcels.is_empty() {
        return Err(SimError::Setup(format!(
            "forcing.seed_u_star = {seed} m s-1 is at or below the fluid threshold of this bed (u*,ft = {:.4} m s-1): no grains move to seed the run; use a seed above it",
            column.bed.threshold_u_star
        )));
    }
    Ok(column)
}

/// The scene whose column starts a run's erosion: the scene itself, or with
/// `forcing.seed_u_star` > 0 the scene at that friction velocity.
fn seeding_scene(scene: &Scene) -> Scene {
    let mut s = scene.clone();
    if scene.forcing.seed_u_star > 0.0 {
        s.forcing.u_star = scene.forcing.seed_u_star;
    }
    s
}

/// `forcing.seed_u_star`: erosion starts from the steady grains aloft of the
/// column at the seeding u*, not from a bed at rest. Below the fluid
/// threshold aerodynamic entrainment stops, so whether the run keeps its
/// grains shows whether splash and rebound alone sustain saltation there:
/// the impact threshold of Bagnold (1941), which a start from rest cannot show.
fn seed_from_column(scene: &Scene, sim: &mut Simulation<ColumnFlow>) -> Result<(), SimError> {
    sim.parcels = still_parcels(seeding_column(scene)?.parcels);
    Ok(())
}

/// The column runs that prime an LES: their averaging windows [s], tried in
/// turn, each run for at most [`PRIMING_WINDOWS_PER_RUN`] windows. Fixed, not
/// the LES's own `run.window` and `run.duration`, so that the primed state
/// (and so the LES) does not depend on how long the LES averages. The default
/// column is steady after about 11 s with the first, 5 s window. A bed of
/// widely spread sizes is not: its few coarse parcels carry much of Q, whose
/// 5 s means then scatter more than the drift test admits (a noisy series is
/// never called steady, docs/model.md §7.5), so the window doubles until the
/// means are quiet enough to judge (σ_d = 200 µm at u* = 0.4: steady with
/// the 20 s window after 82 s).
pub const PRIMING_WINDOWS: [f64; 4] = [5.0, 10.0, 20.0, 40.0];
/// The longest priming run, in windows of its rung of [`PRIMING_WINDOWS`].
pub const PRIMING_WINDOWS_PER_RUN: f64 = 24.0;

/// The column model's mass aloft [kg m⁻²] after [`MASS_ESTIMATE_TIME`] of
/// erosion from the scene's start (its seeding u* where it has one), with
/// parcels of `parcel_mass`: a quick estimate of what a column-primed start
/// puts aloft, the primed state itself being a steady state that can take
/// minutes to find (a wide size spread).
pub(crate) fn column_mass_aloft_estimate(scene: &Scene, parcel_mass: f64) -> Result<f64, SimError> {
    let mut s = seeding_scene(scene);
    s.flow.model = FlowModel::Column;
    s.numerics.parcel_mass = parcel_mass;
    s.run.spinup = 0.0;
    s.run.window = 0.5 * MASS_ESTIMATE_TIME;
    s.run.duration = MASS_ESTIMATE_TIME;
    s.run.stop_when_steady = false;
    s.run.checkpoint_interval = 0.0;
    s.output.snapshot_interval = 0.0;
    let flow = ColumnFlow::from_scene(&s);
    let (out, _) = run_simulation_primed(&s, Simulation::new(&s, flow)?, Vec::new(), None, None)?;
    Ok(out.summary.mass_aloft)
}

/// Simulated time of [`column_mass_aloft_estimate`] [s]. On S1 the mass
/// aloft after 2 s is 11 % (u* = 0.4) and 24 % (0.3) above the steady state
/// the primed start finds (the start overshoots): enough for a warning that
/// says "about".
pub(crate) const MASS_ESTIMATE_TIME: f64 = 2.0;

/// Run the column model of `scene` to steady state (no spin-up, no
/// checkpoints, stop when steady), with each window of [`PRIMING_WINDOWS`] in
/// turn until one is steady, and return its final simulation and the window
/// it was steady with (the last rung's simulation and `None` if none was).
pub fn column_steady_state(
    scene: &Scene,
) -> Result<(Simulation<ColumnFlow>, Option<f64>), SimError> {
    let run = |window: f64| -> Result<(Simulation<ColumnFlow>, bool), SimError> {
        let mut s = scene.clone();
        s.flow.model = FlowModel::Column;
        s.run.spinup = 0.0;
        s.run.window = window;
        s.run.duration = window * PRIMING_WINDOWS_PER_RUN;
        s.run.stop_when_steady = true;
        s.run.checkpoint_interval = 0.0;
        let flow = ColumnFlow::from_scene(&s);
        let (out, sim) =
            run_simulation_primed(&s, Simulation::new(&s, flow)?, Vec::new(), None, None)?;
        Ok((sim, out.summary.steady))
    };
    let (rungs, longest) = PRIMING_WINDOWS.split_at(PRIMING_WINDOWS.len() - 1);
    for &window in rungs {
        if let (sim, true) = run(window)? {
            return Ok((sim, Some(window)));
        }
    }
    let (sim, steady) = run(longest[0])?;
    Ok((sim, steady.then_some(longest[0])))
}

/// The model `auto` stands for ("model only what a scene requires"): the
/// column model, unless the scene's grains are light enough to be carried in
/// suspension — Rouse number w_s/(κ u*) below 1 for a mean grain — which only
/// the LES resolves (the column's stochastic turbulence is a model of it).
pub fn resolve_model(scene: &Scene) -> FlowModel {
    match scene.flow.model {
        FlowModel::Auto => {
            if crate::grains::carried_in_suspension(scene) {
                FlowModel::Les
            } else {
                FlowModel::Column
            }
        }
        m => m,
    }
}

/// The reference height of the log-law friction velocity: the scene's
/// `output.log_law_height`, or (0) the first u-node of the scene's LES grid,
/// where the LES's wall model evaluates u*,s — for every model, so that the
/// column reports the LES's definition too.
pub fn log_law_height(scene: &Scene) -> f64 {
    if scene.output.log_law_height > 0.0 {
        return scene.output.log_law_height;
    }
    let nz = scene.les.nz.max(1) as usize;
    0.5 * crate::les::grid::face_height(1, nz, scene.domain.lz, scene.les.stretching)
}

/// The flow and grid a scene runs on, in words (the provenance of a table's
/// numbers: sweep manifests, fits and parameterisations carry it).
pub fn grid_description(scene: &Scene) -> String {
    let d = &scene.domain;
    match resolve_model(scene) {
        FlowModel::Les => {
            let first = crate::les::grid::face_height(
                1,
                scene.les.nz.max(1) as usize,
                d.lz,
                scene.les.stretching,
            );
            format!(
                "LES {}x{}x{} over {} x {} x {} m, stretching {}, first cell {:.3} cm",
                scene.les.nx,
                scene.les.ny,
                scene.les.nz,
                d.lx,
                d.ly,
                d.lz,
                scene.les.stretching,
                100.0 * first
            )
        }
        FlowModel::Prescribed => format!("prescribed log law over {} m", d.lz),
        FlowModel::Column | FlowModel::Auto => format!(
            "column {} levels over {} m, first cell {:.3} cm ({})",
            scene.column.nz,
            d.lz,
            100.0 * scene.column.first_cell,
            match scene.column.scheme {
                crate::scene::ColumnScheme::QuasiSteady => "quasi-steady",
                crate::scene::ColumnScheme::Transient => "transient",
            }
        ),
    }
}

/// Heights at which the full wind profile is written: logarithmic from just
/// above z₀ to the domain top.
fn profile_heights(scene: &Scene) -> Vec<f64> {
    let lo = (2.0 * scene.bed.roughness_length)
        .max(1e-4)
        .min(0.5 * scene.domain.lz);
    let hi = scene.domain.lz;
    let n = 64;
    (0..n)
        .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64))
        .collect()
}

/// Whether an eroding run has spent its longest duration.
fn duration_spent<F: Flow>(scene: &Scene, sim: &Simulation<F>) -> bool {
    sim.time_since_erosion() + 0.5 * sim.last_dt() >= scene.run.duration
}

/// Drive a built simulation through spin-up and erosion to its statistics,
/// with scheduled callbacks (see [`run_scene_with_callbacks`]).
pub fn run_simulation<F: Flow>(
    scene: &Scene,
    sim: Simulation<F>,
    callbacks: Vec<Scheduled>,
    resume: Option<Vec<u8>>,
) -> Result<RunOutput, SimError> {
    run_simulation_primed(scene, sim, callbacks, resume, None).map(|(o, _)| o)
}

/// The driver's own state, which a checkpoint keeps and callbacks see only
/// through [`RunView`].
struct DriverLocals {
    eroding: bool,
    initial_mass: f64,
    wind_before: Vec<f64>,
    earlier_wall_time: f64,
    started: Instant,
    /// A callback asked to stop after the last step (kept in checkpoints, so
    /// that one taken at the stopping step resumes to the end at once).
    stop: bool,
}

/// Everything a checkpoint or snapshot needs, borrowed for one callback pass.
struct DriverView<'a, F: Flow> {
    scene: &'a Scene,
    sim: &'a Simulation<F>,
    stats: &'a Statistics,
    locals: &'a DriverLocals,
    triggers: &'a [(&'static str, Trigger)],
}

impl<F: Flow> DriverView<'_, F> {
    fn progress(&self) -> Progress {
        Progress {
            time: self.sim.time_since_erosion(),
            duration: self.scene.run.duration,
            steps: self.sim.steps(),
            parcels: self.sim.parcels.len(),
            u_star_s: self.sim.flow.mean_surface_friction_velocity(),
        }
    }
}

impl<F: Flow> RunState for DriverView<'_, F> {
    fn checkpoint(&self) -> Vec<u8> {
        let l = self.locals;
        let schedule = |name: &str| self.triggers.iter().find(|(n, _)| *n == name);
        // The fields of checkpoints from before the schedules were named, kept
        // true so that either reading gives the same counts.
        let next_checkpoint = schedule(CHECKPOINTS)
            .and_then(|(_, t)| Some((t.fired()? + 1) as f64 * t.interval()?))
            .unwrap_or(f64::INFINITY);
        let snapshots = schedule(SNAPSHOTS)
            .and_then(|(_, t)| match t {
                Trigger::ErosionTime(s) => Some(*s),
                _ => None,
            })
            .unwrap_or(Schedule::every(0.0));
        let state = DriverState {
            scene: self.scene.to_toml(),
            eroding: l.eroding,
            initial_mass: l.initial_mass,
            wind_before: l.wind_before.clone(),
            stats: self.stats.clone(),
            sim: self.sim.state(),
            next_checkpoint,
            snapshots,
            schedules: self
                .triggers
                .iter()
                .filter_map(|(n, t)| Some((n.to_string(), t.fired()?)))
                .collect(),
            stop: l.stop,
            wall_time_s: l.earlier_wall_time + l.started.elapsed().as_secs_f64(),
        };
        checkpoint::encode(&state, &self.sim.flow)
    }

    fn snapshot(&self, index: u64) -> Snapshot {
        Snapshot::take(self.sim, index)
    }
}

/// After a step: fire every due trigger, then call the due callbacks in order
/// (the stop rule first) and record a stop request. `due` is scratch.
fn call_due<F: Flow>(
    scene: &Scene,
    sim: &Simulation<F>,
    stats: &Statistics,
    locals: &mut DriverLocals,
    triggers: &mut [(&'static str, Trigger)],
    callbacks: &mut [Box<dyn Callback + '_>],
    due: &mut [bool],
) -> Result<(), SimError> {
    let mut any = false;
    for ((_, t), d) in triggers.iter_mut().zip(due.iter_mut()) {
        *d = t.due(
            sim.time(),
            sim.time_since_erosion(),
            sim.last_dt(),
            sim.steps(),
        );
        any |= *d;
    }
    if !any {
        return Ok(());
    }
    for i in 0..callbacks.len() {
        if !due[i] {
            continue;
        }
        if call_one(scene, sim, stats, locals, triggers, i, &mut callbacks[i])? == Control::Stop {
            locals.stop = true;
        }
    }
    Ok(())
}

/// Call callback `i` (of trigger `triggers[i]`) with the run's present view.
fn call_one<F: Flow>(
    scene: &Scene,
    sim: &Simulation<F>,
    stats: &Statistics,
    locals: &DriverLocals,
    triggers: &[(&'static str, Trigger)],
    i: usize,
    callback: &mut Box<dyn Callback + '_>,
) -> Result<Control, SimError> {
    let view = DriverView {
        scene,
        sim,
        stats,
        locals,
        triggers,
    };
    let run = RunView {
        progress: view.progress(),
        eroding: locals.eroding,
        steady_since: stats.steady_since,
        finished: false,
        state: &view,
    };
    callback.call(&run, triggers[i].1.fired().unwrap_or(0))
}

/// When the process was asked to stop ([`super::interrupt_requested`]):
/// write a checkpoint of the step just taken, if the run keeps them (its
/// callback named [`CHECKPOINTS`], called out of its schedule, whose count
/// stays as it is), and end the run with [`SimError::Interrupted`].
fn stop_if_interrupted<F: Flow>(
    scene: &Scene,
    sim: &Simulation<F>,
    stats: &Statistics,
    locals: &DriverLocals,
    triggers: &[(&'static str, Trigger)],
    callbacks: &mut [Box<dyn Callback + '_>],
) -> Result<(), SimError> {
    // Every rank of a split flow stops at the same step, whichever of them
    // the signal reached first.
    let asked = if super::interrupt_requested() {
        1.0
    } else {
        0.0
    };
    if sim.flow.max_over_ranks(asked) == 0.0 {
        return Ok(());
    }
    let keeper = triggers.iter().position(|(name, _)| *name == CHECKPOINTS);
    if let Some(i) = keeper {
        call_one(scene, sim, stats, locals, triggers, i, &mut callbacks[i])?;
    }
    Err(SimError::Interrupted {
        time: sim.time(),
        checkpointed: keeper.is_some(),
    })
}

/// [`run_simulation`], applying `prime` when the bed becomes erodible (after
/// the wind before erosion is recorded), and handing back the simulation.
fn run_simulation_primed<F: Flow>(
    scene: &Scene,
    mut sim: Simulation<F>,
    callbacks: Vec<Scheduled>,
    resume: Option<Vec<u8>>,
    mut prime: Option<Prime<F>>,
) -> Result<(RunOutput, Simulation<F>), SimError> {
    // The scene's own stop rule runs first, so that a checkpoint taken at
    // the stopping step knows it.
    let mut callbacks = callbacks;
    if scene.run.stop_when_steady {
        callbacks.insert(
            0,
            Scheduled::new(
                "stop-when-steady",
                Trigger::Steps { every: 1 },
                StopWhenSteady,
            ),
        );
    }
    let mut triggers: Vec<(&'static str, Trigger)> =
        callbacks.iter().map(|c| (c.name, c.trigger)).collect();
    let mut callbacks: Vec<Box<dyn Callback + '_>> =
        callbacks.into_iter().map(|c| c.callback).collect();
    let mut due = vec![false; callbacks.len()];
    let mut stats = Statistics::new(scene, log_law_height(scene), sim.flow.two_way());
    let heights = profile_heights(scene);
    let mut locals = DriverLocals {
        eroding: false,
        initial_mass: 0.0,
        wind_before: vec![0.0; heights.len()],
        earlier_wall_time: 0.0,
        started: Instant::now(),
        stop: false,
    };
    if let Some(bytes) = resume {
        let (state, flow_bytes) = checkpoint::decode(&bytes)?;
        scene
            .may_continue(&state.scene)
            .map_err(SimError::Checkpoint)?;
        sim.flow.restore_state(flow_bytes)?;
        checkpoint::check_restored_flow(&sim.flow, &heights)?;
        sim.restore(state.sim);
        for (name, t) in triggers.iter_mut() {
            let saved = state.schedules.iter().find(|(n, _)| n == name);
            let fired = match (saved, *name) {
                (Some((_, k)), _) => Some(*k),
                // Checkpoints from before the schedules were named.
                (None, CHECKPOINTS) => t.interval().and_then(|i| {
                    let k = (state.next_checkpoint / i).round() - 1.0;
                    (k.is_finite() && k >= 0.0).then_some(k as u64)
                }),
                (None, SNAPSHOTS) => Some(state.snapshots.fired),
                (None, _) => None,
            };
            if let Some(k) = fired {
                t.set_fired(k);
            }
        }
        locals.earlier_wall_time = state.wall_time_s;
        locals.eroding = state.eroding;
        locals.initial_mass = state.initial_mass;
        locals.wind_before = state.wind_before;
        locals.stop = state.stop;
        stats = state.stats;
    }
    if !locals.eroding {
        // A callback may end the run during spin-up too.
        while !locals.stop && sim.time() + 0.5 * sim.next_dt() < scene.run.spinup {
            sim.step()?;
            call_due(
                scene,
                &sim,
                &stats,
                &mut locals,
                &mut triggers,
                &mut callbacks,
                &mut due,
            )?;
            stop_if_interrupted(scene, &sim, &stats, &locals, &triggers, &mut callbacks)?;
        }
        sim.flow
            .mean_wind_profile(&heights, &mut locals.wind_before);
        stats.record_wind_before(&sim.flow);
        if let Some(prime) = prime.as_mut() {
            prime(&mut sim)?;
        }
        let mut initial_mass = [sim.parcels.total_mass()];
        sim.flow.sum_over_ranks(&mut initial_mass);
        locals.initial_mass = initial_mass[0];
        locals.eroding = true;
    }
    // A checkpoint taken at the run's last step resumes to the end at once:
    // no extra step.
    let mut over = locals.stop || (sim.time_since_erosion() > 0.0 && duration_spent(scene, &sim));
    while !over {
        sim.step()?;
        stats.observe(&sim.view());
        call_due(
            scene,
            &sim,
            &stats,
            &mut locals,
            &mut triggers,
            &mut callbacks,
            &mut due,
        )?;
        over = locals.stop || duration_spent(scene, &sim);
        if !over {
            stop_if_interrupted(scene, &sim, &stats, &locals, &triggers, &mut callbacks)?;
        }
    }
    {
        let view = DriverView {
            scene,
            sim: &sim,
            stats: &stats,
            locals: &locals,
            triggers: &triggers,
        };
        let run = RunView {
            progress: view.progress(),
            eroding: true,
            steady_since: stats.steady_since,
            finished: true,
            state: &view,
        };
        for c in callbacks.iter_mut() {
            c.finish(&run)?;
        }
    }
    let DriverLocals {
        initial_mass,
        wind_before,
        earlier_wall_time,
        started,
        ..
    } = locals;
    let window = stats.window();
    let p = &window.profiles;
    let tops: Vec<f64> = p.z.iter().zip(&p.dz).map(|(z, dz)| z + 0.5 * dz).collect();
    let q_dz: Vec<f64> = p
        .mass_flux
        .iter()
        .zip(&p.dz)
        .map(|(q, dz)| q * dz)
        .collect();
    let mut wind_end = vec![0.0; heights.len()];
    sim.flow.mean_wind_profile(&heights, &mut wind_end);
    let mut launched = [
        sim.tally.entrained_mass.value(),
        sim.tally.splashed_mass.value(),
    ];
    sim.flow.sum_over_ranks(&mut launched);
    let launched = launched[0] + launched[1];
    let residual = sim.mass_budget_residual(initial_mass);
    let mut summary = Summary {
        q: window.q.mean,
        q_sd: window.q.sd,
        q_se: window.q_se,
        u_star: scene.forcing.u_star,
        u_star_eq: window.u_star_s.mean,
        u_star_eq_sd: window.u_star_s.sd,
        u_star_eq_se: window.u_star_s_se,
        u_star_eq_log: window.u_star_log.mean,
        u_star_eq_log_sd: window.u_star_log.sd,
        log_law_height_m: stats.log_law_height,
        u_star_ft: sim.bed.threshold_u_star,
        mass_aloft: window.mass_aloft.mean,
        mass_aloft_sd: window.mass_aloft.sd,
        q_total: window.q_total,
        suspended_fraction: if window.mass_aloft.mean > 0.0 {
            window.mass_above_flux_top / window.mass_aloft.mean
        } else {
            0.0
        },
        steady: window.steady,
        time_to_steady_s: stats.steady_since,
        simulated_s: sim.time_since_erosion(),
        window_start_s: stats.window_start(),
        z50_m: height_below(&tops, &q_dz, 0.5),
        z95_m: height_below(&tops, &q_dz, 0.95),
        near_bed_speed: window.near_bed_speed,
        seen_wind_ratio: window.seen_wind_ratio,
        grain_stress_bed: window.grain_stress,
        parcels: window.parcels,
        steps: sim.steps(),
        turbulence: sim.turbulence,
        mass_budget_residual: if launched > 0.0 {
            residual / launched
        } else {
            residual
        },
        model: sim.flow.model_name().to_string(),
        seed: scene.numerics.seed,
        parcel_mass: scene.numerics.parcel_mass,
        wall_time_s: earlier_wall_time + started.elapsed().as_secs_f64(),
        wall_time_last_segment_s: started.elapsed().as_secs_f64(),
        version: env!("CARGO_PKG_VERSION").to_string(),
    };
    if stats_cover_record(scene) {
        record_means(&mut summary, &stats);
    }
    let wind_profile = heights
        .iter()
        .zip(wind_before.iter().zip(&wind_end))
        .map(|(z, (b, e))| [*z, *b, *e])
        .collect();
    Ok((
        RunOutput {
            summary,
            profiles: window.profiles,
            series: stats.series,
            wind_profile,
            flow_profile: sim.flow.flow_profile(),
        },
        sim,
    ))
}

/// Whether the scene's summary means cover the record (`run.averaging =
/// "record"`) rather than the last window.
fn stats_cover_record(scene: &Scene) -> bool {
    scene.run.averaging == crate::scene::Averaging::Record
}

/// The summary's means, spreads and standard errors, its steady flag and
/// window start, and the bed's grain stress, taken over the record's longest
/// steady tail ([`Statistics::record`]; docs/model.md §7.5a). The profiles,
/// z50, z95, the near-bed speed, the parcels and the seen-wind ratio stay the
/// last window's. A record too short to average (a run stopped early) keeps
/// the window's means and is not steady.
fn record_means(summary: &mut Summary, stats: &Statistics) {
    let Some(r) = stats.record() else {
        summary.steady = false;
        return;
    };
    summary.q = r.q.mean;
    summary.q_sd = r.q.sd;
    summary.q_se = r.q.se;
    summary.u_star_eq = r.u_star_s.mean;
    summary.u_star_eq_sd = r.u_star_s.sd;
    summary.u_star_eq_se = r.u_star_s.se;
    if let Some(l) = &r.u_star_log {
        summary.u_star_eq_log = l.mean;
        summary.u_star_eq_log_sd = l.sd;
    }
    summary.mass_aloft = r.mass_aloft.mean;
    summary.mass_aloft_sd = r.mass_aloft.sd;
    summary.q_total = r.q_total;
    summary.suspended_fraction = r.suspended_fraction;
    summary.grain_stress_bed = r.grain_stress;
    summary.steady = r.steady;
    summary.window_start_s = r.start_s;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        Scene::default()
            .with_overrides(
                &[
                    "run.spinup=0.5",
                    "run.window=0.5",
                    "run.duration=2",
                    "run.stop_when_steady=false",
                    "numerics.parcel_mass=2e-3",
                ]
                .map(String::from),
            )
            .unwrap()
    }

    /// Run `scene` checkpointing every 0.4 s (and resuming from `resume`),
    /// returning the summary and the checkpoints written.
    fn run(scene: &Scene, resume: Option<Vec<u8>>) -> (Summary, Vec<Vec<u8>>) {
        let mut saved = Vec::new();
        let mut sink = |b: &[u8]| {
            saved.push(b.to_vec());
            Ok(())
        };
        let callbacks = vec![Scheduled::new(
            CHECKPOINTS,
            Trigger::run_time(0.4),
            Checkpointer { sink: &mut sink },
        )];
        let out = run_scene_with_callbacks(scene, callbacks, resume).unwrap();
        let mut s = out.summary;
        s.wall_time_s = 0.0;
        s.wall_time_last_segment_s = 0.0;
        (s, saved)
    }

    #[test]
    fn a_checkpoint_without_named_schedules_resumes_its_schedule_where_it_stopped() {
        let sc = scene();
        let (reference, saved) = run(&sc, None);
        // 2.5 s of run clock, a checkpoint every 0.4 s: at 0.4, ..., 2.4.
        assert_eq!(saved.len(), 6);
        // Checkpoint 2 (at 0.8 s, in erosion) as a checkpoint written before
        // the schedules were named: no `schedules`, only `next_checkpoint`.
        let (mut state, flow) = checkpoint::decode(&saved[1]).unwrap();
        assert_eq!(state.schedules, vec![(CHECKPOINTS.to_string(), 2)]);
        approx::assert_relative_eq!(state.next_checkpoint, 1.2, max_relative = 1e-12);
        state.schedules.clear();
        let legacy = checkpoint::encode_parts(&state, flow);
        for bytes in [saved[1].clone(), legacy] {
            let (resumed, later) = run(&sc, Some(bytes));
            assert_eq!(resumed, reference);
            // The remaining four checkpoints, neither repeated nor skipped,
            // byte for byte but for the wall time they record.
            assert_eq!(later.len(), 4);
            for (a, b) in later.iter().zip(&saved[2..]) {
                let (sa, _) = checkpoint::decode(a).unwrap();
                let (sb, _) = checkpoint::decode(b).unwrap();
                assert_eq!(sa.schedules, sb.schedules);
                assert_eq!(sa.sim.steps, sb.sim.steps);
                assert_eq!(sa.sim.time, sb.sim.time);
            }
        }
    }

    #[test]
    fn a_finished_record_lengthened_on_resume_is_the_longer_run_bit_for_bit() {
        let long = scene();
        let with = |key: &str| {
            long.with_overrides(&[key.to_string()])
                .expect("a valid override")
        };
        let (reference, _) = run(&long, None);
        let (first, saved) = run(&with("run.duration=1"), None);
        assert_ne!(first, reference);
        // 1.5 s of run clock, a checkpoint every 0.4 s: the last at 1.2 s,
        // in the record's last window; resumed with the longer duration.
        assert_eq!(saved.len(), 3);
        let (lengthened, _) = run(&long, Some(saved[2].clone()));
        assert_eq!(lengthened, reference);
        // A shorter duration, or any other key changed, is refused in one line.
        let refusal = |scene: &Scene| match run_scene_with_callbacks(
            scene,
            Vec::new(),
            Some(saved[2].clone()),
        ) {
            Ok(_) => panic!("resumed a checkpoint of another scene"),
            Err(e) => e.to_string(),
        };
        let e = refusal(&with("run.duration=0.8"));
        assert!(
            e.contains("run.duration = 0.8 s is shorter than the checkpointed run's 1 s"),
            "{e}"
        );
        let e = refusal(&with("forcing.u_star=0.6"));
        assert!(e.contains("belongs to another scene"), "{e}");
    }

    #[test]
    fn a_callback_can_stop_the_run_and_sees_the_clock() {
        struct StopAt(f64, Vec<f64>);
        impl Callback for StopAt {
            fn call(&mut self, run: &RunView, _event: u64) -> Result<Control, SimError> {
                self.1.push(run.progress.time);
                Ok(if run.progress.time >= self.0 {
                    Control::Stop
                } else {
                    Control::Continue
                })
            }
        }
        let sc = scene();
        let mut stop = StopAt(1.0, Vec::new());
        let callbacks = vec![Scheduled::new(
            "stop",
            Trigger::erosion_time(0.25),
            &mut stop,
        )];
        let out = run_scene_with_callbacks(&sc, callbacks, None).unwrap();
        // Called at 0.25, 0.5, 0.75 and 1.0 s after erosion, then stopped.
        assert_eq!(stop.1.len(), 4, "{:?}", stop.1);
        approx::assert_relative_eq!(out.summary.simulated_s, 1.0, epsilon = 1e-9);
    }
}
