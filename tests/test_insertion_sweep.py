"""The collider's re-sort after a large group (yadelib.deposition.sweep_axis, engine.step_sweeping_along).

YADE's InsertionSortCollider re-sorts from scratch when the bounds added since its last run
exceed deposition.YADE_RESORT_FRACTION of those it holds, and then sweeps along its sort axis
(z); in a periodic box much wider than the occupied height the deposition has that one sweep
go along x or y instead.  Checked here:

* engine-free: locality.sweep_tests counts the pairs a sweep tests, and insertion_sort_tests
  those of an insertion sort, as brute forces do;
* YADE's threshold is the one read in its source (numReinit, its count of re-sorts, goes up
  exactly when yade_resorts says so, on both sides of 20 %);
* a group inserted in a wide box over a layer of spheres resting on the floor, re-sorted along
  a lateral axis (after a group YADE re-sorts after, and after one it would insertion-sort, for
  which the re-sort is asked for), has the same interactions (the floor's included) and the same spheres, bit for
  bit (free fall, one contact each on the floor), as the same run swept along z, with every
  particle inserted once and the sort axis back on z;
* the floor's interactions, which a lateral sweep misses (the floor is wider than the cell),
  are restored: without that step spheres resting near the floor have none, with it they all
  have one and none falls through.
* a re-sort the suite makes (engine.step_sweeping_along, a fresh collider) leaves every bound
  in YADE's lists at its body's bound (coordinate + period x cell length), along z and sideways,
  and so do the collider runs after it; a re-sort by the collider in place (YADE's own, or
  ``doSort``) does not: the bounds that held a period other than 0 (spheres on the floor, whose
  lower bound is below z = 0; the floor) come out whole periods off, and the next collider runs
  carry them through the list (reports/scale/insertion.md).

Units SI.  A few seconds of YADE each.
"""
import os

import numpy as np
import pytest

from yadelib import locality

from conftest import ROOT

SMALL = os.path.join(ROOT, "tests", "scenes", "small.toml")


def test_sweep_tests_counts_the_lower_bounds_in_each_window_as_a_brute_force():
    rng = np.random.default_rng(4)
    for period in (0.0, 1.0):
        lo = rng.random(300) * (3.0 if period else 1.0) - 1.0
        width = rng.random(300) * 0.2
        wrapped = np.mod(lo, period) if period else lo
        brute = 0
        for i in range(len(lo)):
            d = wrapped - wrapped[i]
            if period:
                d = np.mod(d, period)
            brute += int(np.sum((d >= 0) & (d <= width[i]))) - 1
        assert locality.sweep_tests(lo, lo + width, period) == brute
    with pytest.raises(ValueError):
        locality.sweep_tests([0.0], [0.6], 0.5)  # a window as long as the period


def test_insertion_sort_tests_counts_the_old_upper_bounds_above_each_new_lower_bound():
    rng = np.random.default_rng(5)
    up, lo = rng.random(200) * 2.0, rng.random(50) * 2.0
    for period in (0.0, 1.0):
        u, l = (np.mod(up, period), np.mod(lo, period)) if period else (up, lo)
        assert locality.insertion_sort_tests(up, lo, period) == int(sum(np.sum(u > x) for x in l))


def _wide_scene(**over):
    from yadelib.config import load_scene

    values = {"box.length_x": 3e-3, "box.length_y": 3e-3, "insertion.group_size": 1500,
              "insertion.target_value": 1500, "insertion.z_top": 550e-6, "stopping.max_time": 1.2e-3,
              "stopping.check_interval": 4e-4}
    values.update(over)
    return load_scene(SMALL).with_overrides(values)


def _floor_layer(ys, scene, gap=0.0):
    """15 x 15 spheres (r = 25 um) 190 um apart, ``gap`` [m] above the floor (0: touching it): they
    rest or land on it and touch nothing else.  Returns their body ids."""
    grid = np.stack(np.meshgrid(np.arange(15), np.arange(15), indexing="ij"), -1).reshape(-1, 2) * 190e-6 + 100e-6
    r = np.full(len(grid), 25e-6)
    return ys.add_spheres(np.column_stack([grid, r + gap]), r, [scene.material_names[0]] * len(r))


