//! The staggered LES grid: periodic, uniform in x and y; stretched in z.
//!
//! Layout (docs/model.md §5.2): u, v and p live at cell centres `z_c[k]`
//! (uvp nodes, `k = 0..nz`), w at the faces `z_w[k]` (w nodes, `k = 0..=nz`),
//! with w = 0 at the bed (`k = 0`) and the top (`k = nz`). Every 3-D field is
//! stored as `nz` horizontal planes; a w-node field stores faces `0..nz`, the
//! top face being implicitly zero.
//!
//! Horizontally the nodes sit at cell centres, x_i = (i + ½) dx and
//! y_j = (j + ½) dy, so node (i, j) is the centre of bed patch i + nx j.
//! A physical plane is stored row-major, index `i + nx j`.
//!
//! A spectral plane holds the `nx/2 + 1` non-negative x wavenumbers times the
//! `ny` y wavenumbers, transposed so that y is contiguous: index `ix * ny + jy`.
//! The Nyquist wavenumbers (ix = nx/2 or jy = ny/2) are kept at zero in every
//! field, so all spectral fields are band-limited on the grid.
//!
//! The vertical grid is refined near the bed by a hyperbolic tangent
//! (the one-sided stretching of Vinokur 1983, as used by the JHU LES code of
//! Albertson & Parlange 1999):
//! z_w[k] = lz [1 + tanh(s (k/nz − 1)) / tanh s], uniform for s = 0.

use std::f64::consts::PI;

/// Height of face `k` of an `nz`-cell column of height `lz` with stretching
/// `s` (the tanh law of the module documentation; uniform for s ≈ 0).
pub fn face_height(k: usize, nz: usize, lz: f64, s: f64) -> f64 {
    let xi = k as f64 / nz as f64;
    if k == nz {
        lz
    } else if s <= 1e-8 {
        lz * xi
    } else {
        lz * (1.0 + (s * (xi - 1.0)).tanh() / s.tanh())
    }
}

/// The geometry of the staggered grid and its wavenumbers.
#[derive(Debug, Clone)]
pub struct Grid {
    pub nx: usize,
    pub ny: usize,
    pub nz: usize,
    pub lx: f64,
    pub ly: f64,
    pub lz: f64,
    pub dx: f64,
    pub dy: f64,
    /// Stretching parameter s (0: uniform).
    pub stretching: f64,
    /// Face (w node) heights, `nz + 1` values from 0 to lz.
    pub z_w: Vec<f64>,
    /// Centre (uvp node) heights, `nz` values.
    pub z_c: Vec<f64>,
    /// Thickness of cell k, z_w[k+1] − z_w[k] (the spacing of ∂w/∂z at uvp nodes).
    pub dz_c: Vec<f64>,
    /// Distance between centres across face k, z_c[k] − z_c[k−1] for
    /// k = 1..nz−1 (the spacing of ∂u/∂z at w nodes); the ends hold the
    /// half cells z_c[0] and lz − z_c[nz−1].
    pub dz_w: Vec<f64>,
    /// Non-negative x wavenumbers, `nx/2 + 1` values, Nyquist set to 0.
    pub kx: Vec<f64>,
    /// y wavenumbers in FFT order, `ny` values, Nyquist set to 0.
    pub ky: Vec<f64>,
    /// Global index of this grid's level 0: 0 for a whole grid, the first
    /// level of a slab ([`Grid::levels`]) otherwise. Only level 0 of a grid
    /// that starts at the bed is the bed.
    pub first_level: usize,
}

/// Brackets that [`Grid::locate_clamped_near_bed`] tries one by one from the
/// bed before it bisects.
pub const NEAR_BED_SCAN: usize = 4;

