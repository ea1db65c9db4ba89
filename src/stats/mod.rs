//! Statistics: observers of a running simulation. Profiles of concentration,
//! grain velocity and mass flux on horizontal layers; the integrated flux Q;
//! the surface friction velocity u*,s(t); mass aloft and the vertical mass
//! fluxes; averages with standard deviations over the final window; and the
//! steady-state test that ends a run.
//!
//! Definitions (docs/model.md §7.2–7.3): in layer k of thickness Δz_k,
//! c = Σ m_n / (L_x L_y Δz_k), ⟨u_p⟩ = Σ m_n u_n / Σ m_n, q = Σ m_n u_n / (L_x L_y Δz_k),
//! and Q = Σ over parcels below H_Q of m_n u_n / (L_x L_y) = ∫₀^{H_Q} q dz.

pub mod record;

use crate::flow::Flow;
use crate::grains::Parcels;
use crate::numerics::CompensatedSum;
use crate::surface::SurfaceTally;
use serde::{Deserialize, Serialize};

/// What an observer sees of a running simulation after a step: the flow, the
/// parcels aloft, the surface accounts and the clock. A narrow, read-only view
/// (the simulation hands it out), so observers depend on the physics layers
/// and not on the simulation that owns them.
pub struct StepView<'a, F: Flow> {
    pub flow: &'a F,
    pub parcels: &'a Parcels,
    pub tally: &'a SurfaceTally,
    /// Mass that left through the top so far [kg].
    pub exited_mass: f64,
    /// Time since the bed became erodible [s] (negative during spin-up).
    pub time_since_erosion: f64,
    /// The step just taken [s].
    pub last_dt: f64,
}

/// Something that watches the simulation after every step (statistics,
/// writers, stop rules). It may read the simulation but not change it.
pub trait Observer<F: Flow> {
    fn observe(&mut self, view: &StepView<F>);
}

/// One sample of the time series.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Time since the bed became erodible [s] (negative during spin-up).
    pub time: f64,
    /// Mass of grains aloft per unit bed area [kg m⁻²].
    pub mass_aloft: f64,
    /// Integrated mass flux up to H_Q [kg m⁻¹ s⁻¹].
    pub q_integrated: f64,
    /// Integrated mass flux of every grain aloft, up to the domain top [kg m⁻¹ s⁻¹].
    pub q_total: f64,
    /// Mass aloft above H_Q per unit bed area [kg m⁻²] (grains in suspension
    /// rather than saltation).
    pub mass_above_flux_top: f64,
    /// Bed-averaged surface friction velocity [m s⁻¹].
    pub u_star_s: f64,
    /// Log-law friction velocity κ U(z_r) / ln(z_r/z₀) of the mean wind at the
    /// reference height z_r [m s⁻¹].
    pub u_star_log: f64,
    /// Vertical mass fluxes since the previous sample [kg m⁻² s⁻¹].
    pub entrainment_flux: f64,
    pub splash_flux: f64,
    pub deposition_flux: f64,
    pub exit_flux: f64,
    /// Net downward flux of streamwise grain momentum at the bed [Pa].
    pub grain_stress: f64,
    pub parcels: usize,
    /// The wind the grains below H_Q see over the plane-mean wind at their
    /// heights, mass-weighted: Σ m u_air(x_p) / Σ m ⟨u⟩(z_p) (`None` without
    /// grains there, and in samples from before it was recorded). 1 in a
    /// flow without horizontal structure; below 1 where grains sit in slow
    /// air, as the parcels' own drag puts them (docs/model.md §5.8).
    #[serde(default)]
    pub seen_wind_ratio: Option<f64>,
}

/// Sums over one block of samples.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Block {
    samples: f64,
    mass: f64,
    mass2: f64,
    q: f64,
    q2: f64,
    us: f64,
    us2: f64,
    ul: f64,
    ul2: f64,
    q_total: f64,
    mass_above: f64,
    grain_stress: f64,
    parcels: f64,
    /// Per layer: Σ m n and Σ m n u_p (summed over samples).
    layer_mass: Vec<f64>,
    layer_momentum: Vec<f64>,
    layer_wind: Vec<f64>,
    /// Mass-weighted grain speed sum and mass below 1 cm.
    near_bed_momentum: f64,
    near_bed_mass: f64,
    /// Σ m u_air(x_p) and Σ m ⟨u⟩(z_p) of the grains below H_Q.
    #[serde(default)]
    seen_wind: f64,
    #[serde(default)]
    mean_wind_at_grains: f64,
}

impl Block {
    fn new(layers: usize) -> Block {
        Block {
            layer_mass: vec![0.0; layers],
            layer_momentum: vec![0.0; layers],
            layer_wind: vec![0.0; layers],
            ..Default::default()
        }
    }
    fn clear(&mut self) {
        let n = self.layer_mass.len();
        *self = Block::new(n);
    }
}

/// Mean and standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanSd {
    pub mean: f64,
    pub sd: f64,
}

