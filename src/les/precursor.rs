//! Precursors: a particle-free turbulent LES field for one grid, computed once
//! and reused for every friction velocity.
//!
//! Over a rough wall without molecular effects the neutral surface layer is
//! self-similar in u*: u/u* is a function of z/z₀ and of the geometry only, and
//! time scales as 1/u*. A field developed at u*_ref therefore serves any u* when
//! its velocities are multiplied by u*/u*_ref (rough-wall similarity, e.g.
//! Raupach, Antonia & Rajagopalan 1991, Appl. Mech. Rev. 44, 1–25), which
//! keeps it divergence-free exactly. Different seeds get the field shifted by
//! whole cells (periodic), so cases of a sweep do not share one realisation
//! of the turbulence at the same place.
//!
//! File layout (`SALTPRE1`): the magic, a u64 format version, a u64 length and
//! that many bytes of JSON (the [`PrecursorKey`], u*_ref, the simulated time,
//! the spin-up record), then u, v, w as spectral arrays (u64 length, then
//! re/im f64 pairs, little-endian), then the FNV-1a 64 checksum of every
//! byte before it. A file that fails any check is refused, never half-used.

use super::slab::Slabs;
use super::slab_flow::SlabLes;
use super::{LesConfig, LesFlow};
use crate::comm::Comm;
use crate::flow::{Flow, FlowError};
use crate::numerics::fnv1a64;
use crate::scene::Closure;
use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex};
use thiserror::Error;

/// What is wrong with a precursor's bytes, or with using it for a flow.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PrecursorError {
    #[error("not a saltation precursor file (bad magic)")]
    BadMagic,
    #[error("truncated {place}")]
    Truncated { place: String },
    #[error("format version {found}; this build reads version {expected}")]
    Version { found: u64, expected: u64 },
    #[error("damaged (checksum mismatch) or truncated")]
    Checksum,
    #[error("unreadable header: {reason}")]
    Header { reason: String },
    #[error("field {field} holds {found} values where its grid needs {expected}")]
    FieldSize {
        field: &'static str,
        found: usize,
        expected: usize,
    },
    #[error("field {field} holds non-finite values")]
    NonFinite { field: &'static str },
    #[error("{count} unexpected trailing bytes")]
    TrailingBytes { count: usize },
    #[error("reference friction velocity {u_star_ref} is not positive")]
    BadReference { u_star_ref: f64 },
    #[error("the precursor was made for {made_for}, this scene's LES is {this}")]
    WrongGrid { made_for: String, this: String },
    #[error(transparent)]
    Start(#[from] super::StartError),
}

const MAGIC: &[u8; 8] = b"SALTPRE1";
const VERSION: u64 = 1;
/// Friction velocity at which precursors are developed [m s⁻¹].
pub const U_STAR_REF: f64 = 0.4;
/// CFL and diffusion numbers of the particle-free precursor run: its path
/// from noise does not matter, only the developed state it reaches (both are
/// inside the stable range measured for the scheme).
pub const PRECURSOR_CFL: f64 = 0.5;
pub const PRECURSOR_DIFFUSION_NUMBER: f64 = 0.9;
/// Amplitude and seed of the noise a precursor starts from.
const PRECURSOR_NOISE: f64 = 0.1;
const PRECURSOR_SEED: u64 = 1;
/// Interval of the spin-up record [s].
const RECORD_INTERVAL: f64 = 1.0;

/// Everything that decides a precursor's content: two scenes with the same key
/// can share one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PrecursorKey {
    pub nx: usize,
    pub ny: usize,
    pub nz: usize,
    pub lx: f64,
    pub ly: f64,
    pub lz: f64,
    pub stretching: f64,
    pub z0: f64,
    pub closure: Closure,
    /// Smagorinsky constant (closure = smagorinsky only; 0 otherwise).
    pub smagorinsky_constant: f64,
    pub closure_interval: u64,
    pub viscosity: f64,
    /// Simulated time of the particle-free run [s].
    pub duration: f64,
}

impl PrecursorKey {
    /// The key of the precursor a scene's LES with `duration` would use.
    pub fn of(cfg: &LesConfig, duration: f64) -> PrecursorKey {
        PrecursorKey {
            nx: cfg.nx,
            ny: cfg.ny,
            nz: cfg.nz,
            lx: cfg.lx,
            ly: cfg.ly,
            lz: cfg.lz,
            stretching: cfg.stretching,
            z0: cfg.z0,
            closure: cfg.closure,
            smagorinsky_constant: if cfg.closure == Closure::Smagorinsky {
                cfg.smagorinsky_constant
            } else {
                0.0
            },
            closure_interval: cfg.closure_interval,
            viscosity: cfg.viscosity,
            duration,
        }
    }

