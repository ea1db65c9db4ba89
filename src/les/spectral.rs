//! Horizontal spectral operations: 2-D real FFTs of planes, derivatives,
//! the 3/2-rule padding of Orszag (1971) and sharp spectral test filters.
//!
//! A [`Fft2`] holds the plans (realfft R2C/C2R along x, rustfft along y),
//! made once; a [`Fft2Scratch`] holds the per-thread buffers, so transforms
//! allocate nothing. The forward transform is normalised by 1/(nx ny), so a
//! spectral coefficient is the Fourier amplitude and the mean mode is the
//! plane average; the inverse is unnormalised.

use super::grid::Grid;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Plans of the 2-D real FFT of an `nx × ny` plane.
#[derive(Clone)]
pub struct Fft2 {
    pub nx: usize,
    pub ny: usize,
    pub nxh: usize,
    r2c: Arc<dyn RealToComplex<f64>>,
    c2r: Arc<dyn ComplexToReal<f64>>,
    fwd_y: Arc<dyn Fft<f64>>,
    inv_y: Arc<dyn Fft<f64>>,
    scratch_len: usize,
}

impl std::fmt::Debug for Fft2 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Fft2({} x {})", self.nx, self.ny)
    }
}

/// Per-thread buffers of one [`Fft2`].
#[derive(Debug, Clone)]
pub struct Fft2Scratch {
    row: Vec<Complex64>,
    scratch: Vec<Complex64>,
}

impl Fft2 {
    pub fn new(nx: usize, ny: usize) -> Fft2 {
        let mut rp = RealFftPlanner::<f64>::new();
        let mut cp = FftPlanner::<f64>::new();
        let r2c = rp.plan_fft_forward(nx);
        let c2r = rp.plan_fft_inverse(nx);
        let fwd_y = cp.plan_fft_forward(ny);
        let inv_y = cp.plan_fft_inverse(ny);
        let scratch_len = r2c
            .get_scratch_len()
            .max(c2r.get_scratch_len())
            .max(fwd_y.get_inplace_scratch_len())
            .max(inv_y.get_inplace_scratch_len());
        Fft2 {
            nx,
            ny,
            nxh: nx / 2 + 1,
            r2c,
            c2r,
            fwd_y,
            inv_y,
            scratch_len,
        }
    }

    pub fn scratch(&self) -> Fft2Scratch {
        Fft2Scratch {
            row: vec![Complex64::new(0.0, 0.0); self.nxh],
            scratch: vec![Complex64::new(0.0, 0.0); self.scratch_len],
        }
    }

    /// Length of a spectral plane, (nx/2 + 1) ny.
    pub fn spec_len(&self) -> usize {
        self.nxh * self.ny
    }

    /// Forward transform of the physical plane `phys` (destroyed) into `spec`,
    /// normalised by 1/(nx ny). Only the x-wavenumber columns `0..ncols` are
    /// computed; the others are set to zero.
    pub fn forward(
        &self,
        phys: &mut [f64],
        spec: &mut [Complex64],
        ncols: usize,
        ws: &mut Fft2Scratch,
    ) {
        let (nx, ny) = (self.nx, self.ny);
        debug_assert_eq!(phys.len(), nx * ny);
        debug_assert_eq!(spec.len(), self.nxh * ny);
        let scale = 1.0 / (nx * ny) as f64;
        for j in 0..ny {
            let r = self.r2c.process_with_scratch(
                &mut phys[j * nx..(j + 1) * nx],
                &mut ws.row,
                &mut ws.scratch,
            );
            debug_assert!(r.is_ok());
            for (ix, c) in ws.row[..ncols].iter().enumerate() {
                spec[ix * ny + j] = c * scale;
            }
        }
        spec[ncols * ny..].fill(Complex64::new(0.0, 0.0));
        self.fwd_y
            .process_with_scratch(&mut spec[..ncols * ny], &mut ws.scratch);
    }

