//! Snapshots of a running simulation on a schedule: every parcel aloft and,
//! for a flow that resolves one, the 3-D velocity and the grain mass
//! concentration on its grid. The driver hands them to a sink (main writes
//! them as NetCDF through `run_files`); nothing here touches a file.

use super::Simulation;
use crate::flow::{Flow, VelocityField};

/// Events every `interval` of simulated time from an origin, counted by
/// integer division: event k falls due at the first step whose end reaches
/// k·interval (within half a step, so rounding of the clock cannot skip or
/// repeat one), and boundaries never drift as a running sum of intervals
/// would.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Schedule {
    pub interval: f64,
    /// Events already fired (event k is at k·interval; the first is k = 1).
    pub fired: u64,
}

impl Schedule {
    pub fn every(interval: f64) -> Schedule {
        Schedule { interval, fired: 0 }
    }

    /// Whether an event falls due at time `t` after a step of `dt`; if so it
    /// is counted (several due at once count as one: the latest).
    pub fn due(&mut self, t: f64, dt: f64) -> bool {
        if self.interval.is_nan() || self.interval <= 0.0 || self.interval.is_infinite() {
            return false;
        }
        let k = ((t + 0.5 * dt) / self.interval).floor();
        if k >= 1.0 && k as u64 > self.fired {
            self.fired = k as u64;
            true
        } else {
            false
        }
    }
}

/// What one snapshot holds.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Its number (1, 2, ...: event k of the schedule).
    pub index: u64,
    /// Time since the bed became erodible [s].
    pub time: f64,
    /// Every parcel aloft: position [m], velocity [m s⁻¹], grain diameter
    /// [m], grains in the parcel and the parcel's mass [kg].
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub w: Vec<f64>,
    pub diameter: Vec<f64>,
    pub grains: Vec<f64>,
    pub mass: Vec<f64>,
    /// The flow's resolved velocity, when it has one.
    pub field: Option<VelocityField>,
    /// Grain mass concentration [kg m⁻³] in the cells of `field` (centres
    /// `x`, `y`, `z_centre`; each parcel counted whole in the cell that holds
    /// it, the cell between faces `z_face[k]` and the next).
    pub grain_concentration: Option<Vec<f64>>,
}

impl Snapshot {
    /// A snapshot of `sim` now. On a flow split over ranks it is collective
    /// (every rank takes it at the same step): the lowest rank's holds every
    /// rank's parcels, in rank order, and the whole field; the others' hold
    /// neither.
    pub fn take<F: Flow>(sim: &Simulation<F>, index: u64) -> Snapshot {
        let gathered;
        let p = match sim.flow.ranks() {
            Some(comm) => {
                gathered = gather_parcels(comm, &sim.parcels);
                &gathered
            }
            None => &sim.parcels,
        };
        let mass: Vec<f64> = (0..p.len()).map(|i| p.mass(i)).collect();
        let field = sim.flow.velocity_field();
        let grain_concentration = field.as_ref().map(|f| {
            let (nx, ny, nz) = (f.x.len(), f.y.len(), f.z_centre.len());
            let d = sim.flow.domain();
            let (dx, dy) = (d.lx / nx as f64, d.ly / ny as f64);
            // Cell k spans z_face[k] .. z_face[k + 1] (the top for the last).
            let mut tops: Vec<f64> = f.z_face[1..].to_vec();
            tops.push(d.lz);
            let mut c = vec![0.0; nx * ny * nz];
            for (i, m) in mass.iter().enumerate() {
                let ix = ((p.x[i] / dx).floor() as i64).rem_euclid(nx as i64) as usize;
                let iy = ((p.y[i] / dy).floor() as i64).rem_euclid(ny as i64) as usize;
                let k = tops.partition_point(|top| *top <= p.z[i]).min(nz - 1);
                c[ix + nx * (iy + ny * k)] += m;
            }
            for k in 0..nz {
                let bottom = f.z_face[k];
                let volume = dx * dy * (tops[k] - bottom);
                for cell in &mut c[k * nx * ny..(k + 1) * nx * ny] {
                    *cell /= volume;
                }
            }
            c
        });
        Snapshot {
            index,
            time: sim.time_since_erosion(),
            x: p.x.clone(),
            y: p.y.clone(),
            z: p.z.clone(),
            u: p.u.clone(),
            v: p.v.clone(),
            w: p.w.clone(),
            diameter: p.diameter.clone(),
            grains: p.count.clone(),
            mass,
            field,
            grain_concentration,
        }
    }
}

/// Every rank's parcels on the lowest rank, in rank order (the snapshot's
/// columns: position, velocity, diameter, grains, grain mass); none on the
/// others. Collective.
fn gather_parcels(
    comm: &dyn crate::comm::Comm,
    p: &crate::grains::Parcels,
) -> crate::grains::Parcels {
    let (rank, size) = (comm.rank(), comm.size());
    let columns = [
        &p.x,
        &p.y,
        &p.z,
        &p.u,
        &p.v,
        &p.w,
        &p.diameter,
        &p.count,
        &p.grain_mass,
    ];
    const COLUMNS: usize = 9;
    let counts = comm.all_gather(&[p.len() as f64]);
    let mut send_counts = vec![0; size];
    send_counts[0] = COLUMNS * p.len();
    let recv_counts: Vec<usize> = (0..size)
        .map(|q| {
            if rank == 0 {
                COLUMNS * counts[q] as usize
            } else {
                0
            }
        })
        .collect();
    let mut send = Vec::with_capacity(COLUMNS * p.len());
    for i in 0..p.len() {
        send.extend(columns.iter().map(|c| c[i]));
    }
    let mut recv = vec![0.0; recv_counts.iter().sum()];
    comm.all_to_all_v(&send, &send_counts, &mut recv, &recv_counts);
    let mut out = crate::grains::Parcels::default();
    for r in recv.chunks_exact(COLUMNS) {
        for (c, &v) in [
            &mut out.x,
            &mut out.y,
            &mut out.z,
            &mut out.u,
            &mut out.v,
            &mut out.w,
            &mut out.diameter,
            &mut out.count,
            &mut out.grain_mass,
        ]
        .into_iter()
        .zip(r)
        {
            c.push(v);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_schedule_fires_once_per_interval_whatever_the_rounding() {
        // dt = 0.1 does not divide 1/3 and accumulates rounding: events still
        // come at the first step reaching each k/3, exactly once each.
        let mut s = Schedule::every(1.0 / 3.0);
        let (mut t, dt) = (0.0, 0.1);
        let mut at = Vec::new();
        for _ in 0..100 {
            t += dt;
            if s.due(t, dt) {
                at.push((t * 10.0).round() as i64);
            }
        }
        assert_eq!(at.len(), 30);
        // Step ends nearest (within half a step, from below) to k/3: 0.3,
        // 0.7, 1.0, 1.3, ...
        assert_eq!(&at[..4], &[3, 7, 10, 13]);
        // A step that lands a hair before a boundary (rounding) still fires.
        let mut s = Schedule::every(0.5);
        assert!(s.due(0.5 - 1e-15, 0.01));
        assert!(!s.due(0.51, 0.01));
        assert!(!Schedule::every(0.0).due(1.0, 0.1));
    }
}
