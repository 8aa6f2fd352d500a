"""A comparison study: the rows of a yade-batch table grouped by the varied parameter,
averaged over seeds, and one report.

The varied parameters (x) are a study's columns that take more than one value, or names given
explicitly: a scene field (dotted path, e.g. ``materials.PA12_soft.friction``) or a derived
quantity of ``DERIVED`` (``psd_width``: s.d./mean of the number-basis diameter distribution).
Rows with equal x are seeds of one point: :func:`analysis.statistics.seed_statistics` (mean,
sample s.d. with ddof = 1, n, standard error) over seeds of each quantity of
``analysis.measure.measure``; a point with fewer than ``MIN_SEEDS`` seeds is flagged.  A row
that failed (a bad cell or scene, an error, an unstable bed), did not settle, or has not run
(or not finished) is listed with its error and left out of the means.

The rows come from ``yadelib.batchrun.collect`` (the table and the results folder); this
module never runs an engine.  A study may join several tables (one *series* each, named by
the table, e.g. the same x reached in two ways): points are grouped by series and x, and each
series is one curve of the figure.  :func:`write_report` writes index.html (self-contained:
figures embedded), study.png (the four panels), points.csv (mean, s.d., n, standard error per
point), rows.csv (every row), study.json (all of it).
"""
from __future__ import annotations

import csv
import datetime
import html
import io
import json
import math
import os
import sys
from dataclasses import dataclass, field

import numpy as np

from yadelib.fileio import atomic_write

from . import pages
from .statistics import seed_statistics

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MIN_SEEDS = 3

# plotted against each varied parameter (key of analysis.measure.QUANTITIES, axis label, scale)
PLOTTED = (
    ("packing_fraction", "bulk packing fraction \u03c6 [-]", 1.0),
    ("coordination_number_mean", "mean coordination number Z [-]", 1.0),
    ("g_first_peak_position", "g(r) first peak [d_mean]", 1.0),
    ("bed_height", "bed height [\u00b5m]", 1e6),
)
TABULATED = tuple(k for k, _, _ in PLOTTED) + (
    "coordination_number_mean_without_rattlers", "rattler_fraction", "g_first_peak_height", "n_bulk")


@dataclass(frozen=True)
class Measures:
    """What a study measures of each finished row: ``numbers(bed, scene)`` -> {quantity: value}
    (None: ``analysis.measure.measure`` of the bed), the four ``plotted`` panels (key, axis
    label, scale), the ``tabulated`` keys (the plotted first), ``units`` {key: unit} (None: those
    of ``analysis.measure.QUANTITIES``), ``overlays`` (the g(r) and phi(z) figures of a poured
    bed) and the report's ``description`` (HTML) of the numbers.  ``BED`` is a deposition's; ``analysis.spread_studies.spread_measures`` gives a spread layer's."""
    plotted: tuple = PLOTTED
    tabulated: tuple = TABULATED
    numbers: object = None
    units: object = None
    overlays: bool = True
    description: str = "numbers of <code>analysis.measure.measure</code> (bulk window, geometric contacts)"

    def unit(self, q):
        if self.units is None:
            from analysis.measure import QUANTITIES

            return QUANTITIES.get(q, ("", ""))[0]
        return self.units.get(q, "")


BED = Measures()


def psd_width(scene) -> float:
    """s.d. / mean of the number-basis diameter distribution of the powder (all components) [-]."""
    from yadelib.psd import component_number_fractions, moment

    f = component_number_fractions(scene.powder)
    dists = [c.size_distribution for c in scene.powder.components]
    m1 = sum(fi * moment(d, 1) for fi, d in zip(f, dists))
    m2 = sum(fi * moment(d, 2) for fi, d in zip(f, dists))
    return float(math.sqrt(max(m2 - m1 * m1, 0.0)) / m1)