@pytest.mark.yade
def test_yade_re_sorts_exactly_above_the_fraction_read_in_its_source():
    from yadelib import engine
    from yadelib.deposition import yade_resorts

    scene = _wide_scene()
    ys = engine.YadeScene(scene)
    O, c = engine.O, engine.collider()
    grid = np.stack(np.meshgrid(np.arange(30), np.arange(30), indexing="ij"), -1).reshape(-1, 2) * 90e-6 + 50e-6
    sites = np.column_stack([grid, np.full(len(grid), 500e-6)])
    name = [scene.material_names[0]]
    k = 99
    ys.add_spheres(sites[:k], np.full(k, 20e-6), name * k)
    O.run(1, True)
    seen = []
    for add in (11, 22, 27, 30):  # 100 bodies + 11: 11 %; 111 + 22: 19.8 %; 133 + 27: 20.3 %; 160 + 30: 18.75 %
        before, r0 = len(O.bodies), c.numReinit
        ys.add_spheres(sites[k:k + add], np.full(add, 20e-6), name * add)
        k += add
        O.run(1, True)
        seen.append((c.numReinit - r0, int(yade_resorts(before, add))))
    assert [s[0] for s in seen] == [s[1] for s in seen] == [0, 0, 1, 0]


def _deposit(tmp_path, lateral, group, monkeypatch):
    """A group inserted over a layer of 225 spheres resting on the floor, 1.2 ms run; with a
    group of 40 the collider has run once (a step) before the group comes."""
    from yadelib import deposition, engine

    calls = []
    real = engine.step_sweeping_along

    def spy(axis, force, walls, spheres):
        calls.append((axis, force))
        return real(axis, force, walls, spheres)

    monkeypatch.setattr(engine, "step_sweeping_along", spy)
    monkeypatch.setattr(deposition, "LATERAL_SWEEP_GAIN", 2.0 if lateral else float("inf"))
    scene = _wide_scene(**{"insertion.group_size": group, "insertion.target_value": group})
    ys = engine.YadeScene(scene)
    layer = _floor_layer(ys, scene)
    if group == 40:
        engine.O.run(1, True)
    run = deposition.Deposition(scene, str(tmp_path), ys=ys, first_particle_id=10000, progress=False)
    bed = run.run()
    O = engine.O
    pairs = sorted((i.id1, i.id2) for i in O.interactions.all(False))  # real and virtual
    floor = next(iter(ys.wall_ids))
    on_floor = sum(O.interactions.has(floor, b) for b in layer)
    return run, bed, calls, pairs, engine.collider(), on_floor


@pytest.mark.yade
# 1500: the collider's first run, a re-sort (the floor's pairs missed sideways, restored);
# 40 after a first step: 80 new bounds against 452, YADE would insertion-sort them
@pytest.mark.parametrize("group", [1500, 40])
def test_a_lateral_re_sort_makes_the_same_interactions_and_the_same_bed(tmp_path, monkeypatch, group):
    run, bed, calls, pairs, c, on_floor = _deposit(tmp_path / "x", True, group, monkeypatch)
    calls = list(calls)  # the second run's spy calls through the first's
    reinit, sort_axis = c.numReinit, c.sortAxis
    run_z, bed_z, calls_z, pairs_z, c_z, on_floor_z = _deposit(tmp_path / "z", False, group, monkeypatch)
    asked = group == 40  # below YADE's 20 %: the re-sort is asked for
    assert calls == [(calls[0][0], asked)] and calls[0][0] in (0, 1)  # swept sideways, once
    assert calls_z == ([] if asked else [(2, False)])  # along z: YADE's own re-sort, by a fresh collider
    assert sort_axis == c_z.sortAxis == 2  # and the sort axis back on z
    assert reinit == c_z.numReinit + asked  # YADE's own re-sorts, and the one asked for
    new = bed.particle_ids[bed.particle_ids >= 10000]
    assert run.n_inserted == group and sorted(new.tolist()) == list(range(10000, 10000 + group))  # each once
    assert on_floor == on_floor_z == 225  # every sphere of the layer has its floor
    assert len(pairs) > 225 and pairs == pairs_z  # the same potential contacts ...
    # ... and the same bed bit for bit (free fall, and one contact each on the floor: no sum to reorder)
    assert np.array_equal(bed.positions, bed_z.positions) and np.array_equal(bed.radii, bed_z.radii)


