"""Fidelity of a spreading pass: which softening, time step and KE* stop keep the spread layer's
packing fraction within +-0.005 and its coverage within +-0.01 of a converged run, and what each
costs; and the cost of one large pass (particle-steps per CPU second, wall and CPU time, peak memory).

    nice -n 10 /usr/bin/python3 benchmarks/spread_fidelity.py [--scene experiments/scenes/spread_small.toml] \
        [--seeds 1 2 3] [--settings converged fast fast_soft ...] [--runs results/spread_fidelity] \
        [--report reports/spreading] [--report-only]
    nice -n 10 /usr/bin/python3 benchmarks/spread_fidelity.py --pass experiments/scenes/spread_10k.toml \
        [--runs results/spread_fidelity] [--report reports/spreading]

Settings (``SETTINGS``; each is a list of ``--set`` assignments on the scene as written, which for
spread_small is ``fidelity = "fast"`` with ``stiffness_factor = 1`` and, since this benchmark, ``ke_threshold = 1e-4``):

- ``converged``: the reference preset (E as written), dt = 0.05 T_R, KE* < 1e-4: the run every
  difference is taken against (the calibration's converged time step, reports/speed_error/; its KE* < 1e-5
  lies below the floor a spread layer's spinning spheres keep, ``CAP``);
- ``reference``: the reference preset, dt = 0.1 T_R, KE* < 1e-4;
- ``fast``: the fast preset with the scene's stiffness factor and the preset's KE* (spread_small:
  E x 1, 0.6 T_R, KE* < 1e-3);
- ``fast_soft``: the fast preset's own softening (E x 0.3 on spread_small), 0.6 T_R, KE* < 1e-3;
- ``fast_ke1e-4``: as ``fast`` with KE* < 1e-4; ``fast_dt0.3``: as ``fast`` with 0.3 T_R.

Each (setting, seed) is one ``experiments/spread.py --no-vtk`` run under ``nice -n 10`` with one
thread (``spread_engines.run_one``: cached by scene identity in RUNS/<setting>_s<seed>/, so a rerun
only measures).  Differences are taken seed by seed against the converged run of the same seed
(mean +- s.d. over seeds and its standard error); a different stiffness or time step gives another
realisation of the same seed, so a difference is resolved only where it stands out of the seed
spread.  Writes REPORT/fidelity.md and REPORT/fidelity.json.

``--pass SCENE`` runs ``experiments/spread.py`` on SCENE once, in this process (so that
``yadelib.provenance.peak_resident_set_bytes`` is the pass's peak resident set), into
RUNS/pass_<scene name>/, and writes REPORT/speed_<scene name>.md + .json: wall and CPU time,
particle-steps, particle-steps per CPU second and per wall second, peak memory, and the layer.
Exit 0 when every run gave a layer, 3 when some did not, 2 on bad arguments.
"""
import argparse
import json
import math
import os
import resource
import shlex
import sys
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (HERE, os.path.join(HERE, "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)

from spread_engines import layer_done, run_one, run_record  # noqa: E402  (one spreading run, cached; its record)
from analysis.statistics import seed_statistics  # noqa: E402
from yadelib import fidelity, laws  # noqa: E402
from yadelib.config import ConfigError, load_scene  # noqa: E402
from yadelib.fileio import atomic_write, write_report_page  # noqa: E402

REFERENCE_PRESET = ['fidelity.preset="reference"', "fidelity.stiffness_factor=0", "fidelity.ke_threshold=0"]
PRESET_KE = ["fidelity.ke_threshold=0"]
"""The fast preset's own KE* threshold (0 = computed, 1e-3), whatever the scene overrides."""
CAP = ["stopping.max_time=0.15"]
"""A spread layer's KE* has a floor (``NOTES``): converged seed 1 sat at KE* = 8.815e-5 from t = 0.097 s
on, so KE* < 1e-5 would run to stopping.max_time = 0.5 s (25 min of one core at 0.05 T_R).  Settings
with KE* < 1e-4 are capped at 0.15 s of simulated time (a pass at the fast settings ends at 0.08 s): a
run that reaches the cap is "not settled" and is measured as it lies."""
SETTINGS = {
    "converged": REFERENCE_PRESET + ["time_step.fraction=0.05"] + CAP,
    "reference": REFERENCE_PRESET + CAP,
    "fast": PRESET_KE,
    "fast_soft": ["fidelity.stiffness_factor=0"] + PRESET_KE,
    "fast_ke1e-4": ["fidelity.ke_threshold=1e-4"] + CAP,
    "fast_dt0.3": ["fidelity.time_step_fraction=0.3"] + PRESET_KE,
}
AGAINST = "converged"
CHOSEN = "fast_ke1e-4"
"""The setting experiments/scenes/spread_small.toml uses (its [fidelity]: stiffness_factor 1, ke_threshold 1e-4)."""
BETWEEN = (("fast", "fast_ke1e-4"), ("fast", "fast_dt0.3"), ("fast", "fast_soft"))
"""Pairs of settings compared seed by seed with each other: a pair that shares its trajectory up to a
point (the same E and dt, another KE* stop) differs by less scatter than either does from converged."""
BUDGET = {"layer_packing_fraction": ("abs", 0.005), "coverage": ("abs", 0.01), "mass_per_area": ("rel", None),
          "surface_rq": ("rel", None)}
"""The compared layer quantities: φ within ±0.005 and coverage within ±0.01 of converged (issue 15,
item 7); mass per area and Rq are reported as relative differences without a target."""
SHOWN = ("layer_packing_fraction", "coverage", "mass_per_area", "surface_rq", "particles_on_plate")


def scene_at(scene, setting):
    """``scene`` (as loaded) at ``setting`` (the assignments of ``SETTINGS``)."""
    return scene.with_assignments(SETTINGS[setting]) if SETTINGS[setting] else scene


def describe(scene) -> str:
    """E factor, dt [s] and its fraction of the Rayleigh time, KE* threshold of a loaded scene."""
    s = fidelity.settings(scene)
    dt = laws.scene_time_step(scene)
    return (f"{s.preset}: E x {s.stiffness_factor:.3g}, dt {dt:.3g} s = {dt / s.rayleigh_time:.3g} T_R, "
            f"KE* < {scene.stopping.ke_threshold:g}")


def spin_numbers(folder) -> dict:
    """``analysis.spread_studies.vertical_spin_numbers`` of the spread layer in ``folder``."""
    from analysis.spread_studies import vertical_spin_numbers
    from yadelib.bed import Bed

    return vertical_spin_numbers(Bed.load(os.path.join(folder, "bed.npz")))


def seed_pairs(records, setting, key, against=AGAINST) -> list:
    """(``setting``'s value, ``against``'s value) of ``key`` for every seed both have, by seed."""
    by = {(r["setting"], r["seed"]): r for r in records}
    out = []
    for (st, seed), r in sorted(by.items()):
        c = by.get((against, seed))
        if st != setting or c is None or r.get(key) is None or c.get(key) is None:
            continue
        out.append((r[key], c[key]))
    return out


def paired(records, setting, key, relative=False, against=AGAINST):
    """Same-seed differences ``setting`` - ``against`` of ``key`` (relative to ``against``'s value
    when ``relative``)."""
    return [(v - c) / c if relative else v - c for v, c in seed_pairs(records, setting, key, against)]


def same_seed_correlation(records, setting, key, against=AGAINST) -> float:
    """Pearson correlation over seeds of ``key`` between ``setting`` and ``against`` (NaN below 3
    seeds): how much of one layer's seed-to-seed scatter the pairing by seed takes out of a
    difference (its variance is sd_a² + sd_b² - 2 r sd_a sd_b)."""
    pairs = seed_pairs(records, setting, key, against)
    if len(pairs) < 3:
        return float("nan")
    import numpy as np

    a, b = np.array(pairs, dtype=float).T
    return float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else float("nan")


def unpaired_half_width(a, b) -> tuple:
    """(difference of the means, its s.e., the half-width of its 95 % interval) of two settings'
    values over all their seeds (``analysis.statistics.difference_statistics``; Student t with
    Welch-Satterthwaite degrees of freedom).  Where the same-seed correlation is near zero this uses
    every run of either setting, not only the seeds both have."""
    from scipy.stats import t

    from analysis.statistics import difference_statistics

    d = difference_statistics(a, b)
    se = d["standard_error"]
    if not math.isfinite(se) or se == 0:
        return d["difference"], se, float("nan")
    va, vb = a.sd ** 2 / a.n, b.sd ** 2 / b.n
    df = (va + vb) ** 2 / (va ** 2 / (a.n - 1) + vb ** 2 / (b.n - 1))
    return d["difference"], se, float(t.ppf(0.975, df) * se)


def half_width(st) -> float:
    """Half-width of the 95 % confidence interval of a mean difference (Student t with n - 1
    degrees of freedom x s.e.; 4.30 s.e. for 3 seeds); NaN with fewer than 2 seeds."""
    from scipy.stats import t

    return float(t.ppf(0.975, st.n - 1) * st.sem) if st.n > 1 and math.isfinite(st.sem) else float("nan")


def verdict(st, tol):
    """Whether a paired difference (seed statistics) is within ±tol: "inside" / "outside" when its
    95 % interval (``half_width``) lies wholly on one side of the bound, else "inside in the mean,
    not resolved" or "outside in the mean, not resolved"; "-" with fewer than 2 seeds."""
    e = half_width(st)
    if not math.isfinite(e):
        return "-"
    m = abs(st.mean)
    if m + e <= tol:
        return "inside"
    if m - e > tol:
        return "**outside**"
    return "inside in the mean, not resolved" if m <= tol else "**outside in the mean**, not resolved"


def summarise(records, settings):
    """Per setting: the values (mean, s.d., n), the paired differences against converged with
    their verdicts, and the cost (CPU, particle-steps, speed-up against converged)."""
    rows = []
    conv_cpu = [r["cpu_time_s"] for r in records if r["setting"] == AGAINST]
    for setting in settings:
        rs = [r for r in records if r["setting"] == setting]
        row = {"setting": setting, "n": len(rs), "sets": SETTINGS[setting],
               "settings": rs[0].get("settings_text") if rs else None,
               "status": sorted({str(r["status"]) for r in rs})}
        for key in SHOWN:
            row[key] = seed_statistics([r.get(key) for r in rs])._asdict()
        for key, (kind, tol) in BUDGET.items():
            st = seed_statistics(paired(records, setting, key, relative=kind == "rel"))
            row["d_" + key] = dict(st._asdict(), ci95_half_width=half_width(st))
            row["verdict_" + key] = verdict(st, tol) if tol is not None and setting != AGAINST else "-"
            row["r_" + key] = same_seed_correlation(records, setting, key) if setting != AGAINST else float("nan")
            if kind == "abs" and setting != AGAINST:
                mine = seed_statistics([r.get(key) for r in rs])
                theirs = seed_statistics([r.get(key) for r in records if r["setting"] == AGAINST])
                row["unpaired_" + key] = dict(zip(("difference", "se", "ci95_half_width"),
                                                  unpaired_half_width(mine, theirs)))
        for key in ("cpu_time_s", "wall_time_s", "particle_steps", "steps", "particle_steps_per_cpu_s"):
            row[key] = seed_statistics([r.get(key) for r in rs])._asdict()
        row["speedup_vs_converged"] = (seed_statistics(conv_cpu).mean / row["cpu_time_s"]["mean"]
                                       if conv_cpu and rs else float("nan"))
        rows.append(row)
    return rows


def _pm(st, spec, scale=1.0):
    if not st["n"]:
        return "–"
    sd = "" if st["n"] < 2 else f" ± {st['sd'] * scale:{spec.lstrip('+')}}"
    return f"{st['mean'] * scale:{spec}}{sd} ({st['n']})"


def _d(row, key, spec):
    """The paired difference of ``key`` in a row, with its 95 % half-width; "–" for converged."""
    st = row["d_" + key]
    if row["setting"] == AGAINST or not st["n"]:
        return "–"
    hw = st["ci95_half_width"]
    return _pm(st, spec) + ("" if not math.isfinite(hw) else f", 95 %: ±{hw:{spec.lstrip('+')}}")


NOTES = """\
* **The KE\\* floor of a spread layer.** A first converged run (seed 1) at KE\\* < 1e-5 sat at KE\\* =
  8.815e-5, the same to four digits at every check from t = 0.097 s to 0.124 s, when it was stopped (700 s
  of wall time); it would have run on to `stopping.max_time` = 0.5 s, 25 min of one core at 0.05 T_R. So
  the converged point here stops at KE\\* < 1e-4, and every setting with KE\\* < 1e-4 is capped at 0.15 s
  of simulated time (`CAP`; a run that reaches it is "not settled" and is measured as it lies). Converged
  seed 3 reached the cap at KE\\* = 1.4e-4 with all but 1e-7 of its kinetic energy in spin about z of
  spheres on the plate (|ω_z| up to 394 rad/s): a spin about the contact normal moves no point of the
  contact, and neither engine has twisting resistance, so nothing in the contact law slows it. At the end of converged seed 1 (settled, KE\\* < 1e-4) 25 %
  was in such spin and 74 % in three second-layer spheres near the plate's far edge moving at 1-4 mm/s.
  The share in spin about z of every run is in the table of runs."""


def between_lines(records, rows) -> list:
    """Seed-by-seed differences between the settings of ``BETWEEN`` that were run."""
    have = {r["setting"] for r in rows if r["n"]}
    out = []
    for a, b in BETWEEN:
        if a not in have or b not in have:
            continue
        parts = []
        for key, name in (("layer_packing_fraction", "φ"), ("coverage", "coverage")):
            st = seed_statistics(paired(records, a, key, against=b))
            if st.n:
                hw = half_width(st)
                parts.append(f"{name} {st.mean:+.4f} ± {st.sd:.4f} ({st.n})"
                             + ("" if not math.isfinite(hw) else f", 95 %: ±{hw:.4f}"))
        out.append(f"- `{a}` − `{b}`, seed by seed: " + "; ".join(parts) + ".")
    return out


def resolution(mean, hw, tol, said) -> str:
    """Why a verdict (:func:`verdict`) is or is not resolved: where the 95 % interval mean ± hw lies
    against the budget ±tol."""
    reach = abs(mean) + hw
    if said in ("inside", "**outside**"):
        side = "inside" if said == "inside" else "outside"
        return (f"the 95 % interval ({mean:+.4f} ± {hw:.4f}) lies wholly {side} the budget ±{tol:g} "
                f"(|mean| + half-width = {reach:.4f}): resolved")
    if hw >= tol:
        return (f"the 95 % interval (±{hw:.4f}) is wider than the budget ±{tol:g}, so a difference below the "
                "budget cannot be resolved with these seeds")
    return (f"the 95 % interval (±{hw:.4f}) is narrower than the budget ±{tol:g}, but with the mean it reaches "
            f"{reach:.4f}, past the bound: not resolved with these seeds")


def conclusions(rows) -> list:
    """One line per setting: its verdicts, the resolution of its paired differences against the
    budget, and its CPU against converged."""
    out = []
    for r in rows:
        if r["setting"] == AGAINST:
            continue
        parts = []
        for key, name, tol in (("layer_packing_fraction", "φ", 0.005), ("coverage", "coverage", 0.01)):
            d = r["d_" + key]
            if not d["n"]:
                continue
            hw = d["ci95_half_width"]
            res = "" if not math.isfinite(hw) else "; " + resolution(d["mean"], hw, tol, r["verdict_" + key])
            u = r.get("unpaired_" + key)
            if u and math.isfinite(u["ci95_half_width"]):
                res += (f"; unpaired (the means of every run of each setting, Welch): {u['difference']:+.4f}, "
                        f"95 %: ±{u['ci95_half_width']:.4f}")
            rr = r.get("r_" + key, float("nan"))
            corr = "" if not math.isfinite(rr) else f" (same-seed correlation with {AGAINST} r = {rr:.2f})"
            parts.append(f"{name} {d['mean']:+.4f} ± {d['sd']:.4f} ({d['n']}){corr}: {r['verdict_' + key]}{res}")
        if parts:
            out.append(f"- `{r['setting']}` ({r['settings']}): " + "; ".join(parts)
                       + f". CPU {r['cpu_time_s']['mean']:.0f} s a pass; the converged pass takes {r['speedup_vs_converged']:.1f}× as much.")
    return out


def missing_text(missing) -> str:
    """``missing`` ((setting, seed) pairs) as one clause per setting with seed ranges:
    "fast_soft seeds 10-57, 59"."""
    by = {}
    for setting, seed in missing:
        by.setdefault(setting, []).append(seed)
    parts = []
    for setting, seeds in by.items():
        seeds, runs = sorted(seeds), []
        for k in seeds:
            if runs and k == runs[-1][1] + 1:
                runs[-1][1] = k
            else:
                runs.append([k, k])
        text = ", ".join(f"{a}" if a == b else f"{a}–{b}" for a, b in runs)
        parts.append(f"`{setting}` seed{'s' if len(seeds) > 1 else ''} {text}")
    return "; ".join(parts)


def fidelity_markdown(command, scene, rows, records, missing) -> str:
    conv = next((r for r in rows if r["setting"] == AGAINST), None)
    lines = [f"# Fidelity of a spreading pass: `{scene.name}`", "",
             "Made by (runs cached in the `--runs` folder, not committed; a rerun only measures and writes):", "",
             f"    {command}", "",
             f"Scene `{scene.name}` ({scene.recoater.kind}, gap {scene.recoater.gap * 1e6:.0f} um, "
             f"{scene.recoater.speed} m/s, rolling friction {scene.contact.law_fields.get('rolling_friction', 0)}, "
             f"{scene.insertion.target_value:g} spheres in the supply), one `experiments/spread.py --no-vtk` run per "
             "setting and seed, one thread, `nice -n 10`, on a 2-core machine with other jobs running (CPU time "
             "is quoted; wall time depends on the load). Differences are same-seed differences against the "
             f"`{AGAINST}` run, mean ± s.d. over seeds (n), and the half-width of the mean's 95 % interval "
             "(Student t: 4.30 s.e. for 3 seeds); a setting is *inside* when that interval lies within the budget (layer φ ±0.005, coverage ±0.01), *not resolved* when the bound "
             "lies inside that interval. Another stiffness or time step is another realisation of the same seed: "
             "the paired difference carries the full seed-to-seed scatter of one layer.", ""]
    earlier = [r for r in records if r.get("from_record")]
    if earlier:
        lines += [f"{len(earlier)} of the {len(records)} runs are taken from the record "
                  f"`{earlier[0]['from_record']}` (an earlier version of this page's JSON: their run folders were "
                  "not on this machine any more), each only where its scene identity is the one the scene gives "
                  "now; the code of every run is listed at the end.", ""]
    if missing:
        lines += ["Runs without a layer (left out, or not run): " + missing_text(missing) + ".", ""]
    lines += ["## Settings", "", "| setting | `--set` | computed (E factor, Δt, KE*) |", "|---|---|---|"]
    for r in rows:
        lines.append(f"| `{r['setting']}` | {' '.join('`' + s + '`' for s in r['sets']) or '(scene as written)'} | "
                     f"{r['settings'] or describe(scene_at(scene, r['setting']))} |")
    lines += ["", "## The layer against converged", "",
              "| setting | seeds | layer φ | Δφ | verdict φ (±0.005) | coverage | Δcoverage | verdict coverage (±0.01) "
              "| mass per area [kg/m²] | Δ mass per area (relative) | Rq [µm] | ΔRq (relative) | CPU per pass [s] | "
              "speed-up vs converged | particle-steps | particle-steps / CPU s |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| `{r['setting']}` | {r['n']} | {_pm(r['layer_packing_fraction'], '.4f')} | "
            f"{_d(r, 'layer_packing_fraction', '+.4f')} | {r['verdict_layer_packing_fraction']} | "
            f"{_pm(r['coverage'], '.4f')} | {_d(r, 'coverage', '+.4f')} | {r['verdict_coverage']} | "
            f"{_pm(r['mass_per_area'], '.4f')} | {_d(r, 'mass_per_area', '+.1%')} | "
            f"{_pm(r['surface_rq'], '.2f', 1e6)} | {_d(r, 'surface_rq', '+.1%')} | "
            f"{_pm(r['cpu_time_s'], '.0f')} | {r['speedup_vs_converged']:.1f} | "
            f"{_pm(r['particle_steps'], '.3g')} | {_pm(r['particle_steps_per_cpu_s'], '.3g')} |")
    lines += ["", "## What this shows", "", *conclusions(rows), "", *between_lines(records, rows),
              f"- **The default spreading scene** (`experiments/scenes/spread_small.toml`) uses `{CHOSEN}` "
              f"({next((r['settings'] for r in rows if r['setting'] == CHOSEN), '-')}) through the fast preset "
              "(its `[fidelity]` overrides `stiffness_factor` and `ke_threshold`; no literal Δt).", "", NOTES]
    if conv:
        lines += ["", f"Seed-to-seed s.d. of the converged layer itself: φ {conv['layer_packing_fraction']['sd']:.4f}, "
                      f"coverage {conv['coverage']['sd']:.4f} (n = {conv['n']})."]
    lines += ["", "## Every run", "",
              "| setting | seed | status | layer φ | coverage | mass per area [kg/m²] | Rq [µm] | on plate | "
              "past edge | steps | CPU [s] | final KE: share in spin about z | largest \\|ω_z\\| [rad/s] |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(records, key=lambda r: (list(SETTINGS).index(r["setting"]), r["seed"])):
        lines.append(f"| `{r['setting']}` | {r['seed']} | {r['status']} | {r['layer_packing_fraction']:.4f} | "
                     f"{r['coverage']:.4f} | {r['mass_per_area']:.4f} | {r['surface_rq'] * 1e6:.2f} | "
                     f"{r['particles_on_plate']} | {r['particles_past_edge']} | {r['steps']} | "
                     f"{r['cpu_time_s']:.0f} | {r['ke_spin_z_share']:.3f} | {r['max_vertical_spin']:.3g} |")
    commits = sorted({str(r.get("git_commit")) for r in records})
    lines += ["", "Code of the runs (their beds' provenance): " + ", ".join(f"`{c}`" for c in commits) + "."]
    return "\n".join(lines) + "\n"


def recorded_runs(path) -> dict:
    """The runs of an earlier ``fidelity.json`` (``--record``), by (setting, seed, scene identity).  A
    record stands in for a run whose folder is not in ``--runs`` (a run cache lost with its machine)
    only where its scene identity is the one the scene gives now, so a changed scene runs anew."""
    if not path:
        return {}
    with open(path if os.path.isabs(path) else os.path.join(HERE, path)) as fh:
        runs = json.load(fh).get("runs", [])
    return {(r["setting"], r["seed"], r["scene_id"]): r for r in runs if r.get("scene_id")}


def fidelity_study(args, scene):
    scene_path = os.path.abspath(os.path.join(HERE, args.scene))
    runs = os.path.abspath(os.path.join(HERE, args.runs))
    os.makedirs(runs, exist_ok=True)
    records, missing = [], []
    recorded = args.recorded
    for seed in args.seeds:
        for setting in args.settings:
            at = scene_at(scene, setting)
            folder = os.path.join(runs, f"{setting}_s{seed}")
            scene_id = at.with_overrides({"seed": seed}).identity()
            earlier = recorded.get((setting, seed, scene_id))
            if earlier is not None and not layer_done(folder, scene_id):
                records.append(dict(earlier, from_record=args.record))
                continue
            if not args.report_only:
                run_one("yade", scene_path, seed, args.set + SETTINGS[setting], folder, os.path.join(runs, "runs.log"),
                        scene_id)
            if layer_done(folder, scene_id) and os.path.exists(os.path.join(folder, "bed.npz")):
                r = run_record(folder, "yade")
                r.update(setting=setting, settings_text=describe(at), **spin_numbers(folder))
                records.append(r)
            else:
                missing.append((setting, seed))
    if not records:
        print("spread_fidelity: no run gave a layer: " + ", ".join(f"{st} seed {k}" for st, k in missing),
              file=sys.stderr)
        return 3
    rows = summarise(records, args.settings)
    command = "nice -n 10 /usr/bin/python3 benchmarks/spread_fidelity.py " + shlex.join(
        ["--scene", args.scene, "--seeds", *map(str, args.seeds), "--settings", *args.settings]
        + [x for s in args.set for x in ("--set", s)] + (["--record", args.record] if args.record else [])
        + ["--runs", args.runs, "--report", args.report])
    report = os.path.join(HERE, args.report)
    os.makedirs(report, exist_ok=True)
    page = fidelity_markdown(command, scene, rows, records, missing)
    write_report_page(os.path.join(report, "fidelity.md"), page)
    atomic_write(os.path.join(report, "fidelity.json"),
                 json.dumps({"command": command, "scene": scene.name, "against": AGAINST, "budget": BUDGET,
                             "rows": rows, "runs": records, "missing": [f"{st} seed {k}" for st, k in missing]},
                            indent=1, default=str) + "\n")
    print("\n".join(page.splitlines()[:40]))
    return 3 if missing else 0


# --------------------------------------------------------------------------- one large pass

def one_pass(args, scene):
    """experiments/spread.py on ``args.pass_scene`` in this process; its cost and layer."""
    import spread  # noqa: F401  (experiments/spread.py)

    name = scene.name
    folder = os.path.abspath(os.path.join(HERE, args.runs, f"pass_{name}"))
    argv = ["--scene", args.pass_scene, "--out", folder, "--no-vtk"] + [x for s in args.set for x in ("--set", s)]
    if args.report_only:  # the page from a finished pass's folder; its process's figures are not known then
        status, wall, cpu_process, peak = None, None, None, None
    else:
        if os.path.exists(os.path.join(folder, "layer.json")):
            print(f"spread_fidelity: {folder} holds a finished pass; remove it or add --report-only", file=sys.stderr)
            return 2
        wall0, ru0 = time.time(), resource.getrusage(resource.RUSAGE_SELF)
        status = spread.main(argv)
        wall, ru = time.time() - wall0, resource.getrusage(resource.RUSAGE_SELF)
        from yadelib.provenance import peak_resident_set_bytes

        peak = peak_resident_set_bytes()
        cpu_process = (ru.ru_utime - ru0.ru_utime) + (ru.ru_stime - ru0.ru_stime)
    if not os.path.exists(os.path.join(folder, "layer.json")):
        print(f"spread_fidelity: the pass gave no layer (exit {status})", file=sys.stderr)
        return 3
    rec = run_record(folder, "yade")
    out = {"scene": name, "exit_status": status, "settings": describe(scene), "particles_in": rec["particles_in"],
           "process_wall_s": wall, "process_cpu_s": cpu_process, "peak_resident_set_bytes": peak,
           "load_average_1min_at_end": os.getloadavg()[0], **{k: rec.get(k) for k in (
               "status", "wall_time_s", "cpu_time_s", "steps", "dt_s", "particle_steps", "particle_steps_per_cpu_s",
               "traverse_wall_s", "traverse_simulated_s", "layer_packing_fraction", "layer_packing_fraction_sd",
               "coverage", "surface_rq", "mass_per_area", "mass_per_area_ratio", "particles_on_plate",
               "particles_in_front", "particles_past_edge", "n_particles_in_window", "git_commit")}}
    out["particle_steps_per_wall_s"] = out["particle_steps"] / out["wall_time_s"] if out["wall_time_s"] else None
    command = "nice -n 10 /usr/bin/python3 benchmarks/spread_fidelity.py " + shlex.join(
        ["--pass", args.pass_scene] + [x for s in args.set for x in ("--set", s)] + (["--report-only"] if args.report_only else [])
        + ["--runs", args.runs, "--report", args.report])
    out["command"] = command
    report = os.path.join(HERE, args.report)
    os.makedirs(report, exist_ok=True)
    lines = [f"# The cost of one spreading pass: `{name}` ({out['particles_in']} spheres)", "",
             "Made by (one run, `OMP_NUM_THREADS=1`, on a 2-core machine shared with four other jobs):", "",
             f"    OMP_NUM_THREADS=1 {command}", "",
             f"Settings: {out['settings']}. The run: supply poured and settled, traverse, layer settled, measured "
             "(`experiments/spread.py --no-vtk`, in the benchmark's process).", "",
             "| quantity | value |", "|---|---|",
             f"| spheres in the pass | {out['particles_in']} |",
             f"| status (exit) | {out['status']} ({status}) |",
             f"| wall time of the run [s] | {out['wall_time_s']:.0f} |",
             f"| CPU time of the run [s] | {out['cpu_time_s']:.0f} |",
             f"| wall / CPU time of the whole process (imports, measurement, report) [s] | "
             f"{_n(wall, '.0f')} / {_n(cpu_process, '.0f')} |",
             f"| wall time of the traverse alone [s] | {out['traverse_wall_s']:.0f} |",
             f"| time steps (Δt {out['dt_s']:.3g} s) | {out['steps']} |",
             f"| particle-steps | {out['particle_steps']:.4g} |",
             f"| particle-steps per CPU second | {out['particle_steps_per_cpu_s']:.3g} |",
             f"| particle-steps per wall second | {out['particle_steps_per_wall_s']:.3g} |",
             f"| peak resident set [MiB] | {_n(None if peak is None else peak / 2 ** 20, '.0f')} |",
             f"| layer φ (s.d. over cells) | {out['layer_packing_fraction']:.4f} ({out['layer_packing_fraction_sd']:.4f}) |",
             f"| coverage | {out['coverage']:.4f} |",
             f"| surface Rq [µm] | {out['surface_rq'] * 1e6:.2f} |",
             f"| mass per area [kg/m²] (ratio to nominal) | {out['mass_per_area']:.4f} ({_n(out['mass_per_area_ratio'], '.3f')}) |",
             f"| spheres in the window / on the plate / in front / past the edge | {out['n_particles_in_window']} / "
             f"{out['particles_on_plate']} / {out['particles_in_front']} / {out['particles_past_edge']} |",
             "", f"Code: `{out['git_commit']}`; 1-min load average at the end: {out['load_average_1min_at_end']:.2f}."]
    atomic_write(os.path.join(report, f"speed_{name}.md"), "\n".join(lines) + "\n")
    atomic_write(os.path.join(report, f"speed_{name}.json"), json.dumps(out, indent=1, default=str) + "\n")
    print("\n".join(lines))
    return 0 if status in (0, 3, None) else 3


def _n(v, spec):
    return "–" if v is None else f"{v:{spec}}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="experiments/scenes/spread_small.toml")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--settings", nargs="+", default=["converged", "fast", "fast_soft", "reference"],
                    choices=list(SETTINGS))
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    ap.add_argument("--pass", dest="pass_scene", default=None, metavar="SCENE",
                    help="run one pass of SCENE and report its cost instead of the fidelity study")
    ap.add_argument("--report-only", action="store_true",
                    help="run nothing: the report from the runs already in --runs (the others listed as missing)")
    ap.add_argument("--record", default=None, metavar="FIDELITY_JSON",
                    help="an earlier fidelity.json whose runs stand in for those not in --runs (same scene identity)")
    ap.add_argument("--runs", default="results/spread_fidelity")
    ap.add_argument("--report", default="reports/spreading")
    args = ap.parse_args(argv)
    path = args.pass_scene or args.scene
    try:
        scene = load_scene(path if os.path.isabs(path) else os.path.join(HERE, path))
        if args.set:
            scene = scene.with_assignments(args.set)
        if not args.pass_scene:
            if AGAINST not in args.settings:
                raise ConfigError("--settings", args.settings, f"must include {AGAINST!r}: the differences are against it")
            for setting in args.settings:
                scene_at(scene, setting)
    except ConfigError as exc:
        print(f"spread_fidelity: {exc}", file=sys.stderr)
        return 2
    try:  # read once, before any run: a bad record is refused first
        args.recorded = recorded_runs(args.record)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        print(f"spread_fidelity: --record {args.record!r}: not a readable fidelity.json ({exc})", file=sys.stderr)
        return 2
    if args.pass_scene:
        sys.path.insert(0, os.path.join(HERE, "experiments"))
        return one_pass(args, scene)
    return fidelity_study(args, scene)


if __name__ == "__main__":
    sys.exit(main())
