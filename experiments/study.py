"""A comparison study: gather the results of a yade-batch table and write one report.

    /usr/bin/python3 experiments/study.py experiments/studies/friction.table --report reports/studies/friction
    /usr/bin/python3 experiments/study.py TABLE --report DIR --run [-j 1]     # yade-batch first, then the report
    experiments/run_study.sh friction restitution psd_width                   # the shipped studies

A study is a yade-batch table (``experiments/batch.py`` reads its rows: columns ``scene``,
``out``, ``seed`` and scene fields written with ``__``) and the scene it varies.  Each row's
result is OUT/<run id>/ (``yadelib.batchrun``; the run id is the scene identity), so this
command finds a row's result by rebuilding the row's scene from the table, without scanning.

The varied parameters (x) are the columns other than description/scene/out/seed that take
more than one value, or the names given by ``--x`` or by a ``# study-x: NAME[, NAME]`` line in
the table: a scene field (dotted path, e.g. ``materials.PA12_soft.friction``) or a derived
quantity of ``DERIVED`` (``psd_width``: s.d./mean of the number-basis diameter distribution).
Rows with equal x are seeds of one point: mean and sample standard deviation (ddof = 1)
over seeds of each quantity of ``analysis.measure.measure``; a point with fewer than
``MIN_SEEDS`` seeds is flagged.  A row whose scene is invalid (ConfigError), whose run wrote
error.json, whose bed did not settle, or that has not run (or not finished) is listed with
its error and left out of the means.

The report folder gets index.html (self-contained: figures embedded), study.png (the four
panels), points.csv (mean, s.d., n per point), rows.csv (every row), study.json (all of it).
"""
from __future__ import annotations

import argparse
import ast
import csv
import datetime
import html
import io
import json
import math
import os
import subprocess
import sys
from dataclasses import dataclass, field

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from yadelib.batchrun import row_folder  # noqa: E402
from yadelib.config import ConfigError, load_scene  # noqa: E402
from yadelib.deposition import git_commit  # noqa: E402
from yadelib.fileio import atomic_write  # noqa: E402

YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-double/py"
MIN_SEEDS = 3
FIXED_COLUMNS = ("description", "scene", "out", "seed")
DEFAULT_SCENE = os.path.join("experiments", "scenes", "reference.toml")  # as experiments/batch.py
DEFAULT_OUT = os.path.join("results", "batch")

# plotted against each varied parameter (key of analysis.measure.QUANTITIES, axis label, scale)
PLOTTED = (
    ("packing_fraction", "bulk packing fraction \u03c6 [-]", 1.0),
    ("coordination_number_mean", "mean coordination number Z [-]", 1.0),
    ("g_first_peak_position", "g(r) first peak [d_mean]", 1.0),
    ("bed_height", "bed height [\u00b5m]", 1e6),
)
TABULATED = tuple(k for k, _, _ in PLOTTED) + (
    "coordination_number_mean_without_rattlers", "rattler_fraction", "g_first_peak_height", "n_bulk")


def psd_width(scene) -> float:
    """s.d. / mean of the number-basis diameter distribution of the powder (all components) [-]."""
    from yadelib.psd import component_number_fractions, moment

    f = component_number_fractions(scene.powder)
    dists = [c.size_distribution for c in scene.powder.components]
    m1 = sum(fi * moment(d, 1) for fi, d in zip(f, dists))
    m2 = sum(fi * moment(d, 2) for fi, d in zip(f, dists))
    return float(math.sqrt(max(m2 - m1 * m1, 0.0)) / m1)


# name -> (function of the scene, axis label)
DERIVED = {"psd_width": (psd_width, "PSD width s.d./mean (number basis) [-]")}


# --------------------------------------------------------------------------- the table


