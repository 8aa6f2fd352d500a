"""Coordination number: contacts per particle, from geometry or from the engine's contact list.

Definition.  Two spheres i, j are in contact when their overlap
delta_ij = R_i + R_j - |x_i - x_j| > -gap, with |x_i - x_j| the minimum-image distance along
periodic axes (``gap`` >= 0 [m] is a tolerance, default 0: strict overlap > 0).  A sphere
touches the floor when delta = floor - (z_i - R_i) > -gap, and a side wall of a walled box
likewise.  From the contact list of a bed (``bed.contact_pairs``, YADE's interactions)
pairs with j >= 0 are particle contacts and j < 0 wall contacts (``yadelib.bed.FLOOR`` ...).

For each particle: Z_i = number of particle contacts, W_i = number of wall contacts.
Statistics are over the particles whose centres lie in the bulk window only (the floor layer
and the loose top have fewer contacts):

    mean Z = <Z_i>,  distribution P(Z = k),  rattlers: Z_i + W_i < 2,
    mean Z without rattlers = <Z_i> over the non-rattlers.

Each contact counts once: geometric pairs come from ``scipy.spatial.cKDTree.query_pairs``
with the periodic ``boxsize`` (one unordered pair, minimum image); a contact list is made
unique (an (i, j) listed twice or as (j, i) counts once).

Pitfalls: a lattice with exactly touching spheres has overlaps of +-1e-16: use a small gap.
Contacts from geometry and from the list differ when the engine keeps an interaction at a
small gap or when positions were rounded on output.  A periodic length shorter than twice
the contact distance (2 x 2 R_max + gap) would allow two contacts between the same pair
through different images; this is refused.

Adhesive beds (``contact.law = "hertz_mindlin_dmt"``).  The DMT force acts at overlap >= 0 only
(YADE deletes an interaction at a gap, LAMMPS' dmt touches at r < R_i + R_j), and a pair held
by adhesion alone rests at the positive overlap delta_0 where the Hertz force equals the
pull-off force (``laws.hertz_mindlin_dmt.dmt_zero_force_overlap``: 2e-8 m for 50 um PA12 at
1 mJ/m^2), so every force-carrying pair, tensile ones included, is a contact of the strict
definition (gap 0); a gap > 0 adds pairs that carry no force, as in a dry bed.  The count does
not tell tensile from compressive contacts.
"""
from __future__ import annotations

import numpy as np

from yadelib import geometry
from yadelib.bed import FLOOR, WALL_NAMES, X_HIGH, X_LOW, Y_HIGH, Y_LOW

from ._base import Compute, result
from .packing import window_members


def geometric_contacts(bed, gap=0.0):
    """(pairs (M, 2) with i < j, overlaps (M,) [m]) of the particle contacts of the bed by
    geometry (module docstring, :func:`yadelib.geometry.sphere_contacts`); each contact once."""
    return geometry.sphere_contacts(bed.positions, bed.radii, bed.box_low, geometry.periods(bed), gap)


def geometric_wall_contacts(bed, gap=0.0):
    """(particle index (K,), wall code (K,), overlap (K,) [m]) of the contacts with the floor
    (always) and with the side walls along non-periodic x, y (module docstring)."""
    if not gap >= 0:
        raise ValueError(f"gap={gap!r}: must be >= 0 [m]")
    p, r = bed.positions, bed.radii
    faces = [(FLOOR, bed.box_low[2] - (p[:, 2] - r))]
    if not bed.periodic[0]:
        faces += [(X_LOW, bed.box_low[0] - (p[:, 0] - r)), (X_HIGH, (p[:, 0] + r) - bed.box_high[0])]
    if not bed.periodic[1]:
        faces += [(Y_LOW, bed.box_low[1] - (p[:, 1] - r)), (Y_HIGH, (p[:, 1] + r) - bed.box_high[1])]
    idx, codes, overlaps = [], [], []
    for code, overlap in faces:
        hit = np.flatnonzero(overlap > -gap)
        idx.append(hit)
        codes.append(np.full(len(hit), code))
        overlaps.append(overlap[hit])
    return np.concatenate(idx), np.concatenate(codes).astype(int), np.concatenate(overlaps)


def listed_contacts(bed):
    """(particle pairs (M, 2) with i < j, wall contacts (K, 2) as (i, code)) from the bed's
    contact list, each contact once (duplicates and (j, i) repeats removed)."""
    cp = np.asarray(bed.contact_pairs, int).reshape(-1, 2)
    if len(cp) and (cp[:, 0].min() < 0 or cp[:, 0].max() >= bed.n or cp[:, 1].max() >= bed.n):
        raise ValueError("bed.contact_pairs: the first index must be a particle index 0..N-1 and the second a "
                         "particle index or a wall code < 0")
    part = cp[cp[:, 1] >= 0]
    part = np.unique(np.sort(part, axis=1), axis=0) if len(part) else np.zeros((0, 2), int)
    part = part[part[:, 0] != part[:, 1]]
    wall = cp[cp[:, 1] < 0]
    wall = np.unique(wall, axis=0) if len(wall) else np.zeros((0, 2), int)
    return part, wall