    /// A file name that names the key (the cache looks precursors up by it).
    pub fn file_name(&self) -> String {
        let closure = match self.closure {
            Closure::Lasd => "lasd".to_string(),
            Closure::Smagorinsky => format!("smag{}", self.smagorinsky_constant),
        };
        format!(
            "precursor_{}x{}x{}_{}x{}x{}m_s{}_z0-{:e}_{}_ci{}_nu{:e}_{}s.bin",
            self.nx,
            self.ny,
            self.nz,
            self.lx,
            self.ly,
            self.lz,
            self.stretching,
            self.z0,
            closure,
            self.closure_interval,
            self.viscosity,
            self.duration
        )
    }

    /// One line for messages: the grid and the run it stands for.
    pub fn describe(&self) -> String {
        format!(
            "{}x{}x{} cells over {}x{}x{} m, stretching {}, z0 = {:e} m, {:?} closure, {} s",
            self.nx,
            self.ny,
            self.nz,
            self.lx,
            self.ly,
            self.lz,
            self.stretching,
            self.z0,
            self.closure,
            self.duration
        )
    }
}

/// One entry of the record of a precursor's spin-up from noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpinupSample {
    /// Simulated time since the noisy start [s].
    pub time: f64,
    /// Resolved TKE, volume mean [m² s⁻²].
    pub resolved_tke: f64,
    /// RMS relative deviation of the total stress from u*²(1 − z/lz), lower half.
    pub stress_deviation: f64,
    /// Bed-averaged wall-model friction velocity [m s⁻¹].
    pub u_star_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Header {
    key: PrecursorKey,
    u_star_ref: f64,
    simulated_s: f64,
    steps: u64,
    spinup: Vec<SpinupSample>,
}

/// A developed particle-free turbulent field (spectral u, v, w) at u*_ref.
#[derive(Debug, Clone, PartialEq)]
pub struct Precursor {
    pub key: PrecursorKey,
    pub u_star_ref: f64,
    pub simulated_s: f64,
    pub steps: u64,
    /// How the run got there from noise (the equilibration record).
    pub spinup: Vec<SpinupSample>,
    pub u: Vec<Complex64>,
    pub v: Vec<Complex64>,
    pub w: Vec<Complex64>,
}

impl Precursor {
    /// Develop the precursor of `cfg`'s grid: the particle-free LES at u*_ref
    /// from the log profile plus noise, for `duration` simulated seconds at the
    /// precursor CFL number, recording TKE and the stress profile's deviation
    /// from equilibrium every second. `progress` gets the simulated time.
    pub fn build(
        cfg: &LesConfig,
        duration: f64,
        progress: &mut dyn FnMut(f64),
    ) -> Result<Precursor, FlowError> {
        let mut flow = LesFlow::new(precursor_run_config(cfg));
        let (spinup, steps) = develop(&mut flow, duration, progress)?;
        let (u, v, w) = flow.spectral_velocity();
        Ok(Precursor {
            key: PrecursorKey::of(cfg, duration),
            u_star_ref: U_STAR_REF,
            simulated_s: flow.time(),
            steps,
            spinup,
            u: u.to_vec(),
            v: v.to_vec(),
            w: w.to_vec(),
        })
    }

    /// [`Precursor::build`] with every rank of `comm` together, each
    /// stepping its z-slab (les::slab_flow): the same steps, records and
    /// field bit for bit, gathered on the lowest rank, which gets
    /// `Some(precursor)` (the others `None`). A rank count the grid cannot
    /// be split into is refused before any step.
    pub fn build_on_slabs(
        cfg: &LesConfig,
        duration: f64,
        comm: &dyn Comm,
        progress: &mut dyn FnMut(f64),
    ) -> Result<Option<Precursor>, SlabBuildError> {
        let whole = LesFlow::new(precursor_run_config(cfg));
        let slabs = Slabs::even(whole.grid(), comm.size())?;
        let mut on = OnSlabs {
            slab: SlabLes::from_whole(&whole, &slabs, comm.rank()),
            comm,
        };
        drop(whole);
        let (spinup, steps) = develop(&mut on, duration, progress)?;
        Ok(on.slab.gather_velocity(comm).map(|[u, v, w]| Precursor {
            key: PrecursorKey::of(cfg, duration),
            u_star_ref: U_STAR_REF,
            simulated_s: on.slab.time(),
            steps,
            spinup,
            u,
            v,
            w,
        }))
    }