def read_table(path):
    """Rows of a yade-batch table, read by yade's own reader (``yade.utils.TableParamReader``):
    [{"line": n, "description": str, "values": {column: Python value}}], and the names of a
    ``# study-x:`` line (or [])."""
    if YADE_PY not in sys.path:
        sys.path.insert(0, YADE_PY)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from yade.utils import TableParamReader

    rows = []
    for line, raw in sorted(TableParamReader(path).paramDict().items()):
        values = {}
        for key, text in raw.items():
            if key == "description":
                continue
            try:
                values[key] = ast.literal_eval(text)
            except (ValueError, SyntaxError):
                values[key] = text  # as a bare word; yade would fail on it, the scene check reports it
        rows.append({"line": line, "description": raw["description"], "values": values})
    xs = []
    with open(path) as fh:
        for text in fh:
            text = text.strip()
            if text.startswith("#") and text[1:].strip().startswith("study-x:"):
                xs += [s.strip() for s in text.split(":", 1)[1].split(",") if s.strip()]
    return rows, xs


def varied_columns(rows):
    """Columns (other than description, scene, out, seed) that take more than one value."""
    names = []
    for key in rows[0]["values"] if rows else ():
        if key in FIXED_COLUMNS:
            continue
        if len({json.dumps(r["values"].get(key), sort_keys=True, default=str) for r in rows}) > 1:
            names.append(key)
    return names


# last part of a scene field -> axis label
FIELD_LABELS = {"friction": "friction coefficient \u03bc", "restitution": "coefficient of restitution e",
                "youngs_modulus": "Young's modulus E [Pa]"}


SYMBOLS = {"friction": "\u03bc", "restitution": "e", "youngs_modulus": "E", "psd_width": "s.d./mean"}


def x_symbol(name):
    """Short name of a varied parameter for legends."""
    return SYMBOLS.get(name.replace("__", ".").split(".")[-1], name)


def x_label(name):
    if name in DERIVED:
        return DERIVED[name][1]
    path = name.replace("__", ".")
    last = path.split(".")[-1]
    return f"{FIELD_LABELS[last]} ({path})" if last in FIELD_LABELS else path


def x_value(name, scene, values):
    """The value of varied parameter ``name`` for a row: derived, else the scene field (dotted
    path or ``__``), else (no valid scene) the table's value."""
    if name in DERIVED:
        return DERIVED[name][0](scene) if scene is not None else None
    if scene is not None:
        node = scene.to_dict()
        try:
            for key in name.replace("__", ".").split("."):
                node = node[int(key)] if isinstance(node, list) else node[key]
            return node
        except (KeyError, IndexError, ValueError, TypeError):
            pass
    return values.get(name.replace(".", "__"))


# --------------------------------------------------------------------------- the rows


@dataclass
class Row:
    description: str
    line: int
    overrides: dict
    x: tuple = ()
    seed: object = None
    folder: str = ""
    state: str = "not run"      # ok | failed | not settled | unfinished | not run
    error: str = ""
    numbers: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    @property
    def ok(self):
        return self.state == "ok"


def _resolve(path, root):
    return path if os.path.isabs(path) else os.path.join(root, path)


