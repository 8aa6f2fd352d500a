"""The 1e5-sphere bed's figures for reports/scale/README.md and scaling.json: the LAMMPS deposition
(``experiments/lammps_deposit.py`` under ``/usr/bin/time -v``), its analysis
(``experiments/analyse.py`` under ``/usr/bin/time -v``), the partial YADE run
(``benchmarks/partial_run.py``) and the whole YADE run projected from it; prints them as JSON.  Run
(after the commands it reads, which are in reports/scale/README.md):

    /usr/bin/python3 benchmarks/scale_1e5.py [--dir results/scale]

With ``--yade-bed D`` (the folder of ``experiments/deposit.py --out D`` on the 1e5 scene) it also
prints the markdown row of the whole YADE bed (table "The YADE 1e5 bed" of the README): wall
and CPU time and particle-steps from the bed's provenance (summed over a resumed run's
processes), peak memory from ``/usr/bin/time -v -o`` (``--yade-time``, default D.time: the last
process only, if resumed), phi and Z with their window s.e. from ``experiments/analyse.py
... --json D/numbers.json``, and their differences from LAMMPS' bed (its numbers.json under
``--dir`` if there, else the figures quoted in the README, LAMMPS_1E5_README)::

    /usr/bin/python3 benchmarks/scale_1e5.py --yade-bed results/bed_1e5 [--paused-s S]
"""
import argparse
import json
import math
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for p in (ROOT, os.path.join(ROOT, "benchmarks")):
    if p not in sys.path:
        sys.path.insert(0, p)


def gnu_time(path):
    text = open(path).read()
    get = lambda key: float(re.search(rf"{key}: ([\d.]+)", text).group(1))  # noqa: E731
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", text).group(1).split(":")
    wall_s = sum(float(x) * 60 ** k for k, x in enumerate(reversed(wall)))
    return {"user_s": get("User time \\(seconds\\)"), "sys_s": get("System time \\(seconds\\)"), "wall_s": wall_s,
            "max_rss_bytes": get("Maximum resident set size \\(kbytes\\)") * 1024}


# LAMMPS' 1e5 bed as reports/scale/README.md quotes it (results/scale/lammps_1e5 of the run that made it,
# not kept in this checkout): phi and Z with their window s.e., CPU [s], particle-steps
LAMMPS_1E5_README = {"packing_fraction": 0.6231, "packing_fraction_se": 0.0003, "coordination_number_mean": 5.146,
                     "coordination_number_se": 0.005, "cpu_s": 935.6, "particle_steps": 2.72e9}