    /// The file's bytes (see the module documentation).
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = Header {
            key: self.key.clone(),
            u_star_ref: self.u_star_ref,
            simulated_s: self.simulated_s,
            steps: self.steps,
            spinup: self.spinup.clone(),
        };
        let json = serde_json::to_vec(&header).expect("precursor header serialises");
        let n = self.u.len();
        let mut out = Vec::with_capacity(32 + json.len() + 3 * (8 + 16 * n));
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&(json.len() as u64).to_le_bytes());
        out.extend_from_slice(&json);
        for f in [&self.u, &self.v, &self.w] {
            out.extend_from_slice(&(2 * f.len() as u64).to_le_bytes());
            for c in f.iter() {
                out.extend_from_slice(&c.re.to_le_bytes());
                out.extend_from_slice(&c.im.to_le_bytes());
            }
        }
        let sum = fnv1a64(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        out
    }

    /// Read a precursor file's bytes; any damage is an error saying what.
    pub fn from_bytes(bytes: &[u8]) -> Result<Precursor, PrecursorError> {
        use PrecursorError as E;
        let truncated = |place: String| E::Truncated { place };
        if bytes.len() < 8 || &bytes[..8] != MAGIC {
            return Err(E::BadMagic);
        }
        if bytes.len() < 32 {
            return Err(truncated(format!("({} bytes)", bytes.len())));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        let stored = u64::from_le_bytes(tail.try_into().expect("8 bytes"));
        let word = |at: usize| -> Result<u64, PrecursorError> {
            body.get(at..at + 8)
                .map(|s| u64::from_le_bytes(s.try_into().expect("8 bytes")))
                .ok_or_else(|| truncated(format!("at byte {at}")))
        };
        let version = word(8)?;
        if version != VERSION {
            return Err(E::Version {
                found: version,
                expected: VERSION,
            });
        }
        if fnv1a64(body) != stored {
            return Err(E::Checksum);
        }
        let len = word(16)? as usize;
        let json = body
            .get(24..24 + len)
            .ok_or_else(|| truncated("in its header".into()))?;
        let header: Header = serde_json::from_slice(json).map_err(|e| E::Header {
            reason: e.to_string(),
        })?;
        let mut at = 24 + len;
        let k = &header.key;
        let expected = k.nz * (k.nx / 2 + 1) * k.ny;
        let mut field = |name: &'static str| -> Result<Vec<Complex64>, PrecursorError> {
            let n = word(at)? as usize;
            at += 8;
            if n != 2 * expected {
                return Err(E::FieldSize {
                    field: name,
                    found: n,
                    expected: 2 * expected,
                });
            }
            let raw = body
                .get(at..at + 8 * n)
                .ok_or_else(|| truncated(format!("in field {name}")))?;
            at += 8 * n;
            let vals: Vec<f64> = raw
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                .collect();
            if vals.iter().any(|x| !x.is_finite()) {
                return Err(E::NonFinite { field: name });
            }
            Ok(vals
                .chunks_exact(2)
                .map(|c| Complex64::new(c[0], c[1]))
                .collect())
        };
        let (u, v, w) = (field("u")?, field("v")?, field("w")?);
        if at != body.len() {
            return Err(E::TrailingBytes {
                count: body.len() - at,
            });
        }
        if !(header.u_star_ref.is_finite() && header.u_star_ref > 0.0) {
            return Err(E::BadReference {
                u_star_ref: header.u_star_ref,
            });
        }
        Ok(Precursor {
            key: header.key,
            u_star_ref: header.u_star_ref,
            simulated_s: header.simulated_s,
            steps: header.steps,
            spinup: header.spinup,
            u,
            v,
            w,
        })
    }

    /// Start `flow` from this precursor: velocities × u*/u*_ref, shifted by the
    /// cells that the seed picks. Refuses a precursor of another grid.
    pub fn apply(&self, flow: &mut LesFlow, seed: u64) -> Result<(), PrecursorError> {
        let cfg = flow.config();
        let want = PrecursorKey::of(cfg, self.key.duration);
        if want != self.key {
            return Err(PrecursorError::WrongGrid {
                made_for: self.key.describe(),
                this: want.describe(),
            });
        }
        let scale = cfg.u_star / self.u_star_ref;
        let shift = seed_shift(seed, cfg.nx, cfg.ny);
        Ok(flow.set_spectral_velocity([&self.u, &self.v, &self.w], scale, shift)?)
    }
}