fn mean_sd(sum: f64, sum2: f64, n: f64) -> MeanSd {
    if n <= 0.0 {
        return MeanSd { mean: 0.0, sd: 0.0 };
    }
    let mean = sum / n;
    let var = (sum2 / n - mean * mean).max(0.0) * if n > 1.0 { n / (n - 1.0) } else { 0.0 };
    MeanSd {
        mean,
        sd: var.sqrt(),
    }
}

/// Profiles over the averaging window on the statistics layers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profiles {
    /// Layer centres and thicknesses [m].
    pub z: Vec<f64>,
    pub dz: Vec<f64>,
    /// Concentration [kg m⁻³].
    pub concentration: Vec<f64>,
    /// Mass-weighted mean streamwise grain velocity [m s⁻¹] (0 where no grains).
    pub particle_velocity: Vec<f64>,
    /// Streamwise mass flux [kg m⁻² s⁻¹].
    pub mass_flux: Vec<f64>,
    /// Horizontally averaged wind before erosion and during saltation [m s⁻¹].
    pub wind_before: Vec<f64>,
    pub wind_during: Vec<f64>,
}

/// What the window says about the run.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowStats {
    pub q: MeanSd,
    /// Standard error of the window means of Q and u*,s by batch means
    /// ([`batch_mean_standard_error`] of the window's block means).
    pub q_se: f64,
    pub u_star_s_se: f64,
    pub u_star_s: MeanSd,
    pub u_star_log: MeanSd,
    pub mass_aloft: MeanSd,
    pub grain_stress: f64,
    pub parcels: f64,
    pub near_bed_speed: f64,
    /// Window means of the flux up to the domain top [kg m⁻¹ s⁻¹] and of the
    /// mass aloft above H_Q [kg m⁻²].
    pub q_total: f64,
    pub mass_above_flux_top: f64,
    /// Σ m u_air / Σ m ⟨u⟩ of the grains below H_Q over the window's samples.
    pub seen_wind_ratio: Option<f64>,
    pub steady: bool,
    pub profiles: Profiles,
}

/// One parcel in this many (by id) enters [`Sample::seen_wind_ratio`]: a
/// mass-weighted ratio over thousands of parcels and thousands of samples
/// per window needs no more, and sampling the air at every parcel below H_Q
/// at every sample was 6 % of a laptop-grid LES run with 1e-5 kg parcels
/// (perf, 2 s from the column-primed start).
pub const SEEN_WIND_SUBSAMPLE: u64 = 8;

/// Reused buffers of [`SeenScratch::winds`].
#[derive(Debug, Clone, Default)]
struct SeenScratch {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    m: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    w: Vec<f64>,
    mean: Vec<f64>,
}

impl SeenScratch {
    /// Σ m u_air(x_p) and Σ m ⟨u⟩(z_p) over the parcels below `top` (one in
    /// [`SEEN_WIND_SUBSAMPLE`] of them): the air the grains sample, against
    /// the plane mean at their heights.
    fn winds<F: Flow>(&mut self, flow: &F, p: &crate::grains::Parcels, top: f64) -> (f64, f64) {
        for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.m] {
            v.clear();
        }
        for i in 0..p.len() {
            // A fixed share of the parcels, chosen by id (the same whatever
            // their order or rank): sampling every parcel at every sample
            // cost a tenth of a light-parcel LES step.
            if p.z[i] < top && p.id[i].is_multiple_of(SEEN_WIND_SUBSAMPLE) {
                self.x.push(p.x[i]);
                self.y.push(p.y[i]);
                self.z.push(p.z[i]);
                self.m.push(p.mass(i));
            }
        }
        let n = self.x.len();
        for v in [&mut self.u, &mut self.v, &mut self.w, &mut self.mean] {
            v.resize(n, 0.0);
        }
        flow.sample_velocity(
            &self.x,
            &self.y,
            &self.z,
            &mut self.u,
            &mut self.v,
            &mut self.w,
        );
        flow.mean_wind(&self.z, &mut self.mean);
        let mut seen = CompensatedSum::default();
        let mut mean = CompensatedSum::default();
        for i in 0..n {
            seen.add(self.m[i] * self.u[i]);
            mean.add(self.m[i] * self.mean[i]);
        }
        (seen.value(), mean.value())
    }
}

/// Blocks per averaging window.
pub const BLOCKS_PER_WINDOW: usize = 10;
/// Windows over which the steady test fits its drift.
pub const STEADY_WINDOWS: usize = 2;
/// Ring of blocks: the steady test's span plus the block being filled.
const RING: usize = STEADY_WINDOWS * BLOCKS_PER_WINDOW + 1;