def collect(table_path, out=None, xs=None, root=ROOT, measure_options=None):
    """(rows, xs): every row of the table with its state and, for finished rows, the numbers
    of ``analysis.measure.measure``.  ``out`` replaces the table's out column (results
    moved); relative paths are taken from ``root`` (the repository, where run_study.sh runs
    yade-batch) -- the scene column as experiments/batch.py does, out from ``root`` too."""
    from analysis.measure import measure
    from yadelib.bed import Bed

    table, table_xs = read_table(table_path)
    if not table:
        raise ValueError(f"{table_path}: no rows")
    xs = list(xs or table_xs or varied_columns(table))
    rows = []
    for t in table:
        values = dict(t["values"])
        scene_path = _resolve(str(values.pop("scene", DEFAULT_SCENE)), root)
        row_out = _resolve(out or str(values.pop("out", DEFAULT_OUT)), root)
        values.pop("out", None)
        overrides = {k.replace("__", "."): v for k, v in values.items()}
        row = Row(description=t["description"], line=t["line"], overrides=overrides, seed=values.get("seed"))
        try:
            scene = load_scene(scene_path).with_overrides(overrides)
        except (ConfigError, OSError) as exc:
            scene = None
            row.state, row.error = "failed", f"{type(exc).__name__}: {exc}"
        row.x = tuple(x_value(name, scene, values) for name in xs)
        if scene is not None:
            row.seed = scene.seed
            row.folder = row_folder(scene, row_out)
            bed_path = os.path.join(row.folder, "bed.npz")
            err_path = os.path.join(row.folder, "error.json")
            if os.path.exists(bed_path):
                bed = Bed.load(bed_path)
                row.provenance = dict(bed.provenance)
                if bed.status == "settled":
                    row.state = "ok"
                    try:
                        row.numbers = measure(bed, **(measure_options or {}))
                    except ValueError as exc:
                        row.state, row.error = "failed", f"analysis: {exc}"
                else:
                    row.state = "not settled"
                    row.error = f"bed status {bed.status!r}: {bed.provenance.get('status_message', '')}".strip()
            elif os.path.exists(err_path):
                with open(err_path) as fh:
                    info = json.load(fh)
                row.state, row.error = "failed", f"{info.get('kind', 'error')}: {info.get('error', '')}"
            elif os.path.exists(os.path.join(row.folder, "checkpoint.json")):
                row.state, row.error = "unfinished", "a checkpoint but no bed yet (rerun to resume)"
            elif os.path.isdir(row.folder):
                row.state, row.error = "unfinished", "started, no checkpoint or bed yet (running or killed)"
        rows.append(row)
    return rows, xs


# --------------------------------------------------------------------------- the points


def _key(x):
    return tuple(round(v, 12) if isinstance(v, float) else json.dumps(v, default=str) if isinstance(v, (list, dict)) else v
                 for v in x)


def summarise(rows, quantities=TABULATED):
    """One point per distinct x over the rows that finished: {"x", "n", "seeds", "mean": {q},
    "std": {q}} (sample s.d., ddof = 1; NaN when n < 2), sorted by x."""
    groups = {}
    for row in rows:
        if row.ok:
            groups.setdefault(_key(row.x), []).append(row)
    points = []
    for key in sorted(groups, key=lambda k: tuple((0, v) if isinstance(v, (int, float)) else (1, str(v)) for v in k)):
        members = groups[key]
        point = {"x": list(members[0].x), "n": len(members), "seeds": [r.seed for r in members],
                 "rows": [r.description for r in members], "mean": {}, "std": {}}
        for q in quantities:
            vals = np.array([r.numbers.get(q, np.nan) for r in members], float)
            point["mean"][q] = float(np.mean(vals))
            point["std"][q] = float(np.std(vals, ddof=1)) if len(vals) > 1 else float("nan")
        points.append(point)
    return points


# --------------------------------------------------------------------------- the report


def _fmt(v, digits=4):
    if v is None:
        return "\u2013"
    if isinstance(v, float):
        return "\u2013" if not math.isfinite(v) else f"{v:.{digits}g}"
    return str(v)


