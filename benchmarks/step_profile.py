"""Where a YADE particle-step of the fast reference scene goes, and what the engine options save.

Measurements on states of the fast reference run itself (``experiments/scenes/reference_fast.toml``,
seed 1, one thread), not on a bed tiled at rest (``benchmarks/step_cost.py``):

* ``--states``: the deposition run once (``yadelib.deposition.Deposition``) and its simulation
  saved (``O.save``) when the simulated time first passes each of ``STATES`` [s]: 0.05 (1000
  spheres, the 5th group falling), 0.09 (1600, the last group falling), 0.10 (1600, landing and
  settling).  Files ``results/bench/step_profile/state_<t>.yade.gz``; a rerun keeps them.
* ``--options STATE``: engine options against the suite's engines, timed in one process: each
  block loads the state (``O.loadTmp``), applies one variant's Python line, runs ``--warm``
  steps (the collider adapts), then ``--steps`` timed steps (CPU, ``time.process_time``).  The
  variants run in turn, the order rotated and reversed between rounds, so that the shared
  machine's load enters every variant alike; each variant's figure is the median over rounds of
  its ratio to the base block of the same round.  The first variant is the base, the second a
  control that is the base again (its ratio shows the noise).  The positions and velocities
  after the block are hashed: a variant with the base's hash ran the same trajectory bit for bit.
* ``--callgrind STATE``: valgrind's callgrind counting the instructions (``--cache-sim``: and the
  simulated L1 data-cache misses) of ``--steps`` steps of the state, inside
  ``Scene::moveToNextTimeStep`` only (not the load, not Python), per function (bare addresses
  resolved to the nearest exported symbol of YADE's libraries), grouped by engine and functor:
  instructions per particle-step and per interaction (contacts and the pairs whose bounds merely
  overlap).  Deterministic, so the load of the machine does not enter it; ``--ns`` (CPU per
  particle-step measured apart) turns the shares into ns, on the assumption that every group
  runs at the same instructions per cycle (the misses column says where that is doubtful).
  ``--variant NAME`` applies one of ``VARIANTS`` after the load: its instructions against
  the base's, without the noise of timing.
* ``--lammps SCENE`` (a scene file, not a state): the suite's LAMMPS input of the scene
  (``yadelib.lammps``) run with LAMMPS' timing summary of each ``run`` on: its split into
  Pair, Neigh, Comm, Modify, ..., ns per particle-step and per neighbour pair of its half list.

    nice -n 10 /usr/bin/python3 benchmarks/step_profile.py --states
    nice -n 10 /usr/bin/python3 benchmarks/step_profile.py --options 0.09 --rounds 7 --steps 800
    nice -n 10 /usr/bin/python3 benchmarks/step_profile.py --callgrind 0.09 --steps 101
    nice -n 10 /usr/bin/python3 benchmarks/step_profile.py --callgrind 0.1 --steps 101 --cache-sim
    nice -n 10 /usr/bin/python3 benchmarks/step_profile.py --callgrind 0.09 --steps 101 --variant "collider verletDist x 2"
    nice -n 10 /usr/bin/python3 benchmarks/step_profile.py --lammps experiments/scenes/validation/reference_bench.toml

Prints markdown tables and writes ``results/bench/step_profile/*.json``; the report is
``reports/speed_error/step_profile.md``.  Nothing here is a test: CPU figures move with the
machine's load (that page says how much); the instruction counts do not.
"""
from __future__ import annotations

import argparse
import bisect
import hashlib
import json
import os
import re
import statistics
import struct
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

PY = "/usr/bin/python3"
OUT = os.path.join(ROOT, "results", "bench", "step_profile")
SCENE = os.path.join(ROOT, "experiments", "scenes", "reference_fast.toml")
STATES = (0.05, 0.09, 0.10)
YADE_LIB = "/usr/lib/x86_64-linux-gnu/yade-double"

