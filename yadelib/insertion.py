"""Random placement of an insertion group without overlap (engine-free, numpy only).

The seed (section 3.2.1, Fig. 3.3): "a group of particles of desired size distribution" is
inserted "into a relatively small volume above the bed"; "the spatial distribution of
particles in this insertion volume is random".  We place the group by random sequential
addition: each particle gets up to ``max_attempts`` uniform random positions inside the
volume and takes the first that overlaps neither a particle of the group nor one already
in the volume (periodic images along periodic axes).  A particle that finds no place is
*deferred*: it is handed back and inserted with the next group, so a group that is too
dense is split, never placed overlapping.  ``check_group_fits`` refuses, before any
simulation, a group whose solid volume exceeds ``MAX_GROUP_FILL`` of the insertion volume.
"""
from __future__ import annotations

import numpy as np

from . import psd
from .geometry import minimum_image_axis

# Random sequential addition of equal spheres jams near a volume fraction of 0.38; above
# about 0.3 placement becomes slow and poly-disperse groups start to be split.
MAX_GROUP_FILL = 0.30


def particles_for_height(scene, height: float, margin: float = 0.0) -> int:
    """N = round(Lx Ly h phi_a (1 + margin) / <v>), at least 1: the particles that fill a bed
    of height h [m] at the scene's ``insertion.assumed_packing_fraction`` phi_a, plus a
    fraction ``margin``; <v> the mixture's mean particle volume [m^3]."""
    area = scene.box.length_x * scene.box.length_y
    v_mean = psd.mixture_mean_particle_volume(scene.powder)
    return max(1, int(round(area * height * scene.insertion.assumed_packing_fraction * (1 + margin) / v_mean)))


def height_of_particles(scene, n: int) -> float:
    """h = N <v> / (Lx Ly phi_a) [m]: the height of a bed of n particles at the assumed packing
    fraction (the inverse of :func:`particles_for_height`)."""
    v_mean = psd.mixture_mean_particle_volume(scene.powder)
    return n * v_mean / (scene.box.length_x * scene.box.length_y * scene.insertion.assumed_packing_fraction)


def target_particle_count(scene) -> int:
    """N of the scene's insertion target: a count, a solid volume / mean particle volume, or a
    bed height (:func:`particles_for_height`)."""
    ins = scene.insertion
    if ins.target_kind == "particles":
        return int(ins.target_value)
    if ins.target_kind == "solid_volume":
        return max(1, int(round(ins.target_value / psd.mixture_mean_particle_volume(scene.powder))))
    return particles_for_height(scene, ins.target_value)


def insertion_region(scene, z_bottom=None):
    """(low, high) corners [m] of the insertion volume: the box area (or the sub-rectangle
    ``insertion.x_min`` ... ``y_max``) between z_bottom and z_bottom + thickness.
    ``place_group`` keeps each sphere inside it (one radius from the side walls of a walled
    box and from the edges of a sub-rectangle; across the sides of a periodic one)."""
    box, ins = scene.box, scene.insertion
    zb = ins.z_bottom if z_bottom is None else z_bottom
    zt = zb + (ins.z_top - ins.z_bottom)
    x0, x1, y0, y1 = ins.lateral_bounds(box)
    return (np.array([x0, y0, zb]), np.array([x1, y1, zt]))


def region_inset(scene) -> tuple:
    """(x, y): True where ``place_group`` keeps spheres one radius inside the region's edges
    (a walled box, or a sub-rectangle on that axis); False across a periodic box's sides."""
    full = scene.insertion.full_axes()
    return tuple(scene.box.kind != "periodic" or not f for f in full)


def insertion_speeds(scene, z, z_top) -> np.ndarray:
    """Vertical velocity [m/s] of spheres inserted at heights ``z`` [m] into a volume whose top is
    ``z_top`` [m]: ``insertion.velocity`` v0 (rule ``constant``), or (rule ``pour``) the speed of
    a fall from z_top starting at v0, -sqrt(v0^2 + 2 g (z_top - z)), as LAMMPS' fix pour."""
    ins = scene.insertion
    z = np.asarray(z, float)
    if ins.velocity_rule == "constant":
        return np.full(z.shape, float(ins.velocity))
    return -np.sqrt(ins.velocity ** 2 + 2.0 * scene.gravity * (z_top - z))


def check_group_fits(scene, group_volume: float):
    """Raise ConfigError (insertion.group_size) if a group cannot be placed at random."""
    from .config import ConfigError

    ins, box = scene.insertion, scene.box
    x0, x1, y0, y1 = ins.lateral_bounds(box)
    volume = (x1 - x0) * (y1 - y0) * (ins.z_top - ins.z_bottom)
    fill = group_volume / volume
    if fill > MAX_GROUP_FILL:
        walls = ""
        if box.kind == "walled":  # the centres keep a radius from the walls: a narrow box is the cause
            walls = (f", or a wider box (box.length_x = {box.length_x:.4g} m, box.length_y = {box.length_y:.4g} m: "
                     "in a walled box the centres keep one radius from each wall)")
        raise ConfigError("insertion.group_size", ins.group_size,
                          f"a group's solid volume is {fill:.0%} of the insertion volume; random placement "
                          f"without overlap needs at most {MAX_GROUP_FILL:.0%}: use smaller groups or a taller "
                          f"insertion volume{walls}")


