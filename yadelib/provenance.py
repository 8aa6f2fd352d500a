"""The provenance of a bed: one schema for every engine (YADE, LAMMPS).

``build(...)`` makes and checks a bed's provenance; ``read(provenance, history)`` gives any
saved bed's provenance in this schema, beds saved before it included.  Engine-free.

Keys (``KEYS``), the same for every engine:

* ``schema`` (``SCHEMA``), ``engine`` ("yade", "lammps") and ``engine_version``;
* ``git_commit`` of this code, ``python_version``, ``numpy_version``, ``host``;
* ``threads`` (OpenMP threads per process, as the engine reports them) and ``ranks`` (MPI
  processes);
* ``scene_id`` (``Scene.identity()``), ``seed``, ``dt_s`` [s];
* ``steps``, ``simulated_time_s`` [s], ``wall_time_s`` [s], ``cpu_time_s`` [s] (user +
  system time of every thread and process of the run);
* ``particle_steps``: the sum over the steps of the number of particles in the simulation at
  that step (a bed that grows by insertion costs less than N_final x steps);
* ``status_message``: why the run ended;
* ``extra``: what only one engine records, apart from the shared keys.

Annotations added after the run (``levelling``, ``layered``) sit beside these keys.
"""
from __future__ import annotations

import math
import os
import platform
import subprocess
import sys

import numpy as np

SCHEMA = 1
ENGINES = ("yade", "lammps")
KEYS = ("schema", "engine", "engine_version", "git_commit", "python_version", "numpy_version", "host",
        "threads", "ranks", "scene_id", "seed", "dt_s", "steps", "simulated_time_s", "wall_time_s",
        "cpu_time_s", "particle_steps", "status_message", "extra")
# keys of the beds saved before this schema -> their key in it
_RENAMED = {"dt": "dt_s", "scene_identity": "scene_id", "omp_threads": "threads", "python": "python_version",
            "yade_version": "engine_version", "lammps_version": "engine_version"}
# annotations made after the run, kept at the top level
_ANNOTATIONS = ("levelling", "layered")


class ProvenanceError(ValueError):
    """A provenance value is missing or impossible."""


def git_commit() -> str:
    """``git describe --always --dirty`` of the code's checkout, or "unknown"."""
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        out = subprocess.run(["git", "-C", here, "describe", "--always", "--dirty", "--abbrev=12"],
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def peak_resident_set_bytes() -> int:
    """Peak resident set [B] of this process so far (Linux ``VmHWM`` of /proc/self/status)."""
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmHWM"))


def _count(key, value, low):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ProvenanceError(f"provenance '{key}' = {value!r}: must be an integer >= {low}")
    return int(value)


def _seconds(key, value, positive=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise ProvenanceError(f"provenance '{key}' = {value!r}: must be a finite number {'> 0' if positive else '>= 0'} [s]")
    return float(value)


def build(*, engine, engine_version, threads, ranks, scene_id, seed, dt_s, steps, simulated_time_s,
          wall_time_s, cpu_time_s, particle_steps, status_message="", extra=None) -> dict:
    """The provenance of one run, in the schema of the module docstring; the code's commit,
    Python, numpy and host are filled in here.  Raises :class:`ProvenanceError` naming the key
    of a missing or impossible value (a count below 1, a negative time, particle-steps that
    do not fit the steps)."""
    if engine not in ENGINES:
        raise ProvenanceError(f"provenance 'engine' = {engine!r}: must be one of {', '.join(ENGINES)}")
    steps = _count("steps", steps, 0)
    particle_steps = _count("particle_steps", particle_steps, 0)
    if (steps == 0) != (particle_steps == 0):
        raise ProvenanceError(f"provenance 'particle_steps' = {particle_steps} with {steps} steps: a run of steps "
                              "with particles has particle-steps, and none without")
    dt_s = _seconds("dt_s", dt_s, positive=True)
    simulated = _seconds("simulated_time_s", simulated_time_s)
    if steps and not math.isclose(simulated, steps * dt_s, rel_tol=1e-6):
        raise ProvenanceError(f"provenance 'simulated_time_s' = {simulated!r}: {steps} steps of {dt_s!r} s "
                              f"are {steps * dt_s!r} s")
    return {
        "schema": SCHEMA, "engine": engine, "engine_version": str(engine_version), "git_commit": git_commit(),
        "python_version": platform.python_version(), "numpy_version": np.__version__, "host": platform.node(),
        "threads": _count("threads", threads, 1), "ranks": _count("ranks", ranks, 1),
        "scene_id": str(scene_id), "seed": _count("seed", seed, 0), "dt_s": dt_s, "steps": steps,
        "simulated_time_s": simulated, "wall_time_s": _seconds("wall_time_s", wall_time_s),
        "cpu_time_s": _seconds("cpu_time_s", cpu_time_s), "particle_steps": particle_steps,
        "status_message": str(status_message), "extra": dict(extra or {}),
    }


def particle_steps_from_history(history: dict, dt_s: float):
    """Particle-steps of a YADE run from its history (one row per check interval: the time at
    its end [s] and the particles inserted by then, constant within the interval), or None.
    For beds that did not record ``particle_steps``; a lower layer's particles are not in
    ``n_inserted``."""
    if not history or not dt_s or len(history.get("n_inserted", [])) == 0 or len(history.get("time", [])) == 0:
        return None
    t = np.concatenate([[0.0], np.asarray(history["time"], float)])
    chunk_steps = np.rint(np.diff(t) / dt_s)
    return int(np.sum(chunk_steps * np.asarray(history["n_inserted"], float)))


def read(provenance: dict, history: dict = None) -> dict:
    """A saved bed's provenance in this schema: every key of ``KEYS`` (None where the bed did
    not record it), the annotations, and everything else in ``extra``.  Beds saved before
    the schema are read too (``dt``, ``scene_identity``, ``omp_threads``, ``yade_version``,
    ``lammps_version``, ``python`` renamed; particle-steps from the history when missing)."""
    provenance = dict(provenance or {})
    out = {k: None for k in KEYS}
    out["extra"] = dict(provenance.pop("extra", None) or {})
    for key, value in provenance.items():
        if key in KEYS:
            out[key] = value
        elif key in _RENAMED and out[_RENAMED[key]] is None:
            out[_RENAMED[key]] = value
        elif key in _ANNOTATIONS:
            out[key] = value
        else:
            out["extra"][key] = value
    if isinstance(out["threads"], str):
        out["threads"] = int(out["threads"]) if out["threads"].isdigit() else None
    if out["ranks"] is None and out["engine"] == "yade":
        out["ranks"] = 1
    if out["particle_steps"] is None:
        out["particle_steps"] = particle_steps_from_history(history, out["dt_s"])
    return out


def particle_steps_per_s(provenance: dict):
    """Particle-steps per second of wall time [1/s] of a provenance in this schema, or None."""
    ps, wall = provenance.get("particle_steps"), provenance.get("wall_time_s")
    return ps / wall if ps is not None and wall else None