/// The statistics observer: samples the run on a fixed interval, keeps the
/// time series, and averages over the last window in blocks.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Statistics {
    sample_interval: f64,
    block_length: f64,
    flux_top: f64,
    layer_thickness: f64,
    layers: usize,
    tolerance: f64,
    /// Imposed kinematic stress u*² [m² s⁻²] and air density [kg m⁻³], for the
    /// momentum-balance part of the steady test.
    imposed_stress: f64,
    air_density: f64,
    /// Whether the flow feels the grains (two-way): only then must the bed
    /// momentum balance close in steady state.
    pub check_momentum_balance: bool,
    /// Bed area L_x L_y [m²].
    area: f64,
    /// Reference height z_r of the log-law friction velocity and z₀ [m].
    pub log_law_height: f64,
    z0: f64,
    pub series: Vec<Sample>,
    blocks: Vec<Block>,
    /// Index of the block being filled (ring buffer) and blocks completed.
    current: usize,
    completed: usize,
    block_start: f64,
    next_sample: f64,
    last_sample_time: f64,
    last_totals: [f64; 5],
    layer_centres: Vec<f64>,
    wind_scratch: Vec<f64>,
    /// Positions and winds of the grains below H_Q at a sample (scratch).
    #[serde(skip)]
    seen_scratch: SeenScratch,
    /// This rank's sums of a sample on a split flow, before the reduction.
    #[serde(skip)]
    rank_block: Block,
    wind_before: Vec<f64>,
    /// Time since erosion when the window was first found steady.
    pub steady_since: Option<f64>,
    /// First sample of (mass aloft, Q, u*,s): blocks sum deviations from it, so
    /// variances do not suffer cancellation.
    shift: Option<[f64; 3]>,
    /// The scene's slowest adjustment time T_a [s] ([`adjustment_time`]): the
    /// steady test extrapolates a drift over it. (0 in checkpoints written
    /// before it existed: the drift over the window span alone.)
    #[serde(default)]
    adjustment_time: f64,
    /// `run.averaging = "record"`: the steady test and the final means are
    /// the record's ([`Statistics::record`]). (False in checkpoints written
    /// before it existed.)
    #[serde(default)]
    record_averaging: bool,
}

/// The slowest adjustment time of a scene [s]: for grains carried in
/// suspension (Rouse number w_s/(κu*) of the mean grain below 1, the rule of
/// `flow.model = "auto"`), the e-folding time over which the suspended load
/// fills the domain, taken as [`SUSPENSION_FILLING`] turbulent mixing times
/// L_z/(κu*); else 0 (saltation settles within a few hops, well inside two
/// windows). For an exponential approach the rise still to come is the drift
/// rate times this time, so the steady test bounds that rise.
pub fn adjustment_time(scene: &crate::scene::Scene) -> f64 {
    if crate::grains::carried_in_suspension(scene) {
        SUSPENSION_FILLING * scene.domain.lz / (crate::flow::KARMAN * scene.forcing.u_star)
    } else {
        0.0
    }
}

/// The suspended load's e-folding time in mixing times L_z/(κu*). Measured on
/// 100 µm grains at u* = 0.8 m s⁻¹ in the default column (Rouse number 0.73,
/// L_z/(κu*) = 19.5 s; `saltation run --set bed.mean_diameter=100e-6 --set
/// forcing.u_star=0.8 --set run.duration=120 --set run.stop_when_steady=false`):
/// Q is flat within 1 % from 10 s, while the mass aloft (28 % of it above the
/// flux top) rises by 15 % from 20 s to 110 s, its 10 s increments shrinking
/// by 0.85 each: an e-folding time of about 60 s, 3.1 mixing times.
pub const SUSPENSION_FILLING: f64 = 3.0;

impl Statistics {
    /// Statistics of `scene`, with the log-law friction velocity taken at
    /// `log_law_height` [m]; `two_way`: the flow feels the grains, so the
    /// steady test also requires the bed momentum balance to close.
    pub fn new(scene: &crate::scene::Scene, log_law_height: f64, two_way: bool) -> Statistics {
        let o = &scene.output;
        let layers = (o.profile_top / o.layer_thickness).round().max(1.0) as usize;
        let layer_thickness = o.profile_top / layers as f64;
        let layer_centres: Vec<f64> = (0..layers)
            .map(|k| (k as f64 + 0.5) * layer_thickness)
            .collect();
        Statistics {
            sample_interval: o.sample_interval,
            block_length: scene.run.window / BLOCKS_PER_WINDOW as f64,
            flux_top: o.flux_top,
            layer_thickness,
            layers,
            tolerance: scene.run.steady_tolerance,
            imposed_stress: scene.forcing.u_star.powi(2),
            air_density: scene.fluid.density,
            check_momentum_balance: two_way,
            area: scene.domain.lx * scene.domain.ly,
            log_law_height,
            z0: scene.bed.roughness_length,
            series: Vec::new(),
            blocks: (0..RING).map(|_| Block::new(layers)).collect(),
            current: 0,
            completed: 0,
            block_start: 0.0,
            next_sample: 0.0,
            last_sample_time: 0.0,
            last_totals: [0.0; 5],
            wind_scratch: vec![0.0; layers],
            seen_scratch: SeenScratch::default(),
            rank_block: Block::default(),
            wind_before: vec![0.0; layers],
            layer_centres,
            steady_since: None,
            shift: None,
            adjustment_time: adjustment_time(scene),
            record_averaging: scene.run.averaging == crate::scene::Averaging::Record,
        }
    }

