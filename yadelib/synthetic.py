"""Synthetic beds without an engine: for tests, checks and benchmarks of the analysis.

* :func:`lattice_bed` -- spheres on a simple-cubic lattice resting on the floor (known
  answers: layer heights, coordination, packing fraction pi/6).
* :func:`simple_cubic_bed` -- the same lattice with its first centres at x = y = 0, a
  spacing a and radius a/2: phi = pi/6, Z = 6 (each sphere touches its 6 neighbours exactly).
* :func:`fcc_bed` -- face-centred cubic, cubic cell a, radius a / (2 sqrt 2): phi = pi / (3
  sqrt 2), Z = 12, neighbour shells at a/sqrt(2) * sqrt(m), m = 1, 2, 3, 4, ...
* :func:`ideal_gas_bed` -- centres uniform at random in a slab (spheres overlap freely): g(r) = 1.
* :func:`defective_lattice_bed` -- a layered bed with a known top (levelling checks).
* :func:`sequential_deposition` -- a random bed built by random sequential deposition:
  each sphere falls vertically at a random (x, y) until it touches the floor or a sphere
  already placed, after trying ``n_trials`` nearby drop points and keeping the lowest
  (a cheap stand-in for rolling into a hollow).  No two spheres overlap.  The result is a
  loose random bed (packing fraction about 0.49 in the bulk with the defaults) with a rough top; it is
  not a mechanically stable packing and not a substitute for a DEM deposition.

Floor at z = 0, box [0, Lx] x [0, Ly] x [0, H], SI units, seeded by
``numpy.random.Generator``.  Engine-free (numpy only).

The lowest layer of a lattice touches the floor (z = r).  Touching lattice spheres have
overlap 0 up to rounding: count their contacts with a small gap tolerance.
"""
from __future__ import annotations

import math

import numpy as np

from .bed import Bed
from .geometry import minimum_image, minimum_image_axis


SIMPLE_CUBIC_PACKING_FRACTION = math.pi / 6.0
FCC_PACKING_FRACTION = math.pi / (3.0 * math.sqrt(2.0))


FCC_BASIS = ((0.0, 0.0, 0.0), (0.5, 0.5, 0.0), (0.5, 0.0, 0.5), (0.0, 0.5, 0.5))
"""The four sites of a face-centred cubic cell, in cell lengths."""


def lattice_sites(basis, cells, spacing) -> np.ndarray:
    """(n, 3) sites [m] of ``cells`` = (nx, ny, nz) lattice cells of side ``spacing`` [m] (a
    number, or one per axis), each holding the ``basis`` sites (in cell lengths): cell by cell,
    x slowest, then y, then z, the basis in its order within a cell."""
    nx, ny, nz = cells
    grid = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    return ((grid[:, None, :] + np.asarray(basis, float)[None, :, :]) * spacing).reshape(-1, 3)


def _lattice_bed(basis, cells, a, radius, height_factor=2.0, **kwargs):
    nx, ny, nz = cells
    pos = lattice_sites(basis, cells, a)
    pos[:, 2] += radius
    box_high = [nx * a, ny * a, height_factor * nz * a]
    return Bed(positions=pos, radii=np.full(len(pos), radius), box_low=[0, 0, 0], box_high=box_high,
               periodic=[True, True, False], **kwargs)


def simple_cubic_bed(cells=(6, 6, 12), spacing=1.0, **kwargs) -> Bed:
    """Simple cubic lattice of ``cells`` = (nx, ny, nz) spheres, spacing a [m], radius a/2."""
    return _lattice_bed([[0.0, 0.0, 0.0]], cells, spacing, 0.5 * spacing, **kwargs)


def fcc_bed(cells=(4, 4, 8), cell_length=1.0, **kwargs) -> Bed:
    """FCC lattice of ``cells`` = (nx, ny, nz) cubic cells of side a [m] (4 spheres each),
    radius a / (2 sqrt 2)."""
    return _lattice_bed(FCC_BASIS, cells, cell_length, cell_length / (2 * math.sqrt(2.0)), **kwargs)


def ideal_gas_bed(n, lengths=(1.0, 1.0, 1.0), radius=0.05, rng=None, radii=None) -> Bed:
    """n centres uniform in [0, Lx) x [0, Ly) x [0, H) (``lengths``), periodic in x, y, box
    twice as tall; all of radius ``radius`` or the given ``radii``."""
    rng = np.random.default_rng(0) if rng is None else rng
    lengths = np.asarray(lengths, float)
    pos = rng.random((n, 3)) * lengths
    r = np.full(n, radius) if radii is None else np.asarray(radii, float)
    return Bed(positions=pos, radii=r, box_low=[0, 0, 0], box_high=[lengths[0], lengths[1], 2 * lengths[2]],
               periodic=[True, True, False])


