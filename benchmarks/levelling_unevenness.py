"""Benchmark: unevenness left by levelling methods 1 and 2 (seed 3.2.2) on synthetic beds.

Beds (numpy, no engine; seeded):
  deposition-mono / deposition-poly   random sequential deposition (yadelib.synthetic), 800
                                      spheres in a 354 um periodic box, mono (d = 50 um) or the
                                      reference PSD (35-65 um); planes 0, 1, 2 mean diameters
                                      below the mean surface
  layered                             close-packed square layers with 0.1 r jitter, 5 %
                                      protrusions and 5 % adatoms (the seed's Fig. 3.4 case),
                                      plane at the top layer's centre plane
For each: R_q (plain height map and with a probe of radius r_min), peak-to-valley, particles
removed, method 2's final D / r_mean and status, and the time per levelling.

Run:  OMP_NUM_THREADS=1 /usr/bin/python3 benchmarks/levelling_unevenness.py [--seeds 6] [--out FILE.json]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(sys.argv[0] if __name__ == "__main__" else __file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from analysis.surface import surface_measures  # noqa: E402
from yadelib.fileio import atomic_write  # noqa: E402
from yadelib.levelling import cut_plane, iterative_plane, plane_below_surface  # noqa: E402
from yadelib.synthetic import defective_lattice_bed, sequential_deposition  # noqa: E402

PSD_D = [35e-6, 40e-6, 45e-6, 50e-6, 55e-6, 60e-6, 65e-6]
PSD_F = [0.037, 0.111, 0.217, 0.270, 0.217, 0.111, 0.037]


def cases(seeds):
    for kind in ("deposition-mono", "deposition-poly"):
        for seed in range(seeds):
            rng = np.random.default_rng(1000 + seed)
            radii = np.full(800, 25e-6) if kind.endswith("mono") else rng.choice(PSD_D, size=800, p=PSD_F) / 2
            bed = sequential_deposition(radii, 354e-6, 354e-6, rng)
            for depth in (0.0, 1.0, 2.0):
                yield kind, bed, plane_below_surface(bed, depth * bed.diameters.mean())
    for seed in range(seeds):
        bed = defective_lattice_bed(25e-6, 10, 10, 4, np.random.default_rng(2000 + seed), jitter=0.1)
        yield "layered", bed, bed.provenance["top_layer_height"]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    rows = {}
    for kind, bed, h in cases(args.seeds):
        probe, cell = float(bed.radii.min()), float(bed.radii.min()) / 4
        t0 = time.perf_counter()
        m1 = cut_plane(bed, h, cell_size=cell)
        t1 = time.perf_counter()
        m2 = iterative_plane(bed, h, cell_size=cell)
        t2 = time.perf_counter()
        p1 = surface_measures(m1.bed, cell, probe).rms_roughness
        p2 = surface_measures(m2.bed, cell, probe).rms_roughness
        rows.setdefault(kind, []).append({
            "rq1": m1.surface.rms_roughness, "rq2": m2.surface.rms_roughness, "rqp1": p1, "rqp2": p2,
            "rt1": m1.surface.peak_to_valley, "rt2": m2.surface.peak_to_valley,
            "n1": m1.n_removed, "n2": m2.n_removed, "d2": m2.mean_distance / bed.radii.mean(),
            "status": m2.status, "iterations": m2.iterations, "t1": t1 - t0, "t2": t2 - t1, "n": bed.n})
    summary = {}
    print(f"{'beds':16s} {'cases':>5s} {'Rq2/Rq1':>13s} {'worse':>6s} {'Rq2/Rq1 probe':>14s} {'Rt2/Rt1':>13s} "
          f"{'N2/N1 removed':>13s} {'D2/r':>10s} {'t1 ms':>6s} {'t2 ms':>6s}  method-2 status")
    for kind, rs in rows.items():
        a = {k: np.array([r[k] for r in rs], float) for k in rs[0] if k != "status"}
        ratio, ratio_p, ratio_t, ratio_n = a["rq2"] / a["rq1"], a["rqp2"] / a["rqp1"], a["rt2"] / a["rt1"], a["n2"] / a["n1"]
        status = dict(Counter(r["status"] for r in rs))
        summary[kind] = {
            "cases": len(rs), "n_particles": int(a["n"][0]),
            "rq_ratio_mean": ratio.mean(), "rq_ratio_sd": ratio.std(ddof=1), "rq_ratio_max": ratio.max(),
            "cases_method2_rougher": int(np.sum(ratio > 1)),
            "rq_probe_ratio_mean": ratio_p.mean(), "rq_probe_ratio_sd": ratio_p.std(ddof=1),
            "rt_ratio_mean": ratio_t.mean(), "removed_ratio_mean": ratio_n.mean(),
            "rq1_mean_m": a["rq1"].mean(), "rq2_mean_m": a["rq2"].mean(),
            "mean_distance_over_r_mean": a["d2"].mean(), "mean_distance_over_r_sd": a["d2"].std(ddof=1),
            "time_method1_s": a["t1"].mean(), "time_method2_s": a["t2"].mean(),
            "iterations_mean": a["iterations"].mean(), "status": status}
        s = summary[kind]
        print(f"{kind:16s} {len(rs):5d} {s['rq_ratio_mean']:6.3f}±{s['rq_ratio_sd']:.3f} "
              f"{s['cases_method2_rougher']:3d}/{len(rs):<2d} {s['rq_probe_ratio_mean']:7.3f}±{s['rq_probe_ratio_sd']:.3f} "
              f"{s['rt_ratio_mean']:13.3f} {s['removed_ratio_mean']:13.3f} "
              f"{s['mean_distance_over_r_mean']:5.3f}±{s['mean_distance_over_r_sd']:.3f} "
              f"{1e3 * s['time_method1_s']:6.1f} {1e3 * s['time_method2_s']:6.1f}  {status}")
    if args.out:
        atomic_write(args.out, json.dumps(summary, indent=2, sort_keys=True, default=float) + "\n")
    return summary


if __name__ == "__main__":
    main()
