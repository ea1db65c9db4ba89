//! The LES behind [`Flow`]: the velocity sampled at the parcels (trilinear,
//! the log law below the first level), the parcels' forces spread onto the
//! staggered grid, the surface friction velocity of the wall model.

use super::grid::Grid;
use super::LesFlow;
use crate::flow::{BedPatches, Domain, Flow, FlowError};

impl LesFlow {
    fn bilinear(&self, f: &[f64], k: usize, c: &Corner) -> f64 {
        let (nx, pp) = (self.grid.nx, self.grid.plane());
        let b = k * pp;
        (1.0 - c.ty) * ((1.0 - c.tx) * f[b + c.i0 + nx * c.j0] + c.tx * f[b + c.i1 + nx * c.j0])
            + c.ty * ((1.0 - c.tx) * f[b + c.i0 + nx * c.j1] + c.tx * f[b + c.i1 + nx * c.j1])
    }

    fn sample_point(&self, x: f64, y: f64, z: f64) -> [f64; 3] {
        let g = &self.grid;
        let c = Corner::new(g, x, y);
        let (u, v) = if z < g.z_c[0] {
            let f = self.wall.log_factor(z);
            (
                self.bilinear(&self.wall.uf, 0, &c) * f,
                self.bilinear(&self.wall.vf, 0, &c) * f,
            )
        } else {
            let (k0, k1, t) = Grid::locate_clamped_near_bed(&g.z_c, z);
            (
                (1.0 - t) * self.bilinear(&self.up, k0, &c) + t * self.bilinear(&self.up, k1, &c),
                (1.0 - t) * self.bilinear(&self.vp, k0, &c) + t * self.bilinear(&self.vp, k1, &c),
            )
        };
        let (k0, k1, t) = Grid::locate_clamped_near_bed(&g.z_w, z.clamp(0.0, g.lz));
        let wat = |k: usize| {
            if k >= g.nz {
                0.0
            } else {
                self.bilinear(&self.wp, k, &c)
            }
        };
        let w = (1.0 - t) * wat(k0) + t * wat(k1);
        [u, v, w]
    }
}

/// Horizontal interpolation corners of a point (nodes at cell centres).
struct Corner {
    i0: usize,
    i1: usize,
    j0: usize,
    j1: usize,
    tx: f64,
    ty: f64,
}

impl Corner {
    #[inline]
    fn new(g: &Grid, x: f64, y: f64) -> Corner {
        let (i0, i1, tx) = Grid::locate_periodic(x, g.dx, g.nx);
        let (j0, j1, ty) = Grid::locate_periodic(y, g.dy, g.ny);
        Corner {
            i0,
            i1,
            j0,
            j1,
            tx,
            ty,
        }
    }
}

impl Flow for LesFlow {
    fn domain(&self) -> Domain {
        Domain {
            lx: self.grid.lx,
            ly: self.grid.ly,
            lz: self.grid.lz,
        }
    }

    fn sample_velocity(
        &self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        u: &mut [f64],
        v: &mut [f64],
        w: &mut [f64],
    ) {
        for i in 0..x.len() {
            let s = self.sample_point(x[i], y[i], z[i]);
            u[i] = s[0];
            v[i] = s[1];
            w[i] = s[2];
        }
    }

    fn bed_patches(&self) -> BedPatches {
        BedPatches {
            nx: self.grid.nx,
            ny: self.grid.ny,
        }
    }

