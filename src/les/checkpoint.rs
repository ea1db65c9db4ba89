//! Checkpoints of the LES: raw little-endian f64 after a small header.
//!
//! Layout: the magic `SALTLES1`, then u64 words (format version, nx, ny, nz,
//! closure, steps, flags), then f64 scalars (lx, ly, lz, stretching, z₀,
//! time, previous dt, Δt_L, the pending particle force, the diffusion rate),
//! then the arrays, each as a u64 length followed by its f64 values:
//! u, v, w and the Adams–Bashforth history (spectral, re/im pairs), C²_Δ and
//! F_LM, F_MM, F_QN, F_NN, the pending particle source, and the stress
//! statistics. Everything else is recomputed from these on restore, by the
//! same code as after a step, so a restored flow continues bit-identically.

use super::LesFlow;
use crate::comm::{as_reals, as_reals_mut};
use crate::flow::codec::{StateReader, StateWriter};
use crate::flow::StateError;
use crate::scene::Closure;

const MAGIC: &[u8; 8] = b"SALTLES1";
const VERSION: u64 = 1;

fn closure_code(c: Closure) -> u64 {
    match c {
        Closure::Lasd => 0,
        Closure::Smagorinsky => 1,
    }
}

impl LesFlow {
    /// Every value that affects the future of the flow, as bytes.
    pub fn save_state(&self) -> Vec<u8> {
        let g = &self.grid;
        let mut w = StateWriter::with_capacity(16 * 10 * g.nz * g.splane() + 1024);
        w.bytes(MAGIC);
        for x in [
            VERSION,
            g.nx as u64,
            g.ny as u64,
            g.nz as u64,
            closure_code(self.cfg.closure),
            self.steps,
            self.have_history as u64,
            self.sgs.initialized as u64,
            self.has_src as u64,
        ] {
            w.word(x);
        }
        for x in [
            g.lx,
            g.ly,
            g.lz,
            g.stretching,
            self.cfg.z0,
            self.time,
            self.dt_prev,
            self.sgs.lag_dt,
            self.pending[0],
            self.pending[1],
            self.pending[2],
            self.visc_rate,
        ] {
            w.number(x);
        }
        for a in [
            &self.u,
            &self.v,
            &self.w,
            &self.ru_old,
            &self.rv_old,
            &self.rw_old,
        ] {
            w.reals(as_reals(a));
        }
        w.reals(&self.sgs.c2);
        w.reals(&self.sgs.f_avg);
        w.reals(&self.src);
        let flat: Vec<f64> = self
            .stats
            .iter()
            .flat_map(|s| [s.resolved[0], s.resolved[1], s.sgs[0], s.sgs[1], s.nu_max])
            .collect();
        w.reals(&flat);
        w.finish()
    }

    /// Restore a state written by [`LesFlow::save_state`] of a flow with the
    /// same grid and closure. A malformed checkpoint leaves the flow unchanged.
    pub fn restore_state(&mut self, bytes: &[u8]) -> Result<(), StateError> {
        let mut r = StateReader::new(bytes);
        if !r.magic(MAGIC) {
            return Err(StateError::NotThisFlow { flow: "LES" });
        }
        // Parse into a copy so a bad checkpoint leaves `self` untouched.
        let version = r.word()?;
        if version != VERSION {
            return Err(StateError::Version {
                flow: "LES",
                found: version,
                expected: VERSION,
            });
        }
        let g = &self.grid;
        let dims = [r.word()?, r.word()?, r.word()?];
        if dims != [g.nx as u64, g.ny as u64, g.nz as u64] {
            return Err(StateError::Mismatch {
                what: "grid",
                saved: format!("{}x{}x{}", dims[0], dims[1], dims[2]),
                this: format!("{}x{}x{}", g.nx, g.ny, g.nz),
            });
        }
        let closure = r.word()?;
        if closure != closure_code(self.cfg.closure) {
            return Err(StateError::Mismatch {
                what: "closure code",
                saved: closure.to_string(),
                this: format!(
                    "{} ({:?})",
                    closure_code(self.cfg.closure),
                    self.cfg.closure
                ),
            });
        }
        let steps = r.word()?;
        let have_history = r.word()? != 0;
        let initialized = r.word()? != 0;
        let has_src = r.word()? != 0;
        let geo = [
            r.number()?,
            r.number()?,
            r.number()?,
            r.number()?,
            r.number()?,
        ];
        let mine = [g.lx, g.ly, g.lz, g.stretching, self.cfg.z0];
        if geo != mine {
            return Err(StateError::Mismatch {
                what: "geometry (lx, ly, lz, stretching, z0)",
                saved: format!("{geo:?}"),
                this: format!("{mine:?}"),
            });
        }
        let time = r.number()?;
        let dt_prev = r.number()?;
        let lag_dt = r.number()?;
        let pending = [r.number()?, r.number()?, r.number()?];
        let visc_rate = r.number()?;
        let mut u = self.u.clone();
        let mut v = self.v.clone();
        let mut w = self.w.clone();
        let mut ru = self.ru_old.clone();
        let mut rv = self.rv_old.clone();
        let mut rw = self.rw_old.clone();
        r.reals_into("u", as_reals_mut(&mut u))?;
        r.reals_into("v", as_reals_mut(&mut v))?;
        r.reals_into("w", as_reals_mut(&mut w))?;
        r.reals_into("ru", as_reals_mut(&mut ru))?;
        r.reals_into("rv", as_reals_mut(&mut rv))?;
        r.reals_into("rw", as_reals_mut(&mut rw))?;
        let mut c2 = self.sgs.c2.clone();
        let mut f_avg = self.sgs.f_avg.clone();
        let mut src = self.src.clone();
        let mut flat = vec![0.0; 5 * self.stats.len()];
        r.reals_into("C2", &mut c2)?;
        r.reals_into("F", &mut f_avg)?;
        r.reals_into("source", &mut src)?;
        r.reals_into("stats", &mut flat)?;
        r.finish()?;
        self.steps = steps;
        self.have_history = have_history;
        self.sgs.initialized = initialized;
        self.has_src = has_src;
        self.time = time;
        self.dt_prev = dt_prev;
        self.sgs.lag_dt = lag_dt;
        self.pending = pending;
        self.u = u;
        self.v = v;
        self.w = w;
        self.ru_old = ru;
        self.rv_old = rv;
        self.rw_old = rw;
        self.sgs.c2 = c2;
        self.sgs.f_avg = f_avg;
        self.src = src;
        for (s, f) in self.stats.iter_mut().zip(flat.chunks(5)) {
            s.resolved = [f[0], f[1]];
            s.sgs = [f[2], f[3]];
            s.nu_max = f[4];
        }
        if let Some(e) = self.refresh() {
            return Err(StateError::NotFinite {
                what: e.to_string(),
            });
        }
        self.collect_stats();
        self.visc_rate = visc_rate;
        Ok(())
    }
}