def bond_number(scene) -> float:
    """Bo = F_po / (m g) [-] of two spheres of the powder's number-mean radius R, of its first
    component's material: F_po = 4 pi gamma R/2, the DMT pull-off of the pair (R* = R/2), m =
    4/3 pi R^3 rho, so Bo = 3 gamma / (2 rho g R^2) (``yadelib.laws.hertz_mindlin_dmt.bond_number``);
    0 under a law without adhesion (no ``surface_energy`` field)."""
    from yadelib.contact import material_mean_radius
    from yadelib.laws.hertz_mindlin_dmt import bond_number as pair_bond_number

    name = scene.powder.components[0].material
    material = scene.materials[name]
    gamma = material.law_fields.get("surface_energy", 0.0)
    return pair_bond_number(gamma, material_mean_radius(scene, name), material.density, scene.gravity)


# name -> (function of the scene, axis label)
DERIVED = {"psd_width": (psd_width, "PSD width s.d./mean (number basis) [-]"),
           "bond_number": (bond_number, "Bond number Bo = F_po / (m g), mean particle [-]")}


# last part of a scene field -> axis label
FIELD_LABELS = {"friction": "friction coefficient \u03bc", "restitution": "coefficient of restitution e",
                "youngs_modulus": "Young's modulus E [Pa]", "speed": "traverse speed [m/s]",
                "gap": "gap above the plate [m]"}


SYMBOLS = {"friction": "\u03bc", "restitution": "e", "youngs_modulus": "E", "psd_width": "s.d./mean",
           "bond_number": "Bo", "rolling_friction": "\u03bc_r"}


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
class StudyRow:
    """One table row in a study: its x values, seed, state (ok | failed | not settled |
    unfinished | not run), error and, for a finished row, the numbers of
    ``analysis.measure.measure``."""
    description: str
    line: int
    overrides: dict
    x: tuple = ()
    seed: object = None
    folder: str = ""
    scene_path: str = ""
    state: str = "not run"
    error: str = ""
    numbers: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    series: str = ""

    @property
    def ok(self):
        return self.state == "ok"


# the run's row state (yadelib.batchrun) -> the study's
_STATES = {"done": "ok", "failed": "failed", "unfinished": "unfinished", "not run": "not run"}


def study_rows(records, xs, measure_options=None, series="", measures=BED) -> list:
    """A :class:`StudyRow` per row record (``yadelib.batchrun.collect``: attributes row, scene,
    scene_path, folder, state), with its x values and, for a done row, its bed's numbers
    (``measures.numbers``, by default ``analysis.measure.measure`` with ``measure_options``);
    ``series``: the name of the rows' table in a study of several tables."""
    from analysis.measure import measure
    from yadelib.bed import Bed

    rows = []
    for rec in records:
        t, scene, st = rec.row, rec.scene, rec.state
        overrides = {k.replace("__", "."): v for k, v in t.values.items()}
        row = StudyRow(description=t.description, line=t.line, overrides=overrides, seed=t.values.get("seed"),
                       folder=rec.folder, scene_path=rec.scene_path, error=st.error, provenance=dict(st.provenance),
                       series=series)
        row.state = "not settled" if st.state == "failed" and st.status == "not settled" else _STATES[st.state]
        row.x = tuple(x_value(name, scene, t.values) for name in xs)
        if scene is not None:
            row.seed = scene.seed
        if row.ok:
            try:
                bed = Bed.load(st.bed_path)
                row.numbers = (measures.numbers(bed, scene) if measures.numbers is not None
                               else measure(bed, **(measure_options or {})))
            except ValueError as exc:
                row.state, row.error = "failed", f"analysis: {exc}"
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- the points


def _key(x):
    return tuple(round(v, 12) if isinstance(v, float) else json.dumps(v, default=str) if isinstance(v, (list, dict)) else v
                 for v in x)


def _point_key(row):
    return (row.series,) + _key(row.x)


