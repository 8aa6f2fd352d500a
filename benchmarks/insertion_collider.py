"""CPU cost of inserting one group into a periodic bed: YADE's InsertionSortCollider.

The bed: ``--bed`` spheres of reference_fast_1e5's PSD (experiments/scenes/reference_fast_1e5.toml,
4 x 4 mm periodic) on an FCC lattice (nearest neighbours 1 um further apart than the largest
diameter, so no contacts), at rest on the floor; then one group of ``--group`` spheres of the
same PSD placed by ``yadelib.insertion.place_group`` in the scene's insertion volume, in the
deposition's order (``yadelib.locality.sweep_order``), and handed to YADE either

* ``--mode at_once`` (the code before this benchmark): the whole group in one step, whose
  collider run re-sorts from scratch along z when YADE's threshold says so
  (``yadelib.deposition.YADE_RESORT_FRACTION``), or
* ``--mode chunk``: ``--chunk`` spheres per step (chunks below that threshold are
  insertion-sorted into the collider's lists instead of re-sorted), or
* ``--mode deposition`` (the code after): the whole group in one step, its collider run as
  ``yadelib.deposition.resort_plan`` decides: a re-sort swept along the lateral axis
  ``lateral_sweep_axis`` picks, or YADE's re-sort along z, each by a fresh collider
  (``engine.step_sweeping_along``, ``engine.renew_collider``); ``--collider yade`` makes those
  re-sorts as the code before the fresh collider did (``doSort`` on the collider in place, or
  YADE's own re-sort), whose next collider runs carry the bounds YADE's re-sort leaves with
  wrong periods through the whole bound list,

then stepped until every sphere is in and ``--after`` more steps.  Reported, per phase: CPU
seconds of the process (``time.process_time``; the machine is shared, wall time is not the
figure), steps, ``InsertionSortCollider.numReinit`` (YADE's count of full re-sorts) and the
interactions; ``--trace``: the CPU of each collider run in the ``--after`` steps (a step whose
``numAction`` went up) and the interactions, real and all, after it.  The CPU of the insertion
is that of the steps from the first sphere added until ``--after`` steps after the last, less
the same number of steps at the bed's own cost.

One process per point, one thread, nice:

    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/insertion_collider.py --bed 50000 --group 12800 --mode at_once
    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/insertion_collider.py --bed 50000 --group 12800 --mode deposition
    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/insertion_collider.py --bed 50000 --group 12800 --mode chunk --chunk 1000

(each about 2 min of one core; ``--json F`` appends the point to F); the collider runs after a
re-sort, by the collider in place (before) and by a fresh one (now), about 20 s each:

    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/insertion_collider.py --bed 6000 --group 1000 --after 300 --trace --mode deposition --collider yade
    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/insertion_collider.py --bed 6000 --group 1000 --after 300 --trace --mode deposition --collider fresh

and the decisions the
deposition takes on a scene (the reference: z kept at all seven insertions, about 6 min):

    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/insertion_collider.py --decisions experiments/scenes/reference.toml --until 0.0845
  The lattice bed is not a
settled one: its height for a given N (0.67 mm at 50000) and so the number of spheres per unit
height, which sets the cost of a sweep along z, differ from a deposited bed's (reports/scale/insertion.md).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

SCENE = "experiments/scenes/reference_fast_1e5.toml"


def fcc_bed(scene, n, rng):
    """(positions (n, 3), radii (n,)) [m]: n spheres of the scene's PSD on the first sites of an
    FCC lattice filling the periodic box sideways (an integer number of cells each way)."""
    from yadelib import psd, synthetic

    d, _ = psd.powder_particles(scene.powder, n, rng)
    d_max = float(d.max())
    Lx, Ly = scene.box.length_x, scene.box.length_y
    a_min = (d_max + 1e-6) * np.sqrt(2.0)  # cube edge for nearest neighbours d_max + 1 um apart
    nx, ny = int(Lx // a_min), int(Ly // a_min)
    ax, ay = Lx / nx, Ly / ny
    az = a_min
    nz = int(np.ceil(n / (4 * nx * ny)))
    sites = synthetic.lattice_sites(synthetic.FCC_BASIS, (nx, ny, nz), (ax, ay, az))
    sites = sites[np.lexsort((sites[:, 1], sites[:, 0], sites[:, 2]))][:n]
    sites[:, 2] += d_max / 2 + 1e-7
    return sites, d / 2


def decisions(scene_path, until):
    """Run ``scene_path`` to ``until`` [s] of simulated time and print the deposition's decision
    at each insertion (``lateral_sweep_axis``: axis or None, re-sort asked for, pair tests of the
    sweeps along x, y, z and of the insertion sort) and the ratio it compares with
    LATERAL_SWEEP_GAIN."""
    from yadelib import deposition
    from yadelib.config import load_scene

    real = deposition.lateral_sweep_axis

    def spy(scene, positions, radii, n_new, n_before):
        axis, force, tests = real(scene, positions, radii, n_new, n_before)
        resorts = deposition.yade_resorts(n_before, n_new)
        ratio = (tests[2] if resorts else tests[3]) / min(tests[:2]) if tests else float("nan")
        print(f"{n_new} new onto {n_before} bodies: YADE {'re-sorts' if resorts else 'insertion-sorts'}, "
              f"tests x, y, z, insertion sort {tests}, ratio {ratio:.2f} -> axis {axis}, asked {force}", flush=True)
        return axis, force, tests

    deposition.lateral_sweep_axis = spy
    scene = load_scene(scene_path).with_overrides({"stopping.max_time": until})
    deposition.Deposition(scene, None, progress=False).run()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bed", type=int, default=50000)
    ap.add_argument("--group", type=int, default=12800)
    ap.add_argument("--mode", choices=["at_once", "chunk", "deposition"], default="deposition")
    ap.add_argument("--chunk", type=int, default=100, help="--mode chunk: spheres per step")
    ap.add_argument("--after", type=int, default=5, help="steps after the last sphere is in")
    ap.add_argument("--collider", choices=["fresh", "yade"], default="fresh",
                    help="--mode deposition: re-sorts by a fresh collider (the suite), or by the one in place (before)")
    ap.add_argument("--trace", action="store_true", help="print the CPU of each collider run in the --after steps")
    ap.add_argument("--json", default=None, help="append the point as one JSON line to this file")
    ap.add_argument("--pairs", default=None, help="save the interactions (id1, id2) after the last insertion step (.npy)")
    ap.add_argument("--decisions", default=None, metavar="SCENE",
                    help="instead: run SCENE to --until and print the deposition's decision at each insertion")
    ap.add_argument("--until", type=float, default=0.0845, help="--decisions: simulated time [s]")
    a = ap.parse_args(argv)
    if a.decisions:
        return decisions(a.decisions, a.until)

    from yadelib.config import load_scene

    scene = load_scene(SCENE)
    if a.collider == "yade":  # the re-sort by the collider in place: doSort, as before engine.renew_collider
        from yadelib import engine as _engine

        def in_place():
            c = _engine.collider()
            c.doSort = True
            return c
        _engine.renew_collider = in_place
    rng = np.random.default_rng(1)
    pos, rad = fcc_bed(scene, a.bed, rng)
    from yadelib import deposition, engine, insertion, locality, psd

    O = engine.O
    ys = engine.YadeScene(scene)
    names = [scene.powder.components[0].material] * len(rad)
    ys.add_spheres(pos, rad, names)
    coll = [e for e in O.engines if e.label == "collider"][0]
    out = {"bed": a.bed, "group": a.group, "mode": a.mode, "collider": a.collider, "bed_top_m": float((pos[:, 2] + rad).max())}

    def phase(name, steps):
        c0, w0, r0, it0 = time.process_time(), time.time(), coll.numReinit, O.iter
        O.run(steps, True)
        out[name] = {"cpu_s": time.process_time() - c0, "wall_s": time.time() - w0, "steps": O.iter - it0,
                     "reinit": coll.numReinit - r0, "interactions": len(O.interactions)}
        print(name, json.dumps(out[name]), flush=True)

    phase("first_step", 1)  # the collider's first (full) sort of the bed
    phase("bed_steps", 20)
    # the group, placed as yadelib.deposition places it
    d, _ = psd.powder_particles(scene.powder, a.group, rng)
    low, high = insertion.insertion_region(scene)
    per = (scene.box.length_x, scene.box.length_y)
    gpos, placed, deferred = insertion.place_group(d / 2, low, high, rng, per, max_attempts=scene.insertion.max_attempts,
                                                   inset=insertion.region_inset(scene))
    order = locality.sweep_order(gpos, engine.SORT_AXIS)
    gpos, grad = gpos[order], (d / 2)[placed][order]
    out["placed"] = int(len(grad))
    if a.mode in ("at_once", "deposition"):
        chunks = [len(grad)]
    else:
        chunks = [a.chunk] * (len(grad) // a.chunk) + ([len(grad) % a.chunk] if len(grad) % a.chunk else [])
    out["chunks"] = len(chunks)
    c0, w0, r0, it0 = time.process_time(), time.time(), coll.numReinit, O.iter
    k = 0
    for size in chunks:
        before = len(O.bodies)
        ys.add_spheres(gpos[k:k + size], grad[k:k + size], names[:size])
        k += size
        axis = None
        if a.mode == "deposition":  # yadelib.deposition's rule, as Deposition.insert_group and run apply it
            p, _, _, r, _ = ys.sphere_arrays()
            axis, force, tests = deposition.resort_plan(scene, p, r, size, before)
            out["tests_sweep_xyz_insertion_sort"] = tests
            out["resort_asked_for"] = force
        if axis is None:
            O.run(1, True)
        else:
            out["sweep_axis"] = axis
            out["floor_interactions_restored"] = engine.step_sweeping_along(axis, force, ys.wall_ids, ys.sphere_ids)
    if a.pairs:
        np.save(a.pairs, np.array(sorted((i.id1, i.id2) for i in O.interactions.all(False)), int).reshape(-1, 2))
    if a.trace:
        runs, overhead = [], 0.0  # overhead: the trace's own counting, left out of the CPU
        for _ in range(a.after):
            t0, n0 = time.process_time(), engine.collider().numAction
            O.run(1, True)
            if engine.collider().numAction != n0:
                t1 = time.process_time()
                runs.append({"step": O.iter - it0, "cpu_s": round(t1 - t0, 4),
                             "interactions": len(O.interactions), "real": sum(1 for i in O.interactions if i.isReal)})
                print("collider run", json.dumps(runs[-1]), flush=True)
                overhead += time.process_time() - t1
        out["collider_runs_after"] = runs
        c0 += overhead
    else:
        O.run(a.after, True)
    coll = engine.collider()  # a fresh one after a re-sort the suite made
    out["insertion"] = {"cpu_s": time.process_time() - c0, "wall_s": time.time() - w0, "steps": O.iter - it0,
                        "reinit": coll.numReinit - r0, "interactions": len(O.interactions)}
    print("insertion", json.dumps(out["insertion"]), flush=True)
    phase("after_steps", 20)
    per_step = out["after_steps"]["cpu_s"] / out["after_steps"]["steps"]
    out["insertion_extra_cpu_s"] = out["insertion"]["cpu_s"] - per_step * out["insertion"]["steps"]
    print(json.dumps({k: out[k] for k in ("bed", "group", "mode", "chunks", "placed", "insertion_extra_cpu_s")}))
    if a.json:
        with open(a.json, "a") as fh:
            fh.write(json.dumps(out) + "\n")


if __name__ == "__main__":
    main()
