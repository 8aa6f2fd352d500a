"""Deposition: a small scene inserts in groups, settles, and is saved whole.

The scene is ``tests/scenes/small.toml`` (150 soft PA12 particles of the reference PSD in a
250 x 250 um periodic box, two groups dropped from 400-700 um); a walled variant and a
too-short run use the same scene through overrides.  Each deposition takes a few seconds.
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from yadelib import psd
from yadelib.bed import FLOOR, Bed
from yadelib.config import ConfigError, load_scene
from yadelib.insertion import place_group

from conftest import ROOT

SMALL = os.path.join(ROOT, "tests", "scenes", "small.toml")


def max_overlap_fraction(bed):
    """Largest sphere-sphere overlap / smaller diameter, by brute force (periodic x, y)."""
    p, r = bed.positions, bed.radii
    d = p[:, None, :] - p[None, :, :]
    for ax in np.flatnonzero(bed.periodic):
        d[..., ax] -= bed.box_lengths[ax] * np.round(d[..., ax] / bed.box_lengths[ax])
    dist = np.linalg.norm(d, axis=2)
    np.fill_diagonal(dist, np.inf)
    overlap = r[:, None] + r[None, :] - dist
    return float(np.max(overlap / (2 * np.minimum(r[:, None], r[None, :]))))


def expected_counts(scene, n):
    d, f = psd.number_fractions(scene.powder.components[0].size_distribution)
    return dict(zip(np.round(d * 1e6).astype(int), psd.largest_remainder(n, f)))


@pytest.fixture(scope="module")
def settled(tmp_path_factory):
    from yadelib.deposition import Deposition

    out = tmp_path_factory.mktemp("small")
    scene = load_scene(SMALL)
    run = Deposition(scene, str(out), progress=False)
    bed = run.run()
    unwrapped = run.ys.sphere_arrays()[0]
    return scene, bed, str(out), unwrapped


def test_small_scene_settles_with_every_particle(settled):
    scene, bed, out, _ = settled
    assert bed.status == "settled"
    assert bed.n == scene.insertion.target_value == 150
    assert bed.history["ke_star"][-1] < scene.stopping.ke_threshold
    assert bed.history["n_inserted"][-1] == 150
    assert max_overlap_fraction(bed) < scene.checks.max_overlap_fraction
    assert np.all(bed.positions[:, 2] - bed.radii > -scene.checks.max_overlap_fraction * bed.diameters)
    assert len(np.unique(bed.particle_ids)) == 150


def test_bed_height_is_that_of_a_random_packing(settled):
    scene, bed, _, _ = settled
    area = scene.box.length_x * scene.box.length_y
    solid_height = bed.volumes.sum() / area
    # a random packing of spheres has 0.5 < phi < 0.66; its top lies within a diameter above
    assert solid_height / 0.66 < bed.top < solid_height / 0.5 + bed.diameters.max()


def test_insertion_honours_the_size_distribution(settled):
    scene, bed, _, _ = settled
    sizes, counts = np.unique(np.round(bed.diameters * 1e6).astype(int), return_counts=True)
    assert dict(zip(sizes, counts)) == expected_counts(scene, 150)


def test_particles_that_cross_the_periodic_sides_come_back(settled):
    scene, bed, _, unwrapped = settled
    L = np.array([scene.box.length_x, scene.box.length_y])
    crossed = np.any((unwrapped[:, :2] < 0) | (unwrapped[:, :2] >= L), axis=1)
    assert crossed.sum() > 0  # the test means something only if some did cross
    assert np.all((bed.positions[:, :2] >= 0) & (bed.positions[:, :2] < L))
    assert bed.n == 150


def test_contact_list_is_consistent_with_the_geometry(settled):
    _, bed, _, _ = settled
    pairs = bed.contact_pairs
    assert len(pairs) > bed.n  # a settled bed is connected: Z > 2
    assert np.any(pairs[:, 1] == FLOOR)
    assert np.all(bed.contact_overlaps > 0)
    assert np.all(bed.contact_normal_forces >= 0)
    sphere = pairs[:, 1] >= 0
    i, j = pairs[sphere, 0], pairs[sphere, 1]
    d = bed.positions[i] - bed.positions[j]
    for ax in (0, 1):
        d[:, ax] -= bed.box_lengths[ax] * np.round(d[:, ax] / bed.box_lengths[ax])
    geometric = bed.radii[i] + bed.radii[j] - np.linalg.norm(d, axis=1)
    # YADE's overlap is from the last geometry update, one position update before the read-out:
    # they may differ by the relative displacement of one step, |v_i - v_j| dt (< 1 nm here)
    lag = np.linalg.norm(bed.velocities[i] - bed.velocities[j], axis=1) * bed.provenance["dt_s"]
    assert np.all(np.abs(bed.contact_overlaps[sphere] - geometric) <= lag + 1e-13)


def test_saved_bed_loads_where_yade_cannot_be_imported(settled):
    _, bed, out, _ = settled
    code = (
        "import sys, builtins\n"
        "real_import = builtins.__import__\n"
        "def guard(name, *a, **k):\n"
        "    if name == 'yade' or name.startswith('yade.'):\n"
        "        raise ImportError('yade is blocked in this test')\n"
        "    return real_import(name, *a, **k)\n"
        "builtins.__import__ = guard\n"
        f"sys.path.insert(0, {ROOT!r})\n"
        "from yadelib.bed import Bed\n"
        f"bed = Bed.load({os.path.join(out, 'bed.npz')!r})\n"
        "print(bed.n, bed.status, len(bed.contact_pairs), bed.provenance['steps'])\n"
        "assert 'yade' not in sys.modules\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    n, status, contacts, steps = res.stdout.split()
    assert (int(n), status, int(contacts), int(steps)) == (bed.n, "settled", len(bed.contact_pairs), bed.provenance["steps"])
    summary = json.load(open(os.path.join(out, "bed.json")))
    assert summary["n_particles"] == 150 and summary["status"] == "settled"


def test_provenance_records_the_run(settled):
    scene, bed, _, _ = settled
    p = bed.provenance
    for key in ("engine_version", "numpy_version", "seed", "git_commit", "dt_s", "steps", "simulated_time_s", "wall_time_s"):
        assert key in p
    assert p["seed"] == scene.seed and p["steps"] > 0 and p["simulated_time_s"] > 0
    assert bed.scene["name"] == "small"


def test_sphere_arrays_read_each_body_s_state():
    """The arrays every check reads (positions, velocities, spins, radii, masses) are those of
    the bodies, row by row in sphere_ids order."""
    from yadelib import engine

    scene = load_scene(SMALL)
    ys = engine.YadeScene(scene)
    mat = scene.powder.components[0].material
    pos = [(1.0e-4, 1.1e-4, 2.0e-4), (5.0e-5, 2.0e-4, 3.5e-4), (2.0e-4, 4.0e-5, 1.5e-4)]
    radii = [2.0e-5, 3.0e-5, 2.5e-5]
    ids = ys.add_spheres(pos, radii, [mat] * 3, velocity=-0.1)
    engine.O.bodies[ids[1]].state.vel = (0.1, 0.2, -0.3)
    engine.O.bodies[ids[2]].state.angVel = (4.0, -5.0, 6.0)
    p, v, w, r, m = ys.sphere_arrays()
    assert np.array_equal(p, np.array(pos)) and np.array_equal(r, np.array(radii))
    assert np.array_equal(v, [[0, 0, -0.1], [0.1, 0.2, -0.3], [0, 0, -0.1]])
    assert np.array_equal(w, [[0, 0, 0], [0, 0, 0], [4.0, -5.0, 6.0]])
    rho = scene.materials[mat].density
    assert np.allclose(m, 4.0 / 3.0 * np.pi * np.array(radii) ** 3 * rho, rtol=1e-12)


def test_walled_box_keeps_every_particle_inside(tmp_path):
    from yadelib.deposition import deposit

    scene = load_scene(SMALL).with_overrides({"box.kind": "walled", "box.length_x": 300e-6, "box.length_y": 300e-6})
    bed = deposit(scene, str(tmp_path), progress=False)
    assert bed.status == "settled" and bed.n == 150
    tol = scene.checks.max_overlap_fraction * bed.diameters
    for ax, length in ((0, 300e-6), (1, 300e-6)):
        assert np.all(bed.positions[:, ax] - bed.radii > -tol)
        assert np.all(bed.positions[:, ax] + bed.radii < length + tol)
    assert set(np.unique(bed.contact_pairs[:, 1][bed.contact_pairs[:, 1] < 0])) >= {FLOOR}
    assert not bed.periodic.any()


def test_a_run_that_cannot_settle_ends_not_settled_with_its_data(tmp_path):
    from yadelib.deposition import deposit

    scene = load_scene(SMALL).with_overrides({"stopping.max_time": 0.01})
    bed = deposit(scene, str(tmp_path), progress=False)
    assert bed.status == "not settled"
    assert "max_time" in bed.provenance["status_message"]
    saved = Bed.load(os.path.join(tmp_path, "bed.npz"))
    assert saved.status == "not settled" and saved.n == bed.n > 0


def test_bed_growing_into_the_insertion_volume_is_refused_before_running():
    scene = load_scene(SMALL)
    from yadelib.deposition import check_scene_runnable

    with pytest.raises(ConfigError, match=r"insertion\.z_bottom.*above the bed"):
        check_scene_runnable(scene.with_overrides({"insertion.target_value": 600}))


def test_random_placement_never_overlaps_and_defers_what_does_not_fit():
    rng = np.random.default_rng(5)
    radii = rng.choice([17.5e-6, 25e-6, 32.5e-6], 400)
    low, high = np.array([0.0, 0.0, 0.0]), np.array([200e-6, 200e-6, 200e-6])
    pos, placed, deferred = place_group(radii, low, high, rng, (200e-6, 200e-6), max_attempts=50)
    assert len(placed) + len(deferred) == 400 and len(deferred) > 0  # too dense: split, not overlapped
    r = radii[placed]
    d = pos[:, None, :] - pos[None, :, :]
    d[..., :2] -= 200e-6 * np.round(d[..., :2] / 200e-6)
    dist = np.linalg.norm(d, axis=2) + np.eye(len(r)) * 1.0
    assert np.all(dist >= r[:, None] + r[None, :] - 1e-15)
    assert np.all(pos[:, 2] - r >= 0) and np.all(pos[:, 2] + r <= 200e-6)


LATE = 8
"""Candidates: a sphere placed only past its first LATE found its place in a crowded volume."""


def test_random_placement_takes_the_first_free_candidate_of_its_draw():
    # each sphere draws max_attempts candidates at once and takes the first that overlaps nothing
    # placed (the same draw and choice whatever neighbour search place_group uses)
    radii = np.random.default_rng(2).choice([17.5e-6, 25e-6, 32.5e-6], 120)
    low, high, per, attempts = np.zeros(3), np.array([200e-6, 200e-6, 260e-6]), np.array([200e-6, 200e-6]), 30
    pos, placed, deferred = place_group(radii, low, high, np.random.default_rng(9), tuple(per), max_attempts=attempts)
    assert len(deferred) > 0 and len(placed) > LATE  # a crowded group
    rng = np.random.default_rng(9)
    kept_p, kept_r, later_block = [], [], 0
    for k, r in enumerate(radii):
        lo, hi = low + np.array([0.0, 0.0, r]), high - np.array([0.0, 0.0, r])
        trials = lo + rng.random((attempts, 3)) * (hi - lo)
        def gap2(t, q):
            d = t - q
            d[:2] -= per * np.round(d[:2] / per)  # the nearest periodic image in x, y
            return float(d @ d)

        free = [all(gap2(t, q) >= (r + s) ** 2 for q, s in zip(kept_p, kept_r)) for t in trials]
        if not any(free):
            assert k in deferred
            continue
        first = free.index(True)
        later_block += first >= LATE
        j = list(placed).index(k)
        assert np.array_equal(pos[j], trials[first])
        kept_p.append(trials[first])
        kept_r.append(r)
    assert later_block > 0  # some sphere found its place only past its first LATE candidates


def brute_force_placement(radii, low, high, rng, per, old_p, old_r, attempts, inset):
    """place_group's rule tested against every sphere there: each sphere's draw of ``attempts``
    candidates, the first whose squared minimum-image distance to all spheres is >= (R + R')^2."""
    kept_p, kept_r, placed, deferred, first_at = list(old_p), list(old_r), [], [], []
    for k, r in enumerate(radii):
        pad = np.array([r if inset[0] else 0.0, r if inset[1] else 0.0, r])
        lo, hi = low + pad, high - pad
        trials = lo + rng.random((attempts, 3)) * (hi - lo)
        if not kept_p:
            free = np.ones(attempts, bool)
        else:
            d = trials[:, None, :] - np.array(kept_p)[None, :, :]
            for ax in range(2):
                if per[ax] > 0:
                    d[..., ax] -= per[ax] * np.round(d[..., ax] / per[ax])
            free = np.all((d ** 2).sum(axis=2) >= (np.array(kept_r)[None, :] + r) ** 2, axis=1)
        if not free.any():
            deferred.append(k)
            continue
        first = int(np.argmax(free))
        first_at.append(first)
        kept_p.append(trials[first])
        kept_r.append(r)
        placed.append(k)
    return np.array(kept_p[len(old_p):]).reshape(-1, 3), placed, deferred, first_at


@pytest.mark.parametrize("case", ["periodic", "periodic_narrow", "walled"])
def test_cell_list_placement_chooses_what_testing_every_sphere_chooses(case):
    # place_group tests a candidate only against the spheres in its neighbouring cells; the
    # choice must be the brute-force one, sphere by sphere, with spheres already there (larger
    # than the group's, some outside the periodic cell or below the volume) and a crowded group
    gen = np.random.default_rng({"periodic": 3, "periodic_narrow": 4, "walled": 5}[case])
    width = 110e-6 if case == "periodic_narrow" else 300e-6  # narrow: fewer than 3 cells a side
    per = np.array([0.0, 0.0]) if case == "walled" else np.array([width, width])
    inset = (True, True) if case == "walled" else (False, False)
    low, high = np.array([0.0, 0.0, 100e-6]), np.array([width, width, 260e-6])
    n_old = 12 if case == "periodic_narrow" else 150
    old_r = gen.uniform(20e-6, 45e-6, n_old)  # up to 45 um: the cells follow the largest radius present
    old_p = np.column_stack([gen.uniform(-0.5, 1.5, (n_old, 2)) * width if case != "walled"
                             else gen.uniform(0, 1, (n_old, 2)) * width, gen.uniform(40e-6, 160e-6, n_old)])
    radii = gen.choice([17.5e-6, 25e-6, 32.5e-6], 30 if case == "periodic_narrow" else 300)
    got = place_group(radii, low, high, np.random.default_rng(11), tuple(per), old_p, old_r, 40, inset)
    ref_p, ref_placed, ref_deferred, first_at = brute_force_placement(
        radii, low, high, np.random.default_rng(11), per, old_p, old_r, 40, inset)
    assert list(got[1]) == ref_placed and list(got[2]) == ref_deferred
    assert np.array_equal(got[0], ref_p)
    assert len(ref_deferred) > 0 and max(first_at) >= LATE  # crowded: late candidates taken, spheres deferred


@pytest.mark.yade
def test_yade_imports_without_ipython_and_a_later_import_gets_the_real_one():
    # YADE's start-up reads only IPython's version: yadelib.engine gives it a stand-in with the
    # installed version, takes it out after, and IPython itself stays importable
    code = ("import sys, importlib.metadata; sys.path.insert(0, sys.argv[1]); import yadelib.engine as e; "
            "v = importlib.metadata.version('ipython').split('.'); "
            "print('IPython' in sys.modules, e.yade.runtime.ipython_version == int(v[0]) * 100 + int(v[1])); "
            "import IPython; print(hasattr(IPython, 'embed'))")
    res = subprocess.run([sys.executable, "-c", code, ROOT], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[-3:] == ["False", "True", "True"]


@pytest.mark.serial
def test_yade_batch_gives_one_result_per_row_and_keeps_going_past_a_bad_row(tmp_path):
    out = tmp_path / "out"
    logs = tmp_path / "logs"
    logs.mkdir()
    table = tmp_path / "tiny.table"
    table.write_text(
        "description  scene       out        materials__PA12_soft__friction  seed\n"
        f"good_a       '{SMALL}'   '{out}'    0.3                             4\n"
        f"bad_b        =           =          -1.0                            4\n"
    )
    cmd = ["yade-batch", "-j2", "--job-threads", "1", "--log", str(logs / "@.log"), str(table),
           os.path.join(ROOT, "experiments", "batch.py")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    rows = [p for p in out.iterdir() if p.is_dir()]
    assert len(rows) == 1
    bed = Bed.load(rows[0] / "bed.npz")
    assert bed.status == "settled" and bed.scene["materials"]["PA12_soft"]["friction"] == 0.3
    err = json.loads((out / "bad_b.error.json").read_text())
    assert "materials.PA12_soft.friction" in err["error"]
    # a rerun skips the finished row
    mtime = os.path.getmtime(rows[0] / "bed.npz")
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert os.path.getmtime(rows[0] / "bed.npz") == mtime
    assert "done already" in (logs / "good_a.log").read_text()


def test_energy_tracking_agrees_with_the_potential_energy_released(tmp_path):
    from yadelib.deposition import Deposition
    from yadelib.engine import O

    scene = load_scene(SMALL).with_overrides({"checks.track_energy": True})
    run = Deposition(scene, str(tmp_path), progress=False)
    bed = run.run()
    work = np.asarray(bed.history["gravity_work"])
    kinetic = np.asarray(bed.history["kinetic_energy"])
    assert bed.status == "settled" and len(work) == len(bed.history["time"])
    assert np.all(kinetic <= work * 1.02)  # gravity is the only source of energy
    released = sum(run.mass_of[b] * scene.gravity * (run.z0[b] - O.bodies[b].state.pos[2]) for b in run.z0)
    assert work[-1] == pytest.approx(released, rel=1e-3)


@pytest.mark.yade
def test_an_unstable_run_saves_the_height_its_message_reports(tmp_path):
    """A sphere that fell through the floor is saved below it (z is not wrapped by the cell's
    period), where the message says it is; x and y are wrapped into the box."""
    import re

    from yadelib.deposition import Deposition, UnstableRun
    from yadelib.engine import O

    scene = load_scene(SMALL)
    run = Deposition(scene, str(tmp_path), progress=False)
    run.insert_group()
    lost = run.last_group[0]
    O.bodies[lost].state.pos = (scene.box.length_x + 1e-5, -2e-5, -0.313)
    with pytest.raises(UnstableRun, match="through the floor") as err:
        run.run()
    x, y, z = (float(v) for v in re.search(r"position \[([^\]]+)\]", str(err.value)).group(1).split(","))
    bed = Bed.load(os.path.join(tmp_path, "bed.npz"))
    assert bed.status == "unstable"
    k = int(np.flatnonzero(bed.particle_ids == run.ys.particle_ids[lost])[0])
    assert z < -0.3 and bed.positions[k, 2] == z
    assert bed.positions[k, 0] == pytest.approx(x - scene.box.length_x, abs=1e-15)
    assert bed.positions[k, 1] == pytest.approx(y + scene.box.length_y, abs=1e-15)


def test_a_check_interval_of_a_few_time_steps_is_refused_before_yade_starts():
    from yadelib import laws
    from yadelib.deposition import MIN_CHECK_STEPS, check_scene_runnable

    scene = load_scene(SMALL)
    dt = laws.scene_time_step(scene)
    check_scene_runnable(scene.with_overrides({"stopping.check_interval": 2 * MIN_CHECK_STEPS * dt}))
    with pytest.raises(ConfigError, match=r"stopping\.check_interval.*at least 10 time steps"):
        check_scene_runnable(scene.with_overrides({"stopping.check_interval": 0.5 * dt}))


def test_a_walled_box_barely_wider_than_the_largest_particle_is_named():
    from yadelib.deposition import check_scene_runnable

    scene = load_scene(SMALL).with_overrides({"box.kind": "walled", "box.length_x": 70e-6, "box.length_y": 70e-6})
    with pytest.raises(ConfigError, match=r"insertion\.group_size") as err:
        check_scene_runnable(scene)
    assert "box.length_x = 7e-05 m" in str(err.value) and "box.length_y = 7e-05 m" in str(err.value)


@pytest.mark.yade
def test_a_time_step_that_spoils_the_restitution_is_warned_with_the_predicted_error():
    from yadelib import contact, laws
    from yadelib.deposition import RESTITUTION_WARNING, Deposition, restitution_warning

    scene = load_scene(SMALL)
    assert restitution_warning(scene) is None  # the default rule keeps e within 0.4 %
    coarse = scene.with_overrides({"time_step.rule": "fixed", "time_step.value": contact.scene_rayleigh_time(scene)})
    text = restitution_warning(coarse)
    e_got = float(text.split("gives e = ")[1].split()[0])
    law = laws.of(coarse)
    m, R, E, e = contact.smallest_pairs(coarse)[0]
    unit = law.impact_time_unit(coarse, m, R, E, contact.reference_speed(coarse))
    predicted = laws.leapfrog_restitution(law, e, laws.scene_time_step(coarse) / unit)
    assert abs(e_got / 0.8 - 1) > RESTITUTION_WARNING
    assert np.max(np.abs(predicted / e - 1)) >= abs(e_got / 0.8 - 1) - 1e-4  # the worst of all pairs is reported
    lines = []
    Deposition(coarse, progress=False, log=lines.append)  # a warning, not a refusal
    assert any("warning: time step" in line and "restitution" in line for line in lines)


@pytest.mark.yade
def test_a_bed_too_big_for_the_limits_is_refused_with_its_estimate(settled):
    from yadelib.deposition import Deposition, RunLimits, check_scene_runnable, estimate_run

    scene, bed, _, _ = settled
    huge = scene.with_overrides({"insertion.target_value": 10_000_000, "insertion.follow_surface": True, "insertion.surface_gap": 1e-4,
                                 "box.height": 1.0})
    with pytest.raises(ConfigError, match=r"insertion\.target_value.*10000000 particles, .* GiB of memory and .* CPU hours"):
        check_scene_runnable(huge)
    with pytest.raises(ConfigError, match=r"above the limits of 0.0001 GiB"):
        Deposition(scene, progress=False, limits=RunLimits(max_memory_bytes=2 ** 30 * 1e-4))
    # the estimate is an order of magnitude: the small run's particle-steps within a factor 3
    est = estimate_run(scene)
    done = bed.provenance["steps"] * bed.n
    assert done / 3 < est["particle_steps"] < 3 * done


def test_the_deposit_command_refuses_a_run_above_its_limits_before_anything_runs(tmp_path):
    cmd = [sys.executable, os.path.join(ROOT, "experiments", "deposit.py"), "--scene", SMALL,
           "--out", str(tmp_path / "out"), "--max-memory-gb", "1e-5"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "estimated at 150 particles" in res.stderr and "--max-memory-gb" in res.stderr
    assert not (tmp_path / "out").exists()
