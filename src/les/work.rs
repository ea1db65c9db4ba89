//! Per-thread scratch, made once: FFT buffers and temporary planes, so that
//! a step allocates nothing. Plane-parallel passes borrow the scratch of the
//! rayon worker they run on.

use super::grid::Grid;
use super::spectral::{Fft2, Fft2Scratch, Spectral};
use rustfft::num_complex::Complex64;
use std::sync::Mutex;
use std::time::Instant;

/// Physical temporary planes a worker owns (the LASD update needs the most).
pub const PHYS_TEMPS: usize = 38;
/// Spectral temporary planes a worker owns.
pub const SPEC_TEMPS: usize = 10;

/// FFT scratch with an optional timer of the time spent in transforms.
#[derive(Debug)]
pub struct FftCtx {
    ws: Fft2Scratch,
    wsp: Fft2Scratch,
    /// Nanoseconds spent in transforms since the last reset (when profiling).
    pub ns: u64,
    pub profiling: bool,
}

impl FftCtx {
    #[inline]
    fn time<R>(&mut self, f: impl FnOnce(&mut Fft2Scratch, &mut Fft2Scratch) -> R) -> R {
        if self.profiling {
            let t = Instant::now();
            let r = f(&mut self.ws, &mut self.wsp);
            self.ns += t.elapsed().as_nanos() as u64;
            r
        } else {
            f(&mut self.ws, &mut self.wsp)
        }
    }

    /// Forward normal-size transform (input destroyed), columns `0..ncols`.
    #[inline]
    pub fn fwd(&mut self, f: &Fft2, phys: &mut [f64], spec: &mut [Complex64], ncols: usize) {
        self.time(|ws, _| f.forward(phys, spec, ncols, ws));
    }

    /// Inverse normal-size transform (input destroyed), columns `0..ncols`.
    #[inline]
    pub fn inv(&mut self, f: &Fft2, spec: &mut [Complex64], phys: &mut [f64], ncols: usize) {
        self.time(|ws, _| f.inverse(spec, phys, ncols, ws));
    }

    /// Spectral plane → 3/2-padded physical plane.
    #[inline]
    pub fn to_padded(
        &mut self,
        s: &Spectral,
        src: &[Complex64],
        tmp: &mut [Complex64],
        out: &mut [f64],
    ) {
        self.time(|_, wsp| s.to_padded(src, tmp, out, wsp));
    }

    /// 3/2-padded physical plane (destroyed) → truncated spectral plane.
    #[inline]
    pub fn from_padded(
        &mut self,
        s: &Spectral,
        phys: &mut [f64],
        tmp: &mut [Complex64],
        out: &mut [Complex64],
    ) {
        self.time(|_, wsp| s.from_padded(phys, tmp, out, wsp));
    }
}

/// Scratch of one worker.
#[derive(Debug)]
pub struct Work {
    pub fx: FftCtx,
    /// Spectral temporaries, `SPEC_TEMPS` planes.
    pub spec: Vec<Complex64>,
    /// Padded spectral temporary.
    pub spad: Vec<Complex64>,
    /// Padded physical temporary.
    pub fine: Vec<f64>,
    /// Physical temporaries, `PHYS_TEMPS` planes.
    pub phys: Vec<f64>,
}

impl Work {
    pub fn new(g: &Grid, s: &Spectral) -> Work {
        let zero = Complex64::new(0.0, 0.0);
        Work {
            fx: FftCtx {
                ws: s.fft.scratch(),
                wsp: s.fftp.scratch(),
                ns: 0,
                profiling: false,
            },
            spec: vec![zero; SPEC_TEMPS * g.splane()],
            spad: vec![zero; s.psplane()],
            fine: vec![0.0; s.pplane()],
            phys: vec![0.0; PHYS_TEMPS * g.plane()],
        }
    }
}

/// One [`Work`] per rayon worker, each behind an (uncontended) lock.
#[derive(Debug)]
pub struct Pool {
    works: Vec<Mutex<Work>>,
}

impl Pool {
    pub fn new(g: &Grid, s: &Spectral) -> Pool {
        let n = rayon::current_num_threads().clamp(1, g.nz.max(1));
        Pool {
            works: (0..n).map(|_| Mutex::new(Work::new(g, s))).collect(),
        }
    }

    /// Run `f` with the scratch of the calling worker. Passes never nest
    /// parallel calls inside `f`, so a worker never waits on its own lock.
    #[inline]
    pub fn with<R>(&self, f: impl FnOnce(&mut Work) -> R) -> R {
        let i = rayon::current_thread_index().unwrap_or(0) % self.works.len();
        let mut w = self.works[i].lock().unwrap_or_else(|e| e.into_inner());
        f(&mut w)
    }

    /// Switch the FFT timers on or off and reset them.
    pub fn set_profiling(&self, on: bool) {
        for w in &self.works {
            let mut w = w.lock().unwrap_or_else(|e| e.into_inner());
            w.fx.profiling = on;
            w.fx.ns = 0;
        }
    }

    /// Total time spent in FFTs by all workers since the last reset [ns].
    pub fn fft_ns(&self) -> u64 {
        self.works
            .iter()
            .map(|w| w.lock().unwrap_or_else(|e| e.into_inner()).fx.ns)
            .sum()
    }
}
