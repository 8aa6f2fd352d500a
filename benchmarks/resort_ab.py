"""Whether the fresh-collider re-sort (``deposition.resort_plan``, 31021d2) changed what a YADE step
costs on a small scene, or only which bed a seed gives: one fast deposition per (mode, seed), the
modes alternated, one thread, CPU time of the deposition.  ``new`` is the suite's code; ``old``
replaces ``resort_plan`` by ``lateral_sweep_axis`` (the rule before 31021d2: YADE's own re-sort in
place after a large group).  Prints one JSON line per run::

    OMP_NUM_THREADS=1 /usr/bin/python3 benchmarks/resort_ab.py --scene reference_bench --seeds 1 2 3
"""
import argparse
import json
import os
import shutil
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)


def one_run(mode, name, seed):
    """One deposition of the validation scene ``name`` at fidelity "fast", seed ``seed``, in a
    new YADE scene of this process; returns its steps and CPU [s]."""
    import fidelity_validation as fv
    from yadelib import deposition

    plan = deposition.resort_plan
    if mode == "old":
        deposition.resort_plan = deposition.lateral_sweep_axis
    out = tempfile.mkdtemp(prefix=f"resort_ab_{mode}_")
    try:
        dep = deposition.Deposition(fv.scene_of(name, "fast", seed), os.path.join(out, "bed"), progress=False)
        c0 = time.process_time()
        bed = dep.run()
        cpu = time.process_time() - c0
    finally:
        deposition.resort_plan = plan
        shutil.rmtree(out, ignore_errors=True)
    p = bed.provenance
    return {"mode": mode, "scene": name, "seed": seed, "status": bed.status, "steps": p["steps"],
            "particle_steps": p["particle_steps"], "cpu_s": round(cpu, 3), "us_per_step": round(1e6 * cpu / p["steps"], 1),
            "load": round(os.getloadavg()[0], 2)}


def main():
    import fidelity_validation as fv

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="reference_bench", choices=fv.SCENES)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    a = ap.parse_args()
    for seed in a.seeds:
        for mode in ("new", "old"):
            print(json.dumps(one_run(mode, a.scene, seed)), flush=True)


if __name__ == "__main__":
    main()