@pytest.mark.yade
def test_the_floor_interactions_a_lateral_sweep_misses_are_restored():
    from yadelib import engine

    O = engine.O
    results = {}
    for restore in (False, True):
        scene = _wide_scene()
        ys = engine.YadeScene(scene)
        ids = _floor_layer(ys, scene, gap=0.5e-6)
        floor = list(ys.wall_ids)
        if restore:
            restored = engine.step_sweeping_along(0, False, floor, ids)
        else:  # the same sweep along x, nothing restored
            c = engine.collider()
            c.sortAxis = 0
            O.run(1, True)
            c.sortAxis = engine.SORT_AXIS
            restored = 0
        with_floor = sum(O.interactions.has(floor[0], b) for b in ids)
        O.run(300, True)  # the 0.5 um gap closes: each sphere lands
        lowest = min(O.bodies[b].state.pos[2] - O.bodies[b].shape.radius for b in ids)
        results[restore] = (restored, with_floor, lowest)
    assert results[False][1] < len(ids) // 2  # the lateral sweep alone misses most floor pairs
    assert results[True][0] > 0 and results[True][1] == len(ids)  # restored: every sphere has its floor
    assert results[True][2] > -0.05 * 50e-6  # and none sank into the floor (overlap < 5 % of d)


def _bound_offsets(c, O):
    """For each axis, the largest |coordinate + period x cell length - the body's bound| [m] over
    the collider's bound lists (``InsertionSortCollider.dumpBounds``: (coordinate, id, period), the
    id negated for a lower bound)."""
    worst = []
    for axis, entries in enumerate(c.dumpBounds()):
        size, off = O.cell.size[axis], 0.0
        for coord, sid, period in entries:
            b = O.bodies[abs(sid)].bound
            # a negated id marks a lower bound; body 0 (the floor) cannot be told apart: either
            true = [b.min[axis], b.max[axis]] if sid == 0 else [b.min[axis] if sid < 0 else b.max[axis]]
            off = max(off, min(abs(coord + period * size - t) for t in true))
        worst.append(off)
    return worst


@pytest.mark.yade
@pytest.mark.parametrize("axis", [2, 1])
def test_a_re_sort_leaves_every_bound_in_its_period(axis):
    from yadelib import engine

    O = engine.O
    worst = {}
    for fresh in (True, False):
        O.reset()
        scene = _wide_scene()
        ys = engine.YadeScene(scene)
        layer = _floor_layer(ys, scene)  # on the floor: lower bounds below z = 0, period -1 along z
        O.run(1, True)  # the first sort (every period 0 before it: right)
        assert max(_bound_offsets(engine.collider(), O)) < 1e-12
        grid = np.stack(np.meshgrid(np.arange(6), np.arange(6), indexing="ij"), -1).reshape(-1, 2) * 400e-6 + 300e-6
        group = ys.add_spheres(np.column_stack([grid, np.full(len(grid), 400e-6)]), np.full(len(grid), 25e-6),
                               [scene.material_names[0]] * len(grid))  # 72 new bounds of 524: below 20 %
        if fresh:  # the suite's re-sort, asked for
            engine.step_sweeping_along(axis, True, ys.wall_ids, layer + group)
        else:  # the same re-sort by the collider in place
            c = engine.collider()
            c.sortAxis, c.doSort = axis, True
            O.run(1, True)
            c.sortAxis = engine.SORT_AXIS
        after_sort = _bound_offsets(engine.collider(), O)
        runs = engine.collider().numAction
        O.run(600, True)  # the group falls 4 um
        assert engine.collider().numAction >= runs + 2  # the collider ran again, at least twice
        worst[fresh] = (after_sort, _bound_offsets(engine.collider(), O))
    assert max(worst[True][0]) < 1e-12 and max(worst[True][1]) < 1e-12  # each bound where its body's is
    L = min(O.cell.size)
    assert worst[False][0][2] > 0.5 * L  # YADE's re-sort in place: some bounds whole periods off along z
