"""Bond-orientational order (Steinhardt): how crystalline a bed is, from the directions of its bonds.

Definition (Steinhardt, Nelson & Ronchetti, Phys. Rev. B 28, 784 (1983); the solid-like bond
of ten Wolde, Ruiz-Montero & Frenkel, J. Chem. Phys. 104, 9932 (1996)).  The bonds of sphere i
are the vectors r_ij to its neighbours j with |r_ij| < ``cutoff`` x (R_i + R_j), taken as the
minimum image along periodic axes.  With Y_lm the spherical harmonics of a bond's direction:

    q_lm(i) = (1 / n_i) sum_j Y_lm(r_ij),      q_l(i) = sqrt(4 pi / (2 l + 1) sum_m |q_lm(i)|^2)

    Q_l = sqrt(4 pi / (2 l + 1) sum_m |Q_lm|^2),   Q_lm = sum over the bonds of the counted spheres
                                                  of Y_lm / their number of bonds

Q_l is the global order (one number per bed).  q_l(i) is the local order of each sphere.
Sphere i is **crystalline** when at least ``min_solid_bonds`` of its bonds are solid-like,
i.e. d_l(i, j) = Re sum_m q_lm(i) q_lm(j)* / (|q_l(i)| |q_l(j)|) > ``solid_bond_threshold``
(0.7 and 7 at l = 6, ten Wolde et al.).

Reference values, l = 6, first shell only:
- fcc (12 neighbours): 0.5745;
- hcp (12): 0.4848;
- bcc (8): 0.6285;
- simple cubic (6): 0.3536.

In a perfect fcc, hcp or bcc lattice every sphere is crystalline. In simple cubic none is:
a sphere there has only 6 bonds, fewer than the 7 solid-like bonds the rule asks for. In a
random packing the global Q_6 falls as 1 / sqrt(bonds) (0.03-0.08 for some hundred spheres in
the suite's beds), the local q_6 lies near 0.37-0.42, and few spheres if any count as
crystalline (none in the poured reference beds; up to 15 % in disordered frictionless ones).

The default cutoff is 1.2 (R_i + R_j). It keeps the touching and nearly touching neighbours of a
dense packing and stops short of the second shell (at sqrt(2) d in fcc and sqrt(3) d in a
random packing's g(r)). A sphere with no bond has q_l = 0 and is not crystalline.

Statistics are taken over the spheres whose centres lie in the bulk window, as for Z. Their
bonds may reach spheres outside it. Positions are in m; every result is dimensionless.
"""
from __future__ import annotations

import numpy as np
from scipy.special import sph_harm

from yadelib import geometry

from ._base import Compute, result
from .packing import window_members

DEFAULT_CUTOFF = 1.2
"""Neighbour distance / (R_i + R_j): the first shell of a dense packing."""
SOLID_BOND_THRESHOLD = 0.7
MIN_SOLID_BONDS = 7


def bonds(positions, radii, box_low, periods, cutoff=DEFAULT_CUTOFF):
    """(pairs (M, 2) with i < j, bond vectors r_j - r_i (M, 3) [m], minimum image) of the
    spheres closer than ``cutoff`` x (R_i + R_j); each bond once."""
    if not cutoff > 0:
        raise ValueError(f"cutoff={cutoff!r}: must be > 0 (neighbour distance / (R_i + R_j))")
    radii = np.asarray(radii, float)
    if len(radii) < 2:
        return np.zeros((0, 2), int), np.zeros((0, 3))
    p, boxsize, pairs = geometry.pairs_within(positions, box_low, periods, 2.0 * cutoff * float(np.max(radii)),
                                              "neighbour distance 2 cutoff R_max", "bond")
    if len(pairs) == 0:
        return np.zeros((0, 2), int), np.zeros((0, 3))
    pairs = np.sort(pairs, axis=1)
    vec = geometry.minimum_image(p[pairs[:, 1]] - p[pairs[:, 0]], boxsize)
    keep = np.linalg.norm(vec, axis=1) < cutoff * (radii[pairs[:, 0]] + radii[pairs[:, 1]])
    return pairs[keep], vec[keep]


def harmonics(vectors, degree):
    """(M, 2 l + 1) complex Y_lm, m = -l..l, of the directions of ``vectors`` (M, 3)."""
    v = np.asarray(vectors, float)
    r = np.linalg.norm(v, axis=1)
    polar = np.arccos(np.clip(v[:, 2] / np.where(r > 0, r, 1.0), -1.0, 1.0))
    azimuth = np.arctan2(v[:, 1], v[:, 0])
    m = np.arange(-degree, degree + 1)
    return sph_harm(m[None, :], degree, azimuth[:, None], polar[:, None])  # scipy: (m, l, azimuth, polar)


def _invariant(qlm, degree):
    return np.sqrt(4.0 * np.pi / (2 * degree + 1) * np.sum(np.abs(qlm) ** 2, axis=-1))