/// The periodic shift, in cells, that seed `seed` gives a precursor field.
pub fn seed_shift(seed: u64, nx: usize, ny: usize) -> (usize, usize) {
    // A multiplicative hash spreads consecutive seeds over the plane.
    let h = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    ((h % nx as u64) as usize, ((h >> 32) % ny as u64) as usize)
}

/// Precursors known to this process, by name (the `les.precursor` value, or
/// for `auto` the key's file name): the command line loads or builds them
/// (through `io`) before a run; a run whose `auto` precursor is not here
/// builds it in memory.
static REGISTRY: Mutex<Vec<(String, Arc<Precursor>)>> = Mutex::new(Vec::new());

/// Make `p` available under `name` to the runs of this process.
pub fn register(name: &str, p: Precursor) -> Arc<Precursor> {
    let p = Arc::new(p);
    let mut r = REGISTRY.lock().unwrap_or_else(|e| e.into_inner());
    r.retain(|(n, _)| n != name);
    r.push((name.to_string(), p.clone()));
    p
}

/// The precursor registered under `name`, if any.
pub fn lookup(name: &str) -> Option<Arc<Precursor>> {
    let r = REGISTRY.lock().unwrap_or_else(|e| e.into_inner());
    r.iter().find(|(n, _)| n == name).map(|(_, p)| p.clone())
}

/// What a scene's `les.precursor` asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum PrecursorChoice {
    /// The log profile plus noise.
    None,
    /// The cached precursor of the scene's grid, built on first use.
    Auto(PrecursorKey),
    /// A file written by `saltation precursor`.
    File(String),
}

impl PrecursorChoice {
    /// Read `les.precursor` of a scene whose LES parameters are `cfg`.
    pub fn of(scene: &crate::scene::Scene, cfg: &LesConfig) -> PrecursorChoice {
        match scene.les.precursor.as_str() {
            "none" => PrecursorChoice::None,
            "auto" => PrecursorChoice::Auto(PrecursorKey::of(cfg, scene.les.precursor_time)),
            path => PrecursorChoice::File(path.to_string()),
        }
    }

    /// The name it is registered under.
    pub fn name(&self) -> Option<String> {
        match self {
            PrecursorChoice::None => None,
            PrecursorChoice::Auto(k) => Some(k.file_name()),
            PrecursorChoice::File(p) => Some(p.clone()),
        }
    }
}

/// When a spin-up record reached equilibrium.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibration {
    /// Mean resolved TKE over the last quarter of the record [m² s⁻²].
    pub final_tke: f64,
    /// First time after which the smoothed TKE stays within 15 % of `final_tke` [s].
    pub tke_time: f64,
    /// Mean stress deviation over the last quarter.
    pub final_stress_deviation: f64,
    /// First time after which the smoothed stress deviation stays within 0.1 of its final mean [s].
    pub stress_time: f64,
}

/// Equilibration times of a spin-up record. The last quarter of the record is
/// taken as the equilibrium; each quantity is smoothed by a running mean over
/// [`SMOOTHING`] records (turbulence in a small box fluctuates by 10–20 %), and
/// its time is the first after which the smoothed value stays within 15 % of
/// the final TKE, or within 0.1 of the final stress deviation. A record that
/// never settles reports its end.
pub fn equilibration(record: &[SpinupSample]) -> Equilibration {
    let n = record.len();
    let tail = &record[(3 * n / 4).min(n.saturating_sub(1))..];
    let mean = |f: &dyn Fn(&SpinupSample) -> f64| {
        tail.iter().map(f).sum::<f64>() / tail.len().max(1) as f64
    };
    let final_tke = mean(&|s| s.resolved_tke);
    let final_dev = mean(&|s| s.stress_deviation);
    let smoothed = |f: &dyn Fn(&SpinupSample) -> f64| -> Vec<f64> {
        (0..n)
            .map(|i| {
                let lo = i.saturating_sub(SMOOTHING - 1);
                record[lo..=i].iter().map(f).sum::<f64>() / (i - lo + 1) as f64
            })
            .collect()
    };
    let settled_from =
        |values: &[f64], ok: &dyn Fn(f64) -> bool| match values.iter().rposition(|v| !ok(*v)) {
            None => record.first().map_or(0.0, |s| s.time),
            Some(i) => record.get(i + 1).map_or(record[i].time, |s| s.time),
        };
    let tke = smoothed(&|s| s.resolved_tke);
    let dev = smoothed(&|s| s.stress_deviation);
    Equilibration {
        final_tke,
        tke_time: settled_from(&tke, &|v| (v - final_tke).abs() <= 0.15 * final_tke),
        final_stress_deviation: final_dev,
        stress_time: settled_from(&dev, &|v| (v - final_dev).abs() <= 0.1),
    }
}

