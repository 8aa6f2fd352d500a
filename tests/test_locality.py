"""Locality is invisible: the orders of ``yadelib.locality`` (the sweep order the deposition
inserts with, and Morton order) change which body id a sphere gets, never which spheres exist,
where, or which contacts they make.

Engine-free: the orders are permutations; Morton order puts the eight octant corners in bit
order, wraps periodic axes and makes consecutive points near; the sweep order sorts by height.
With YADE (``tests/scenes/small.toml``, a few seconds each): a deposition whose groups are
inserted in sweep order against the same groups in the order they were drawn is the same set of
spheres (keyed by the persistent particle id, with position, radius and material) bit for bit
in free fall, and has the same contacts once the first group has landed; a settled bed loaded
into YADE in file order, in sweep order and in Morton order has the same contacts (keyed by
particle, so by position) with the same normal forces.
"""
import os

import numpy as np
import pytest

from yadelib import locality

from conftest import ROOT

SMALL = os.path.join(ROOT, "tests", "scenes", "small.toml")


def test_morton_order_of_the_octant_corners_is_x_then_y_then_z():
    corners = np.array([(x, y, z) for z in (0.25, 0.75) for y in (0.25, 0.75) for x in (0.25, 0.75)])
    shuffled = np.random.default_rng(1).permutation(8)
    order = locality.morton_order(corners[shuffled], (0, 0, 0), (1, 1, 1))
    assert np.array_equal(shuffled[order], np.arange(8))


def test_morton_order_is_a_permutation_and_keeps_neighbours_near():
    rng = np.random.default_rng(2)
    p = rng.random((4096, 3))
    order = locality.morton_order(p, (0, 0, 0), (1, 1, 1))
    assert np.array_equal(np.sort(order), np.arange(len(p)))
    step = lambda q: float(np.mean(np.linalg.norm(np.diff(q, axis=0), axis=1)))  # noqa: E731
    # random order: mean step ~0.66 of the box; Morton order: a few point spacings (4096^(-1/3) = 0.06)
    assert step(p[order]) < 0.15 * step(p)


def test_a_periodic_axis_is_wrapped_before_the_code():
    p = np.array([[0.1, 0.2, 0.3], [0.6, 0.7, 0.8]])
    shifted = p + [[3.0, -2.0, 0.0], [1.0, 1.0, 0.0]]
    a = locality.morton_codes(p, (0, 0, 0), (1, 1, 1), (True, True, False))
    b = locality.morton_codes(shifted, (0, 0, 0), (1, 1, 1), (True, True, False))
    assert np.array_equal(a, b)


def test_sweep_order_sorts_by_the_axis_and_keeps_ties_in_order():
    p = np.array([[0.0, 0.0, 3.0], [1.0, 0.0, 1.0], [2.0, 0.0, 3.0], [3.0, 0.0, 0.5]])
    assert locality.sweep_order(p, 2).tolist() == [3, 1, 0, 2]
    assert locality.sweep_order(p, 0).tolist() == [0, 1, 2, 3]


def _spheres(bed):
    """{particle id: (x, y, z, radius, material)} of a bed."""
    return {int(i): (*map(float, p), float(r), int(m))
            for i, p, r, m in zip(bed.particle_ids, bed.positions, bed.radii, bed.material_ids)}


def _contacts(bed):
    """{(particle id, particle id or wall code): normal force [N]} of a bed's contacts."""
    out = {}
    for (a, b), f in zip(bed.contact_pairs, bed.contact_normal_forces):
        ka = int(bed.particle_ids[a])
        kb = int(bed.particle_ids[b]) if b >= 0 else int(b)
        out[(min(ka, kb), max(ka, kb)) if b >= 0 else (ka, kb)] = float(f)
    return out


