"""Geometry of a bed, engine-free (numpy/scipy only): periodicity, the minimum image, the one
search for touching spheres, and the height map of the top surface.

Periods.  A box axis is periodic with period L (the box length) or not (period 0); functions
take ``periods``, one entry per axis, 0 (or None) for a non-periodic axis, and
:func:`periods` gives them for a :class:`yadelib.bed.Bed`.

Minimum image.  Along an axis of period L a displacement d is replaced by

    d - L round(d / L),

the shortest of d + n L (n integer), in [-L/2, L/2].

Contacts.  Spheres i, j touch when their overlap delta_ij = R_i + R_j - |x_i - x_j| > -gap
(``gap`` >= 0 [m], default 0: strict overlap), |x_i - x_j| the minimum-image distance.
Candidates come from ``scipy.spatial.cKDTree.query_pairs`` within 2 R_max + gap, with the
periodic ``boxsize`` on periodic axes: each unordered pair once, i < j.  A period shorter
than twice that reach would let a pair touch through two images; this is refused.

Height map.  The x-y extent of the box is cut into nx x ny equal cells (nx = ceil(Lx /
cell_size), so the cells tile a periodic box exactly).  The height of a cell is the highest
point of any sphere surface above the cell centre (x, y):

    h(x, y) = max_i [ z_i + sqrt(r_i^2 - rho_i^2) ]   over spheres with rho_i < r_i,

rho_i the horizontal distance from the cell centre to centre i (minimum image along the
periodic axes, so a sphere straddling the boundary shows on both sides).  A cell that no
sphere covers shows the floor, h = box_low z.  With ``probe_radius`` rho > 0 the map is what a
ball of radius rho lowered vertically onto the bed touches (a stylus profilometer): h = max_i
[z_i + sqrt((r_i + rho)^2 - rho_i^2)] - rho.  Its measures (mean height, RMS roughness,
peak-to-valley) are defined in :mod:`analysis.surface`.

All lengths in the same unit (SI: m).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def periods(bed) -> np.ndarray:
    """(3,) period [m] of each axis of ``bed`` (its box length on a periodic axis, else 0)."""
    return np.where(bed.periodic, bed.box_lengths, 0.0)


def minimum_image_axis(d, length):
    """Displacements ``d`` along one axis of period ``length`` [m], reduced to the minimum
    image: d - L round(d / L)."""
    return d - length * np.round(d / length)


def minimum_image(delta, periods):
    """Displacements ``delta`` (..., k) reduced to the minimum image along every axis whose
    entry of ``periods`` (k or fewer entries, [m]) is > 0; a new array."""
    delta = np.array(delta, float)
    for ax, length in enumerate(periods):
        if length is not None and length > 0:
            delta[..., ax] = minimum_image_axis(delta[..., ax], length)
    return delta


def wrap_positions(positions, box_low, periods):
    """(positions shifted to the box's low corner and wrapped into [0, L) along periodic axes,
    the cKDTree ``boxsize``: the period on periodic axes, 0 elsewhere)."""
    p = np.asarray(positions, float) - np.asarray(box_low, float)
    boxsize = np.nan_to_num(np.array([0.0 if L is None else L for L in periods], float))
    for ax in np.flatnonzero(boxsize > 0):
        L = boxsize[ax]
        x = np.mod(p[:, ax], L)
        x[x >= L] = 0.0  # np.mod of a tiny negative number can round up to the period
        p[:, ax] = x
    return p, boxsize


def pairs_within(positions, box_low, periods, reach, reach_name="distance", verb="meet"):
    """(positions wrapped into the box, the cKDTree ``boxsize``, pairs (M, 2)) of the centres
    closer than ``reach`` [m], minimum image along periodic axes, each pair once (cKDTree's
    order).  A period shorter than 2 ``reach`` is refused: a pair could then ``verb`` through
    two images (``reach_name`` names the reach in the message)."""
    p, boxsize = wrap_positions(positions, box_low, periods)
    for ax in np.flatnonzero(boxsize > 0):
        if boxsize[ax] < 2.0 * reach:
            raise ValueError(f"the periodic length along {'xyz'[ax]} ({boxsize[ax]} m) is shorter than twice the "
                             f"{reach_name} ({reach} m): a pair could {verb} through two images")
    tree = cKDTree(p, boxsize=boxsize if np.any(boxsize > 0) else None)
    return p, boxsize, tree.query_pairs(reach, output_type="ndarray")


def sphere_contacts(positions, radii, box_low, periods, gap=0.0):
    """(pairs (M, 2) with i < j, overlaps (M,) [m]) of the touching spheres (module
    docstring): overlap R_i + R_j - |x_i - x_j| > -gap, minimum image along periodic axes;
    each contact once."""
    if not gap >= 0:
        raise ValueError(f"gap={gap!r}: must be >= 0 [m]")
    radii = np.asarray(radii, float)
    if len(radii) < 2:
        return np.zeros((0, 2), int), np.zeros(0)
    p, boxsize, pairs = pairs_within(positions, box_low, periods, 2.0 * float(np.max(radii)) + gap,
                                     "contact distance 2 R_max + gap", "touch")
    if len(pairs) == 0:
        return np.zeros((0, 2), int), np.zeros(0)
    i, j = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(minimum_image(p[j] - p[i], boxsize), axis=1)
    overlap = radii[i] + radii[j] - dist
    keep = overlap > -gap
    pairs = np.sort(pairs[keep], axis=1)
    return pairs, overlap[keep]


# --------------------------------------------------------------------------- height map

_CHUNK = 200_000  # stencil entries per batch (memory bound)


@dataclass(frozen=True)
class SurfaceMeasures:
    """Height map and its measures.  heights (nx, ny) [m]; x, y cell centres [m];
    cell_size (dx, dy) [m]; mean_height, rms_roughness, peak_to_valley [m]."""

    heights: np.ndarray
    x: np.ndarray
    y: np.ndarray
    cell_size: tuple
    mean_height: float
    rms_roughness: float
    peak_to_valley: float

    def summary(self) -> dict:
        """JSON-ready scalars (m)."""
        return {"mean_height_m": self.mean_height, "rms_roughness_m": self.rms_roughness,
                "peak_to_valley_m": self.peak_to_valley, "grid": list(self.heights.shape),
                "cell_size_m": list(self.cell_size)}


def _grid(low, high, cell_size):
    lengths = np.asarray(high, float)[:2] - np.asarray(low, float)[:2]
    if cell_size is not None and not (np.isfinite(cell_size) and cell_size > 0):
        raise ValueError(f"cell_size = {cell_size!r}: must be a finite length > 0 [m]")
    if np.any(lengths <= 0):
        raise ValueError(f"box x-y lengths {lengths.tolist()}: must be > 0")
    counts = np.maximum(1, np.ceil(lengths / cell_size - 1e-9)).astype(int)
    return lengths, counts, lengths / counts


def height_map_arrays(positions, radii, box_low, box_high, periodic, cell_size=None, probe_radius=0.0):
    """Height map (module docstring) of spheres ``positions`` (N, 3), ``radii`` (N,) [m] in
    the box [box_low, box_high] with ``periodic`` (3,) bool.  Returns (heights (nx, ny),
    x centres (nx,), y centres (ny,), (dx, dy)).  cell_size [m] defaults to r_min / 4."""
    pos = np.asarray(positions, float).reshape(-1, 3)
    r = np.asarray(radii, float).reshape(len(pos))
    low = np.asarray(box_low, float).reshape(3)
    periodic = np.asarray(periodic, bool).reshape(3)
    if cell_size is None:
        if len(r) == 0:
            raise ValueError("cell_size: give one for an empty bed (default is r_min / 4)")
        cell_size = float(r.min()) / 4.0
    lengths, (nx, ny), (dx, dy) = _grid(low, box_high, cell_size)
    heights = np.full(nx * ny, low[2])
    if not (np.isfinite(probe_radius) and probe_radius >= 0):
        raise ValueError(f"probe_radius = {probe_radius!r}: must be a finite length >= 0 [m]")
    if len(r):
        rp = r + probe_radius  # a probe ball's centre touches sphere i at distance r_i + rho
        # a fixed stencil of cells around each centre, big enough for the largest sphere
        kx, ky = int(np.ceil(rp.max() / dx)) + 1, int(np.ceil(rp.max() / dy)) + 1
        ox, oy = np.meshgrid(np.arange(-kx, kx + 1), np.arange(-ky, ky + 1), indexing="ij")
        ox, oy = ox.ravel(), oy.ravel()
        per_batch = max(1, _CHUNK // len(ox))
        for start in range(0, len(r), per_batch):
            p, rr = pos[start:start + per_batch], rp[start:start + per_batch]
            ix = np.floor((p[:, 0] - low[0]) / dx).astype(int)[:, None] + ox[None, :]
            iy = np.floor((p[:, 1] - low[1]) / dy).astype(int)[:, None] + oy[None, :]
            # displacement from the unwrapped cell centre is the minimum image
            ddx = low[0] + (ix + 0.5) * dx - p[:, 0:1]
            ddy = low[1] + (iy + 0.5) * dy - p[:, 1:2]
            cap2 = rr[:, None] ** 2 - ddx * ddx - ddy * ddy
            ok = cap2 >= 0
            for axis, idx, n in ((0, ix, nx), (1, iy, ny)):
                if periodic[axis]:
                    idx %= n
                else:
                    ok &= (idx >= 0) & (idx < n)
            flat = (ix * ny + iy)[ok]
            value = (p[:, 2:3] + np.sqrt(np.where(ok, cap2, 0.0)))[ok] - probe_radius
            order = np.lexsort((value, flat))
            flat, value = flat[order], value[order]
            last = np.r_[flat[1:] != flat[:-1], True]
            heights[flat[last]] = np.maximum(heights[flat[last]], value[last])
    x = low[0] + (np.arange(nx) + 0.5) * dx
    y = low[1] + (np.arange(ny) + 0.5) * dy
    return heights.reshape(nx, ny), x, y, (float(dx), float(dy))


def height_map(bed, cell_size=None, probe_radius=0.0):
    """Height map of a :class:`yadelib.bed.Bed`: (heights (nx, ny), x, y, (dx, dy))."""
    return height_map_arrays(bed.positions, bed.radii, bed.box_low, bed.box_high, bed.periodic,
                             cell_size, probe_radius)


def measures_of_heights(heights, x=None, y=None, cell_size=(np.nan, np.nan)) -> SurfaceMeasures:
    """Mean height, RMS roughness and peak-to-valley of a height map (equal-area cells)."""
    h = np.asarray(heights, float)
    if h.size == 0:
        raise ValueError("heights: the height map is empty")
    mean = float(h.mean())
    return SurfaceMeasures(heights=h, x=np.asarray(x) if x is not None else np.arange(h.shape[0]),
                           y=np.asarray(y) if y is not None else np.arange(h.shape[-1]),
                           cell_size=tuple(cell_size), mean_height=mean,
                           rms_roughness=float(np.sqrt(np.mean((h - mean) ** 2))),
                           peak_to_valley=float(h.max() - h.min()))


def surface_measures(bed, cell_size=None, probe_radius=0.0) -> SurfaceMeasures:
    """Height map of ``bed`` and its mean height, RMS roughness and peak-to-valley [m]."""
    heights, x, y, cells = height_map(bed, cell_size, probe_radius)
    return measures_of_heights(heights, x, y, cells)


# --------------------------------------------------------------------------- spreading tools


def rectangle_triangles(origin, u, v, max_extent):
    """Triangles (k, 3, 3) [m] tiling the rectangle origin + s u + t v (s, t in [0, 1]), cut into
    pieces whose extent along each axis is below ``max_extent`` (3 lengths [m]): a facet of a
    periodic YADE cell must stay below half the period along every axis to meet the spheres'
    periodic images."""
    origin, u, v, lim = (np.asarray(a, float) for a in (origin, u, v, max_extent))
    nu = max(1, int(np.ceil(np.max(np.abs(u) / lim))))
    nv = max(1, int(np.ceil(np.max(np.abs(v) / lim))))
    out = []
    for a in range(nu):
        for b in range(nv):
            p = origin + u * a / nu + v * b / nv
            du, dv = u / nu, v / nv
            out += [(p, p + du, p + du + dv), (p, p + du + dv, p + dv)]
    return np.array(out).reshape(-1, 3, 3)


def cylinder_triangles(center_xz, radius, y_range, angles, max_extent):
    """Triangles (k, 3, 3) [m] of a cylinder of ``radius`` along y over ``y_range``, its axis at
    ``center_xz`` (x, z), between the polar angles ``angles`` (radians from +x towards +z, one
    segment between neighbours; the vertices lie on the circle), each piece below ``max_extent``."""
    xc, zc = center_xz
    y0, y1 = y_range
    out = []
    for t0, t1 in zip(angles[:-1], angles[1:]):
        p0 = np.array([xc + radius * np.cos(t0), y0, zc + radius * np.sin(t0)])
        p1 = np.array([xc + radius * np.cos(t1), y0, zc + radius * np.sin(t1)])
        out.append(rectangle_triangles(p0, p1 - p0, (0.0, y1 - y0, 0.0), max_extent))
    return np.concatenate(out)


def recoater_triangles(recoater, x_axis, bottom, top, length_y, max_extent, segment_length):
    """The surface of a spreading tool (``yadelib.config.Recoater``) as triangles (k, 3, 3) [m],
    its axis at x = ``x_axis``, its lowest point at z = ``bottom``, across the width [0,
    ``length_y``] (periodic: the pieces, below ``max_extent``, meet the spheres' images).

    A blade is a box x in [x_axis - t/2, x_axis + t/2], z in [bottom, ``top``] (faces front, back,
    bottom, top), its lower front edge rounded with ``edge_radius`` e (a quarter cylinder, the
    box's bottom and front faces shortened by e).  A roller is a cylinder of ``radius`` R with
    its axis at (x_axis, bottom + R).  Curved surfaces have segments at most ``segment_length``
    [m] long (their chord lies within segment_length^2 / 8R of the circle)."""
    lim = np.asarray(max_extent, float)
    if recoater.kind == "roller":
        R = recoater.radius
        n = max(12, int(np.ceil(2 * np.pi * R / segment_length)))
        return cylinder_triangles((x_axis, bottom + R), R, (0.0, length_y), np.linspace(0, 2 * np.pi, n + 1), lim)
    t, e = recoater.thickness, recoater.edge_radius
    x0, x1 = x_axis - t / 2, x_axis + t / 2
    W = (0.0, length_y, 0.0)
    faces = [
        rectangle_triangles((x0, 0.0, bottom), (0.0, 0.0, top - bottom), W, lim),  # back
        rectangle_triangles((x1, 0.0, bottom + e), (0.0, 0.0, top - bottom - e), W, lim),  # front
        rectangle_triangles((x0, 0.0, bottom), (t - e, 0.0, 0.0), W, lim),  # bottom
        rectangle_triangles((x0, 0.0, top), (t, 0.0, 0.0), W, lim),  # top
    ]
    if e > 0:
        n = max(3, int(np.ceil(0.5 * np.pi * e / segment_length)))
        faces.append(cylinder_triangles((x1 - e, bottom + e), e, (0.0, length_y),
                                        np.linspace(-np.pi / 2, 0.0, n + 1), lim))
    return np.concatenate(faces)


def square_layer(length_x, length_y, diameter):
    """Centres (n, 3) [m] of a square layer of touching spheres of ``diameter`` resting on z = 0
    over x in [0, length_x] and the periodic width length_y (spacing length_y / floor(length_y /
    diameter) >= diameter across it, so the layer tiles the period)."""
    nx = max(1, int(np.floor(length_x / diameter)))
    ny = max(1, int(np.floor(length_y / diameter)))
    x = (np.arange(nx) + 0.5) * diameter
    y = (np.arange(ny) + 0.5) * (length_y / ny)
    X, Y = np.meshgrid(x, y, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, diameter / 2)])