    /// Heights of the layer centres [m].
    pub fn layer_centres(&self) -> &[f64] {
        &self.layer_centres
    }

    /// Record the wind profile just before the bed becomes erodible.
    pub fn record_wind_before<F: Flow>(&mut self, flow: &F) {
        flow.mean_wind_profile(&self.layer_centres, &mut self.wind_before);
    }

    /// Whether a full window of blocks has been completed.
    pub fn window_complete(&self) -> bool {
        self.completed >= BLOCKS_PER_WINDOW
    }

    /// Time after erosion at which the window of [`Statistics::window`]
    /// begins [s]: its oldest completed block's start.
    pub fn window_start(&self) -> f64 {
        let blocks = self.completed.min(BLOCKS_PER_WINDOW);
        self.block_start - blocks as f64 * self.block_length
    }

    /// Number of blocks completed since erosion began.
    pub fn blocks_completed(&self) -> usize {
        self.completed
    }

    fn totals<F: Flow>(sim: &StepView<F>) -> [f64; 5] {
        let t = sim.tally;
        [
            t.entrained_mass.value(),
            t.splashed_mass.value(),
            t.deposited_mass.value(),
            sim.exited_mass,
            t.impact_momentum_x.value() - t.launch_momentum_x.value(),
        ]
    }

    fn take_sample<F: Flow>(&mut self, sim: &StepView<F>, t: f64) {
        let area = sim.flow.domain().bed_area();
        let p = sim.parcels;
        let split = sim.flow.ranks().is_some();
        let (mut seen, mut at_grains) = self.seen_scratch.winds(sim.flow, p, self.flux_top);
        let mut q = CompensatedSum::default();
        let mut q_total = CompensatedSum::default();
        let mut mass_above = CompensatedSum::default();
        // On a split flow this rank's parcels are summed apart and the sums
        // then reduced over the ranks in rank order, so that every rank
        // holds the same statistics (and takes the same steady verdict).
        if split {
            self.rank_block = Block::new(self.layers);
        }
        let block = if split {
            &mut self.rank_block
        } else {
            &mut self.blocks[self.current]
        };
        for i in 0..p.len() {
            let m = p.mass(i);
            let z = p.z[i];
            q_total.add(m * p.u[i]);
            if z < self.flux_top {
                q.add(m * p.u[i]);
            } else {
                mass_above.add(m);
            }
            let k = (z / self.layer_thickness) as usize;
            if k < self.layers {
                block.layer_mass[k] += m;
                block.layer_momentum[k] += m * p.u[i];
            }
            if z < 0.01 {
                block.near_bed_mass += m;
                block.near_bed_momentum += m * p.u[i];
            }
        }
        let mut totals = Self::totals(sim);
        let (mut q, mut q_total, mut mass_above) = (q.value(), q_total.value(), mass_above.value());
        let (mut mass_aloft, mut parcels) = (p.total_mass(), p.len());
        if split {
            let b = &self.rank_block;
            let mut sums: Vec<f64> = [
                q,
                q_total,
                mass_above,
                mass_aloft,
                parcels as f64,
                seen,
                at_grains,
                b.near_bed_mass,
                b.near_bed_momentum,
            ]
            .into_iter()
            .chain(totals)
            .chain(b.layer_mass.iter().copied())
            .chain(b.layer_momentum.iter().copied())
            .collect();
            sim.flow.sum_over_ranks(&mut sums);
            let (head, layers) = sums.split_at(9 + totals.len());
            [q, q_total, mass_above, mass_aloft] = [head[0], head[1], head[2], head[3]];
            parcels = head[4] as usize;
            (seen, at_grains) = (head[5], head[6]);
            totals.copy_from_slice(&head[9..]);
            let block = &mut self.blocks[self.current];
            block.near_bed_mass += head[7];
            block.near_bed_momentum += head[8];
            let (mass, momentum) = layers.split_at(self.layers);
            for k in 0..self.layers {
                block.layer_mass[k] += mass[k];
                block.layer_momentum[k] += momentum[k];
            }
        }
        let block = &mut self.blocks[self.current];
        sim.flow
            .mean_wind_profile(&self.layer_centres, &mut self.wind_scratch);
        for (acc, w) in block.layer_wind.iter_mut().zip(&self.wind_scratch) {
            *acc += w;
        }
        let mut u_ref = [0.0];
        sim.flow
            .mean_wind_profile(&[self.log_law_height], &mut u_ref);
        let u_star_log = crate::flow::KARMAN * u_ref[0] / (self.log_law_height / self.z0).ln();
        let span = (t - self.last_sample_time).max(f64::MIN_POSITIVE);
        let rate = |k: usize| (totals[k] - self.last_totals[k]) / (area * span);
        let sample = Sample {
            time: t,
            mass_aloft: mass_aloft / area,
            q_integrated: q / area,
            q_total: q_total / area,
            mass_above_flux_top: mass_above / area,
            u_star_s: sim.flow.mean_surface_friction_velocity(),
            u_star_log,
            entrainment_flux: rate(0),
            splash_flux: rate(1),
            deposition_flux: rate(2),
            exit_flux: rate(3),
            grain_stress: rate(4),
            parcels,
            seen_wind_ratio: (at_grains > 0.0).then(|| seen / at_grains),
        };
        let [m0, q0, u0] =
            *self
                .shift
                .get_or_insert([sample.mass_aloft, sample.q_integrated, sample.u_star_s]);
        let (dm, dq, du) = (
            sample.mass_aloft - m0,
            sample.q_integrated - q0,
            sample.u_star_s - u0,
        );
        block.samples += 1.0;
        block.mass += dm;
        block.mass2 += dm * dm;
        block.q += dq;
        block.q2 += dq * dq;
        block.us += du;
        block.us2 += du * du;
        // Shifted by u*,s's origin too: u*,log is of the same size.
        let dl = sample.u_star_log - u0;
        block.ul += dl;
        block.ul2 += dl * dl;
        block.grain_stress += sample.grain_stress;
        block.parcels += sample.parcels as f64;
        block.q_total += sample.q_total;
        block.mass_above += sample.mass_above_flux_top;
        block.seen_wind += seen;
        block.mean_wind_at_grains += at_grains;
        self.series.push(sample);
        self.last_totals = totals;
        self.last_sample_time = t;
    }