    /// Inverse transform of `spec` (destroyed) into the physical plane `phys`.
    /// The columns `ncols..` are taken as zero (and not read).
    pub fn inverse(
        &self,
        spec: &mut [Complex64],
        phys: &mut [f64],
        ncols: usize,
        ws: &mut Fft2Scratch,
    ) {
        let (nx, ny) = (self.nx, self.ny);
        debug_assert_eq!(phys.len(), nx * ny);
        self.inv_y
            .process_with_scratch(&mut spec[..ncols * ny], &mut ws.scratch);
        for j in 0..ny {
            for ix in 0..ncols {
                ws.row[ix] = spec[ix * ny + j];
            }
            ws.row[ncols..].fill(Complex64::new(0.0, 0.0));
            // A real plane has real DC and Nyquist x-columns; drop round-off.
            ws.row[0].im = 0.0;
            if nx % 2 == 0 {
                ws.row[self.nxh - 1].im = 0.0;
            }
            let r = self.c2r.process_with_scratch(
                &mut ws.row,
                &mut phys[j * nx..(j + 1) * nx],
                &mut ws.scratch,
            );
            debug_assert!(r.is_ok());
        }
    }
}

/// The normal and the 3/2-padded transforms of one grid, with padding maps.
#[derive(Debug, Clone)]
pub struct Spectral {
    pub fft: Fft2,
    pub fftp: Fft2,
    /// Padded plane size, 3nx/2 × 3ny/2.
    pub mx: usize,
    pub my: usize,
}

impl Spectral {
    pub fn new(g: &Grid) -> Spectral {
        let mx = 3 * g.nx / 2;
        let my = 3 * g.ny / 2;
        Spectral {
            fft: Fft2::new(g.nx, g.ny),
            fftp: Fft2::new(mx, my),
            mx,
            my,
        }
    }

    /// Points of a padded physical plane.
    pub fn pplane(&self) -> usize {
        self.mx * self.my
    }

    /// Coefficients of a padded spectral plane.
    pub fn psplane(&self) -> usize {
        self.fftp.spec_len()
    }

    /// Copy the (Nyquist-free) coefficients of `src` into the padded spectral
    /// plane `dst` (3/2 rule: the added wavenumbers are zero). Only the
    /// x-columns `0..nx/2` of `dst` are written; the padded inverse treats the
    /// rest as zero.
    pub fn pad(&self, src: &[Complex64], dst: &mut [Complex64]) {
        let (ny, my) = (self.fft.ny, self.my);
        let nxc = self.fft.nx / 2;
        let zero = Complex64::new(0.0, 0.0);
        for ix in 0..nxc {
            let s = &src[ix * ny..(ix + 1) * ny];
            let d = &mut dst[ix * my..(ix + 1) * my];
            d[..ny / 2].copy_from_slice(&s[..ny / 2]);
            d[ny / 2..my - ny / 2 + 1].fill(zero);
            d[my - ny / 2 + 1..].copy_from_slice(&s[ny / 2 + 1..]);
        }
    }

    /// Inverse of [`Spectral::pad`]: keep the grid's wavenumbers of the padded
    /// spectral plane `src`, set the Nyquist wavenumbers to zero.
    pub fn truncate(&self, src: &[Complex64], dst: &mut [Complex64]) {
        let (ny, my) = (self.fft.ny, self.my);
        let nxc = self.fft.nx / 2;
        let zero = Complex64::new(0.0, 0.0);
        for ix in 0..nxc {
            let s = &src[ix * my..(ix + 1) * my];
            let d = &mut dst[ix * ny..(ix + 1) * ny];
            d[..ny / 2].copy_from_slice(&s[..ny / 2]);
            d[ny / 2] = zero;
            d[ny / 2 + 1..].copy_from_slice(&s[my - ny / 2 + 1..]);
        }
        dst[nxc * ny..].fill(zero);
    }

    /// Spectral plane → padded physical plane (3/2 grid). `tmp` is a padded
    /// spectral scratch plane.
    pub fn to_padded(
        &self,
        src: &[Complex64],
        tmp: &mut [Complex64],
        out: &mut [f64],
        ws: &mut Fft2Scratch,
    ) {
        self.pad(src, tmp);
        self.fftp.inverse(tmp, out, self.fft.nx / 2, ws);
    }

    /// Padded physical plane (destroyed) → truncated spectral plane.
    pub fn from_padded(
        &self,
        phys: &mut [f64],
        tmp: &mut [Complex64],
        out: &mut [Complex64],
        ws: &mut Fft2Scratch,
    ) {
        self.fftp.forward(phys, tmp, self.fft.nx / 2, ws);
        self.truncate(tmp, out);
    }
}

