"""Speed against error of a YADE deposition, knob by knob, with LAMMPS side by side (issue 8).

What it measures (SI units, wall times in s of one process on this 2-core machine, shared):
every point is a deposition of the *bench scene* -- the reference scene
(``experiments/scenes/reference.toml``) cut sideways to a 300 x 300 um periodic box with the
same particles per floor area (576 particles, 4 groups of 144 every 12 ms, the same insertion
heights, PSD, material and stopping rule), so that the bed is as high as the reference's --
insertion volume 960-1460 um, see BENCH -- with ONE knob changed from the scene's default.  The *converged reference* is the same scene
with dt = 0.05 T_R and KE* < 1e-5 (twice the steps per simulated second and a stricter
settled state); its seed-to-seed spread is the statistical floor of every error.  For each run:
wall time to the settled bed, steps, particle-steps/s, and the bed's bulk packing fraction,
mean coordination number (geometric, gap 0), bed height (``analysis.measure``) and the RMS
distance of g(r) (r/d_mean in [0.5, 3]) from the reference's mean g(r).  LAMMPS
(``yadelib.lammps.deposit``, granular_tsuji, the project's input) runs the default scene in
the same benchmark run, and the full-size reference scene too, against YADE on
``experiments/scenes/reference_fast.toml``.

Every run is a subprocess (one thread unless the point says otherwise), run one after the
other so the other core stays free; each writes ``<out>/<engine>-<scene identity>.json``, so
a rerun skips what is done and resumes the rest.  Run (in the background, it takes long):

    nohup /usr/bin/python3 benchmarks/speed_error.py > results/bench/speed_error.log 2>&1 &
    /usr/bin/python3 benchmarks/speed_error.py --report      # tables + plots from the cache only

The report goes to ``reports/speed_error/`` (index.md, table.csv, pareto_*.png).
``--until HH:MM`` stops starting new runs after that time (the report says what is missing).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from yadelib import contact  # noqa: E402
from yadelib.config import load_scene  # noqa: E402
from yadelib.fileio import atomic_write  # noqa: E402

PY = "/usr/bin/python3"
REFERENCE = os.path.join(ROOT, "experiments", "scenes", "reference.toml")
REFERENCE_FAST = os.path.join(ROOT, "experiments", "scenes", "reference_fast.toml")
CACHE = os.path.join(ROOT, "results", "bench", "speed_error")
REPORT = os.path.join(ROOT, "reports", "speed_error")
SEEDS = (1, 2)
PHI_BUDGET, Z_BUDGET = 0.005, 0.1

# the bench scene: the reference cut to 300 x 300 um, same particles per floor area
BENCH = {"box.length_x": 300e-6, "box.length_y": 300e-6, "insertion.target_value": 576,
         "insertion.group_size": 144, "insertion.z_bottom": 960e-6, "insertion.z_top": 1460e-6, "name": "bench"}
# (the insertion volume is 110 um higher than the reference's 850-1350 um: deposition's
# check_scene_runnable rejects 850 um -- it estimates the bed at phi 0.5, 888 um high, for
# reference.toml too; the bed settles at phi ~ 0.58, ~ 770 um)
REF_NAME = "reference"


def rayleigh_fixed(fraction):
    """Overrides for dt = fraction x T_R exactly (rule 'fixed'): the 'rayleigh' rule caps dt at the
    dashpot's restitution limit (0.134 T_R here), which would make 0.2 and 0.4 identical."""
    t_r = contact.scene_rayleigh_time(bench_scene(1))
    return {"time_step.rule": "fixed", "time_step.value": fraction * t_r}


