"""Speed against error of a YADE deposition, knob by knob, with LAMMPS side by side.

What it measures (SI units, wall times in s of one process on this 2-core machine, shared):
every point is a deposition of the *bench scene* -- the reference scene
(``experiments/scenes/reference.toml``) cut sideways to a 300 x 300 um periodic box with the
same particles per floor area (576 particles, 4 groups of 144 every 12 ms, the same insertion
volume, PSD, material and stopping rule), so that the bed is as high as the reference's --
with ONE knob changed from the scene's default (``points``), or the knobs inside the budget
together (``combined``).  The *converged reference* is the same scene with dt = 0.05 T_R and
KE* < 1e-5 (twice the steps per simulated second and a stricter settled state); its
seed-to-seed spread is the statistical floor of every error.  For each run: wall time to the
settled bed, the time from the scene file to the analysed bed, steps, particle-steps/s, and
the bed's bulk packing fraction, mean coordination number (geometric, gap 0), bed height
(``analysis.measure``) and the RMS distance of g(r) (r/d_mean in [0.5, 3]) from the
reference's mean g(r); for YADE points also the pair restitution error the time step gives
(``pair_restitution_error``).  LAMMPS (``yadelib.lammps.deposit``, granular_tsuji, the
project's input) runs the default bench scene in the same benchmark run, and the full-size
reference scene (``reference.toml``: the LAMMPS reference set-up) and the fast settings at full
size, against YADE on every combined point at full size.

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

from analysis.statistics import seed_statistics  # noqa: E402
from yadelib import contact, laws, provenance  # noqa: E402
from yadelib.laws import viscoelastic  # noqa: E402
from yadelib.config import load_scene  # noqa: E402
from analysis import pages  # noqa: E402
from yadelib.fileio import atomic_write  # noqa: E402

PY = "/usr/bin/python3"
REFERENCE = os.path.join(ROOT, "experiments", "scenes", "reference.toml")
REFERENCE_FAST = os.path.join(ROOT, "experiments", "scenes", "reference_fast.toml")
CACHE = os.path.join(ROOT, "results", "bench", "speed_error")
REPORT = os.path.join(ROOT, "reports", "speed_error")
SEEDS = (1, 2, 3, 4, 5)
PHI_BUDGET, Z_BUDGET = 0.005, 0.1
PAIR_E_LIMIT = 0.05  # largest |pair restitution error| (worst phase) a chosen default may give up

# the bench scene: the reference cut to 300 x 300 um, same particles per floor area and the
# reference's insertion volume (850-1350 um)
BENCH = {"box.length_x": 300e-6, "box.length_y": 300e-6, "insertion.target_value": 576,
         "insertion.group_size": 144, "name": "bench"}
REF_NAME = "reference"
E_SCENE = 1.7e6  # Pa, PA12_soft in reference.toml


def rayleigh_fixed(fraction, youngs_factor=1.0):
    """Overrides for dt = fraction x T_R exactly (rule 'fixed'; T_R of E x youngs_factor): the
    'rayleigh' rule caps dt at the dashpot's restitution limit (0.134 T_R here), which would make
    0.2 and 0.4 identical."""
    scene = bench_scene(1).with_overrides({"materials.PA12_soft.youngs_modulus": youngs_factor * E_SCENE})
    return {"time_step.rule": "fixed", "time_step.value": fraction * contact.scene_rayleigh_time(scene)}


def contact_time_fixed(divisor, youngs_factor=1.0):
    """Overrides for the viscoelastic law with dt = t_c / divisor exactly (rule 'fixed'; t_c of
    E x youngs_factor, ``laws.viscoelastic.contact_time``): the 'contact_time' rule caps dt at the
    restitution limit (about t_c/60 here)."""
    over = {"contact.law": "viscoelastic", "materials.PA12_soft.youngs_modulus": youngs_factor * E_SCENE}
    t_c = viscoelastic.contact_time(bench_scene(1).with_overrides({**over, "time_step.rule": "contact_time"}))
    return {**over, "time_step.rule": "fixed", "time_step.value": t_c / divisor}


# name -> (knob, label, overrides, threads).  One knob changed from the default per point.
def points():
    E = E_SCENE
    return {
        REF_NAME: ("reference", "converged: dt 0.05 T_R, KE* 1e-5", {**rayleigh_fixed(0.05), "stopping.ke_threshold": 1e-5}, 1),
        "default": ("default", "default (dt 0.1 T_R, E 1.7 MPa, KE* 1e-4)", {}, 1),
        "dt0.05": ("dt", "dt 0.05 T_R", rayleigh_fixed(0.05), 1),
        "dt0.2": ("dt", "dt 0.2 T_R", rayleigh_fixed(0.2), 1),
        "dt0.4": ("dt", "dt 0.4 T_R", rayleigh_fixed(0.4), 1),
        "E0.1": ("E", "E x 0.1 (170 kPa)", {"materials.PA12_soft.youngs_modulus": 0.1 * E}, 1),
        "E0.3": ("E", "E x 0.3 (510 kPa)", {"materials.PA12_soft.youngs_modulus": 0.3 * E}, 1),
        "E0.01": ("E", "E x 0.01 (17 kPa)", {"materials.PA12_soft.youngs_modulus": 0.01 * E}, 1),
        # stiffer than the scene (PA12's real E is 1.7 GPa: the scene is real/1000): does the
        # reference's softness itself move the bed?  (sqrt(10) x the default's steps)
        "E10": ("E", "E x 10 (17 MPa, real/100)", {"materials.PA12_soft.youngs_modulus": 10 * E}, 1),
        "E100": ("E", "E x 100 (170 MPa, real/10)", {"materials.PA12_soft.youngs_modulus": 100 * E}, 1),
        "ke1e-3": ("KE", "KE* < 1e-3", {"stopping.ke_threshold": 1e-3}, 1),
        "ke1e-5": ("KE", "KE* < 1e-5", {"stopping.ke_threshold": 1e-5}, 1),
        "ke1e-6": ("KE", "KE* < 1e-6", {"stopping.ke_threshold": 1e-6}, 1),
        # surface_gap 0 with interval auto never finished: the group just landed *is* the surface,
        # so it never 'leaves' a volume whose bottom is the surface (config now refuses it); a gap
        # of two mean diameters lets a group count as gone as soon as it has landed
        "follow": ("insertion", "follow surface (gap 100 um), interval auto",
                   {"insertion.follow_surface": True, "insertion.interval": "auto", "insertion.surface_gap": 100e-6}, 1),
        "visc": ("law", "viscoelastic (dt t_c/50)", {"contact.law": "viscoelastic", "time_step.rule": "contact_time",
                                                    "time_step.fraction": 0.02}, 1),
        "visc_tc10": ("law", "viscoelastic, dt t_c/10", contact_time_fixed(10), 1),
        "threads2": ("threads", "2 threads", {"checks.threads": 2}, 2),
        "group72": ("groups", "groups of 72 every 6 ms", {"insertion.group_size": 72, "insertion.interval": 0.006}, 1),
        # not a scene field: the collider's verletDist (contact.verlet_distance: min(0.2 r_min, 0.05 d_max)), set on the built
        # scene by run_one (env BENCH_VERLET_FACTOR); cached under its own name
        "verlet0.5": ("verlet", "collider verletDist 0.5 r_min", {}, 1),
        "verlet0.05": ("verlet", "collider verletDist 0.05 r_min", {}, 1),
    }


VERLET = {"verlet0.5": 0.5, "verlet0.05": 0.05}


def combined():
    """name -> (label, overrides of the reference scene, threads): the knobs inside the budget
    together.  Each runs on the bench scene (its error) and at full size (``full_`` + name)."""
    ke = {"stopping.ke_threshold": 1e-3}
    hm = {"materials.PA12_soft.youngs_modulus": 0.3 * E_SCENE, **rayleigh_fixed(0.4, 0.3), **ke}
    hm01 = {"materials.PA12_soft.youngs_modulus": 0.1 * E_SCENE, **rayleigh_fixed(0.4, 0.1), **ke}
    return {
        "fast": ("Hertz-Mindlin, E x 0.3, dt 0.4 T_R, KE* 1e-3", hm, 1),
        "fast_threads2": ("as fast, 2 threads", {**hm, "checks.threads": 2}, 2),
        "fast_dt0.6": ("Hertz-Mindlin, E x 0.3, dt 0.6 T_R, KE* 1e-3", {**hm, **rayleigh_fixed(0.6, 0.3)}, 1),
        "fast_dt0.6_threads2": ("as fast_dt0.6, 2 threads", {**hm, **rayleigh_fixed(0.6, 0.3), "checks.threads": 2}, 2),
        "fast_E0.1": ("Hertz-Mindlin, E x 0.1, dt 0.4 T_R, KE* 1e-3", hm01, 1),
        "fast_E0.1_threads2": ("as fast_E0.1, 2 threads", {**hm01, "checks.threads": 2}, 2),
        "fast_E0.1_dt0.6": ("Hertz-Mindlin, E x 0.1, dt 0.6 T_R, KE* 1e-3", {**hm01, **rayleigh_fixed(0.6, 0.1)}, 1),
        "fast_visc": ("viscoelastic, E x 0.3, dt t_c/10, KE* 1e-3", {**contact_time_fixed(10, 0.3), **ke}, 1),
        "fast_visc_tc6": ("viscoelastic, E x 0.3, dt t_c/6, KE* 1e-3", {**contact_time_fixed(6, 0.3), **ke}, 1),
    }


# the order runs are started in: every point once (seed 1), LAMMPS beside the default
ORDER = [REF_NAME, "default", "E0.1", "E0.01", "dt0.4", "dt0.2", "ke1e-3", "follow", "visc", "visc_tc10", "group72",
         "ke1e-5", "dt0.05", "threads2", "E0.3", "verlet0.5", "verlet0.05", "E10", "ke1e-6", "E100"]
# points of the later seeds (the reference's seeds give the floor)
ORDER_SEED2 = [REF_NAME, "default", "E0.3", "E0.1", "E0.01", "dt0.4", "dt0.2", "ke1e-3", "ke1e-5", "follow", "visc",
               "visc_tc10", "group72", "dt0.05", "threads2", "verlet0.5", "verlet0.05", "E10", "ke1e-6"]
ORDER_SEED3 = [REF_NAME, "default", "E10"]
# seeds 4 and 5: the reference (its mean and floor), the stiffer scene (how far the reference's
# own softness is from a 10x stiffer bed) and the combined candidates nearest the budget
ORDER_SEED45 = [REF_NAME, "E10"]
MORE_SEEDS = ("fast", "fast_dt0.6", "fast_E0.1")


def bench_scene(seed):
    return load_scene(REFERENCE).with_overrides({**BENCH, "seed": seed})


def point_scene(name, seed):
    if name in combined():
        return bench_scene(seed).with_overrides(combined()[name][1])
    _, _, over, threads = points()[name]
    return bench_scene(seed).with_overrides(over)


def full_scene(name):
    """The full-size reference scene (seed 1) with a combined point's overrides."""
    return load_scene(REFERENCE).with_overrides(combined()[name][1])


