"""YADE against LAMMPS on one spreading scene: the same layer from both engines over several seeds,
its metrics side by side with their seed spreads, and the cost of a pass in each.

    nice -n 10 /usr/bin/python3 benchmarks/spread_engines.py [--scene experiments/scenes/spread_small.toml] \
        [--seeds 1 2 3] [--engines yade lammps] [--set path=value ...] \
        [--runs results/spread_engines] [--report reports/spreading]

One run per (engine, seed), each as its own command under ``nice -n 10`` with one thread
(YADE: experiments/spread.py --no-vtk; LAMMPS: experiments/lammps_spread.py), into
RUNS/<engine>_s<seed>/.  A cached run of the scene is used even where its engine's command is
absent from this checkout.  Resumable: a run whose layer.json exists (for this scene) is not run again; a
folder left without one (a killed run, or a run of the scene before it changed) is moved aside to RUNS/<engine>_s<seed>.attempt-<k> and run anew.
Then writes REPORT/lammps_comparison.md (the table: layer phi, coverage, mass per area and more,
mean +- s.d. per engine, the difference with its seed-to-seed spread, the targets phi +-0.01 and
mass per area +-3 %; the runs' status, accounting and cost; what differs between the engines'
tools; this command), REPORT/lammps_comparison.png and REPORT/lammps_comparison.json.
Exit 0 when every run gave a layer, 3 when some did not (they are named), 2 on bad arguments.
"""
import argparse
import glob
import json
import os
import shlex
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, HERE)

from analysis.compare import layer_comparison, layer_comparison_figure, layer_comparison_table  # noqa: E402
from analysis.pages import write_png  # noqa: E402
from yadelib.bed import Bed  # noqa: E402
from yadelib.config import ConfigError, load_scene  # noqa: E402
from yadelib.fileio import atomic_write, write_report_page  # noqa: E402

ENGINES = {"yade": "experiments/spread.py", "lammps": "experiments/lammps_spread.py"}
TOOL_DIFFERENCES = """\
* Blade: YADE builds it of facets (a box of triangles, each below 0.4 of the period) moved by
  `TranslationEngine`; LAMMPS uses an exact `region block ... side out` moved by
  `move v_x NULL NULL` under `fix wall/gran/region`. Both contact the spheres with the box's
  wall material and YADE's facet contact (below). A rounded lower edge (`recoater.edge_radius` > 0)
  exists only in YADE (a quarter cylinder of facets); LAMMPS refuses it (its block has sharp edges).
* The tool at the release: YADE's facets stand, then move, keeping their interactions; LAMMPS' region
  and fix are made once, before the supply settles, and moved by variables that are 0 until the
  release, so the spheres leaning on the tool keep their contact history too (until baab541 LAMMPS
  made the fix anew at the release and they lost it: `release_threshold.md`).
* Roller: YADE's is a polygon of facets (chords within (d_min/2)^2 / 8R of the circle) turned by
  `RotationEngine` about its moving axis; LAMMPS' is an exact `region cylinder y` with
  `move` and `rotate v_theta` about -y, and `fix wall/gran/region` takes the contact point's
  velocity from the region's translation and rotation.
* Tool extent in y: YADE's facets meet the spheres' periodic images; LAMMPS' region spans y in
  [-Ly, 2Ly] (regions do not wrap).
* Plate: `smooth` only in LAMMPS (`fix wall/gran zplane 0`, a true plane); YADE's floor is a box
  body. `rough` and `bed` plates are not set up in LAMMPS.
* Wall contacts: YADE 2023.02a gives a sphere of radius R R* = R/2 against a box (the floor) and
  2R/3 against a facet (the tool, the column's walls), and the rolling cap (mu_r / 2) R_mean |F_n|
  with R_mean = R and 3R/2; no parameter of its Hertz-Mindlin functors gives Hertz's R* = R of a
  plane. LAMMPS' walls (R* = R, cap mu_r R |F_n|) are given YADE's contacts: kn, kt times
  sqrt(R*/R), mu_r times R_mean / 2R, k_roll = krot / R_m^2 (`contact.YADE_WALL_RADII`,
  `tests/test_wall_contact.py`: R* within 1e-6, the rolling deceleration within 1e-3 in both).
  On a roller of radius Rc LAMMPS' exact cylinder takes R_L = 2 R Rc / (R + 2 Rc) for R (its
  `region cylinder` gives the granular wall rwall = 2 Rc) in its Hertz stiffness, pull-off, rolling
  torque and cap, where YADE's flat facets take R: the roller's numbers are the flat facet's times
  c = (R_m + 2 Rc) / (2 Rc) at the mean radius R_m (kn, kt times sqrt(c), mu_r and the surface
  energy times c, k_roll times c^2; `contact.lammps_wall_curvature_factor`, `tests/test_roller_contact.py`:
  R*, the cap and the rolling stiffness of a sphere of R_m within 1e-6 of YADE's facet). The dosing
  column's walls are flat and keep the flat facet's numbers.
  What still differs: LAMMPS' wall rolling stiffness k_roll R_L^2 equals YADE's krot at the mean
  radius R_m only (R^2 / R_m^2 elsewhere on flat walls); on the roller R* and the cap are exact at
  R_m only, c(R_m) / c(R) of YADE's elsewhere (`spread_small_roller`, Rc = 100 um, R_m = 25 um:
  +3.4 % at R = 17.5 um, -3.2 % at 32.5 um, against 0.86-0.92 before the correction; the roller is not
  compared here).
* Collectors: both take out a sphere whose centre is past the plate's far edge or its back edge
  x = 0 at the first check after; LAMMPS starts them once every group is in (YADE from the start),
  since fix pour's top-up rounds count the spheres present.
* Work of the tool: YADE sums it into its energy invariant; LAMMPS does not compute it.
* Insertion and contact law: as in the deposition comparison (`yadelib/lammps.py`): fix pour in
  slabs at rest, `pair granular` Hertz + Tsuji damping + Mindlin with limit_damping.
* Rolling resistance (`contact.law = "hertz_mindlin_dmt"` with `contact.rolling_friction` > 0, no
  adhesion; `yadelib/laws/hertz_mindlin_dmt.py`): YADE's `includeMoment` caps the bending moment at
  (mu_r / 2) R_mean |F_n| (exact mu_r R* |F_n| for equal spheres), LAMMPS' `rolling sds` at
  mu_r R* |F_n| with the elastic force; against the plate and the tool as in "Wall contacts" above.
  Neither has twisting resistance: a sphere spinning about the vertical keeps its spin.
"""


