#!/usr/bin/env python3
"""Projected strong scaling of the MPI LES on a long domain (docs/distributed.md).

    python3 validation/scaling-projection.py [NX NY NZ [GBYTES_PER_S]]
    (default 256 64 128 and 10 GB/s)

A cost model, not a measurement. Its inputs:
- LEVEL_MS: the measured flow cost of one 64x64 level per step on one core
  (benches/slab_scaling.rs, 1 rank: about 128 ms per step over 128 levels),
  scaled by the plane's size;
- HALO_LEVELS: each interior z-slab computes its own levels plus 2 halo
  levels each way (docs/distributed.md, "The whole LES step on one slab");
- the communication counts of the z-slab step (two transposes of one scalar
  field for the pressure, halos of about 10 fields per slab edge) and, for a
  second split in y within each slab's group, one all-to-all within the group
  for each of about PLANE_TRANSPOSES plane-FFT fields per step;
- an assumed network: BANDWIDTH bytes per second per rank and LATENCY per
  message.
z-slabs are the decomposition that is built; z-by-y is projected only.
"""
import sys

LEVEL_MS = 1.0  # one 64x64 level, one step, one core [ms]
HALO_LEVELS = 4  # computed beyond an interior slab's own levels
HALO_FIELDS = 10  # fields exchanged per slab edge per step
PLANE_TRANSPOSES = 30  # plane-FFT fields per step that a y-split must transpose
BANDWIDTH = 10e9  # bytes per second per rank (assumed)
LATENCY = 2e-6  # seconds per message (assumed)
REAL = 8  # bytes


def project(nx, ny, nz, pz, py, bandwidth):
    """Per-step cost on pz x py ranks: (computed levels, compute s, bytes, network s)."""
    plane_ms = LEVEL_MS * nx * ny / (64 * 64)
    owned = nz / pz
    computed = owned + (HALO_LEVELS if pz > 1 else 0)
    compute = computed * plane_ms / py / 1e3
    points = nx * ny * nz
    ranks = pz * py
    # Pressure: two all-to-all transposes of one scalar field over all ranks.
    sent = 2 * REAL * points / ranks * (ranks - 1) / ranks
    messages = 2 * (ranks - 1)
    # Halos: both edges of a slab, each rank holding 1/py of the plane.
    if pz > 1:
        sent += 2 * HALO_FIELDS * nx * ny / py * REAL
        messages += 2 * HALO_FIELDS
    # The y-split: every plane-FFT field of every computed level, within the group.
    if py > 1:
        sent += PLANE_TRANSPOSES * computed * nx * ny / py * REAL * (py - 1) / py
        messages += PLANE_TRANSPOSES * (py - 1)
    network = sent / bandwidth + messages * LATENCY
    return computed, compute, sent, network


def main():
    nx, ny, nz = (int(a) for a in sys.argv[1:4]) if len(sys.argv) >= 4 else (256, 64, 128)
    bandwidth = float(sys.argv[4]) * 1e9 if len(sys.argv) >= 5 else BANDWIDTH
    serial = nz * LEVEL_MS * nx * ny / (64 * 64) / 1e3
    print(f"grid {nx}x{ny}x{nz}: one core {1e3 * serial:.0f} ms per step; network {bandwidth / 1e9:g} GB/s per rank, {1e6 * LATENCY:g} us per message")
    print("For each rank count: the z-slab split (built) where the grid allows it,")
    print("then the best split in z and y (projected only).")
    print("| ranks | split (z x y) | levels owned / computed | compute per step | sent per rank | network | speed-up | efficiency |")
    print("|---|---|---|---|---|---|---|---|")
    for ranks in (8, 16, 32, 64, 128, 256, 512):
        rows = []
        for pz in range(1, nz // 2 + 1):
            if ranks % pz or nz % pz or ny % (ranks // pz):
                continue
            py = ranks // pz
            computed, compute, sent, network = project(nx, ny, nz, pz, py, bandwidth)
            rows.append((serial / (compute + network), pz, py, nz // pz, computed, compute, sent, network))
        slab = [r for r in rows if r[2] == 1]
        best = max(rows)
        for row in slab + ([best] if best not in slab else []):
            speed_up, pz, py, owned, computed, compute, sent, network = row
            print(
                f"| {ranks} | {pz} x {py} | {owned} / {computed:g} | {1e3 * compute:.1f} ms "
                f"| {sent / 1e6:.1f} MB | {1e3 * network:.1f} ms | {speed_up:.1f} | {speed_up / ranks:.2f} |"
            )


if __name__ == "__main__":
    main()