def summarise(rows, quantities=TABULATED):
    """One point per distinct series and x over the rows that finished: {"series", "x", "n",
    "seeds", "rows", "mean": {q}, "std": {q}, "sem": {q}} by
    :func:`analysis.statistics.seed_statistics` (sample s.d., ddof = 1; NaN when n < 2),
    sorted by series, then x."""
    groups = {}
    for row in rows:
        if row.ok:
            groups.setdefault(_point_key(row), []).append(row)
    points = []
    for key in sorted(groups, key=lambda k: tuple((0, v) if isinstance(v, (int, float)) else (1, str(v)) for v in k)):
        members = groups[key]
        point = {"series": members[0].series, "x": list(members[0].x), "n": len(members), "seeds": [r.seed for r in members],
                 "rows": [r.description for r in members], "mean": {}, "std": {}, "sem": {}}
        for q in quantities:
            st = seed_statistics(r.numbers.get(q) for r in members)
            point["mean"][q], point["std"][q], point["sem"][q] = st.mean, st.sd, st.sem
        points.append(point)
    return points


def not_finished(rows) -> list:
    """The rows left out of the means (failed, not settled, unfinished, not run)."""
    return [r for r in rows if not r.ok]


# --------------------------------------------------------------------------- the report


def _fmt(v, digits=4):
    if v is None:
        return "\u2013"
    if isinstance(v, float):
        return "\u2013" if not math.isfinite(v) else f"{v:.{digits}g}"
    return str(v)


def _members(rows, point):
    return [r for r in rows if r.ok and _point_key(r) == (point.get("series", ""),) + _key(point["x"])]


