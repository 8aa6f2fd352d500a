"""One self-contained HTML report per run: figures (embedded PNG), the numbers with their
units, and each bed's provenance and scene; for one bed or several overlaid (e.g. YADE
against LAMMPS, before and after levelling).

The file has no external references (figures are base64 ``data:`` URIs), opens in any
browser, and is written atomically (``yadelib.fileio.atomic_write``).  The numbers are those
of :func:`analysis.measure.measure` (one definition), their units and meanings from
``analysis.measure.QUANTITIES``.
"""
from __future__ import annotations

import base64
import datetime
import html
import io
import json
import math

import numpy as np

from yadelib.fileio import atomic_write

from . import plots
from .measure import QUANTITIES, BedAnalysis, analyse

_DASH = "\u2013"
_CSS = """
body { font-family: sans-serif; margin: 1.5em; max-width: 1200px; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }
th { background: #f0f0f0; } td.key, th.key { text-align: left; }
td.desc { text-align: left; color: #555; }
figure { display: inline-block; margin: 0.5em; vertical-align: top; }
figcaption { font-size: 0.85em; color: #444; max-width: 560px; }
pre { background: #f7f7f7; padding: 0.6em; font-size: 0.8em; overflow-x: auto; }
"""


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _format(value) -> str:
    if isinstance(value, bool) or value is None:
        return html.escape(str(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            return _DASH
        return f"{v:.5g}" if 1e-3 <= abs(v) < 1e5 or v == 0 else f"{v:.4e}"
    return html.escape(str(value))


def figures(analyses, labels) -> list:
    """[(title, caption, base64 PNG)] of the standard figures of the analysed beds."""
    import matplotlib.pyplot as plt

    out = []
    for a, label in zip(analyses, labels):
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        plots.side_view(ax, a.bed, title=label)
        out.append((f"Side view{': ' + label if label else ''}",
                    "All spheres seen along y, coloured by diameter.", _png(fig)))
        has_layers = a.bed.n and len(np.unique(a.bed.layers)) > 1
        if has_layers:
            fig, ax = plt.subplots(figsize=(6.5, 4.5))
            d = float(np.mean(a.bed.diameters))
            mid = 0.5 * (a.bed.box_low[1] + a.bed.box_high[1])
            plots.side_view(ax, a.bed, color="layers", depth=(mid - d, mid + d), title=label)
            out.append((f"Cut, coloured by layer{': ' + label if label else ''}",
                        "Spheres with centres within one mean diameter of the mid-plane y = L/2, coloured by "
                        "insertion layer.", _png(fig)))
    one = [lab for lab in labels] if len(labels) > 1 else None
    panels = [
        ("Packing fraction profile", "\u03c6(z) in thin slabs (exact sphere-slab volumes, whole cross-section); "
         "the bulk window is shaded.", lambda ax: plots.plot_packing_profile(ax, analyses, one)),
        ("Coordination number", "Distribution of Z (particle contacts, geometry) of the particles with centres "
         "in the bulk window.", lambda ax: plots.plot_coordination_histogram(ax, analyses, one)),
        ("Pair correlation g(r)", "References in the bulk window, ideal-gas normalisation by the searched "
         "volume.", lambda ax: plots.plot_pair_correlation(ax, analyses, one)),
    ]
    if any(len(np.unique(a.bed.radii)) > 1 for a in analyses):
        panels.append(("Pair correlation g(\u03be)", "\u03be = r / (R_i + R_j): contacts at \u03be \u2264 1 for "
                       "every size pair.", lambda ax: plots.plot_pair_correlation(ax, analyses, one, variable="xi")))
    panels += [
        ("Size distribution, number basis", "Cumulative PSD of the bed (solid) and requested (dashed).",
         lambda ax: plots.plot_size_distribution(ax, analyses, one, basis="number")),
        ("Size distribution, volume basis", "Cumulative PSD of the bed (solid) and requested (dashed).",
         lambda ax: plots.plot_size_distribution(ax, analyses, one, basis="volume")),
    ]
    if any("ke_star" in (a.bed.history or {}) for a in analyses):
        panels.append(("Kinetic energy", "KE* = KE / (N m_mean g d_mean) against time; dashed: the stopping "
                       "threshold.", lambda ax: plots.plot_kinetic_energy(ax, analyses, one)))
    for title, caption, draw in panels:
        fig, ax = plt.subplots(figsize=(6.0, 4.2))
        draw(ax)
        ax.set_title(title)
        out.append((title, caption, _png(fig)))
    return out


def _numbers_table(analyses, labels) -> str:
    keys = [k for k in QUANTITIES if any(k in a.numbers for a in analyses)]
    keys += sorted({k for a in analyses for k in a.numbers if k not in QUANTITIES})
    head = "".join(f"<th>{html.escape(lab or 'bed')}</th>" for lab in labels)
    rows = [f"<tr><th class='key'>quantity</th><th>unit</th>{head}<th class='key'>meaning</th></tr>"]
    for k in keys:
        if any(isinstance(a.numbers.get(k), (list, tuple)) for a in analyses):
            continue
        unit, desc = QUANTITIES.get(k, ("", ""))
        cells = "".join(f"<td>{_format(a.numbers[k]) if k in a.numbers else _DASH}</td>" for a in analyses)
        rows.append(f"<tr><td class='key'>{html.escape(k)}</td><td>{html.escape(unit)}</td>{cells}"
                    f"<td class='desc'>{html.escape(desc)}</td></tr>")
    return "<table>" + "\n".join(rows) + "</table>"


def _provenance(a, label) -> str:
    bed = a.bed
    parts = [f"<h3>{html.escape(label or 'bed')}</h3><p>engine: {html.escape(str(bed.engine))}, "
             f"status: {html.escape(str(bed.status))}, N = {bed.n}"]
    if bed.scene:
        try:
            from yadelib.config import scene_from_dict

            parts.append(f", scene <b>{html.escape(str(bed.scene.get('name', '')))}</b> identity "
                         f"<code>{scene_from_dict(bed.scene).identity()}</code>")
        except ValueError as exc:
            parts.append(f", scene not valid: {html.escape(str(exc))}")
    parts.append("</p>")
    parts.append("<details><summary>provenance</summary><pre>"
                 + html.escape(json.dumps(bed.provenance, indent=2, sort_keys=True, default=str)) + "</pre></details>")
    if bed.scene:
        parts.append("<details><summary>scene</summary><pre>"
                     + html.escape(json.dumps(bed.scene, indent=2, sort_keys=True, default=str)) + "</pre></details>")
    dist = a.numbers.get("coordination_distribution")
    if dist:
        parts.append("<p>P(Z = 0, 1, ...), bulk, geometry: " + ", ".join(f"{p:.3f}" for p in dist) + "</p>")
    return "\n".join(parts)


def report_html(items, labels=None, title=None, options=None) -> str:
    """The report's HTML text.  items: a Bed or BedAnalysis, or a list of them (overlaid);
    options: keyword arguments of :func:`analysis.measure.analyse` for beds."""
    if not isinstance(items, (list, tuple)):
        items = [items]
    if not items:
        raise ValueError("report: no bed given")
    options = options or {}
    analyses = [it if isinstance(it, BedAnalysis) else analyse(it, **options) for it in items]
    if labels is None:
        labels = [None] if len(analyses) == 1 else [f"{a.bed.engine} {k + 1}" for k, a in enumerate(analyses)]
    labels = list(labels)
    if len(labels) != len(analyses):
        raise ValueError(f"report labels: {len(labels)} given for {len(analyses)} beds")
    title = title or "Powder bed report" + (f": {labels[0]}" if len(labels) == 1 and labels[0] else "")
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    body = [f"<h1>{html.escape(title)}</h1>",
            f"<p>Written {stamp} by <code>analysis.report</code>. Packing parameters of seed section 3.2.3; "
            "SI units; lengths in figures as labelled.</p>",
            "<h2>Numbers</h2>", _numbers_table(analyses, labels), "<h2>Figures</h2>"]
    for fig_title, caption, png in figures(analyses, labels):
        body.append(f"<figure><img alt='{html.escape(fig_title)}' src='data:image/png;base64,{png}'>"
                    f"<figcaption><b>{html.escape(fig_title)}.</b> {html.escape(caption)}</figcaption></figure>")
    body.append("<h2>Provenance</h2>")
    body += [_provenance(a, lab) for a, lab in zip(analyses, labels)]
    if options:
        body.append("<p>analysis options: <code>" + html.escape(json.dumps(options, default=str)) + "</code></p>")
    return ("<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>" + html.escape(title) + "</title><style>"
            + _CSS + "</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def write_report(path, items, labels=None, title=None, options=None) -> str:
    """Write the report (see :func:`report_html`) to ``path`` atomically; returns the path."""
    atomic_write(path, report_html(items, labels=labels, title=title, options=options))
    return str(path)