def pair_restitution_error(scene):
    """(worst low, worst high) relative error of the pair restitution at the scene's time step:
    two of the smallest spheres meeting at ``contact.reference_speed`` (the fall from the middle
    of the insertion volume), over the contact-start phases (``laws.leapfrog_restitution``,
    which reproduces YADE's impacts to 1e-6).  The figure a coarse dt gives up."""
    comp, mat, r_min, _ = min(contact.extreme_particles(scene), key=lambda t: t[2])
    e, dt, v = mat.restitution, laws.scene_time_step(scene), contact.reference_speed(scene)
    law = laws.of(scene)
    E_eff = contact.effective_modulus(mat.youngs_modulus, mat.poisson_ratio, mat.youngs_modulus, mat.poisson_ratio)
    h = dt / law.impact_time_unit(scene, contact.sphere_mass(r_min, mat.density) / 2, r_min / 2, E_eff, v)
    err = laws.leapfrog_restitution(law, e, h) / e - 1.0
    return float(err.min()), float(err.max())


def run_values(scene) -> dict:
    """The values a scene runs with (its fidelity preset applied), as plain data, without its name."""
    import dataclasses

    from yadelib.config import Fidelity, scene_to_dict

    d = scene_to_dict(dataclasses.replace(scene, fidelity=Fidelity()))
    d.pop("name", None)
    d["materials"] = {k: {x: y for x, y in m.items() if x != "source"} for k, m in d["materials"].items()}
    return d


