"""Plots of beds (matplotlib, Agg backend, PNG): side view, phi(z), Z histogram, g(r), PSD, KE*.

Every function draws into a matplotlib ``Axes`` given by the caller and returns what it drew,
so figures can be composed freely.  The quantity plots (``plot_packing_profile``,
``plot_coordination_histogram``, ``plot_pair_correlation``, ``plot_size_distribution``,
``plot_kinetic_energy``) take one bed or a list of beds to overlay, with ``labels``; an item
may also be the already computed object (e.g. a computed ``PackingProfile``) so nothing is
computed twice.  ``side_view`` shows one bed (overlaid spheres would hide each other).

Lengths are drawn in a unit chosen from the size of the bed (um below 1 cm, mm below 1 m)
unless ``unit`` is given as (factor, name), e.g. ``(1e6, "um")``.
"""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib import colors as mcolors  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402

_AXES = {"x": 0, "y": 1, "z": 2}


def length_unit(length: float):
    """(factor, name) to draw lengths of order ``length`` [m]: um, mm or m."""
    if length < 1e-2:
        return 1e6, "\u00b5m"
    if length < 1.0:
        return 1e3, "mm"
    return 1.0, "m"


def _per_particle(bed, color):
    """(values or None, fixed colour or None, label) for side_view's ``color``."""
    if color is None:
        return bed.diameters, None, "diameter"
    if isinstance(color, str):
        if color in ("diameters", "radii", "layers", "material_ids", "particle_ids"):
            return np.asarray(getattr(bed, color), float), None, color
        if mcolors.is_color_like(color):
            return None, color, None
        raise ValueError(f"side_view color={color!r}: must be a per-particle array of length {bed.n}, "
                         "one of 'diameters', 'radii', 'layers', 'material_ids', 'particle_ids', or a matplotlib colour")
    values = np.asarray(color, float).reshape(-1)
    if len(values) != bed.n:
        raise ValueError(f"side_view color has {len(values)} values, the bed has {bed.n} particles")
    return values, None, None


def side_view(ax, bed, color=None, axis="y", depth=None, cmap="viridis", clim=None, colorbar=True,
              color_label=None, images=True, unit=None, title=None, edgecolor="none"):
    """Draw the bed seen along ``axis`` ("y": the x-z plane, "x": the y-z plane), each sphere
    as a circle of its true radius, coloured by ``color``.

    color: None (diameter), a per-particle array of length N (e.g. ``bed.layers`` or a
    coordination number), a Bed attribute name ("layers", "material_ids", ...) or one
    matplotlib colour.  depth: (low, high) [m] along ``axis``: show only the spheres whose
    centres lie in that slab (a cut through the bed); None shows all, drawn from the back
    (largest coordinate along ``axis``) to the front.  images: along a periodic axis in the
    picture, also draw the periodic image of a sphere that crosses the box face.
    Returns the ``EllipseCollection``.

    Pitfall: a projection of a thick bed shows only its outer skin; use ``depth`` of one or
    two diameters to see the inside (wall layering, voids)."""
    if axis not in ("x", "y"):
        raise ValueError(f"side_view axis={axis!r}: must be 'x' or 'y'")
    view = _AXES[axis]
    across = 1 - view  # the horizontal axis of the picture
    values, fixed, default_label = _per_particle(bed, color)
    pos, r = bed.positions, bed.radii
    keep = np.ones(bed.n, bool)
    if depth is not None:
        lo, hi = depth
        if not hi > lo:
            raise ValueError(f"side_view depth={depth!r}: need low < high")
        keep = (pos[:, view] >= lo) & (pos[:, view] < hi)
    idx = np.flatnonzero(keep)
    idx = idx[np.argsort(-pos[idx, view], kind="stable")]
    h, z, d = pos[idx, across], pos[idx, 2], 2 * r[idx]
    vals = values[idx] if values is not None else None
    lo_h, hi_h = bed.box_low[across], bed.box_high[across]
    if images and bed.periodic[across] and len(idx):
        length = hi_h - lo_h
        extra = []
        for shift, cross in ((length, h - d / 2 < lo_h), (-length, h + d / 2 > hi_h)):
            extra.append((h[cross] + shift, z[cross], d[cross], vals[cross] if vals is not None else None))
        h = np.concatenate([h] + [e[0] for e in extra])
        z = np.concatenate([z] + [e[1] for e in extra])
        d = np.concatenate([d] + [e[2] for e in extra])
        if vals is not None:
            vals = np.concatenate([vals] + [e[3] for e in extra])
    factor, name = unit if unit is not None else length_unit(max(bed.box_lengths[across], bed.top))
    label = color_label or default_label or ""
    if vals is not None and default_label in ("diameter", "diameters", "radii"):
        vals = vals * factor  # lengths drawn in the picture's unit
        label = color_label or f"{'radius' if default_label == 'radii' else 'diameter'} [{name}]"
    coll = EllipseCollection(d * factor, d * factor, np.zeros(len(d)), units="xy",
                             offsets=np.column_stack([h, z]) * factor, offset_transform=ax.transData,
                             edgecolors=edgecolor)
    if vals is not None:
        coll.set_array(vals)
        coll.set_cmap(cmap)
        if clim is not None:
            coll.set_clim(*clim)
        elif len(vals):
            coll.set_clim(vals.min(), vals.max() if vals.max() > vals.min() else vals.min() + 1)
    else:
        coll.set_facecolor(fixed)
    ax.add_collection(coll)
    top = max(bed.top, float(np.max(z + d / 2)) if len(z) else 0.0)
    ax.set_xlim(lo_h * factor, hi_h * factor)
    ax.set_ylim(min(bed.box_low[2], 0.0) * factor, (top + 0.02 * max(top, 1e-300)) * factor)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'xyz'[across]} [{name}]")
    ax.set_ylabel(f"z [{name}]")
    if title:
        ax.set_title(title)
    if vals is not None and colorbar:
        ax.figure.colorbar(coll, ax=ax, shrink=0.8, label=label)
    return coll
