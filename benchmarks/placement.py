"""CPU time of ``yadelib.insertion.place_group`` for one insertion group of a large scene.

Draws the scene's particles as ``Deposition`` does (the same rng and PSD), takes the first
``insertion.group_size`` of them, and places them in the scene's insertion volume (engine-free):

* ``empty``: the first group, nothing else in the volume;
* ``with previous group``: the second group, with the first group's spheres lowered by
  ``--drop`` [m] (an assumed fall; default half the volume's thickness) passed as the spheres
  already there (those whose top is above the volume's bottom less one largest radius, the
  selection of ``Deposition.insert_group``).

Prints the CPU seconds (``time.process_time``) of each and the spheres placed / deferred.  Run
(the 12800-sphere groups of the 1e5 bed, reports/scale/README.md):

    nice -n 10 /usr/bin/python3 benchmarks/placement.py --scene experiments/scenes/reference_fast_1e5.toml
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", required=True)
    ap.add_argument("--drop", type=float, default=None, help="fall of the first group before the second [m]")
    ap.add_argument("--save", help="write both groups' positions and placed indices to this .npz (to compare "
                    "two versions of place_group)")
    a = ap.parse_args()
    from yadelib import psd
    from yadelib.config import load_scene
    from yadelib.insertion import insertion_region, place_group, region_inset, target_particle_count

    scene = load_scene(a.scene)
    ins, box = scene.insertion, scene.box
    rng = np.random.default_rng(scene.seed)  # Deposition's rng for layer 0
    d, _ = psd.powder_particles(scene.powder, target_particle_count(scene), rng)
    radii = d / 2
    n = min(ins.group_size, len(radii) // 2)
    low, high = insertion_region(scene)
    per = (box.length_x, box.length_y) if box.kind == "periodic" else (0.0, 0.0)
    inset = region_inset(scene)
    drop = (high[2] - low[2]) / 2 if a.drop is None else a.drop

    c0 = time.process_time()
    pos1, placed1, deferred1 = place_group(radii[:n], low, high, rng, per, None, None, ins.max_attempts, inset)
    c1 = time.process_time()
    print(f"group of {n}, empty volume: {c1 - c0:.2f} s CPU, {len(placed1)} placed, {len(deferred1)} deferred")

    prev = pos1 - np.array([0.0, 0.0, drop])
    prev_r = radii[:n][placed1]
    near = prev[:, 2] + prev_r > low[2] - radii.max()
    c0 = time.process_time()
    pos2, placed2, deferred2 = place_group(radii[n:2 * n], low, high, rng, per, prev[near], prev_r[near],
                                        ins.max_attempts, inset)
    c1 = time.process_time()
    print(f"group of {n} with {int(near.sum())} spheres of the previous group (lowered {drop * 1e6:.0f} um): "
          f"{c1 - c0:.2f} s CPU, {len(placed2)} placed, {len(deferred2)} deferred")
    if a.save:
        np.savez(a.save, pos1=pos1, placed1=placed1, pos2=pos2, placed2=placed2)


if __name__ == "__main__":
    main()
