//! The simulation: one loop, generic over the [`Flow`], that owns the grains,
//! the bed, the surface processes, the clock and the seeded generator.
//!
//! One step: (optional) turbulent fluctuations seen by grains; grains advanced
//! in the air sampled at their positions, reaction forces handed to the flow;
//! impacts rebound, deposit and splash; aerodynamic entrainment from the local
//! surface friction velocity; the flow advances with the grains' forces.

pub mod callbacks;
pub mod checkpoint;
pub mod driver;
pub mod memory;
pub mod snapshot;

use crate::bed::Bed;
use crate::flow::{Flow, FlowError};
use crate::grains::{self, DragParams, GrainStep, Launch, Parcels, StepEvents, StepScratch};
use crate::numerics::CompensatedSum;
use crate::random::Draws;
use crate::scene::{Scene, SceneError, Switch};
use crate::surface::{Surface, SurfaceTally};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use thiserror::Error;

pub use callbacks::{Callback, Control, RunView, Scheduled, Trigger};
pub use driver::summary_field;
pub use driver::{
    run_scene, run_scene_on_ranks, run_scene_with_callbacks, run_scene_with_checkpoints,
    run_scene_with_hooks, Checkpointing, Hooks, RunOutput, Snapshotting, Summary, SUMMARY_FIELDS,
};
pub use snapshot::{Schedule, Snapshot};

