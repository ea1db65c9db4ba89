//! How much memory a scene's flow needs, estimated before anything is
//! allocated: an LES grid that the validator accepts (up to 4096³) can need
//! terabytes, and the allocator then aborts the process ("memory allocation
//! failed") instead of returning an error. The driver's caller compares the
//! estimate with the memory available and refuses with one clear line.
//!
//! The LES count follows `LesFlow::new`, `Sgs::new`, `Pressure::new` and
//! `work::Pool` array by array (see the comments); the parcels are left out
//! (they grow with the saltation actually present, up to `run.max_parcels`),
//! and so are the O(nz) profiles and statistics.

use super::driver::resolve_model;
use crate::les::{advection::FINE_FIELDS, work};
use crate::scene::{Closure, FlowModel, ForceSumMode, Scene};

const F64: u64 = 8;
const C64: u64 = 16;

/// Bytes the flow of `scene` allocates (the model `auto` resolved as the
/// driver resolves it).
pub fn estimate_memory_bytes(scene: &Scene) -> u64 {
    match resolve_model(scene) {
        FlowModel::Les => les_bytes(scene),
        // The column: a handful of nz-long profiles (u, stress, forces,
        // conductances, mixing lengths, grid): kilobytes.
        FlowModel::Column | FlowModel::Auto => 16 * (scene.column.nz.max(0) as u64 + 1) * F64,
        FlowModel::Prescribed => 0,
    }
}

fn les_bytes(scene: &Scene) -> u64 {
    let (nx, ny, nz) = (
        scene.les.nx.max(0) as u64,
        scene.les.ny.max(0) as u64,
        scene.les.nz.max(0) as u64,
    );
    let plane = nx * ny; // physical plane
    let splane = (nx / 2 + 1) * ny; // spectral plane (real-to-complex in x)
    let (mx, my) = (3 * nx / 2, 3 * ny / 2); // 3/2-padded plane (dealiasing)
    let pplane = mx * my;
    let psplane = (mx / 2 + 1) * my;
    // LesFlow::new: u, v, w, ru, rv, rw, ru_old, rv_old, rw_old, phi (spectral).
    let spectral_state = 10 * nz * splane * C64;
    // tau: six SGS-stress components, spectral.
    let tau = 6 * nz * splane * C64;
    // up, vp, wp, sabs; strain (6 components); src (3 components): physical.
    let physical = (4 + 6 + 3) * nz * plane * F64;
    // fine: FINE_FIELDS padded planes per level.
    let fine = FINE_FIELDS as u64 * nz * pplane * F64;
    // Sgs::new with LASD: C², F_LM F_MM F_QN F_NN (f_avg) and their next values.
    let lasd = match scene.les.closure {
        Closure::Lasd => (1 + 4 + 4) * nz * plane * F64,
        Closure::Smagorinsky => 0,
    };
    // coupling::ForceSums with les.force_sums = "exact": the exact sums of
    // the grain forces, 3 components of 16 bytes per node (each thread's
    // block of them covers only the levels the parcels reach, a few near the
    // bed, and is not counted).
    let force_sums = match scene.les.force_sums {
        ForceSumMode::Exact => 3 * nz * plane * 16,
        ForceSumMode::Float => 0,
    };
    // Pressure::new: the tridiagonal inverse and c' per spectral mode.
    let pressure = 2 * nz * splane * F64;
    // work::Pool: one Work per rayon worker (at most nz): spectral and
    // physical temporaries of one plane each, a padded plane of each kind.
    let workers = (rayon::current_num_threads() as u64).clamp(1, nz.max(1));
    let work = workers
        * (work::SPEC_TEMPS as u64 * splane * C64
            + psplane * C64
            + pplane * F64
            + work::PHYS_TEMPS as u64 * plane * F64);
    spectral_state + tau + physical + fine + lasd + force_sums + pressure + work
}

#[cfg(test)]
mod tests {
    use super::*;

    fn les(nx: i64, nz: i64, closure: &str) -> Scene {
        Scene::default()
            .with_overrides(&[
                "flow.model=les".to_string(),
                format!("les.nx={nx}"),
                format!("les.ny={nx}"),
                format!("les.nz={nz}"),
                format!("les.closure={closure}"),
            ])
            .unwrap()
    }

    #[test]
    fn the_estimate_scales_with_the_grid_and_the_closure() {
        let small = estimate_memory_bytes(&les(32, 64, "smagorinsky"));
        let lasd = estimate_memory_bytes(&les(32, 64, "lasd"));
        assert!(lasd > small && small > 0);
        // 512³ with LASD: tens of gigabytes (about 190 words per grid point).
        let big = estimate_memory_bytes(&les(512, 512, "lasd"));
        assert!(big > 40 << 30 && big < 80 << 30, "{big}");
        // 4096³ does not fit any machine; the arithmetic does not overflow.
        assert!(estimate_memory_bytes(&les(4096, 4096, "lasd")) > 1 << 40);
        // The column needs next to nothing.
        assert!(estimate_memory_bytes(&Scene::default()) < 1 << 20);
    }
}
