"""Where the CPU of one YADE run goes, from the scene file to the settled, analysed bed.

What it measures (CPU seconds of this process, ``time.process_time``; one thread): the phases
of ``benchmarks/speed_error.py``'s ``run_one`` for YADE, in order:

- ``import``: importing YADE (``yadelib.engine``) and the deposition module;
- ``setup``: ``Deposition(scene)``: the PSD draw, ``O.reset``, materials, walls, engines;
- ``engine``: YADE's own step loop (``O.run``), and with ``--timing`` its engines and functors
  (``O.timingEnabled``, ``yade.timing.stats()``: the timing itself costs a few per cent);
- ``checks``: the run loop's Python between engine chunks (``Deposition.check_invariants``:
  reading every body, the overlap search, the energy account), and ``insertion``;
- ``save``: the bed read out of YADE and written (``bed.npz``);
- ``analysis``: ``analysis.measure.analyse`` (the numbers every engine's bed gets), split into
  its pieces (bulk window, packing, profile, coordination, window s.e., g(r)).

    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/time_to_bed.py --scene experiments/scenes/reference_fast.toml
    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/time_to_bed.py --scene experiments/scenes/validation/reference_bench.toml --set 'fidelity="fast"' --timing

Prints one table (phase, CPU s, share) and, with ``--json F``, writes it.  The machine is shared:
CPU seconds, not wall seconds, are the figure; the run's phi and Z are printed so that a change
that claims to keep the physics can be checked on the same seed.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

T_START = time.process_time()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="path=value")
    ap.add_argument("--timing", action="store_true", help="O.timingEnabled and yade.timing.stats()")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()

    from yadelib.config import load_scene

    scene = load_scene(a.scene)
    if a.set:
        scene = scene.with_assignments(a.set)
    phases = {}
    t = time.process_time()
    phases["python start, yadelib.config"] = t - T_START

    def lap(name, t0):
        now = time.process_time()
        phases[name] = phases.get(name, 0.0) + now - t0
        return now

    from yadelib import threads

    threads.set_before_import(scene)
    import yadelib.deposition as deposition
    from yadelib import engine  # noqa: F401  (imports YADE)

    t = lap("import YADE, yadelib", t)
    out = tempfile.mkdtemp(prefix="time_to_bed-")
    dep = deposition.Deposition(scene, os.path.join(out, "run"), progress=False)
    O = dep.engine.O
    if a.timing:
        O.timingEnabled = True
    t = lap("set-up (Deposition)", t)

    for name, method in (("engine loop (O.run)", "advance"), ("Python checks (check_invariants)", "check_invariants"),
                         ("insertion (insert_group)", "insert_group"), ("save (bed read-out, bed.npz)", "save")):
        orig = getattr(dep, method)

        def wrapped(*args, _orig=orig, _name=name, **kw):
            t0 = time.process_time()
            try:
                return _orig(*args, **kw)
            finally:
                phases[_name] = phases.get(_name, 0.0) + time.process_time() - t0

        setattr(dep, method, wrapped)
    t0 = time.process_time()
    bed = dep.run()
    run_total = time.process_time() - t0
    named = sum(v for k, v in phases.items() if k.split(" ")[0] in ("engine", "Python", "insertion", "save"))
    phases["run loop, the rest (history, stop rule)"] = run_total - named
    t = time.process_time()

    from analysis import measure as m

    t0 = time.process_time()
    parts = {}
    orig_wu = m.window_uncertainty

    def timed(fn, key):
        def inner(*args, **kw):
            s = time.process_time()
            try:
                return fn(*args, **kw)
            finally:
                parts[key] = parts.get(key, 0.0) + time.process_time() - s
        return inner

    m.window_uncertainty = timed(orig_wu, "window s.e. (block bootstrap)")
    for cls_name, key in (("PackingFraction", "packing"), ("PackingProfile", "profile phi(z)"),
                          ("CoordinationNumber", "coordination"), ("PairCorrelation", "g(r)")):
        cls = getattr(m, cls_name)
        cls.compute = timed(cls.compute, key)
    a_ = m.analyse(bed)
    t = lap("analysis.measure.analyse", t0)
    m.window_uncertainty = orig_wu
    numbers = a_.numbers

    total = time.process_time() - T_START
    p = bed.provenance
    print(f"scene {scene.name} seed {scene.seed}: {bed.status}, {bed.n} spheres, {p['steps']} steps, "
          f"{p['particle_steps']:.3g} particle-steps, dt {p['dt_s']:.4g} s; phi {numbers['packing_fraction']:.5f}, "
          f"Z {numbers['coordination_number_mean']:.4f}")
    print(f"{'phase':45s} {'CPU s':>8s} {'share':>6s}")
    for k, v in phases.items():
        print(f"{k:45s} {v:8.3f} {v / total:6.1%}")
    for k, v in parts.items():
        print(f"  {k:43s} {v:8.3f} {v / total:6.1%}")
    print(f"{'total':45s} {total:8.3f}")
    checks = len(bed.history["time"]) if "time" in bed.history else 0
    print(f"checks: {checks} (every {scene.stopping.check_interval:g} s simulated = "
          f"{max(1, round(scene.stopping.check_interval / p['dt_s']))} steps)")
    if a.timing:
        import yade.timing

        yade.timing.stats()
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"scene": scene.name, "seed": scene.seed, "phases": phases, "analysis_parts": parts,
                       "total_cpu_s": total, "checks": checks, "packing_fraction": numbers["packing_fraction"],
                       "coordination_number": numbers["coordination_number_mean"], "steps": p["steps"]}, f, indent=1)


if __name__ == "__main__":
    main()
