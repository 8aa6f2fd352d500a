"""Validation of the fidelity presets across scenes, and the end-to-end time against LAMMPS.

What it measures (SI units; times in s of one process on this shared 2-core machine, one
thread each): every scene of ``experiments/scenes/validation/`` (mono-sized frictionless
spheres, a lognormal 316L powder at E / 1000 in a walled box, a bimodal PA12/glass mixture of
size ratio 3, coarse soda-lime glass at mu = 0.3, the reference cut to a bench size) is
deposited in YADE at three settings, for each seed:

- ``fast``: ``fidelity = "fast"`` (``yadelib/fidelity.py`` computes E, dt and KE* from the scene);
- ``reference``: the scene as written (dt 0.1 T_R, KE* < 1e-4);
- ``converged``: dt = 0.05 T_R and KE* < 1e-5 (twice the steps per simulated second and a
  stricter settled state), the run every error is measured against;

and in LAMMPS (``yadelib.lammps.deposit``, ``granular_tsuji``, the suite's LAMMPS set-up) at the
reference settings.  Each run records the bed's bulk packing fraction, mean coordination number,
g(r), CPU and wall time to the settled bed, the time from the scene file to the settled,
analysed bed (``process_time_s``: engine import and set-up, deposition, ``analysis.measure``)
and the particle-steps.  The runs are ``benchmarks/speed_error.py``'s (``run_one`` in a
subprocess, one after another, one JSON per run named by engine and scene identity under
``results/bench/fidelity_validation/``), so a rerun skips finished runs and resumes the rest.

    mkdir -p results/bench && nice -n 10 /usr/bin/python3 benchmarks/fidelity_validation.py \
        > results/bench/fidelity_validation.log 2>&1
    /usr/bin/python3 benchmarks/fidelity_validation.py --report   # table + figure from the cache only

``--seeds`` picks the seeds (default 1 2 3; the order is ``jobs``'), ``--until HH:MM`` starts no new run after that time.  The report goes to
``reports/fidelity/validation.md`` and ``validation.png``.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import glob
import json
import math
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402

import speed_error  # noqa: E402  (the sweep's run, cache and launch)
from analysis.statistics import round_to_uncertainty, seed_statistics  # noqa: E402
from yadelib import fidelity  # noqa: E402
from yadelib.config import load_scene  # noqa: E402
from yadelib.fileio import atomic_write, prepare_output_folder  # noqa: E402

SCENES_DIR = os.path.join(ROOT, "experiments", "scenes", "validation")
SCENES = ("mono_frictionless", "bimodal", "glass_coarse", "reference_bench", "metal_walled")
CACHE = os.path.join(ROOT, "results", "bench", "fidelity_validation")
REPORT = os.path.join(ROOT, "reports", "fidelity")
SEEDS = (1, 2, 3)
CONVERGED = {"time_step.fraction": 0.05, "stopping.ke_threshold": 1e-5}
SETTINGS = ("fast", "reference", "converged")
PHI_BUDGET, Z_BUDGET = speed_error.PHI_BUDGET, speed_error.Z_BUDGET
TIME_RATIO_TARGET = 0.4


def scene_of(name, setting, seed):
    """The validation scene ``name`` at ``setting`` (fast | reference | converged) and ``seed``."""
    s = load_scene(os.path.join(SCENES_DIR, name + ".toml")).with_overrides({"seed": seed})
    if setting == "fast":
        return s.with_overrides({"fidelity": "fast"})
    if setting == "converged":
        return s.with_overrides(CONVERGED)
    return s


def jobs(seeds=SEEDS, scenes=SCENES):
    """(engine, scene name, setting, seed, scene) in the order they run: the first seed's fast,
    reference and converged YADE runs and LAMMPS reference run of every scene; then seed by seed
    the fast, converged and LAMMPS runs; the later seeds' YADE reference runs last (the CPU is
    shared: what the errors of the fast preset need comes first)."""
    out = []
    for k, seed in enumerate(seeds):
        for name in scenes:
            for setting in (SETTINGS if k == 0 else ("fast", "converged")):
                out.append(("yade", name, setting, seed, scene_of(name, setting, seed)))
            out.append(("lammps", name, "reference", seed, scene_of(name, "reference", seed)))
    for seed in seeds[1:]:
        for name in scenes:
            out.append(("yade", name, "reference", seed, scene_of(name, "reference", seed)))
    return out


def runs_as_reference(name, setting, seed) -> bool:
    """True when the YADE run at ``setting`` is the reference run itself: the fast preset fell
    back to the scene's reference settings (``fidelity.fallback_reason``), so the two runs have
    the same values (``speed_error.run_values``) and, on one thread, the same trajectory.  The
    reference run's record stands for it (its CPU and its bed); it is not run twice."""
    if setting != "fast":
        return False
    from yadelib import laws

    fast, ref = scene_of(name, "fast", seed), scene_of(name, "reference", seed)
    a, b = speed_error.run_values(fast), speed_error.run_values(ref)
    a.pop("time_step"), b.pop("time_step")  # the preset writes its dt as a value: compare the dt itself
    return a == b and laws.scene_time_step(fast) == laws.scene_time_step(ref)