class _CellList:
    """Spheres hashed into cubic cells of side >= ``reach`` [m] (wrapped along the axes whose
    entry of ``periods`` is > 0), so that every sphere within ``reach`` of a point lies in the
    3 x 3 x 3 cells around the point's cell.  Along a periodic axis of length L the cells are
    L / floor(L / reach) wide (at least one cell), and a point's cell is taken of its position
    modulo L; along the other axes (and z) they are ``reach`` wide and unbounded."""

    def __init__(self, reach, periods):
        reach = float(reach) * (1.0 + 1e-9)  # a pair one reach apart in floating point is still found
        self.periods = np.zeros(3)
        self.periods[:len(periods)] = periods
        self.wrap = self.periods > 0
        self.count = np.where(self.wrap, np.maximum(np.floor(self.periods / reach), 1), 0).astype(int)
        self.width = np.where(self.wrap, self.periods / np.maximum(self.count, 1), reach)
        self.cells = {}
        # the neighbouring cells' indices along each periodic axis, wrapped, each once
        self._around = [[sorted({(i - 1) % c, i, (i + 1) % c}) for i in range(c)] if w else None
                        for w, c in zip(self.wrap, self.count)]

    def index(self, points):
        """(k, 3) list of the cells (integer triples) of ``points`` (k, 3) [m]."""
        p = np.array(points, float).reshape(-1, 3)
        w = self.wrap
        p[:, w] = np.mod(p[:, w], self.periods[w])
        i = np.floor(p / self.width).astype(np.int64)
        i[:, w] = np.minimum(i[:, w], self.count[w] - 1)  # mod can round up to L itself
        return i.tolist()

    def add(self, points, first_index):
        for k, key in enumerate(self.index(points)):
            self.cells.setdefault(tuple(key), []).append(first_index + k)

    def near(self, cell):
        """Indices of the spheres in the cells around ``cell`` (a triple of :meth:`index`), each once."""
        axes = [range(i - 1, i + 2) if a is None else a[i] for i, a in zip(cell, self._around)]
        get, found = self.cells.get, []
        for x in axes[0]:
            for y in axes[1]:
                for z in axes[2]:
                    there = get((x, y, z))
                    if there:
                        found.extend(there)
        return found


def place_group(radii, low, high, rng, periodic_lengths=(0.0, 0.0), existing_positions=None,
                existing_radii=None, max_attempts=200, inset=None):
    """Positions for spheres of ``radii`` inside [low + r, high - r] in z and in x, y where
    ``inset`` (x, y) is True (default: along the non-periodic axes), [low, high] elsewhere,
    without overlap (periodic images along ``periodic_lengths``).  Returns (positions (k, 3),
    placed index array, deferred index array).

    Each sphere draws ``max_attempts`` uniform candidates at once and takes the first whose
    squared minimum-image distance to every sphere already there (given or placed before it)
    is at least (R_i + R_j)^2.  Only the spheres in the cells around a candidate
    (:class:`_CellList`, cells at least the largest R_i + R_j wide) can fail that test, so only
    they are tested: the same draws and the same choice as testing all, at a cost that grows
    with n instead of n^2."""
    radii = np.asarray(radii, float)
    low, high = np.asarray(low, float), np.asarray(high, float)
    per = np.asarray(periodic_lengths, float)
    inset = (not per[0], not per[1]) if inset is None else inset
    old_pos = np.zeros((0, 3)) if existing_positions is None else np.asarray(existing_positions, float).reshape(-1, 3)
    old_rad = np.zeros(0) if existing_radii is None else np.asarray(existing_radii, float).reshape(-1)
    n_old = len(old_pos)
    pos = np.empty((n_old + len(radii), 3))
    rad = np.empty(n_old + len(radii))
    pos[:n_old], rad[:n_old] = old_pos, old_rad
    n = n_old
    r_reach = max(radii.max(initial=0.0), old_rad.max(initial=0.0))
    grid = _CellList(2.0 * r_reach if r_reach > 0 else 1.0, per[:2])  # zero radii overlap nothing
    grid.add(old_pos, 0)
    periodic_axes = [ax for ax in range(2) if per[ax] > 0]
    placed, deferred = [], []
    for k, r in enumerate(radii):
        lo = low + np.array([r if inset[0] else 0.0, r if inset[1] else 0.0, r])
        hi = high - np.array([r if inset[0] else 0.0, r if inset[1] else 0.0, r])
        if np.any(hi < lo):
            deferred.append(k)
            continue
        trials = lo + rng.random((max_attempts, 3)) * (hi - lo)
        ok_at = None
        if n == 0:
            ok_at = 0
        else:
            # the first free candidate, each tested against the spheres in its cells
            for t, cell in enumerate(grid.index(trials)):
                near = grid.near(cell)
                d = trials[t] - pos[near]
                for ax in periodic_axes:
                    d[:, ax] = minimum_image_axis(d[:, ax], per[ax])
                if np.all(np.einsum("ij,ij->i", d, d) >= (rad[near] + r) ** 2):
                    ok_at = t
                    break
        if ok_at is None:
            deferred.append(k)
            continue
        pos[n], rad[n] = trials[ok_at], r
        grid.add(trials[ok_at], n)
        n += 1
        placed.append(k)
    return pos[n_old:n].copy(), np.array(placed, int), np.array(deferred, int)