# name -> (knob, label, overrides, threads).  One knob changed from the default per point.
def points():
    E = 1.7e6
    return {
        REF_NAME: ("reference", "converged: dt 0.05 T_R, KE* 1e-5", {**rayleigh_fixed(0.05), "stopping.ke_threshold": 1e-5}, 1),
        "default": ("default", "default (dt 0.1 T_R, E 1.7 MPa, KE* 1e-4)", {}, 1),
        "dt0.05": ("dt", "dt 0.05 T_R", rayleigh_fixed(0.05), 1),
        "dt0.2": ("dt", "dt 0.2 T_R", rayleigh_fixed(0.2), 1),
        "dt0.4": ("dt", "dt 0.4 T_R", rayleigh_fixed(0.4), 1),
        "E0.1": ("E", "E x 0.1 (170 kPa)", {"materials.PA12_soft.youngs_modulus": 0.1 * E}, 1),
        "E0.3": ("E", "E x 0.3 (510 kPa)", {"materials.PA12_soft.youngs_modulus": 0.3 * E}, 1),
        "E0.01": ("E", "E x 0.01 (17 kPa)", {"materials.PA12_soft.youngs_modulus": 0.01 * E}, 1),
        "ke1e-3": ("KE", "KE* < 1e-3", {"stopping.ke_threshold": 1e-3}, 1),
        "ke1e-5": ("KE", "KE* < 1e-5", {"stopping.ke_threshold": 1e-5}, 1),
        # surface_gap 0 with interval auto was stopped after 2.5 CPU-min (2.6x the default's whole run):
        # the group just landed *is* the surface, so it never 'leaves' a volume whose bottom is the
        # surface, and the next group waits until the last one is at rest (1e-3 sqrt(g r)); a gap of
        # two mean diameters lets a group count as gone as soon as it has landed
        "follow": ("insertion", "follow surface (gap 100 um), interval auto",
                   {"insertion.follow_surface": True, "insertion.interval": "auto", "insertion.surface_gap": 100e-6}, 1),
        "visc": ("law", "viscoelastic (dt t_c/50)", {"contact.law": "viscoelastic", "time_step.rule": "contact_time",
                                                    "time_step.fraction": 0.02}, 1),
        "threads2": ("threads", "2 threads", {"checks.threads": 2}, 2),
        "group72": ("groups", "groups of 72 every 6 ms", {"insertion.group_size": 72, "insertion.interval": 0.006}, 1),
        # not a scene field: the collider's verletDist (engine.py: 0.2 r_min), set on the built
        # scene by run_one (env BENCH_VERLET_FACTOR); cached under its own name
        "verlet0.5": ("verlet", "collider verletDist 0.5 r_min", {}, 1),
        "verlet0.05": ("verlet", "collider verletDist 0.05 r_min", {}, 1),
    }


VERLET = {"verlet0.5": 0.5, "verlet0.05": 0.05}


# the order runs are started in: everything once (seed 1), then the second seed
ORDER = [REF_NAME, "default", "E0.1", "E0.01", "dt0.4", "dt0.2", "ke1e-3", "follow", "visc", "group72",
         "ke1e-5", "dt0.05", "threads2", "E0.3"]
# the second seed, for lack of time on a shared machine: the reference (its spread is the floor),
# the default, LAMMPS and the cheap points and candidates of the fast setting
ORDER_SEED2 = [REF_NAME, "default", "E0.3", "E0.1", "E0.01", "dt0.4", "dt0.2", "ke1e-3", "follow", "visc", "group72"]


def bench_scene(seed):
    return load_scene(REFERENCE).with_overrides({**BENCH, "seed": seed})


def fast_scene(seed):
    """reference_fast.toml cut to the bench scene's box and particle count (BENCH)."""
    return load_scene(REFERENCE_FAST).with_overrides({**BENCH, "seed": seed})


def point_scene(name, seed):
    _, _, over, threads = points()[name]
    return bench_scene(seed).with_overrides(over)


def cache_path(engine, scene, out=CACHE, name=None):
    tag = f"-{name}" if name in VERLET else ""
    return os.path.join(out, f"{engine}-{scene.identity()}{tag}.json")


# --------------------------------------------------------------------------- one run (subprocess)

def g_curve(analysis):
    pc = analysis.pair_correlation
    return {"r_over_d": [float(x) for x in pc.r_over_d], "g": [float(x) for x in pc.g]}


def bed_numbers(bed):
    from analysis.measure import analyse

    a = analyse(bed)
    n = a.numbers
    return {"packing_fraction": n["packing_fraction"], "coordination_number": n["coordination_number_mean"],
            "bed_height": n["bed_height"], "n_bulk": n["n_bulk"], **g_curve(a)}


