"""Cost of a step on MPI ranks: YADE on yade.mpy and LAMMPS under mpirun, against one process.

What it measures, one point per (engine, ranks, N), each in its own (MPI) job:

* a settled bed (``--bed``, default: tests/scenes/small.toml deposited by YADE on one rank into
  ``results/bench/distributed/base``) tiled kx x ky sideways (periodic in x, y, so every tile
  is as settled as the original), continued from rest for a fixed number of steps after a
  warm-up of ``WARMUP`` steps that is not timed;
* YADE, 1 rank: ``O.run(n, True)``; N ranks: ``mpy.mpirun(n)`` on the ranks of
  ``mpirun -np N`` (``yadelib.ranks.mpirun_command``), the particles in the lateral slabs of
  ``yadelib.distributed.slab_owners`` on ranks 1 ... N-1 (rank 0, mpy's master, holds the floor),
  no merge inside the timed steps; the master's wall time of the timed ``mpirun``;
* LAMMPS: ``benchmarks/scaling.run_lammps`` (the project's input, the tiled bed read in,
  ``processors`` of ``checks.ranks``); LAMMPS' "Loop time".

Reported: wall time, steps/s, particle-steps/s and s per particle-step; results in
``results/bench/distributed/*.json`` (a rerun skips done points), the table in
``reports/scale/distributed.md`` and the rows in ``reports/scale/scaling.json`` (with the serial
rows of ``reports/speed_error/scaling.md``, marked by source).  Timings are of a shared 2-core
machine (the load average at start is kept); 3 ranks on 2 cores are oversubscribed.  Run:

    nice -n 10 /usr/bin/python3 benchmarks/distributed.py [--tiles 4x4 8x8] [--ranks 1 2 3]
    nice -n 10 /usr/bin/python3 benchmarks/distributed.py --depositions [--seeds 1 2 3] [--ranks 1 2 3]

``--depositions``: whole depositions (timed insertion, settling, the KE* stop) by
``experiments/deposit.py --set checks.ranks=N`` (YADE, tests/scenes/mpi_tiny.toml) and
``experiments/lammps_deposit.py --ranks N`` (LAMMPS, tests/scenes/small.toml), per seed: status,
phi, Z, wall time and particle-steps/s, mean +- s.d. over the seeds in
``reports/scale/depositions.md`` (beds in ``results/bench/distributed/beds/``).
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import re
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)

import numpy as np  # noqa: E402

from yadelib.fileio import atomic_write  # noqa: E402

PY = "/usr/bin/python3"
OUT = os.path.join(ROOT, "results", "bench", "distributed")
REPORT = os.path.join(ROOT, "reports", "scale")
BASE_SCENE = os.path.join(ROOT, "tests", "scenes", "small.toml")
PARTICLE_STEPS = 2.0e6  # per timed run: steps = max(100, PARTICLE_STEPS / N)
WARMUP = 20


def base_bed():
    """The settled bed that is tiled: small.toml deposited by YADE on one rank (made once)."""
    path = os.path.join(OUT, "base", "bed.npz")
    if not os.path.exists(path):
        subprocess.run([PY, os.path.join(ROOT, "experiments", "deposit.py"), "--scene", BASE_SCENE,
                        "--out", os.path.dirname(path)], check=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    return path


def tiled(bed_path, kx, ky, n_ranks=1):
    """(scene, positions, radii, material names) of the bed tiled kx x ky, on ``n_ranks`` ranks."""
    from yadelib.bed import Bed
    from yadelib.config import scene_from_dict

    bed = Bed.load(bed_path).wrapped()
    scene = scene_from_dict(bed.scene)
    Lx, Ly = scene.box.length_x, scene.box.length_y
    shifts = [(i * Lx, j * Ly, 0.0) for i in range(kx) for j in range(ky)]
    pos = np.concatenate([bed.positions + s for s in shifts])
    rad = np.tile(bed.radii, kx * ky)
    names = [bed.material_names[k] for k in np.tile(bed.material_ids, kx * ky)]
    scene = scene.with_overrides({"box.length_x": kx * Lx, "box.length_y": ky * Ly,
                                  "insertion.target_value": len(rad), "insertion.group_size": len(rad),
                                  "name": f"distributed_{kx}x{ky}", "checks.ranks": n_ranks})
    return scene, pos, rad, names


def run_yade(bed_path, kx, ky, n_ranks):
    """One YADE point; with n_ranks > 1 this runs on every rank of the MPI job."""
    scene, pos, rad, names = tiled(bed_path, kx, ky, n_ranks)
    from yadelib import engine

    ys = engine.YadeScene(scene)
    O = engine.O
    n = int(max(100, PARTICLE_STEPS / len(rad)))
    if n_ranks == 1:
        ys.add_spheres(pos, rad, names)
        O.run(WARMUP, True)
        t0 = time.perf_counter()
        O.run(n, True)
        return {"steps": n, "wall_time_s": time.perf_counter() - t0, "n_particles": len(rad), "dt_s": O.dt}
    from yadelib.distributed import _mpy, slab_owners

    mpy = _mpy()
    if mpy.rank == 0:
        ids = ys.add_spheres(pos, rad, names)
        owners = slab_owners(pos[:, :2], n_ranks - 1, (scene.box.length_x, scene.box.length_y), True)
        for bid, k in zip(ids, owners):
            O.bodies[bid].subdomain = int(k)
    mpy.mpirun(WARMUP)
    mpy.comm.barrier()
    t0 = time.perf_counter()
    mpy.mpirun(n)
    wall = time.perf_counter() - t0
    walls = mpy.comm.gather(wall, root=0)
    if mpy.rank != 0:
        return None
    return {"steps": n, "wall_time_s": max(walls), "n_particles": len(rad), "dt_s": O.dt,
            "rank_wall_times_s": walls}


def run_lammps(bed_path, kx, ky, n_ranks, folder):
    import scaling

    original = scaling.tiled
    scaling.tiled = lambda _bed, a, b, threads=1: tiled(bed_path, a, b, n_ranks)
    try:
        return scaling.run_lammps(bed_path, kx, ky, n_ranks, folder)
    finally:
        scaling.tiled = original


def point(engine, kx, ky, n_ranks, bed_path):
    from yadelib import ranks

    path = os.path.join(OUT, f"{engine}-{kx}x{ky}-r{n_ranks}.json")
    if os.path.exists(path):
        return json.load(open(path))
    os.makedirs(OUT, exist_ok=True)
    load = os.getloadavg()[0]
    cmd = [PY, os.path.abspath(__file__), "--one", engine, str(kx), str(ky), str(n_ranks), bed_path]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    if engine == "yade" and n_ranks > 1:
        cmd, env = ranks.mpirun_command(n_ranks) + cmd, ranks.mpi_environment(env)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        print(f"{engine} {kx}x{ky} r{n_ranks} failed: {proc.stdout[-600:]} {proc.stderr[-1500:]}", flush=True)
        return None
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    rec = json.loads(lines[-1])
    rec.update(engine=engine, tiles=[kx, ky], ranks=n_ranks, threads=1, load_at_start=load,
               job_wall_time_s=time.perf_counter() - t0, command=" ".join(cmd[cmd.index(PY):]))
    rec["particle_steps_per_s"] = rec["n_particles"] * rec["steps"] / rec["wall_time_s"]
    rec["s_per_particle_step"] = 1.0 / rec["particle_steps_per_s"]
    atomic_write(path, json.dumps(rec))
    print(f"{engine} N={rec['n_particles']} r{n_ranks}: {rec['particle_steps_per_s']:.3g} particle-steps/s "
          f"(load {load:.2f})", flush=True)
    return rec


SERIAL_SOURCE = "reports/speed_error/scaling.md (benchmarks/scaling.py)"


def serial_rows():
    """The rows of reports/speed_error/scaling.md: 'threads' there is OpenMP threads for YADE and
    mpirun processes for LAMMPS."""
    rows = []
    with open(os.path.join(ROOT, "reports", "speed_error", "scaling.md")) as fh:
        for line in fh:
            m = re.match(r"\| (yade|lammps) \| (\d) \| (\d+) \| \d+ \| [\d.]+ \| [\d.]+ \| \S+ \| (\S+) \|", line)
            if m:
                engine, t, n, s = m.group(1), int(m.group(2)), int(m.group(3)), float(m.group(4))
                rows.append({"engine": engine, "threads": t if engine == "yade" else 1,
                             "ranks": t if engine == "lammps" else 1, "n_particles": n,
                             "seconds_per_particle_step": s, "source": SERIAL_SOURCE})
    return rows


def table():
    recs = [json.load(open(p)) for p in sorted(glob.glob(os.path.join(OUT, "*-*x*-r*.json")))]
    recs.sort(key=lambda r: (r["engine"], r["n_particles"], r["ranks"]))
    by = {(r["engine"], r["n_particles"], r["ranks"]): r for r in recs}
    t = ["| engine | ranks | N | steps | wall [s] | steps/s | particle-steps/s | s per particle-step | "
         "speed-up vs 1 rank | load at start |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in recs:
        one = by.get((r["engine"], r["n_particles"], 1))
        su = f"{one['s_per_particle_step'] / r['s_per_particle_step']:.2f}" if one else "-"
        t.append(f"| {r['engine']} | {r['ranks']} | {r['n_particles']} | {r['steps']} | {r['wall_time_s']:.2f} | "
                 f"{r['steps'] / r['wall_time_s']:.1f} | {r['particle_steps_per_s']:.3g} | {r['s_per_particle_step']:.3g} | "
                 f"{su} | {r['load_at_start']:.2f} |")
    text = "\n".join(t) + "\n"
    os.makedirs(REPORT, exist_ok=True)
    atomic_write(os.path.join(REPORT, "distributed.md"), text)
    rows = [{"engine": r["engine"], "threads": r["threads"], "ranks": r["ranks"], "n_particles": r["n_particles"],
             "seconds_per_particle_step": r["s_per_particle_step"], "source": "benchmarks/distributed.py (fixed steps, "
             "tiled small.toml bed)"} for r in recs]
    extra_path = os.path.join(OUT, "depositions.json")  # end-to-end runs, benchmarks/distributed.py --depositions
    if os.path.exists(extra_path):
        rows += json.load(open(extra_path))
    import scale_rows  # rows other benchmarks put there (benchmarks/scale_rows.py) are kept

    own = {SERIAL_SOURCE} | {r["source"] for r in rows}
    others = [r for r in scale_rows.rows() if r.get("source") not in own and not r.get("source", "").startswith("benchmarks/distributed.py")]
    atomic_write(os.path.join(REPORT, "scaling.json"), json.dumps(serial_rows() + rows + others, indent=1) + "\n")
    return text


DEPOSITION_SCENES = {"yade": os.path.join(ROOT, "tests", "scenes", "mpi_tiny.toml"),
                     "yade_walled": os.path.join(ROOT, "tests", "scenes", "mpi_tiny.toml"),
                     "lammps": os.path.join(ROOT, "tests", "scenes", "small.toml")}
EXTRA_SETS = {"yade_walled": ['box.kind="walled"']}  # a periodic YADE scene runs on at most 2 ranks


def deposition(engine, n_ranks, seed):
    """One whole deposition (insertion, settling, the KE* stop) by the suite's commands, on
    ``n_ranks`` ranks; returns its record (made once, results/bench/distributed/beds/)."""
    from analysis.measure import measure
    from yadelib.bed import Bed

    folder = os.path.join(OUT, "beds", f"{engine}-r{n_ranks}-s{seed}")
    bed_path = os.path.join(folder, "bed.npz")
    scene = DEPOSITION_SCENES[engine]
    if engine.startswith("yade"):
        cmd = [PY, os.path.join(ROOT, "experiments", "deposit.py"), "--scene", scene, "--out", folder,
               "--set", f"seed={seed}", "--set", f"checks.ranks={n_ranks}"]
        for extra in EXTRA_SETS.get(engine, ()):
            cmd += ["--set", extra]
    else:
        cmd = [PY, os.path.join(ROOT, "experiments", "lammps_deposit.py"), "--scene", scene, "--out", folder,
               "--seed", str(seed), "--ranks", str(n_ranks)]
    if not os.path.exists(bed_path):
        proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
        if proc.returncode != 0:
            print(f"{engine} r{n_ranks} s{seed} failed ({proc.returncode}): {proc.stderr[-1500:]}", flush=True)
            return None
    bed = Bed.load(bed_path)
    p = bed.provenance
    numbers = measure(bed)
    rec = {"engine": engine.split("_")[0], "case": engine, "ranks": p["ranks"], "threads": p["threads"], "seed": seed, "n_particles": bed.n,
           "status": bed.status, "steps": p["steps"], "wall_time_s": p["wall_time_s"],
           "particle_steps": p["particle_steps"], "particle_steps_per_s": p["particle_steps"] / p["wall_time_s"],
           "packing_fraction": numbers["packing_fraction"], "coordination_number_mean": numbers["coordination_number_mean"],
           "scene": os.path.relpath(scene, ROOT), "command": " ".join(os.path.relpath(c, ROOT) if c.startswith(ROOT) else c
                                                                       for c in cmd[1:])}
    print(f"{engine} r{n_ranks} s{seed}: {bed.status}, phi {rec['packing_fraction']:.4f}, Z "
          f"{rec['coordination_number_mean']:.3f}, {rec['wall_time_s']:.1f} s, {rec['particle_steps_per_s']:.3g} "
          "particle-steps/s", flush=True)
    return rec


def depositions(seeds, rank_counts, engines):
    for e in engines:
        for nr in rank_counts:
            for sd in seeds:
                deposition(e, nr, sd)
    # every bed made so far (by this or an earlier call with other seeds, ranks or engines)
    found = sorted(re.match(r"(yade|yade_walled|lammps)-r(\d+)-s(\d+)$", os.path.basename(f)).groups()
                   for f in glob.glob(os.path.join(OUT, "beds", "*-r*-s*")) if os.path.exists(os.path.join(f, "bed.npz")))
    recs = [r for e, nr, sd in found if (r := deposition(e, int(nr), int(sd)))]
    engines = sorted({r["case"] for r in recs}, reverse=True)
    rank_counts = sorted({r["ranks"] for r in recs})
    atomic_write(os.path.join(OUT, "depositions.json"), json.dumps(
        [{"engine": r["engine"], "threads": r["threads"], "ranks": r["ranks"], "n_particles": r["n_particles"],
          "seconds_per_particle_step": 1.0 / r["particle_steps_per_s"], "source": "benchmarks/distributed.py "
          f"--depositions (whole deposition of {r['scene']}{', walled' if r['case'] == 'yade_walled' else ''}, seed {r['seed']})"} for r in recs], indent=1))
    t = ["| engine | scene | ranks | seeds | status | phi (mean +- s.d.) | Z (mean +- s.d.) | wall [s] (mean) | "
         "particle-steps/s (mean) |", "|---|---|---|---|---|---|---|---|---|"]
    for e in engines:
        for nr in rank_counts:
            rs = [r for r in recs if r["case"] == e and r["ranks"] == nr]
            if not rs:
                continue
            phi = np.array([r["packing_fraction"] for r in rs])
            z = np.array([r["coordination_number_mean"] for r in rs])
            sd = (lambda a: a.std(ddof=1) if len(a) > 1 else float("nan"))
            t.append(f"| {e} | {rs[0]['scene']} | {nr} | {len(rs)} | {', '.join(sorted({r['status'] for r in rs}))} | "
                     f"{phi.mean():.4f} +- {sd(phi):.4f} | {z.mean():.3f} +- {sd(z):.3f} | "
                     f"{np.mean([r['wall_time_s'] for r in rs]):.1f} | {np.mean([r['particle_steps_per_s'] for r in rs]):.3g} |")
    text = "\n".join(t) + "\n"
    atomic_write(os.path.join(REPORT, "depositions.md"), text)
    atomic_write(os.path.join(REPORT, "depositions.json"), json.dumps(recs, indent=1) + "\n")
    return text


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--one", nargs=5, help=argparse.SUPPRESS)
    ap.add_argument("--bed", default=None)
    ap.add_argument("--tiles", nargs="+", default=["4x4", "8x8"])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--engines", nargs="+", default=["yade", "lammps"])
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--depositions", action="store_true", help="whole depositions by the suite's commands instead")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    a = ap.parse_args()
    if a.depositions:
        print(depositions(a.seeds, a.ranks, a.engines))
        print(table())
        return
    if a.one:
        engine, kx, ky, nr, bed = a.one
        kx, ky, nr = int(kx), int(ky), int(nr)
        rec = (run_yade(bed, kx, ky, nr) if engine == "yade"
               else run_lammps(bed, kx, ky, nr, os.path.join(OUT, f"lammps-{kx}x{ky}-r{nr}")))
        if rec is not None:
            print(json.dumps(rec), flush=True)
        return
    if not a.table:
        bed = a.bed or base_bed()
        for tiles in a.tiles:
            kx, ky = (int(v) for v in tiles.split("x"))
            for nr in a.ranks:
                for engine in a.engines:
                    point(engine, kx, ky, nr, bed)
    print(table())


if __name__ == "__main__":
    main()