/// Records in the running mean of [`equilibration`] (10 s at one record a second).
pub const SMOOTHING: usize = 10;
/// Why a precursor could not be built on slabs.
#[derive(Debug, thiserror::Error)]
pub enum SlabBuildError {
    #[error(transparent)]
    Ranks(#[from] super::slab::SlabError),
    #[error(transparent)]
    Flow(#[from] FlowError),
}

/// The particle-free run a precursor develops: the scene's grid and closure
/// at u*_ref, the precursor's CFL and diffusion numbers, noise and seed.
fn precursor_run_config(cfg: &LesConfig) -> LesConfig {
    LesConfig {
        u_star: U_STAR_REF,
        cfl: PRECURSOR_CFL,
        diffusion_number: PRECURSOR_DIFFUSION_NUMBER,
        noise: PRECURSOR_NOISE,
        seed: PRECURSOR_SEED,
        ..cfg.clone()
    }
}

/// What developing a precursor needs of the flow: the whole LES on one
/// rank, or one rank's slab of it with its communicator.
trait Developing {
    fn time(&self) -> f64;
    fn max_stable_dt(&self) -> f64;
    fn advance(&mut self, dt: f64) -> Result<(), FlowError>;
    fn sample(&self) -> SpinupSample;
}

impl Developing for LesFlow {
    fn time(&self) -> f64 {
        LesFlow::time(self)
    }
    fn max_stable_dt(&self) -> f64 {
        Flow::max_stable_dt(self)
    }
    fn advance(&mut self, dt: f64) -> Result<(), FlowError> {
        self.step(dt)
    }
    fn sample(&self) -> SpinupSample {
        SpinupSample {
            time: self.time(),
            resolved_tke: self.resolved_tke(),
            stress_deviation: self.stress_deviation(),
            u_star_s: self.mean_surface_friction_velocity(),
        }
    }
}

struct OnSlabs<'a> {
    slab: SlabLes,
    comm: &'a dyn Comm,
}

impl Developing for OnSlabs<'_> {
    fn time(&self) -> f64 {
        self.slab.time()
    }
    fn max_stable_dt(&self) -> f64 {
        self.slab.max_stable_dt()
    }
    fn advance(&mut self, dt: f64) -> Result<(), FlowError> {
        self.slab.step(self.comm, dt)
    }
    fn sample(&self) -> SpinupSample {
        SpinupSample {
            time: self.slab.time(),
            resolved_tke: self.slab.resolved_tke(self.comm),
            stress_deviation: self.slab.stress_deviation(self.comm),
            u_star_s: self.slab.mean_surface_friction_velocity(),
        }
    }
}

/// Step `flow` from its start to `duration`, recording a [`SpinupSample`]
/// at the start and every [`RECORD_INTERVAL`]; returns the record and the
/// number of steps.
fn develop(
    flow: &mut impl Developing,
    duration: f64,
    progress: &mut dyn FnMut(f64),
) -> Result<(Vec<SpinupSample>, u64), FlowError> {
    let mut spinup = vec![flow.sample()];
    let mut next_record = RECORD_INTERVAL;
    let mut steps = 0u64;
    while flow.time() < duration {
        let dt = flow.max_stable_dt().min(duration - flow.time());
        // The last step may be a sliver; never below a millionth of the CFL step.
        let dt = dt.max(1e-6 * flow.max_stable_dt());
        flow.advance(dt)?;
        steps += 1;
        if flow.time() >= next_record - 1e-9 {
            spinup.push(flow.sample());
            next_record += RECORD_INTERVAL;
            progress(flow.time());
        }
    }
    Ok((spinup, steps))
}