def yade_particle_steps(bed):
    """Sum over check intervals of particles present x steps [-] (insertion grows N)."""
    h, dt = bed.history, bed.provenance["dt_s"]
    t = np.concatenate([[0.0], np.asarray(h["time"], float)])
    n = np.asarray(h["n_inserted"], float)
    return float(np.sum(n * np.diff(t) / dt))


def run_one(engine, scene_path, out_json, label):
    """Run one deposition (``engine`` yade|lammps) of the scene saved at scene_path; write JSON."""
    from yadelib.config import load_scene as _load

    scene = _load(scene_path)
    t0 = time.time()
    rec = {"engine": engine, "label": label, "scene_identity": scene.identity(), "seed": scene.seed,
           "n_target": None, "host_load_start": os.getloadavg()[0]}
    folder = out_json[:-5]
    if engine == "yade":
        from yadelib.deposition import Deposition, UnstableRun

        dep = Deposition(scene, folder, progress=False)
        factor = os.environ.get("BENCH_VERLET_FACTOR")
        if factor:
            r_min = min(contact._extreme_particles(scene), key=lambda t: t[2])[2]
            dep.engine.O.engines[1].verletDist = float(factor) * r_min
            rec["verlet_dist_m"] = dep.engine.O.engines[1].verletDist
        c0 = time.process_time()
        try:
            bed = dep.run()
        except UnstableRun as exc:
            rec.update(status="unstable", message=str(exc)[:500], process_time_s=time.time() - t0)
            atomic_write(out_json, json.dumps(rec))
            return
        p = bed.provenance
        rec.update(steps=p["steps"], wall_time_s=p["wall_time_s"], simulated_time_s=p["simulated_time_s"],
                   dt_s=p["dt_s"], particle_steps=yade_particle_steps(bed), threads=p["omp_threads"],
                   cpu_time_s=time.process_time() - c0)
    else:
        from yadelib import lammps

        import resource

        bed = lammps.deposit(scene, folder, pair="granular_tsuji")
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        rec["cpu_time_s"] = ru.ru_utime + ru.ru_stime
        p = bed.provenance
        rec.update(steps=p["steps"], wall_time_s=p["wall_time_s"], simulated_time_s=p["simulated_time_s"],
                   dt_s=p["dt"], particle_steps=p["particle_steps"], threads=scene.checks.threads)
    rec.update(status=bed.status, n_particles=int(bed.n), process_time_s=time.time() - t0,
               host_load_end=os.getloadavg()[0])
    rec["particle_steps_per_s"] = rec["particle_steps"] / rec["wall_time_s"]
    rec.update(bed_numbers(bed))
    atomic_write(out_json, json.dumps(rec))