/// Why a run stopped before its end.
#[derive(Debug, Error)]
pub enum SimError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Flow(#[from] FlowError),
    #[error("grains became unstable at t = {time:.4} s: {what}")]
    UnstableGrains { time: f64, what: String },
    #[error("{count} parcels aloft at t = {time:.3} s exceed run.max_parcels = {limit}: saltation is running away, or numerics.parcel_mass is too small")]
    TooManyParcels {
        count: usize,
        limit: usize,
        time: f64,
    },
    /// A flow that could not be built from the scene (the message names the key).
    #[error("{0}")]
    Setup(String),
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// A checkpoint that cannot be resumed (damaged, foreign, of another format).
    #[error("checkpoint: {0}")]
    BadCheckpoint(#[from] checkpoint::CheckpointError),
    /// A restored flow state that does not fit this flow.
    #[error("checkpoint: {0}")]
    FlowState(#[from] crate::flow::StateError),
    /// What a callback's sink (a writer) could not do.
    #[error("writing a {what} failed")]
    Sink {
        what: &'static str,
        #[source]
        source: SinkError,
    },
    /// The process was asked to stop ([`request_interrupt`], e.g. on SIGTERM):
    /// the run ended after a whole step, with a checkpoint when it keeps them.
    #[error("interrupted at t = {time:.3} s{}", if *.checkpointed { ", a checkpoint of that step written" } else { " (no checkpoints kept: run.checkpoint_interval = 0)" })]
    Interrupted { time: f64, checkpointed: bool },
}

/// Set once the process has been asked to stop: every run ends after its
/// current step, writing a checkpoint of it first when it keeps checkpoints,
/// so that a run killed by a scheduler's time limit (SIGTERM) or by Ctrl-C
/// loses nothing. The binary sets it from its signal handlers.
static INTERRUPT: std::sync::OnceLock<std::sync::Arc<std::sync::atomic::AtomicBool>> =
    std::sync::OnceLock::new();

/// The process-wide interrupt flag (see [`INTERRUPT`]); a signal handler may
/// set it.
pub fn interrupt_flag() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    INTERRUPT.get_or_init(Default::default).clone()
}

/// Ask every run of this process to stop after its current step.
pub fn request_interrupt() {
    interrupt_flag().store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Whether [`request_interrupt`] (or a signal) asked the runs to stop.
pub fn interrupt_requested() -> bool {
    INTERRUPT
        .get()
        .is_some_and(|f| f.load(std::sync::atomic::Ordering::SeqCst))
}

/// The error of a callback's sink: whatever the writer failed with, its
/// causes kept (main's writers give an `IoError`).
pub type SinkError = Box<dyn std::error::Error + Send + Sync>;

/// Grain speed beyond which a step is declared unstable [m s⁻¹]: far above
/// any wind a scene accepts (u* ≤ 5 m s⁻¹ gives winds of order 100 m s⁻¹).
const MAX_GRAIN_SPEED: f64 = 1.0e3;

/// A running simulation on flow `F`.
pub struct Simulation<F: Flow> {
    pub flow: F,
    pub parcels: Parcels,
    pub bed: Bed,
    pub surface: Surface,
    pub grain_step: GrainStep,
    pub rng: Xoshiro256PlusPlus,
    /// Accounts of entrainment, splash, deposition and bed momentum.
    pub tally: SurfaceTally,
    /// Mass that left through the top [kg].
    pub exited_mass: CompensatedSum,
    /// Whether grains feel stochastic turbulent fluctuations.
    pub turbulence: bool,
    /// Factors on their standard deviations, u, v and w
    /// (`flow.turbulence_intensity`, times `flow.turbulence_vertical_share`
    /// for w).
    turbulence_intensity: [f64; 3],
    /// Factor on their Lagrangian time scale (`flow.turbulence_time_scale`).
    turbulence_time_scale: f64,
    /// `numerics.random = keyed`: draws keyed by (seed, step, purpose, id).
    keyed_draws: bool,
    seed: u64,
    time: f64,
    spinup: f64,
    last_dt: f64,
    steps: u64,
    max_parcels: usize,
    scratch: StepScratch,
    events: StepEvents,
    launches: Vec<Launch>,
    u_star_scratch: Vec<f64>,
}

impl<F: Flow> Simulation<F> {
    /// A simulation of `scene` on `flow`, no grains aloft, clock at zero.
    pub fn new(scene: &Scene, flow: F) -> Result<Simulation<F>, SimError> {
        let bed = Bed::from_scene(scene)?;
        let surface = Surface::from_scene(scene, &bed)?;
        let drag = DragParams::from_scene(scene);
        // A flow that resolves part of the turbulence and answers for it
        // (the LES with `les.grain_subgrid_turbulence`) gives the grains the rest.
        let subgrid = flow.resolved_velocity_sd(0.0).is_some();
        let turbulence =
            grain_turbulence_switch(scene, &drag, subgrid) && flow.needs_grain_turbulence_model();
        Ok(Simulation {
            flow,
            parcels: Parcels::default(),
            bed,
            surface,
            grain_step: GrainStep {
                scheme: scene.numerics.integrator,
                drag,
                dt: scene.numerics.dt,
            },
            rng: Xoshiro256PlusPlus::seed_from_u64(scene.numerics.seed as u64),
            tally: SurfaceTally::default(),
            exited_mass: CompensatedSum::default(),
            turbulence,
            turbulence_intensity: {
                let a = scene.flow.turbulence_intensity;
                [a, a, a * scene.flow.turbulence_vertical_share]
            },
            turbulence_time_scale: scene.flow.turbulence_time_scale,
            keyed_draws: scene.numerics.random == crate::scene::RandomDraws::Keyed,
            seed: scene.numerics.seed as u64,
            time: 0.0,
            spinup: scene.run.spinup,
            last_dt: scene.numerics.dt,
            steps: 0,
            max_parcels: scene.run.max_parcels as usize,
            scratch: StepScratch::default(),
            events: StepEvents::default(),
            launches: Vec::new(),
            u_star_scratch: Vec::new(),
        })
    }

    /// Simulated time since the start [s].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Simulated time since the bed became erodible [s] (negative in spin-up).
    pub fn time_since_erosion(&self) -> f64 {
        self.time - self.spinup
    }

    /// Whether the bed is erodible now.
    pub fn erodible(&self) -> bool {
        self.time + 0.5 * self.last_dt >= self.spinup
    }

    /// The step just taken [s].
    pub fn last_dt(&self) -> f64 {
        self.last_dt
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Launch one parcel from the bed into the air (tests, initial seeding).
    pub fn launch(&mut self, l: &Launch) {
        let m = self.bed.grain_mass(l.diameter);
        self.parcels.push(l, m, &self.grain_step.drag);
    }

    /// The step the next advance will take: the scene's dt, capped by the flow.
    pub fn next_dt(&self) -> f64 {
        self.grain_step.dt.min(self.flow.max_stable_dt())
    }

    /// Advance everything by one step.
    pub fn step(&mut self) -> Result<(), SimError> {
        let dt = self.next_dt();
        let cfg = GrainStep {
            dt,
            ..self.grain_step
        };
        let erodible = self.erodible();
        let mut draws = if self.keyed_draws {
            Draws::keyed(&mut self.rng, self.seed, self.steps)
        } else {
            Draws::sequential(&mut self.rng, self.steps)
        };
        if self.turbulence {
            grains::turbulence::update_fluctuations(
                &self.flow,
                &mut self.parcels,
                dt,
                self.turbulence_intensity,
                self.turbulence_time_scale,
                &mut draws,
            );
        }
        grains::step_parcels(
            &mut self.flow,
            &mut self.parcels,
            &mut self.scratch,
            &mut self.events,
            &cfg,
        );
        // Every rank of a split flow takes the same verdict.
        self.events.max_speed = self.flow.max_over_ranks(self.events.max_speed);
        // A NaN speed fails this comparison too.
        if self.events.max_speed.partial_cmp(&MAX_GRAIN_SPEED) != Some(std::cmp::Ordering::Less) {
            let hint = match self.grain_step.scheme {
                crate::scene::Integrator::Euler => "forward Euler needs dt below about twice the grain response time: use numerics.integrator = \"exponential\" or a smaller numerics.dt",
                crate::scene::Integrator::Exponential => "the grain integrator is stable for any step, so the two-way coupling with the air went unstable: use a smaller numerics.dt",
            };
            return Err(SimError::UnstableGrains {
                time: self.time,
                what: format!(
                    "a grain reached speed {:.3e} m s-1 with numerics.dt = {dt:.3e} s and integrator {:?}; {hint}",
                    self.events.max_speed, self.grain_step.scheme
                ),
            });
        }
        self.exited_mass.add(self.events.exited_mass);
        self.launches.clear();
        if erodible {
            self.surface.process_impacts(
                &self.flow,
                &self.events.impacts,
                &self.bed,
                &mut draws,
                &mut self.launches,
                &mut self.tally,
            );
            // Aerodynamic entrainment is the bed's: on a split flow only the
            // rank that holds it entrains (its patches' draws are keyed by
            // patch, so which rank it is changes nothing).
            if self.flow.owns_bed() {
                self.surface.entrain(
                    &self.flow,
                    &self.bed,
                    dt,
                    &mut draws,
                    &mut self.u_star_scratch,
                    &mut self.launches,
                    &mut self.tally,
                );
            }
        } else {
            // Before erosion grains that land simply deposit.
            for imp in &self.events.impacts {
                self.tally.deposited_mass.add(imp.mass());
            }
        }
        for l in &self.launches {
            let m = self.bed.grain_mass(l.diameter);
            self.parcels.push(l, m, &self.grain_step.drag);
        }
        self.flow.step(dt)?;
        self.time += dt;
        self.last_dt = dt;
        self.steps += 1;
        let mut count = [self.parcels.len() as f64];
        self.flow.sum_over_ranks(&mut count);
        if count[0] > self.max_parcels as f64 {
            return Err(SimError::TooManyParcels {
                count: count[0] as usize,
                limit: self.max_parcels,
                time: self.time,
            });
        }
        Ok(())
    }

    /// What observers see of the simulation now.
    pub fn view(&self) -> crate::stats::StepView<'_, F> {
        crate::stats::StepView {
            flow: &self.flow,
            parcels: &self.parcels,
            tally: &self.tally,
            exited_mass: self.exited_mass.value(),
            time_since_erosion: self.time_since_erosion(),
            last_dt: self.last_dt(),
        }
    }

    /// Δ(mass aloft) − (entrained + splashed − deposited − exited) [kg], given the
    /// mass aloft at the start: zero to round-off in a correct engine. On a
    /// split flow, of the whole run (collective; `initial_mass` of all ranks).
    pub fn mass_budget_residual(&self, initial_mass: f64) -> f64 {
        let t = &self.tally;
        let mut parts = [
            t.entrained_mass.value(),
            t.splashed_mass.value(),
            t.deposited_mass.value(),
            self.exited_mass.value(),
            self.parcels.total_mass(),
        ];
        self.flow.sum_over_ranks(&mut parts);
        let [entrained, splashed, deposited, exited, aloft] = parts;
        let sources = entrained + splashed - deposited - exited;
        (aloft - initial_mass) - sources
    }
}

/// The grain-side state of a simulation (parcels, accounts, generator, clock):
/// with the flow's own state, everything a checkpoint must hold.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SimState {
    pub parcels: Parcels,
    pub tally: SurfaceTally,
    pub exited_mass: CompensatedSum,
    pub rng: Xoshiro256PlusPlus,
    pub time: f64,
    pub last_dt: f64,
    pub steps: u64,
}

impl<F: Flow> Simulation<F> {
    /// A copy of the grain-side state.
    pub fn state(&self) -> SimState {
        SimState {
            parcels: self.parcels.clone(),
            tally: self.tally.clone(),
            exited_mass: self.exited_mass,
            rng: self.rng.clone(),
            time: self.time,
            last_dt: self.last_dt,
            steps: self.steps,
        }
    }

    /// Continue from a saved grain-side state.
    pub fn restore(&mut self, s: SimState) {
        self.parcels = s.parcels;
        self.tally = s.tally;
        self.exited_mass = s.exited_mass;
        self.rng = s.rng;
        self.time = s.time;
        self.last_dt = s.last_dt;
        self.steps = s.steps;
    }
}

/// What `flow.turbulence` says for a run of `scene` on a flow that models
/// the grains' turbulence: on, off, or by `auto`, which is on where the
/// flow gives a sub-grid velocity (`subgrid`: asked for by
/// `les.grain_subgrid_turbulence`, which `auto` does not veto) and
/// otherwise by [`turbulence_needed`], the column's rule for whether grains
/// feel turbulence at all. One rule for runs (`Simulation::new`) and sweeps
/// (`sweep::turbulence_in_run`).
pub fn grain_turbulence_switch(scene: &Scene, drag: &DragParams, subgrid: bool) -> bool {
    match scene.flow.turbulence {
        Switch::On => true,
        Switch::Off => false,
        Switch::Auto => subgrid || turbulence_needed(scene, drag),
    }
}

/// The `auto` rule for stochastic turbulence: on when the terminal settling
/// speed of a mean grain is below σ_w = 1.4 u* (grains that turbulence can
/// hold up, Rouse number w_s/(κ u*) below 3.5); off for ordinary saltation.
pub fn turbulence_needed(scene: &Scene, drag: &DragParams) -> bool {
    let w_s = grains::terminal_velocity(drag, scene.bed.mean_diameter);
    w_s < grains::turbulence::SIGMA_W * scene.forcing.u_star
}

/// The step above which the grain step biases Q by more than about 10 %,
/// relative to the Stokes response time τ_p = ρ_p⟨d⟩²/(18 ρ_f ν_f) of the mean
/// grain. The error is first order in dt/τ_p (grains sample the wind at the
/// start of a step and impacts are interpolated within it); measured on a
/// 50 µm bed (τ_p = 7.7 ms) over 4 s windows against dt/τ_p = 0.033: Q −1 % at
/// dt/τ_p = 0.065, +5.5 % at 0.13, +14 % at 0.26 (the default step) and +62 %
/// at 1.3 (`saltation run --set bed.mean_diameter=50e-6 --set
/// bed.min_diameter=10e-6 --set numerics.dt=DT --set numerics.parcel_mass=1e-3
/// --set run.duration=6 --set run.window=4 --set run.stop_when_steady=false`).
pub const COARSE_STEP_RATIO: f64 = 0.2;

/// A mean step below this fraction of `numerics.dt` is said to be capped by
/// the flow's step limits ([`coarse_step_warning`]).
const STEP_CAPPED_BELOW: f64 = 0.999;

/// A one-line warning when the grain step `dt` [s] is coarse for the bed's
/// mean grain (dt/τ_p above [`COARSE_STEP_RATIO`]), or None. `dt` is the step
/// the run takes: `numerics.dt` for the column, and for the LES the mean step
/// its CFL and diffusion limits leave (often a tenth of `numerics.dt`), which
/// is known only once the run is under way.
pub fn coarse_step_warning(scene: &Scene, dt: f64) -> Option<String> {
    let drag = DragParams::from_scene(scene);
    let tau_p = 1.0 / drag.stokes_rate(scene.bed.mean_diameter);
    let ratio = dt / tau_p;
    // A mean of uncapped steps can fall a rounding error short of numerics.dt.
    let step = if dt < STEP_CAPPED_BELOW * scene.numerics.dt {
        format!(
            "the grain step (a mean {dt:.2e} s, numerics.dt = {:e} s capped by the LES's step limits)",
            scene.numerics.dt
        )
    } else {
        format!("numerics.dt = {:e} s", scene.numerics.dt)
    };
    (ratio > COARSE_STEP_RATIO).then(|| {
        format!(
            "{step} is {ratio:.2} of the response time of the mean grain ({tau_p:.2e} s); Q is biased at first order in dt/τ_p (measured: +14 % at 0.26, +62 % at 1.3): for results, use numerics.dt <= {:.1e} s",
            COARSE_STEP_RATIO * tau_p
        )
    })
}

/// Parcels per LES grid column (in the saltation layer) below which the
/// parcels' self-interaction biases the LES. A parcel carries the drag of all
/// its grains into the few nodes around it and samples the air at those same
/// nodes, so with n parcels per column each sees the wind slowed by its own
/// share 1/n of the column's grain drag (the self-induced disturbance of
/// point-particle two-way coupling, Horwitz & Mani 2016, here made by the
/// parcels' statistical weight rather than by the grains' size). Measured on
/// the laptop LES grid (S1, u* = 0.4 m s⁻¹, 20 s from the column-primed
/// start, docs/model.md §5.8): at 1.2 parcels per column the grains below the
/// first node saw 0.75 of the plane-mean wind there and u*,eq was 0.173 m s⁻¹;
/// at 10 per column 0.97 and 0.159: up to there the deficit falls about as
/// 0.3/n; at 42 per column it is 0.02 (u*,eq 0.157).
pub const MIN_PARCELS_PER_GRID_COLUMN: f64 = 30.0;

/// The horizontal area of one grid column of the scene's LES [m²].
fn les_grid_column_area(scene: &Scene) -> f64 {
    scene.domain.lx * scene.domain.ly / (scene.les.nx * scene.les.ny) as f64
}

/// The scene a run actually runs: with `numerics.parcels_per_column = n > 0`
/// (LES only), `numerics.parcel_mass` becomes M Δx Δy / n, M the column
/// model's mass aloft after [`driver::MASS_ESTIMATE_TIME`] of erosion (with
/// parcels of [`CHECK_PARCEL_MASS`]: M hardly depends on them), so that the
/// LES starts with about n parcels per grid column whatever the bed carries
/// aloft (at a fixed 1e-5 kg on the laptop grid, a bed of σ_d = 100 µm at
/// u* = 0.6 m s⁻¹ carried about 240 parcels per column, S1 at 0.4 about 40
/// and a cohesive bed about 21). The estimate overshoots the
/// steady state by 10–25 % (S1), so the LES settles at somewhat fewer. Where
/// the column puts nothing aloft in that time, `numerics.parcel_mass`
/// stands. With n = 0, the scene itself. The column is deterministic, so a
/// resumed run resolves the same mass. Why a count per column: the parcels'
/// self-interaction, which biases the LES, is set by it
/// ([`MIN_PARCELS_PER_GRID_COLUMN`]; Horwitz & Mani 2016).
pub fn resolve_parcel_mass(scene: &Scene) -> Result<std::borrow::Cow<'_, Scene>, SimError> {
    use crate::scene::FlowModel;
    use std::borrow::Cow;
    let per_column = scene.numerics.parcels_per_column;
    if per_column <= 0.0 {
        return Ok(Cow::Borrowed(scene));
    }
    let model = driver::resolve_model(scene);
    if model != FlowModel::Les {
        return Err(SimError::Setup(format!(
            "numerics.parcels_per_column = {per_column} sets the parcel mass of an LES by its grid columns; this scene runs flow.model = \"{}\": set numerics.parcels_per_column = 0 and numerics.parcel_mass instead",
            model.name()
        )));
    }
    let mass_aloft = driver::column_mass_aloft_estimate(scene, CHECK_PARCEL_MASS)?;
    if mass_aloft <= 0.0 || !mass_aloft.is_finite() {
        return Ok(Cow::Borrowed(scene));
    }
    let mut resolved = scene.clone();
    resolved.numerics.parcel_mass = mass_aloft * les_grid_column_area(scene) / per_column;
    Ok(Cow::Owned(resolved))
}

