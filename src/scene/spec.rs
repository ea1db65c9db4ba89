//! The table of every scene key: its default, unit, accepted range and meaning.
//!
//! This table is the single source of truth for defaults, for validation of
//! ranges and for the documented default scene that `saltation scene` prints.
//! The typed [`super::Scene`] is deserialised from a TOML tree built from it, so
//! a key cannot have a default in one place and a range in another.

/// Default value of a key, in the TOML type the key must have.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DefaultValue {
    Float(f64),
    Int(i64),
    Bool(bool),
    Str(&'static str),
}

/// What a key accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Accept {
    /// A finite number in a range; `open_*` excludes the bound.
    Range {
        min: f64,
        max: f64,
        open_min: bool,
        open_max: bool,
    },
    /// One of these strings.
    Choice(&'static [&'static str]),
    /// true or false.
    Flag,
    /// Any non-empty string (file paths and the like); the doc says what it means.
    Text,
}

/// One key of a scene.
#[derive(Debug, Clone, Copy)]
pub struct KeySpec {
    /// `section.key`.
    pub path: &'static str,
    pub default: DefaultValue,
    /// SI unit, `-` for dimensionless.
    pub unit: &'static str,
    pub accept: Accept,
    pub doc: &'static str,
}

const fn closed(min: f64, max: f64) -> Accept {
    Accept::Range {
        min,
        max,
        open_min: false,
        open_max: false,
    }
}

const fn positive(max: f64) -> Accept {
    Accept::Range {
        min: 0.0,
        max,
        open_min: true,
        open_max: false,
    }
}

use Accept::{Choice, Flag, Text};
use DefaultValue::{Bool, Float, Int, Str};

macro_rules! key {
    ($path:expr, $default:expr, $unit:expr, $accept:expr, $doc:expr) => {
        KeySpec {
            path: $path,
            default: $default,
            unit: $unit,
            accept: $accept,
            doc: $doc,
        }
    };
}

/// Every section, in the order `saltation scene` prints them, with its meaning.
pub const SECTIONS: &[(&str, &str)] = &[
    ("flow", "Which wind the grains see."),
    ("forcing", "What drives the wind."),
    ("fluid", "Properties of the air."),
    (
        "bed",
        "The erodible snow bed (docs/model.md §2.1: grain sizes, thresholds, cohesion).",
    ),
    (
        "entrainment",
        "Aerodynamic entrainment: grains lifted by the wind alone.",
    ),
    ("rebound", "Rebound of impacting grains."),
    (
        "splash",
        "Splash: grains ejected by impacts (Comola & Lehning 2017).",
    ),
    ("domain", "Extent of the simulated box."),
    ("column", "The column model's vertical grid and closure."),
    ("les", "The 3-D LES grid and closure."),
    ("numerics", "Time stepping, parcels and the random seed."),
    (
        "run",
        "Run control: spin-up, duration, averaging, stop rule.",
    ),
    ("output", "Statistics layers and sampling."),
];