# name -> Python line run after the load (O, the collider is O.engines[1], the loop O.engines[2])
VARIANTS = {
    "base (the suite's engines)": "pass",
    "control (the base again)": "pass",
    "periodic cell: homoDeform 0 (velGrad is 0)": "O.cell.homoDeform = 0",
    "collider verletDist x 2": "O.engines[1].verletDist *= 2",
    "collider verletDist x 4": "O.engines[1].verletDist *= 4",
    "collider verletDist x 0.5": "O.engines[1].verletDist *= 0.5",
    "collider targetInterv -1 (full sweep for every body)": "O.engines[1].targetInterv = -1",
    "collider targetInterv 300": "O.engines[1].targetInterv = 300",
    "InteractionLoop loopOnSortedInteractions": "O.engines[2].loopOnSortedInteractions = True",
}


def state_path(t):
    return os.path.join(OUT, f"state_{t:.3f}.yade.gz")


def make_states():
    """Run the fast reference deposition and save its simulation at each of STATES."""
    todo = [t for t in STATES if not os.path.exists(state_path(t))]
    if not todo:
        return
    from yadelib import threads
    from yadelib.config import load_scene

    scene = load_scene(SCENE)
    threads.set_before_import(scene)
    import yadelib.deposition as deposition

    os.makedirs(OUT, exist_ok=True)
    dep = deposition.Deposition(scene, None, progress=False)
    O = dep.engine.O
    advance = dep.advance

    def advance_and_save(steps):
        advance(steps)
        while todo and O.time >= todo[0]:
            tmp = state_path(todo[0]).replace(".yade.gz", f".{os.getpid()}.tmp.yade.gz")
            O.save(tmp)  # then renamed: no half-written state
            os.replace(tmp, state_path(todo[0]))
            print(f"saved t = {O.time:.4f} s (step {O.iter}, {len(dep.ys.sphere_ids)} spheres): {state_path(todo[0])}", flush=True)
            todo.pop(0)

    dep.advance = advance_and_save
    dep.run()


def _yade():
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from yadelib import engine

    return engine.O


def _hash(O):
    h = hashlib.sha1()
    for b in O.bodies:
        p, v = b.state.pos, b.state.vel
        h.update(struct.pack("6d", p[0], p[1], p[2], v[0], v[1], v[2]))
    return h.hexdigest()[:12]