/// Multiply by i k: (a + i b) i k = −k b + i k a.
#[inline(always)]
pub fn ik(k: f64, c: Complex64) -> Complex64 {
    Complex64::new(-k * c.im, k * c.re)
}

/// Set the Nyquist wavenumbers of a spectral plane to zero.
pub fn zero_nyquist(g: &Grid, s: &mut [Complex64]) {
    let ny = g.ny;
    let zero = Complex64::new(0.0, 0.0);
    for ix in 0..g.nxh() {
        if ix == g.nx / 2 {
            s[ix * ny..(ix + 1) * ny].fill(zero);
        } else {
            s[ix * ny + ny / 2] = zero;
        }
    }
}

/// A random spectral field on every level, as the LES keeps its fields:
/// zero at the Nyquist modes, zero in the redundant half of the kx = 0
/// column, and with `bed_face_zero` zero on level 0 (w at the bed).
/// Uniform values in ±½ from a 64-bit LCG seeded by `seed`, the same on
/// every machine: test and bench input, not physics.
pub fn random_spectral_field(g: &Grid, seed: u64, bed_face_zero: bool) -> Vec<Complex64> {
    let ns = g.splane();
    let mut lcg = crate::numerics::lcg_uniform(seed);
    let mut uniform = move || lcg() - 0.5;
    let mut a = vec![Complex64::new(0.0, 0.0); g.nz * ns];
    for k in 0..g.nz {
        for ix in 0..g.nxh() {
            for jy in 0..g.ny {
                if g.is_nyquist(ix, jy) || (bed_face_zero && k == 0) || (ix == 0 && jy > g.ny / 2) {
                    continue;
                }
                a[k * ns + ix * g.ny + jy] = Complex64::new(uniform(), uniform());
            }
        }
    }
    a
}

/// A sharp circular spectral cutoff k_h < π / (α Δ_h), Δ_h = √(dx dy)
/// (the LASD test filters, docs/model.md §5.4: α = 2 for the 2Δ filter, 4 for 4Δ).
#[derive(Debug, Clone)]
pub struct SpectralFilter {
    /// 1 inside the cutoff, 0 outside, per spectral index.
    pub mask: Vec<f64>,
    /// Number of x-wavenumber columns with a non-zero entry.
    pub ncols: usize,
}

impl SpectralFilter {
    pub fn new(g: &Grid, alpha: f64) -> SpectralFilter {
        let dh = (g.dx * g.dy).sqrt();
        let kc = std::f64::consts::PI / (alpha * dh);
        let mut mask = vec![0.0; g.splane()];
        let mut ncols = 0;
        for ix in 0..g.nxh() {
            for jy in 0..g.ny {
                if g.is_nyquist(ix, jy) {
                    continue;
                }
                let k = (g.kx[ix] * g.kx[ix] + g.ky[jy] * g.ky[jy]).sqrt();
                if k < kc {
                    mask[ix * g.ny + jy] = 1.0;
                    ncols = ncols.max(ix + 1);
                }
            }
        }
        SpectralFilter {
            mask,
            ncols: ncols.max(1),
        }
    }