    /// The completed blocks of the last window, oldest first.
    fn window_blocks(&self) -> impl Iterator<Item = &Block> {
        (RING - BLOCKS_PER_WINDOW..RING).map(move |k| &self.blocks[(self.current + k) % RING])
    }

    /// The completed blocks the steady test fits, oldest first.
    fn trend_blocks(&self) -> impl Iterator<Item = &Block> {
        (1..RING).map(move |k| &self.blocks[(self.current + k) % RING])
    }

    /// The steady test, on the block means of mass aloft, Q and u*,s over the
    /// last [`STEADY_WINDOWS`] windows: the linear drift fitted over that span,
    /// plus one standard error of it, must be within tolerance × the mean
    /// (see [`drift_is_within`]). A straight-line fit sees a
    /// slow drift that a comparison of window halves halves, and the longer
    /// span sees drifts slower than one window.
    fn window_is_flat(&self) -> bool {
        let [m0, q0, u0] = self.shift.unwrap_or([0.0; 3]);
        let means: Vec<[f64; 3]> = self
            .trend_blocks()
            .map(|b| {
                let n = b.samples.max(1.0);
                [m0 + b.mass / n, q0 + b.q / n, u0 + b.us / n]
            })
            .collect();
        let horizon = self.adjustment_time / self.block_length;
        (0..3).all(|c| {
            let series: Vec<f64> = means.iter().map(|m| m[c]).collect();
            drift_is_within_over(&series, self.tolerance, horizon)
        })
    }

    /// The statistics of the record so far, thinned to
    /// [`record::RECORD_SPACING`], over its longest steady tail
    /// ([`record::record_window`] from [`record::WindowStart::Equilibrated`]);
    /// `None` while it holds too few samples.
    pub fn record(&self) -> Option<record::RecordWindow> {
        let kept = record::thinned(&self.series, record::RECORD_SPACING);
        let test = record::SteadyTest {
            air_density: self.air_density,
            u_star: self.imposed_stress.sqrt(),
            tolerance: self.tolerance,
            two_way: self.check_momentum_balance,
            min_span: (STEADY_WINDOWS * BLOCKS_PER_WINDOW) as f64 * self.block_length,
        };
        record::record_window(&kept, record::WindowStart::Equilibrated, &test).ok()
    }

    /// Whether the run is steady: with `run.averaging = "window"` (false
    /// before [`STEADY_WINDOWS`] windows exist) the drift test of the blocks
    /// and the momentum balance; with `"record"` the record's steady tail
    /// ([`Statistics::record`]).
    pub fn is_steady(&self) -> bool {
        if self.record_averaging {
            return self.record().is_some_and(|w| w.steady);
        }
        self.completed >= STEADY_WINDOWS * BLOCKS_PER_WINDOW
            && self.window_is_flat()
            && (!self.check_momentum_balance || self.momentum_balance_closes())
    }

