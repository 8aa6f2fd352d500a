"""Which use of the KE* stop separates YADE and LAMMPS on a spreading scene (issue 15).

The scene's stopping.ke_threshold is used twice: it releases the dosed supply (the column
settled, ``RecoaterPass.on_chunk`` / ``lammps_spread.pass_lines``) and it ends the run (the
spread layer settled, ``Deposition.run`` / the second ``lammps.settle_lines``).  This script
runs one pass of one engine with the two set apart by the scene's own fields:
``supply.ke_threshold`` = --ke-supply releases the supply (``yadelib.spreading.supply_release``,
the same rule in both engines) and ``fidelity.ke_threshold`` = --ke-layer ends the run.

    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/spread_ke_split.py --engine yade \
        --scene experiments/scenes/spread_small.toml --seed 1 --ke-supply 1e-3 --ke-layer 1e-4 --out results/ke_split/yade_s1_3_4
    /usr/bin/python3 benchmarks/spread_ke_split.py --summarise results/ke_split

One run writes OUT/split.json: the supply at its release (simulated time [s], KE*, particles,
its top (95th percentile of z + r) [m], the packing of the column below that top, the mean
centre height [m]) and the layer (phi, mass per area [kg/m^2], particles on the plate, the
final KE*).  --summarise prints a markdown table, mean +- s.d. over the seeds of each
(engine, ke_supply, ke_layer).
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, HERE)


def supply_record(bed, scene) -> dict:
    """The supply column at its release: particles, top [m] (95th percentile of z + r), packing of
    the column x in [insertion.x_min, x_max] below that top, mean centre height [m]."""
    pos, r = np.asarray(bed.positions), np.asarray(bed.radii)
    ins = scene.insertion
    inside = (pos[:, 0] >= ins.x_min) & (pos[:, 0] <= ins.x_max)
    top = float(np.percentile(pos[inside, 2] + r[inside], 95))
    vol = float(np.sum(4.0 / 3.0 * np.pi * r[inside] ** 3))
    return {"supply_n": int(inside.sum()), "supply_top_m": top, "supply_mean_z_m": float(pos[inside, 2].mean()),
            "supply_phi": vol / ((ins.x_max - ins.x_min) * scene.box.length_y * top)}


def layer_record(bed, scene, on_plate) -> dict:
    from analysis.spreading import layer_analysis
    from yadelib.spreading import layer_window

    la = layer_analysis(bed, plate_height=scene.plate_height, gap=scene.recoater.gap, x_range=layer_window(scene))
    return {"layer_phi": la.metrics["layer_packing_fraction"], "mass_per_area": la.metrics["mass_per_area"],
            "on_plate": int(on_plate)}


def split_scenes(args, needed=("ke_supply", "ke_layer", "out")):
    """(base, split scene) of a split run from the command line ``args`` (scene, seed, ke_supply,
    ke_layer): the scene at the seed, and that scene with its supply released at KE* <
    ``ke_supply`` (``supply.ke_threshold``) and its layer settled at KE* < ``ke_layer``; None (with
    the message on stderr) when an option of ``needed`` is missing."""
    from yadelib.config import load_scene

    for name in needed:
        if getattr(args, name) is None:
            print(f"--{name.replace('_', '-')} is needed", file=sys.stderr)
            return None
    base = load_scene(args.scene).with_overrides({"seed": args.seed})
    return base, base.with_overrides({"supply.ke_threshold": args.ke_supply, "fidelity.ke_threshold": args.ke_layer})


def run_yade(scene, out, prepare=None):
    """One YADE pass of the split ``scene`` (:func:`split_scenes`); ``prepare(run, pass_)``, if
    given, is called before the run starts (the release probe adds its recorder there).  Returns
    the split record."""
    from yadelib import threads

    threads.set_before_import(scene)
    from yadelib.recoater import spreading_run

    run, pass_ = spreading_run(scene, out, vtk=False, progress=False)
    if prepare is not None:
        prepare(run, pass_)
    bed = run.run()
    from yadelib.bed import Bed

    t_rel = pass_.traverse_times[0] - run.t0 if pass_.traverse_times else None
    times, ke = np.asarray(run.history["time"]), np.asarray(run.history["ke_star"])
    k = int(np.argmin(np.abs(times - t_rel))) if t_rel is not None else -1
    rec = {"release_time_s": t_rel, "release_ke_star": float(ke[k]) if t_rel is not None else None,
           "final_ke_star": float(ke[-1]), "end_time_s": float(times[-1]), "status": bed.status,
           "check_interval_steps": int(round(scene.stopping.check_interval / run.engine.O.dt))}
    rec.update(supply_record(Bed.load(os.path.join(out, "supply.npz")), scene))
    rec.update(layer_record(bed, scene, pass_.accounting(run)["particles_on_plate"]))
    return rec


def run_lammps(scene, out):
    """One LAMMPS pass of the split ``scene``; the split record."""
    from yadelib import lammps_spread

    bed, supply, account = lammps_spread.spread_layer(scene, out)
    setup = lammps_spread.spread_setup(scene)
    hist = bed.history or {}
    times, ke = np.asarray(hist.get("time", [])), np.asarray(hist.get("ke_star", []))
    step = bed.provenance["extra"]["supply_settled_step"]
    t_rel = step * setup.dt if step is not None else None
    k = int(np.argmin(np.abs(times - t_rel))) if t_rel is not None and len(times) else -1
    rec = {"release_time_s": t_rel, "release_ke_star": float(ke[k]) if k >= 0 else None,
           "final_ke_star": float(ke[-1]) if len(ke) else None, "end_time_s": float(times[-1]) if len(times) else None,
           "status": bed.status, "check_interval_steps": setup.n_check}
    rec.update(supply_record(supply, scene))
    rec.update(layer_record(bed, scene, account["particles_on_plate"]))
    return rec


def supply_stats(root):
    """Per run: the supply at its release, from OUT/supply.npz (YADE) or OUT/supply.dump (LAMMPS):
    geometric coordination Z (sphere-sphere overlaps > 0, periodic in y), rms speed [m/s] and rms
    spin [rad/s], and the spin about z's share of the rotational energy.  The periodic width is
    the run's (``box_length_y_m`` of its split.json)."""
    from yadelib.bed import Bed
    from yadelib.geometry import sphere_contacts
    from yadelib.lammps import read_dump

    print("| run | Z | v rms [mm/s] | w rms [rad/s] | spin-z share |\n|---|---|---|---|---|")
    for path in sorted(glob.glob(os.path.join(root, "*", "split.json"))):
        d = os.path.dirname(path)
        with open(path) as fh:
            ly = json.load(fh)["box_length_y_m"]
        if os.path.exists(os.path.join(d, "supply.npz")):
            b = Bed.load(os.path.join(d, "supply.npz"))
            x, r, v, w = np.asarray(b.positions), np.asarray(b.radii), np.asarray(b.velocities), np.asarray(b.angular_velocities)
        else:
            c = read_dump(os.path.join(d, "supply.dump"))
            x = np.column_stack([c["x"], c["y"], c["z"]])
            r, v = np.asarray(c["radius"]), np.column_stack([c["vx"], c["vy"], c["vz"]])
            w = np.column_stack([c["omegax"], c["omegay"], c["omegaz"]])
        touching, _ = sphere_contacts(x, r, (0.0, 0.0, 0.0), (0.0, ly, 0.0))
        m = r ** 3
        z_share = float(np.sum(m * r ** 2 * w[:, 2] ** 2) / max(np.sum(m * r ** 2 * np.sum(w ** 2, 1)), 1e-300))
        print(f"| {os.path.basename(d)} | {2 * len(touching) / len(r):.3f} | {1e3 * np.sqrt(np.mean(np.sum(v ** 2, 1))):.3f} | "
              f"{np.sqrt(np.mean(np.sum(w ** 2, 1))):.2f} | {z_share:.2f} |")


