"""The 1e5-sphere bed's figures for reports/scale/README.md and scaling.json: the LAMMPS deposition
(``experiments/lammps_deposit.py`` under ``/usr/bin/time -v``), its analysis
(``experiments/analyse.py`` under ``/usr/bin/time -v``), the partial YADE run
(``benchmarks/partial_run.py``) and the whole YADE run projected from it.  Prints markdown.  Run
(after the commands it reads, which are in reports/scale/README.md):

    /usr/bin/python3 benchmarks/scale_1e5.py [--dir results/scale]
"""
import argparse
import json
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


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dir", default=os.path.join(ROOT, "results", "scale"))
    a = ap.parse_args()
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
    if os.path.exists(num):
        n = json.load(open(num))[0]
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
    if rows:
        scale_rows.update("benchmarks/scale_1e5.py (the 1e5 bed: LAMMPS whole deposition wall time; YADE partial run, CPU)", rows)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
