"""Strong and weak scaling to 16-256 ranks for 1e6 and 1e7 spheres, on paper from measurement.

Measured here (``--measure``; LAMMPS, one thread per rank, ``mpirun -np P`` on the suite's
lateral processor grid, ``yadelib.ranks.processor_grid``): the settled bench bed of
``benchmarks/scaling.py`` tiled kx x ky sideways, 200+ steps from rest (``scaling.run_lammps``),
at P = 1, 2, 3; from LAMMPS' own end-of-run statistics: ``Nlocal`` and ``Nghost`` per rank (the
halo: the ghost spheres a rank receives each step) and the time per section (Pair, Neigh, Comm,
Modify) of the loop.

The model (every number it uses is named in ``reports/scale/projection.json``):

* a floor-bound bed of depth h (the bench bed: 576 spheres on 300 x 300 um, h ~ 0.73 mm, the
  reference's particles per area), area A = N / n_A with n_A the spheres per floor area;
  P ranks cut it into a px x py grid of square columns (side s = sqrt(A / P));
* compute per rank and step: (N / P) c, c the one-rank cost per particle-step (measured:
  LAMMPS at 1e5, this machine; YADE's one-thread cost at 1e5 from ``reports/scale/locality.md``);
* halo per rank and step: ghosts g = n_A x 4 s x w (four sides of width w) + 4 w^2 n_A (corners),
  w fitted to the measured Nghost at 2 and 3 ranks (a slab cut has two sides); bytes per ghost
  per step b = 120 B (``comm_modify vel yes``: x, v, omega forward, 72 B; f, torque back with
  ``newton on``, 48 B); message time per step = 2 x 4 x latency + g b / bandwidth, for an assumed
  network of LATENCY = 2 us and BANDWIDTH = 5 GB/s per rank (a typical InfiniBand HDR node
  shared by its ranks; not measured here: this machine has no network);
* strong scaling: t(P) = (N / P) c + comm(P); efficiency = t(1) / (P t(P));
* weak scaling: N / P fixed (1e6 / 16 and 1e7 / 256 ...), efficiency = t(1, N/P) / t(P).

YADE on ``yade.mpy`` is not modelled by this halo model: its master (rank 0) receives every
worker's forces on the walls each step and the whole scene at every merge, so its per-step cost
has a serial part measured in ``reports/scale/distributed.md`` (see the README).

Writes ``results/bench/projection/*.json`` and ``reports/scale/projection.json``.  Run:

    nice -n 10 /usr/bin/python3 benchmarks/projection.py --measure [--tiles 14x13] [--ranks 1 2 3]
    /usr/bin/python3 benchmarks/projection.py
"""
from __future__ import annotations

import argparse
import glob
import json
import math
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)

from yadelib.fileio import atomic_write  # noqa: E402

PY = "/usr/bin/python3"
OUT = os.path.join(ROOT, "results", "bench", "projection")
BYTES_PER_GHOST_STEP = 120.0  # B: x, v, omega forward (72) + f, torque reverse (48), doubles
LATENCY = 2e-6  # s per message, assumed network
BANDWIDTH = 5e9  # B/s per rank, assumed network
RANKS = (1, 16, 64, 256)
SIZES = (1e6, 1e7)
MPY_FACTOR = 5.78e-6 / 3.86e-6  # one mpy worker against one serial rank, 9600 spheres (reports/scale/distributed.md)
MPY_MERGE_BYTES = 5.9e3  # B per sphere sent to rank 0 at a merge: YADE's memory per sphere (reports/scale/memory.json)
STEPS_PER_CHECK = 384  # 1 ms check interval / 2.6 us time step of reference_fast