def study_figure(rows, points, xs, plotted=PLOTTED):
    """The four panels (PLOTTED) against the first varied parameter, one curve per table (series)
    and value of the others; seeds as small dots, points as mean +- s.d."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10.5, 7.5))
    series = {}
    for p in points:
        series.setdefault((p.get("series", ""),) + tuple(map(str, p["x"][1:])), []).append(p)
    for ax, (q, label, scale) in zip(axes.flat, plotted):
        for k, (rest, pts) in enumerate(series.items()):
            if not isinstance(pts[0]["x"][0], (int, float)):
                continue
            color = f"C{k}"
            tag = ", ".join(([rest[0]] if rest[0] else []) + [f"{x_symbol(n)} = {v}" for n, v in zip(xs[1:], rest[1:])])
            x = np.array([p["x"][0] for p in pts], float)
            m = np.array([p["mean"][q] for p in pts]) * scale
            s = np.array([p["std"][q] for p in pts]) * scale
            ax.errorbar(x, m, yerr=np.nan_to_num(s), fmt="o-", color=color, capsize=4, lw=1.2,
                        label=(tag + " " if tag else "") + "mean \u00b1 s.d. over seeds")
            few = np.array([p["n"] < MIN_SEEDS for p in pts])
            if few.any():
                ax.plot(x[few], m[few], "o", mfc="white", color=color, label=f"fewer than {MIN_SEEDS} seeds")
            for p in pts:
                vals = [r.numbers.get(q, np.nan) * scale for r in _members(rows, p)]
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
        first = _members(rows, p)[0]
        # analysed as measure() does: g(r) range capped at half the period
        beds.append(analyse(Bed.load(os.path.join(first.folder, "bed.npz"))))
        labels.append((f"{p['series']}: " if p.get("series") else "")
                      + ", ".join(f"{x_symbol(n)} = {_fmt(v, 3)}" for n, v in zip(xs, p["x"])) + f" (seed {first.seed})")
    out = []
    if not beds:
        return out
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    plots.plot_pair_correlation(ax, beds, labels)
    out.append(("g(r), one seed per point", pages.png_bytes(fig)))
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    plots.plot_packing_profile(ax, beds, labels, show_window=False)
    out.append(("packing fraction profile \u03c6(z), one seed per point", pages.png_bytes(fig)))
    return out


def _html_table(head, body):
    rows = ["<tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    rows += ["<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in body]
    return "<table>" + "\n".join(rows) + "</table>"


def write_report(report_dir, table_path, rows, points, xs, title=None, command=None, commit="", measures=BED):
    """Write index.html, study.png, points.csv, rows.csv and study.json into ``report_dir``;
    ``table_path``: the table, or a list of the tables of a study of several (a column
    ``series`` then names each row's and point's table); ``commit``: the code's git commit,
    recorded; ``measures``: the :class:`Measures` the rows were measured with.  Returns the path
    of index.html."""
    TABULATED, PLOTTED = measures.tabulated, measures.plotted

    os.makedirs(report_dir, exist_ok=True)
    tables = [table_path] if isinstance(table_path, (str, os.PathLike)) else list(table_path)
    stems = [os.path.splitext(os.path.basename(t))[0] for t in tables]
    title = title or f"Study: {' + '.join(stems)}"
    lead = ["series"] if len(tables) > 1 else []

    def series(item):
        return [item["series"] if isinstance(item, dict) else item.series] if lead else []

    bad = [r for r in rows if not r.ok]
    few = [p for p in points if p["n"] < MIN_SEEDS]

    # points.csv, rows.csv, study.json
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(lead + list(xs) + ["n_seeds"] + [f"{q}_{s}" for q in TABULATED for s in ("mean", "std", "sem")])
    for p in points:
        w.writerow(series(p) + p["x"] + [p["n"]] + [repr(p[s][q]) for q in TABULATED for s in ("mean", "std", "sem")])
    atomic_write(os.path.join(report_dir, "points.csv"), buf.getvalue())
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["description", "state"] + lead + list(xs) + ["seed"] + list(TABULATED) + ["simulated_time_s", "wall_time_s", "error"])
    for r in rows:
        w.writerow([r.description, r.state] + series(r) + list(r.x) + [r.seed] + [repr(r.numbers[q]) if q in r.numbers else ""
                   for q in TABULATED] + [r.provenance.get("simulated_time_s", ""), r.provenance.get("wall_time_s", ""), r.error])
    atomic_write(os.path.join(report_dir, "rows.csv"), buf.getvalue())
    table_texts = []
    for t in tables:
        with open(t) as fh:
            table_texts.append((os.path.relpath(os.path.abspath(t), ROOT), fh.read()))
    names = [name for name, _ in table_texts]
    data = {"title": title, "table": names[0] if len(names) == 1 else names, "x": xs, "points": points,
            "min_seeds": MIN_SEEDS, "command": command, "git_commit": commit,
            "rows": [{"description": r.description, "state": r.state, "series": r.series, "x": list(r.x), "seed": r.seed,
                      "folder": os.path.relpath(r.folder, ROOT) if r.folder else "", "error": r.error,
                      "numbers": {q: r.numbers[q] for q in TABULATED if q in r.numbers},
                      "simulated_time_s": r.provenance.get("simulated_time_s"),
                      "wall_time_s": r.provenance.get("wall_time_s")} for r in rows]}
    atomic_write(os.path.join(report_dir, "study.json"), json.dumps(data, indent=1, default=str, allow_nan=True))

    figs = []
    if points:
        png = pages.png_bytes(study_figure(rows, points, xs, PLOTTED))
        with open(os.path.join(report_dir, "study.png.tmp"), "wb") as fh:
            fh.write(png)
        os.replace(os.path.join(report_dir, "study.png.tmp"), os.path.join(report_dir, "study.png"))
        figs.append((f"{', '.join(label for _, label, _ in PLOTTED)} against {x_label(xs[0])}: mean \u00b1 s.d. "
                     "over seeds (error bars), single seeds as grey dots.", png))
        if measures.overlays:
            figs += overlay_figures(rows, points, xs)

    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    n_ok = sum(r.ok for r in rows)
    body = [f"<h1>{html.escape(title)}</h1>",
            f"<p>Written {stamp} by <code>experiments/study.py</code> (commit <code>{html.escape(commit)}</code>) from "
            f"{', '.join(f'<code>{html.escape(n)}</code>' for n in names)}: {len(rows)} rows, {n_ok} finished, {len(bad)} not "
            f"(listed below), {len(points)} points. Varied: {html.escape(', '.join(x_label(x) for x in xs))}. "
            f"Each point is the mean \u00b1 sample standard deviation (ddof = 1) over the seeds that finished; "
            f"{measures.description}.</p>"]
    if command:
        body.append(f"<p>Made by: <code>{html.escape(command)}</code></p>")
    if few:
        body.append(f"<p><b>Warning:</b> {len(few)} point(s) have fewer than {MIN_SEEDS} seeds: "
                    + ", ".join(html.escape(", ".join(_fmt(v) for v in p["x"])) + f" (n = {p['n']})" for p in few) + "</p>")
    for caption, png in figs:
        body.append(pages.figure_html("", caption, png))
    head = lead + [x_label(x) for x in xs] + ["seeds"] + [f"{q} [{measures.unit(q)}]" for q in TABULATED]
    body.append("<h2>Points (mean \u00b1 s.d. over seeds)</h2>")
    body.append(_html_table(head, [[html.escape(v) for v in series(p)] + [html.escape(_fmt(v)) for v in p["x"]] + [str(p["n"])]
                                   + [f"{_fmt(p['mean'][q])} \u00b1 {_fmt(p['std'][q], 2)}" for q in TABULATED]
                                   for p in points]))
    body.append("<h2>Rows not in the means</h2>")
    if bad:
        body.append(_html_table(["row", "state", "error"],
                                [[html.escape(r.description), html.escape(r.state), html.escape(r.error)] for r in bad]))
    else:
        body.append("<p>none: every row finished and settled.</p>")
    body.append("<h2>Every row</h2>")
    body.append(_html_table(["row", "state"] + lead + [x_label(x) for x in xs] + ["seed"] + list(TABULATED[:4])
                            + ["simulated time [s]", "wall time [s]", "run folder"],
                            [[html.escape(r.description), html.escape(r.state)] + [html.escape(v) for v in series(r)]
                             + [html.escape(_fmt(v)) for v in r.x]
                             + [html.escape(str(r.seed))] + [_fmt(r.numbers.get(q)) for q in TABULATED[:4]]
                             + [_fmt(r.provenance.get("simulated_time_s"), 3), _fmt(r.provenance.get("wall_time_s"), 3),
                                f"<code>{html.escape(os.path.relpath(r.folder, ROOT) if r.folder else '')}</code>"]
                             for r in rows]))
    for name, text in table_texts:
        body.append(f"<h2>The table <code>{html.escape(name)}</code></h2><pre>" + html.escape(text) + "</pre>")
    scenes = sorted({r.scene_path for r in rows if r.scene_path})
    for s in scenes:
        if os.path.exists(s):
            with open(s) as fh:
                body.append(f"<h2>Scene <code>{html.escape(os.path.relpath(s, ROOT))}</code></h2><pre>"
                            + html.escape(fh.read()) + "</pre>")
    return pages.write_page(os.path.join(report_dir, "index.html"), title, body)


def print_summary(rows, points, xs, stream=None, plotted=PLOTTED):
    """The points and, last, every row left out of the means with its state and error."""
    stream = stream or sys.stdout
    print(f"{len(rows)} rows, {sum(r.ok for r in rows)} finished, {len(points)} points; x = {', '.join(xs)}", file=stream)
    for p in points:
        print("  " + (f"{p['series']}: " if p.get("series") else "") + ", ".join(f"{x} = {_fmt(v)}" for x, v in zip(xs, p["x"])) + f"  n = {p['n']}  "
              + "  ".join(f"{q} {_fmt(p['mean'][q])} \u00b1 {_fmt(p['std'][q], 2)}" for q, _, _ in plotted), file=stream)
    bad = not_finished(rows)
    if bad:
        print(f"{len(bad)} rows not finished (left out of the means):", file=stream)
    for r in bad:
        print(f"  [{r.state}] {r.description} (table line {r.line}): {r.error}", file=stream)
