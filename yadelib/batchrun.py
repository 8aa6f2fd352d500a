"""A parameter study as a yade-batch table: reading its rows, running one row, a row's state.

The table is yade-batch's (``yade.utils.TableParamReader``: the first non-empty line names the
columns, ``=`` repeats the value above, ``#`` starts a comment).  Each cell is a Python
expression, evaluated as ``yade.utils.readParamsFromTable`` does (``eval`` with the names of
``math``): the table is code, trusted like a script.  A cell that does not evaluate is an
error of that row (:class:`TableCellError`, naming the line, the column and the text), not
of the study.

Columns: ``description`` (the row's name), ``scene`` (scene TOML file, default
``experiments/scenes/reference.toml``), ``out`` (results folder, default ``results/batch``),
``allow_not_settled`` (True: a bed that ends "not settled" is a result of the row; default
False: it is a failure), and scene fields, their dotted path written with ``__``
(``materials__PA12_soft__friction``, ``seed``); ``*`` keeps the scene's own value.  Relative
paths are taken from the repository root.

A row's folder is OUT/<run id>, the run id being ``Scene.identity()`` (a hash of the
canonical scene, bookkeeping kept apart).  A row whose scene has a ``[recoater]`` spreads one
layer (``yadelib.recoater.spread_layer``: bed.npz is the spread layer, supply.npz the settled
supply, no VTK) as ``experiments/spread.py`` does without ``--checkpoint-every``: an
interrupted one starts again.  Its state (:func:`row_state`):

* ``done``: ``bed.npz`` holds a settled bed (or a not settled one, with allow_not_settled);
* ``failed``: the bed is unstable or not settled, or the run wrote ``error.json``;
* ``unfinished``: a checkpoint or a started folder, but no bed and no error;
* ``not run``: no folder.

:func:`run_row` skips a done row, resumes an unfinished one from its checkpoint, and retries a
failed one from the start, keeping the failed attempt's files in ``failed-attempts/<k>/``.
It holds the row folder's lock (``yadelib.fileio.prepare_and_lock``) while it works, so a
second job on the same row is refused ("busy") instead of running it twice.
A row whose scene cannot be built (bad cell, bad scene field) writes
``OUT/<description>.error.json``.  yade-batch itself exits 0 even when rows fail: the study
command reads every row's state from these files instead.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import traceback
from dataclasses import dataclass, field

from .fileio import OutputFolderError, atomic_write, prepare_and_lock

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-double/py"
DEFAULT_SCENE = os.path.join("experiments", "scenes", "reference.toml")
DEFAULT_OUT = os.path.join("results", "batch")
# columns that are not scene fields
RESERVED = ("description", "scene", "out", "allow_not_settled")
# a row's result files, moved aside before a failed row is retried
RESULT_FILES = ("bed.npz", "bed.json", "error.json")
DONE, FAILED, UNFINISHED, NOT_RUN = "done", "failed", "unfinished", "not run"


class TableCellError(ValueError):
    """A table cell that is not a valid Python expression."""


class TableError(ValueError):
    """A table that cannot be read at all (missing, no rows, ragged lines)."""


def evaluate_cell(text):
    """The value of a table cell: ``eval`` with the names of ``math``, as yade-batch does."""
    return eval(text, dict(vars(math)))  # noqa: S307 -- the table is code, trusted like a script


@dataclass
class TableRow:
    """One row of a table: its line number, description, {column: value} of the cells that
    evaluate, {column: text} of all cells, and the error of the first cell that does not."""
    line: int
    description: str
    values: dict
    cells: dict
    cell_error: str = ""

    def settings(self, root=ROOT):
        """(scene path, out folder, {dotted scene field: value}, allow_not_settled)."""
        values = dict(self.values)
        scene = values.pop("scene", DEFAULT_SCENE)
        out = values.pop("out", DEFAULT_OUT)
        allow = values.pop("allow_not_settled", False)
        if not isinstance(allow, bool):
            raise TableCellError(f"table line {self.line}, column allow_not_settled = {self.cells.get('allow_not_settled')}: "
                                 "must be True or False")
        overrides = {k.replace("__", "."): v for k, v in values.items() if k not in RESERVED}
        return _resolve(str(scene), root), _resolve(str(out), root), overrides, allow


def _resolve(path, root):
    return path if os.path.isabs(path) else os.path.join(root, path)


def read_table(path):
    """(rows, study x names): every row of a yade-batch table as :class:`TableRow`, read by
    yade's own reader, and the names of ``# study-x: NAME[, NAME]`` lines.  Raises
    :class:`TableError` when the table cannot be read."""
    if YADE_PY not in sys.path:
        sys.path.insert(0, YADE_PY)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from yade.utils import TableParamReader

    if not os.path.isfile(path):
        raise TableError(f"table {path}: no such file")
    try:
        raw_rows = TableParamReader(path).paramDict()
    except (IndexError, RuntimeError, UnicodeDecodeError) as exc:
        raise TableError(f"table {path}: cannot be read ({type(exc).__name__}: {exc}); every line "
                         "must have one value per column") from None
    if not raw_rows:
        raise TableError(f"table {path}: no rows")
    rows = []
    for line, raw in sorted(raw_rows.items()):
        values, cells, error = {}, {}, ""
        for key, text in raw.items():
            if key == "description" or key.startswith("!"):
                continue
            cells[key] = text
            if text == "*":
                continue  # yade-batch's "the default": the scene's own value
            try:
                values[key] = evaluate_cell(text)
            except Exception as exc:  # noqa: BLE001 -- any error of the expression is the cell's
                error = error or (f"table {os.path.basename(path)} line {line}, column {key} = {text}: "
                                  f"not a valid Python expression ({type(exc).__name__}: {exc})")
        rows.append(TableRow(line, raw["description"], values, cells, error))
    xs = []
    with open(path) as fh:
        for text in fh:
            text = text.strip()
            if text.startswith("#") and text[1:].strip().startswith("study-x:"):
                xs += [s.strip() for s in text.split(":", 1)[1].split(",") if s.strip()]
    return rows, xs


def table_row(path, line):
    """The :class:`TableRow` at ``line`` of the table (as yade-batch's YADE_BATCH=TABLE:LINE)."""
    rows, _ = read_table(path)
    for row in rows:
        if row.line == line:
            return row
    raise TableError(f"table {path} has no row at line {line}")


def row_folder(scene, out):
    return os.path.join(out, scene.identity())


def row_error_path(out, description):
    """Where a row whose scene cannot be built records its error."""
    return os.path.join(out, f"{description}.error.json")


@dataclass
class RowState:
    """state (DONE, FAILED, UNFINISHED, NOT_RUN), the bed's status ("" without a bed), the
    error message, and the bed's path when there is one."""
    state: str
    status: str = ""
    error: str = ""
    bed_path: str = ""
    provenance: dict = field(default_factory=dict)

    @property
    def done(self):
        return self.state == DONE


def row_state(folder, allow_not_settled=False) -> RowState:
    """The state of the row whose folder is ``folder`` (module docstring)."""
    from .bed import Bed

    bed_path = os.path.join(folder, "bed.npz")
    err_path = os.path.join(folder, "error.json")
    if os.path.exists(bed_path):
        bed = Bed.load(bed_path)
        prov = dict(bed.provenance or {})
        ok = bed.status == "settled" or (bed.status == "not settled" and allow_not_settled)
        if ok:
            return RowState(DONE, bed.status, "", bed_path, prov)
        message = prov.get("status_message", "")
        if os.path.exists(err_path):
            message = _error_message(err_path) or message
        hint = "" if bed.status != "not settled" else " (a table column allow_not_settled = True accepts it)"
        return RowState(FAILED, bed.status, f"bed status {bed.status!r}{hint}: {message}".rstrip(": "), bed_path, prov)
    if os.path.exists(err_path):
        return RowState(FAILED, "", _error_message(err_path))
    if any(name.startswith("checkpoint") and name.endswith(".json") for name in _listdir(folder)):
        return RowState(UNFINISHED, "", "a checkpoint but no bed yet (rerun to resume)")
    if os.path.isdir(folder):
        return RowState(UNFINISHED, "", "started, no checkpoint or bed yet (running or killed)")
    return RowState(NOT_RUN, "", f"no results yet ({folder})")


def _listdir(folder):
    return os.listdir(folder) if os.path.isdir(folder) else []


def _error_message(path):
    try:
        with open(path) as fh:
            info = json.load(fh)
    except (OSError, ValueError) as exc:
        return f"{os.path.basename(path)} unreadable: {exc}"
    return f"{info.get('kind', 'error')}: {info.get('error', '')}"


def _set_aside_failed_attempt(folder):
    """Move the failed attempt's result and checkpoint files to folder/failed-attempts/<k>/;
    returns that folder."""
    base = os.path.join(folder, "failed-attempts")
    k = 1
    while os.path.exists(os.path.join(base, str(k))):
        k += 1
    dest = os.path.join(base, str(k))
    os.makedirs(dest)
    for name in _listdir(folder):
        if name in RESULT_FILES or name.startswith("checkpoint"):
            shutil.move(os.path.join(folder, name), os.path.join(dest, name))
    return dest


def run_row(scene, out, description="", overrides=None, checkpoint_every=120.0, log=None,
            allow_not_settled=False) -> str:
    """Deposit ``scene`` into OUT/<run id> unless the row is done; returns the bed's status
    ("settled", "not settled", "unstable"), "failed", or "busy" when another process is writing
    the row's folder (module docstring)."""
    say = log or (lambda msg: print(msg, flush=True))
    folder = row_folder(scene, out)
    try:  # one writer per row: another job on the same row (a point shared by two tables) is refused
        lock = prepare_and_lock(folder, what=f"row {description!r}")
    except OutputFolderError as exc:
        say(f"[{description}] not run: {exc}")
        return "busy"
    try:
        return _run_locked_row(scene, folder, description, overrides, checkpoint_every, log, allow_not_settled, say)
    finally:
        lock.release()


def _run_locked_row(scene, folder, description, overrides, checkpoint_every, log, allow_not_settled, say):
    from . import deposition

    before = row_state(folder, allow_not_settled)
    if before.done:
        say(f"[{description}] done already ({before.status}): {folder}/bed.npz")
        return before.status
    info = {"description": description, "overrides": overrides or {}, "scene_id": scene.identity(),
            "allow_not_settled": allow_not_settled}
    atomic_write(os.path.join(folder, "row.json"), json.dumps(info, indent=2, default=str))
    if before.state == FAILED:
        kept = _set_aside_failed_attempt(folder)
        say(f"[{description}] retrying a failed row ({before.error}); the failed attempt is in {kept}")
    try:
        if scene.recoater is not None:  # a spreading row: one pass, from the start (not checkpointed yet)
            from .recoater import spread_layer

            bed = spread_layer(scene, folder, vtk=False, log=log)[0]
        elif os.path.exists(os.path.join(folder, "checkpoint.json")):
            run = deposition.Deposition.resume(folder, checkpoint_every=checkpoint_every, log=log)
            bed = run.run()
        else:
            run = deposition.Deposition(scene, folder, checkpoint_every=checkpoint_every, log=log)
            bed = run.run()
    except Exception as exc:  # the row fails, the study goes on
        atomic_write(os.path.join(folder, "error.json"),
                     json.dumps(dict(info, error=str(exc), kind=type(exc).__name__,
                                     traceback=traceback.format_exc()), indent=2))
        say(f"[{description}] FAILED: {exc}")
        return "failed"
    for name in ("checkpoint.json", "checkpoint.yade.gz"):
        path = os.path.join(folder, name)
        if os.path.exists(path):
            os.remove(path)
    return bed.status


def batch_job(yade_batch=None, root=ROOT, log=None) -> int:
    """One yade-batch job: the row YADE_BATCH=TABLE:LINE names (without it, the defaults
    only), its scene, :func:`run_row`.  Returns the exit status: 0 the row is done, 2 its
    scene cannot be built (a cell that is not Python, a bad scene field: OUT/<description>.error.json
    written), 3 it failed or did not settle."""
    from .config import ConfigError, load_scene

    say = log or (lambda msg: print(msg, flush=True))
    if yade_batch:
        table, _, line = yade_batch.rpartition(":")
        try:
            row = table_row(table, int(line))
        except (TableError, ValueError) as exc:
            print(f"error: YADE_BATCH={yade_batch}: {exc}", file=sys.stderr)
            return 2
    else:
        row = TableRow(0, "default", {}, {})
    out = _resolve(str(row.values.get("out", DEFAULT_OUT)), root)
    error = row.cell_error
    kind = "TableCellError"
    if not error:
        try:
            scene_path, out, overrides, allow = row.settings(root)
            kind = "ConfigError"
            scene = load_scene(scene_path).with_overrides(overrides)
        except (TableCellError, ConfigError, OSError) as exc:
            error = str(exc) if isinstance(exc, TableCellError) else f"{type(exc).__name__}: {exc}"
    if error:
        os.makedirs(out, exist_ok=True)
        atomic_write(row_error_path(out, row.description),
                     json.dumps({"description": row.description, "line": row.line, "cells": row.cells,
                                 "kind": kind,
                                 "error": error}, indent=2))
        print(f"error: {error}", file=sys.stderr)
        return 2
    status = run_row(scene, out, row.description, overrides, log=log, allow_not_settled=allow)
    done = status == "settled" or (status == "not settled" and allow)
    if not done:
        say(f"[{row.description}] not done: {status}")
    return 0 if done else 3


@dataclass
class RowRecord:
    """A table row with what the results folder holds for it: the scene (None when it cannot
    be built), the scene file, the row's folder and its :class:`RowState`."""
    row: TableRow
    scene: object
    scene_path: str
    folder: str
    state: RowState
    allow_not_settled: bool = False


def collect(table_path, out=None, root=ROOT):
    """(records, study x names of the table): a :class:`RowRecord` per row of the table.
    ``out`` replaces the table's out column (results moved).  A row whose scene cannot be
    built is FAILED with the cell's or the scene's error."""
    from .config import ConfigError, load_scene

    rows, xs = read_table(table_path)
    records = []
    for row in rows:
        scene, scene_path, folder, allow = None, "", "", False
        state = RowState(FAILED, error=row.cell_error) if row.cell_error else None
        if state is None:
            try:
                scene_path, row_out, overrides, allow = row.settings(root)
                if out is not None:
                    row_out = _resolve(out, root)
                scene = load_scene(scene_path).with_overrides(overrides)
            except TableCellError as exc:
                state = RowState(FAILED, error=str(exc))
            except (ConfigError, OSError) as exc:
                state = RowState(FAILED, error=f"{type(exc).__name__}: {exc}")
        if scene is not None:
            folder = row_folder(scene, row_out)
            state = row_state(folder, allow)
        records.append(RowRecord(row, scene, scene_path, folder, state, allow))
    return records, xs


def varied_columns(rows):
    """Columns of the :class:`TableRow` s that are scene fields (not RESERVED, not seed) and
    take more than one value."""
    names = []
    for key in rows[0].cells if rows else ():
        if key in RESERVED or key == "seed":
            continue
        if len({json.dumps(r.values.get(key, r.cells.get(key)), sort_keys=True, default=str) for r in rows}) > 1:
            names.append(key)
    return names


def run_batch(table_path, jobs=1, logs=None, root=ROOT) -> int:
    """yade-batch over the table with experiments/batch.py (from ``root``); returns its exit
    status, which is 0 even when rows failed: read the rows' states instead."""
    stem = os.path.splitext(os.path.basename(table_path))[0]
    logs = logs or os.path.join(root, "results", "studies", "logs", stem)
    os.makedirs(logs, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = ["yade-batch", f"-j{jobs}", "--job-threads", "1", "--log", os.path.join(logs, "@.log"),
           os.path.abspath(table_path), os.path.join(root, "experiments", "batch.py")]
    return subprocess.run(cmd, cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode
