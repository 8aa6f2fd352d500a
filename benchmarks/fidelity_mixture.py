"""Which setting moves a wide mixture's bed: the time step or the KE* stop (issue 19, the fallback scene).

The fast preset falls back to the reference settings on the PA12/glass mixture of size ratio 3
(``experiments/scenes/validation/bimodal.toml``: its impact overlap as written, 4.5 % of d_min,
is above the calibrated 3.7 %), and those settings were themselves off against the converged
run (Δφ -0.007 over 3 seeds, ``reports/fidelity/validation.md``).  This benchmark separates the
two knobs the converged run changes (Δt 0.1 -> 0.05 T_R, KE* 1e-4 -> 1e-5), and runs the mixture
at the preset's other settings without softening (``fidelity.stiffness_factor = 1``, Δt = f T_R,
KE* 1e-3) to find the largest Δt inside the budget (|Δφ| <= 0.005, |ΔZ| <= 0.1).

Every run is ``benchmarks/speed_error.py``'s (one subprocess each, one thread) and shares the
cache of ``benchmarks/fidelity_validation.py`` (a run is keyed by its scene's identity, so the
reference and converged runs of one serve both).  φ and Z are measured at the validation's
margin (``fidelity_validation.remeasure``); differences are taken seed by seed against the
converged run.

    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/fidelity_mixture.py --seeds 1 2 3
    /usr/bin/python3 benchmarks/fidelity_mixture.py --report   # the page from the cache only

Writes ``reports/fidelity/mixture.md``.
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
from yadelib.fileio import atomic_write  # noqa: E402

REPORT = os.path.join(ROOT, "reports", "fidelity", "mixture.md")
SCENE = "bimodal"


def unsoftened_fast(fraction):
    """The fast preset without softening, at Δt = ``fraction`` x T_R (KE* 1e-3: the preset's)."""
    return {"fidelity.preset": "fast", "fidelity.stiffness_factor": 1.0, "fidelity.time_step_fraction": fraction}


SETTINGS = {
    # name: (scene overrides, what it is)
    "converged": (fv.CONVERGED, "Δt 0.05 T_R, KE* 1e-5 (what the errors are against)"),
    "reference": ({}, "Δt 0.1 T_R, KE* 1e-4 (the scene as written; what the fast preset falls back to)"),
    "reference_ke1e-5": ({"stopping.ke_threshold": 1e-5}, "Δt 0.1 T_R, KE* 1e-5: the converged stop alone"),
    "dt0.05_ke1e-4": ({"time_step.fraction": 0.05}, "Δt 0.05 T_R, KE* 1e-4: the converged Δt alone"),
    "fast_dt0.2": (unsoftened_fast(0.2), "E x 1, Δt 0.2 T_R, KE* 1e-3"),
    "fast_dt0.3": (unsoftened_fast(0.3), "E x 1, Δt 0.3 T_R, KE* 1e-3"),
    "fast_dt0.4": (unsoftened_fast(0.4), "E x 1, Δt 0.4 T_R, KE* 1e-3"),
    "fast_dt0.6": (unsoftened_fast(0.6), "E x 1, Δt 0.6 T_R, KE* 1e-3 (the preset's Δt, not softened)"),
}


def scene_of(name, seed, scene=SCENE):
    base = fv.scene_of(scene, "reference", seed)
    over = SETTINGS[name][0]
    return base.with_overrides(dict(over)) if over else base


def collect(seeds, out=fv.CACHE, scene=SCENE):
    """{(setting, seed): record} of the finished runs, φ and Z at the validation's margin."""
    recs = {}
    for name in SETTINGS:
        for seed in seeds:
            path = speed_error.cache_path("yade", scene_of(name, seed, scene), out)
            if not os.path.exists(path):
                continue
            r = json.load(open(path))
            if r.get("status") == "settled":
                fv.remeasure(r, path[:-5])
            recs[(name, seed)] = r
    return recs


def _pm(st, spec):
    if st is None or st.n == 0:
        return "–"
    return f"{st.mean:+{spec}} ± {st.sd:{spec}} ({st.n})" if st.n > 1 else f"{st.mean:+{spec}} (1)"


def table(recs, seeds):
    ok = {k: r for k, r in recs.items() if r.get("status") == "settled"}
    conv = {s: ok.get(("converged", s)) for s in seeds}
    rows = ["| setting | what | φ | Z | Δφ vs converged | ΔZ vs converged | inside the budget | CPU [s] | particle-steps |",
            "|---|---|---|---|---|---|---|---|---|"]
    for name, (_, what) in SETTINGS.items():
        mine = [ok[(name, s)] for s in seeds if (name, s) in ok]
        if not mine:
            missing = [s for s in seeds if (name, s) not in recs]
            failed = [f"seed {s}: {recs[(name, s)].get('status')}" for s in seeds if (name, s) in recs and (name, s) not in ok]
            rows.append(f"| `{name}` | {what} | not run ({', '.join(map(str, missing))}) {'; '.join(failed)} | | | | | | |")
            continue
        phi = seed_statistics([r["packing_fraction"] for r in mine])
        z = seed_statistics([r["coordination_number"] for r in mine])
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
        failed = [s for s in seeds if (name, s) in recs and (name, s) not in ok]
        rows.append(f"| `{name}` | {what} | {phi.mean:.4f} ± {phi.sd:.4f} ({phi.n}) | {z.mean:.3f} ± {z.sd:.3f} ({z.n}) | "
                    f"{'' if name == 'converged' else _pm(dphi, '.4f')} | {'' if name == 'converged' else _pm(dz, '.3f')} | "
                    f"{inside}{' (failed: seeds ' + ', '.join(map(str, failed)) + ')' if failed else ''} | {cpu:.1f} | {steps:.3g} |")
    return rows


def per_run(recs, seeds):
    rows = ["| setting | seed | status | φ | Z | spheres in window | CPU [s] | particle-steps | Δt [s] |", "|---|---|---|---|---|---|---|---|---|"]
    for name in SETTINGS:
        for s in seeds:
            r = recs.get((name, s))
            if r is None:
                continue
            fid = r.get("fidelity_used") or {}
            rows.append(f"| `{name}` | {s} | {r.get('status')} | {r.get('packing_fraction', float('nan')):.4f} | "
                        f"{r.get('coordination_number', float('nan')):.3f} | {r.get('n_bulk', '')} | "
                        f"{r.get('cpu_time_s', float('nan')):.1f} | {r.get('particle_steps', float('nan')):.3g} | "
                        f"{fid.get('time_step_s', r.get('dt_s', float('nan'))):.4g} |")
    return rows


def make_report(seeds, out=fv.CACHE, report=REPORT, scene=SCENE):
    recs = collect(seeds, out, scene)
    s1 = scene_of("reference", seeds[0], scene)
    lines = [f"# The wide mixture: time step against KE* stop (`{scene}`)", "",
             f"Scene `experiments/scenes/validation/{scene}.toml`; the fast preset falls back on it "
             f"({fidelity.fallback_reason(s1).split(' (')[0]}). YADE runs, one thread each; φ and Z at the "
             f"validation's margin ({fv.MARGIN_DIAMETERS:g} d_mean); differences seed by seed against `converged`, "
             f"mean ± s.d. (seeds); budget |Δφ| ≤ {fv.PHI_BUDGET}, |ΔZ| ≤ {fv.Z_BUDGET}. \"inside\": |mean| + s.d. "
             "within both; \"in the mean\": |mean| within both, not |mean| + s.d.", "",
             "    OMP_NUM_THREADS=1 nice -n 10 /usr/bin/python3 benchmarks/fidelity_mixture.py --seeds "
             + " ".join(map(str, seeds)), ""]
    lines += table(recs, seeds) + ["", "## Every run", ""] + per_run(recs, seeds) + [""]
    marker = "<!-- hand-written below -->"
    old = open(report).read() if os.path.exists(report) else ""
    if marker in old:
        lines += [marker + old.split(marker, 1)[1].rstrip("\n")]
    atomic_write(report, "\n".join(lines) + "\n")
    return recs


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    ap.add_argument("--out", default=fv.CACHE)
    ap.add_argument("--report", action="store_true", help="only write the page from the cache")
    ap.add_argument("--until", default=None, help="HH:MM: start no new run after this time")
    a = ap.parse_args()
    if not a.report:
        stop = None
        if a.until:
            hh, mm = map(int, a.until.split(":"))
            stop = _dt.datetime.now().replace(hour=hh, minute=mm, second=0)
        for seed in a.seeds:
            for name in a.settings:
                if stop and _dt.datetime.now() > stop:
                    print(f"--until {a.until}: not starting {name} seed {seed}", flush=True)
                    continue
                speed_error.launch("yade", scene_of(name, seed), f"{SCENE} {name}", a.out,
                                   log=lambda m: print(m, flush=True))
    make_report(a.seeds, a.out)
    print(open(REPORT).read())


if __name__ == "__main__":
    main()
