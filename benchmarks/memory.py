"""Memory per sphere in YADE and LAMMPS, and the largest bed that fits in a node's memory.

What it measures: the settled bench bed of ``benchmarks/scaling.py`` tiled kx x ky sideways
(two sizes, default 2x1 = 1152 and 14x13 = 104832 spheres), run for a few steps from rest (the
contacts and neighbour lists built) on one process, one thread:

* YADE: ``yadelib.engine.YadeScene`` + ``add_spheres`` (sorted by height, as the deposition
  inserts) + 20 steps, peak resident set of the process (``VmHWM``); the points that
  ``benchmarks/locality.py --steps --orders zsort`` measured on the same tiled bed (its
  ``peak_rss_bytes``, 150-200 steps) are taken instead when they exist;
* LAMMPS: the suite's input (``scaling.run_lammps``: ``read_data`` of the tiled bed, 200+ steps),
  peak resident set of ``lmp`` (``getrusage(RUSAGE_CHILDREN).ru_maxrss``).

Bytes per sphere = the slope between the two sizes (what each sphere adds with its contacts:
in a settled bed about 6 YADE interactions per sphere, 2.4 of them contacts); the intercept is
the program itself.  Largest bed = (node memory x 0.9 - intercept) / slope, for 24 GB (this
machine) and a 256 GB node, one process (for MPI add one intercept per rank).  A deposition
holds more than a settled bed per sphere only in the driver's Python arrays (``sphere_arrays``:
11 doubles per sphere, read at each check), small against YADE's objects.

Writes ``results/bench/memory/*.json`` and ``reports/scale/memory.json``.  Run (about 2 min):

    nice -n 10 /usr/bin/python3 benchmarks/memory.py [--tiles 4x4 14x13]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402

from yadelib.fileio import atomic_write  # noqa: E402
from yadelib.provenance import peak_resident_set_bytes  # noqa: E402

PY = "/usr/bin/python3"
OUT = os.path.join(ROOT, "results", "bench", "memory")
NODES = {"24 GB (this machine)": 24e9, "256 GB node": 256e9}
USABLE = 0.9  # of a node's memory, the rest for the system


def yade_point(bed, kx, ky):
    import scaling

    scene, pos, rad, names = scaling.tiled(bed, kx, ky)
    from yadelib import engine

    ys = engine.YadeScene(scene)
    order = np.argsort(pos[:, 2], kind="stable")
    ys.add_spheres(pos[order], rad[order], [names[k] for k in order])
    engine.O.run(20, True)
    O = engine.O
    return {"engine": "yade", "n_particles": len(rad), "peak_rss_bytes": peak_resident_set_bytes(),
            "interactions_per_particle": len(O.interactions) / len(rad),
            "contacts_per_particle": O.interactions.countReal() / len(rad)}


def lammps_point(bed, kx, ky):
    import scaling

    rec = scaling.run_lammps(bed, kx, ky, 1, os.path.join(OUT, f"lammps-{kx}x{ky}"))
    return {"engine": "lammps", "n_particles": rec["n_particles"],
            "peak_rss_bytes": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--one", nargs=4, help=argparse.SUPPRESS)
    ap.add_argument("--tiles", nargs=2, default=["2x1", "14x13"])
    ap.add_argument("--bed", default=None)
    a = ap.parse_args()
    if a.one:
        engine, bed, kx, ky = a.one
        fn = yade_point if engine == "yade" else lammps_point
        print(json.dumps(fn(bed, int(kx), int(ky))))
        return
    import scaling

    bed = a.bed or scaling.default_bed_path()
    os.makedirs(OUT, exist_ok=True)
    recs = {}
    for engine in ("yade", "lammps"):
        for t in a.tiles:
            path = os.path.join(OUT, f"{engine}-{t}.json")
            measured = os.path.join(ROOT, "results", "bench", "locality", f"steps-{t}-zsort.json")
            if engine == "yade" and not os.path.exists(path) and os.path.exists(measured):
                rec = json.load(open(measured))
                atomic_write(path, json.dumps({"engine": "yade", "n_particles": rec["n_particles"],
                                               "peak_rss_bytes": rec["peak_rss_bytes"],
                                               "interactions_per_particle": rec["interactions_per_particle"],
                                               "source": os.path.relpath(measured, ROOT)}))
            if not os.path.exists(path):
                kx, ky = t.split("x")
                proc = subprocess.run([PY, os.path.abspath(__file__), "--one", engine, bed, kx, ky],
                                      env=dict(os.environ, OMP_NUM_THREADS="1"), capture_output=True, text=True)
                if proc.returncode != 0:
                    raise SystemExit(f"{engine} {t} failed: {proc.stderr[-1500:]}")
                atomic_write(path, proc.stdout.strip().splitlines()[-1])
            recs.setdefault(engine, []).append(json.load(open(path)))
    out = {"command": "nice -n 10 /usr/bin/python3 benchmarks/memory.py", "points": recs, "engines": {}}
    for engine, (small, big) in recs.items():
        slope = (big["peak_rss_bytes"] - small["peak_rss_bytes"]) / (big["n_particles"] - small["n_particles"])
        base = small["peak_rss_bytes"] - slope * small["n_particles"]
        out["engines"][engine] = {"bytes_per_sphere": slope, "intercept_bytes": base,
                                  "largest_bed": {k: int((USABLE * v - base) / slope) for k, v in NODES.items()}}
    atomic_write(os.path.join(ROOT, "reports", "scale", "memory.json"), json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