def launch(engine, scene, label, out, threads=1, log=print, name=None):
    """Run one point in a subprocess unless its JSON exists; returns the record."""
    from yadelib.config import save_scene

    path = cache_path(engine, scene, out, name)
    if os.path.exists(path):
        return json.load(open(path))
    os.makedirs(out, exist_ok=True)
    scene_path = path[:-5] + ".toml"
    save_scene(scene, scene_path)
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    if name in VERLET:
        env["BENCH_VERLET_FACTOR"] = str(VERLET[name])
    log(f"{_dt.datetime.now():%H:%M:%S} start {engine} {label} seed {scene.seed} ({os.path.basename(path)})")
    t0 = time.time()
    proc = subprocess.run([PY, os.path.abspath(__file__), "--run-one", engine, scene_path, path, label], env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0 or not os.path.exists(path):
        rec = {"engine": engine, "label": label, "seed": scene.seed, "status": "failed",
               "message": (proc.stderr or proc.stdout)[-800:], "scene_identity": scene.identity()}
        atomic_write(path, json.dumps(rec))
    rec = json.load(open(path))
    log(f"{_dt.datetime.now():%H:%M:%S} done  {engine} {label} seed {scene.seed}: {rec['status']} "
        f"{rec.get('wall_time_s', float('nan')):.1f} s wall ({time.time() - t0:.0f} s process)")
    return rec


# --------------------------------------------------------------------------- the study

def jobs(seeds=SEEDS):
    """(engine, name, seed, scene, label, threads) in the order they are started."""
    out = []
    pts = points()
    for s in seeds:
        for name in (ORDER if s == seeds[0] else ORDER_SEED2):
            knob, label, over, threads = pts[name]
            out.append(("yade", name, s, point_scene(name, s), label, threads))
            if name == "default":
                out.append(("lammps", "lammps", s, bench_scene(s), "LAMMPS granular_tsuji, default", 1))
    # full size: YADE on reference_fast.toml, LAMMPS on reference.toml, seed 1
    full = []
    if os.path.exists(REFERENCE_FAST):
        # the chosen settings together, on the bench scene (their combined error) and at full size
        for s in seeds:
            full.append(("yade", "fast", s, fast_scene(s), "reference_fast settings on the bench scene", 1))
        full.append(("yade", "full_fast", 1, load_scene(REFERENCE_FAST), "full size: reference_fast.toml", 1))
        full.append(("lammps", "full_lammps_fast", 1, load_scene(REFERENCE_FAST), "full size: reference_fast.toml, LAMMPS", 1))
    full.append(("lammps", "full_lammps", 1, load_scene(REFERENCE), "full size: reference.toml, LAMMPS", 1))
    # LAMMPS full size after the first seed; YADE full size once seed 2 has its reference,
    # default, LAMMPS and E0.3 (reference_fast.toml is chosen from the first seed's results)
    k = len(ORDER) + 1
    tail = [("yade", "verlet0.5", seeds[0], point_scene("verlet0.5", seeds[0]), points()["verlet0.5"][1], 1)]
    fast = [j for j in full if j[1] == "fast"]
    full_fast = [j for j in full if j[1] in ("full_fast", "full_lammps_fast")]
    full_lammps = [j for j in full if j[1] == "full_lammps"]
    return (out[:k] + full_lammps + fast[:1] + full_fast + out[k:k + 3] + fast[1:] + out[k + 3:k + 4] + out[k + 4:]
            + tail)


def collect(out=CACHE, seeds=SEEDS):
    recs = []
    for engine, name, s, scene, label, threads in jobs(seeds):
        path = cache_path(engine, scene, out, name)
        if os.path.exists(path):
            r = json.load(open(path))
            r.update(name=name, seed=s, knob=points().get(name, ("lammps" if engine == "lammps" else
                                                               "combined" if name == "fast" else "full",))[0])
            recs.append(r)
    return recs


# --------------------------------------------------------------------------- the report

OBS = [("packing_fraction", "bulk packing fraction", "phi"), ("coordination_number", "mean coordination number Z", "Z"),
       ("bed_height", "bed height [m]", "h"), ("g_distance", "RMS distance of g(r), r/d in [0.5, 3]", "g")]
GRID = np.linspace(0.5, 3.0, 101)


def g_on_grid(r):
    return np.interp(GRID, r["r_over_d"], r["g"])


def summarise(recs):
    """Per point: means over seeds, errors against the converged reference's mean, floor."""
    ok = lambda r: r.get("status") == "settled"  # noqa: E731
    ref = [r for r in recs if r["name"] == REF_NAME and ok(r)]
    if not ref:
        return None, []
    g_ref = np.mean([g_on_grid(r) for r in ref], 0)
    for r in recs:
        if "g" in r:
            r["g_distance"] = float(np.sqrt(np.mean((g_on_grid(r) - g_ref) ** 2)))
    floor = {}
    for key, _, _ in OBS:
        vals = [r[key] for r in ref]
        floor[key] = float(np.std(vals, ddof=1)) if len(vals) > 1 else float("nan")
    rows = []
    names = [REF_NAME] + [n for n in ORDER if n != REF_NAME] + ["verlet0.5", "lammps", "fast", "full_fast", "full_lammps", "full_lammps_fast"]
    for name in names:
        rs = [r for r in recs if r["name"] == name]
        if not rs:
            continue
        good = [r for r in rs if ok(r)]
        row = {"name": name, "label": rs[0]["label"], "knob": rs[0]["knob"], "engine": rs[0]["engine"],
               "seeds": [r["seed"] for r in good], "status": ",".join(sorted({r["status"] for r in rs})),
               "message": "; ".join(r.get("message", "")[:200] for r in rs if not ok(r))}
        if good:
            for k in ("wall_time_s", "cpu_time_s", "particle_steps", "steps", "particle_steps_per_s", "simulated_time_s", "dt_s", "n_particles"):
                v = [r[k] for r in good if k in r]
                row[k] = float(np.mean(v)) if v else float("nan")
            for key, _, _ in OBS:
                v = [r[key] for r in good]
                row[key] = float(np.mean(v))
                if name.startswith("full"):
                    row["err_" + key] = float("nan")
                    continue
                ref_mean = float(np.mean([r[key] for r in ref])) if key != "g_distance" else 0.0
                row["err_" + key] = row[key] - ref_mean if key != "g_distance" else row[key]
                # paired (same seed) differences
                pair = [r[key] - q[key] for r in good for q in ref if q["seed"] == r["seed"] and key != "g_distance"]
                row["paired_err_" + key] = float(np.mean(pair)) if pair else float("nan")
            row["within_budget"] = (abs(row["err_packing_fraction"]) <= PHI_BUDGET
                                    and abs(row["err_coordination_number"]) <= Z_BUDGET) if not name.startswith("full") else None
        rows.append(row)
    return floor, rows


def fmt(x, spec=".4g"):
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return "-"
    return format(x, spec)


def make_report(out=CACHE, report=REPORT, seeds=SEEDS, scaling_json=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recs = collect(out, seeds)
    floor, rows = summarise(recs)
    os.makedirs(report, exist_ok=True)
    if floor is None:
        print("no converged reference yet: no report")
        return
    byname = {r["name"]: r for r in rows}
    # raw per-run table
    cols = ["name", "engine", "seed", "status", "wall_time_s", "cpu_time_s", "host_load_start", "host_load_end",
            "particle_steps", "steps", "simulated_time_s", "dt_s", "n_particles",
            "particle_steps_per_s", "packing_fraction", "coordination_number", "bed_height", "g_distance"]
    lines = [",".join(cols)]
    for r in recs:
        lines.append(",".join(str(r.get(c, "")) for c in cols))
    atomic_write(os.path.join(report, "runs.csv"), "\n".join(lines) + "\n")
    # Pareto plots: |error| against wall time (left) and against particle-steps (right: the
    # load-free cost of the same engine and law; the machine was shared, see the report)
    for key, title, short in OBS:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), sharey=True)
        for ax, xkey, xlabel in ((axes[0], "wall_time_s", "wall time to settled bed [s] (1 core unless threads2)"),
                                 (axes[1], "particle_steps", "particle-steps to settled bed")):
            for row in rows:
                if row["name"] == REF_NAME or row["name"].startswith("full") or not math.isfinite(row.get(xkey, float("nan"))):
                    continue
                err = abs(row["err_" + key])
                ok = row.get("within_budget")
                ax.scatter(row[xkey], err, color="C3" if row["engine"] == "lammps" else ("C2" if ok else "C0"),
                           marker="s" if row["engine"] == "lammps" else "o")
                ax.annotate(row["name"], (row[xkey], err), fontsize=8, xytext=(3, 3), textcoords="offset points")
            if key != "g_distance" and math.isfinite(floor[key]):
                ax.axhline(floor[key], color="grey", ls=":", label="reference seed s.d. (floor)")
            if key == "packing_fraction":
                ax.axhline(PHI_BUDGET, color="k", ls="--", label="budget 0.005")
            if key == "coordination_number":
                ax.axhline(Z_BUDGET, color="k", ls="--", label="budget 0.1")
            if key == "g_distance":
                refs = [r for r in recs if r["name"] == REF_NAME and "g_distance" in r]
                if len(refs) > 1:
                    ax.axhline(np.mean([r["g_distance"] for r in refs]), color="grey", ls=":",
                               label="reference seeds vs their mean")
            ax.set_xscale("log")
            ax.set_xlabel(xlabel)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
        axes[0].set_ylabel(f"|error| of {title}")
        fig.suptitle(f"bench scene (576 particles): {title} -- green: inside both budgets, red: LAMMPS")
        fig.tight_layout()
        fig.savefig(os.path.join(report, f"pareto_{short}.png"), dpi=80)
        plt.close(fig)
    # the summary table
    t = ["| point | knob | seeds | status | wall [s] | CPU [s] | steps | M particle-steps | particle-steps/s | phi | dphi | Z | dZ | h [um] | dh [um] | g dist | in budget |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        t.append("| " + " | ".join([
            f"{row['name']} ({row['label']})", row["knob"], ",".join(map(str, row["seeds"])), row["status"],
            fmt(row.get("wall_time_s"), ".1f"), fmt(row.get("cpu_time_s"), ".1f"), fmt(row.get("steps"), ".0f"),
            fmt(row.get("particle_steps", float("nan")) / 1e6, ".0f"), fmt(row.get("particle_steps_per_s"), ".3g"),
            fmt(row.get("packing_fraction"), ".4f"), fmt(row.get("err_packing_fraction"), "+.4f"),
            fmt(row.get("coordination_number"), ".3f"), fmt(row.get("err_coordination_number"), "+.3f"),
            fmt(row.get("bed_height", float("nan")) * 1e6, ".1f"), fmt(row.get("err_bed_height", float("nan")) * 1e6, "+.1f"),
            fmt(row.get("g_distance"), ".3f"), {True: "yes", False: "no", None: "-"}[row.get("within_budget")]]) + " |")
    table = "\n".join(t)
    atomic_write(os.path.join(report, "table.md"), table + "\n")
    atomic_write(os.path.join(report, "summary.json"), json.dumps({"floor": floor, "rows": rows}, indent=1))
    return floor, rows, table