def record_path(engine, name, setting, seed, scene, out=CACHE):
    """The cache file of a run (the reference run's for a fast run that is the reference run)."""
    if engine == "yade" and runs_as_reference(name, setting, seed):
        scene = scene_of(name, "reference", seed)
    return speed_error.cache_path(engine, scene, out)


def label(engine, name, setting):
    return f"{engine} {name} {setting}"


MARGIN_DIAMETERS = 1.0
"""Bulk window margin (floor, surface, side walls) of the validation's numbers, in mean diameters:
these beds are 5-8 mean diameters deep, and measure()'s default 3 d_mean leaves a window about one
diameter tall (20-35 spheres); 1 d_mean keeps 100-150 spheres in it, the first layer on the floor
and the loose top layer still out."""


def remeasure(r, folder):
    """Add the bed's phi, Z, their window standard errors and the spheres counted at a margin of
    ``MARGIN_DIAMETERS`` (``analysis.measure``), from the bed the run saved in ``folder``."""
    from analysis.measure import measure
    from analysis.packing import mean_diameter
    from yadelib.bed import Bed

    path = os.path.join(folder, "bed.npz")
    if not os.path.exists(path):
        return
    bed = Bed.load(path)
    r["fidelity_used"] = (bed.provenance.get("extra") or {}).get("fidelity")  # the settings the run had
    n = measure(bed, margin=MARGIN_DIAMETERS * mean_diameter(bed))
    r.update(packing_fraction=n["packing_fraction"], coordination_number=n["coordination_number_mean"],
             packing_fraction_se=n["packing_fraction_se"], coordination_number_se=n["coordination_number_se"],
             n_bulk=n["n_bulk"], remeasured=True)


def collect(out=CACHE, seeds=SEEDS):
    """The finished records, each with engine, scene, setting and seed, phi and Z measured again
    at a margin of ``MARGIN_DIAMETERS`` (``remeasure``; a run whose bed was not saved keeps the
    default window's numbers and no ``remeasured``)."""
    recs = []
    for engine, name, setting, seed, scene in jobs(seeds):
        path = record_path(engine, name, setting, seed, scene, out)
        if os.path.exists(path):
            r = json.load(open(path))
            r.update(engine=engine, scene=name, setting=setting, seed=seed,
                     same_run_as_reference=engine == "yade" and runs_as_reference(name, setting, seed))
            if r.get("status") == "settled":
                remeasure(r, path[:-5])
            recs.append(r)
    return recs


# --------------------------------------------------------------------------- the report

def _ok(r):
    return r.get("status") == "settled"