    /// `dst = filter(src)` on the columns `0..ncols` (the rest is not needed
    /// by the inverse transform with `ncols`).
    #[inline]
    pub fn apply(&self, src: &[Complex64], dst: &mut [Complex64], ny: usize) {
        let n = self.ncols * ny;
        for ((d, s), m) in dst[..n].iter_mut().zip(&src[..n]).zip(&self.mask[..n]) {
            *d = s * *m;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn field(g: &Grid, f: impl Fn(f64, f64) -> f64) -> Vec<f64> {
        let mut v = vec![0.0; g.plane()];
        for j in 0..g.ny {
            for i in 0..g.nx {
                let x = (i as f64 + 0.5) * g.dx;
                let y = (j as f64 + 0.5) * g.dy;
                v[i + g.nx * j] = f(x, y);
            }
        }
        v
    }

    #[test]
    fn forward_inverse_round_trip_and_mean() {
        let g = Grid::new(12, 8, 4, 2.0, 1.0, 1.0, 0.0);
        let s = Spectral::new(&g);
        let mut ws = s.fft.scratch();
        let f = field(&g, |x, y| {
            3.0 + (2.0 * PI * x / 2.0).sin() * (4.0 * PI * y).cos()
        });
        let mut a = f.clone();
        let mut sp = vec![Complex64::new(0.0, 0.0); g.splane()];
        s.fft.forward(&mut a, &mut sp, g.nxh(), &mut ws);
        assert!((sp[0].re - 3.0).abs() < 1e-13);
        let mut b = vec![0.0; g.plane()];
        s.fft.inverse(&mut sp, &mut b, g.nxh(), &mut ws);
        for (p, q) in f.iter().zip(&b) {
            assert!((p - q).abs() < 1e-12);
        }
    }

    #[test]
    fn padded_round_trip_is_identity_on_band_limited_fields() {
        let g = Grid::new(8, 12, 4, 1.0, 1.5, 1.0, 0.0);
        let s = Spectral::new(&g);
        let mut ws = s.fft.scratch();
        let mut wsp = s.fftp.scratch();
        let f = field(&g, |x, y| {
            (2.0 * PI * 3.0 * x).cos() + (2.0 * PI * 5.0 * y / 1.5).sin()
        });
        let mut a = f.clone();
        let mut sp = vec![Complex64::new(0.0, 0.0); g.splane()];
        s.fft.forward(&mut a, &mut sp, g.nxh(), &mut ws);
        let mut tmp = vec![Complex64::new(0.0, 0.0); s.psplane()];
        let mut fine = vec![0.0; s.pplane()];
        s.to_padded(&sp, &mut tmp, &mut fine, &mut wsp);
        // values on the fine grid are the band-limited interpolant
        let (dxf, dyf) = (1.0 / s.mx as f64, 1.5 / s.my as f64);
        for j in 0..s.my {
            for i in 0..s.mx {
                let x = (i as f64 + 0.5 * s.mx as f64 / g.nx as f64) * dxf;
                let y = (j as f64 + 0.5 * s.my as f64 / g.ny as f64) * dyf;
                let e = (2.0 * PI * 3.0 * x).cos() + (2.0 * PI * 5.0 * y / 1.5).sin();
                assert!((fine[i + s.mx * j] - e).abs() < 1e-12, "{i} {j}");
            }
        }
        let mut back = vec![Complex64::new(0.0, 0.0); g.splane()];
        s.from_padded(&mut fine, &mut tmp, &mut back, &mut wsp);
        for (p, q) in sp.iter().zip(&back) {
            assert!((p - q).norm() < 1e-13);
        }
    }

    #[test]
    fn dealiased_product_has_no_aliasing() {
        // cos(3x)·cos(3x) on nx = 8: the product's 6-mode aliases onto 2 without padding
        let g = Grid::new(8, 8, 4, 2.0 * PI, 2.0 * PI, 1.0, 0.0);
        let s = Spectral::new(&g);
        let mut ws = s.fft.scratch();
        let mut wsp = s.fftp.scratch();
        let mut a = field(&g, |x, _| (3.0 * x).cos());
        let mut sp = vec![Complex64::new(0.0, 0.0); g.splane()];
        s.fft.forward(&mut a, &mut sp, g.nxh(), &mut ws);
        let mut tmp = vec![Complex64::new(0.0, 0.0); s.psplane()];
        let mut fine = vec![0.0; s.pplane()];
        s.to_padded(&sp, &mut tmp, &mut fine, &mut wsp);
        for v in fine.iter_mut() {
            *v *= *v;
        }
        let mut out = vec![Complex64::new(0.0, 0.0); g.splane()];
        s.from_padded(&mut fine, &mut tmp, &mut out, &mut wsp);
        // cos² = ½ + ½ cos 6x: the 6-mode is beyond the grid, only the mean survives
        for (idx, c) in out.iter().enumerate() {
            let e = if idx == 0 { 0.5 } else { 0.0 };
            assert!((c.re - e).abs() < 1e-14 && c.im.abs() < 1e-14, "{idx} {c}");
        }
    }

    #[test]
    fn filter_keeps_low_and_drops_high_wavenumbers() {
        let g = Grid::new(16, 16, 4, 2.0 * PI, 2.0 * PI, 1.0, 0.0);
        let f2 = SpectralFilter::new(&g, 2.0);
        // cutoff π/(2 dx) = 4: k = 3 kept, k = 5 dropped
        assert_eq!(f2.mask[3 * g.ny], 1.0);
        assert_eq!(f2.mask[5 * g.ny], 0.0);
        assert_eq!(f2.mask[0], 1.0);
        assert_eq!(f2.ncols, 4);
    }
}