def lattice_bed(radius: float, nx: int, ny: int, nz: int, *, spacing: float = None,
                periodic: bool = True, height: float = None) -> Bed:
    """nx x ny x nz spheres of ``radius`` [m] on a simple-cubic lattice of ``spacing``
    (default 2 r: touching), the first layer resting on the floor (centres at z = r),
    layer k at z = r + k spacing.  The box is nx spacing by ny spacing, periodic in x, y
    when ``periodic``; ``height`` defaults to twice the top of the lattice."""
    if radius <= 0:
        raise ValueError(f"radius = {radius!r}: must be > 0")
    if min(nx, ny, nz) < 1:
        raise ValueError(f"nx, ny, nz = {nx}, {ny}, {nz}: must all be >= 1")
    a = 2.0 * radius if spacing is None else float(spacing)
    if a < 2.0 * radius:
        raise ValueError(f"spacing = {a!r}: must be >= 2 radius = {2 * radius!r} (no overlaps)")
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    pos = np.stack([(i.ravel() + 0.5) * a, (j.ravel() + 0.5) * a, radius + k.ravel() * a], 1)
    top = radius + (nz - 1) * a + radius
    return Bed(positions=pos, radii=np.full(len(pos), radius), box_low=[0.0, 0.0, 0.0],
               box_high=[nx * a, ny * a, 2.0 * top if height is None else height],
               periodic=[periodic, periodic, False], status="synthetic", engine="lattice")


def _rest_heights(x, y, r, pos, radii, lengths, periodic):
    """Height z at which a sphere of radius r dropped at each (x[k], y[k]) first touches the
    floor or a placed sphere."""
    z = np.full(len(x), float(r))
    if len(pos) == 0:
        return z
    dx = x[:, None] - pos[None, :, 0]
    dy = y[:, None] - pos[None, :, 1]
    if periodic:
        dx, dy = minimum_image_axis(dx, lengths[0]), minimum_image_axis(dy, lengths[1])
    reach2 = (r + radii[None, :]) ** 2 - dx * dx - dy * dy
    contact = np.where(reach2 > 0, pos[None, :, 2] + np.sqrt(np.clip(reach2, 0, None)), -np.inf)
    return np.maximum(z, contact.max(axis=1))


def sequential_deposition(radii, length_x: float, length_y: float, rng: np.random.Generator, *,
                          periodic: bool = True, n_trials: int = 60, roll_distance: float = None,
                          n_sites: int = 4, height: float = None) -> Bed:
    """A random bed of the spheres ``radii`` [m] (placed in the given order) in a
    length_x by length_y box [m], by random sequential deposition (module docstring).
    Each sphere tries ``n_trials`` drop points within ``roll_distance`` (default: 1.5 of
    its diameter) of a drop site and rests at the lowest.  The drop site is the lowest of
    ``n_sites`` random cells of a coarse map of the bed top (cells one mean diameter wide;
    1 = a uniformly random site), which keeps the top from growing columns and deep holes.
    Walled boxes keep every sphere inside x, y."""
    radii = np.asarray(radii, float).ravel()
    if len(radii) == 0 or np.any(radii <= 0):
        raise ValueError("radii: need at least one sphere, all radii > 0")
    lengths = np.array([length_x, length_y], float)
    if np.any(lengths <= 2 * radii.max()):
        raise ValueError(f"length_x, length_y = {length_x!r}, {length_y!r}: must exceed the largest diameter")
    if n_sites < 1 or n_trials < 1:
        raise ValueError(f"n_sites = {n_sites!r}, n_trials = {n_trials!r}: must be >= 1")
    pos = np.zeros((len(radii), 3))
    cells = np.maximum(1, (lengths / (2.0 * radii.mean())).astype(int))
    cell = lengths / cells
    top_map = np.zeros(cells)  # highest sphere top with its centre in each cell
    for n, r in enumerate(radii):
        reach = 3.0 * r if roll_distance is None else float(roll_distance)
        site = rng.integers(0, cells, size=(n_sites, 2))
        site = site[int(np.argmin(top_map[site[:, 0], site[:, 1]]))]
        centre = (site + rng.random(2)) * cell
        if not periodic:
            centre = np.clip(centre, r, lengths - r)
        ang = rng.random(n_trials) * 2 * np.pi
        rad = reach * np.sqrt(rng.random(n_trials))
        rad[0] = 0.0
        x = centre[0] + rad * np.cos(ang)
        y = centre[1] + rad * np.sin(ang)
        if periodic:
            x, y = np.mod(x, lengths[0]), np.mod(y, lengths[1])
        else:
            x, y = np.clip(x, r, lengths[0] - r), np.clip(y, r, lengths[1] - r)
        # only spheres within reach of the trial disc can be touched
        near = pos[:n, :2] - centre
        if periodic:
            near = minimum_image(near, lengths)
        near = np.flatnonzero(np.hypot(near[:, 0], near[:, 1]) < reach + r + radii[:n] + 1e-12)
        z = _rest_heights(x, y, r, pos[near], radii[near], lengths, periodic)
        best = int(np.argmin(z))
        pos[n] = (x[best], y[best], z[best])
        c = np.minimum((pos[n, :2] / cell).astype(int), cells - 1)
        top_map[c[0], c[1]] = max(top_map[c[0], c[1]], z[best] + r)
    top = float(np.max(pos[:, 2] + radii))
    return Bed(positions=pos, radii=radii, box_low=[0.0, 0.0, 0.0],
               box_high=[length_x, length_y, 2.0 * top if height is None else height],
               periodic=[periodic, periodic, False], status="synthetic", engine="sequential_deposition")


