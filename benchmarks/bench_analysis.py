"""Speed of analysis.measure on large beds, and accuracy of the sphere-box quadrature.

    OMP_NUM_THREADS=1 /usr/bin/python3 benchmarks/bench_analysis.py [--sizes 10000 100000] [--json F]
    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/bench_analysis.py --sizes 100000 1000000 \
        --json reports/scale/analysis_cost.json      # the 1e5 and 1e6 figures of reports/scale/README.md

Beds: the reference PSD (35-65 um) on a jittered FCC lattice of packing fraction about 0.6,
periodic in x, y (and the same walled, where spheres on the window's edges need the
quadrature); wall-clock seconds of each step of ``analysis.measure.analyse`` (one thread).
Accuracy: the largest error of ``sphere_box_volume`` (order BOX_QUADRATURE_ORDER) against
the same quadrature of order 60, over 20000 random unit spheres cutting a box [0, 2]^3 (a
quarter of them on the degenerate grid of quarter radii: touching faces, on edges), as a
fraction of the sphere volume.  Prints one line per figure.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from analysis import volumes  # noqa: E402
from analysis.coordination import CoordinationNumber  # noqa: E402
from analysis.measure import SE_BLOCK_DIAMETERS, analyse, window_uncertainty  # noqa: E402
from analysis.packing import PackingFraction, bulk_window, mean_diameter  # noqa: E402
from analysis.pair_correlation import PairCorrelation  # noqa: E402
from analysis.profiles import PackingProfile  # noqa: E402
from yadelib.bed import Bed  # noqa: E402
from yadelib.fileio import atomic_write  # noqa: E402
from yadelib.provenance import peak_resident_set_bytes  # noqa: E402
from yadelib.synthetic import FCC_BASIS, lattice_sites  # noqa: E402


def jittered_bed(n, periodic=True, seed=0):
    rng = np.random.default_rng(seed)
    d_classes = np.array([35, 40, 45, 50, 55, 60, 65]) * 1e-6
    f = np.array([0.037, 0.111, 0.217, 0.270, 0.217, 0.111, 0.037])
    cells_xy = max(4, int(round((n / 4 / 3) ** (1 / 3))))
    cells_z = int(np.ceil(n / (4 * cells_xy ** 2)))
    a = (4 * np.pi / 6 * np.sum(f * d_classes ** 3) / 0.6) ** (1 / 3)  # phi = 0.6
    pos = lattice_sites(FCC_BASIS, (cells_xy, cells_xy, cells_z), a)[:n]
    pos += rng.normal(0, 0.08 * a, pos.shape)
    pos[:, 2] = np.abs(pos[:, 2]) + 35e-6
    L = cells_xy * a
    pos[:, :2] = np.mod(pos[:, :2], L)
    if not periodic:
        pos[:, :2] = np.clip(pos[:, :2], 33e-6, L - 33e-6)
    radii = rng.choice(d_classes, n, p=f) / 2
    return Bed(positions=pos, radii=radii, box_low=[0, 0, 0], box_high=[L, L, 2 * cells_z * a],
               periodic=[periodic, periodic, False])


TIMES = []  # (label, wall s, CPU s) of the last bed, for --json


def timed(label, fn):
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    print(f"  {label:<28s} {wall:8.2f} s ({cpu:.2f} s CPU)", flush=True)
    TIMES.append((label, wall, cpu))
    return out


def quadrature_error():
    rng = np.random.default_rng(5)
    n = 20000
    c = rng.uniform(-1.2, 1.2, (n, 3))
    c[: n // 4] = np.round(c[: n // 4] * 4) / 4
    lo, hi, r = np.zeros((n, 3)), np.full((n, 3), 2.0), np.ones(n)
    ours = volumes._box_volume_quadrature(c, r, lo, hi)
    t, w = np.polynomial.legendre.leggauss(60)
    t, w = 0.5 * (t + 1), 0.5 * w
    saved = volumes._S, volumes._DS
    volumes._S, volumes._DS = 3 * t ** 2 - 2 * t ** 3, 6 * t * (1 - t) * w
    try:
        ref = volumes._box_volume_quadrature(c, r, lo, hi)
    finally:
        volumes._S, volumes._DS = saved
    return float(np.max(np.abs(ours - ref)) / (4 / 3 * np.pi))


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", type=int, nargs="+", default=[10000, 100000])
    parser.add_argument("--json", default=None, help="also write the timings (wall and CPU s per step, peak RSS) here")
    args = parser.parse_args()
    records = []
    print(f"sphere_box_volume quadrature (order {volumes.BOX_QUADRATURE_ORDER}): max error "
          f"{quadrature_error():.2e} of the sphere volume")
    for n in args.sizes:
        for periodic in (True, False):
            bed = jittered_bed(n, periodic)
            TIMES.clear()
            print(f"N = {bed.n}, {'periodic x, y' if periodic else 'walled'}:")
            w = timed("bulk window", lambda: bulk_window(bed))
            timed("packing fraction", lambda: PackingFraction(w).compute(bed))
            timed("profile phi(z)", lambda: PackingProfile().compute(bed))
            coord = timed("coordination (geometry)", lambda: CoordinationNumber(window=w).compute(bed))
            timed("window s.e. (blocks)", lambda: window_uncertainty(bed, w, coord, SE_BLOCK_DIAMETERS * mean_diameter(bed)))
            timed("g(r), g(xi)", lambda: PairCorrelation(window=w).compute(bed))
            a = timed("analyse (all of measure)", lambda: analyse(bed))
            print(f"  phi = {a.numbers['packing_fraction']:.4f}, Z = {a.numbers['coordination_number_mean']:.2f}, "
                  f"n_bulk = {a.numbers['n_bulk']}")
            records.append({"n_particles": int(bed.n), "periodic": periodic, "load_at_start": os.getloadavg()[0],
                            "steps": [{"step": k, "wall_s": w, "cpu_s": c} for k, w, c in TIMES],
                            "peak_rss_bytes_so_far": peak_resident_set_bytes()})
    if args.json:
        atomic_write(args.json, json.dumps({"command": " ".join(["OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3"] + sys.argv),
                                            "beds": records}, indent=1) + "\n")


if __name__ == "__main__":
    main()
