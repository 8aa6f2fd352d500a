"""Body order, interaction order and the collider's Verlet distance against the cost of a YADE step.

Two measurements, one subprocess per point, one thread, CPU time of the process
(``time.process_time``: the machine is shared, wall time is not the figure):

* ``--steps`` (locality at rest): the settled bench bed of ``benchmarks/scaling.py`` tiled
  kx x ky sideways (N = 1152 ... 104832), its spheres handed to YADE in one of these orders:
  ``file`` (the tiles one after the other, each in the bed file's order: the groups as inserted,
  random inside a group; what ``benchmarks/step_cost.py`` and ``scaling.py`` time), ``random``
  (a random permutation: what a wide bed inserted in large random groups looks like), ``morton``
  (``yadelib.locality.morton_order`` over the whole box), ``zsort`` (by height: the order in which
  the collider, which sorts along z, sweeps the bodies and creates their interactions).  With ``--sorted`` the interactions
  are then put in (id1, id2) order through YADE's own save/load
  (``O.interactions.serializeSorted = True``, ``O.saveTmp``/``O.loadTmp``): the Interaction,
  ScGeom and MindlinPhys objects are allocated again in that order and the InteractionLoop walks
  them so.  50 steps of warm-up (and 10 after a load), then steps = max(100, 1e7 / N), timed.
  Reported: CPU seconds per particle-step, and per engine ns per particle-step
  (``O.timingEnabled``).
* ``--collider`` (the collider's cost in a deposition): the bench scene deposited by
  ``yadelib.deposition.Deposition`` for ``--sim-time`` seconds of simulated time (groups
  falling and landing, the part of a run where the collider works), with
  ``InsertionSortCollider.verletDist`` = f x r_min for each ``--verlet`` f (the suite's rule,
  ``contact.verlet_distance``, gives 0.186 r_min here), and optionally ``targetInterv``
  (``--target-interv``; YADE's default 100 shrinks the swept bound of slow bodies).  Reported:
  CPU seconds per particle-step, collider runs, interactions per particle and the share of
  each engine.

* ``--malloc`` (the memory allocator under the same step): the tiled bed in sweep order
  (``zsort``, what the deposition inserts in) with YADE's C++ objects allocated by glibc's
  malloc (the default), glibc with transparent huge pages (``GLIBC_TUNABLES=glibc.malloc.hugetlb=1``:
  2 MiB pages, fewer TLB misses), jemalloc or tcmalloc (``LD_PRELOAD`` of Debian's
  ``libjemalloc2`` / ``libtcmalloc-minimal4``), alternating, ``--repeats`` times; written to
  ``reports/scale/allocator.md``.

Writes ``results/bench/locality/*.json`` (a rerun skips done points) and
``reports/scale/locality.md``.  Run (about 10 min of one core):

    nice -n 10 /usr/bin/python3 benchmarks/locality.py --steps --tiles 2x1 14x13 --orders file random morton --sorted
    nice -n 10 /usr/bin/python3 benchmarks/locality.py --collider --verlet 0.05 0.1 0.186 0.4
    /usr/bin/python3 benchmarks/locality.py --table
    nice -n 10 /usr/bin/python3 benchmarks/locality.py --malloc glibc glibc_thp jemalloc tcmalloc --tiles 2x1 14x13 --repeats 2
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402

from yadelib.fileio import atomic_write  # noqa: E402
from yadelib.provenance import peak_resident_set_bytes  # noqa: E402

PY = "/usr/bin/python3"
OUT = os.path.join(ROOT, "results", "bench", "locality")
REPORT = os.path.join(ROOT, "reports", "scale", "locality.md")
ALLOCATOR_REPORT = os.path.join(ROOT, "reports", "scale", "allocator.md")
PARTICLE_STEPS = 1.0e7
WARMUP = 50
LIBDIR = "/usr/lib/x86_64-linux-gnu"
ALLOCATORS = {
    # name: (environment of the process, the Debian package that provides it)
    "glibc": ({}, "libc6"),
    "glibc_thp": ({"GLIBC_TUNABLES": "glibc.malloc.hugetlb=1"}, "libc6 (>= 2.35)"),
    "jemalloc": ({"LD_PRELOAD": os.path.join(LIBDIR, "libjemalloc.so.2")}, "libjemalloc2"),
    "tcmalloc": ({"LD_PRELOAD": os.path.join(LIBDIR, "libtcmalloc_minimal.so.4")}, "libtcmalloc-minimal4"),
}


def anon_huge_page_bytes() -> int:
    """Bytes of this process's anonymous memory in transparent huge pages (/proc/self/smaps_rollup)."""
    try:
        for line in open("/proc/self/smaps_rollup"):
            if line.startswith("AnonHugePages:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _per_engine(O, n_steps, n):
    return {type(e).__name__: e.execTime / (n_steps * n) for e in O.engines}  # execTime [ns]


def steps_point(bed_path, kx, ky, order, sorted_interactions):
    import scaling
    from yadelib import locality

    scene, pos, rad, names = scaling.tiled(bed_path, kx, ky)
    if order == "random":
        perm = np.random.default_rng(0).permutation(len(rad))
    elif order == "zsort":  # along the collider's sort axis (z, yadelib.engine)
        perm = np.argsort(pos[:, 2], kind="stable")
    elif order == "morton":
        box = scene.box
        perm = locality.morton_order(pos, (0, 0, 0), (box.length_x, box.length_y, box.height), (True, True, False))
    else:
        perm = np.arange(len(rad))
    pos, rad, names = pos[perm], rad[perm], [names[k] for k in perm]
    from yadelib import engine
    from yade import timing

    ys = engine.YadeScene(scene)
    c0 = time.process_time()
    ys.add_spheres(pos, rad, names)
    O = engine.O
    c1 = time.process_time()
    O.run(1, True)  # the collider's first, full sort of the bounds (from the body order)
    c2 = time.process_time()
    O.run(WARMUP - 1, True)
    build = {"add_spheres_cpu_s": c1 - c0, "first_step_cpu_s": c2 - c1, "warmup_cpu_s": time.process_time() - c2}
    if sorted_interactions:
        O.interactions.serializeSorted = True
        O.saveTmp("locality")
        O.loadTmp("locality")
        O.run(10, True)
    N = len(rad)
    n = int(max(100, PARTICLE_STEPS / N))
    collider = next(e for e in O.engines if type(e).__name__ == "InsertionSortCollider")
    O.timingEnabled = True
    timing.reset()
    runs0 = collider.numAction
    c0, t0 = time.process_time(), time.perf_counter()
    O.run(n, True)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    return {"kind": "steps", "n_particles": N, "order": order, "sorted_interactions": bool(sorted_interactions),
            "steps": n, "cpu_time_s": cpu, "wall_time_s": wall, "s_per_particle_step": cpu / (n * N),
            "interactions_per_particle": len(O.interactions) / N, "contacts_per_particle": O.interactions.countReal() / N,
            "collider_runs": collider.numAction - runs0, "ns_per_particle_step": _per_engine(O, n, N),
            "yade_threads": engine.yade_threads(), "peak_rss_bytes": peak_resident_set_bytes(),
            "anon_huge_page_bytes": anon_huge_page_bytes(), **build}


def collider_point(factor, sim_time, target_interv, out_dir):
    import speed_error as se
    from yadelib import contact
    from yadelib.deposition import Deposition

    scene = se.point_scene("default", 1).with_overrides({"stopping.max_time": sim_time})
    dep = Deposition(scene, out_dir, progress=False)
    O = dep.engine.O
    collider = O.engines[1]
    r_min = min(contact.extreme_particles(scene), key=lambda t: t[2])[2]
    collider.verletDist = factor * r_min
    if target_interv is not None:
        collider.targetInterv = target_interv
    O.timingEnabled = True
    c0 = time.process_time()
    dep.run()
    cpu = time.process_time() - c0
    steps = O.iter
    per = {type(e).__name__: e.execTime * 1e-9 for e in O.engines}
    yade_total = sum(per.values())
    return {"kind": "collider", "verlet_factor": factor, "verlet_dist_m": collider.verletDist,
            "target_interv": collider.targetInterv, "sim_time_s": sim_time, "steps": steps,
            "particle_steps": dep.particle_steps, "n_particles_end": len(dep.ys.sphere_ids),
            "cpu_time_s": cpu, "s_per_particle_step": cpu / dep.particle_steps,
            "yade_s_per_particle_step": yade_total / dep.particle_steps,
            "engine_share": {k: v / yade_total for k, v in per.items()},
            "collider_runs": collider.numAction, "steps_per_collider_run": steps / max(collider.numAction, 1),
            "interactions_per_particle_end": len(O.interactions) / max(len(dep.ys.sphere_ids), 1),
            "contacts_per_particle_end": O.interactions.countReal() / max(len(dep.ys.sphere_ids), 1)}


def launch(args, path, extra_env=None, extra=None):
    """Run one point (``args``) in a subprocess with ``extra_env`` added, unless its record ``path``
    exists; the record, with ``extra`` fields and the load at start, is written once."""
    if os.path.exists(path):
        return json.load(open(path))
    os.makedirs(OUT, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1", **(extra_env or {}))
    load = os.getloadavg()[0]
    proc = subprocess.run([PY, os.path.abspath(__file__), "--one", json.dumps(args)], env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        print(f"{args} failed: {proc.stderr[-1500:]}", flush=True)
        return None
    rec = json.loads(proc.stdout.strip().splitlines()[-1])
    rec.update(extra or {}, load_at_start=load)
    atomic_write(path, json.dumps(rec))
    print(json.dumps(rec), flush=True)
    return rec


def table():
    recs = [json.load(open(p)) for p in sorted(glob.glob(os.path.join(OUT, "*.json")))]
    L = ["# Body order, interaction order, Verlet distance and the cost of a YADE step (`benchmarks/locality.py`)", "",
         "One thread, CPU time of the process; the machine (2 cores) was shared with other work (load at start "
         "per row).  InteractionLoop and NewtonIntegrator are YADE's own timers (wall time, so above the CPU "
         "figure on a loaded machine).  The first sort (the collider's full sort of the bounds from the body "
         "order, in the first step) was timed from the Morton point on.", "", "## Settled bench bed tiled sideways, at rest (`--steps`)", "",
         "| N | body order | interactions sorted | steps | CPU s per particle-step | InteractionLoop [ns/p-s] "
         "| NewtonIntegrator [ns/p-s] | interactions / particle | collider runs | collider's first sort, CPU [s] | load |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    st = sorted((r for r in recs if r["kind"] == "steps"), key=lambda r: (r["n_particles"], r["order"], r["sorted_interactions"]))
    for r in st:
        r.setdefault("first_step_cpu_s", float("nan"))
        ns = r["ns_per_particle_step"]
        L.append(f"| {r['n_particles']} | {r['order']} | {'yes' if r['sorted_interactions'] else 'no'} | {r['steps']} "
                 f"| {r['s_per_particle_step']:.3g} | {ns.get('InteractionLoop', 0):.0f} | {ns.get('NewtonIntegrator', 0):.0f} "
                 f"| {r['interactions_per_particle']:.2f} | {r['collider_runs']} "
                 f"| {r['first_step_cpu_s']:.1f} | {r['load_at_start']:.1f} |".replace("| nan |", "| - |"))
    co = sorted((r for r in recs if r["kind"] == "collider"), key=lambda r: (r["target_interv"], r["verlet_factor"]))
    if co:
        L += ["", "## Bench deposition, first part (`--collider`)", "",
              "| verletDist / r_min | targetInterv | simulated [s] | steps | particle-steps | CPU s per particle-step "
              "| collider share | InteractionLoop share | steps per collider run | interactions / particle (end) | load |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in co:
            sh = r["engine_share"]
            L.append(f"| {r['verlet_factor']:g} | {r['target_interv']} | {r['sim_time_s']:g} | {r['steps']} | {r['particle_steps']:.3g} "
                     f"| {r['s_per_particle_step']:.3g} | {sh.get('InsertionSortCollider', 0):.2f} | {sh.get('InteractionLoop', 0):.2f} "
                     f"| {r['steps_per_collider_run']:.1f} | {r['interactions_per_particle_end']:.2f} | {r['load_at_start']:.1f} |")
    text = "\n".join(L) + "\n"
    atomic_write(REPORT, text)
    import scale_rows

    scale_rows.update("benchmarks/locality.py --steps (tiled bench bed at rest, CPU time, shared machine)",
                      [{"engine": "yade", "threads": 1, "ranks": 1, "n_particles": r["n_particles"],
                        "seconds_per_particle_step": r["s_per_particle_step"], "body_order": r["order"],
                        "interactions_sorted": r["sorted_interactions"], "load_at_start": r["load_at_start"]} for r in st])
    return text


def malloc_table():
    """reports/scale/allocator.md from the ``--malloc`` records: mean CPU per particle-step per N and
    allocator, and its ratio to glibc's at the same N."""
    recs = [json.load(open(p)) for p in sorted(glob.glob(os.path.join(OUT, "malloc-*.json")))]
    by = {}
    for r in recs:
        by.setdefault((r["n_particles"], r["allocator"]), []).append(r)
    L = ["# The memory allocator under a YADE step (`benchmarks/locality.py --malloc`)", "",
         "The settled bench bed tiled sideways, in sweep order (by z, what the deposition inserts in), at rest; one "
         "thread, CPU time of the process; the allocators alternate run by run. glibc_thp: glibc's malloc with "
         "`GLIBC_TUNABLES=glibc.malloc.hugetlb=1` (transparent huge pages on the heap; the machine's THP mode is "
         "`madvise`); jemalloc, tcmalloc: `LD_PRELOAD` of Debian's libjemalloc2 / libtcmalloc-minimal4.", "",
         "    nice -n 10 /usr/bin/python3 benchmarks/locality.py --malloc glibc glibc_thp jemalloc tcmalloc --tiles 2x1 14x13 --repeats 2",
         "", "| N | allocator | runs | CPU s per particle-step (each run) | mean | vs glibc | in huge pages [MiB] | peak RSS [MiB] | load |",
         "|---|---|---|---|---|---|---|---|---|"]
    for (n, alloc) in sorted(by, key=lambda k: (k[0], list(ALLOCATORS).index(k[1]))):
        rs = by[(n, alloc)]
        mean = float(np.mean([r["s_per_particle_step"] for r in rs]))
        base = by.get((n, "glibc"))
        ratio = mean / float(np.mean([r["s_per_particle_step"] for r in base])) if base else float("nan")
        each = ", ".join(f"{r['s_per_particle_step']:.3g}" for r in rs)
        L.append(f"| {n} | {alloc} | {len(rs)} | {each} | "
                 f"{mean:.3g} | {ratio:.3f} | {max(r.get('anon_huge_page_bytes', 0) for r in rs) / 2**20:.0f} | "
                 f"{max(r['peak_rss_bytes'] for r in rs) / 2**20:.0f} | "
                 f"{min(r['load_at_start'] for r in rs):.1f}–{max(r['load_at_start'] for r in rs):.1f} |")
    atomic_write(ALLOCATOR_REPORT, "\n".join(L) + "\n")
    return "\n".join(L)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--steps", action="store_true")
    ap.add_argument("--collider", action="store_true")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--bed", default=None)
    ap.add_argument("--tiles", nargs="+", default=["2x1", "14x13"])
    ap.add_argument("--orders", nargs="+", default=["file", "random", "morton"], choices=["file", "random", "morton", "zsort"])
    ap.add_argument("--sorted", action="store_true", help="also each order with its interactions sorted")
    ap.add_argument("--verlet", type=float, nargs="+", default=[0.05, 0.1, 0.186, 0.4])
    ap.add_argument("--target-interv", type=int, default=None)
    ap.add_argument("--sim-time", type=float, default=0.03)
    ap.add_argument("--malloc", nargs="+", choices=list(ALLOCATORS), default=None,
                    help="time the --tiles beds in sweep order under these allocators (reports/scale/allocator.md)")
    ap.add_argument("--repeats", type=int, default=2, help="runs per allocator and N with --malloc")
    a = ap.parse_args()
    if a.one:
        args = json.loads(a.one)
        if args["kind"] == "steps":
            rec = steps_point(args["bed"], args["kx"], args["ky"], args["order"], args["sorted"])
        else:
            rec = collider_point(args["factor"], args["sim_time"], args["target_interv"], args["out"])
        print(json.dumps(rec))
        return
    if a.malloc:
        import scaling

        for alloc in a.malloc:
            lib = ALLOCATORS[alloc][0].get("LD_PRELOAD")
            if lib and not os.path.exists(lib):
                print(f"--malloc {alloc}: {lib} is missing (apt-get install {ALLOCATORS[alloc][1]})", file=sys.stderr)
                sys.exit(2)
        bed = a.bed or scaling.default_bed_path()
        for t in a.tiles:
            kx, ky = (int(v) for v in t.split("x"))
            for rep in range(1, a.repeats + 1):
                for alloc in a.malloc:
                    name = f"malloc-{kx}x{ky}-{alloc}-r{rep}"
                    launch({"kind": "steps", "bed": bed, "kx": kx, "ky": ky, "order": "zsort", "sorted": False},
                           os.path.join(OUT, name + ".json"), ALLOCATORS[alloc][0], {"allocator": alloc})
        print(malloc_table())
        if not (a.steps or a.collider):
            return
    if a.steps:
        import scaling

        bed = a.bed or scaling.default_bed_path()
        for t in a.tiles:
            kx, ky = (int(v) for v in t.split("x"))
            for order in a.orders:
                for srt in ([False, True] if a.sorted else [False]):
                    name = f"steps-{kx}x{ky}-{order}{'-sorted' if srt else ''}"
                    launch({"kind": "steps", "bed": bed, "kx": kx, "ky": ky, "order": order, "sorted": srt},
                           os.path.join(OUT, name + ".json"))
    if a.collider:
        for f in a.verlet:
            name = f"collider-v{f:g}-ti{a.target_interv}-t{a.sim_time:g}"
            launch({"kind": "collider", "factor": f, "sim_time": a.sim_time, "target_interv": a.target_interv,
                    "out": os.path.join(OUT, name)}, os.path.join(OUT, name + ".json"))
    print(table())


if __name__ == "__main__":
    main()