def _png_bytes(fig):
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def study_figure(rows, points, xs):
    """The four panels (PLOTTED) against the first varied parameter, one series per value of
    the others; seeds as small dots, points as mean +- s.d."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10.5, 7.5))
    series = {}
    for p in points:
        series.setdefault(tuple(map(str, p["x"][1:])), []).append(p)
    for ax, (q, label, scale) in zip(axes.flat, PLOTTED):
        for k, (rest, pts) in enumerate(series.items()):
            if not isinstance(pts[0]["x"][0], (int, float)):
                continue
            color = f"C{k}"
            tag = ", ".join(f"{x_symbol(n)} = {v}" for n, v in zip(xs[1:], rest))
            x = np.array([p["x"][0] for p in pts], float)
            m = np.array([p["mean"][q] for p in pts]) * scale
            s = np.array([p["std"][q] for p in pts]) * scale
            ax.errorbar(x, m, yerr=np.nan_to_num(s), fmt="o-", color=color, capsize=4, lw=1.2,
                        label=(tag + " " if tag else "") + "mean \u00b1 s.d. over seeds")
            few = np.array([p["n"] < MIN_SEEDS for p in pts])
            if few.any():
                ax.plot(x[few], m[few], "o", mfc="white", color=color, label=f"fewer than {MIN_SEEDS} seeds")
            for p in pts:
                vals = [r.numbers.get(q, np.nan) * scale for r in rows if r.ok and _key(r.x) == _key(p["x"])]
                ax.plot([p["x"][0]] * len(vals), vals, ".", color="0.55", ms=4)
        ax.set_xlabel(x_label(xs[0]))
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes.flat[0].legend(fontsize="small")
    fig.tight_layout()
    return fig


def overlay_figures(rows, points, xs):
    """g(r) and phi(z) of the first seed of each point (titles, PNG bytes)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis import plots
    from analysis.measure import analyse
    from yadelib.bed import Bed

    beds, labels = [], []
    for p in points:
        first = next(r for r in rows if r.ok and _key(r.x) == _key(p["x"]))
        # analysed as measure() does: g(r) range capped at half the period
        beds.append(analyse(Bed.load(os.path.join(first.folder, "bed.npz"))))
        labels.append(", ".join(f"{x_symbol(n)} = {_fmt(v, 3)}" for n, v in zip(xs, p["x"])) + f" (seed {first.seed})")
    out = []
    if not beds:
        return out
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    plots.plot_pair_correlation(ax, beds, labels)
    out.append(("g(r), one seed per point", _png_bytes(fig)))
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    plots.plot_packing_profile(ax, beds, labels, show_window=False)
    out.append(("packing fraction profile \u03c6(z), one seed per point", _png_bytes(fig)))
    return out


def _html_table(head, body):
    rows = ["<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    rows += ["<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in body]
    return "<table>" + "\n".join(rows) + "</table>"


