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
from .geometry import minimum_image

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


TRIAL_BLOCK = 8
"""Candidate positions ``place_group`` tests against the placed spheres at once."""


def place_group(radii, low, high, rng, periodic_lengths=(0.0, 0.0), existing_positions=None,
                existing_radii=None, max_attempts=200, inset=None):
    """Positions for spheres of ``radii`` inside [low + r, high - r] in z and in x, y where
    ``inset`` (x, y) is True (default: along the non-periodic axes), [low, high] elsewhere,
    without overlap (periodic images along ``periodic_lengths``).  Returns (positions (k, 3),
    placed index array, deferred index array)."""
    radii = np.asarray(radii, float)
    low, high = np.asarray(low, float), np.asarray(high, float)
    per = np.asarray(periodic_lengths, float)
    inset = (not per[0], not per[1]) if inset is None else inset
    pos_list = [] if existing_positions is None else list(np.asarray(existing_positions, float).reshape(-1, 3))
    rad_list = [] if existing_radii is None else list(np.asarray(existing_radii, float))
    pos = np.array(pos_list).reshape(-1, 3)
    rad = np.array(rad_list)
    placed, deferred, out = [], [], []
    for k, r in enumerate(radii):
        lo = low + np.array([r if inset[0] else 0.0, r if inset[1] else 0.0, r])
        hi = high - np.array([r if inset[0] else 0.0, r if inset[1] else 0.0, r])
        if np.any(hi < lo):
            deferred.append(k)
            continue
        trials = lo + rng.random((max_attempts, 3)) * (hi - lo)
        ok_at = None
        if len(pos) == 0:
            ok_at = 0
        else:
            # the first free candidate, testing the candidates against all placed spheres a block
            # at a time (the first block almost always holds one: testing all max_attempts at
            # once cost 3 % of a 1600-sphere fast run); the same candidates, the same choice
            for start in range(0, max_attempts, TRIAL_BLOCK):
                block = trials[start:start + TRIAL_BLOCK]
                d = minimum_image(block[:, None, :] - pos[None, :, :], per[:2])
                hits = np.flatnonzero(np.all(np.einsum("ijk,ijk->ij", d, d) >= (rad[None, :] + r) ** 2, axis=1))
                if len(hits):
                    ok_at = start + int(hits[0])
                    break
        if ok_at is None:
            deferred.append(k)
            continue
        p = trials[ok_at]
        pos = np.vstack([pos, p])
        rad = np.append(rad, r)
        placed.append(k)
        out.append(p)
    return np.array(out).reshape(-1, 3), np.array(placed, int), np.array(deferred, int)