/// The parcel mass at which [`les_parcel_warning`] runs its column: the
/// column's mass aloft does not depend on it (0.3 % between 4×10⁻⁴ and
/// 10⁻⁴ kg, docs/model.md §5.8), and light parcels would make the check cost
/// a good part of the column-primed start itself.
const CHECK_PARCEL_MASS: f64 = 4e-4;

/// A one-line warning when an LES that starts from the column's steady state
/// would carry fewer than [`MIN_PARCELS_PER_GRID_COLUMN`] parcels per grid
/// column, or None (other flows and starts: None). Runs the scene's column
/// for 2 s (with parcels of at least [`CHECK_PARCEL_MASS`]) for its mass
/// aloft M; the LES then starts with about M Δx Δy / M_p parcels per grid
/// column. (The steady state itself can take minutes to find: checking a
/// sweep of 27 cases that way took half an hour before its first case.)
pub fn les_parcel_warning(scene: &Scene) -> Result<Option<String>, SimError> {
    use crate::scene::{FlowModel, LesInitial};
    if driver::resolve_model(scene) != FlowModel::Les || scene.les.initial != LesInitial::Column {
        return Ok(None);
    }
    let asked = scene.numerics.parcels_per_column;
    if asked > 0.0 {
        // The run sets its parcel mass for `asked` per column itself.
        return Ok((asked < MIN_PARCELS_PER_GRID_COLUMN).then(|| {
            format!(
                "numerics.parcels_per_column = {asked}: below {MIN_PARCELS_PER_GRID_COLUMN} parcels per LES grid column each parcel slows the air it samples by its own drag, so the grains see too little wind and u*,eq and Q are biased (docs/model.md §5.8)"
            )
        }));
    }
    let mass = scene.numerics.parcel_mass;
    let mass_aloft = driver::column_mass_aloft_estimate(scene, mass.max(CHECK_PARCEL_MASS))?;
    let per_column = mass_aloft * les_grid_column_area(scene) / mass;
    if per_column >= MIN_PARCELS_PER_GRID_COLUMN || mass_aloft <= 0.0 {
        return Ok(None);
    }
    Ok(Some(format!(
        "numerics.parcel_mass = {mass:e} kg gives about {per_column:.1} parcels per LES grid column at the start (the column's mass aloft after 2 s, {mass_aloft:.3e} kg m-2, over {} x {} columns); each parcel then slows the air it samples by its own drag, so the grains see too little wind and u*,eq and Q are biased (docs/model.md §5.8): for results, use numerics.parcel_mass <= {:.1e} kg ({MIN_PARCELS_PER_GRID_COLUMN} per column)",
        scene.les.nx,
        scene.les.ny,
        parcel_mass_for_enough(mass, per_column)
    )))
}

