"""Two sets of spreading runs side by side, seed by seed: the layer's numbers of each (mean +- sample
s.d. over the seeds), their paired difference (B - A seed by seed: mean +- s.d., s.e.) and the
unpaired one (s.e. sqrt(sd_A^2 / n + sd_B^2 / n)).  A set is ROOT:ENGINE, the runs folders
ROOT/ENGINE_s<seed>/layer.json that ``benchmarks/spread_engines.py`` writes.

    /usr/bin/python3 benchmarks/spread_runs_paired.py results/spread_engines_roller_uncorrected:lammps \
        results/spread_engines_roller:lammps --seeds 1 2 3 4 5 6 7 8 9 10 11 12

Exit 2 when a set is malformed or a seed's layer.json is missing (named).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from analysis.statistics import seed_statistics  # noqa: E402

QUANTITIES = (("layer_packing_fraction", "layer φ", 1.0, "{:+.4f}"), ("coverage", "coverage", 1.0, "{:+.4f}"),
              ("mass_per_area", "mass per area [g/m²]", 1e3, "{:+.2f}"), ("surface_rq", "Rq [µm]", 1e6, "{:+.2f}"))


def layer_values(spec: str, seeds) -> dict:
    """{quantity: array over ``seeds``} of the set ``spec`` (ROOT:ENGINE)."""
    root, sep, engine = spec.rpartition(":")
    if not sep or not root or not engine:
        raise ValueError(f"a set must read ROOT:ENGINE, got {spec!r}")
    records = []
    for s in seeds:
        path = os.path.join(root, f"{engine}_s{s}", "layer.json")
        if not os.path.exists(path):
            raise ValueError(f"no layer for seed {s}: {path}")
        records.append(json.load(open(path)))
    return {q: np.array([r[q] for r in records], float) * k for q, _, k, _ in QUANTITIES}


def table(a: dict, b: dict, names=("A", "B")) -> str:
    """The markdown table: each set's ``seed_statistics``, the paired difference's and the
    unpaired s.e. sqrt(sem_A^2 + sem_B^2)."""
    lines = [f"| quantity | {names[0]} | {names[1]} | {names[1]} − {names[0]}, paired (s.e.) | unpaired s.e. |",
             "|---|---|---|---|---|"]
    for q, label, _, fmt in QUANTITIES:
        sa, sb, sd = seed_statistics(a[q]), seed_statistics(b[q]), seed_statistics(b[q] - a[q])
        lines.append(f"| {label} | {sa.mean:.4g} ± {sa.sd:.2g} | {sb.mean:.4g} ± {sb.sd:.2g} | "
                     f"{fmt.format(sd.mean)} ± {sd.sd:.2g} ({sd.sem:.2g}) | {math.hypot(sa.sem, sb.sem):.2g} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", metavar="ROOT:ENGINE")
    ap.add_argument("b", metavar="ROOT:ENGINE")
    ap.add_argument("--seeds", type=int, nargs="+", required=True)
    args = ap.parse_args(argv)
    if len(args.seeds) < 2:
        print("spread_runs_paired: --seeds needs at least 2 seeds (a s.d.)", file=sys.stderr)
        return 2
    try:
        a, b = layer_values(args.a, args.seeds), layer_values(args.b, args.seeds)
    except ValueError as exc:
        print(f"spread_runs_paired: {exc}", file=sys.stderr)
        return 2
    print(f"n = {len(args.seeds)} seeds; A = {args.a}, B = {args.b}")
    print(table(a, b))
    return 0


if __name__ == "__main__":
    sys.exit(main())