/// Every key of a scene.
pub const KEYS: &[KeySpec] = &[
    // flow
    key!(
        "flow.model",
        Str("column"),
        "-",
        Choice(&["prescribed", "column", "les", "auto"]),
        "prescribed: fixed log-law wind, one-way (tests); column: horizontally averaged mixing-length wind; les: 3-D large-eddy simulation; auto: column, unless mean grains are carried in suspension (Rouse number w_s/(kappa u*) < 1), then les"
    ),
    key!(
        "flow.turbulence",
        Str("auto"),
        "-",
        Choice(&["off", "on", "auto"]),
        "stochastic (Ornstein-Uhlenbeck) velocity fluctuations seen by grains in the column model (in the LES their sub-grid part, with les.grain_subgrid_turbulence); auto: on when grains are light enough to feel them"
    ),
    key!(
        "flow.turbulence_intensity",
        Float(1.0),
        "-",
        closed(0.0, 2.0),
        "factor on the standard deviations of those fluctuations (sigma_u, sigma_v, sigma_w = 2.5, 1.9, 1.4 u*,loc of the neutral surface layer times it): 1 is the surface layer's, 0 the same as flow.turbulence = off; a column parameter to calibrate against the LES, which resolves the turbulence"
    ),
    key!(
        "flow.turbulence_vertical_share",
        Float(1.0),
        "-",
        closed(0.0, 2.0),
        "a further factor on sigma_w alone (the vertical fluctuation's standard deviation is 1.4 u*,loc times flow.turbulence_intensity times it): 1 keeps the surface layer's anisotropy; below 1 the grains see less vertical turbulence than horizontal, as the LES's do near the bed, where its w falls linearly to zero below the first w-face (README, What the LES's grains see); a column parameter to calibrate against the LES"
    ),
    key!(
        "flow.turbulence_time_scale",
        Float(1.0),
        "-",
        positive(10.0),
        "a factor on the Lagrangian time scale of those fluctuations (T_L = kappa z u*,loc / sigma_w^2 times it, before the crossing-trajectory shortening), for the column's grains and the LES's sub-grid velocity alike: 1 is 0.29 z / sigma_w, and 1.75 the 0.5 z / sigma_w of Hanna (1982) for the neutral surface layer (docs/model.md 2.7); the grains' hop heights and Q grow with it (README, How long the grains see an eddy)"
    ),
    // forcing
    key!(
        "forcing.u_star",
        Float(0.4),
        "m s-1",
        positive(5.0),
        "imposed friction velocity u*: the pressure gradient is rho u*^2 / lz"
    ),
    key!(
        "forcing.seed_u_star",
        Float(0.0),
        "m s-1",
        closed(0.0, 5.0),
        "0: erosion starts from a bed at rest; > 0: it starts from the steady grains aloft of the column model at this u* (above the fluid threshold), so a run at a u* below the fluid threshold shows whether saltation, once started, sustains itself (the impact threshold)"
    ),
    // fluid
    key!(
        "fluid.density",
        Float(1.34),
        "kg m-3",
        positive(10.0),
        "air density rho_f"
    ),
    key!(
        "fluid.kinematic_viscosity",
        Float(1.24e-5),
        "m2 s-1",
        positive(1e-3),
        "air kinematic viscosity nu_f"
    ),
    key!(
        "fluid.gravity",
        Float(9.81),
        "m s-2",
        positive(100.0),
        "gravitational acceleration g"
    ),
    // bed
    key!(
        "bed.material",
        Str("snow"),
        "-",
        Choice(&["snow", "sand"]),
        "the bed material: naming it sets its defaults for bed.grain_density, bed.mean_diameter, bed.roughness_length, fluid.density, fluid.kinematic_viscosity, rebound.max_probability, output.flux_top and output.profile_top (sand: quartz, 250 um, air at 20 C, P_m 0.95, tops at 1 m; docs/model.md 1), which the file and --set still override"
    ),
    key!(
        "bed.grain_density",
        Float(918.4),
        "kg m-3",
        positive(1.0e4),
        "particle (ice) density rho_p"
    ),
    key!(
        "bed.mean_diameter",
        Float(200e-6),
        "m",
        positive(0.01),
        "mean grain diameter <d> (arithmetic mean of d)"
    ),
    key!(
        "bed.diameter_sd",
        Float(0.0),
        "m",
        closed(0.0, 0.01),
        "standard deviation of d (0: uniform bed; > 0: lognormal bed truncated below min_diameter); at most 1.5 mean_diameter (snow beds reach about 1; wider lognormal beds carry most of their mass in grains above 10 mean_diameter)"
    ),
    key!(
        "bed.min_diameter",
        Float(50e-6),
        "m",
        positive(0.01),
        "smallest grain drawn from a lognormal bed d_min (must be below mean_diameter)"
    ),
    key!(
        "bed.roughness_length",
        Float(1e-5),
        "m",
        positive(0.01),
        "aerodynamic roughness length z0 of the bed"
    ),
    key!(
        "bed.threshold_coefficient",
        Float(0.1),
        "-",
        positive(1.0),
        "fluid-threshold coefficient A: tau_ft = A^2 (rho_p - rho_f) g <d>"
    ),
    key!(
        "bed.cohesion_energy",
        Float(0.0),
        "J",
        closed(0.0, 1e-6),
        "cohesive bond energy phi to break per ejected grain (0: loose snow)"
    ),
    // entrainment
    key!(
        "entrainment.coefficient",
        Float(1.5),
        "m2 N-1 s-1",
        closed(0.0, 1e3),
        "aerodynamic entrainment coefficient C_ae: N_ae = C_ae/(8 pi <d>^2) (tau_s - tau_ft)"
    ),
    key!(
        "entrainment.launch_height_diameters",
        Float(4.0),
        "-",
        positive(1e3),
        "launch height of entrained grains in mean diameters"
    ),
    key!(
        "entrainment.speed_mean_ustar",
        Float(3.5),
        "-",
        positive(100.0),
        "mean launch speed of entrained grains in units of the local surface friction velocity"
    ),
    key!(
        "entrainment.speed_sd_ustar",
        Float(2.5),
        "-",
        positive(100.0),
        "standard deviation of that speed (lognormal), same unit"
    ),
    key!(
        "entrainment.angle_sd_deg",
        Float(15.0),
        "deg",
        positive(90.0),
        "standard deviation of the lognormal vertical launch angle (mean 75 - 55 (1 - exp(-d/175 um)))"
    ),
    // rebound
    key!(
        "rebound.max_probability",
        Float(0.9),
        "-",
        closed(0.0, 1.0),
        "maximum rebound probability P_m: P_r = P_m (1 - exp(-gamma |u_I|))"
    ),
    key!(
        "rebound.probability_rate",
        Float(2.0),
        "s m-1",
        closed(0.0, 1e3),
        "rebound probability rate gamma"
    ),
    key!(
        "rebound.energy_fraction",
        Float(0.25),
        "-",
        closed(0.0, 1.0),
        "kinetic-energy fraction eps_r kept by a rebounding grain (momentum fraction mu_r = sqrt(eps_r))"
    ),
    key!(
        "rebound.angle_mean_deg",
        Float(45.0),
        "deg",
        positive(90.0),
        "mean of the exponential vertical rebound angle"
    ),
    // splash
    key!(
        "splash.friction_energy_factor",
        Float(0.96),
        "-",
        closed(0.0, 1.0),
        "bed friction loss eps_f as a fraction of what rebound leaves: eps_f = factor (1 - P_r eps_r)"
    ),
    key!(
        "splash.friction_momentum_fraction",
        Float(0.4),
        "-",
        closed(0.0, 1.0),
        "momentum fraction mu_f lost to friction in the bed"
    ),
    key!(
        "splash.mass_energy_correlation",
        Float(0.0),
        "-",
        closed(-1.0, 1.0),
        "correlation r_E of ejected grain mass and squared speed"
    ),
    key!(
        "splash.mass_speed_correlation",
        Float(0.0),
        "-",
        closed(-1.0, 1.0),
        "correlation r_M of ejected grain mass and speed"
    ),
    key!(
        "splash.mean_cos_vertical",
        Float(0.75),
        "-",
        positive(1.0),
        "mean cosine <cos alpha> of the vertical ejection angle (a fixed constant of the law)"
    ),
    key!(
        "splash.mean_cos_horizontal",
        Float(0.96),
        "-",
        positive(1.0),
        "mean cosine <cos beta> of the horizontal ejection angle"
    ),
    key!(
        "splash.speed_coefficient",
        Float(0.25),
        "m s-1",
        positive(100.0),
        "mean ejection speed <u_o> = coefficient |u_I|^exponent (speeds in m s-1)"
    ),
    key!(
        "splash.speed_exponent",
        Float(0.3),
        "-",
        closed(0.0, 2.0),
        "exponent of that law"
    ),
    key!(
        "splash.angle_mean_deg",
        Float(50.0),
        "deg",
        positive(90.0),
        "mean of the exponential vertical ejection angle"
    ),
    key!(
        "splash.horizontal_angle_sd_deg",
        Float(15.0),
        "deg",
        closed(0.0, 90.0),
        "standard deviation of the normal horizontal ejection angle around the impact direction"
    ),
    key!(
        "splash.min_angle_deg",
        Float(1.0),
        "deg",
        closed(0.01, 89.0),
        "launch angles (rebound, splash, entrainment) are clipped to [min_angle_deg, 180 - min_angle_deg], so every launched grain moves upward"
    ),
    // domain
    key!(
        "domain.lx",
        Float(6.4),
        "m",
        positive(1e4),
        "streamwise length of the (periodic) domain; with ly the bed area"
    ),
    key!(
        "domain.ly",
        Float(6.4),
        "m",
        positive(1e4),
        "spanwise width of the (periodic) domain"
    ),
    key!(
        "domain.lz",
        Float(6.4),
        "m",
        positive(1e4),
        "height of the domain; grains crossing it leave"
    ),
    // column
    key!(
        "column.nz",
        Int(96),
        "-",
        closed(4.0, 100_000.0),
        "number of vertical cells of the column model"
    ),
    key!(
        "column.first_cell",
        Float(1e-3),
        "m",
        positive(10.0),
        "thickness of the lowest cell: the grid grows geometrically from it to lz (first level at half of it)"
    ),
    key!(
        "column.scheme",
        Str("quasi-steady"),
        "-",
        Choice(&["transient", "quasi-steady"]),
        "transient: 1-D momentum equation stepped with the grains (implicit diffusion); quasi-steady: wind from the stress balance, under-relaxed (COMSALT)"
    ),
    key!(
        "column.max_mixing_length",
        Float(0.0),
        "m",
        closed(0.0, 1e4),
        "upper bound of the mixing length kappa z (0: none, pure kappa z)"
    ),
    key!(
        "column.relaxation_time",
        Float(0.5),
        "s",
        positive(1e3),
        "quasi-steady scheme: time scale over which the wind relaxes to the stress-balance profile"
    ),
    // les
    key!(
        "les.nx",
        Int(32),
        "-",
        closed(4.0, 4096.0),
        "LES cells in x (even)"
    ),
    key!(
        "les.ny",
        Int(32),
        "-",
        closed(4.0, 4096.0),
        "LES cells in y (even)"
    ),
    key!(
        "les.nz",
        Int(64),
        "-",
        closed(4.0, 4096.0),
        "LES cells in z"
    ),
    key!(
        "les.stretching",
        Float(1.5),
        "-",
        closed(0.0, 10.0),
        "hyperbolic-tangent stretching of the LES vertical grid (0: uniform)"
    ),
    key!(
        "les.cfl",
        Float(0.1),
        "-",
        positive(1.0),
        "CFL number that sets the LES time step (capped by numerics.dt)"
    ),
    key!(
        "les.diffusion_number",
        Float(0.5),
        "-",
        positive(1.0),
        "largest diffusion number nu_T,max dt (pi^2/dx^2 + pi^2/dy^2 + 4/dz^2) of the explicit sub-grid diffusion (Adams-Bashforth 2 is stable up to 1); the LES step is the smaller of this limit and the CFL step"
    ),
    key!(
        "les.closure",
        Str("lasd"),
        "-",
        Choice(&["lasd", "smagorinsky"]),
        "sub-grid closure: scale-dependent Lagrangian dynamic (Bou-Zeid et al. 2005) or Smagorinsky with wall damping"
    ),
    key!(
        "les.smagorinsky_constant",
        Float(0.16),
        "-",
        positive(1.0),
        "Smagorinsky constant C_s (closure = smagorinsky)"
    ),
    key!(
        "les.closure_interval",
        Int(5),
        "-",
        closed(1.0, 1000.0),
        "steps between updates of the dynamic coefficient"
    ),
    key!(
        "les.noise",
        Float(0.1),
        "-",
        closed(0.0, 1.0),
        "amplitude of the initial random velocity noise, as a fraction of the local mean wind"
    ),
    key!(
        "les.initial",
        Str("column"),
        "-",
        Choice(&["column", "log-law"]),
        "state of the air and grains when the bed becomes erodible: column (the steady saltation state of the column model of the same scene: the change saltation makes to its mean wind, added to the LES's own on its levels, and its airborne parcels) or log-law (the particle-free wind, no grains aloft)"
    ),
    key!(
        "les.precursor",
        Str("auto"),
        "-",
        Text,
        "turbulence at the start: auto (a particle-free turbulent LES field for this grid, rescaled to forcing.u_star; read from the shipped data or the user cache, built once on first use), none (the log profile plus les.noise), or the path of a file written by `saltation precursor` (relative to the working directory)"
    ),
    key!(
        "les.precursor_time",
        Float(120.0),
        "s",
        positive(1e5),
        "simulated time of the particle-free run that builds a precursor from the log profile plus noise (at u* = 0.4 m/s)"
    ),
    key!(
        "les.share_grain_work",
        Bool(true),
        "-",
        Flag,
        "an LES split over ranks (saltation run --mpi): every rank advances an equal share of the parcels of the lowest rank, which holds nearly all of them, sampling a copy of that rank's air; the result is the same bit for bit (false: the lowest rank advances them all)"
    ),
    key!(
        "les.force_sums",
        Str("float"),
        "-",
        Choice(&["float", "exact"]),
        "how the grains' forces are summed onto the grid's nodes: float (floating-point sums in the order of the parcels in memory, serial) or exact (fixed-point sums of 2^-79 resolution, whose value does not depend on the order: the flow and the parcels are then the same bit for bit on any number of ranks, and the spreading runs on all threads; about twice the single-thread cost of float; docs/distributed.md)"
    ),
    key!(
        "les.grain_subgrid_turbulence",
        Bool(false),
        "-",
        Flag,
        "grains feel a stochastic sub-grid velocity: the column's Ornstein-Uhlenbeck fluctuations (on unless flow.turbulence = off; flow.turbulence_intensity scales them) with each component's variance the surface layer's less that of the resolved velocity the grains sample at their height, so that the two together have the surface layer's spread; for the near-bed vertical motion that a grid whose first cell holds the whole saltation layer cannot resolve (docs/model.md §5.8a); false: the grains see the resolved velocity only"
    ),
    key!(
        "les.grain_air",
        Str("resolved"),
        "-",
        Choice(&["resolved", "mean"]),
        "the air the grains sample: resolved (the LES's velocity interpolated to each grain) or mean (the plane-mean wind at each grain's height, as the column's grains see it, with no resolved fluctuation; with les.grain_subgrid_turbulence the grains then get the surface layer's whole spread): a diagnostic of what the resolved fluctuations do to the grains (README, \"What the LES's grains see\"); the air feels the grains either way; one process only (not split over ranks)"
    ),
    key!(
        "les.grain_subgrid_split",
        Str("variance"),
        "-",
        Choice(&["variance", "flux"]),
        "how les.grain_subgrid_turbulence shares the surface layer's turbulence with the resolved velocity: variance (each component's sub-grid variance is the surface layer's less the resolved variance the grains sample) or flux (the same, and at most the surface layer's variance times 1 - f, f the share of the plane-mean shear stress at the grain's height that the resolved eddies carry, 0 at the bed: resolved eddies that outlive the surface layer's Lagrangian time move grains more than their variance says, and the resolved flux is what they move them by; docs/model.md §5.8a)"
    ),
    // numerics
    key!(
        "numerics.dt",
        Float(2e-3),
        "s",
        Accept::Range {
            min: 1e-7,
            max: 0.1,
            open_min: false,
            open_max: false
        },
        "time step of grains and column flow; the LES caps its CFL step at it"
    ),
    key!(
        "numerics.integrator",
        Str("exponential"),
        "-",
        Choice(&["exponential", "euler"]),
        "grain integrator: exponential (drag integrated exactly over the step with the rate at the midpoint: stable for any dt / tau_p) or euler (forward Euler, first order)"
    ),
    key!(
        "numerics.parcel_mass",
        Float(4e-4),
        "kg",
        positive(1.0),
        "target mass of one parcel: every entrained or ejected parcel carries round(parcel_mass / <m>) grains"
    ),
    key!(
        "numerics.parcels_per_column",
        Float(0.0),
        "-",
        closed(0.0, 1.0e4),
        "LES only: 0 keeps numerics.parcel_mass; n > 0 sets the parcel mass at the start of the run to M dx dy / n, so that the LES carries about n parcels per grid column (M: the column model's mass aloft after 2 s of erosion, the estimate the parcel warning makes; where it is 0, numerics.parcel_mass stands). The mass used is in summary.json (parcel_mass). Below 30 per column the parcels bias u*,eq and Q (docs/model.md 5.8)"
    ),
    key!(
        "numerics.seed",
        Int(1),
        "-",
        closed(0.0, 9.0e15),
        "seed of the random generator: same scene and seed, same output"
    ),
    key!(
        "numerics.random",
        Str("sequential"),
        "-",
        Choice(&["sequential", "keyed"]),
        "where the random draws come from: sequential (one generator, drawn in the order of the parcels, impacts and bed patches in memory) or keyed (each parcel, impact and patch draws from its own generator, keyed by seed, step and its stable id, so the draws do not depend on the parcels' order, nor on the thread or rank that holds them; docs/distributed.md). Both give the same output for the same scene and seed on any thread count; the two give different outputs"
    ),
    // run
    key!(
        "run.spinup",
        Float(0.0),
        "s",
        closed(0.0, 1e6),
        "time the wind develops alone before the bed becomes erodible"
    ),
    key!(
        "run.duration",
        Float(120.0),
        "s",
        positive(1e7),
        "longest simulated time after the bed becomes erodible"
    ),
    key!(
        "run.window",
        Float(5.0),
        "s",
        positive(1e7),
        "averaging window at the end of the run (statistics, steady-state test)"
    ),
    key!(
        "run.stop_when_steady",
        Bool(true),
        "-",
        Flag,
        "end the run as soon as the last window is steady"
    ),
    key!(
        "run.steady_tolerance",
        Float(0.05),
        "-",
        positive(10.0),
        "steady: over the last two windows, the straight-line drift of mass aloft, Q and u*,s (block means, 10 blocks a window) plus one standard error of it is within this fraction of the mean, and the bed momentum balance closes to this fraction"
    ),
    key!(
        "run.averaging",
        Str("window"),
        "-",
        Choice(&["window", "record"]),
        "what the summary's means and the steady test cover: window (the last run.window; steady when the last two windows are free of drift) or record (the whole record thinned to 0.5 s, from the earliest start in its first half whose window, at least two run.window long, has a mean that drifts by less than run.steady_tolerance counting one standard error, holds at least 10 independent samples, and closes the bed momentum balance; standard errors from the record's autocorrelation time; needs run.duration >= 10 s; docs/model.md 7.5a)"
    ),
    key!(
        "run.checkpoint_interval",
        Float(0.0),
        "s",
        closed(0.0, 1e7),
        "simulated time between checkpoints (checkpoint.bin in the run directory; resume with --resume); 0: none"
    ),
    key!(
        "run.max_parcels",
        Int(2_000_000),
        "-",
        closed(1.0, 1e9),
        "stop with a diagnosis when more parcels than this are aloft"
    ),
    // output
    key!(
        "output.layer_thickness",
        Float(2.5e-3),
        "m",
        positive(1.0),
        "thickness of the horizontal statistics layers of profiles.csv"
    ),
    key!(
        "output.profile_top",
        Float(0.3),
        "m",
        positive(1e3),
        "top of the profiles of profiles.csv"
    ),
    key!(
        "output.flux_top",
        Float(0.15),
        "m",
        positive(1e3),
        "H_Q: Q integrates q from the bed up to this height"
    ),
    key!(
        "output.log_law_height",
        Float(0.0),
        "m",
        closed(0.0, 1e3),
        "height z_r of the log-law friction velocity u*,log = kappa U(z_r) / ln(z_r / z0) reported beside u*,s (0: the first u-node of this scene's LES grid, where the LES wall model evaluates u*,s; so column and LES compare on one definition)"
    ),
    key!(
        "output.sample_interval",
        Float(0.02),
        "s",
        positive(1e4),
        "interval between samples of the time series and of the averages"
    ),
    key!(
        "output.snapshot_interval",
        Float(0.0),
        "s",
        closed(0.0, 1e7),
        "simulated time between snapshots after the bed becomes erodible (snapshots/snapshot_NNNN.nc in the run directory: every parcel, and for the LES the 3-D velocity and grain mass fields); 0: none"
    ),
];