/// The parcel mass that gives [`MIN_PARCELS_PER_GRID_COLUMN`] per grid column
/// where parcels of `mass` gave `per_column`: the count scales as 1/mass at a
/// fixed mass aloft. One rule for the start's warning and the finished run's.
fn parcel_mass_for_enough(mass: f64, per_column: f64) -> f64 {
    mass * per_column / MIN_PARCELS_PER_GRID_COLUMN
}

/// A one-line warning when a finished LES carried fewer than
/// [`MIN_PARCELS_PER_GRID_COLUMN`] parcels per grid column over its averaging
/// window, or None (other flows: None). [`les_parcel_warning`] judges the
/// start from the column's mass aloft after 2 s, which can be far from what
/// the LES carries: on the 100 µm bed at u* = 0.8 m s⁻¹ the column's estimate
/// counts its suspended load and the LES kept about half of it, 16 parcels
/// per column where 30 were asked (README, "The 100 µm bed at u* = 0.8").
/// This says what the run did, with the parcel mass that would have given 30.
/// (The bias it names is the one measured on S1; on that 100 µm case the
/// rerun at 30 per column moved Q by −0.1 ± 4 % and u*,eq by −1.2 %.)
pub fn les_parcel_count_warning(scene: &Scene, summary: &Summary) -> Option<String> {
    use crate::scene::FlowModel;
    if summary.model != FlowModel::Les.name()
        || summary.parcels <= 0.0
        || summary.parcel_mass <= 0.0
    {
        return None;
    }
    let columns = (scene.les.nx * scene.les.ny) as f64;
    let per_column = summary.parcels / columns;
    (per_column < MIN_PARCELS_PER_GRID_COLUMN).then(|| {
        format!(
            "this LES carried {per_column:.1} parcels per grid column over its window ({:.0} parcels of {:.3e} kg over {} x {} columns), below {MIN_PARCELS_PER_GRID_COLUMN}: each parcel slowed the air it sampled by its own drag, so u*,eq and Q are biased (docs/model.md §5.8); for results, rerun with numerics.parcels_per_column = 0 and numerics.parcel_mass <= {:.1e} kg",
            summary.parcels,
            summary.parcel_mass,
            scene.les.nx,
            scene.les.ny,
            parcel_mass_for_enough(summary.parcel_mass, per_column)
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 50 µm bed (τ_p = 7.7 ms): the default 2 ms step is 0.26 τ_p.
    fn fine_bed() -> Scene {
        Scene::default()
            .with_overrides(&[
                "bed.mean_diameter=50e-6".to_string(),
                "bed.min_diameter=10e-6".to_string(),
            ])
            .expect("a valid scene")
    }

    #[test]
    fn the_coarse_step_warning_judges_the_step_the_run_takes() {
        let scene = fine_bed();
        let tau_p = 1.0 / DragParams::from_scene(&scene).stokes_rate(50e-6);
        let dt = scene.numerics.dt;
        assert!(dt / tau_p > COARSE_STEP_RATIO, "{}", dt / tau_p);
        // The column's step is numerics.dt, and the warning names that key.
        let column = coarse_step_warning(&scene, dt).expect("a coarse step warns");
        assert!(
            column.starts_with("numerics.dt = 2e-3 s is 0.26"),
            "{column}"
        );
        // An LES whose limits cap the step is judged on the mean step it
        // takes: 0.9 of numerics.dt (0.23 τ_p) still warns, and says so;
        // half of it (0.13 τ_p) does not.
        let capped = coarse_step_warning(&scene, 0.9 * dt).expect("0.23 τ_p warns");
        assert!(
            capped.contains("capped by the LES's step limits"),
            "{capped}"
        );
        assert_eq!(coarse_step_warning(&scene, 0.5 * dt), None);
        // A mean of uncapped steps, a rounding error short, names the key.
        let mean = coarse_step_warning(&scene, dt * (1.0 - 1e-12)).expect("warns");
        assert!(mean.starts_with("numerics.dt = 2e-3 s is 0.26"), "{mean}");
        // Just under the bound: no warning, whatever numerics.dt says.
        assert_eq!(
            coarse_step_warning(&scene, 0.99 * COARSE_STEP_RATIO * tau_p),
            None
        );
        assert!(coarse_step_warning(&scene, 1.01 * COARSE_STEP_RATIO * tau_p).is_some());
    }

    #[test]
    fn a_finished_les_with_too_few_parcels_per_grid_column_is_told_the_mass_that_gives_enough() {
        let scene = Scene::default()
            .with_overrides(&[
                "run.duration=0.2".to_string(),
                "run.window=0.1".to_string(),
                "run.stop_when_steady=false".to_string(),
            ])
            .expect("a valid scene");
        let column = run_scene(&scene, &mut |_| {})
            .expect("a short column run")
            .summary;
        // The column has no grid columns to count parcels in.
        assert_eq!(les_parcel_count_warning(&scene, &column), None);
        let columns = (scene.les.nx * scene.les.ny) as f64;
        let les = |per_column: f64| Summary {
            model: "les".into(),
            parcels: per_column * columns,
            parcel_mass: 1e-4,
            ..column.clone()
        };
        assert_eq!(
            les_parcel_count_warning(&scene, &les(MIN_PARCELS_PER_GRID_COLUMN)),
            None
        );
        let w = les_parcel_count_warning(&scene, &les(15.0)).expect("15 per column warns");
        // Half the count: half the parcel mass gives the 30.
        assert!(w.contains("carried 15.0 parcels per grid column"), "{w}");
        assert!(w.ends_with("numerics.parcel_mass <= 5.0e-5 kg"), "{w}");
        // A summary without parcels (no grains aloft) says nothing.
        assert_eq!(les_parcel_count_warning(&scene, &les(0.0)), None);
    }
}