def layer_done(folder, scene_id) -> bool:
    """True when ``folder`` holds the layer.json of a run of the scene of identity ``scene_id``."""
    done = os.path.join(folder, "layer.json")
    if not os.path.exists(done):
        return False
    with open(done) as fh:
        return json.load(fh).get("scene_id") == scene_id


def cached_run(cmd, folder, scene_id, log, label):
    """Run ``cmd`` (which writes ``folder``), appending its output to ``log``, unless ``folder``
    already holds the layer of the scene of identity ``scene_id``; returns the exit status, or
    None when it was already there.  A folder without it (a killed run, or a run of the scene
    before it changed) is moved aside to ``folder``.attempt-<k> first."""
    if layer_done(folder, scene_id):
        return None
    if os.path.exists(folder):
        k = len(glob.glob(folder + ".attempt-*")) + 1
        os.rename(folder, f"{folder}.attempt-{k}")
    t0 = time.time()
    with open(log, "a") as fh:
        fh.write(f"$ {shlex.join(cmd)}\n")
        fh.flush()
        proc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, cwd=HERE,
                              env=dict(os.environ, OMP_NUM_THREADS="1"))
    print(f"{label}: exit {proc.returncode} in {time.time() - t0:.0f} s", flush=True)
    return proc.returncode


def run_one(engine, scene_path, seed, sets, folder, log, scene_id):
    """Run one (engine, seed) into ``folder`` unless its layer.json exists for the scene of
    identity ``scene_id`` (:func:`cached_run`); returns the exit status (0 or 3 give a layer), or
    None when it was already there."""
    cmd = ["nice", "-n", "10", "/usr/bin/python3", os.path.join(HERE, ENGINES[engine]), "--scene", scene_path,
           "--out", folder]
    cmd += ["--set", f"seed={seed}", "--no-vtk"] if engine == "yade" else ["--seed", str(seed)]
    for s in sets:
        cmd += ["--set", s]
    return cached_run(cmd, folder, scene_id, log, f"{engine} seed {seed}")


def run_record(folder, engine):
    """layer.json of a run with its engine, status and cost (from bed.npz's provenance)."""
    record = json.load(open(os.path.join(folder, "layer.json")))
    p = Bed.load(os.path.join(folder, "bed.npz")).provenance
    record.update({"engine": engine, "seed": p.get("seed"), "status": record.get("status"),
                   "cpu_time_s": p.get("cpu_time_s"), "wall_time_s": p.get("wall_time_s"),
                   "particle_steps": p.get("particle_steps"), "steps": p.get("steps"), "dt_s": p.get("dt_s"),
                   "engine_version": p.get("engine_version"), "git_commit": p.get("git_commit")})
    cpu = record["cpu_time_s"]
    record["particle_steps_per_cpu_s"] = record["particle_steps"] / cpu if cpu else None
    return record


def _f(v, fmt="{:.4g}"):
    return "–" if v is None else fmt.format(v)


