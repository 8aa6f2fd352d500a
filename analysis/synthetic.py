"""Synthetic beds with known answers, for tests and benchmarks (periodic in x, y, floor at z = 0).

- ``simple_cubic_bed``: spheres of radius a/2 on a cubic lattice of spacing a:
  phi = pi/6, Z = 6 (each sphere touches its 6 neighbours exactly).
- ``fcc_bed``: face-centred cubic, cubic cell a, radius a / (2 sqrt 2): phi = pi / (3 sqrt 2),
  Z = 12, neighbour shells at a/sqrt(2) * sqrt(m), m = 1, 2, 3, 4, ...
- ``ideal_gas_bed``: centres uniform at random in a slab (spheres overlap freely): g(r) = 1.

The lowest layer of a lattice touches the floor (z = r).  Touching lattice spheres have
overlap 0 up to rounding: count their contacts with a small gap tolerance.
"""
from __future__ import annotations

import math

import numpy as np

from yadelib.bed import Bed

SIMPLE_CUBIC_PACKING_FRACTION = math.pi / 6.0
FCC_PACKING_FRACTION = math.pi / (3.0 * math.sqrt(2.0))


def _lattice_bed(basis, cells, a, radius, height_factor=2.0, **kwargs):
    nx, ny, nz = cells
    grid = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    pos = ((grid[:, None, :] + np.asarray(basis)[None, :, :]) * a).reshape(-1, 3)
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
    basis = [[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]
    return _lattice_bed(basis, cells, cell_length, cell_length / (2 * math.sqrt(2.0)), **kwargs)


def ideal_gas_bed(n, lengths=(1.0, 1.0, 1.0), radius=0.05, rng=None, radii=None) -> Bed:
    """n centres uniform in [0, Lx) x [0, Ly) x [0, H) (``lengths``), periodic in x, y, box
    twice as tall; all of radius ``radius`` or the given ``radii``."""
    rng = np.random.default_rng(0) if rng is None else rng
    lengths = np.asarray(lengths, float)
    pos = rng.random((n, 3)) * lengths
    r = np.full(n, radius) if radii is None else np.asarray(radii, float)
    return Bed(positions=pos, radii=r, box_low=[0, 0, 0], box_high=[lengths[0], lengths[1], 2 * lengths[2]],
               periodic=[True, True, False])