def defective_lattice_bed(radius: float, nx: int, ny: int, nz: int, rng: np.random.Generator, *,
                          jitter: float = 0.1, protrusion_fraction: float = 0.05,
                          adatom_fraction: float = 0.05, periodic: bool = True) -> Bed:
    """A layered bed with a known top: square layers of spheres of ``radius`` [m] (spacing
    2 r) stacked as face-centred cubic seen along [001] (layer k shifted by (r, r) when k is
    odd, layer spacing sqrt(2) r + 2 jitter r, so no vertical line of sight reaches the
    floor), every centre moved up or down by up to ``jitter`` r; then a fraction of the top
    layer raised by 0.3-0.95 r (protrusions) and spheres resting in a fraction of the
    hollows of the top layer (adatoms, each touching the highest of its four neighbours).
    Layer k has ``layers == k``, adatoms ``nz``.  ``provenance`` lists "protrusions",
    "adatoms" (indices) and "top_layer_height" (the centre plane of the unperturbed top
    layer) [m].  Walled boxes: nx, ny sites per layer without the shift wrapping."""
    if not 0 <= jitter < 1:
        raise ValueError(f"jitter = {jitter!r}: must be in [0, 1) (fraction of the radius)")
    for name, value in (("protrusion_fraction", protrusion_fraction), ("adatom_fraction", adatom_fraction)):
        if not 0 <= value <= 1:
            raise ValueError(f"{name} = {value!r}: must be in [0, 1]")
    if min(nx, ny, nz) < 2:
        raise ValueError(f"nx, ny, nz = {nx}, {ny}, {nz}: must all be >= 2")
    r = float(radius)
    a = 2.0 * r
    spacing = np.sqrt(2.0) * r + 2.0 * jitter * r
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    i, j, k = i.ravel(), j.ravel(), k.ravel()
    shift = np.where(k % 2 == 1, r, 0.0)
    z0 = r * (1.0 + jitter)
    z = z0 + k * spacing + rng.uniform(-jitter, jitter, len(k)) * r
    pos = np.stack([(i + 0.5) * a + shift, (j + 0.5) * a + shift, z], 1)
    top = np.flatnonzero(k == nz - 1)
    raised = rng.choice(top, size=int(round(protrusion_fraction * len(top))), replace=False)
    pos[raised, 2] += rng.uniform(0.3, 0.95, len(raised)) * r
    # hollow (p, q) lies between top-layer sites (p, q), (p+1, q), (p, q+1), (p+1, q+1)
    top_z = np.empty((nx, ny))
    top_z[i[top], j[top]] = pos[top, 2]
    hx, hy = (nx, ny) if periodic else (nx - 1, ny - 1)
    chosen = rng.choice(hx * hy, size=int(round(adatom_fraction * hx * hy)), replace=False)
    top_shift = r if (nz - 1) % 2 == 1 else 0.0
    ad = []
    for c in chosen:
        p, q = c % hx, c // hx
        zs = [top_z[(p + dp) % nx, (q + dq) % ny] for dp in (0, 1) for dq in (0, 1)]
        ad.append(((p + 1.0) * a + top_shift, (q + 1.0) * a + top_shift, max(zs) + np.sqrt(2.0) * r))
    ad = np.array(ad).reshape(-1, 3)
    positions = np.vstack([pos, ad])
    if periodic:
        positions[:, 0] = np.mod(positions[:, 0], nx * a)
        positions[:, 1] = np.mod(positions[:, 1], ny * a)
    layers = np.concatenate([k, np.full(len(ad), nz)])
    height = 2.0 * float(np.max(positions[:, 2]) + r)
    n_lattice = len(pos)
    return Bed(positions=positions, radii=np.full(len(positions), r), box_low=[0.0, 0.0, 0.0],
               box_high=[nx * a + (0.0 if periodic else r), ny * a + (0.0 if periodic else r), height],
               periodic=[periodic, periodic, False], layers=layers,
               status="synthetic", engine="defective_lattice",
               provenance={"protrusions": sorted(int(x) for x in raised),
                           "adatoms": list(range(n_lattice, n_lattice + len(ad))),
                           "top_layer_height": float(z0 + (nz - 1) * spacing)})