def close(a, b, rtol=1e-3) -> bool:
    """Plain data equal but for numbers within ``rtol`` (the fast preset computes E and dt from the
    scene: 0.3002 where the sweep's point has 0.3)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(close(a[k], b[k], rtol) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(close(x, y, rtol) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, (int, float)) and not isinstance(b, bool):
        return math.isclose(a, b, rel_tol=rtol)
    return a == b


def matching_combined(path=REFERENCE_FAST):
    """The combined point that ``path`` (reference_fast.toml) runs as, but for its name (numbers
    within 0.1 %), or None."""
    want = run_values(load_scene(path))
    for name in combined():
        if close(run_values(full_scene(name)), want):
            return name
    return None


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


def run_one(engine, scene_path, out_json, label):
    """Run one deposition (``engine`` yade|lammps) of the scene saved at scene_path; write JSON."""
    from yadelib.config import load_scene as _load

    scene = _load(scene_path)
    t0 = time.time()
    cpu0 = sum(os.times()[:4])
    rec = {"engine": engine, "label": label, "scene_identity": scene.identity(), "seed": scene.seed,
           "n_target": None, "host_load_start": os.getloadavg()[0]}
    folder = out_json[:-5]
    if engine == "yade":
        from yadelib.deposition import Deposition, UnstableRun

        dep = Deposition(scene, folder, progress=False)
        factor = os.environ.get("BENCH_VERLET_FACTOR")
        if factor:
            r_min = min(contact.extreme_particles(scene), key=lambda t: t[2])[2]
            dep.engine.O.engines[1].verletDist = float(factor) * r_min
            rec["verlet_dist_m"] = dep.engine.O.engines[1].verletDist
        try:
            bed = dep.run()
        except UnstableRun as exc:
            rec.update(status="unstable", message=str(exc)[:500], process_time_s=time.time() - t0)
            atomic_write(out_json, json.dumps(rec))
            return
    else:
        from yadelib import lammps

        bed = lammps.deposit(scene, folder, pair="granular_tsuji")
        bed.save(os.path.join(folder, "bed.npz"))  # as YADE's Deposition does: the bed can be measured again
    p = bed.provenance  # yadelib.provenance: one schema, one particle-steps, for both engines
    rec.update({k: p[k] for k in ("steps", "wall_time_s", "cpu_time_s", "simulated_time_s", "dt_s", "particle_steps",
                                  "threads")})
    rec.update(status=bed.status, n_particles=int(bed.n), host_load_end=os.getloadavg()[0])
    rec["particle_steps_per_s"] = provenance.particle_steps_per_s(p)
    a0 = time.time()
    rec.update(bed_numbers(bed))
    # process_time_s: from the scene file to the analysed bed (engine import and set-up, the
    # deposition, analysis.measure) -- "time to a settled, analysed bed"; process_cpu_time_s the
    # same in CPU time of this process and its children (lmp), the figure a shared machine keeps
    cpu = os.times()
    rec.update(analysis_time_s=time.time() - a0, process_time_s=time.time() - t0,
               process_cpu_time_s=cpu.user + cpu.system + cpu.children_user + cpu.children_system - cpu0)
    atomic_write(out_json, json.dumps(rec))


def until_clock(text):
    """argparse type of the studies' ``--until``: "HH:MM", a time of day, returned as given."""
    try:
        hh, mm = map(int, text.split(":"))
        _dt.time(hh, mm)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: must be HH:MM, a time of day (00:00 to 23:59)") from None
    return text