class CoordinationNumber(Compute):
    """Coordination numbers of a bed (module docstring).

    source: ``"geometry"`` (overlap > -gap) or ``"contacts"`` (the bed's contact list; an
    error if it has none).  gap [m] tolerance of the geometric test.  window: a
    :class:`BulkWindow`, or None for ``bulk_window(bed, **window_options)``; pass
    ``window="all"`` to count every particle.

    Results (per particle, all N): ``particle_contacts`` Z_i, ``wall_contacts`` W_i,
    ``floor_contacts``; ``in_window`` mask; ``pairs`` (M, 2) particle contacts.
    Statistics over the particles in the window: ``n_counted``, ``mean``, ``std``,
    ``mean_with_walls`` (<Z_i + W_i>), ``mean_without_rattlers``, ``n_rattlers``,
    ``rattler_fraction``, ``histogram`` (counts of Z = 0, 1, ..., max), ``distribution``
    (the same as fractions), ``mean_wall_contacts``; ``wall_contact_counts`` {wall name:
    number of contacts} over all particles."""

    def __init__(self, source="geometry", gap=0.0, window=None, **window_options):
        if source not in ("geometry", "contacts"):
            raise ValueError(f"CoordinationNumber source={source!r}: must be 'geometry' or 'contacts'")
        if not gap >= 0:
            raise ValueError(f"CoordinationNumber gap={gap!r}: must be >= 0 [m]")
        self.source, self.gap, self.window_spec, self.window_options = source, gap, window, window_options

    def compute(self, bed):
        n = bed.n
        if self.source == "geometry":
            pairs, _ = geometric_contacts(bed, self.gap)
            wi, wc, _ = geometric_wall_contacts(bed, self.gap)
        else:
            if len(bed.contact_pairs) == 0:
                raise ValueError("CoordinationNumber source='contacts': the bed has no contact list "
                                 "(bed.contact_pairs is empty); use source='geometry'")
            pairs, wall = listed_contacts(bed)
            wi, wc = wall[:, 0], wall[:, 1]
        z = np.bincount(pairs.ravel(), minlength=n) if len(pairs) else np.zeros(n, int)
        w = np.bincount(wi, minlength=n) if len(wi) else np.zeros(n, int)
        floor = np.bincount(wi[wc == FLOOR], minlength=n) if len(wi) else np.zeros(n, int)
        window, inside = window_members(bed, self.window_spec, self.window_options, "CoordinationNumber")
        zc, wcnt = z[inside], w[inside]
        rattler = (zc + wcnt) < 2
        self._particle_contacts, self._wall_contacts, self._floor_contacts = z, w, floor
        self._pairs, self._in_window, self._window = pairs, inside, window
        self._n_counted = int(inside.sum())
        nonempty = self._n_counted > 0
        self._mean = float(zc.mean()) if nonempty else float("nan")
        self._std = float(zc.std()) if nonempty else float("nan")
        self._mean_with_walls = float((zc + wcnt).mean()) if nonempty else float("nan")
        self._mean_wall_contacts = float(wcnt.mean()) if nonempty else float("nan")
        self._n_rattlers = int(rattler.sum())
        self._rattler_fraction = self._n_rattlers / self._n_counted if nonempty else float("nan")
        self._mean_without_rattlers = float(zc[~rattler].mean()) if np.any(~rattler) else float("nan")
        self._histogram = np.bincount(zc, minlength=1) if nonempty else np.zeros(1, int)
        self._distribution = self._histogram / max(1, self._n_counted)
        self._wall_contact_counts = {WALL_NAMES[c]: int(np.count_nonzero(wc == c)) for c in sorted(WALL_NAMES, reverse=True)}
        self._computed = True
        return self

    particle_contacts = result("particle_contacts", "Z_i, particle contacts of each particle")
    wall_contacts = result("wall_contacts", "W_i, wall contacts of each particle (floor included)")
    floor_contacts = result("floor_contacts", "floor contacts of each particle")
    pairs = result("pairs", "particle contacts (M, 2), i < j")
    in_window = result("in_window", "mask of the particles counted")
    window = result("window", "the BulkWindow (None for window='all')")
    n_counted = result("n_counted", "particles counted (centres in the window)")
    mean = result("mean", "mean coordination number <Z_i> [-]")
    std = result("std", "standard deviation of Z_i [-]")
    mean_with_walls = result("mean_with_walls", "<Z_i + W_i> [-]")
    mean_wall_contacts = result("mean_wall_contacts", "<W_i> [-]")
    mean_without_rattlers = result("mean_without_rattlers", "<Z_i> over particles with Z_i + W_i >= 2 [-]")
    n_rattlers = result("n_rattlers", "particles with Z_i + W_i < 2")
    rattler_fraction = result("rattler_fraction", "n_rattlers / n_counted [-]")
    histogram = result("histogram", "counts of Z = 0, 1, 2, ...")
    distribution = result("distribution", "fractions of Z = 0, 1, 2, ...")
    wall_contact_counts = result("wall_contact_counts", "contacts per wall, all particles")
