"""Which wall contact sets LAMMPS' spread layer: the LAMMPS pass of one scene with its walls' numbers
swapped one at a time between Hertz's plane and YADE's wall bodies, over several seeds.

    nice -n 10 /usr/bin/python3 benchmarks/lammps_wall_variants.py [--scene experiments/scenes/spread_small.toml] \
        [--seeds 1 2 3] [--variants plane floor tool floor_rolling both] \
        [--runs results/lammps_wall_variants] [--report reports/spreading]

``lammps.lammps_setup`` gives the floor YADE's box contact and the tool (and a column's walls)
YADE's facet contact (``contact.YADE_WALL_RADII``).  The variants, each the LAMMPS run of
experiments/lammps_spread.py with ``yadelib.lammps.contact_parameters`` wrapped in this process:

  plane          both walls LAMMPS' own plane (R* = R, cap mu_r R |F_n|): the set-up before
  floor          YADE's box on the floor, the plane on the tool
  tool           the plane on the floor, YADE's facet on the tool
  floor_rolling  on the floor only YADE's box's rolling numbers (mu_r / 2, k_roll), the plane's
                 stiffness (kn, kt); YADE's facet on the tool
  both           the set-up as it is (the same runs as benchmarks/spread_engines.py's LAMMPS ones)

One run per (variant, seed) into RUNS/<variant>_s<seed>/ (skipped when its layer.json is of this
scene); then REPORT/lammps_wall_variants.md: layer phi, coverage, mass per area and the spheres on
the plate, mean +- sample s.d. per variant.  Exit 0 when every run gave a layer, 3 when some did not.
"""
import argparse
import dataclasses
import json
import os
import runpy
import shlex
import sys

import numpy as np

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, HERE)

from yadelib.config import load_scene  # noqa: E402
from yadelib.fileio import atomic_write  # noqa: E402

sys.path.insert(0, os.path.join(HERE, "benchmarks"))
from spread_engines import cached_run  # noqa: E402  (one run, cached by scene identity)

VARIANTS = {
    "plane": "both walls LAMMPS' plane (R* = R, cap mu_r R F_n): the set-up before",
    "floor": "YADE's box on the floor, the plane on the tool",
    "tool": "the plane on the floor, YADE's facet on the tool",
    "floor_rolling": "floor: YADE's box's mu_r / 2 and k_roll, the plane's kn, kt; tool: YADE's facet",
    "both": "YADE's box on the floor, YADE's facet on the tool: the set-up as it is",
}
QUANTITIES = ("layer_packing_fraction", "coverage", "mass_per_area", "particles_on_plate")


def wrapped_contact_parameters(variant):
    """``yadelib.lammps.contact_parameters`` with the walls of ``variant``."""
    from yadelib import lammps

    original = lammps.contact_parameters

    def parameters(scene, mat_i, mat_j=None, pair="granular_tsuji", speed=None, wall=None, wall_radius=0.0):
        plane = (variant == "plane" or (variant == "floor" and wall == "facet")
                 or (variant == "tool" and wall == "box"))
        # LAMMPS' own wall is not corrected for a roller's curvature either (wall_radius: the facet's)
        c = original(scene, mat_i, mat_j, pair, speed, wall=None if plane else wall,
                     wall_radius=0.0 if plane else wall_radius)
        if variant == "floor_rolling" and wall == "box":
            bare = original(scene, mat_i, mat_j, pair, speed, wall=None)
            c = dataclasses.replace(c, kn=bare.kn, kt=bare.kt)
        return c

    return parameters


def run_variant_here(variant, argv):
    """In this process: experiments/lammps_spread.py ``argv`` with the walls of ``variant``."""
    from yadelib import lammps

    lammps.contact_parameters = wrapped_contact_parameters(variant)
    script = os.path.join(HERE, "experiments", "lammps_spread.py")
    sys.path.insert(0, os.path.dirname(script))
    sys.argv = [script, *argv]
    runpy.run_path(script, run_name="__main__")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="experiments/scenes/spread_small.toml")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--runs", default="results/lammps_wall_variants")
    ap.add_argument("--report", default="reports/spreading")
    args = ap.parse_args(argv)
    scene_path = os.path.abspath(os.path.join(HERE, args.scene))
    scene = load_scene(scene_path)
    runs = os.path.abspath(os.path.join(HERE, args.runs))
    os.makedirs(runs, exist_ok=True)
    rows, missing = [], []
    for variant in args.variants:
        layers = []
        for seed in args.seeds:
            folder = os.path.join(runs, f"{variant}_s{seed}")
            done = os.path.join(folder, "layer.json")
            scene_id = scene.with_overrides({"seed": seed}).identity()
            cmd = ["nice", "-n", "10", sys.executable, os.path.abspath(__file__), "--one", variant,
                   "--scene", scene_path, "--out", folder, "--seed", str(seed)]
            cached_run(cmd, folder, scene_id, os.path.join(runs, "runs.log"), f"{variant} seed {seed}")
            if os.path.exists(done):
                with open(done) as fh:
                    layers.append(json.load(fh))
            else:
                missing.append(f"{variant} seed {seed}")
        rows.append((variant, layers))
    command = "nice -n 10 /usr/bin/python3 benchmarks/lammps_wall_variants.py " + shlex.join(
        ["--scene", args.scene, "--seeds", *map(str, args.seeds), "--variants", *args.variants,
         "--runs", args.runs, "--report", args.report])
    lines = [f"# LAMMPS' spread layer of `{scene.name}` with its walls' contacts swapped", "",
             "Made by (runs cached in the `--runs` folder, not committed):", "", f"    {command}", "",
             "LAMMPS only (`experiments/lammps_spread.py`, the walls' numbers of `yadelib.lammps.contact_parameters` "
             "swapped in the run's process; `contact.YADE_WALL_RADII`). Mean ± sample s.d. over the seeds (n). "
             "The YADE layer of the same scene and seeds: `lammps_comparison.md`.", "",
             "| variant | walls | n | layer φ | coverage | mass per area [kg/m²] | on the plate |",
             "|---|---|---|---|---|---|---|"]
    for variant, layers in rows:
        cells = []
        for q in QUANTITIES:
            x = np.array([l[q] for l in layers], float)
            cells.append("–" if not len(x) else f"{x.mean():.4g} ± {x.std(ddof=1):.2g}" if len(x) > 1 else f"{x[0]:.4g}")
        lines.append(f"| `{variant}` | {VARIANTS[variant]} | {len(layers)} | " + " | ".join(cells) + " |")
    if missing:
        lines += ["", "Runs without a layer: " + ", ".join(missing) + "."]
    report = os.path.join(HERE, args.report)
    os.makedirs(report, exist_ok=True)
    atomic_write(os.path.join(report, "lammps_wall_variants.md"), "\n".join(lines) + "\n")
    print("\n".join(lines[-len(rows) - 2:]))
    return 3 if missing else 0


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == "--one":
        run_variant_here(sys.argv[2], sys.argv[3:])
    else:
        sys.exit(main())