def write_report(report_dir, table_path, rows, points, xs, title=None, command=None):
    """Write index.html, study.png, points.csv, rows.csv and study.json into ``report_dir``;
    returns the path of index.html."""
    import base64

    from analysis.measure import QUANTITIES

    os.makedirs(report_dir, exist_ok=True)
    title = title or f"Study: {os.path.splitext(os.path.basename(table_path))[0]}"
    bad = [r for r in rows if not r.ok]
    few = [p for p in points if p["n"] < MIN_SEEDS]

    # points.csv, rows.csv, study.json
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(list(xs) + ["n_seeds"] + [f"{q}_{s}" for q in TABULATED for s in ("mean", "std")])
    for p in points:
        w.writerow(p["x"] + [p["n"]] + [repr(p[s][q]) for q in TABULATED for s in ("mean", "std")])
    atomic_write(os.path.join(report_dir, "points.csv"), buf.getvalue())
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["description", "state"] + list(xs) + ["seed"] + list(TABULATED) + ["simulated_time_s", "wall_time_s", "error"])
    for r in rows:
        w.writerow([r.description, r.state] + list(r.x) + [r.seed] + [repr(r.numbers[q]) if q in r.numbers else ""
                   for q in TABULATED] + [r.provenance.get("simulated_time_s", ""), r.provenance.get("wall_time_s", ""), r.error])
    atomic_write(os.path.join(report_dir, "rows.csv"), buf.getvalue())
    with open(table_path) as fh:
        table_text = fh.read()
    data = {"title": title, "table": os.path.relpath(os.path.abspath(table_path), ROOT), "x": xs, "points": points,
            "min_seeds": MIN_SEEDS, "command": command, "git_commit": git_commit(),
            "rows": [{"description": r.description, "state": r.state, "x": list(r.x), "seed": r.seed,
                      "folder": os.path.relpath(r.folder, ROOT) if r.folder else "", "error": r.error,
                      "numbers": {q: r.numbers[q] for q in TABULATED if q in r.numbers},
                      "simulated_time_s": r.provenance.get("simulated_time_s"),
                      "wall_time_s": r.provenance.get("wall_time_s")} for r in rows]}
    atomic_write(os.path.join(report_dir, "study.json"), json.dumps(data, indent=1, default=str, allow_nan=True))

    figs = []
    if points:
        png = _png_bytes(study_figure(rows, points, xs))
        with open(os.path.join(report_dir, "study.png.tmp"), "wb") as fh:
            fh.write(png)
        os.replace(os.path.join(report_dir, "study.png.tmp"), os.path.join(report_dir, "study.png"))
        figs.append((f"{', '.join(label for _, label, _ in PLOTTED)} against {x_label(xs[0])}: mean \u00b1 s.d. "
                     "over seeds (error bars), single seeds as grey dots.", png))
        figs += overlay_figures(rows, points, xs)

    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    n_ok = sum(r.ok for r in rows)
    body = [f"<h1>{html.escape(title)}</h1>",
            f"<p>Written {stamp} by <code>experiments/study.py</code> (commit <code>{git_commit()}</code>) from "
            f"<code>{html.escape(data['table'])}</code>: {len(rows)} rows, {n_ok} finished, {len(bad)} not "
            f"(listed below), {len(points)} points. Varied: {html.escape(', '.join(x_label(x) for x in xs))}. "
            f"Each point is the mean \u00b1 sample standard deviation (ddof = 1) over the seeds that finished; "
            f"numbers of <code>analysis.measure.measure</code> (bulk window, geometric contacts).</p>"]
    if command:
        body.append(f"<p>Made by: <code>{html.escape(command)}</code></p>")
    if few:
        body.append(f"<p><b>Warning:</b> {len(few)} point(s) have fewer than {MIN_SEEDS} seeds: "
                    + ", ".join(html.escape(", ".join(_fmt(v) for v in p["x"])) + f" (n = {p['n']})" for p in few) + "</p>")
    for caption, png in figs:
        body.append(f"<figure><img alt='{html.escape(caption)}' src='data:image/png;base64,"
                    f"{base64.b64encode(png).decode('ascii')}'><figcaption>{html.escape(caption)}</figcaption></figure>")
    head = [x_label(x) for x in xs] + ["seeds"] + [f"{q} [{QUANTITIES.get(q, ('', ''))[0]}]" for q in TABULATED]
    body.append("<h2>Points (mean \u00b1 s.d. over seeds)</h2>")
    body.append(_html_table(head, [[html.escape(_fmt(v)) for v in p["x"]] + [str(p["n"])]
                                   + [f"{_fmt(p['mean'][q])} \u00b1 {_fmt(p['std'][q], 2)}" for q in TABULATED]
                                   for p in points]))
    body.append("<h2>Rows not in the means</h2>")
    if bad:
        body.append(_html_table(["row", "state", "error"],
                                [[html.escape(r.description), html.escape(r.state), html.escape(r.error)] for r in bad]))
    else:
        body.append("<p>none: every row finished and settled.</p>")
    body.append("<h2>Every row</h2>")
    body.append(_html_table(["row", "state"] + [x_label(x) for x in xs] + ["seed"] + list(TABULATED[:4])
                            + ["simulated time [s]", "wall time [s]", "run folder"],
                            [[html.escape(r.description), html.escape(r.state)] + [html.escape(_fmt(v)) for v in r.x]
                             + [html.escape(str(r.seed))] + [_fmt(r.numbers.get(q)) for q in TABULATED[:4]]
                             + [_fmt(r.provenance.get("simulated_time_s"), 3), _fmt(r.provenance.get("wall_time_s"), 3),
                                f"<code>{html.escape(os.path.relpath(r.folder, ROOT) if r.folder else '')}</code>"]
                             for r in rows]))
    body.append("<h2>The table</h2><pre>" + html.escape(table_text) + "</pre>")
    scenes = sorted({_resolve(str(r["values"].get("scene", DEFAULT_SCENE)), ROOT) for r in read_table(table_path)[0]})
    for s in scenes:
        if os.path.exists(s):
            with open(s) as fh:
                body.append(f"<h2>Scene <code>{html.escape(os.path.relpath(s, ROOT))}</code></h2><pre>"
                            + html.escape(fh.read()) + "</pre>")
    css = ("body{font-family:sans-serif;margin:1.5em;max-width:1200px;color:#222}table{border-collapse:collapse;"
           "margin:.5em 0 1.5em 0;font-size:.85em}th,td{border:1px solid #ccc;padding:.2em .5em;text-align:right}"
           "th{background:#f0f0f0}figure{display:inline-block;margin:.5em;vertical-align:top}"
           "figcaption{font-size:.85em;color:#444;max-width:640px}pre{background:#f7f7f7;padding:.6em;font-size:.8em}")
    page = ("<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>" + html.escape(title) + "</title><style>" + css
            + "</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")
    path = os.path.join(report_dir, "index.html")
    atomic_write(path, page)
    return path