impl Grid {
    /// A grid of `nx × ny × nz` cells over `lx × ly × lz` with stretching `s`.
    pub fn new(nx: usize, ny: usize, nz: usize, lx: f64, ly: f64, lz: f64, s: f64) -> Grid {
        assert!(nx >= 4 && ny >= 4 && nz >= 2 && nx.is_multiple_of(2) && ny.is_multiple_of(2));
        let z_w: Vec<f64> = (0..=nz).map(|k| face_height(k, nz, lz, s)).collect();
        let z_c: Vec<f64> = (0..nz).map(|k| 0.5 * (z_w[k] + z_w[k + 1])).collect();
        let dz_c: Vec<f64> = (0..nz).map(|k| z_w[k + 1] - z_w[k]).collect();
        let mut dz_w = vec![0.0; nz + 1];
        dz_w[0] = z_c[0];
        for k in 1..nz {
            dz_w[k] = z_c[k] - z_c[k - 1];
        }
        dz_w[nz] = lz - z_c[nz - 1];
        let nxh = nx / 2 + 1;
        let kx = (0..nxh)
            .map(|i| {
                if i == nx / 2 {
                    0.0
                } else {
                    2.0 * PI * i as f64 / lx
                }
            })
            .collect();
        let ky = (0..ny)
            .map(|j| {
                if j == ny / 2 {
                    0.0
                } else if j < ny / 2 {
                    2.0 * PI * j as f64 / ly
                } else {
                    2.0 * PI * (j as f64 - ny as f64) / ly
                }
            })
            .collect();
        Grid {
            nx,
            ny,
            nz,
            lx,
            ly,
            lz,
            dx: lx / nx as f64,
            dy: ly / ny as f64,
            stretching: s,
            z_w,
            z_c,
            dz_c,
            dz_w,
            kx,
            ky,
            first_level: 0,
        }
    }

    /// The levels `lo..hi` of this grid as a grid of their own (a z-slab with
    /// its halo planes, les::slab): local level k is level `lo + k` here, with
    /// the same heights and spacings; `lz` stays the domain's height. Local
    /// level 0 is the bed only if `lo` is 0, and the local top face is the
    /// domain's top only if `hi` is nz: the serial kernels then treat the
    /// slab's first and last levels as bed and top, so a slab keeps halo
    /// planes beyond the levels it owns and discards what they compute.
    pub fn levels(&self, lo: usize, hi: usize) -> Grid {
        assert!(lo < hi && hi <= self.nz, "levels {lo}..{hi} of {}", self.nz);
        Grid {
            nz: hi - lo,
            z_w: self.z_w[lo..=hi].to_vec(),
            z_c: self.z_c[lo..hi].to_vec(),
            dz_c: self.dz_c[lo..hi].to_vec(),
            dz_w: self.dz_w[lo..=hi].to_vec(),
            first_level: self.first_level + lo,
            ..self.clone()
        }
    }

    /// Whether local level 0 is the bed (the grid starts at global level 0).
    #[inline]
    pub fn starts_at_bed(&self) -> bool {
        self.first_level == 0
    }

    /// Number of non-negative x wavenumbers, nx/2 + 1.
    #[inline]
    pub fn nxh(&self) -> usize {
        self.nx / 2 + 1
    }

    /// Points of a physical plane.
    #[inline]
    pub fn plane(&self) -> usize {
        self.nx * self.ny
    }

    /// Coefficients of a spectral plane.
    #[inline]
    pub fn splane(&self) -> usize {
        self.nxh() * self.ny
    }

    /// Whether spectral index (ix, jy) is a Nyquist wavenumber (kept at zero).
    #[inline]
    pub fn is_nyquist(&self, ix: usize, jy: usize) -> bool {
        ix == self.nx / 2 || jy == self.ny / 2
    }

    /// Horizontal wavenumber magnitude squared of spectral index (ix, jy),
    /// the true value (also for the Nyquist wavenumbers).
    pub fn k2_true(&self, ix: usize, jy: usize) -> f64 {
        let kx = 2.0 * PI * ix as f64 / self.lx;
        let j = if jy <= self.ny / 2 {
            jy as f64
        } else {
            jy as f64 - self.ny as f64
        };
        let ky = 2.0 * PI * j / self.ly;
        kx * kx + ky * ky
    }

    /// Height of closure level k: the first uvp node for k = 0, face k above.
    /// The sub-grid model is evaluated on these levels (docs/model.md §5.4: at w
    /// nodes, and at z₁ where the wall model sets the gradient).
    #[inline]
    pub fn z_level(&self, k: usize) -> f64 {
        if k == 0 && self.starts_at_bed() {
            self.z_c[0]
        } else {
            self.z_w[k]
        }
    }

    /// Vertical spacing associated with closure level k (dz_c[0] at k = 0,
    /// the centre distance dz_w[k] above).
    #[inline]
    pub fn dz_level(&self, k: usize) -> f64 {
        if k == 0 && self.starts_at_bed() {
            self.dz_c[0]
        } else {
            self.dz_w[k]
        }
    }

    /// Grid filter width Δ = (dx dy dz)^{1/3} at closure level k.
    #[inline]
    pub fn filter_width(&self, k: usize) -> f64 {
        (self.dx * self.dy * self.dz_level(k)).cbrt()
    }

    /// Weight of the lower uvp node when interpolating linearly to face k
    /// (1 ≤ k < nz): f(z_w[k]) = g f_{k−1} + (1 − g) f_k.
    #[inline]
    pub fn face_weight_lower(&self, k: usize) -> f64 {
        0.5 * self.dz_c[k] / self.dz_w[k]
    }

    /// Weight of the lower uvp node in the energy-conserving average to face k
    /// used by the vertical advection term: (dz_c[k−1] f_{k−1} + dz_c[k] f_k) / (2 dz_w[k]).
    /// It equals ½ on a uniform grid and differs from linear interpolation by
    /// O(Δz²) on a smoothly stretched one.
    #[inline]
    pub fn face_weight_lower_conservative(&self, k: usize) -> f64 {
        0.5 * self.dz_c[k - 1] / self.dz_w[k]
    }

    /// Volume of the uvp cell at level k [m³].
    #[inline]
    pub fn volume_uvp(&self, k: usize) -> f64 {
        self.dx * self.dy * self.dz_c[k]
    }

    /// Volume of the w-node cell at face k (1 ≤ k < nz) [m³].
    #[inline]
    pub fn volume_w(&self, k: usize) -> f64 {
        self.dx * self.dy * self.dz_w[k]
    }

    /// Periodic horizontal position → (lower node index, fraction) for nodes at (i + ½) d.
    #[inline]
    pub fn locate_periodic(x: f64, d: f64, n: usize) -> (usize, usize, f64) {
        let s = x / d - 0.5;
        let f = crate::numerics::floor(s);
        let t = s - f;
        let i0 = (f as i64).rem_euclid(n as i64) as usize;
        let i1 = if i0 + 1 == n { 0 } else { i0 + 1 };
        (i0, i1, t)
    }

    /// Bracket `z` in the increasing node heights `zs`, clamped to the ends:
    /// returns (k0, k1, t) with f(z) ≈ (1 − t) f[k0] + t f[k1].
    #[inline]
    pub fn locate_clamped(zs: &[f64], z: f64) -> (usize, usize, f64) {
        Self::bracket(zs, z, 0)
    }

    /// [`Grid::locate_clamped`], the same result, for heights that are
    /// mostly in the lowest levels (the grains: nearly all their mass flies
    /// below the first w-face): it looks at the lowest
    /// [`NEAR_BED_SCAN`] brackets one by one before it bisects the rest.
    #[inline]
    pub fn locate_clamped_near_bed(zs: &[f64], z: f64) -> (usize, usize, f64) {
        Self::bracket(zs, z, NEAR_BED_SCAN)
    }