def measure(bed, kx, ky, ranks):
    import scaling

    folder = os.path.join(OUT, f"lammps-{kx}x{ky}-p{ranks}")
    rec = scaling.run_lammps(bed, kx, ky, ranks, folder)
    log = open(os.path.join(folder, "log.lammps")).read()
    last = log[log.rindex("Loop time of"):]
    stats = {}
    for key in ("Nlocal", "Nghost", "Neighs"):
        m = re.search(rf"{key}:\s+([\d.eE+-]+) ave\s+([\d.eE+-]+) max\s+([\d.eE+-]+) min", last)
        if m:
            stats[key] = {"ave": float(m.group(1)), "max": float(m.group(2)), "min": float(m.group(3))}
    sections = {}
    for name in ("Pair", "Neigh", "Comm", "Modify", "Output", "Other"):
        m = re.search(rf"^{name}\s+\|\s+([\d.eE+-]+)\s+\|\s+([\d.eE+-]+)\s+\|\s+([\d.eE+-]+)", last, re.M)
        if m:
            sections[name] = {"min": float(m.group(1)), "avg": float(m.group(2)), "max": float(m.group(3))}
    rec.update(ranks=ranks, tiles=[kx, ky], stats=stats, sections_s=sections, load_at_start=os.getloadavg()[0])
    return rec


def _grid(folder):
    m = re.search(r"(\d+) by (\d+) by (\d+) MPI processor grid", open(os.path.join(folder, "log.lammps")).read())
    return tuple(int(v) for v in m.groups())


def serial_cost(engine, n):
    """The one-process, one-thread s per particle-step at n of reports/speed_error/scaling.md (load ~1)."""
    import distributed

    rows = [r for r in distributed.serial_rows() if r["engine"] == engine and r["threads"] == 1 and r["ranks"] == 1]
    return min(rows, key=lambda r: abs(r["n_particles"] - n))["seconds_per_particle_step"]