def key_figures(rows):
    """Fastest YADE point inside the budget and the YADE/LAMMPS ratios (from the summary rows)."""
    by = {r["name"]: r for r in rows}
    cand = [r for r in rows if r.get("within_budget") and r["engine"] == "yade" and r["name"] != REF_NAME
            and "wall_time_s" in r]
    out = {"fastest_in_budget": min(cand, key=lambda r: r["wall_time_s"]) if cand else None,
           "cheapest_in_budget_particle_steps": min(cand, key=lambda r: r["particle_steps"]) if cand else None}
    lmp, dflt = by.get("lammps"), by.get("default")
    if lmp and dflt and "wall_time_s" in lmp and "wall_time_s" in dflt:
        out["default_over_lammps_wall"] = dflt["wall_time_s"] / lmp["wall_time_s"]
        out["lammps_over_default_particle_steps_per_s"] = lmp["particle_steps_per_s"] / dflt["particle_steps_per_s"]
        if out["fastest_in_budget"]:
            out["fastest_over_lammps_wall"] = out["fastest_in_budget"]["wall_time_s"] / lmp["wall_time_s"]
        if math.isfinite(lmp.get("cpu_time_s", float("nan"))) and math.isfinite(dflt.get("cpu_time_s", float("nan"))):
            out["default_over_lammps_cpu"] = dflt["cpu_time_s"] / lmp["cpu_time_s"]
    ff, fl = by.get("full_fast"), by.get("full_lammps")
    if ff and fl and "wall_time_s" in ff and "wall_time_s" in fl:
        out["full_fast_over_lammps_wall"] = ff["wall_time_s"] / fl["wall_time_s"]
        if math.isfinite(ff.get("cpu_time_s", float("nan"))) and math.isfinite(fl.get("cpu_time_s", float("nan"))):
            out["full_fast_over_lammps_cpu"] = ff["cpu_time_s"] / fl["cpu_time_s"]
    flf = by.get("full_lammps_fast")
    if ff and flf and "wall_time_s" in ff and "wall_time_s" in flf:
        out["full_fast_over_lammps_fast_wall"] = ff["wall_time_s"] / flf["wall_time_s"]
        out["full_fast_over_lammps_fast_cpu"] = ff["cpu_time_s"] / flf["cpu_time_s"]
    return out


