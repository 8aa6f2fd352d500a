"""Packing fraction (packing density) and porosity of the bulk of a bed (seed section 3.2.3).

Definition.  In a window W (an axis-aligned box, periodic along the bed's periodic axes)

    phi = sum_i V(sphere_i intersected with W) / V(W),   porosity = 1 - phi,

with the exact volume of each sphere inside W (``analysis.volumes``), never by counting
centres: a sphere cut by a face of W counts only with its inside part.

The bulk window leaves out a margin from the floor, from the side walls of a walled box and
from the top surface, so that the wall layering and the loose top do not bias phi:

    z from floor + floor_margin  to  surface_height - top_margin,
    x, y: the whole period (periodic axes) or [wall + wall_margin, wall - wall_margin].

Margins default to ``DEFAULT_MARGIN_DIAMETERS`` (3) mean diameters.

Top surface height (``top_surface_height``): the x-y box is cut into square cells of side
``cell`` (default one mean diameter, at least one cell per axis); the height of a cell is
the highest sphere top z_i + r_i among the spheres whose centres lie in it (the floor height
for an empty cell); the surface height is the mean over the cells.  It is the mean height of
the highest points, so it sits a fraction of a diameter above the "mean" surface; the top
margin makes the window insensitive to that choice.

Pitfalls: a bed thinner than about 2 x margin + a few diameters has an empty or very thin
window (an error says so; pass smaller margins deliberately).  The periodic box lengths must
be at least one largest diameter (a sphere must not overlap its own image).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._base import Compute, result
from .volumes import sphere_box_volume

DEFAULT_MARGIN_DIAMETERS = 3.0


def mean_diameter(bed) -> float:
    """Number-mean diameter [m] of the bed's spheres."""
    if bed.n == 0:
        raise ValueError("the bed has no particles")
    return float(np.mean(bed.diameters))


def _periods(bed) -> np.ndarray:
    return np.where(bed.periodic, bed.box_lengths, 0.0)


@dataclass(frozen=True)
class BulkWindow:
    """An axis-aligned window low < x < high [m] of a bed; ``periods`` (3,) the period of
    each axis (0: not periodic).  Along a periodic axis the window may be shorter than the
    period and placed anywhere (it wraps)."""

    low: tuple
    high: tuple
    periods: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        low = np.asarray(self.low, float).reshape(3)
        high = np.asarray(self.high, float).reshape(3)
        periods = np.asarray(self.periods, float).reshape(3)
        if np.any(~(high > low)):
            raise ValueError(f"BulkWindow is empty: need low < high on every axis, got low={low.tolist()}, high={high.tolist()}")
        if np.any((periods > 0) & (high - low > periods * (1 + 1e-9))):
            raise ValueError(f"BulkWindow longer than the period along a periodic axis: {(high - low).tolist()} > {periods.tolist()}")
        object.__setattr__(self, "low", tuple(low.tolist()))
        object.__setattr__(self, "high", tuple(high.tolist()))
        object.__setattr__(self, "periods", tuple(periods.tolist()))

    @property
    def lengths(self) -> np.ndarray:
        return np.asarray(self.high) - np.asarray(self.low)

    @property
    def volume(self) -> float:
        """V(W) [m^3]."""
        return float(np.prod(self.lengths))

    def contains(self, points) -> np.ndarray:
        """Boolean mask of the points (N, 3) that lie in the window (periodic axes wrapped)."""
        p = np.asarray(points, float).reshape(-1, 3)
        low, high, periods = np.asarray(self.low), np.asarray(self.high), np.asarray(self.periods)
        inside = np.ones(len(p), bool)
        for ax in range(3):
            x = p[:, ax]
            if periods[ax] > 0:
                x = low[ax] + np.mod(x - low[ax], periods[ax])
            inside &= (x >= low[ax]) & (x < high[ax])
        return inside

    def sphere_volumes(self, positions, radii) -> np.ndarray:
        """Exact volume [m^3] of each sphere inside the window."""
        return sphere_box_volume(positions, radii, self.low, self.high, self.periods)


def cell_top_heights(bed, cell=None):
    """(x_edges, y_edges, heights) [m]: the highest sphere top z + r over the spheres whose
    centres lie in each square x-y cell of side ``cell`` (default one mean diameter); empty
    cells get the floor height.  heights has shape (len(x_edges) - 1, len(y_edges) - 1).
    A coarse, robust surface for placing the bulk window; the surface itself (sphere caps on a
    fine grid, roughness) is ``analysis.surface.height_map``."""
    if cell is None:
        cell = mean_diameter(bed)
    if not cell > 0:
        raise ValueError(f"cell_top_heights cell={cell!r}: must be > 0 [m]")
    lengths = bed.box_lengths
    counts = np.maximum(1, np.floor(lengths[:2] / cell).astype(int))
    x_edges = np.linspace(bed.box_low[0], bed.box_high[0], counts[0] + 1)
    y_edges = np.linspace(bed.box_low[1], bed.box_high[1], counts[1] + 1)
    p = bed.wrapped().positions if np.any(bed.periodic[:2]) else bed.positions
    ix = np.clip(((p[:, 0] - bed.box_low[0]) / lengths[0] * counts[0]).astype(int), 0, counts[0] - 1)
    iy = np.clip(((p[:, 1] - bed.box_low[1]) / lengths[1] * counts[1]).astype(int), 0, counts[1] - 1)
    heights = np.full(counts[0] * counts[1], bed.box_low[2])
    np.maximum.at(heights, ix * counts[1] + iy, p[:, 2] + bed.radii)
    return x_edges, y_edges, heights.reshape(counts[0], counts[1])