def _cpu_steps(r):
    """Particle-steps per CPU-second [1/s] of a run."""
    return r["particle_steps"] / r["cpu_time_s"] if r.get("cpu_time_s") else float("nan")


def paired(recs, name, setting, key, against="converged"):
    """Same-seed differences of ``key`` between ``setting`` and ``against`` (YADE) on ``name``."""
    by = {(r["setting"], r["seed"]): r for r in recs if r["engine"] == "yade" and r["scene"] == name and _ok(r)}
    return [by[(setting, s)][key] - by[(against, s)][key] for (st, s) in by if st == setting and (against, s) in by]


def summarise(recs):
    """One row per scene: the paired errors of fast and reference against converged (mean, s.d.,
    n), their means, the preset's settings and the rule that governed them, the times and ratios."""
    rows = []
    for name in SCENES:
        row = {"scene": name}
        s_fast = scene_of(name, "fast", 1)
        x = fidelity.settings(s_fast)
        # the settings the fast runs had (their provenance), which a later rule may have changed
        used = [r["fidelity_used"] for r in recs if r["scene"] == name and r["setting"] == "fast" and r.get("fidelity_used")]
        ran = (used[0]["stiffness_factor"], used[0]["time_step_fraction_of_rayleigh"]) if used else (
            x.stiffness_factor, x.time_step_fraction)
        row.update(stiffness_factor=ran[0], time_step_fraction=ran[1],
                   impact_overlap=fidelity.impact_overlap_fraction(fidelity.given_scene(s_fast)),
                   rule=fidelity.governing_rules(s_fast), fallback=x.fallback if hasattr(x, "fallback") else "",
                   rule_changed=bool(used) and not (math.isclose(ran[0], x.stiffness_factor)
                                                    and math.isclose(ran[1], x.time_step_fraction)))
        for setting in SETTINGS:
            rs = [r for r in recs if r["engine"] == "yade" and r["scene"] == name and r["setting"] == setting]
            good = [r for r in rs if _ok(r)]
            row[setting + "_status"] = ",".join(sorted({r["status"] for r in rs})) or "-"
            row[setting + "_n"] = len(good)
            for key in ("packing_fraction", "coordination_number"):
                vals = [r[key] for r in good]
                row[f"{setting}_{key}"] = seed_statistics(vals) if vals else None
            for key in ("process_time_s", "process_cpu_time_s", "cpu_time_s", "particle_steps", "n_bulk",
                        "packing_fraction_se", "coordination_number_se"):
                vals = [r[key] for r in good if key in r]
                row[f"{setting}_{key}"] = float(np.mean(vals)) if vals else float("nan")
            row[setting + "_ps_per_cpu_s"] = float(np.mean([_cpu_steps(r) for r in good])) if good else float("nan")
        for setting in ("fast", "reference"):
            for key, short in (("packing_fraction", "dphi"), ("coordination_number", "dZ")):
                d = paired(recs, name, setting, key)
                row[f"{setting}_{short}"] = seed_statistics(d) if d else None
        lam = [r for r in recs if r["engine"] == "lammps" and r["scene"] == name and _ok(r)]
        row["lammps_n"] = len(lam)
        row["lammps_status"] = ",".join(sorted({r["status"] for r in recs if r["engine"] == "lammps"
                                                 and r["scene"] == name})) or "-"
        row["lammps_message"] = "; ".join(r.get("message", "")[-300:] for r in recs if r["engine"] == "lammps"
                                          and r["scene"] == name and not _ok(r))
        for key in ("process_time_s", "process_cpu_time_s", "cpu_time_s", "particle_steps"):
            vals = [r[key] for r in lam if key in r]
            row["lammps_" + key] = float(np.mean(vals)) if vals else float("nan")
        for key in ("packing_fraction", "coordination_number"):
            row["lammps_" + key] = seed_statistics([r[key] for r in lam]) if lam else None
        row["lammps_ps_per_cpu_s"] = float(np.mean([_cpu_steps(r) for r in lam])) if lam else float("nan")
        # time to a settled, analysed bed in CPU seconds (the machine is shared: wall time is not the core's)
        row["time_ratio_fast_vs_lammps"] = row["fast_process_cpu_time_s"] / row["lammps_process_cpu_time_s"]
        row["engine_ratio_lammps_vs_yade"] = row["lammps_ps_per_cpu_s"] / row["reference_ps_per_cpu_s"]
        row["speedup_fast_vs_converged"] = row["converged_cpu_time_s"] / row["fast_cpu_time_s"]
        row["speedup_fast_vs_reference"] = row["reference_cpu_time_s"] / row["fast_cpu_time_s"]
        f = row["fast_dphi"], row["fast_dZ"]
        row["fast_within"] = (None if None in f else abs(f[0].mean) <= PHI_BUDGET and abs(f[1].mean) <= Z_BUDGET)
        rows.append(row)
    return rows