    /// Steady saltation carries the imposed stress to the bed, partly by the air
    /// and partly by the grains: ρ⟨u*,s²⟩ + ⟨τ_grains⟩ = ρu*² within the
    /// tolerance over the window. A column or LES whose air far above the bed is
    /// still decelerating fails this even while Q and mass aloft look flat.
    fn momentum_balance_closes(&self) -> bool {
        let (mut n, mut us, mut us2, mut tau) = (0.0, 0.0, 0.0, 0.0);
        for b in self.window_blocks() {
            n += b.samples;
            us += b.us;
            us2 += b.us2;
            tau += b.grain_stress;
        }
        if n <= 0.0 {
            return false;
        }
        let u0 = self.shift.map_or(0.0, |s| s[2]);
        // ⟨u*²⟩ from the shifted sums: ⟨(u0 + δ)²⟩ = u0² + 2 u0⟨δ⟩ + ⟨δ²⟩.
        let mean_us2 = u0 * u0 + 2.0 * u0 * us / n + us2 / n;
        let carried = self.air_density * mean_us2 + tau / n;
        let imposed = self.air_density * self.imposed_stress;
        (carried - imposed).abs() <= self.tolerance * imposed
    }

    /// Averages over the last full window (or what exists of it).
    pub fn window(&self) -> WindowStats {
        let mut acc = Block::new(self.layers);
        for b in self.window_blocks() {
            acc.samples += b.samples;
            acc.mass += b.mass;
            acc.mass2 += b.mass2;
            acc.q += b.q;
            acc.q2 += b.q2;
            acc.us += b.us;
            acc.us2 += b.us2;
            acc.ul += b.ul;
            acc.ul2 += b.ul2;
            acc.q_total += b.q_total;
            acc.mass_above += b.mass_above;
            acc.grain_stress += b.grain_stress;
            acc.parcels += b.parcels;
            acc.near_bed_mass += b.near_bed_mass;
            acc.near_bed_momentum += b.near_bed_momentum;
            acc.seen_wind += b.seen_wind;
            acc.mean_wind_at_grains += b.mean_wind_at_grains;
            for k in 0..self.layers {
                acc.layer_mass[k] += b.layer_mass[k];
                acc.layer_momentum[k] += b.layer_momentum[k];
                acc.layer_wind[k] += b.layer_wind[k];
            }
        }
        let n = acc.samples.max(1.0);
        let dz = self.layer_thickness;
        let volume = self.area * dz;
        let profiles = Profiles {
            z: self.layer_centres.clone(),
            dz: vec![dz; self.layers],
            concentration: acc.layer_mass.iter().map(|m| m / n / volume).collect(),
            particle_velocity: acc
                .layer_mass
                .iter()
                .zip(&acc.layer_momentum)
                .map(|(m, p)| if *m > 0.0 { p / m } else { 0.0 })
                .collect(),
            mass_flux: acc.layer_momentum.iter().map(|p| p / n / volume).collect(),
            wind_before: self.wind_before.clone(),
            wind_during: acc.layer_wind.iter().map(|w| w / n).collect(),
        };
        let [m0, q0, u0] = self.shift.unwrap_or([0.0; 3]);
        let shifted = |sum: f64, sum2: f64, origin: f64| {
            let ms = mean_sd(sum, sum2, acc.samples);
            let mean = origin + ms.mean;
            // The shifted sums round by about n ε |origin|: a mean within that
            // bound is zero (a window of zeros after a start that was not,
            // e.g. a seeded run whose grains died out, would else give Q =
            // −9e-19).
            let round_off = 4.0 * acc.samples * f64::EPSILON * origin.abs();
            MeanSd {
                mean: if mean.abs() <= round_off { 0.0 } else { mean },
                sd: ms.sd,
            }
        };
        let block_means = |sum: fn(&Block) -> f64, origin: f64| -> Vec<f64> {
            self.window_blocks()
                .filter(|b| b.samples > 0.0)
                .map(|b| origin + sum(b) / b.samples)
                .collect()
        };
        let q = shifted(acc.q, acc.q2, q0);
        let u_star_s = shifted(acc.us, acc.us2, u0);
        WindowStats {
            q_se: batch_mean_standard_error(&block_means(|b| b.q, q0)).unwrap_or(q.sd),
            u_star_s_se: batch_mean_standard_error(&block_means(|b| b.us, u0))
                .unwrap_or(u_star_s.sd),
            q,
            u_star_s,
            u_star_log: shifted(acc.ul, acc.ul2, u0),
            mass_aloft: shifted(acc.mass, acc.mass2, m0),
            grain_stress: acc.grain_stress / n,
            parcels: acc.parcels / n,
            q_total: acc.q_total / n,
            mass_above_flux_top: acc.mass_above / n,
            near_bed_speed: if acc.near_bed_mass > 0.0 {
                acc.near_bed_momentum / acc.near_bed_mass
            } else {
                0.0
            },
            seen_wind_ratio: (acc.mean_wind_at_grains > 0.0)
                .then(|| acc.seen_wind / acc.mean_wind_at_grains),
            steady: self.is_steady(),
            profiles,
        }
    }
}

impl<F: Flow> Observer<F> for Statistics {
    fn observe(&mut self, sim: &StepView<F>) {
        let t = sim.time_since_erosion;
        // Half a step of slack: boundaries fall on steps despite rounding of t.
        let slack = 0.5 * sim.last_dt;
        if t + slack < 0.0 {
            return;
        }
        if t + slack >= self.next_sample {
            self.take_sample(sim, t);
            self.next_sample += self.sample_interval;
        }
        if t + slack >= self.block_start + self.block_length {
            self.completed += 1;
            self.block_start += self.block_length;
            self.current = (self.current + 1) % RING;
            self.blocks[self.current].clear();
            if self.steady_since.is_none() && self.is_steady() {
                self.steady_since = Some(t);
            }
        }
    }
}