def model(recs, yade_cost):
    """The projection table from the measured LAMMPS records and YADE's one-thread cost [s]."""
    n_area = 576 / (300e-6 * 300e-6)  # spheres per floor area of the bench bed [1/m^2]
    widths = []
    for r in recs:
        kx, ky = r["tiles"]
        px, py, _ = _grid(os.path.join(OUT, f"lammps-{kx}x{ky}-p{r['ranks']}"))
        perimeter = 2 * (kx * 300e-6 / px + ky * 300e-6 / py)  # a rank's faces, periodic self-images included
        widths.append(r["stats"]["Nghost"]["ave"] / (n_area * perimeter))
    w = sum(widths) / len(widths)
    c_lammps = serial_cost("lammps", 1e5)
    out = {"measured": [{k: r[k] for k in ("n_particles", "ranks", "tiles", "steps", "wall_time_s", "stats", "sections_s",
                                           "load_at_start")} for r in sorted(recs, key=lambda r: r["ranks"])],
           "spheres_per_floor_area_per_m2": n_area, "halo_width_m_per_measurement": widths, "halo_width_m": w,
           "lammps_s_per_particle_step_1rank": c_lammps, "yade_s_per_particle_step_1thread": yade_cost,
           "bytes_per_ghost_step": BYTES_PER_GHOST_STEP, "assumed_latency_s": LATENCY,
           "assumed_bandwidth_B_per_s": BANDWIDTH, "mpy_worker_cost_factor": MPY_FACTOR,
           "mpy_merge_bytes_per_sphere": MPY_MERGE_BYTES, "steps_per_check": STEPS_PER_CHECK, "rows": []}

    def ghosts(n, p):
        s = math.sqrt(n / n_area / p)  # side of a square column
        return n_area * (4 * s * w + 4 * w * w)

    def halo_time(g):
        return 8 * LATENCY + g * BYTES_PER_GHOST_STEP / BANDWIDTH

    def lammps(n, p):
        g = ghosts(n, p) if p > 1 else 0.0
        return c_lammps * (n / p + 0.5 * g) + (halo_time(g) if p > 1 else 0.0), g

    def mpy(n, p):
        """yade.mpy: rank 0 computes nothing; P - 1 workers at MPY_FACTOR x the serial cost; the
        merge of the whole scene onto rank 0 at every check, spread over its steps."""
        if p == 1:
            return yade_cost * n, 0.0
        g = ghosts(n, p - 1)
        merge = n * MPY_MERGE_BYTES / BANDWIDTH / STEPS_PER_CHECK
        return MPY_FACTOR * yade_cost * (n / (p - 1) + 0.5 * g) + halo_time(g) + merge, g

    for engine, fn in (("lammps", lammps), ("yade_mpy", mpy)):
        for n in SIZES:
            t1 = fn(n, 1)[0]
            for p in RANKS:
                t, g = fn(n, p)
                tw1 = fn(n / p, 1)[0]  # weak: the same spheres per rank, on one rank
                out["rows"].append({"engine": engine, "n_particles": n, "ranks": p, "ghosts_per_rank": g,
                                    "ghosts_over_local": g / (n / p), "s_per_step": t, "strong_efficiency": t1 / (p * t),
                                    "weak_efficiency_at_n_per_rank": tw1 / t,
                                    "seconds_per_particle_step": t / n, "hours_per_1e5_steps": t * 1e5 / 3600})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--one", nargs=4, help=argparse.SUPPRESS)
    ap.add_argument("--measure", action="store_true")
    ap.add_argument("--tiles", default="14x13")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--yade-cost", type=float, default=None, help="YADE one-thread s per particle-step at 1e5")
    ap.add_argument("--bed", default=None)
    a = ap.parse_args()
    if a.one:
        bed, kx, ky, p = a.one
        print(json.dumps(measure(bed, int(kx), int(ky), int(p))))
        return
    import scaling

    if a.measure:
        bed = a.bed or scaling.default_bed_path()
        kx, ky = a.tiles.split("x")
        os.makedirs(OUT, exist_ok=True)
        for p in a.ranks:
            path = os.path.join(OUT, f"lammps-{a.tiles}-p{p}.json")
            if os.path.exists(path):
                continue
            proc = subprocess.run([PY, os.path.abspath(__file__), "--one", bed, kx, ky, str(p)],
                                  env=dict(os.environ, OMP_NUM_THREADS="1"), capture_output=True, text=True)
            if proc.returncode != 0:
                raise SystemExit(f"{p} ranks failed: {proc.stderr[-1500:]}")
            atomic_write(path, proc.stdout.strip().splitlines()[-1])
    recs = [json.load(open(p)) for p in sorted(glob.glob(os.path.join(OUT, "lammps-*.json")))]
    yade_cost = a.yade_cost if a.yade_cost is not None else serial_cost("yade", 1e5)
    out = model(recs, yade_cost)
    out["command"] = "nice -n 10 /usr/bin/python3 benchmarks/projection.py --measure; /usr/bin/python3 benchmarks/projection.py"
    atomic_write(os.path.join(ROOT, "reports", "scale", "projection.json"), json.dumps(out, indent=1) + "\n")
    import scale_rows

    scale_rows.update("benchmarks/projection.py --measure (LAMMPS, tiled bench bed, wall time, shared machine)",
                      [{"engine": "lammps", "threads": 1, "ranks": r["ranks"], "n_particles": r["n_particles"],
                        "seconds_per_particle_step": r["wall_time_s"] / (r["steps"] * r["n_particles"]),
                        "ghosts_per_rank": r["stats"]["Nghost"]["ave"], "load_at_start": r["load_at_start"]} for r in recs])
    scale_rows.update("benchmarks/projection.py (model, not measured: reports/scale/projection.json)",
                      [{"engine": r["engine"], "threads": 1, "ranks": r["ranks"], "n_particles": int(r["n_particles"]),
                        "seconds_per_particle_step": r["seconds_per_particle_step"], "projected": True}
                       for r in out["rows"] if r["ranks"] > 1])
    print("| engine | N | ranks | ghosts / local | s per step | strong eff. | weak eff. | hours per 1e5 steps |")
    print("|---|---|---|---|---|---|---|---|")
    for r in out["rows"]:
        print(f"| {r['engine']} | {r['n_particles']:.0e} | {r['ranks']} | {r['ghosts_over_local']:.3f} "
              f"| {r['s_per_step']:.3g} | {r['strong_efficiency']:.2f} | {r['weak_efficiency_at_n_per_rank']:.2f} "
              f"| {r['hours_per_1e5_steps']:.2f} |")
    print(f"halo width {out['halo_width_m'] * 1e6:.1f} um, LAMMPS c = {out['lammps_s_per_particle_step_1rank']:.3g} s")


if __name__ == "__main__":
    main()
