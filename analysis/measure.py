"""The numbers of a bed, computed in one place: ``measure(bed) -> dict``.

Everything that reports "the packing parameters of a bed" (the report, benchmarks, the
YADE-LAMMPS comparison, parameter studies) calls :func:`measure` (or :func:`analyse` for the
computed objects as well), so that every number is defined once:

- the bulk window (``analysis.packing.bulk_window``, margins of ``margin`` [m], default
  3 mean diameters, from the floor, side walls and top surface; a bed thinner than 7 mean
  diameters gets margins of (thickness - d_mean) / 2, down to 1 mean diameter, and the
  margin used is reported);
- packing fraction and porosity in it (exact sphere-window volumes);
- coordination number from geometry (``gap`` [m] tolerance) and, when the bed has a contact
  list, from it; rattlers (Z + W < 2) and wall contacts apart; particles with centres in the
  window only;
- g(r) (r_max = 3 mean diameters) first peak in mean diameters, g(xi) first peak;
- the size distribution against the scene's;
- the statistical uncertainty of phi and Z from the size of the window
  (``packing_fraction_se``, ``coordination_number_se``): a block bootstrap over lateral
  sub-windows (:func:`window_uncertainty`, ``analysis.statistics.block_bootstrap_ratio``).  A
  small window gives a large one: in a walled box of a few hundred spheres a 3 d_mean margin
  leaves ~200 spheres in the window, and Z moves by ~0.15 when the margin goes from 2 to 3
  d_mean; the report prints each number only to the digits its s.e. supports.

``QUANTITIES`` gives the unit and meaning of each key (the report's table).  Values are
plain Python numbers, strings or lists (JSON-ready).  A quantity that cannot be measured on
a bed (no contact list, no scene) is absent, not NaN; one that is measured but undefined
(e.g. no peak) is NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .coordination import CoordinationNumber
from .packing import DEFAULT_MARGIN_DIAMETERS, PackingFraction, bulk_window, mean_diameter, top_surface_height
from .pair_correlation import PairCorrelation
from .profiles import PackingProfile
from .size_distribution import bed_distribution, compare, requested_distribution
from .statistics import block_bootstrap_ratio

MIN_DEFAULT_MARGIN_DIAMETERS = 1.0
SE_BLOCK_DIAMETERS = 2.0
"""Lateral edge of the bootstrap blocks, in mean diameters (at least; the window is cut into
equal blocks): wider than the pair correlations of a bed (g(r) ~ 1 beyond ~2 d)."""

# key -> (unit, description)
QUANTITIES = {
    "engine": ("", "engine that made the bed"),
    "status": ("", "run status"),
    "n_particles": ("-", "particles in the bed"),
    "mean_diameter": ("m", "number-mean diameter"),
    "bed_height": ("m", "top surface height (mean of the height map of sphere tops)"),
    "bed_top": ("m", "highest sphere point"),
    "window_z_low": ("m", "bulk window bottom"),
    "window_z_high": ("m", "bulk window top"),
    "window_volume": ("m^3", "bulk window volume"),
    "margin": ("m", "bulk window margin from floor, walls, surface (default 3 d_mean, less in a thin bed)"),
    "n_bulk": ("-", "particles with centres in the bulk window"),
    "packing_fraction": ("-", "bulk packing fraction phi (exact sphere volumes in the window)"),
    "porosity": ("-", "bulk porosity 1 - phi"),
    "packing_fraction_profile_mean": ("-", "mean of phi(z) over the window's z range (whole cross-section)"),
    "coordination_number_mean": ("-", "mean coordination number, geometry (particle contacts)"),
    "coordination_number_std": ("-", "standard deviation of Z, geometry"),
    "coordination_number_mean_without_rattlers": ("-", "mean Z of non-rattlers, geometry"),
    "rattler_fraction": ("-", "fraction of bulk particles with < 2 contacts, geometry"),
    "wall_contacts_per_particle": ("-", "mean wall contacts of bulk particles, geometry"),
    "floor_contacts": ("-", "particles touching the floor, geometry (whole bed)"),
    "coordination_distribution": ("-", "P(Z = 0, 1, 2, ...), geometry"),
    "contact_gap": ("m", "gap tolerance of the geometric contacts"),
    "coordination_number_mean_contacts": ("-", "mean coordination number from the contact list"),
    "coordination_number_mean_without_rattlers_contacts": ("-", "mean Z of non-rattlers, contact list"),
    "rattler_fraction_contacts": ("-", "rattler fraction, contact list"),
    "floor_contacts_contacts": ("-", "floor contacts in the contact list (whole bed)"),
    "g_first_peak_position": ("d_mean", "first peak of g(r), in mean diameters"),
    "g_first_peak_height": ("-", "first peak height of g(r) (depends on the bin width)"),
    "g_bin_width": ("d_mean", "bin width of g(r)"),
    "g_xi_first_peak_position": ("-", "first peak of g(xi), xi = r / (R_i + R_j)"),
    "g_xi_first_peak_height": ("-", "first peak height of g(xi)"),
    "psd_ks_number": ("-", "KS distance bed vs requested PSD, number basis"),
    "psd_ks_volume": ("-", "KS distance bed vs requested PSD, volume basis"),
    "packing_fraction_se": ("-", "standard error of phi from the window's size (block bootstrap over lateral sub-windows)"),
    "coordination_number_se": ("-", "standard error of the mean Z from the window's size (block bootstrap)"),
    "se_blocks": ("-", "lateral sub-windows of the block bootstrap (NaN s.e. below 4)"),
    "se_block_length": ("m", "lateral edge of the bootstrap sub-windows (x, the larger of x and y)"),
}
UNCERTAINTY_OF = {"packing_fraction": "packing_fraction_se", "coordination_number_mean": "coordination_number_se"}
"""The quantities whose statistical uncertainty measure() gives, and the key of each."""
for _tag in ("bed", "requested"):
    for _basis in ("number", "volume"):
        for _q in (10, 50, 90):
            QUANTITIES[f"d{_q}_{_basis}_{_tag}"] = ("m", f"d{_q}, {_basis} basis, {_tag}")
    QUANTITIES[f"mean_diameter_{_tag}"] = ("m", f"number-mean diameter, {_tag}")
    QUANTITIES[f"sauter_diameter_{_tag}"] = ("m", f"Sauter diameter d32, {_tag}")


@dataclass
class BedAnalysis:
    """The computed objects of one bed and its numbers (see :func:`analyse`)."""

    bed: object
    numbers: dict
    window: object
    packing: PackingFraction
    profile: PackingProfile
    coordination: CoordinationNumber
    pair_correlation: PairCorrelation
    coordination_contacts: CoordinationNumber = None
    psd_bed: object = None
    psd_requested: object = None
    extra: dict = field(default_factory=dict)


def _f(x):
    x = float(x)
    return x if math.isfinite(x) else float("nan")


def lateral_blocks(window, block_length) -> list:
    """``window`` cut into nx x ny equal lateral sub-windows (``BulkWindow``, same z range and
    periods) with n = max(1, floor(L / block_length)) along each lateral axis."""
    from .packing import BulkWindow

    low, high = np.asarray(window.low), np.asarray(window.high)
    counts = [max(1, int(math.floor(L / block_length))) for L in window.lengths[:2]]
    xs, ys = (np.linspace(low[a], high[a], counts[a] + 1) for a in (0, 1))
    return [BulkWindow((xs[i], ys[j], low[2]), (xs[i + 1], ys[j + 1], high[2]), window.periods)
            for i in range(counts[0]) for j in range(counts[1])]


def _near_interval(x, low, high, reach, period):
    """Mask of the coordinates ``x`` [m] within ``reach`` of the interval [low, high] (minimum
    image along an axis of ``period`` > 0)."""
    d = x - 0.5 * (low + high)
    if period > 0:
        d = d - period * np.round(d / period)
    return np.abs(d) < 0.5 * (high - low) + reach


def block_members(positions, blocks, reach) -> list:
    """For each of ``blocks`` (``BulkWindow``s sharing one z range), the indices of the points of
    ``positions`` (N, 3) [m] within ``reach`` [m] of it along every axis (minimum image along
    its periodic axes): every sphere of radius <= reach that has volume in the block is among
    them.  Selected column by column (x, then y in the column), so the cost is
    N (columns + rows) instead of N x blocks."""
    p = np.asarray(positions, float).reshape(-1, 3)
    if not blocks:
        return []
    reach = float(reach) * (1.0 + 1e-9)
    b0 = blocks[0]
    in_z = np.flatnonzero(_near_interval(p[:, 2], b0.low[2], b0.high[2], reach, b0.periods[2]))
    columns, out = {}, []
    for b in blocks:
        key = (b.low[0], b.high[0])
        if key not in columns:
            columns[key] = in_z[_near_interval(p[in_z, 0], b.low[0], b.high[0], reach, b.periods[0])]
        col = columns[key]
        out.append(col[_near_interval(p[col, 1], b.low[1], b.high[1], reach, b.periods[1])])
    return out


def window_uncertainty(bed, window, coordination, block_length, resamples=2000) -> dict:
    """Standard errors of phi and of the mean Z in ``window`` from its size: the window cut into
    lateral sub-windows of edge >= ``block_length`` [m] (:func:`lateral_blocks`); per block the
    solid volume inside it and its volume, the contacts Z_i of the particles centred in it and
    their count; the s.e. of each ratio by ``analysis.statistics.block_bootstrap_ratio``
    (``coordination``: a computed ``CoordinationNumber`` of the bed).  Keys as ``QUANTITIES``.
    Each block reads only the spheres near it (:func:`block_members`)."""
    blocks = lateral_blocks(window, block_length)
    solid, volume, contacts, counted = [], [], [], []
    z = np.asarray(coordination.particle_contacts)
    reach = float(np.max(bed.radii)) if bed.n else 0.0
    members = block_members(bed.positions, blocks, reach)
    for b, near in zip(blocks, members):
        solid.append(float(np.sum(b.sphere_volumes(bed.positions[near], bed.radii[near]))) if len(near) else 0.0)
        volume.append(b.volume)
        inside = near[b.contains(bed.positions[near])]
        contacts.append(float(np.sum(z[inside])))
        counted.append(float(len(inside)))
    return {"packing_fraction_se": block_bootstrap_ratio(solid, volume, resamples),
            "coordination_number_se": block_bootstrap_ratio(contacts, counted, resamples),
            "se_blocks": len(blocks), "se_block_length": float(blocks[0].lengths[0])}


def analyse(bed, margin=None, gap=0.0, r_max=None, bins=150, dz=None, surface_height=None) -> BedAnalysis:
    """Compute everything about ``bed``; ``.numbers`` is :func:`measure`'s dict.

    margin [m] of the bulk window (default 3 mean diameters, less for a bed thinner than
    7 mean diameters so that the window stays one mean diameter tall, at least
    ``MIN_DEFAULT_MARGIN_DIAMETERS``; the margin used is ``numbers["margin"]``); gap [m] tolerance of the
    geometric contacts; r_max [m], bins of g(r) (default 3 mean diameters, 150 bins; at most
    half a period, and at most the margin in a walled box); dz [m]
    slab thickness of phi(z) (default mean diameter / 20); surface_height [m] (default from
    the height map)."""
    d_mean = mean_diameter(bed)
    surface = top_surface_height(bed) if surface_height is None else surface_height
    if margin is None:
        # 3 mean diameters; a thin bed keeps a window one mean diameter tall
        thickness = surface - bed.box_low[2]
        margin = min(DEFAULT_MARGIN_DIAMETERS * d_mean, 0.5 * (thickness - d_mean))
        if margin < MIN_DEFAULT_MARGIN_DIAMETERS * d_mean:
            raise ValueError(f"the bed is {thickness / d_mean:.2f} mean diameters thick: too thin for a bulk window with "
                             f"margins of {MIN_DEFAULT_MARGIN_DIAMETERS} mean diameter; pass margin= explicitly")
    window = bulk_window(bed, margin=margin, surface_height=surface)
    packing = PackingFraction(window).compute(bed)
    profile = PackingProfile(dz=dz).compute(bed)
    coord = CoordinationNumber("geometry", gap=gap, window=window).compute(bed)
    # g(r) must search no farther than half a period (minimum image) nor, in a walled box,
    # than the references' distance from the side walls (the window margin)
    caps = [3.0 * d_mean if r_max is None else r_max]
    caps += [0.5 * L for L, p in zip(bed.box_lengths[:2], bed.periodic[:2]) if p]
    if not np.all(bed.periodic[:2]):
        caps.append(margin)
    r_max = min(caps)
    pc = PairCorrelation(r_max=r_max, bins=bins, window=window).compute(bed)
    numbers = {
        "engine": bed.engine, "status": bed.status, "n_particles": int(bed.n), "mean_diameter": d_mean,
        "bed_height": surface, "bed_top": bed.top, "window_z_low": window.low[2], "window_z_high": window.high[2],
        "window_volume": window.volume, "margin": float(margin), "n_bulk": packing.n_centres,
        "packing_fraction": packing.packing_fraction, "porosity": packing.porosity,
    }
    inside = (profile.z >= window.low[2]) & (profile.z <= window.high[2])
    numbers["packing_fraction_profile_mean"] = float(np.mean(profile.packing_fraction[inside])) if np.any(inside) else float("nan")
    numbers.update({
        "coordination_number_mean": coord.mean, "coordination_number_std": coord.std,
        "coordination_number_mean_without_rattlers": coord.mean_without_rattlers,
        "rattler_fraction": coord.rattler_fraction, "wall_contacts_per_particle": coord.mean_wall_contacts,
        "floor_contacts": int(np.count_nonzero(coord.floor_contacts)),
        "coordination_distribution": coord.distribution.tolist(), "contact_gap": float(gap),
    })
    numbers.update(window_uncertainty(bed, window, coord, SE_BLOCK_DIAMETERS * d_mean))
    coord_contacts = None
    if len(bed.contact_pairs):
        coord_contacts = CoordinationNumber("contacts", window=window).compute(bed)
        numbers.update({
            "coordination_number_mean_contacts": coord_contacts.mean,
            "coordination_number_mean_without_rattlers_contacts": coord_contacts.mean_without_rattlers,
            "rattler_fraction_contacts": coord_contacts.rattler_fraction,
            "floor_contacts_contacts": int(coord_contacts.wall_contact_counts["floor"]),
        })
    pos, height = pc.first_peak()
    xi_pos, xi_height = pc.first_peak_xi()
    numbers.update({"g_first_peak_position": pos, "g_first_peak_height": height,
                    "g_bin_width": float(pc.r_edges[1] / d_mean),
                    "g_xi_first_peak_position": xi_pos, "g_xi_first_peak_height": xi_height})
    psd_bed = bed_distribution(bed)
    psd_req = requested_distribution(bed.scene) if bed.scene else None
    for key, value in compare(bed).items():
        numbers[key] = value
    numbers = {k: (_f(v) if isinstance(v, (float, np.floating)) else v) for k, v in numbers.items()}
    return BedAnalysis(bed=bed, numbers=numbers, window=window, packing=packing, profile=profile,
                       coordination=coord, pair_correlation=pc, coordination_contacts=coord_contacts,
                       psd_bed=psd_bed, psd_requested=psd_req)


def measure(bed, **options) -> dict:
    """The numbers of ``bed`` (module docstring); options as :func:`analyse`."""
    return analyse(bed, **options).numbers