class BondOrder(Compute):
    """Steinhardt order of a bed (module docstring).

    degree l (default 6), cutoff (neighbour distance / (R_i + R_j)), solid_bond_threshold,
    min_solid_bonds; window: a :class:`BulkWindow`, None for ``bulk_window(bed, **window_options)``
    or ``"all"``.

    Results: ``local`` q_l(i) and ``neighbours`` n_i of every sphere, ``crystalline`` mask,
    ``in_window``; over the window: ``global_order`` Q_l, ``mean_local`` <q_l(i)>,
    ``crystalline_fraction``, ``mean_neighbours``, ``n_counted``."""

    def __init__(self, degree=6, cutoff=DEFAULT_CUTOFF, solid_bond_threshold=SOLID_BOND_THRESHOLD,
                 min_solid_bonds=MIN_SOLID_BONDS, window=None, **window_options):
        if not (isinstance(degree, (int, np.integer)) and degree >= 1):
            raise ValueError(f"BondOrder degree={degree!r}: must be an integer >= 1")
        if not -1.0 <= solid_bond_threshold <= 1.0:
            raise ValueError(f"BondOrder solid_bond_threshold={solid_bond_threshold!r}: must be in [-1, 1]")
        if not (isinstance(min_solid_bonds, (int, np.integer)) and min_solid_bonds >= 1):
            raise ValueError(f"BondOrder min_solid_bonds={min_solid_bonds!r}: must be an integer >= 1")
        self.degree, self.cutoff = int(degree), cutoff
        self.solid_bond_threshold, self.min_solid_bonds = solid_bond_threshold, int(min_solid_bonds)
        self.window_spec, self.window_options = window, window_options

    def compute(self, bed):
        n, l = bed.n, self.degree
        pairs, vec = bonds(bed.positions, bed.radii, bed.box_low, geometry.periods(bed), self.cutoff)
        i, j = (pairs[:, 0], pairs[:, 1]) if len(pairs) else (np.zeros(0, int), np.zeros(0, int))
        y = harmonics(vec, l) if len(pairs) else np.zeros((0, 2 * l + 1), complex)
        y_ji = y * (-1) ** l  # Y_lm(-r) = (-1)^l Y_lm(r)
        count = np.bincount(np.concatenate([i, j]), minlength=n).astype(float)
        qsum = np.zeros((n, 2 * l + 1), complex)
        np.add.at(qsum, i, y)
        np.add.at(qsum, j, y_ji)
        qlm = qsum / np.where(count > 0, count, 1.0)[:, None]
        local = _invariant(qlm, l)
        norm = np.where(local > 0, np.sqrt(np.sum(np.abs(qlm) ** 2, axis=1)), 1.0)
        unit = qlm / norm[:, None]
        d = np.real(np.sum(unit[i] * np.conj(unit[j]), axis=1)) if len(pairs) else np.zeros(0)
        solid = d > self.solid_bond_threshold
        solid_bonds = np.bincount(np.concatenate([i[solid], j[solid]]), minlength=n)
        crystalline = (solid_bonds >= self.min_solid_bonds) & (count > 0)
        _, inside = window_members(bed, self.window_spec, self.window_options, "BondOrder")
        counted = inside.sum()
        bonds_in = count[inside].sum()
        self._global_order = float(_invariant(qsum[inside].sum(axis=0) / bonds_in, l)) if bonds_in > 0 else float("nan")
        self._mean_local = float(local[inside].mean()) if counted else float("nan")
        self._crystalline_fraction = float(crystalline[inside].mean()) if counted else float("nan")
        self._mean_neighbours = float(count[inside].mean()) if counted else float("nan")
        self._local, self._neighbours, self._crystalline, self._in_window = local, count.astype(int), crystalline, inside
        self._n_counted = int(counted)
        self._computed = True
        return self

    local = result("local", "q_l(i) of every sphere [-]")
    neighbours = result("neighbours", "n_i, bonds of every sphere")
    crystalline = result("crystalline", "mask: at least min_solid_bonds solid-like bonds")
    in_window = result("in_window", "mask of the spheres counted")
    n_counted = result("n_counted", "spheres counted (centres in the window)")
    global_order = result("global_order", "Q_l over the bonds of the counted spheres [-]")
    mean_local = result("mean_local", "<q_l(i)> over the counted spheres [-]")
    crystalline_fraction = result("crystalline_fraction", "share of the counted spheres that are crystalline [-]")
    mean_neighbours = result("mean_neighbours", "<n_i> over the counted spheres")


def bond_order(bed, degree=6, cutoff=DEFAULT_CUTOFF, **window_options) -> dict:
    """{"global_q6", "mean_local_q6", "crystalline_fraction", "mean_neighbours", "n_counted"} of
    ``bed`` (keys carry the degree: q4 for degree 4)."""
    b = BondOrder(degree=degree, cutoff=cutoff, **window_options).compute(bed)
    return {f"global_q{degree}": b.global_order, f"mean_local_q{degree}": b.mean_local,
            "crystalline_fraction": b.crystalline_fraction, "mean_neighbours": b.mean_neighbours,
            "n_counted": b.n_counted}
