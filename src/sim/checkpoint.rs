//! Checkpoints on the wire: what the driver remembers across a restart, framed
//! with a format version and a checksum so that a damaged or foreign file is
//! refused at load instead of resuming a run from garbage.
//!
//! Layout (all integers little-endian u64):
//!
//! ```text
//! magic "SALTCKP2" | version | JSON length | flow length | JSON | flow bytes | FNV-1a 64 of all before it
//! ```
//!
//! The JSON part is [`DriverState`] (exact float round trip); the flow part is
//! the flow's own [`Flow::save_state`]. The checksum covers the header too, so
//! a flipped bit anywhere — a length, a digit of the JSON, a byte of the flow —
//! is detected (FNV-1a's step is a bijection of its state for a fixed input
//! byte, so any one changed byte always changes the result). It guards against
//! damage, not against forgery.

use super::SimState;
use crate::flow::Flow;
use crate::numerics::fnv1a64;
use crate::stats::Statistics;
use thiserror::Error;

/// Why a checkpoint cannot be resumed. Every message ends with what to do.
#[derive(Debug, Error, PartialEq)]
pub enum CheckpointError {
    #[error("not a saltation checkpoint (no SALTCKP header): rerun without --resume")]
    NotACheckpoint,
    #[error("written by an older saltation (checkpoint format {found}, this one reads {FORMAT_VERSION}: format 2 added a checksum, format 3 the parcels' ids): rerun without --resume")]
    OldFormat { found: u64 },
    #[error("is damaged (truncated: {found} bytes where its header announces {expected}): rerun without --resume")]
    Truncated { found: usize, expected: usize },
    #[error("is damaged (checksum mismatch): rerun without --resume")]
    Damaged,
    #[error("holds a non-finite value (NaN or infinity) in {part}: the run it came from had already failed; rerun without --resume")]
    NonFinite { part: &'static str },
    #[error("cannot be read ({0}): rerun without --resume")]
    Unreadable(String),
}

/// What the driver itself must remember across a checkpoint.
#[derive(serde::Serialize, serde::Deserialize)]
pub(crate) struct DriverState {
    /// The scene as TOML: a checkpoint resumes only the run it came from.
    pub scene: String,
    pub eroding: bool,
    pub initial_mass: f64,
    pub wind_before: Vec<f64>,
    pub stats: Statistics,
    pub sim: SimState,
    pub next_checkpoint: f64,
    /// The snapshot schedule's count (absent in checkpoints written before
    /// snapshots existed: none had been taken).
    #[serde(default = "no_snapshots")]
    pub snapshots: super::snapshot::Schedule,
    /// Events fired by each named schedule of the run's callbacks (absent
    /// in checkpoints written before the schedules were named: then
    /// `next_checkpoint` and `snapshots` give them).
    #[serde(default)]
    pub schedules: Vec<(String, u64)>,
    /// A callback had asked the run to stop after this step.
    #[serde(default)]
    pub stop: bool,
    /// Wall time of the run up to this checkpoint, over all its segments [s]:
    /// a resumed run reports the total, not only its last segment.
    pub wall_time_s: f64,
}

fn no_snapshots() -> super::snapshot::Schedule {
    super::snapshot::Schedule::every(0.0)
}

const MAGIC: &[u8; 8] = b"SALTCKP2";
/// The magic of format 1 (no version word, no checksum), recognised only to
/// say so.
const MAGIC_V1: &[u8; 8] = b"SALTCKP1";
/// 3: the parcels carry their stable ids (`numerics.random`).
const FORMAT_VERSION: u64 = 3;
const HEADER: usize = 32;
const TRAILER: usize = 8;

fn word(bytes: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes"))
}

/// The bytes of a complete checkpoint of `state` and `flow`.
pub(crate) fn encode<F: Flow>(state: &DriverState, flow: &F) -> Vec<u8> {
    encode_parts(state, &flow.save_state())
}

/// The bytes of a complete checkpoint of `state` and a flow's saved state.
pub(crate) fn encode_parts(state: &DriverState, flow_bytes: &[u8]) -> Vec<u8> {
    let json = serde_json::to_vec(state).expect("driver state serialises");
    let mut out = Vec::with_capacity(HEADER + json.len() + flow_bytes.len() + TRAILER);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&(flow_bytes.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(flow_bytes);
    let sum = fnv1a64(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

/// The JSON and flow parts of an intact checkpoint: magic, version, lengths
/// and checksum checked.
fn parts(bytes: &[u8]) -> Result<(&[u8], &[u8]), CheckpointError> {
    if bytes.len() >= 8 && &bytes[..8] == MAGIC_V1 {
        return Err(CheckpointError::OldFormat { found: 1 });
    }
    if bytes.len() < 8 || &bytes[..8] != MAGIC {
        return Err(CheckpointError::NotACheckpoint);
    }
    if bytes.len() < HEADER + TRAILER {
        return Err(CheckpointError::Truncated {
            found: bytes.len(),
            expected: HEADER + TRAILER,
        });
    }
    let version = word(bytes, 8);
    let (json_len, flow_len) = (word(bytes, 16), word(bytes, 24));
    let expected = (HEADER as u64)
        .checked_add(json_len)
        .and_then(|n| n.checked_add(flow_len))
        .and_then(|n| n.checked_add(TRAILER as u64));
    let body = bytes.len() - TRAILER;
    if fnv1a64(&bytes[..body]) != word(bytes, body) {
        // A damaged length or a cut file also fails the checksum; say
        // "truncated" only when the header is intact and the file is short.
        return Err(match expected {
            Some(e) if (bytes.len() as u64) < e && version == FORMAT_VERSION => {
                CheckpointError::Truncated {
                    found: bytes.len(),
                    expected: e as usize,
                }
            }
            _ => CheckpointError::Damaged,
        });
    }
    if version != FORMAT_VERSION {
        return Err(CheckpointError::OldFormat { found: version });
    }
    if expected != Some(bytes.len() as u64) {
        return Err(CheckpointError::Damaged);
    }
    let json_end = HEADER + json_len as usize;
    Ok((&bytes[HEADER..json_end], &bytes[json_end..body]))
}

/// How far the run of a checkpoint had got: simulated time since the bed
/// became erodible [s] (negative in spin-up), its steps, the parcels aloft
/// and the wall time of all its segments [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckpointProgress {
    pub time_since_erosion: f64,
    pub steps: u64,
    pub parcels: usize,
    pub wall_time_s: f64,
    /// The statistics of the record so far over its longest steady tail
    /// ([`Statistics::record`]); `None` while it is too short.
    pub record: Option<crate::stats::record::RecordWindow>,
}

/// [`CheckpointProgress`] of an intact checkpoint (checked as [`verify`]
/// does), without restoring it: what a sweep's status reports of a case in
/// progress.
pub fn progress(bytes: &[u8]) -> Result<CheckpointProgress, CheckpointError> {
    let (state, _) = decode(bytes)?;
    let spinup = crate::scene::Scene::from_toml_str(&state.scene, &[])
        .map_err(|e| CheckpointError::Unreadable(format!("its scene: {e}")))?
        .run
        .spinup;
    Ok(CheckpointProgress {
        time_since_erosion: state.sim.time - spinup,
        steps: state.sim.steps,
        parcels: state.sim.parcels.len(),
        wall_time_s: state.wall_time_s,
        record: state.stats.record(),
    })
}

/// Check a checkpoint completely without restoring it: framing, checksum, the
/// driver state readable, no NaN in the flow's state. `--resume` calls this
/// before it builds anything, so a bad file costs nothing.
pub fn verify(bytes: &[u8]) -> Result<(), CheckpointError> {
    decode(bytes).map(|_| ())
}

/// The driver state and the flow's bytes of an intact checkpoint.
pub(crate) fn decode(bytes: &[u8]) -> Result<(DriverState, &[u8]), CheckpointError> {
    let (json, flow) = parts(bytes)?;
    let state: DriverState = serde_json::from_slice(json).map_err(|e| {
        // serde_json writes a NaN or an infinity as `null`.
        if e.to_string().contains("null, expected f64") {
            CheckpointError::NonFinite {
                part: "the grain, driver or statistics state",
            }
        } else {
            CheckpointError::Unreadable(e.to_string())
        }
    })?;
    if !state.wall_time_s.is_finite() || !state.initial_mass.is_finite() {
        return Err(CheckpointError::NonFinite {
            part: "the driver state",
        });
    }
    if has_nan_word(flow) {
        return Err(CheckpointError::NonFinite {
            part: "the flow state",
        });
    }
    Ok((state, flow))
}

/// Whether any 8-byte word of a flow's state is a NaN. Every flow's state is
/// a sequence of little-endian 8-byte words (`flow::codec`; the LES's
/// after an 8-byte magic): f64 values, and u64 counts and header words, none of which has
/// the all-ones exponent of a NaN (that would be a count ≥ 2⁶²). A state of
/// another shape is left to [`check_restored_flow`].
fn has_nan_word(flow: &[u8]) -> bool {
    flow.len().is_multiple_of(8)
        && flow
            .chunks_exact(8)
            .any(|w| f64::from_le_bytes(w.try_into().expect("8 bytes")).is_nan())
}

/// After a restore: the flow's mean wind at `heights` and its surface friction
/// velocity must be finite, whatever its state's format.
pub(crate) fn check_restored_flow<F: Flow>(
    flow: &F,
    heights: &[f64],
) -> Result<(), CheckpointError> {
    let mut wind = vec![0.0; heights.len()];
    flow.mean_wind_profile(heights, &mut wind);
    if wind.iter().all(|u| u.is_finite()) && flow.mean_surface_friction_velocity().is_finite() {
        Ok(())
    } else {
        Err(CheckpointError::NonFinite {
            part: "the restored flow",
        })
    }
}