/// The spec of `path`, if it is a key.
pub fn find(path: &str) -> Option<&'static KeySpec> {
    KEYS.iter().find(|k| k.path == path)
}

/// Human-readable accepted range, e.g. `(0, 0.01] m`.
pub fn describe_accept(spec: &KeySpec) -> String {
    match spec.accept {
        Accept::Range {
            min,
            max,
            open_min,
            open_max,
        } => {
            let kind = if matches!(spec.default, DefaultValue::Int(_)) {
                "an integer"
            } else {
                "a number"
            };
            format!(
                "{kind} in {}{}, {}{}{}",
                if open_min { "(" } else { "[" },
                fmt_num(min),
                fmt_num(max),
                if open_max { ")" } else { "]" },
                if spec.unit == "-" {
                    String::new()
                } else {
                    format!(" {}", spec.unit)
                }
            )
        }
        Accept::Choice(c) => format!("one of {}", c.join(", ")),
        Accept::Flag => "true or false".to_string(),
        Accept::Text => "a non-empty string".to_string(),
    }
}

/// Compact number formatting for messages and the printed scene.
pub fn fmt_num(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if x.abs() >= 1e-3 && x.abs() < 1e6 {
        let s = format!("{x}");
        if s.len() > 12 {
            format!("{x:e}")
        } else {
            s
        }
    } else {
        format!("{x:e}")
    }
}
