"""Rows of ``reports/scale/scaling.json`` (engine, threads, ranks, n_particles,
seconds_per_particle_step, source) that a benchmark other than ``benchmarks/distributed.py``
contributes: ``update(source, rows)`` replaces that source's rows and keeps every other row;
``distributed.py --table`` keeps them too when it rebuilds its own."""
from __future__ import annotations

import json
import os

from yadelib.fileio import atomic_write

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PATH = os.path.join(ROOT, "reports", "scale", "scaling.json")
KEYS = ("engine", "threads", "ranks", "n_particles", "seconds_per_particle_step", "source")


def rows(path=PATH) -> list:
    return json.load(open(path)) if os.path.exists(path) else []


def update(source: str, new_rows, path=PATH):
    """Replace the rows of ``source`` in scaling.json by ``new_rows`` (dicts with KEYS but source)."""
    kept = [r for r in rows(path) if r.get("source") != source]
    out = kept + [{**{k: r[k] for k in KEYS if k != "source"}, **{x: r[x] for x in r if x not in KEYS},
                   "source": source} for r in new_rows]
    atomic_write(path, json.dumps(out, indent=1) + "\n")
    return out