def report_markdown(command, scene, comp, records, missing) -> str:
    lines = [f"# YADE against LAMMPS: the spread layer of `{scene.name}`", "",
             "Made by (runs cached in the `--runs` folder, not committed; a rerun only measures and writes):", "",
             f"    {command}", "",
             f"Scene `{scene.name}` ({scene.recoater.kind}, gap {scene.recoater.gap * 1e6:.0f} um, "
             f"{scene.recoater.speed} m/s, plate `{scene.plate.kind}`, supply `{scene.supply.kind}`); every layer "
             "measured by `analysis.spreading.layer_analysis` over the window of `yadelib.spreading.layer_window`. "
             "Rows: mean ± sample s.d. over seeds (n); spread = sqrt(sd_yade² + sd_lammps²); targets: layer φ "
             "within ±0.01, mass per area within ±3 % of YADE's. Column `pass` of the runs: `done` when the "
             "traverse ran; a run whose supply was never released (phase `supply`: no traverse, the bed is the "
             "supply as it lay) is left out, as the studies leave it out (`analysis.spread_studies.layer_numbers`). "
             "Column `release`: `settled` (KE* below the release threshold) or `capped` "
             "(`supply.max_settle_time`), with the KE* then.", ""]
    if missing:
        lines += ["Runs without a layer (left out): " + ", ".join(missing) + ".", ""]
    lines += ["## The layer", "", layer_comparison_table(comp), "", "![side by side](lammps_comparison.png)", "",
              "## The runs", "",
              "| engine | seed | status | pass | release (KE*) | on plate | in front | past edge (far + back) | steps | "
              "CPU [s] | particle-steps / CPU s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        done = r.get("phase", "done" if r.get("traverse_simulated_s") else "–")
        release = r.get("supply_release")
        release = f"{release['rule']} ({release['ke_star']:.2g})" if release else "–"
        lines.append(f"| {r['engine']} | {r['seed']} | {r['status']} | {done} | {release} | {r['particles_on_plate']} | "
                     f"{r['particles_in_front']} | {r['particles_past_edge']} "
                     f"({r.get('particles_past_far_edge', '–')} + {r.get('particles_past_back_edge', '–')}) | "
                     f"{r['steps']} | {_f(r['cpu_time_s'], '{:.0f}')} | {_f(r['particle_steps_per_cpu_s'], '{:.3g}')} |")
    commits = {}
    for r in records:
        commits.setdefault(f"{r['engine']} {r.get('engine_version') or ''}".strip() + f", code `{r.get('git_commit')}`",
                           []).append(str(r["seed"]))
    lines += ["", "Code of each run (its bed's provenance): "
              + "; ".join(f"{k}: seeds {', '.join(v)}" for k, v in commits.items()) + "."]
    lines += ["", "## What differs between the engines' tools", "", TOOL_DIFFERENCES]
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="experiments/scenes/spread_small.toml")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--engines", nargs="+", default=list(ENGINES), choices=list(ENGINES))
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    ap.add_argument("--runs", default="results/spread_engines")
    ap.add_argument("--report", default="reports/spreading")
    args = ap.parse_args(argv)
    try:
        scene = load_scene(os.path.join(HERE, args.scene) if not os.path.isabs(args.scene) else args.scene)
        if args.set:
            scene = scene.with_assignments(args.set)
    except ConfigError as exc:
        print(f"spread_engines: {exc}", file=sys.stderr)
        return 2
    scene_path = os.path.abspath(os.path.join(HERE, args.scene))
    runs = os.path.abspath(os.path.join(HERE, args.runs))
    os.makedirs(runs, exist_ok=True)
    records, groups, missing = [], [], []
    for engine in args.engines:
        for seed in args.seeds:
            folder = os.path.join(runs, f"{engine}_s{seed}")
            scene_id = scene.with_overrides({"seed": seed}).identity()
            if not os.path.exists(os.path.join(HERE, ENGINES[engine])) and not layer_done(folder, scene_id):
                missing.append(f"{engine} seed {seed} (no {ENGINES[engine]} to run it)")
                continue
            run_one(engine, scene_path, seed, args.set, folder, os.path.join(runs, "runs.log"), scene_id)
            if os.path.exists(os.path.join(folder, "layer.json")) and os.path.exists(os.path.join(folder, "bed.npz")):
                record = run_record(folder, engine)
                if record.get("phase") == "supply":
                    missing.append(f"{engine} seed {seed} (its supply was never released: no traverse)")
                    continue
                records.append(record)
                groups.append(engine)
            elif not any(m.startswith(f"{engine} seed {seed} ") for m in missing):
                missing.append(f"{engine} seed {seed}")
    if not records:
        print("spread_engines: no run gave a layer: " + ", ".join(missing), file=sys.stderr)
        return 3
    comp = layer_comparison(records, groups)
    command = "nice -n 10 /usr/bin/python3 benchmarks/spread_engines.py " + shlex.join(
        ["--scene", args.scene, "--seeds", *map(str, args.seeds), "--engines", *args.engines]
        + [x for s in args.set for x in ("--set", s)] + ["--runs", args.runs, "--report", args.report])
    report = os.path.join(HERE, args.report)
    os.makedirs(report, exist_ok=True)
    write_png(os.path.join(report, "lammps_comparison.png"), layer_comparison_figure(comp))
    write_report_page(os.path.join(report, "lammps_comparison.md"), report_markdown(command, scene, comp, records, missing))
    atomic_write(os.path.join(report, "lammps_comparison.json"),
                 json.dumps({"command": command, "scene": scene.name, "comparison": comp, "runs": records,
                             "missing": missing}, indent=1, default=str) + "\n")
    print(layer_comparison_table(comp))
    return 3 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