def summarise(root):
    rows = {}
    for path in sorted(glob.glob(os.path.join(root, "*", "split.json"))):
        r = json.load(open(path))
        rows.setdefault((r["engine"], r["ke_supply"], r["ke_layer"]), []).append(r)
    keys = [("release_time_s", "{:.4f}"), ("release_ke_star", "{:.2e}"), ("supply_top_m", "{:.1f}", 1e6),
            ("supply_phi", "{:.4f}"), ("supply_mean_z_m", "{:.1f}", 1e6), ("end_time_s", "{:.4f}"),
            ("on_plate", "{:.1f}"), ("layer_phi", "{:.4f}"), ("mass_per_area", "{:.5f}")]
    head = ["engine", "KE* supply", "KE* layer", "seeds", "release t [s]", "KE* at release", "column top [um]",
            "column phi", "mean z [um]", "end t [s]", "on plate", "layer phi", "mass/area [kg/m2]"]
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for (eng, ks, kl), rs in sorted(rows.items()):
        cells = [eng, f"{ks:g}", f"{kl:g}", " ".join(str(r["seed"]) for r in rs)]
        for key in keys:
            v = np.array([r[key[0]] for r in rs], float) * (key[2] if len(key) > 2 else 1.0)
            cells.append(f"{key[1].format(v.mean())} ± {key[1].format(v.std(ddof=1) if len(v) > 1 else 0.0)}")
        print("| " + " | ".join(cells) + " |")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--engine", choices=("yade", "lammps"))
    p.add_argument("--scene", default=os.path.join(HERE, "experiments/scenes/spread_small.toml"))
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--ke-supply", type=float)
    p.add_argument("--ke-layer", type=float)
    p.add_argument("--out")
    p.add_argument("--summarise", metavar="ROOT")
    p.add_argument("--supply-stats", metavar="ROOT")
    a = p.parse_args(argv)
    if a.summarise:
        summarise(a.summarise)
        return 0
    if a.supply_stats:
        supply_stats(a.supply_stats)
        return 0
    from yadelib.fileio import atomic_write

    scenes = split_scenes(a, ("engine", "ke_supply", "ke_layer", "out"))
    if scenes is None:
        return 2
    base, scene = scenes
    os.makedirs(a.out, exist_ok=True)
    rec = (run_yade if a.engine == "yade" else run_lammps)(scene, a.out)
    rec.update(engine=a.engine, seed=a.seed, ke_supply=a.ke_supply, ke_layer=a.ke_layer,
               box_length_y_m=base.box.length_y)
    atomic_write(os.path.join(a.out, "split.json"), json.dumps(rec, indent=2))
    print(json.dumps(rec))
    return 0


if __name__ == "__main__":
    sys.exit(main())