def top_surface_height(bed, cell=None) -> float:
    """Height [m] of the bed's top surface: the mean of ``cell_top_heights`` (see the module
    docstring)."""
    return float(np.mean(cell_top_heights(bed, cell)[2]))


def bulk_window(bed, margin=None, floor_margin=None, top_margin=None, wall_margin=None,
                surface_height=None) -> BulkWindow:
    """The bulk window of a bed (module docstring).  margin [m] (default 3 mean diameters)
    is the default of floor_margin, top_margin and wall_margin [m]; surface_height [m]
    defaults to ``top_surface_height(bed)``."""
    if margin is None:
        margin = DEFAULT_MARGIN_DIAMETERS * mean_diameter(bed)
    margins = {"margin": margin}
    for name, value in (("floor_margin", floor_margin), ("top_margin", top_margin), ("wall_margin", wall_margin)):
        margins[name] = margin if value is None else value
    for name, value in margins.items():
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"bulk_window {name}={value!r}: must be a finite length >= 0 [m]")
    if surface_height is None:
        surface_height = top_surface_height(bed)
    low = bed.box_low.astype(float).copy()
    high = bed.box_high.astype(float).copy()
    for ax in (0, 1):
        if not bed.periodic[ax]:
            low[ax] += margins["wall_margin"]
            high[ax] -= margins["wall_margin"]
            if not high[ax] > low[ax]:
                raise ValueError(f"bulk_window wall_margin={margins['wall_margin']!r} m leaves nothing of the box along "
                                 f"{'xy'[ax]} (length {bed.box_lengths[ax]} m): must be < half of it")
    low[2] = bed.box_low[2] + margins["floor_margin"]
    high[2] = surface_height - margins["top_margin"]
    if not high[2] > low[2]:
        raise ValueError(
            f"bulk_window is empty: surface height {surface_height:.6g} m - top_margin {margins['top_margin']:.6g} m "
            f"is not above floor {bed.box_low[2]:.6g} m + floor_margin {margins['floor_margin']:.6g} m; "
            "the bed is too thin for these margins (pass smaller ones)")
    return BulkWindow(low=low, high=high, periods=_periods(bed))


def window_members(bed, window, window_options, owner):
    """(the window, or None for ``"all"``; mask (N,) of the spheres whose centres lie in it) of a
    statistic's ``window`` argument: a :class:`BulkWindow`, None for
    ``bulk_window(bed, **window_options)``, or ``"all"`` (every sphere).  ``owner`` names the
    statistic in the error a bad ``window`` raises."""
    if isinstance(window, str):
        if window != "all":
            raise ValueError(f"{owner} window={window!r}: must be a BulkWindow, None or 'all'")
        return None, np.ones(bed.n, bool)
    window = window if isinstance(window, BulkWindow) else bulk_window(bed, **window_options)
    return window, window.contains(bed.positions)


class PackingFraction(Compute):
    """Packing fraction phi and porosity 1 - phi of a bed in a window (module docstring).

    window: a :class:`BulkWindow`, or None for ``bulk_window(bed, **window_options)``.

    Results: ``packing_fraction``, ``porosity``, ``window``, ``solid_volume`` [m^3] (sum of
    the sphere volumes inside the window), ``window_volume`` [m^3], ``n_centres`` (spheres
    whose centres are inside)."""

    def __init__(self, window=None, **window_options):
        self.window_spec = window
        self.window_options = window_options

    def compute(self, bed):
        window = self.window_spec if self.window_spec is not None else bulk_window(bed, **self.window_options)
        self._window = window
        self._solid_volume = float(np.sum(window.sphere_volumes(bed.positions, bed.radii))) if bed.n else 0.0
        self._window_volume = window.volume
        self._packing_fraction = self._solid_volume / self._window_volume
        self._porosity = 1.0 - self._packing_fraction
        self._n_centres = int(np.count_nonzero(window.contains(bed.positions)))
        self._computed = True
        return self

    packing_fraction = result("packing_fraction", "phi [-]")
    porosity = result("porosity", "1 - phi [-]")
    window = result("window", "the BulkWindow used")
    solid_volume = result("solid_volume", "solid volume inside the window [m^3]")
    window_volume = result("window_volume", "window volume [m^3]")
    n_centres = result("n_centres", "number of sphere centres inside the window")


def packing_fraction(bed, window=None, **window_options) -> float:
    """phi of ``bed`` in ``window`` (default: its bulk window); see :class:`PackingFraction`."""
    return PackingFraction(window, **window_options).compute(bed).packing_fraction
