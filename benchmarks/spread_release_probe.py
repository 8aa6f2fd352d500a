"""What a spreading pass's supply carries into the traverse, in YADE: one pass of one seed with the
supply released at --ke-supply (the layer settled at --ke-layer, as benchmarks/spread_ke_split.py),
recording (issue 15, the KE* < 1e-4 release that separates YADE and LAMMPS):

* at the release, every real interaction's load: kind (sphere-sphere, floor, tool, column wall),
  |F_n| [N], the friction mobilised |F_s| / (mu |F_n|), the rolling moment mobilised
  |M_b| / (maxBendPl |F_n|), the twisting moment |M_tw| [N m];
* after the release, the spheres (positions, velocities, spins) at every check until the layer
  has settled, with the tool's x.

    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/spread_release_probe.py --seed 1 \
        --ke-supply 1e-4 --ke-layer 1e-4 --out results/release_probe/yade_s1_4

Writes OUT/probe.npz (``contacts_*`` at the release; ``frame_*`` after it) and OUT/split.json
(as spread_ke_split's, so that ``spread_ke_split.py --summarise`` reads it).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, HERE)

KINDS = ("sphere", "floor", "tool", "column")


def contact_loads(run, pass_):
    """Per real interaction: kind index (KINDS), |F_n|, friction and rolling mobilisation, |M_twist|."""
    from yadelib import engine

    O = engine.O
    tool, column = set(pass_.tool_ids), set(pass_.column_ids)
    walls = set(run.ys.wall_ids)
    out = []
    for I in O.interactions:
        if not I.isReal:
            continue
        p = I.phys
        other = I.id1 if I.id2 in run.ys.particle_ids else I.id2
        kind = 1 if other in walls else 2 if other in tool else 3 if other in column else 0
        fn = p.normalForce.norm()
        mu = p.tangensOfFrictionAngle
        fric = p.shearElastic.norm() / (mu * fn) if fn > 0 else 0.0
        cap = p.maxBendPl * fn
        roll = p.momentBend.norm() / cap if cap > 0 else 0.0
        out.append((kind, fn, fric, roll, p.momentTwist.norm()))
    return np.array(out).reshape(-1, 5)


class Recorder:
    """A do-nothing stage (``yadelib.stages.Stage``'s interface) that keeps a frame at every check
    after the release."""

    def __init__(self, pass_):
        self.pass_, self.frames = pass_, []

    def every_chunk(self, run):
        if self.pass_.phase == "supply":
            return
        pos, vel, angvel, radii, _ = run.ys.sphere_arrays()
        ids = np.array([run.ys.particle_ids[b] for b in run.ys.sphere_ids])
        self.frames.append((float(run.engine.O.time - run.t0), self.pass_.x, ids, pos, vel, angvel, radii))

    def on_chunk(self, run):
        pass

    def done(self, run):
        return True

    def work(self, run):
        return 0.0

    def record(self, run):
        return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default=os.path.join(HERE, "experiments/scenes/spread_small.toml"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ke-supply", type=float, required=True)
    ap.add_argument("--ke-layer", type=float, required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    from benchmarks.spread_ke_split import layer_record, supply_record
    from yadelib import threads
    from yadelib.config import load_scene
    from yadelib.fileio import atomic_write

    base = load_scene(a.scene).with_overrides({"seed": a.seed})
    s_sup = base.with_overrides({"fidelity.ke_threshold": a.ke_supply})
    s_lay = base.with_overrides({"fidelity.ke_threshold": a.ke_layer})
    os.makedirs(a.out, exist_ok=True)
    threads.set_before_import(s_lay)
    from yadelib.bed import Bed
    from yadelib.recoater import spreading_run

    run, pass_ = spreading_run(s_lay, a.out, vtk=False, progress=False)
    pass_.scene = s_sup
    rec = Recorder(pass_)
    run.stages.append(rec)
    loads = {}
    start = pass_._start

    def _start(r):
        loads["at"] = contact_loads(r, pass_)
        start(r)

    pass_._start = _start
    bed = run.run()
    t_rel = pass_.traverse_times[0] - run.t0
    times, ke = np.asarray(run.history["time"]), np.asarray(run.history["ke_star"])
    k = int(np.argmin(np.abs(times - t_rel)))
    out = {"engine": "yade", "seed": a.seed, "ke_supply": a.ke_supply, "ke_layer": a.ke_layer,
           "release_time_s": t_rel, "release_ke_star": float(ke[k]), "final_ke_star": float(ke[-1]),
           "end_time_s": float(times[-1]), "status": bed.status, "box_length_y_m": base.box.length_y}
    out.update(supply_record(Bed.load(os.path.join(a.out, "supply.npz")), s_lay))
    out.update(layer_record(bed, s_lay, pass_.accounting(run)["particles_on_plate"]))
    fr = rec.frames
    np.savez_compressed(os.path.join(a.out, "probe.npz"), contacts=loads.get("at", np.zeros((0, 5))),
                        frame_t=np.array([f[0] for f in fr]), frame_tool_x=np.array([f[1] for f in fr]),
                        **{f"frame_{n}_{j}": f[2 + m] for j, f in enumerate(fr)
                           for m, n in enumerate(("ids", "pos", "vel", "angvel", "radii"))})
    atomic_write(os.path.join(a.out, "split.json"), json.dumps(out, indent=2))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