/// Whether equally spaced block means `y` are free of drift: the ordinary
/// least-squares line through them changes by D over the span, with standard
/// error s_D from the residuals (n − 2 degrees of freedom); the series passes
/// when |D| + s_D ≤ tolerance × |mean|, i.e. when the drift is below the
/// tolerance with about 84 % one-sided confidence. Noise does not excuse a
/// drift: a series too noisy for its tolerance is never called steady (the
/// window must grow or the tolerance loosen), and a drift of more than the
/// tolerance fails however noisy. Block means longer than the correlation
/// time are nearly independent, so s_D is honest. Fewer than three blocks
/// never pass.
pub fn drift_is_within(y: &[f64], tolerance: f64) -> bool {
    drift_is_within_over(y, tolerance, 0.0)
}

/// [`drift_is_within`] with the drift and its standard error extrapolated
/// over `horizon` block spacings when that is longer than the span: a drift
/// too slow to show within the windows still fails when it would exceed the
/// tolerance over the scene's slowest adjustment time ([`adjustment_time`]).
pub fn drift_is_within_over(y: &[f64], tolerance: f64, horizon: f64) -> bool {
    let n = y.len();
    if n < 3 || y.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let nf = n as f64;
    let t_mean = 0.5 * (nf - 1.0);
    let y_mean = y.iter().sum::<f64>() / nf;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in y.iter().enumerate() {
        let dt = i as f64 - t_mean;
        sxy += dt * (v - y_mean);
        sxx += dt * dt;
    }
    let slope = sxy / sxx;
    let rss: f64 = y
        .iter()
        .enumerate()
        .map(|(i, v)| (v - y_mean - slope * (i as f64 - t_mean)).powi(2))
        .sum();
    let se_slope = (rss / (nf - 2.0) / sxx).sqrt();
    // Drift and its standard error over the span (n − 1 block spacings), or
    // over the horizon when that is longer.
    let span = (nf - 1.0).max(horizon);
    (slope * span).abs() + se_slope * span <= tolerance * y_mean.abs()
}

/// The standard error of a window mean from the means of its equal blocks
/// (batch means; Flyvbjerg & Petersen 1989): the sample standard deviation of
/// the block means over √(number of blocks). Unlike the spread of the
/// samples, it is the uncertainty of the mean; it is unbiased while the series
/// decorrelates within a block, and too small where it stays correlated over
/// several blocks (a slow swing, like the LES's on the laptop grid). `None`
/// with fewer than two blocks.
pub fn batch_mean_standard_error(block_means: &[f64]) -> Option<f64> {
    let n = block_means.len();
    if n < 2 {
        return None;
    }
    let nf = n as f64;
    let mean = block_means.iter().sum::<f64>() / nf;
    let var = block_means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (nf - 1.0);
    Some((var / nf).sqrt())
}

/// Heights below which `fraction` of the integrated profile lies, by linear
/// interpolation of the cumulative sum (e.g. the saltation heights z₅₀, z₉₅ of q).
pub fn height_below(z_top_edges: &[f64], values_times_dz: &[f64], fraction: f64) -> f64 {
    let total: f64 = values_times_dz.iter().sum();
    if total <= 0.0 {
        return 0.0;
    }
    let target = fraction * total;
    let mut cum = 0.0;
    let mut bottom = 0.0;
    for (top, v) in z_top_edges.iter().zip(values_times_dz) {
        if cum + v >= target {
            let f = if *v > 0.0 { (target - cum) / v } else { 0.0 };
            return bottom + f * (top - bottom);
        }
        cum += v;
        bottom = *top;
    }
    bottom
}