def _first_group(tmp_path, max_time, sort):
    from yadelib import deposition
    from yadelib.config import load_scene

    scene = load_scene(SMALL).with_overrides({"stopping.max_time": max_time})
    original = locality.sweep_order
    if not sort:  # the order the group was drawn in
        deposition.locality.sweep_order = lambda p, *a, **k: np.arange(len(p))
    try:
        run = deposition.Deposition(scene, str(tmp_path), progress=False)
        bed = run.run()
    finally:
        deposition.locality.sweep_order = original
    return bed, list(run.ys.sphere_ids), [run.ys.particle_ids[b] for b in run.ys.sphere_ids]


def test_groups_in_sweep_order_are_the_same_set_of_spheres_and_contacts(tmp_path):
    # 8 ms: both groups of the scene inserted (each in sweep order), in free fall: bit for bit
    sorted_bed, ids, pids_sorted = _first_group(tmp_path / "a", 8e-3, True)
    drawn_bed, _, pids_drawn = _first_group(tmp_path / "b", 8e-3, False)
    assert len(pids_sorted) > 75  # the second group is in
    assert sorted(pids_sorted) == sorted(pids_drawn) and pids_sorted != pids_drawn  # reordered ...
    assert _spheres(sorted_bed) == _spheres(drawn_bed)  # ... and nothing else changed
    # 10 ms: the first group lands, on the floor and on itself
    sorted_bed = _first_group(tmp_path / "c", 10e-3, True)[0]
    drawn_bed = _first_group(tmp_path / "d", 10e-3, False)[0]
    a, b = _spheres(sorted_bed), _spheres(drawn_bed)
    assert a.keys() == b.keys()
    ca, cb = _contacts(sorted_bed), _contacts(drawn_bed)
    assert any(k[1] < 0 for k in ca) and any(k[1] >= 0 for k in ca)  # floor and sphere-sphere contacts
    assert ca.keys() == cb.keys()
    assert np.allclose([ca[k] for k in ca], [cb[k] for k in ca], rtol=1e-9, atol=1e-15)
    # the force on a body with two contacts is summed in the other order: equal to round-off (4e-15 m
    # seen), not bit for bit; the difference then grows as any perturbation of a granular flow does
    # (5e-11 m at 12 ms, 2e-4 m at 15 ms seen), so later a bed is another sample, not the same bed
    worst = max(np.max(np.abs(np.subtract(a[k][:3], b[k][:3]))) for k in a)
    assert worst < 1e-12  # m (diameters 35-65 um)


@pytest.fixture(scope="module")
def settled_bed(tmp_path_factory):
    from yadelib.config import load_scene
    from yadelib.deposition import Deposition

    run = Deposition(load_scene(SMALL), str(tmp_path_factory.mktemp("small")), progress=False)
    bed = run.run()
    assert bed.status == "settled"
    return bed


def _reloaded(bed, order, steps):
    from yadelib import engine
    from yadelib.config import load_scene

    ys = engine.YadeScene(load_scene(SMALL))
    names = [bed.material_names[m] for m in bed.material_ids]
    ys.add_spheres(bed.positions[order], bed.radii[order], [names[k] for k in order],
                   particle_ids=bed.particle_ids[order])
    engine.O.run(steps, True)
    return ys.to_bed()


@pytest.mark.parametrize("order", ["sweep", "morton"])
def test_a_reordered_settled_bed_has_the_same_contacts(settled_bed, order):
    bed = settled_bed
    file_order = np.arange(bed.n)
    if order == "sweep":
        other = locality.sweep_order(bed.positions, 2)
    else:
        other = locality.morton_order(bed.positions, (0, 0, 0), tuple(bed.box_lengths), (True, True, False))
    assert not np.array_equal(other, file_order)
    for steps in (1, 200):
        a, b = _reloaded(bed, file_order, steps), _reloaded(bed, other, steps)
        ca, cb = _contacts(a), _contacts(b)
        assert len(ca) > bed.n  # a bed: more than one contact per sphere
        assert ca.keys() == cb.keys()
        assert np.allclose([ca[k] for k in ca], [cb[k] for k in ca], rtol=1e-9, atol=1e-15)
        sa, sb = _spheres(a), _spheres(b)
        assert max(np.max(np.abs(np.subtract(sa[k][:3], sb[k][:3]))) for k in sa) < 1e-14