def _pm(st, spec=".4f"):
    if st is None:
        return "-"
    sd = "" if st.n < 2 else f" ± {st.sd:{spec}}"
    return f"{st.mean:+{spec}}{sd} (n={st.n})"


def _v(st, spec=".4f"):
    return "-" if st is None else f"{st.mean:{spec}}" + ("" if st.n < 2 else f" ± {st.sd:{spec}}")


def _x(v, spec=".3g"):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:{spec}}"


def _sem(st, spec):
    return "-" if st is None or not math.isfinite(st.sem) else f"{st.sem:{spec}}"


def table(rows) -> list:
    out = ["| scene | fast: E factor, Δt/T_R (rule) | spheres in window | φ converged | Z converged | "
           "window s.e. of one bed: φ / Z | Δφ fast | ΔZ fast | Δφ reference | ΔZ reference | "
           "fast within budget (s.e. of the mean Δφ / ΔZ) | CPU speed-up fast vs converged / reference | "
           "CPU time to analysed bed: fast / LAMMPS [s] | ratio (target ≤ 0.4) | particle-steps per CPU-s: "
           "LAMMPS / YADE (reference settings) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        within = "-" if r["fast_within"] is None else ("yes" if r["fast_within"] else "**no**")
        within += f" ({_sem(r['fast_dphi'], '.4f')} / {_sem(r['fast_dZ'], '.3f')})"
        out.append(
            f"| `{r['scene']}` | × {r['stiffness_factor']:.3g}, {r['time_step_fraction']:.2g}"
            f"{' (the runs; now: ' + r['rule'] + ')' if r['rule_changed'] else ' (' + (r['rule'] or '-') + ')'} | "
            f"{_x(r['converged_n_bulk'], '.0f')} | "
            f"{_v(r['converged_packing_fraction'])} | {_v(r['converged_coordination_number'], '.3f')} | "
            f"{_x(r['converged_packing_fraction_se'], '.4f')} / {_x(r['converged_coordination_number_se'], '.3f')} | "
            f"{_pm(r['fast_dphi'])} | {_pm(r['fast_dZ'], '.3f')} | {_pm(r['reference_dphi'])} | "
            f"{_pm(r['reference_dZ'], '.3f')} | {within} | {_x(r['speedup_fast_vs_converged'], '.1f')} / "
            f"{_x(r['speedup_fast_vs_reference'], '.1f')} | {_x(r['fast_process_cpu_time_s'], '.1f')} / "
            f"{_x(r['lammps_process_cpu_time_s'], '.1f')} | {_x(r['time_ratio_fast_vs_lammps'], '.2f')} | "
            f"{_x(r['engine_ratio_lammps_vs_yade'], '.1f')} |")
    return out


def status_lines(recs, seeds) -> list:
    """Runs not settled, failed or not run."""
    done = {(r["engine"], r["scene"], r["setting"], r["seed"]): r for r in recs}
    out = []
    for engine, name, setting, seed, _ in jobs(seeds):
        r = done.get((engine, name, setting, seed))
        if r is None:
            out.append(f"- {engine} `{name}` {setting} seed {seed}: not run")
        elif not _ok(r):
            out.append(f"- {engine} `{name}` {setting} seed {seed}: {r['status']} "
                       f"{r.get('message', '')[-200:].strip()}")
    return out


def figure(rows, path):
    """Δφ and ΔZ (fast and reference against converged, mean ± s.d. over seeds) per scene, with the budget."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis import pages

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    names = [r["scene"] for r in rows]
    x = np.arange(len(names))
    for ax, (key, budget, ylabel) in zip(axes, (("dphi", PHI_BUDGET, "Δφ against converged"),
                                                ("dZ", Z_BUDGET, "ΔZ against converged"))):
        for j, (setting, marker) in enumerate((("fast", "o"), ("reference", "s"))):
            st = [r[f"{setting}_{key}"] for r in rows]
            m = [s.mean if s else np.nan for s in st]
            e = [s.sd if s and s.n > 1 else 0.0 for s in st]
            ax.errorbar(x + (j - 0.5) * 0.2, m, yerr=e, fmt=marker, capsize=3, label=setting)
        ax.axhspan(-budget, budget, color="0.9", zorder=0, label="budget")
        ax.axhline(0, color="0.5", lw=0.8)
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8)
    fig.tight_layout()
    pages.write_png(path, fig, dpi=90)


def make_report(out=CACHE, report=REPORT, seeds=SEEDS):
    recs = collect(out, seeds)
    rows = summarise(recs)
    prepare_output_folder(report, "--report")
    command = "mkdir -p results/bench && nice -n 10 /usr/bin/python3 benchmarks/fidelity_validation.py"
    lines = ["# Fidelity presets across scenes: validation and the end-to-end time against LAMMPS", "",
             f"Made by `{command}` (runs, resumable) and `/usr/bin/python3 benchmarks/fidelity_validation.py "
             "--report` (this page and `validation.png` from the cached runs). Errors are same-seed differences "
             "against the converged run (Δt 0.05 T_R, KE* < 1e-5), mean ± s.d. over the seeds; the budget is "
             f"|Δφ| ≤ {PHI_BUDGET}, |ΔZ| ≤ {Z_BUDGET}. Times: one thread each, `nice -n 10` on a shared "
             "2-core machine; the time to an analysed bed runs from the scene file to `analysis.measure`'s numbers "
             "(engine import and set-up, deposition, analysis), counted in CPU seconds of the run's process and its "
             "children (lmp), since wall time on a shared machine is not the core's.",
             "", *table(rows), "", "![Δφ and ΔZ per scene](validation.png)", ""]
    lines += [f"Every bed (φ and Z at a {MARGIN_DIAMETERS:g} d_mean margin, ± the window's block-bootstrap standard "
              "error of that one bed, `analysis.measure`; CPU: the deposition's):", "",
              "| scene | engine | setting | seed | spheres in window | φ | Z | CPU [s] | particle-steps |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted((r for r in recs if _ok(r)), key=lambda r: (SCENES.index(r["scene"]), r["engine"] != "yade",
                                                                 SETTINGS.index(r["setting"]), r["seed"])):
        lines.append(f"| `{r['scene']}` | {r['engine']} | {r['setting']} | {r['seed']} | {r.get('n_bulk', '-')} | "
                     f"{round_to_uncertainty(r['packing_fraction'], r.get('packing_fraction_se'))} | "
                     f"{round_to_uncertainty(r['coordination_number'], r.get('coordination_number_se'))} | "
                     f"{r['cpu_time_s']:.1f} | {r['particle_steps']:.3g} |")
    lines.append("")
    prow = paired_rows(out)
    if prow:
        lines += ["## The time to an analysed bed, paired", "",
                  "`nice -n 10 /usr/bin/python3 benchmarks/fidelity_validation.py --paired N --paired-scenes ...`: "
                  "YADE at `fast` and LAMMPS at reference settings (seed 1) run in turn, Y L Y L ..., and each "
                  "pair's ratio is taken, so that the shared machine's load, which changes the CPU a run takes by "
                  "up to 2x, enters both runs of a pair alike. CPU to the analysed bed: `process_cpu_time_s` "
                  "(scene file to `analysis.measure`'s numbers: engine import, set-up, deposition, read-out, "
                  "analysis; lmp included), the figure of the table above; whole processes: the same plus Python's "
                  "start and the benchmark's imports (about 1 s of CPU in both). The arithmetic: ratio = "
                  "particle-steps YADE / LAMMPS x CPU per particle-step YADE / LAMMPS x (LAMMPS' deposition / "
                  "its whole) + YADE's fixed CPU / LAMMPS' whole. `reference` is the full reference scene (1600 "
                  "spheres, `reference_fast.toml` against LAMMPS on `reference.toml`).", "",
                  *paired_table(prow), ""]
    st = status_lines(recs, seeds)
    if st:
        lines += ["Runs not in the table (not settled, failed or not run):", "", *st, ""]
    atomic_write(os.path.join(report, "validation.md"), "\n".join(lines) + "\n")
    numbers = [{k: (v._asdict() if hasattr(v, "_asdict") else (dataclass_dict(v) if hasattr(v, "mean") else v))
                for k, v in r.items()} for r in rows]
    for r, n in zip(rows, numbers):
        n["paired"] = next((x for x in prow if x["scene"] == r["scene"]), None)
    numbers += [{"scene": "reference", "paired": x} for x in prow if x["scene"] == "reference"]
    atomic_write(os.path.join(report, "validation.json"), json.dumps(numbers, indent=1, default=str))
    figure(rows, os.path.join(report, "validation.png"))
    return rows


# --------------------------------------------------------------------------- paired times

PAIRED_SCENES = SCENES + ("reference",)
"""The scenes of the paired time ratio: the validation's and the full reference (1600 spheres,
``reference_fast.toml`` against LAMMPS on ``reference.toml``)."""


def paired_scenes(name, seed=1):
    """(YADE scene at fast, LAMMPS scene at reference settings) of a paired timing."""
    if name == "reference":
        return (load_scene(speed_error.REFERENCE_FAST).with_overrides({"seed": seed}),
                load_scene(speed_error.REFERENCE).with_overrides({"seed": seed}))
    return scene_of(name, "fast", seed), scene_of(name, "reference", seed)


def timed_run(engine, scene, folder):
    """One ``speed_error.run_one`` of ``scene`` in a fresh subprocess; returns its record with
    ``whole_process_cpu_s``: user + system CPU of the process and everything it waited for
    (lmp), Python's start and imports included (``resource.getrusage(RUSAGE_CHILDREN)``)."""
    import resource
    import shutil
    import subprocess

    from yadelib.config import save_scene

    shutil.rmtree(folder, ignore_errors=True)
    os.makedirs(os.path.dirname(folder), exist_ok=True)
    scene_path, out_json = folder + ".toml", folder + ".json"
    save_scene(scene, scene_path)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run([speed_error.PY, speed_error.__file__, "--run-one", engine, scene_path, out_json, "paired"],
                          capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0 or not os.path.exists(out_json):
        raise RuntimeError(f"{engine} run of {scene.name} failed: {(proc.stderr or proc.stdout)[-500:]}")
    rec = json.load(open(out_json))
    rec["whole_process_cpu_s"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return rec


def paired_timing(names, repeats, out=CACHE, log=print, seeds=(1,)):
    """YADE at fast and LAMMPS at reference settings run in turn (Y L Y L ...), ``repeats``
    pairs per scene and seed, one thread each: the ratio of each pair, so that a change in the
    shared machine's load between the two runs of the validation does not enter it.  With
    several ``seeds`` the ratio also averages over how long each seed's bed takes to settle,
    which one seed's pairs cannot.  Writes ``paired.json`` (every pair's records with its seed;
    a scene timed again replaces its entry)."""
    path = os.path.join(out, "paired.json")
    done = json.load(open(path)) if os.path.exists(path) else {}
    for name in names:
        pairs = []
        for seed, k in ((seed, k) for seed in seeds for k in range(repeats)):
            yscene, lscene = paired_scenes(name, seed)
            y = timed_run("yade", yscene, os.path.join(out, "paired", f"{name}-yade"))
            lam = timed_run("lammps", lscene, os.path.join(out, "paired", f"{name}-lammps"))
            keep = ("process_cpu_time_s", "whole_process_cpu_s", "cpu_time_s", "particle_steps", "steps",
                    "packing_fraction", "coordination_number", "status")
            pairs.append({"yade": {k_: y.get(k_) for k_ in keep}, "lammps": {k_: lam.get(k_) for k_ in keep},
                          "load": os.getloadavg()[0], "seed": seed})
            log(f"{_dt.datetime.now():%H:%M:%S} paired {name} seed {seed} {k + 1}/{repeats}: YADE fast "
                f"{y['process_cpu_time_s']:.2f} s, LAMMPS {lam['process_cpu_time_s']:.2f} s "
                f"(ratio {y['process_cpu_time_s'] / lam['process_cpu_time_s']:.3f}; whole processes "
                f"{y['whole_process_cpu_s']:.2f} / {lam['whole_process_cpu_s']:.2f} s)")
        done[name] = {"pairs": pairs, "date": f"{_dt.datetime.utcnow():%Y-%m-%d %H:%M} UTC"}
        atomic_write(path, json.dumps(done, indent=1))
    return done


def paired_rows(out=CACHE):
    """Per scene: the medians of the pairs' CPU (to the analysed bed, and whole processes) and
    of their ratios, the particle-steps and CPU of each engine's deposition."""
    path = os.path.join(out, "paired.json")
    if not os.path.exists(path):
        return []
    done = json.load(open(path))
    rows = []
    for name in PAIRED_SCENES:
        if name not in done:
            continue
        ps = [p for p in done[name]["pairs"] if p["yade"]["status"] == p["lammps"]["status"] == "settled"]
        if not ps:
            continue
        med = lambda f: float(np.median([f(p) for p in ps]))  # noqa: E731
        ratios = [p["yade"]["process_cpu_time_s"] / p["lammps"]["process_cpu_time_s"] for p in ps]
        rows.append({
            "scene": name, "pairs": len(ps), "seeds": sorted({p.get("seed", 1) for p in ps}),
            "ratio_of_sums": sum(p["yade"]["process_cpu_time_s"] for p in ps)
            / sum(p["lammps"]["process_cpu_time_s"] for p in ps),
            "yade_cpu": med(lambda p: p["yade"]["process_cpu_time_s"]),
            "lammps_cpu": med(lambda p: p["lammps"]["process_cpu_time_s"]),
            "ratio": float(np.median(ratios)), "ratio_min": min(ratios), "ratio_max": max(ratios),
            "whole_ratio": med(lambda p: p["yade"]["whole_process_cpu_s"] / p["lammps"]["whole_process_cpu_s"]),
            "yade_deposition_cpu": med(lambda p: p["yade"]["cpu_time_s"]),
            "lammps_deposition_cpu": med(lambda p: p["lammps"]["cpu_time_s"]),
            "yade_particle_steps": med(lambda p: p["yade"]["particle_steps"]),
            "lammps_particle_steps": med(lambda p: p["lammps"]["particle_steps"]),
            "date": done[name]["date"],
        })
    for r in rows:
        # the arithmetic: step reduction x engine-only cost ratio + the fixed overheads
        r["step_ratio"] = r["yade_particle_steps"] / r["lammps_particle_steps"]
        r["engine_cost_ratio"] = (r["yade_deposition_cpu"] / r["yade_particle_steps"]) / (
            r["lammps_deposition_cpu"] / r["lammps_particle_steps"])
        r["deposition_ratio"] = r["yade_deposition_cpu"] / r["lammps_cpu"]
        r["overhead_yade"] = r["yade_cpu"] - r["yade_deposition_cpu"]
        r["overhead_lammps"] = r["lammps_cpu"] - r["lammps_deposition_cpu"]
    return rows


def paired_table(rows) -> list:
    out = ["| scene | pairs (seeds) | CPU to analysed bed: YADE fast / LAMMPS reference [s] | ratio, median (min-max) | "
           "ratio of the summed CPU | ratio, whole processes | particle-steps YADE / LAMMPS | "
           "CPU per particle-step YADE / LAMMPS | deposition only: YADE / LAMMPS' whole | "
           "fixed CPU outside the deposition: YADE / LAMMPS [s] |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        seeds = ", ".join(map(str, r["seeds"]))
        out.append(f"| `{r['scene']}` | {r['pairs']} ({seeds}) | {r['yade_cpu']:.2f} / {r['lammps_cpu']:.2f} | "
                   f"**{r['ratio']:.2f}** ({r['ratio_min']:.2f}-{r['ratio_max']:.2f}) | {r['ratio_of_sums']:.2f} | "
                   f"{r['whole_ratio']:.2f} | "
                   f"{r['step_ratio']:.3f} | {r['engine_cost_ratio']:.1f} | {r['deposition_ratio']:.2f} | "
                   f"{r['overhead_yade']:.2f} / {r['overhead_lammps']:.2f} |")
    return out


def dataclass_dict(st):
    return {"mean": st.mean, "sd": st.sd, "n": st.n}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=CACHE)
    ap.add_argument("--report", action="store_true", help="only write the report from the cache")
    ap.add_argument("--until", type=speed_error.until_clock, default=None, help="HH:MM: start no new run after this time")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    ap.add_argument("--paired", type=int, default=0, metavar="N",
                    help="only time N pairs (YADE fast, LAMMPS reference) per --paired-seeds seed of each "
                         "--paired-scenes scene")
    ap.add_argument("--paired-scenes", nargs="+", default=list(PAIRED_SCENES), choices=PAIRED_SCENES)
    ap.add_argument("--paired-seeds", type=int, nargs="+", default=[1], metavar="SEED")
    a = ap.parse_args()
    if a.paired:
        paired_timing(a.paired_scenes, a.paired, a.out, log=lambda m: print(m, flush=True), seeds=a.paired_seeds)
        if collect(a.out, SEEDS):
            make_report(a.out, seeds=SEEDS)
        else:  # a report made from pairs alone would blank the validation's tables
            print(f"{a.out} holds none of the validation's runs: {REPORT} left as it is; the pairs are in "
                  f"{os.path.join(a.out, 'paired.json')}:", flush=True)
            print("\n".join(paired_table(paired_rows(a.out))), flush=True)
        return
    if not a.report:
        stop = speed_error.stop_time(a.until)
        for engine, name, setting, seed, scene in jobs(a.seeds):
            if os.path.exists(record_path(engine, name, setting, seed, scene, a.out)):
                continue
            if engine == "yade" and runs_as_reference(name, setting, seed):
                scene, setting = scene_of(name, "reference", seed), "reference"  # the one run both settings use
            if stop and _dt.datetime.now() > stop:
                print(f"--until {a.until}: not starting {engine} {name} {setting} seed {seed}", flush=True)
                continue
            speed_error.launch(engine, scene, label(engine, name, setting), a.out,
                               log=lambda m: print(m, flush=True))
    make_report(a.out, seeds=SEEDS)


if __name__ == "__main__":
    main()
