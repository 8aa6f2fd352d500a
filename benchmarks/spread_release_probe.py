"""What a spreading pass's supply carries into the traverse, in YADE: one pass of one seed with the
supply released at --ke-supply (the layer settled at --ke-layer, as benchmarks/spread_ke_split.py)
and, with --reset-tool-contacts, the tool's interactions erased at the release, recording (issue 15:
the KE* < 1e-4 release that seemed to separate YADE and LAMMPS):

* at the release, every real interaction's load: kind (sphere-sphere, floor, tool, column wall),
  |F_n| [N], the friction mobilised |F_s| / (mu |F_n|), the rolling moment mobilised
  |M_b| / (maxBendPl |F_n|), the twisting moment |M_tw| [N m];
* after the release, the spheres (positions, velocities, spins) at every check until the layer
  has settled, with the tool's x.

    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/spread_release_probe.py --seed 1 \
        --ke-supply 1e-4 --ke-layer 1e-4 --out results/release_probe/yade_s1_4

Writes OUT/probe.npz (``contacts`` at the release; ``frame_*`` after it) and OUT/split.json
(as spread_ke_split's, so that ``spread_ke_split.py --summarise`` reads it).

    /usr/bin/python3 benchmarks/spread_release_probe.py --contacts DIR [DIR ...]
    /usr/bin/python3 benchmarks/spread_release_probe.py --kinematics DIR [DIR ...]

print, as markdown tables, the contacts' loads at the release of probe runs, and the pass after
the release of probe runs (YADE) or spread_ke_split runs (LAMMPS, from their traverse dumps):
at times [ms] after the release, the mass-weighted mean z and x of the spheres [um], how many
are ahead of the column's front wall (x > insertion.x_max), the 99th percentile of x [um], the
rms speed [mm/s].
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


TIMES_MS = (0.7, 1.4, 2.9, 5.0, 7.2, 10.1, 14.4, 20.2, 27.0)


def pass_metrics(pos, radii, vel, x_front):
    m = np.asarray(radii) ** 3
    x, z = pos[:, 0], pos[:, 2]
    return (1e6 * np.sum(m * z) / m.sum(), 1e6 * np.sum(m * x) / m.sum(), int(np.sum(x > x_front)),
            1e6 * np.percentile(x, 99), 1e3 * np.sqrt(np.mean(np.sum(vel ** 2, 1))))


def run_frames(folder, scene):
    """[(ms after the release, pass_metrics)] of a probe run (probe.npz) or a LAMMPS run (its traverse dumps)."""
    import glob
    import re

    x_front = scene.insertion.x_max
    t0 = json.load(open(os.path.join(folder, "split.json")))["release_time_s"]
    probe = os.path.join(folder, "probe.npz")
    if os.path.exists(probe):
        p = np.load(probe)
        return [(1e3 * (t - t0), pass_metrics(p[f"frame_pos_{j}"], p[f"frame_radii_{j}"], p[f"frame_vel_{j}"], x_front))
                for j, t in enumerate(p["frame_t"])]
    from yadelib import lammps, lammps_spread

    dt = lammps_spread.spread_setup(scene).dt
    out = []
    for path in glob.glob(os.path.join(folder, "traverse.*.dump")):
        c = lammps.read_dump(path)
        step = int(re.search(r"traverse\.(\d+)\.dump$", path).group(1))
        out.append((1e3 * (step * dt - t0), pass_metrics(np.column_stack([c["x"], c["y"], c["z"]]), c["radius"],
                                                        np.column_stack([c["vx"], c["vy"], c["vz"]]), x_front)))
    return sorted(out)


def print_kinematics(folders, scene):
    print("| run | t after release [ms] | mean z [um] | mean x [um] | ahead of the column | x 99 % [um] | v rms [mm/s] |\n"
          "|---|---|---|---|---|---|---|")
    for d in folders:
        frames = run_frames(d, scene)
        for t in TIMES_MS:
            ft, (zc, xc, ahead, x99, v) = min(frames, key=lambda f: abs(f[0] - t))
            print(f"| {os.path.basename(d.rstrip('/'))} | {ft:.1f} | {zc:.1f} | {xc:.1f} | {ahead} | {x99:.1f} | {v:.1f} |")


def print_contacts(folders):
    print("| run | contacts with | n | sum F_n [N] | friction mobilised, mean | share sliding (> 0.99) | "
          "rolling mobilised, mean | share at the rolling cap (> 0.99) |\n|---|---|---|---|---|---|---|---|")
    for d in folders:
        c = np.load(os.path.join(d, "probe.npz"))["contacts"]
        for k, name in enumerate(KINDS):
            s = c[c[:, 0] == k]
            if len(s):
                print(f"| {os.path.basename(d.rstrip('/'))} | {name} | {len(s)} | {s[:, 1].sum():.3g} | {s[:, 2].mean():.3f} | "
                      f"{(s[:, 2] > 0.99).mean():.3f} | {s[:, 3].mean():.3f} | {(s[:, 3] > 0.99).mean():.3f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default=os.path.join(HERE, "experiments/scenes/spread_small.toml"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ke-supply", type=float)
    ap.add_argument("--ke-layer", type=float)
    ap.add_argument("--out")
    ap.add_argument("--reset-tool-contacts", action="store_true",
                    help="erase the tool's interactions at the release (the collider makes them anew, without their "
                         "history next step): what LAMMPS' pass did until its tool's fix was kept through the release")
    ap.add_argument("--contacts", nargs="+", metavar="DIR")
    ap.add_argument("--kinematics", nargs="+", metavar="DIR")
    a = ap.parse_args(argv)
    if a.contacts or a.kinematics:
        from yadelib.config import load_scene

        print_contacts(a.contacts) if a.contacts else print_kinematics(a.kinematics, load_scene(a.scene))
        return 0
    from benchmarks.spread_ke_split import run_yade, split_scenes
    from yadelib.fileio import atomic_write

    scenes = split_scenes(a)
    if scenes is None:
        return 2
    base, scene = scenes
    os.makedirs(a.out, exist_ok=True)
    recorders, loads = [], {}

    def prepare(run, pass_):
        rec = Recorder(pass_)
        recorders.append(rec)
        run.stages.append(rec)
        start = pass_._start

        def _start(r, *release):
            loads["at"] = contact_loads(r, pass_)
            if a.reset_tool_contacts:
                from yadelib import engine

                for b in pass_.tool_ids:
                    for i in list(engine.O.bodies[b].intrs()):
                        engine.O.interactions.erase(i.id1, i.id2)
            start(r, *release)

        pass_._start = _start

    out = {"engine": "yade", "seed": a.seed, "ke_supply": a.ke_supply, "ke_layer": a.ke_layer,
           "reset_tool_contacts": a.reset_tool_contacts, "box_length_y_m": base.box.length_y}
    out.update(run_yade(scene, a.out, prepare))
    rec = recorders[0]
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