def write_index(out=CACHE, report=REPORT, seeds=SEEDS):
    """reports/speed_error/index.md: set-up, table, figures, key figures, scaling, conclusions."""
    res = make_report(out, report, seeds)
    if not res:
        return None
    floor, rows, table = res
    kf = key_figures(rows)
    recs = collect(out, seeds)
    loads = [r[k] for r in recs for k in ("host_load_start", "host_load_end") if k in r]
    missing = []
    for engine, name, s_, scene, label, threads in jobs(seeds):
        if not os.path.exists(cache_path(engine, scene, out, name)):
            missing.append(f"{name} seed {s_}")
    by = {r["name"]: r for r in rows}
    L = ["# Speed against error of the deposition (issue 8)", "",
         "Made by `benchmarks/speed_error.py` (sweep, LAMMPS side by side, this page) and `benchmarks/scaling.py` "
         "(scaling table); the numbers below are copied from `table.md`, `runs.csv`, `summary.json`, `scaling.md` "
         "written by those scripts.", "",
         "## Set-up", "",
         "* **Bench scene**: `experiments/scenes/reference.toml` cut sideways to a 300 x 300 um periodic box with the "
         "same particles per floor area: 576 particles in 4 groups of 144 every 12 ms (the reference: 1600 in 8 x 200), "
         "PSD, PA12_soft (E = 1.7 MPa), e = 0.8, mu = 0.5, Hertz-Mindlin, dt = 0.1 T_R, KE* < 1e-4.  Its insertion "
         "volume is 960-1460 um instead of 850-1350 um, because `deposition.check_scene_runnable` rejects 850 um "
         "(it estimates the bed at phi = 0.5; this rejects `reference.toml` itself -- reported to the lead).",
         "* **Converged reference**: the bench scene with dt = 0.05 T_R and KE* < 1e-5 (E is not stiffened: "
         "E = 1.7 GPa needs 30x more steps, out of reach today), seeds " +
         ", ".join(map(str, by.get(REF_NAME, {}).get("seeds", []))) + ". "
         "Errors are (mean over a point's seeds) - (mean over the reference's seeds); the *floor* is the sample "
         "s.d. of the reference seeds: " + ", ".join(f"{k} {fmt(v, '.3g')}" for k, v in floor.items() if k != "g_distance") + ".",
         "* Observables (`analysis.measure`): bulk packing fraction phi (window 3 mean diameters from floor and "
         "surface), mean coordination number Z (geometric contacts, gap 0), bed height (height map), and the RMS "
         "distance of g(r) from the reference seeds' mean g(r) over r/d_mean in [0.5, 3].",
         "* Budget: |dphi| <= 0.005 and |dZ| <= 0.1.",
         f"* Machine: 2 cores shared with other engineers' runs; load average seen at the start/end of the runs "
         f"{min(loads):.1f}-{max(loads):.1f} (2 = both cores busy).  Wall times are therefore inflated and noisy "
         "(the same default setting ran at 1.0e6 particle-steps/s here and ~2e6 on a free core); YADE and LAMMPS "
         "ran one after the other under the same kind of load.  The right-hand panels use particle-steps, a "
         "load-free cost (within one engine and law), and `runs.csv` has the CPU time of the later runs." if loads else "",
         "", "## Results (bench scene)", "", table, "",
         "Figures: " + ", ".join(f"[{t}](pareto_{sh}.png)" for _, t, sh in OBS), "",
         "![phi](pareto_phi.png)", "", "![Z](pareto_Z.png)", "", "![h](pareto_h.png)", "", "![g](pareto_g.png)", "",
         "## Key figures", ""]
    for key, what in (("fastest_in_budget", "Fastest (wall time) setting inside the budget"),
                      ("cheapest_in_budget_particle_steps", "Cheapest (particle-steps, load-free) setting inside the budget")):
        f = kf.get(key)
        if f:
            L.append(f"* {what}: **{f['name']}** ({f['label']}, seeds {','.join(map(str, f['seeds']))}), "
                     f"{f['wall_time_s']:.1f} s wall, {f['particle_steps'] / 1e6:.0f} M particle-steps, dphi "
                     f"{f['err_packing_fraction']:+.4f}, dZ {f['err_coordination_number']:+.3f}.")
    for k, text in (("fastest_over_lammps_wall", "its wall time / LAMMPS' (bench scene, same run)"),
                    ("default_over_lammps_wall", "YADE default / LAMMPS wall time to a settled bed (bench scene)"),
                    ("lammps_over_default_particle_steps_per_s", "LAMMPS / YADE particle-steps per second (bench, default)"),
                    ("default_over_lammps_cpu", "YADE default / LAMMPS CPU time (bench scene, runs with CPU time)"),
                    ("full_fast_over_lammps_cpu", "YADE `reference_fast.toml` / LAMMPS `reference.toml`, CPU time (full size)"),
                    ("full_fast_over_lammps_fast_wall", "YADE / LAMMPS, both on `reference_fast.toml`, wall time (full size)"),
                    ("full_fast_over_lammps_fast_cpu", "YADE / LAMMPS, both on `reference_fast.toml`, CPU time (full size)"),
                    ("full_fast_over_lammps_wall", "YADE `reference_fast.toml` / LAMMPS `reference.toml`, wall time (full size)")):
        if k in kf:
            L.append(f"* {text}: **{kf[k]:.2f}**")
    for n in ("full_fast", "full_lammps", "full_lammps_fast"):
        if n in by and "wall_time_s" in by[n]:
            r = by[n]
            L.append(f"* {r['label']}: {r['wall_time_s']:.1f} s wall, {r['steps']:.0f} steps, "
                     f"{r['particle_steps_per_s']:.3g} particle-steps/s, phi {r['packing_fraction']:.4f}, "
                     f"Z {r['coordination_number']:.3f}, bed height {r['bed_height'] * 1e6:.0f} um")
    L += ["", "## Scaling (cost per particle-step against N)", ""]
    sc = os.path.join(report, "scaling.md")
    L.append(open(sc).read() if os.path.exists(sc) else "(not run)")
    one_seed = [n for n in ORDER if n not in ORDER_SEED2] + ["verlet0.5"]
    L += ["", "## Not run", "", ", ".join(missing) if missing else "(everything in the job list ran)", "",
          f"Second seed left out of the job list for lack of time: {', '.join(one_seed)}; the full-size runs "
          "have one seed.  threads2 (seed 1) was stopped by hand (see below).", ""]
    cc = os.path.join(report, "conclusions.md")
    if os.path.exists(cc):
        L += [open(cc).read()]
    atomic_write(os.path.join(report, "index.md"), "\n".join(L) + "\n")
    return kf


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run-one", nargs=4, metavar=("ENGINE", "SCENE", "JSON", "LABEL"), help=argparse.SUPPRESS)
    ap.add_argument("--out", default=CACHE)
    ap.add_argument("--report", action="store_true", help="only write the report from the cache")
    ap.add_argument("--until", default=None, help="HH:MM: start no new run after this time")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    ap.add_argument("--only", nargs="+", default=None, help="point names to run")
    a = ap.parse_args()
    if a.run_one:
        run_one(*a.run_one)
        return
    if not a.report:
        stop = None
        if a.until:
            hh, mm = map(int, a.until.split(":"))
            stop = _dt.datetime.now().replace(hour=hh, minute=mm, second=0)
        # the job list is re-read after every run, so reference_fast.toml may change meanwhile
        while True:
            todo = [j for j in jobs(a.seeds) if (not a.only or j[1] in a.only)
                    and not os.path.exists(cache_path(j[0], j[3], a.out, j[1]))]
            if not todo:
                break
            engine, name, s, scene, label, threads = todo[0]
            if stop and _dt.datetime.now() > stop:
                for j in todo:
                    print(f"--until {a.until}: not starting {j[0]} {j[1]} seed {j[2]}", flush=True)
                break
            launch(engine, scene, label, a.out, threads, log=lambda m: print(m, flush=True), name=name)
    kf = write_index(a.out, seeds=a.seeds)
    print(json.dumps(kf, indent=1, default=str))


if __name__ == "__main__":
    main()
