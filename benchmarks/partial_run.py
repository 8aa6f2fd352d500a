"""The first part of a YADE deposition of a large scene: its cost per particle-step, where the time
goes (YADE's steps against the driver's checks between them) and its peak memory, to project the
whole run without running it.

Runs ``yadelib.deposition.Deposition`` of ``--scene`` with ``stopping.max_time`` = ``--sim-time``
[s] (it ends "not settled", its bed saved in ``--out``), one thread, and writes ``--out``/partial.json:
simulated time, steps, particle-steps, CPU time (process), CPU s per particle-step, the share of
CPU in ``O.run`` (YADE's engines) and outside it (insertion, invariants, KE*: the Python passes over
every body at each check), collider runs and interactions per particle at the end, peak RSS.
Run (the 1e5 bed of reports/scale/README.md, about 10 min of one core):

    nice -n 10 /usr/bin/python3 benchmarks/partial_run.py --scene experiments/scenes/reference_fast_1e5.toml \
        --sim-time 0.016 --out results/scale/yade_1e5_partial
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
os.environ.setdefault("OMP_NUM_THREADS", "1")

from yadelib.fileio import atomic_write  # noqa: E402
from yadelib.provenance import peak_resident_set_bytes  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", required=True)
    ap.add_argument("--sim-time", type=float, required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    from yadelib.config import load_scene
    from yadelib.deposition import Deposition

    scene = load_scene(a.scene).with_overrides({"stopping.max_time": a.sim_time})
    c_start = time.process_time()
    dep = Deposition(scene, a.out, progress=True)
    c_built = time.process_time()
    in_yade = [0.0]
    advance = dep.advance

    def timed(steps):
        c0 = time.process_time()
        advance(steps)
        in_yade[0] += time.process_time() - c0

    dep.advance = timed
    dep.run()
    cpu = time.process_time() - c_built
    O = dep.engine.O
    n = len(dep.ys.sphere_ids)
    rec = {"scene": a.scene, "scene_identity": scene.identity(), "sim_time_s": float(O.time), "steps": int(O.iter),
           "dt_s": O.dt, "n_inserted": n, "n_target": dep.n_total, "particle_steps": dep.particle_steps,
           "cpu_setup_s": c_built - c_start, "cpu_run_s": cpu, "cpu_in_yade_s": in_yade[0],
           "cpu_in_driver_s": cpu - in_yade[0], "s_per_particle_step": cpu / dep.particle_steps,
           "yade_s_per_particle_step": in_yade[0] / dep.particle_steps,
           "collider_runs": int(O.engines[1].numAction), "interactions_per_particle_end": len(O.interactions) / max(n, 1),
           "contacts_per_particle_end": O.interactions.countReal() / max(n, 1), "peak_rss_bytes": peak_resident_set_bytes(),
           "load_end": os.getloadavg()[0], "command": " ".join(["nice -n 10 /usr/bin/python3"] + sys.argv)}
    atomic_write(os.path.join(a.out, "partial.json"), json.dumps(rec, indent=1) + "\n")
    print(json.dumps(rec, indent=1))


if __name__ == "__main__":
    main()
