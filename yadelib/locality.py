"""The order in which the spheres of a group are handed to the engine, so that bodies near in
space are near in memory (engine-free, numpy only).

``sweep_order`` (what ``yadelib.deposition`` inserts with): the stable argsort of the positions
along the collider's sort axis (z, ``yadelib.engine.SORT_AXIS``).  YADE's InsertionSortCollider
keeps the bounds sorted along that axis and creates interactions as it sweeps it, so a group in
sweep order gets its bodies in the order in which its interactions are made and walked, and the
collider's insertion sort of a new group (or of the whole scene after a load) has nothing to
swap.  Measured on the 104832-sphere tiled bed (``benchmarks/locality.py``, ``reports/scale/``):
2.28 us per particle-step in sweep order, 2.86 in Morton order, 4.26 in random order (what large
groups inserted as drawn give), and the collider's first full sort 59 s against 167 s (Morton).

``morton_order``: a space-filling (Z-order) curve over x, y, z.  Definition.  A position p inside the box [low, high) is quantised on each axis to
``BITS`` = 21 bits, q_a = floor((p_a - low_a) / (high_a - low_a) * 2^21) clipped to
[0, 2^21 - 1], and the three integers are interleaved bit by bit (x in bit 0, y in bit 1, z in
bit 2 of every triple) into one 63-bit Morton (Z-order) code; the order is the stable argsort
of the codes.  Points in one octant of the box come before those of the next, recursively, so
a run of consecutive indices covers a compact piece of space.  Along a periodic axis a
position is wrapped into [low, high) first (``periodic``).

Pitfalls.  The order is a permutation of the same positions: which spheres exist and where
does not change, only the body ids they get (``tests/test_locality.py``).  A YADE run with
another body order sums the contact forces on a body in another order, so after many steps two
runs differ by round-off grown through the packing (as any two seeds' runs differ), not by
physics.  Morton order has jumps between octants (Hilbert order has none); for the cache, what
matters is that neighbours share a line or page most of the time, which both give; YADE's
collider sweeps along one axis, which Morton order does not follow (measured above).
"""
from __future__ import annotations

import numpy as np

BITS = 21  # per axis: 3 x 21 = 63 bits in one uint64


def _spread(v: np.ndarray) -> np.ndarray:
    """Spread the low 21 bits of ``v`` (uint64) so that bit k lands on bit 3k."""
    v = v & np.uint64(0x1FFFFF)
    v = (v | (v << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
    v = (v | (v << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
    v = (v | (v << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
    v = (v | (v << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
    v = (v | (v << np.uint64(2))) & np.uint64(0x1249249249249249)
    return v


def morton_codes(positions, low, high, periodic=(False, False, False)) -> np.ndarray:
    """Morton codes (uint64, one per row of ``positions`` (k, 3) [m]) in the box [low, high) [m];
    ``periodic`` (3 booleans): the axes along which a position is wrapped into the box first."""
    p = np.asarray(positions, float).reshape(-1, 3)
    low, high = np.asarray(low, float), np.asarray(high, float)
    span = high - low
    if np.any(span <= 0):
        raise ValueError(f"morton_codes: empty box low {low.tolist()} high {high.tolist()}")
    u = (p - low) / span
    per = np.asarray(periodic, bool)
    u[:, per] = np.mod(u[:, per], 1.0)
    q = np.clip(np.floor(u * (1 << BITS)), 0, (1 << BITS) - 1).astype(np.uint64)
    return _spread(q[:, 0]) | (_spread(q[:, 1]) << np.uint64(1)) | (_spread(q[:, 2]) << np.uint64(2))


def morton_order(positions, low=None, high=None, periodic=(False, False, False)) -> np.ndarray:
    """The permutation (int array) that puts ``positions`` (k, 3) [m] in Morton order within
    [low, high) (default: their bounding box); stable, so equal codes keep their order."""
    p = np.asarray(positions, float).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, int)
    low = p.min(0) if low is None else np.asarray(low, float)
    high = p.max(0) if high is None else np.asarray(high, float)
    high = np.where(high > low, high, low + 1.0)  # a flat set (one plane, one point) still sorts
    return np.argsort(morton_codes(p, low, high, periodic), kind="stable")


def sweep_order(positions, axis: int = 2) -> np.ndarray:
    """The permutation (int array) that sorts ``positions`` (k, 3) [m] along ``axis`` (stable)."""
    p = np.asarray(positions, float).reshape(-1, 3)
    return np.argsort(p[:, axis], kind="stable")


def sweep_tests(lower, upper, period: float = 0.0) -> int:
    """The pair tests of YADE's InsertionSortCollider when it re-sorts from scratch and sweeps
    along one axis (``InsertionSortCollider::findOverlaps``): from each body's lower bound up to
    its own upper bound it calls ``handleBoundInversionPeri`` (or ``spatialOverlap``) once for
    every other body's lower bound met on the way.  Definition: the sum over bodies i of the
    number of j != i with lower_j in [lower_i, upper_i].

    ``lower``, ``upper`` (n,) [m]: the bodies' bounds along the axis (upper >= lower);
    ``period`` [m] > 0: a periodic axis, on which the bounds are wrapped into [0, period) first
    (as the collider does) and a window reaching past the period goes on from 0.  Each window
    must be shorter than the period (YADE asks the same of every body it wraps).

    Pitfall: this is the count along one axis only; the cost of a re-sort is this count times
    the cost of one test (a look-up in the interaction container and an overlap test), so
    comparing the counts of two axes compares the two sweeps."""
    lo = np.asarray(lower, float).ravel()
    hi = np.asarray(upper, float).ravel()
    if lo.shape != hi.shape or np.any(hi < lo):
        raise ValueError("sweep_tests: lower and upper must have the same length and upper >= lower")
    if len(lo) == 0:
        return 0
    width = hi - lo
    if period > 0:
        if np.any(width >= period):
            raise ValueError(f"sweep_tests: a window is not shorter than the period {period!r}")
        lo = np.mod(lo, period)
    starts = np.sort(lo)
    end = lo + width
    count = np.searchsorted(starts, np.minimum(end, period) if period > 0 else end, side="right")
    count -= np.searchsorted(starts, lo, side="left")
    if period > 0:
        past = end > period
        count[past] += np.searchsorted(starts, end[past] - period, side="right")
    return int(count.sum() - len(lo))  # each body meets its own lower bound


def insertion_sort_tests(old_upper, new_lower, period: float = 0.0) -> int:
    """The pair tests of YADE's InsertionSortCollider when bodies appended since its last run are
    insertion-sorted into its lists (fewer new bounds than its re-sort threshold): each new lower
    bound, appended after every old bound, travels down past every old bound above it and calls
    ``handleBoundInversionPeri`` at each old upper bound it passes.  Definition: the sum over new
    bodies k of the number of old bodies j with old_upper_j > new_lower_k, along one axis
    (``period`` > 0: both wrapped into [0, period) first, as the collider keeps them).

    An estimate from below: it leaves out the tests among the new bodies themselves and those of
    the wrap of a periodic list."""
    up = np.asarray(old_upper, float).ravel()
    lo = np.asarray(new_lower, float).ravel()
    if period > 0:
        up, lo = np.mod(up, period), np.mod(lo, period)
    up = np.sort(up)
    return int(np.sum(len(up) - np.searchsorted(up, lo, side="right")))