def stop_time(until):
    """Today at ``until`` ("HH:MM", checked by ``until_clock``), after which a study starts no new
    run; None without one."""
    if not until:
        return None
    hh, mm = map(int, until.split(":"))
    return _dt.datetime.now().replace(hour=hh, minute=mm, second=0)


def launch(engine, scene, label, out, log=print, name=None):
    """Run one point in a subprocess unless its JSON exists; returns the record."""
    from yadelib.config import save_scene

    path = cache_path(engine, scene, out, name)
    if os.path.exists(path):
        return json.load(open(path))
    os.makedirs(out, exist_ok=True)
    scene_path = path[:-5] + ".toml"
    save_scene(scene, scene_path)
    env = dict(os.environ)  # the scene's checks.threads sets YADE's threads (yadelib.threads)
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
    """(engine, name, seed, scene, label, threads) in the order they are started: seed 1 of
    every point (LAMMPS after the default), the combined points and the full-size runs, then
    the later seeds."""
    pts, comb = points(), combined()
    out = []

    def bench(names, s):
        for name in names:
            knob, label, over, threads = pts[name]
            out.append(("yade", name, s, point_scene(name, s), label, threads))
            if name == "default":
                out.append(("lammps", "lammps", s, bench_scene(s), "LAMMPS granular_tsuji, default", 1))

    def comb_bench(s, names):
        for name in names:
            label, over, threads = comb[name]
            out.append(("yade", name, s, point_scene(name, s), label, threads))

    lists = {1: ORDER, 2: ORDER_SEED2, 3: ORDER_SEED3}
    for k, s in enumerate(seeds):
        bench(lists.get(k + 1, ORDER_SEED45), s)
        comb_bench(s, list(comb) if k < 3 else MORE_SEEDS)
        if k == 0:
            # full size (seed 1): LAMMPS on reference.toml (the reference set-up) and on the
            # fast settings; YADE on every combined point
            out.append(("lammps", "full_lammps", 1, load_scene(REFERENCE), "full size: reference.toml, LAMMPS", 1))
            for name, (label, over, threads) in comb.items():
                if threads == 1 and full_scene(name).contact.law == "hertz_mindlin":
                    out.append(("lammps", "full_lammps_" + name, 1, full_scene(name), f"full size: LAMMPS, {label}", 1))
            for name, (label, over, threads) in comb.items():
                out.append(("yade", "full_" + name, 1, full_scene(name), "full size: " + label, threads))
    return out