YADE_ROW_HEADER = ("| engine | status | N | steps | simulated [s] | wall [s] | CPU [s] | particle-steps "
                   "| particle-steps per CPU s | per wall s | peak RSS [MB] | phi +- s.e. | Z +- s.e. "
                   "| phi - LAMMPS | Z - LAMMPS |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def yade_bed_row(bed_dir, time_file=None, lammps=None, paused_s=0.0):
    """(markdown row, scaling.json row) of a finished YADE deposition in ``bed_dir`` (see the
    module docstring); a missing analysis or time file leaves its cells "not run";
    ``paused_s`` [s]: wall time the run was stopped for (SIGSTOP), taken off its wall time."""
    from yadelib.bed import Bed

    bed = Bed.load(os.path.join(bed_dir, "bed.npz"))
    p = bed.provenance
    time_file = time_file or bed_dir.rstrip("/") + ".time"
    rss = "not run"
    if os.path.exists(time_file) and os.path.getsize(time_file):
        rss = f"{gnu_time(time_file)['max_rss_bytes'] / 1e6:.0f}"
    num_path = os.path.join(bed_dir, "numbers.json")
    phi = z = dphi = dz = "not run"
    if os.path.exists(num_path):
        n = json.load(open(num_path))[0]
        ref = lammps or LAMMPS_1E5_README
        phi = f"{n['packing_fraction']:.4f} +- {n['packing_fraction_se']:.4f}"
        z = f"{n['coordination_number_mean']:.3f} +- {n['coordination_number_se']:.3f}"
        dphi = (f"{n['packing_fraction'] - ref['packing_fraction']:+.4f} (s.e. of the difference "
                f"{math.hypot(n['packing_fraction_se'], ref['packing_fraction_se']):.4f})")
        dz = (f"{n['coordination_number_mean'] - ref['coordination_number_mean']:+.3f} (s.e. "
              f"{math.hypot(n['coordination_number_se'], ref['coordination_number_se']):.3f})")
    ps, cpu, wall = p["particle_steps"], p["cpu_time_s"], p["wall_time_s"] - paused_s
    threads = int(p.get("threads") or 1)
    row = (f"| YADE, {threads} thread{'s' if threads > 1 else ''} | {bed.status} | {bed.n} | {p['steps']} | {p['simulated_time_s']:.4f} | {wall:.0f} "
           f"| {cpu:.0f} | {ps:.3g} | {ps / cpu:.3g} | {ps / wall:.3g} | {rss} | {phi} | {z} | {dphi} | {dz} |")
    # one thread: CPU per particle-step (what the other one-thread rows hold); several: wall time,
    # since the CPU then sums the threads
    scaling = {"engine": "yade", "threads": threads, "ranks": 1, "n_particles": int(bed.n),
               "seconds_per_particle_step": (cpu if threads == 1 else wall) / ps, "cpu_time": threads == 1,
               "status": bed.status}
    return row, scaling


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dir", default=os.path.join(ROOT, "results", "scale"))
    ap.add_argument("--yade-bed", default=None, help="folder of the whole YADE 1e5 deposition")
    ap.add_argument("--yade-time", default=None, help="its /usr/bin/time -v -o file (default YADE_BED.time)")
    ap.add_argument("--paused-s", type=float, default=0.0,
                    help="wall seconds the YADE run was stopped (SIGSTOP) for, taken off its wall time")
    a = ap.parse_args()
    if not (a.paused_s >= 0 and math.isfinite(a.paused_s)):
        ap.error(f"--paused-s must be a finite number of seconds >= 0, not {a.paused_s}")
    from yadelib.bed import Bed
    import scale_rows

    out, rows = [], []
    bed_path = os.path.join(a.dir, "lammps_1e5", "bed.npz")
    if os.path.exists(bed_path):
        bed = Bed.load(bed_path)
        p = bed.provenance
        t = gnu_time(os.path.join(a.dir, "lammps_1e5.log"))
        cpu = t["user_s"] + t["sys_s"]
        out.append({"what": "lammps_deposition", "status": bed.status, "n": int(bed.n), "steps": p["steps"],
                    "simulated_s": p["simulated_time_s"], "particle_steps": p["particle_steps"],
                    "lammps_wall_s": p["wall_time_s"], "process_wall_s": t["wall_s"], "process_cpu_s": cpu,
                    "particle_steps_per_wall_s": p["particle_steps"] / p["wall_time_s"],
                    "cpu_s_per_particle_step": cpu / p["particle_steps"], "peak_rss_bytes": t["max_rss_bytes"]})
        rows.append({"engine": "lammps", "threads": 1, "ranks": 1, "n_particles": int(bed.n),
                     "seconds_per_particle_step": p["wall_time_s"] / p["particle_steps"], "status": bed.status})
    num = os.path.join(a.dir, "lammps_1e5", "numbers.json")
    lammps = None
    if os.path.exists(num):
        with open(num) as fh:
            n = lammps = json.load(fh)[0]
        t = gnu_time(os.path.join(a.dir, "lammps_1e5_analyse.log"))
        out.append({"what": "analysis", "wall_s": t["wall_s"], "cpu_s": t["user_s"] + t["sys_s"],
                    "peak_rss_bytes": t["max_rss_bytes"],
                    **{k: n.get(k) for k in ("packing_fraction", "packing_fraction_se", "coordination_number_mean",
                                             "coordination_number_se", "bed_height", "n_bulk", "local_packing_fraction_mean")}})
    part = os.path.join(a.dir, "yade_1e5_partial", "partial.json")
    if os.path.exists(part):
        r = json.load(open(part))
        out.append({"what": "yade_partial", **r})
        rows.append({"engine": "yade", "threads": 1, "ranks": 1, "n_particles": r["n_inserted"],
                     "seconds_per_particle_step": r["s_per_particle_step"], "partial": True,
                     "sim_time_s": r["sim_time_s"], "cpu_time": True})
    yade_row = None
    if a.yade_bed:
        yade_row, scaling = yade_bed_row(a.yade_bed, a.yade_time, lammps, a.paused_s)
        what = "one thread, CPU" if scaling["threads"] == 1 else f"{scaling['threads']} threads, wall time"
        scale_rows.update(f"benchmarks/scale_1e5.py --yade-bed (the whole YADE 1e5 bed, {what})", [scaling])
    if rows:
        scale_rows.update("benchmarks/scale_1e5.py (the 1e5 bed: LAMMPS whole deposition wall time; YADE partial run, CPU)", rows)
    print(json.dumps(out, indent=1))
    if yade_row:
        print(YADE_ROW_HEADER + "\n" + yade_row)


if __name__ == "__main__":
    main()