#[cfg(test)]
mod tests {
    use super::{
        adjustment_time, batch_mean_standard_error, drift_is_within, drift_is_within_over,
        SUSPENSION_FILLING,
    };
    use rand::{Rng, SeedableRng};
    use rand_distr::StandardNormal;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn series(n: usize, drift: f64, noise: f64, seed: u64) -> Vec<f64> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        (0..n)
            .map(|i| {
                let t = i as f64 / (n - 1) as f64;
                let e: f64 = rng.sample(StandardNormal);
                1.0 + drift * t + noise * e
            })
            .collect()
    }

    #[test]
    fn a_stationary_noisy_series_is_steady() {
        // 2 % block noise, no drift: the drift's standard error over 20 blocks
        // is 1.5 %, so nearly every realisation passes a 5 % tolerance…
        let passed = (0..200)
            .filter(|&s| drift_is_within(&series(20, 0.0, 0.02, s), 0.05))
            .count();
        assert!(passed >= 190, "{passed} of 200 stationary series passed");
        // …while noise too large for the tolerance (5 %) never earns the verdict
        // by accident more often than a drift within 0.35 standard errors would.
        let passed = (0..200)
            .filter(|&s| drift_is_within(&series(20, 0.0, 0.05, s), 0.05))
            .count();
        assert!(passed < 80, "{passed} of 200 too-noisy series passed");
    }

    #[test]
    fn a_slow_drift_that_noise_would_hide_is_not_steady() {
        // The column's 100 um grains at u* = 0.8: mass aloft rising 9 % over
        // the two windows with 2.5 % block noise, 5 % tolerance.
        let failed = (0..200)
            .filter(|&s| !drift_is_within(&series(20, 0.09, 0.025, s), 0.05))
            .count();
        assert!(failed >= 195, "{failed} of 200 drifting series refused");
    }

    #[test]
    fn a_drifting_series_is_not_steady() {
        // The LES spin-up's kind of drift: mass aloft falling 0.5 % a second,
        // 10 % per 20 s window, 20 % over the two-window span, with 2 % block
        // noise. The earlier test (halves of one window, 5 % apart) let
        // it through at a 5 % tolerance.
        let failed = (0..200)
            .filter(|&s| !drift_is_within(&series(20, -0.2, 0.02, s), 0.05))
            .count();
        assert_eq!(failed, 200);
        // A drift of exactly the tolerance, without noise, is at the edge.
        let edge: Vec<f64> = (0..20).map(|i| 1.0 + 0.049 * i as f64 / 19.0).collect();
        assert!(drift_is_within(&edge, 0.05));
        let over: Vec<f64> = (0..20).map(|i| 1.0 + 0.06 * i as f64 / 19.0).collect();
        assert!(!drift_is_within(&over, 0.05));
    }

    #[test]
    fn a_drift_too_slow_for_the_windows_fails_over_the_adjustment_time() {
        // A noiseless rise of 3 % over the 20 blocks of two windows passes a
        // 5 % tolerance over the span, but extrapolated over an adjustment
        // time of 40 block spacings it is a 6 % rise still to come.
        let slow: Vec<f64> = (0..20).map(|i| 1.0 + 0.03 * i as f64 / 19.0).collect();
        assert!(drift_is_within(&slow, 0.05));
        assert!(drift_is_within_over(&slow, 0.05, 19.0));
        assert!(!drift_is_within_over(&slow, 0.05, 40.0));
        // A flat series passes over any horizon.
        assert!(drift_is_within_over(&[1.0; 20], 0.05, 1e6));
    }

    #[test]
    fn only_suspended_grains_have_a_long_adjustment_time() {
        let scene = |o: &[&str]| {
            crate::scene::Scene::default()
                .with_overrides(&o.iter().map(|s| s.to_string()).collect::<Vec<_>>())
                .unwrap()
        };
        // 200 µm at u* = 0.4: w_s = 0.68 m s-1 > κu* = 0.16, saltation.
        assert_eq!(adjustment_time(&scene(&[])), 0.0);
        // 100 µm at u* = 0.8: w_s = 0.24 m s-1 < κu* = 0.33, suspension.
        let t = adjustment_time(&scene(&["bed.mean_diameter=100e-6", "forcing.u_star=0.8"]));
        approx::assert_relative_eq!(
            t,
            SUSPENSION_FILLING * 6.4 / (crate::flow::KARMAN * 0.8),
            max_relative = 1e-12
        );
    }

    #[test]
    fn too_short_or_non_finite_series_are_not_steady() {
        assert!(!drift_is_within(&[1.0, 1.0], 0.05));
        assert!(!drift_is_within(&[1.0, f64::NAN, 1.0, 1.0], 0.05));
    }

    /// Batch means: exact on a small case, and for uncorrelated samples its
    /// square is an unbiased estimate of σ²/n: over 400 series of 10 blocks
    /// of 50 unit-variance samples, the mean of SE² is 1/500 within 8 % (its
    /// relative standard error is √(2/9)/√400 = 2.4 %).
    #[test]
    fn batch_means_estimate_the_standard_error_of_a_mean() {
        let se = batch_mean_standard_error(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert!((se - (5.0f64 / 3.0 / 4.0).sqrt()).abs() < 1e-15);
        assert_eq!(batch_mean_standard_error(&[1.0]), None);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let (blocks, per_block, series) = (10, 50, 400);
        let mut mean_se2 = 0.0;
        for _ in 0..series {
            let means: Vec<f64> = (0..blocks)
                .map(|_| {
                    (0..per_block)
                        .map(|_| rng.sample::<f64, _>(StandardNormal))
                        .sum::<f64>()
                        / per_block as f64
                })
                .collect();
            mean_se2 += batch_mean_standard_error(&means).unwrap().powi(2) / series as f64;
        }
        let want = 1.0 / (blocks * per_block) as f64;
        assert!((mean_se2 / want - 1.0).abs() < 0.08, "{mean_se2} vs {want}");
    }
}