def knob_of(name, engine):
    if name in points():
        return points()[name][0]
    if name in combined():
        return "combined"
    return "lammps" if engine == "lammps" and not name.startswith("full") else "full"


def collect(out=CACHE, seeds=SEEDS):
    recs = []
    for engine, name, s, scene, label, threads in jobs(seeds):
        path = cache_path(engine, scene, out, name)
        if os.path.exists(path):
            r = json.load(open(path))
            r.update(name=name, seed=s, knob=knob_of(name, engine), label=label)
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
        floor[key] = seed_statistics(vals).sd
    rows = []
    names = ([REF_NAME] + [n for n in ORDER if n != REF_NAME] + ["lammps"] + list(combined())
             + ["full_lammps"] + ["full_lammps_" + n for n in combined()] + ["full_" + n for n in combined()])
    for name in names:
        rs = [r for r in recs if r["name"] == name]
        if not rs:
            continue
        good = [r for r in rs if ok(r)]
        row = {"name": name, "label": rs[0]["label"], "knob": rs[0]["knob"], "engine": rs[0]["engine"],
               "seeds": [r["seed"] for r in good], "status": ",".join(sorted({r["status"] for r in rs})),
               "message": "; ".join(r.get("message", "")[:200] for r in rs if not ok(r))}
        if good:
            for k in ("wall_time_s", "cpu_time_s", "process_time_s", "particle_steps", "steps", "particle_steps_per_s", "simulated_time_s", "dt_s", "n_particles"):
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
        pages.write_png(os.path.join(report, f"pareto_{short}.png"), fig, dpi=80, tight=False)
    # the summary table
    t = ["| point | knob | seeds | status | wall [s] | CPU [s] | steps | M particle-steps | particle-steps/s | pair e error [%] "
         "| phi | dphi | Z | dZ | h [um] | dh [um] | g dist | in budget |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        if row["engine"] == "yade" and (row["name"] in points() or row["name"] in combined()):
            lo, hi = pair_restitution_error(point_scene(row["name"], 1))
            e_err = f"{100 * lo:+.1f}..{100 * hi:+.1f}"
        else:
            e_err = "-"
        t.append("| " + " | ".join([
            f"{row['name']} ({row['label']})", row["knob"], ",".join(map(str, row["seeds"])), row["status"],
            fmt(row.get("wall_time_s"), ".1f"), fmt(row.get("cpu_time_s"), ".1f"), fmt(row.get("steps"), ".0f"),
            fmt(row.get("particle_steps", float("nan")) / 1e6, ".0f"), fmt(row.get("particle_steps_per_s"), ".3g"),
            e_err,
            fmt(row.get("packing_fraction"), ".4f"), fmt(row.get("err_packing_fraction"), "+.4f"),
            fmt(row.get("coordination_number"), ".3f"), fmt(row.get("err_coordination_number"), "+.3f"),
            fmt(row.get("bed_height", float("nan")) * 1e6, ".1f"), fmt(row.get("err_bed_height", float("nan")) * 1e6, "+.1f"),
            fmt(row.get("g_distance"), ".3f"), {True: "yes", False: "no", None: "-"}[row.get("within_budget")]]) + " |")
    table = "\n".join(t)
    atomic_write(os.path.join(report, "table.md"), table + "\n")
    atomic_write(os.path.join(report, "summary.json"), json.dumps({"floor": floor, "rows": rows}, indent=1))
    return floor, rows, table


def model_of(name):
    """A 2-thread point runs the same model as its 1-thread twin (threads change only the
    summation order, i.e. the realisation): they share one budget decision."""
    return name[:-len("_threads2")] if name.endswith("_threads2") else name


def pooled_errors(rows, name, floor=None):
    """Errors over every settled run of ``name``'s model (the point and its 2-thread twin), each
    run weighted alike: dict with dphi, dZ, runs, within (inside the budget) and, given the
    reference's seed s.d. ``floor`` as the spread of one run, se_phi / se_Z (standard error of
    the difference, sd sqrt(1/runs + 1/reference runs)) and robust (inside by more than one
    standard error: the budget is not decided by the noise)."""
    by = {r["name"]: r for r in rows}
    parts = [by[n] for n in (model_of(name), model_of(name) + "_threads2") if n in by and by[n].get("seeds")]
    n = sum(len(r["seeds"]) for r in parts)
    out = {"dphi": float("nan"), "dZ": float("nan"), "runs": n, "within": None, "robust": None,
           "se_phi": float("nan"), "se_Z": float("nan")}
    if not n:
        return out
    out["dphi"] = sum(len(r["seeds"]) * r["err_packing_fraction"] for r in parts) / n
    out["dZ"] = sum(len(r["seeds"]) * r["err_coordination_number"] for r in parts) / n
    out["within"] = abs(out["dphi"]) <= PHI_BUDGET and abs(out["dZ"]) <= Z_BUDGET
    n_ref = len(by.get(REF_NAME, {}).get("seeds", []))
    if floor and n_ref:
        k = math.sqrt(1.0 / n + 1.0 / n_ref)
        out["se_phi"], out["se_Z"] = floor["packing_fraction"] * k, floor["coordination_number"] * k
        out["robust"] = (abs(out["dphi"]) + out["se_phi"] <= PHI_BUDGET and abs(out["dZ"]) + out["se_Z"] <= Z_BUDGET)
    return out


def key_figures(rows, floor=None):
    """Fastest YADE point inside the budget and the YADE/LAMMPS ratios (from the summary rows)."""
    by = {r["name"]: r for r in rows}
    has = lambda n, k="wall_time_s": n in by and math.isfinite(by[n].get(k, float("nan")))  # noqa: E731
    cand = [r for r in rows if r.get("within_budget") and r["engine"] == "yade" and r["name"] != REF_NAME
            and "wall_time_s" in r]
    out = {"fastest_in_budget": min(cand, key=lambda r: r["wall_time_s"]) if cand else None,
           "cheapest_in_budget_particle_steps": min(cand, key=lambda r: r["particle_steps"]) if cand else None}
    if has("lammps") and has("default"):
        lmp, dflt = by["lammps"], by["default"]
        out["default_over_lammps_wall"] = dflt["wall_time_s"] / lmp["wall_time_s"]
        out["lammps_over_default_particle_steps_per_s"] = lmp["particle_steps_per_s"] / dflt["particle_steps_per_s"]
        if out["fastest_in_budget"]:
            out["fastest_over_lammps_wall"] = out["fastest_in_budget"]["wall_time_s"] / lmp["wall_time_s"]
        if has("lammps", "cpu_time_s") and has("default", "cpu_time_s"):
            out["default_over_lammps_cpu"] = dflt["cpu_time_s"] / lmp["cpu_time_s"]
    # full size: every YADE combined point against LAMMPS on reference.toml and on the fast settings
    out["full"] = {}
    for name in combined():
        f = "full_" + name
        if not has(f):
            continue
        pe = pooled_errors(rows, name, floor)
        lo, hi = pair_restitution_error(point_scene(name, 1))
        d = {"wall_time_s": by[f]["wall_time_s"], "process_time_s": by[f].get("process_time_s", float("nan")),
             "in_budget_on_bench": pe["within"], "robust_in_budget": pe["robust"], "bench_runs": pe["runs"],
             "bench_dphi": pe["dphi"], "bench_dZ": pe["dZ"], "se_phi": pe["se_phi"], "se_Z": pe["se_Z"],
             "pair_restitution_error": [lo, hi], "threads": combined()[name][2]}
        for lname, key in (("full_lammps", "full_lammps"), ("full_lammps_" + model_of(name), "same_settings")):
            if has(lname):
                d[f"over_{key}_wall"] = by[f]["wall_time_s"] / by[lname]["wall_time_s"]
                if has(f, "process_time_s") and has(lname, "process_time_s"):
                    d[f"over_{key}_analysed"] = by[f]["process_time_s"] / by[lname]["process_time_s"]
                if has(f, "cpu_time_s") and has(lname, "cpu_time_s"):
                    d[f"over_{key}_cpu"] = by[f]["cpu_time_s"] / by[lname]["cpu_time_s"]
        out["full"][name] = d

    def fastest(ok):
        good = [n for n, d in out["full"].items() if ok(d) and "over_full_lammps_wall" in d]
        if not good:
            return None
        best = min(good, key=lambda n: out["full"][n]["wall_time_s"])
        return {"name": best, **out["full"][best]}

    out["fastest_full_in_budget"] = fastest(lambda d: d["in_budget_on_bench"])
    # the rule reference_fast.toml is chosen by: inside the budget by more than one standard
    # error, one thread (batch runs share the cores), and pair restitution within +-5 %
    out["chosen"] = fastest(lambda d: d["robust_in_budget"] and d["threads"] == 1
                            and max(abs(x) for x in d["pair_restitution_error"]) <= PAIR_E_LIMIT)
    return out


def write_index(out=CACHE, report=REPORT, seeds=SEEDS):
    """reports/speed_error/index.md: set-up, table, figures, key figures, scaling, conclusions."""
    res = make_report(out, report, seeds)
    if not res:
        return None
    floor, rows, table = res
    kf = key_figures(rows, floor)
    recs = collect(out, seeds)
    loads = [r[k] for r in recs for k in ("host_load_start", "host_load_end") if k in r]
    missing = []
    for engine, name, s_, scene, label, threads in jobs(seeds):
        if not os.path.exists(cache_path(engine, scene, out, name)):
            missing.append(f"{name} seed {s_}")
    by = {r["name"]: r for r in rows}
    L = ["# Speed against error of the deposition", "",
         "Made by `benchmarks/speed_error.py` (sweep, LAMMPS side by side, this page), `benchmarks/scaling.py` "
         "(scaling table) and `benchmarks/step_cost.py` (where a YADE step goes); the numbers below are copied "
         "from `table.md`, `runs.csv`, `summary.json`, `scaling.md` and `step_cost.md`, written by those scripts; "
         "the sections from 'What was swept' on (`conclusions.md`) are written by hand from them.", "",
         "## Set-up", "",
         "* **Bench scene**: `experiments/scenes/reference.toml` cut sideways to a 300 x 300 um periodic box with the "
         "same particles per floor area: 576 particles in 4 groups of 144 every 12 ms (the reference: 1600 in 8 x 200), "
         "the same insertion volume (850-1350 um), PSD, PA12_soft (E = 1.7 MPa), e = 0.8, mu = 0.5, Hertz-Mindlin, "
         "dt = 0.1 T_R, KE* < 1e-4.",
         "* **Converged reference**: the bench scene with dt = 0.05 T_R and KE* < 1e-5 (E is not stiffened: "
         "E = 1.7 GPa needs 30x more steps), seeds " +
         ", ".join(map(str, by.get(REF_NAME, {}).get("seeds", []))) + ". "
         "Errors are (mean over a point's seeds) - (mean over the reference's seeds); the *floor* is the sample "
         "s.d. of the reference seeds: " + ", ".join(f"{k} {fmt(v, '.3g')}" for k, v in floor.items() if k != "g_distance") + ".",
         "* Observables (`analysis.measure`): bulk packing fraction phi (window 3 mean diameters from floor and "
         "surface), mean coordination number Z (geometric contacts, gap 0), bed height (height map), and the RMS "
         "distance of g(r) from the reference seeds' mean g(r) over r/d_mean in [0.5, 3].",
         "* Budget: |dphi| <= 0.005 and |dZ| <= 0.1.",
         f"* Machine: 2 cores; every run is one process started after the last one ended (1 thread unless the "
         f"point says 2); load average at the start/end of the runs {min(loads):.1f}-{max(loads):.1f} (1 = one core "
         "busy, i.e. the benchmark alone).  `runs.csv` has every run's wall and CPU time." if loads else "",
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
                    ("default_over_lammps_cpu", "YADE default / LAMMPS CPU time (bench scene)")):
        if k in kf:
            L.append(f"* {text}: **{kf[k]:.2f}**")
    L += ["", "Full size (1600 particles, seed 1, one run after the other in this benchmark run): wall time to a "
          "settled bed over LAMMPS' on `reference.toml` (the LAMMPS reference set-up) and over LAMMPS' on the "
          "same fast settings.  The budget is decided on the bench scene over every run of the model: the point's "
          "seeds and those of its 2-thread twin (the same model; threads change only the summation order, "
          "i.e. the realisation).", "",
          "| YADE point | bench runs (1 + 2 threads) | dphi +- s.e. | dZ +- s.e. | inside the budget (by > 1 s.e.) | pair e error [%] | deposition wall [s] | to analysed bed [s] | / LAMMPS reference (wall) "
          "| / LAMMPS reference (to analysed bed) | / LAMMPS reference (CPU) | / LAMMPS same settings (wall) |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, d in kf.get("full", {}).items():
        yn = {True: "yes", False: "no", None: "-"}
        lo, hi = d["pair_restitution_error"]
        L.append(f"| full_{name} ({combined()[name][0]}) | {d['bench_runs']} | {fmt(d['bench_dphi'], '+.4f')} +- "
                 f"{fmt(d['se_phi'], '.4f')} | {fmt(d['bench_dZ'], '+.3f')} +- {fmt(d['se_Z'], '.3f')} "
                 f"| {yn[d['in_budget_on_bench']]} ({yn[d['robust_in_budget']]}) | {100 * lo:+.1f}..{100 * hi:+.1f} "
                 f"| {d['wall_time_s']:.1f} | {fmt(d.get('process_time_s'), '.1f')} | {fmt(d.get('over_full_lammps_wall'), '.2f')} "
                 f"| {fmt(d.get('over_full_lammps_analysed'), '.2f')} "
                 f"| {fmt(d.get('over_full_lammps_cpu'), '.2f')} | {fmt(d.get('over_same_settings_wall'), '.2f')} |")
    if kf.get("fastest_full_in_budget"):
        f = kf["fastest_full_in_budget"]
        L += ["", f"Fastest full-size setting inside the budget (by its mean): full_{f['name']} "
              f"({combined()[f['name']][0]}), {f['wall_time_s']:.1f} s wall, {f['over_full_lammps_wall']:.2f} x "
              "LAMMPS' reference time."]
    if kf.get("chosen"):
        f = kf["chosen"]
        L += ["", f"**Chosen for `reference_fast.toml`** (inside the budget by more than one standard error, one "
              f"thread, pair restitution within +-{100 * PAIR_E_LIMIT:.0f} %): **full_{f['name']}** "
              f"({combined()[f['name']][0]}), {f['wall_time_s']:.1f} s wall, **{f['over_full_lammps_wall']:.2f} x** "
              f"LAMMPS' reference time ({f.get('over_full_lammps_analysed', float('nan')):.2f} x to the analysed bed)."]
    stiff = by.get("E10")
    if kf.get("chosen") and stiff and stiff.get("seeds"):
        f = kf["chosen"]
        L += ["", f"Against the 10x stiffer scene (row E10, E = real/100, {len(stiff['seeds'])} seeds) instead of the "
              f"converged reference, the chosen point's errors would be dphi {f['bench_dphi'] - stiff['err_packing_fraction']:+.4f}, "
              f"dZ {f['bench_dZ'] - stiff['err_coordination_number']:+.3f}: the reference's own softness (real/1000) "
              f"is dphi {-stiff['err_packing_fraction']:+.4f}, dZ {-stiff['err_coordination_number']:+.3f} from that stiffer bed."]
    match = matching_combined() if os.path.exists(REFERENCE_FAST) else None
    L += ["", f"`experiments/scenes/reference_fast.toml` is the point **{match}** (checked by this script)." if match
          else "`experiments/scenes/reference_fast.toml` is none of the combined points (checked by this script).", ""]
    for n in ["full_lammps"] + ["full_lammps_" + c for c in combined()] + ["full_" + c for c in combined()]:
        if n in by and "wall_time_s" in by[n]:
            r = by[n]
            L.append(f"* {n} ({r['label']}): {r['wall_time_s']:.1f} s wall, {r['steps']:.0f} steps, "
                     f"{r['particle_steps_per_s']:.3g} particle-steps/s, phi {r['packing_fraction']:.4f}, "
                     f"Z {r['coordination_number']:.3f}, bed height {r['bed_height'] * 1e6:.0f} um")
    L += ["", "## Scaling (cost per particle-step against N; `benchmarks/scaling.py`)", ""]
    sc = os.path.join(report, "scaling.md")
    L.append(open(sc).read() if os.path.exists(sc) else "(not run)")
    if os.path.exists(os.path.join(report, "scaling.png")):
        L += ["", "![scaling](scaling.png)"]
    L += ["", "## Where a YADE step goes (`benchmarks/step_cost.py`)", ""]
    st = os.path.join(report, "step_cost.md")
    L.append(open(st).read().split("\n", 2)[2] if os.path.exists(st) else "(not run)")
    groups = {}
    for row in rows:
        groups.setdefault(len(row.get("seeds", [])), []).append(row["name"])
    L += ["", "## Not run", "", ", ".join(missing) if missing else "(everything in the job list ran)", "",
          "Settled seeds per point: " + "; ".join(f"{k if k else 'none (unstable)'}: {', '.join(v)}" for k, v in sorted(groups.items())) + ".", ""]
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
    ap.add_argument("--until", type=until_clock, default=None, help="HH:MM: start no new run after this time")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    ap.add_argument("--only", nargs="+", default=None, help="point names to run")
    a = ap.parse_args()
    if a.run_one:
        run_one(*a.run_one)
        return
    if not a.report:
        stop = stop_time(a.until)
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
            launch(engine, scene, label, a.out, log=lambda m: print(m, flush=True), name=name)
    kf = write_index(a.out, seeds=a.seeds)
    print(json.dumps(kf, indent=1, default=str))


if __name__ == "__main__":
    main()