    #[inline(always)]
    fn bracket(zs: &[f64], z: f64, scan: usize) -> (usize, usize, f64) {
        let n = zs.len();
        if z.is_nan() || z <= zs[0] {
            return (0, 0, 0.0);
        }
        if z >= zs[n - 1] {
            return (n - 1, n - 1, 0.0);
        }
        // the first index with zs[i] > z, in 1..n-1: looked for one by one
        // in 1..scan_end, then by bisection (zs[0] ≤ z, so with no scan
        // this is the partition point of the whole slice)
        let scan_end = (1 + scan).min(n - 1);
        let mut k1 = 1;
        while k1 < scan_end && zs[k1] <= z {
            k1 += 1;
        }
        if k1 == scan_end {
            k1 += zs[scan_end..].partition_point(|&zi| zi <= z);
        }
        let k0 = k1 - 1;
        let t = (z - zs[k0]) / (zs[k1] - zs[k0]);
        (k0, k1, t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stretched_grid_is_monotone_refined_near_bed_and_closes() {
        let g = Grid::new(8, 8, 32, 1.0, 1.0, 2.0, 2.0);
        assert_eq!(g.z_w[0], 0.0);
        assert_eq!(g.z_w[32], 2.0);
        for k in 0..32 {
            assert!(g.dz_c[k] > 0.0);
            if k > 0 {
                assert!(g.dz_c[k] > g.dz_c[k - 1], "spacing grows upward");
            }
        }
        let sum: f64 = g.dz_c.iter().sum();
        assert!((sum - 2.0).abs() < 1e-12);
        // w-node volumes sum to the column as well (half cells at the ends)
        let sw: f64 = g.dz_w.iter().sum();
        assert!((sw - 2.0).abs() < 1e-12);
        let u = Grid::new(8, 8, 16, 1.0, 1.0, 2.0, 0.0);
        for k in 0..16 {
            assert!((u.dz_c[k] - 0.125).abs() < 1e-14);
        }
    }

    #[test]
    fn locate_periodic_wraps() {
        let (i0, i1, t) = Grid::locate_periodic(-0.01, 0.1, 10);
        assert_eq!((i0, i1), (9, 0));
        assert!((t - 0.4).abs() < 1e-12);
        let (i0, i1, t) = Grid::locate_periodic(0.05, 0.1, 10);
        assert_eq!((i0, i1), (0, 1));
        assert!(t.abs() < 1e-12);
    }

    #[test]
    fn the_near_bed_bracket_is_the_bisection_bracket() {
        let g = Grid::new(8, 8, 64, 6.4, 6.4, 6.4, 1.5);
        for zs in [
            &g.z_c[..],
            &g.z_w[..],
            &g.z_w[1..g.nz],
            &g.z_c[..3],
            &g.z_c[..2],
        ] {
            let mut heights: Vec<f64> = zs.to_vec();
            for w in zs.windows(2) {
                heights.extend([0.5 * (w[0] + w[1]), w[0].next_up(), w[1].next_down()]);
            }
            heights.extend([-1.0, 0.0, 1e-9, 7.0, f64::NAN, f64::INFINITY]);
            for z in heights {
                let (a, b, t) = Grid::locate_clamped(zs, z);
                let (c, d, u) = Grid::locate_clamped_near_bed(zs, z);
                assert_eq!((a, b, t.to_bits()), (c, d, u.to_bits()), "z = {z}");
            }
        }
    }

    #[test]
    fn locate_clamped_brackets() {
        let zs = [0.0, 1.0, 3.0];
        assert_eq!(Grid::locate_clamped(&zs, -1.0), (0, 0, 0.0));
        assert_eq!(Grid::locate_clamped(&zs, 5.0), (2, 2, 0.0));
        let (a, b, t) = Grid::locate_clamped(&zs, 2.0);
        assert_eq!((a, b), (1, 2));
        assert!((t - 0.5).abs() < 1e-15);
    }
}
