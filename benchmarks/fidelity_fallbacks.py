"""The two scenes the fast preset falls back on, studied setting by setting (issue 19).

``--scene bimodal`` (``reports/fidelity/mixture.md``): the PA12/glass mixture of size ratio 3
(``experiments/scenes/validation/bimodal.toml``).  The fast preset falls back to the reference
settings on it (its impact overlap as written, 4.5 % of d_min, is above the calibrated 3.7 %),
and those settings were themselves off against the converged run (Δφ -0.007 over 3 seeds,
``reports/fidelity/validation.md``).  The study separates the two knobs the converged run
changes (Δt 0.1 -> 0.05 T_R, KE* 1e-4 -> 1e-5), and runs the mixture at the preset's other
settings without softening (``fidelity.stiffness_factor = 1``, Δt = f T_R, KE* 1e-3) to look
for the largest Δt inside the budget (|Δφ| <= 0.005, |ΔZ| <= 0.1).

``--scene mono_frictionless`` (``reports/fidelity/frictionless.md``): mono-sized frictionless
spheres.  Whether such a bed orders is chance, so an error needs the probability of ordering at
each setting: converged, reference, the fast preset as it would run without its low-friction
fallback (``fidelity = "fast"`` with its computed settings: an override, here of the KE*
threshold by its own value, skips the fallback rule), and LAMMPS at reference settings, over
many seeds.  Order is measured by the Steinhardt bond order (``analysis.bond_order``: global Q6
and the share of crystalline spheres in the window).

Every run is ``benchmarks/speed_error.py``'s (one subprocess each, one thread).  It shares the
cache of ``benchmarks/fidelity_validation.py``: a run is keyed by its scene's identity, so the
reference and converged runs of one serve both.  φ and Z are measured at the validation's margin
(``fidelity_validation.remeasure``), and differences are taken seed by seed against the
converged run.

    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/fidelity_fallbacks.py --scene bimodal --seeds 1 2 3
    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/fidelity_fallbacks.py --scene mono_frictionless --seeds $(seq 1 22)
    /usr/bin/python3 benchmarks/fidelity_fallbacks.py --scene bimodal --report   # the page from the cache only
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)

import fidelity_validation as fv  # noqa: E402
import speed_error  # noqa: E402
from analysis.statistics import seed_statistics  # noqa: E402
from yadelib import fidelity  # noqa: E402
from yadelib.fileio import write_report_page  # noqa: E402


def unsoftened_fast(fraction):
    """The fast preset without softening, at Δt = ``fraction`` x T_R (KE* 1e-3: the preset's)."""
    return {"fidelity.preset": "fast", "fidelity.stiffness_factor": 1.0, "fidelity.time_step_fraction": fraction}


WITHOUT_FALLBACK = {"fidelity.preset": "fast", "fidelity.ke_threshold": fidelity.FAST_KE_THRESHOLD}
"""The fast preset's computed settings with its fallback rules skipped (any override skips them)."""

STUDIES = {
    # scene: {"report": page, "settings": {name: (engine, scene overrides, what it is)}}
    # "bond_order": measure the Steinhardt order (a mono-sized bed; the mixture's 105 um spheres in its
    # 250 um box are too large for a 1.2 (R_i + R_j) neighbour shell to have one image only)
    "bimodal": {"report": "mixture.md", "title": "The wide mixture: time step against KE* stop", "bond_order": False,
                "settings": {
        "converged": ("yade", fv.CONVERGED, "Δt 0.05 T_R, KE* 1e-5 (what the errors are against)"),
        "reference": ("yade", {}, "Δt 0.1 T_R, KE* 1e-4 (the scene as written; what the fast preset falls back to)"),
        "reference_ke1e-5": ("yade", {"stopping.ke_threshold": 1e-5}, "Δt 0.1 T_R, KE* 1e-5: the converged stop alone"),
        "dt0.05_ke1e-4": ("yade", {"time_step.fraction": 0.05}, "Δt 0.05 T_R, KE* 1e-4: the converged Δt alone"),
        "fast_dt0.2": ("yade", unsoftened_fast(0.2), "E x 1, Δt 0.2 T_R, KE* 1e-3"),
        "fast_dt0.3": ("yade", unsoftened_fast(0.3), "E x 1, Δt 0.3 T_R, KE* 1e-3"),
        "fast_dt0.4": ("yade", unsoftened_fast(0.4), "E x 1, Δt 0.4 T_R, KE* 1e-3"),
        "fast_dt0.6": ("yade", unsoftened_fast(0.6), "E x 1, Δt 0.6 T_R, KE* 1e-3 (the preset's Δt, not softened)"),
    }},
    "mono_frictionless": {"report": "frictionless.md", "title": "Mono-sized frictionless spheres: how often a bed orders",
                          "bond_order": True, "settings": {
        "converged": ("yade", fv.CONVERGED, "Δt 0.05 T_R, KE* 1e-5 (what the errors are against)"),
        "reference": ("yade", {}, "Δt 0.1 T_R, KE* 1e-4 (the scene as written; the fast preset's fallback until 22 Dec)"),
        "reference_ke1e-5": ("yade", {"stopping.ke_threshold": 1e-5},
                             "Δt 0.1 T_R, KE* 1e-5: the converged stop alone (the low-friction fallback since 22 Dec)"),
        "fast_without_fallback": ("yade", WITHOUT_FALLBACK, "the fast preset's own settings (E x 0.3, 0.6 T_R, KE* 1e-3), "
                                                            "its low-friction fallback skipped"),
        "fast_ke1e-5": ("yade", {"fidelity.preset": "fast", "fidelity.ke_threshold": 1e-5},
                        "the fast preset's E x 0.3 and 0.6 T_R, stopped at KE* 1e-5: the converged stop"),
        "lammps_reference": ("lammps", {}, "LAMMPS, Δt 0.1 T_R, KE* 1e-4"),
    }},
}

ORDERED_FRACTION = 0.5
"""A bed counts as ordered when more than this share of its window's spheres is crystalline."""
STATES = (("disordered", 0.0, 0.25), ("partly ordered", 0.25, 0.9), ("ordered", 0.9, 1.01))
"""The state table's groups by crystalline share [low, high): most beds lie below 0.25 or above 0.9."""


def settings_of(scene):
    return STUDIES[scene]["settings"]


def report_path(scene):
    return os.path.join(ROOT, "reports", "fidelity", STUDIES[scene]["report"])


def scene_of(name, seed, scene):
    base = fv.scene_of(scene, "reference", seed)
    over = settings_of(scene)[name][1]
    return base.with_overrides(dict(over)) if over else base


def add_bond_order(r, folder):
    """Add the bed's global Q6 and crystalline share in the validation's window (``analysis.bond_order``)."""
    from analysis.bond_order import bond_order
    from analysis.packing import mean_diameter
    from yadelib.bed import Bed

    path = os.path.join(folder, "bed.npz")
    if os.path.exists(path):
        bed = Bed.load(path)
        r.update(bond_order(bed, margin=fv.MARGIN_DIAMETERS * mean_diameter(bed)))


def collect(seeds, scene, out=fv.CACHE):
    """{(setting, seed): record} of the finished runs: φ and Z at the validation's margin, and the bond order."""
    recs = {}
    for name, (engine, _, _) in settings_of(scene).items():
        for seed in seeds:
            path = speed_error.cache_path(engine, scene_of(name, seed, scene), out)
            if not os.path.exists(path):
                continue
            r = json.load(open(path))
            if r.get("status") == "settled":
                fv.remeasure(r, path[:-5])
                if STUDIES[scene]["bond_order"]:
                    add_bond_order(r, path[:-5])
            recs[(name, seed)] = r
    return recs


def _fisher(a, b) -> str:
    """" (p = ...)": Fisher's exact test (two-sided) of the share of ordered beds in ``a`` against ``b`` (bools)."""
    from scipy.stats import fisher_exact

    if not a or not b:
        return ""
    table = [[sum(a), len(a) - sum(a)], [sum(b), len(b) - sum(b)]]
    return f" (p = {fisher_exact(table)[1]:.2g})"


def _ordered(r):
    return r.get("crystalline_fraction", 0.0) > ORDERED_FRACTION


def _drop_columns(rows, columns):
    """``rows`` of a markdown table without the cells at ``columns`` (indices)."""
    out = []
    for row in rows:
        cells = row.strip("|").split("|")
        out.append("|" + "|".join(c for k, c in enumerate(cells) if k not in columns) + "|")
    return out


def table(recs, seeds, scene):
    rows = _table(recs, seeds, scene)
    return rows if STUDIES[scene]["bond_order"] else _drop_columns(rows, (7, 8))


def _table(recs, seeds, scene):
    ok = {k: r for k, r in recs.items() if r.get("status") == "settled"}
    conv = {s: ok.get(("converged", s)) for s in seeds}
    rows = ["| setting | what | φ | Z | Δφ vs converged | ΔZ vs converged | inside the budget | crystalline share "
            "| beds ordered (Fisher's p against converged) | CPU [s] | particle-steps |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    conv_ordered = [_ordered(r) for r in conv.values() if r]
    for name, (engine, _, what) in settings_of(scene).items():
        mine = [ok[(name, s)] for s in seeds if (name, s) in ok]
        failed = [s for s in seeds if (name, s) in recs and (name, s) not in ok]
        if not mine:
            missing = [s for s in seeds if (name, s) not in recs]
            rows.append(f"| `{name}` | {what} | not run: seeds {', '.join(map(str, missing))}"
                        f"{'; failed: seeds ' + ', '.join(map(str, failed)) if failed else ''} | | | | | | | | |")
            continue
        phi = seed_statistics([r["packing_fraction"] for r in mine])
        z = seed_statistics([r["coordination_number"] for r in mine])
        cryst = seed_statistics([r.get("crystalline_fraction", float("nan")) for r in mine])
        pairs = [(ok[(name, s)], conv[s]) for s in seeds if (name, s) in ok and conv[s]]
        dphi = seed_statistics([a["packing_fraction"] - b["packing_fraction"] for a, b in pairs]) if pairs else None
        dz = seed_statistics([a["coordination_number"] - b["coordination_number"] for a, b in pairs]) if pairs else None
        if name == "converged" or not pairs:
            inside = ""
        else:
            worst_phi = abs(dphi.mean) + (dphi.sd if dphi.n > 1 else 0.0)
            worst_z = abs(dz.mean) + (dz.sd if dz.n > 1 else 0.0)
            inside = ("yes" if worst_phi <= fv.PHI_BUDGET and worst_z <= fv.Z_BUDGET else
                      "no" if abs(dphi.mean) > fv.PHI_BUDGET or abs(dz.mean) > fv.Z_BUDGET else "in the mean")
        cpu = sum(r["cpu_time_s"] for r in mine) / len(mine)
        steps = sum(r["particle_steps"] for r in mine) / len(mine)
        rows.append(f"| `{name}` | {what} | {phi.mean:.4f} ± {phi.sd:.4f} ({phi.n}) | {z.mean:.3f} ± {z.sd:.3f} ({z.n}) | "
                    f"{'' if name == 'converged' else fv._pm(dphi, '.4f')} | {'' if name == 'converged' else fv._pm(dz, '.3f')} | "
                    f"{inside}{' (failed: seeds ' + ', '.join(map(str, failed)) + ')' if failed else ''} | "
                    f"{cryst.mean:.3f} ± {cryst.sd:.3f} | {sum(map(_ordered, mine))} of {len(mine)}"
                    f"{'' if name == 'converged' else _fisher(list(map(_ordered, mine)), conv_ordered)} | {cpu:.1f} | {steps:.3g} |")
    return rows


def state_table(recs, seeds, scene):
    """φ and Z per setting over the ordered and over the disordered beds apart, and the difference
    of each group's mean from converged's (unpaired: mean ± the s.e. of the difference).  Whether a
    bed orders is chance; within one state the settings can be compared."""
    import math

    ok = {k: r for k, r in recs.items() if r.get("status") == "settled"}
    rows = ["| setting | state (crystalline share) | beds | φ | Z | Δφ vs converged, same state | ΔZ vs converged, same state |",
            "|---|---|---|---|---|---|---|"]

    def group(name, state):
        low, high = next((lo, hi) for st, lo, hi in STATES if st == state)
        return [ok[(name, s)] for s in seeds if (name, s) in ok
                and low <= ok[(name, s)].get("crystalline_fraction", float("nan")) < high]

    def diff(a, b, spec):
        if a.n == 0 or b.n == 0:
            return "–"
        if a.n < 2 or b.n < 2:
            return f"{a.mean - b.mean:+{spec}} (a group of 1: no s.e.)"
        return f"{a.mean - b.mean:+{spec}} ± {math.sqrt(a.sd ** 2 / a.n + b.sd ** 2 / b.n):{spec}}"

    for state, low, high in STATES:
        label = f"{state} ({low:g}–{min(high, 1):g})"
        conv = group("converged", state)
        cphi = seed_statistics([r["packing_fraction"] for r in conv])
        cz = seed_statistics([r["coordination_number"] for r in conv])
        for name in settings_of(scene):
            g = group(name, state)
            if not g:
                rows.append(f"| `{name}` | {label} | 0 | | | | |")
                continue
            phi = seed_statistics([r["packing_fraction"] for r in g])
            z = seed_statistics([r["coordination_number"] for r in g])
            sd_phi = f" ± {phi.sd:.4f}" if phi.n > 1 else ""
            sd_z = f" ± {z.sd:.3f}" if z.n > 1 else ""
            rows.append(f"| `{name}` | {label} | {len(g)} | {phi.mean:.4f}{sd_phi} | "
                        f"{z.mean:.3f}{sd_z} | {'' if name == 'converged' else diff(phi, cphi, '.4f')} | "
                        f"{'' if name == 'converged' else diff(z, cz, '.3f')} |")
    return rows


def per_run(recs, seeds, scene):
    rows = _per_run(recs, seeds, scene)
    return rows if STUDIES[scene]["bond_order"] else _drop_columns(rows, (6, 7))


def _per_run(recs, seeds, scene):
    rows = ["| setting | seed | status | φ | Z | spheres in window | global Q6 | crystalline share | CPU [s] "
            "| particle-steps | Δt [s] |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    nan = float("nan")
    for name in settings_of(scene):
        for s in seeds:
            r = recs.get((name, s))
            if r is None:
                continue
            fid = r.get("fidelity_used") or {}
            rows.append(f"| `{name}` | {s} | {r.get('status')} | {r.get('packing_fraction', nan):.4f} | "
                        f"{r.get('coordination_number', nan):.3f} | {r.get('n_bulk', '')} | {r.get('global_q6', nan):.3f} | "
                        f"{r.get('crystalline_fraction', nan):.3f} | {r.get('cpu_time_s', nan):.1f} | "
                        f"{r.get('particle_steps', nan):.3g} | {fid.get('time_step_s', r.get('dt_s', nan)):.4g} |")
    return rows


def command(scene, seeds):
    return (f"    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/fidelity_fallbacks.py --scene {scene} --seeds "
            + " ".join(map(str, seeds)))


def make_report(seeds, scene, out=fv.CACHE):
    recs = collect(seeds, scene, out)
    s1 = scene_of("reference", seeds[0], scene)
    report = report_path(scene)
    lines = [f"# {STUDIES[scene]['title']} (`{scene}`)", "",
             f"Scene `experiments/scenes/validation/{scene}.toml`; the fast preset falls back on it "
             f"({fidelity.fallback_reason(s1).split(' (')[0]}). One thread per run; φ, Z"
             f"{' and the bond order' if STUDIES[scene]['bond_order'] else ''} in the validation's window (margin {fv.MARGIN_DIAMETERS:g} d_mean); differences seed by seed against "
             f"`converged`, mean ± s.d. (seeds); budget |Δφ| ≤ {fv.PHI_BUDGET}, |ΔZ| ≤ {fv.Z_BUDGET}. \"inside\": "
             "|mean| + s.d. within both; \"in the mean\": |mean| within both, not |mean| + s.d."
             + (" Crystalline share: the spheres with at least 7 solid-like bonds (Steinhardt q6, ten Wolde's rule, "
                f"`analysis.bond_order`); a bed counts as ordered above {ORDERED_FRACTION:g}."
                if STUDIES[scene]["bond_order"] else ""), "", command(scene, seeds), ""]
    lines += table(recs, seeds, scene)
    if STUDIES[scene]["bond_order"]:
        lines += ["", "## Disordered, partly ordered and ordered beds apart (by crystalline share)", ""]
        lines += state_table(recs, seeds, scene)
    lines += ["", "## Every run", ""] + per_run(recs, seeds, scene)
    write_report_page(report, "\n".join(lines) + "\n")
    return recs


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", required=True, choices=list(STUDIES))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--settings", nargs="+", default=None, help="the study's settings to run (default: all)")
    ap.add_argument("--out", default=fv.CACHE)
    ap.add_argument("--report", action="store_true", help="only write the page from the cache")
    ap.add_argument("--until", type=speed_error.until_clock, default=None, help="HH:MM: start no new run after this time")
    a = ap.parse_args()
    names = a.settings or list(settings_of(a.scene))
    unknown = [n for n in names if n not in settings_of(a.scene)]
    if unknown:
        print(f"--settings {' '.join(unknown)}: not a setting of the {a.scene} study "
              f"({', '.join(settings_of(a.scene))})", file=sys.stderr)
        sys.exit(2)
    if not a.report:
        stop = speed_error.stop_time(a.until)
        for seed in a.seeds:
            for name in names:
                if stop and _dt.datetime.now() > stop:
                    print(f"--until {a.until}: not starting {name} seed {seed}", flush=True)
                    continue
                engine = settings_of(a.scene)[name][0]
                speed_error.launch(engine, scene_of(name, seed, a.scene), f"{a.scene} {name}", a.out,
                                   log=lambda m: print(m, flush=True))
    make_report(a.seeds, a.scene, a.out)
    print(open(report_path(a.scene)).read())


if __name__ == "__main__":
    main()