    fn surface_friction_velocity(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.wall.ustar);
    }

    fn mean_surface_friction_velocity(&self) -> f64 {
        self.mean_ustar
    }

    fn local_friction_velocity(&self, z: f64) -> f64 {
        let g = &self.grid;
        let (k0, k1, t) = Grid::locate_clamped(&g.z_w, z);
        let at = |k: usize| {
            let (r, s) = (self.stress.resolved[k], self.stress.sgs[k]);
            ((r[0] + s[0]).powi(2) + (r[1] + s[1]).powi(2))
                .sqrt()
                .sqrt()
        };
        (1.0 - t) * at(k0) + t * at(k1)
    }

    fn mean_wind(&self, z: &[f64], out: &mut [f64]) {
        let g = &self.grid;
        for (o, &zi) in out.iter_mut().zip(z) {
            *o = if zi < g.z_c[0] {
                self.umean[0] * self.wall.log_factor(zi)
            } else {
                let (k0, k1, t) = Grid::locate_clamped(&g.z_c, zi);
                (1.0 - t) * self.umean[k0] + t * self.umean[k1]
            };
        }
    }

    fn add_particle_forces(
        &mut self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        fx: &[f64],
        fy: &[f64],
        fz: &[f64],
    ) {
        let rho = self.cfg.density;
        let (src, pending) = (&mut self.src, &mut self.pending);
        if spread_forces(&self.grid, rho, 0, src, pending, [x, y, z], [fx, fy, fz]) {
            self.has_src = true;
        }
    }

    fn particle_force_total(&self) -> [f64; 3] {
        self.pending
    }

    fn max_stable_dt(&self) -> f64 {
        let adv = if self.rate > 0.0 {
            self.cfg.cfl / self.rate
        } else {
            f64::INFINITY
        };
        let visc = if self.visc_rate > 0.0 {
            self.cfg.diffusion_number / self.visc_rate
        } else {
            f64::INFINITY
        };
        adv.min(visc)
    }

    fn step(&mut self, dt: f64) -> Result<(), FlowError> {
        self.time_step(dt)
    }

    fn model_name(&self) -> &'static str {
        "les"
    }

    fn two_way(&self) -> bool {
        true
    }

    fn needs_grain_turbulence_model(&self) -> bool {
        false
    }

    fn flow_profile(&self) -> Option<crate::flow::FlowProfile> {
        Some(self.stress_and_closure_profile())
    }

    /// The physical velocities the grains sample (those of the last step).
    fn velocity_field(&self) -> Option<crate::flow::VelocityField> {
        let g = &self.grid;
        Some(crate::flow::VelocityField {
            x: (0..g.nx).map(|i| (i as f64 + 0.5) * g.dx).collect(),
            y: (0..g.ny).map(|j| (j as f64 + 0.5) * g.dy).collect(),
            z_centre: g.z_c.clone(),
            z_face: g.z_w[..g.nz].to_vec(),
            u: self.up.clone(),
            v: self.vp.clone(),
            w: self.wp.clone(),
        })
    }

    fn save_state(&self) -> Vec<u8> {
        LesFlow::save_state(self)
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), crate::flow::StateError> {
        LesFlow::restore_state(self, bytes)
    }
}

/// Spread parcel forces onto the staggered nodes with trilinear weights, as
/// momentum sources per unit mass (F w / (ρ V) of each node's cell), and add
/// each force to `pending`; parcels at non-finite positions are skipped.
/// `src` holds levels `first..` of the source in the LES's layout (level k,
/// component c, plane index p at ((k − first)·3 + c)·pp + p): all of them
/// for one rank, or a slab with one plane of halo each way
/// ([`super::slab::SlabForces`]). Returns whether any parcel was spread.
pub(super) fn spread_forces(
    g: &Grid,
    rho: f64,
    first: usize,
    src: &mut [f64],
    pending: &mut [f64; 3],
    [x, y, z]: [&[f64]; 3],
    [fx, fy, fz]: [&[f64]; 3],
) -> bool {
    let (nx, nz, pp) = (g.nx, g.nz, g.plane());
    let at = |k: usize, c: usize, p: usize| ((k - first) * 3 + c) * pp + p;
    let mut any = false;
    for n in 0..x.len() {
        if !(x[n].is_finite() && y[n].is_finite() && z[n].is_finite()) {
            continue;
        }
        let c = Corner::new(g, x[n], y[n]);
        let corners = [
            (c.i0 + nx * c.j0, (1.0 - c.tx) * (1.0 - c.ty)),
            (c.i1 + nx * c.j0, c.tx * (1.0 - c.ty)),
            (c.i0 + nx * c.j1, (1.0 - c.tx) * c.ty),
            (c.i1 + nx * c.j1, c.tx * c.ty),
        ];
        let (k0, k1, t) = Grid::locate_clamped_near_bed(&g.z_c, z[n]);
        for (k, wz) in [(k0, 1.0 - t), (k1, t)] {
            if wz == 0.0 {
                continue;
            }
            let s = wz / (rho * g.volume_uvp(k));
            for &(p, wh) in &corners {
                src[at(k, 0, p)] += fx[n] * wh * s;
                src[at(k, 1, p)] += fy[n] * wh * s;
            }
        }
        // w: the interior faces 1..nz−1 (bed and top faces are fixed)
        let (a0, a1, t) = Grid::locate_clamped_near_bed(&g.z_w[1..nz], z[n]);
        for (k, wz) in [(a0 + 1, 1.0 - t), (a1 + 1, t)] {
            if wz == 0.0 {
                continue;
            }
            let s = wz / (rho * g.volume_w(k));
            for &(p, wh) in &corners {
                src[at(k, 2, p)] += fz[n] * wh * s;
            }
        }
        pending[0] += fx[n];
        pending[1] += fy[n];
        pending[2] += fz[n];
        any = true;
    }
    any
}