def print_summary(rows, points, xs, stream=sys.stdout):
    print(f"{len(rows)} rows, {sum(r.ok for r in rows)} finished, {len(points)} points; x = {', '.join(xs)}", file=stream)
    for p in points:
        print("  " + ", ".join(f"{x} = {_fmt(v)}" for x, v in zip(xs, p["x"])) + f"  n = {p['n']}  "
              + "  ".join(f"{q} {_fmt(p['mean'][q])} \u00b1 {_fmt(p['std'][q], 2)}" for q, _, _ in PLOTTED), file=stream)
    for r in rows:
        if not r.ok:
            print(f"  [{r.state}] {r.description}: {r.error}", file=stream)


def run_batch(table_path, jobs=1, logs=None):
    """yade-batch over the table with experiments/batch.py (from the repository root);
    returns its exit status (non-zero when a row failed)."""
    stem = os.path.splitext(os.path.basename(table_path))[0]
    logs = logs or os.path.join(ROOT, "results", "studies", "logs", stem)
    os.makedirs(logs, exist_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = ["yade-batch", f"-j{jobs}", "--job-threads", "1", "--log", os.path.join(logs, "@.log"),
           os.path.abspath(table_path), os.path.join(ROOT, "experiments", "batch.py")]
    return subprocess.run(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table", help="the study's yade-batch table")
    ap.add_argument("--report", required=True, help="report folder (index.html, study.png, points.csv, rows.csv, study.json)")
    ap.add_argument("--out", default=None, help="results folder instead of the table's out column (results moved)")
    ap.add_argument("--x", action="append", default=None,
                    help=f"varied parameter: a scene field (dotted) or one of {', '.join(DERIVED)}; repeatable")
    ap.add_argument("--run", action="store_true", help="run yade-batch over the table first (skips rows done)")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="yade-batch jobs with --run (default 1: shared cores)")
    ap.add_argument("--logs", default=None, help="yade-batch log folder with --run (default results/studies/logs/TABLE)")
    ap.add_argument("--title", default=None)
    args = ap.parse_args(argv)
    if args.run:
        status = run_batch(args.table, args.jobs, args.logs)
        print(f"yade-batch exit status {status}" + (" (a row failed: see the report)" if status else ""))
    rows, xs = collect(args.table, out=args.out, xs=args.x)
    points = summarise(rows)
    command = "/usr/bin/python3 experiments/study.py " + " ".join(argv if argv is not None else sys.argv[1:])
    path = write_report(args.report, args.table, rows, points, xs, title=args.title, command=command)
    print_summary(rows, points, xs)
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