def options(t, names, rounds, warm, steps):
    O = _yade()
    O.load(state_path(t))
    O.saveTmp("step_profile")
    times = {n: [] for n in names}
    info = {}
    for r in range(rounds):
        k = r % len(names)
        order = names[k:] + names[:k]
        if (r // len(names)) % 2:
            order = order[::-1]
        for name in order:
            O.loadTmp("step_profile")
            exec(VARIANTS[name], {"O": O})
            O.run(warm, True)
            runs0 = O.engines[1].numAction
            t0 = time.process_time()
            O.run(steps, True)
            cpu = time.process_time() - t0
            n = sum(1 for b in O.bodies if b.shape.__class__.__name__ == "Sphere")
            times[name].append(cpu / (steps * n))
            info[name] = {"spheres": n, "interactions": len(O.interactions),
                          "contacts": sum(1 for i in O.interactions if i.isReal),
                          "collider_runs": O.engines[1].numAction - runs0, "hash": _hash(O)}
    base = names[0]
    rows = []
    for name in names:
        ratios = [a / b for a, b in zip(times[name], times[base])]
        rows.append({"variant": name, "line": VARIANTS[name], "s_per_particle_step": statistics.median(times[name]),
                     "ratio_median": statistics.median(ratios), "ratio_min": min(ratios), "ratio_max": max(ratios),
                     "same_trajectory": info[name]["hash"] == info[base]["hash"], **info[name]})
    return {"state_time_s": t, "rounds": rounds, "warm": warm, "steps": steps, "load": os.getloadavg()[0], "rows": rows}


def options_table(res):
    lines = [f"State t = {res['state_time_s']} s, {res['rounds']} rounds of {res['warm']} + {res['steps']} steps, "
             f"load {res['load']:.1f} at the end.", "",
             "| variant | CPU per particle-step [ns], median | ratio to base, median (min-max) | interactions | contacts "
             "| collider runs | same trajectory as base |", "|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        lines.append(f"| {r['variant']} (`{r['line']}`) | {r['s_per_particle_step'] * 1e9:.0f} | {r['ratio_median']:.3f} "
                     f"({r['ratio_min']:.2f}-{r['ratio_max']:.2f}) | {r['interactions']} | {r['contacts']} | "
                     f"{r['collider_runs']} | {'yes' if r['same_trajectory'] else 'no'} |")
    return lines


# --------------------------------------------------------------------------- callgrind

GROUPS = [
    ("InteractionLoop itself: walking the interactions, body look-up, dispatch", ["InteractionLoop::action"]),
    ("Ig2_Sphere_Sphere_ScGeom::go (distance test of every interaction; contact geometry)", ["Ig2_Sphere_Sphere_ScGeom"]),
    ("Ig2_Box_Sphere_ScGeom::go (floor)", ["Ig2_Box_Sphere"]),
    ("ScGeom::precompute, rotate, getIncidentVel (contact kinematics)", ["ScGeom::"]),
    ("Law2_ScGeom_MindlinPhys_Mindlin::go (Hertz-Mindlin forces)", ["Law2_ScGeom_MindlinPhys_Mindlin"]),
    ("libm: pow (in the law), sincos (in the rotation)", ["libm", "e_pow", "_pow", "sincos", "s_sin"]),
    ("Ip2_FrictMat_FrictMat_MindlinPhys::go (new contacts)", ["Ip2_FrictMat_FrictMat_MindlinPhys"]),
    ("ForceContainer (addForce, addTorque, ensureSize, sync; omp_get_thread_num)", ["ForceContainer", "libgomp"]),
    ("NewtonIntegrator", ["NewtonIntegrator"]),
    ("collider (InsertionSortCollider, bounds, interaction container)",
     ["InsertionSortCollider", "BoundDispatcher", "Bo1_", "InteractionContainer", "Aabb"]),
    ("Eigen helpers not inlined (callers mixed)", ["Eigen::"]),
    ("Body::byId, BodyContainer, shared_ptr counts", ["Body::byId", "BodyContainer", "sp_counted", "boost::detail"]),
]


def _symbols(dso, cache={}):
    if dso not in cache:
        path = os.path.join(YADE_LIB, dso)
        if not dso.startswith("lib") or not os.path.exists(path):
            cache[dso] = None
        else:
            out = subprocess.run(["nm", "-D", "--defined-only", "-C", path], capture_output=True, text=True).stdout
            rows = sorted((int(f[0], 16), " ".join(f[2:])) for f in (l.split() for l in out.splitlines())
                          if len(f) >= 3 and f[1] in "tTwW")
            cache[dso] = ([a for a, _ in rows], [s for _, s in rows])
    return cache[dso]


def parse_callgrind(data, cache_sim=False):
    """({group: [instructions, L1 data misses]}, (program instructions, misses)) of a callgrind file."""
    ann = subprocess.run(["callgrind_annotate", "--threshold=100"] + (["--show=Ir,D1mr,D1mw"] if cache_sim else []) + [data],
                         capture_output=True, text=True).stdout
    totals = {g: [0, 0] for g, _ in GROUPS}
    totals["other"] = [0, 0]
    program = None
    for line in ann.splitlines():
        col = r"([\d,]+|\.)(?: \([\s\d.]+%\))?\s+"
        mm = re.match(r"\s*" + col * (3 if cache_sim else 1) + r"(.*)", line)
        if not mm or mm.group(1) == ".":
            continue
        num = [int(x.replace(",", "")) if x != "." else 0 for x in mm.groups()[:-1]]
        ir, misses = num[0], sum(num[1:])
        what = mm.groups()[-1]
        if what.startswith("PROGRAM TOTALS"):
            program = (ir, misses)
            continue
        lib = re.search(r"\[(.*)\]\s*$", what)
        fn = what
        addr = re.search(r"\?\?\?:0x([0-9a-f]+)", what)
        if addr and lib:
            table = _symbols(os.path.basename(lib.group(1)))
            if table:
                k = bisect.bisect_right(table[0], int(addr.group(1), 16)) - 1
                fn = (table[1][k] if k >= 0 else fn) + f" [{os.path.basename(lib.group(1))}]"
        for g, keys in GROUPS:
            if any(x in fn for x in keys):
                totals[g][0] += ir
                totals[g][1] += misses
                break
        else:
            totals["other"][0] += ir
            totals["other"][1] += misses
    return totals, program


def callgrind_stem(t, cache_sim=False, variant=None) -> str:
    """The path, without its extension, of a callgrind run's files in OUT (.out: valgrind's data,
    .json: the parsed result): by state time, cache simulation and variant."""
    tag = "" if variant is None else "_" + re.sub(r"[^a-zA-Z0-9]+", "_", variant).strip("_")
    return os.path.join(OUT, f"callgrind_{t:.3f}{'_cache' if cache_sim else ''}{tag}")


def callgrind(t, steps, cache_sim=False, variant=None):
    """Instructions (and with ``cache_sim`` the simulated L1 data-cache misses) of ``steps`` steps of a state,
    per function, from valgrind's callgrind collecting inside ``Scene::moveToNextTimeStep`` only
    (the load of the state and Python are not counted; the first step after the load, with the
    collider's full sort, is).  Deterministic: the load of the machine does not enter it.
    ``variant``: a name of VARIANTS, whose line is run after the load (an option's instructions
    against the base's, without the noise of timing)."""
    os.makedirs(OUT, exist_ok=True)
    data = callgrind_stem(t, cache_sim, variant) + ".out"
    line = VARIANTS[variant] if variant is not None else "pass"
    # YADE alone, not yadelib: yadelib's laws import scipy, whose scipy.stats fails to start under valgrind
    child = ("import sys; sys.path.insert(0, %r); import yade; from yade.wrapper import Omega; O = Omega(); O.load(%r); %s; "
             "c0 = O.engines[1].numAction; O.run(%d, True); n = sum(1 for b in O.bodies if b.shape.__class__.__name__ == 'Sphere'); "
             "print('STEPS', n, len(O.interactions), sum(1 for i in O.interactions if i.isReal), O.engines[1].numAction - c0)"
             % (YADE_LIB + "/py", state_path(t), line, steps))
    cmd = ["valgrind", "--tool=callgrind", "--toggle-collect=yade::Scene::moveToNextTimeStep()",
           f"--callgrind-out-file={data}"] + (["--cache-sim=yes"] if cache_sim else []) + [PY, "-c", child]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    m = re.search(r"STEPS (\d+) (\d+) (\d+) (\d+)", proc.stdout)
    if not m:
        raise RuntimeError(f"callgrind run failed: {proc.stderr[-800:]}")
    n, ni, nr, collider_runs = (int(x) for x in m.groups())
    totals, program = parse_callgrind(data, cache_sim)
    total_ir = program[0]
    steps_collected = steps  # moveToNextTimeStep runs once per step
    rows = [{"group": g, "instructions_share": v[0] / total_ir, "instructions_per_particle_step": v[0] / (steps_collected * n),
             "instructions_per_interaction": v[0] / (steps_collected * ni),
             "l1_data_misses_per_particle_step": v[1] / (steps_collected * n) if cache_sim else None}
            for g, v in totals.items()]
    return {"state_time_s": t, "variant": variant, "steps": steps, "spheres": n, "interactions": ni, "contacts": nr, "collider_runs": collider_runs,
            "instructions_per_particle_step": total_ir / (steps_collected * n),
            "l1_data_misses_per_particle_step": program[1] / (steps_collected * n) if cache_sim else None,
            "rows": rows}


def callgrind_table(res, ns_per_particle_step=None):
    """Markdown; with ``ns_per_particle_step`` (CPU measured apart) each group's ns, taking the
    instructions' shares as the time's (they differ where cache misses differ: the misses column)."""
    cache = res["l1_data_misses_per_particle_step"] is not None
    lines = [f"State t = {res['state_time_s']} s{', variant ' + repr(res['variant']) if res.get('variant') else ''}: {res['spheres']} spheres, {res['interactions']} interactions "
             f"({res['interactions'] / res['spheres']:.2f} per sphere), of them {res['contacts']} contacts "
             f"({res['contacts'] / res['spheres']:.2f} per sphere); {res['steps']} steps, {res['collider_runs']} collider runs; "
             f"{res['instructions_per_particle_step']:.0f} instructions per particle-step"
             + (f", {res['l1_data_misses_per_particle_step']:.1f} L1 data misses (simulated 32 KiB L1d)" if cache else "") + ".", "",
             "| where | share of the instructions | instructions per particle-step | instructions per interaction |"
             + (" ns per particle-step |" if ns_per_particle_step else "") + (" L1 data misses per particle-step |" if cache else ""),
             "|---|---|---|---|" + ("---|" if ns_per_particle_step else "") + ("---|" if cache else "")]
    for r in res["rows"]:
        lines.append(f"| {r['group']} | {r['instructions_share']:.1%} | {r['instructions_per_particle_step']:.0f} | "
                     f"{r['instructions_per_interaction']:.0f} |"
                     + (f" {r['instructions_share'] * ns_per_particle_step:.0f} |" if ns_per_particle_step else "")
                     + (f" {r['l1_data_misses_per_particle_step']:.2f} |" if cache else ""))
    return lines


def lammps_profile(scene_path):
    """The suite's LAMMPS input of ``scene_path`` (``yadelib.lammps``, its pair style) run with each
    ``run``'s timing summary on (``post yes``): LAMMPS' own split of the loop time (Pair, Neigh,
    Comm, Modify, Output, Other; wall time, so its shares are taken), the neighbour pairs of its
    half list at the end of each run, and so ns per particle-step per section and ns per pair."""
    from yadelib import lammps
    from yadelib.config import load_scene

    scene = load_scene(scene_path)
    setup = lammps.lammps_setup(scene, "granular_tsuji", None)
    folder = os.path.join(OUT, f"lammps_{scene.name}")
    script = lammps.input_script(setup).replace(" post no", " post yes")
    result = lammps.run_input(setup, folder, script)
    log = result["log"]
    sections, pair_steps, particle_steps, steps = {}, 0.0, 0.0, 0
    for run in re.split(r"(?=Loop time of )", log)[1:]:
        m = re.match(r"Loop time of ([\d.e+-]+) on \d+ procs for (\d+) steps with (\d+) atoms", run)
        if not m:
            continue
        n_steps, atoms = int(m.group(2)), int(m.group(3))
        steps += n_steps
        particle_steps += n_steps * atoms
        for name, avg in re.findall(r"^(Pair|Neigh|Comm|Output|Modify|Other)\s*\|\s*[\d.e+-]*\s*\|\s*([\d.e+-]+)", run, re.M):
            sections[name] = sections.get(name, 0.0) + float(avg)
        nb = re.search(r"Total # of neighbors = (\d+)", run)
        if nb:
            pair_steps += n_steps * int(nb.group(1))
    loop = sum(sections.values())
    cpu = result["cpu_time_s"]
    rows = [{"section": k, "share": v / loop, "ns_per_particle_step": v / loop * cpu / particle_steps * 1e9} for k, v in sections.items()]
    return {"scene": scene.name, "steps": steps, "particle_steps": particle_steps, "cpu_s": cpu,
            "ns_per_particle_step": cpu / particle_steps * 1e9, "neighbour_pairs_per_atom": pair_steps / particle_steps,
            "pair_ns_per_neighbour_pair": sections.get("Pair", 0.0) / loop * cpu / pair_steps * 1e9 if pair_steps else None,
            "load": os.getloadavg()[0], "rows": rows}


def lammps_table(res):
    lines = [f"LAMMPS on `{res['scene']}`: {res['steps']} steps, {res['particle_steps']:.3g} particle-steps, "
             f"{res['cpu_s']:.1f} s CPU of lmp (whole run: insertion and settling), {res['ns_per_particle_step']:.0f} ns per "
             f"particle-step; {res['neighbour_pairs_per_atom']:.2f} neighbour pairs per atom (half list, cut-off + skin), "
             f"Pair {res['pair_ns_per_neighbour_pair']:.0f} ns per pair; load {res['load']:.1f}.", "",
             "| section | share of the loop | ns per particle-step |", "|---|---|---|"]
    for r in res["rows"]:
        lines.append(f"| {r['section']} | {r['share']:.1%} | {r['ns_per_particle_step']:.0f} |")
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--states", action="store_true")
    ap.add_argument("--options", type=float, metavar="T", help="state time [s], one of %s" % (STATES,))
    ap.add_argument("--variants", nargs="+", default=None, help="names of VARIANTS (default all; base and control first)")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--warm", type=int, default=300)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--callgrind", type=float, metavar="T", help="state time [s]: instructions per function (valgrind)")
    ap.add_argument("--cache-sim", action="store_true", help="with --callgrind: simulate the caches too")
    ap.add_argument("--variant", default=None, help="with --callgrind: one name of VARIANTS, run after the load")
    ap.add_argument("--ns", type=float, default=None, help="with --callgrind: CPU ns per particle-step measured apart")
    ap.add_argument("--lammps", metavar="SCENE", help="a scene file: LAMMPS' own timing of its deposition")
    a = ap.parse_args()
    for t in (a.options, a.callgrind):
        if t is not None and t not in STATES:
            print(f"state time must be one of {STATES}, got {t}", file=sys.stderr)
            sys.exit(2)
    names = list(VARIANTS)
    if a.variants:
        unknown = [v for v in a.variants if v not in VARIANTS]
        if unknown:
            print(f"--variants: unknown {unknown}; known: {list(VARIANTS)}", file=sys.stderr)
            sys.exit(2)
        names = names[:2] + [v for v in a.variants if v not in names[:2]]
    if a.states or a.options is not None or a.callgrind is not None:
        make_states()
    if a.options is not None:
        res = options(a.options, names, a.rounds, a.warm, a.steps)
        with open(os.path.join(OUT, f"options_{a.options:.3f}.json"), "w") as f:
            json.dump(res, f, indent=1)
        print("\n".join(options_table(res)))
    if a.callgrind is not None:
        if a.variant is not None and a.variant not in VARIANTS:
            print(f"--variant: unknown {a.variant!r}; known: {list(VARIANTS)}", file=sys.stderr)
            sys.exit(2)
        res = callgrind(a.callgrind, a.steps, a.cache_sim, a.variant)
        with open(callgrind_stem(a.callgrind, a.cache_sim, a.variant) + ".json", "w") as f:
            json.dump(res, f, indent=1)
        print("\n".join(callgrind_table(res, a.ns)))
    if a.lammps:
        res = lammps_profile(a.lammps)
        with open(os.path.join(OUT, f"lammps_{res['scene']}.json"), "w") as f:
            json.dump(res, f, indent=1)
        print("\n".join(lammps_table(res)))


if __name__ == "__main__":
    main()
