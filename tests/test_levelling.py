"""Levelling (seed 3.2.2, methods 1 and 2 with amendments (a), (b)) and top-surface measures.

Made-up beds with known answers (lattices, layers with known protrusions and adatoms, a
constructed big-under-small pair, a bidisperse layer with level tops), seeded random beds,
and bad input.  Lengths in m; tolerances stated at each assertion.
"""
import inspect
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from analysis.surface import height_map, height_map_arrays, surface_measures
from yadelib.bed import Bed
from yadelib.levelling import (cut_plane, iterative_plane, level, mean_intersections_below, plane_below_surface,
                               plane_offsets, supported_by)
from yadelib.synthetic import defective_lattice_bed, lattice_bed, sequential_deposition

R = 25e-6
PSD_D = [35e-6, 40e-6, 45e-6, 50e-6, 55e-6, 60e-6, 65e-6]          # the reference scene's table
PSD_F = [0.037, 0.111, 0.217, 0.270, 0.217, 0.111, 0.037]


def random_bed(seed, n=400, length=250e-6, poly=True):
    rng = np.random.default_rng(seed)
    radii = rng.choice(PSD_D, size=n, p=PSD_F) / 2 if poly else np.full(n, R)
    return sequential_deposition(radii, length, length, rng)


def removes_under_a_kept_smaller_one(bed, removed):
    """Pairs (big removed, smaller kept resting above it) that amendment (b) forbids."""
    mask = np.zeros(bed.n, bool)
    mask[removed] = True
    return [(int(b), int(s)) for b in removed for s in supported_by(bed, b) if not mask[s]]


# --------------------------------------------------------------------------- surface


def test_square_monolayer_surface_matches_the_analytic_caps():
    # touching spheres on a square lattice on the floor: over a 2r x 2r cell the map is
    # r + sqrt(r^2 - rho^2) inside the disc and the floor (0) outside it
    bed = lattice_bed(R, 8, 8, 1)
    s = surface_measures(bed, cell_size=R / 40)
    mean = 5 * math.pi * R / 12
    rms = R * math.sqrt(17 * math.pi / 24 - 25 * math.pi ** 2 / 144)
    assert s.mean_height == pytest.approx(mean, rel=2e-3)      # grid error ~ dx / r
    assert s.rms_roughness == pytest.approx(rms, rel=2e-3)
    assert s.peak_to_valley == pytest.approx(2 * R, rel=1e-3)  # top 2r, corners show the floor
    # a finer grid gets closer (the error is from the grid alone)
    coarse = surface_measures(bed, cell_size=R / 4)
    assert abs(s.mean_height - mean) < abs(coarse.mean_height - mean)


def test_surface_is_periodic_and_shift_invariant():
    bed = lattice_bed(R, 4, 4, 1)
    dx = bed.box_lengths[0] / 64
    heights, *_ = height_map(bed, cell_size=dx)
    moved = bed.replace(positions=bed.positions + [7 * dx, -3 * dx, 0.0]).wrapped()
    shifted, *_ = height_map(moved, cell_size=dx)
    np.testing.assert_allclose(shifted, np.roll(heights, (7, -3), axis=(0, 1)), atol=1e-12 * R)
    # one sphere across the x = 0 face shows on both sides in a periodic box, is cut in a walled one
    kw = dict(radii=[R], box_low=[0, 0, 0], box_high=[8 * R, 8 * R, 4 * R], cell_size=R / 8)
    per, *_ = height_map_arrays(positions=[[0.2 * R, 4 * R, R]], periodic=[True, True, False], **kw)
    wall, *_ = height_map_arrays(positions=[[0.2 * R, 4 * R, R]], periodic=[False, False, False], **kw)
    centred, *_ = height_map_arrays(positions=[[4.2 * R, 4 * R, R]], periodic=[False, False, False], **kw)
    assert np.count_nonzero(per) == np.count_nonzero(centred)
    assert 0 < np.count_nonzero(wall) < np.count_nonzero(centred)
    assert np.count_nonzero(per[-8:]) > 0 and np.count_nonzero(wall[-8:]) == 0


def test_probe_keeps_peaks_and_fills_narrow_gaps():
    # square monolayer: a probe of radius p > (sqrt 2 - 1) r stops at the corner between four
    # spheres at r + sqrt((r + p)^2 - 2 r^2) - p instead of falling to the floor
    bed = lattice_bed(R, 4, 4, 1)
    p = 0.6 * R
    cell = 8 * R / 162                                    # 162 cells: the corners are cell centres
    s = surface_measures(bed, cell_size=cell, probe_radius=p)
    corner = R + math.sqrt((R + p) ** 2 - 2 * R ** 2) - p
    assert s.heights.shape == (162, 162)
    assert s.heights.max() == pytest.approx(2 * R, rel=1e-3)
    assert s.heights.min() == pytest.approx(corner, rel=1e-9)
    assert surface_measures(bed, cell_size=cell).heights.min() == 0.0     # without a probe: the floor


# --------------------------------------------------------------------------- known answers


def test_lattice_with_top_centre_plane_at_h_ref_loses_nothing():
    bed = lattice_bed(R, 6, 6, 3)
    top_plane = 5 * R
    for method in (cut_plane, iterative_plane):
        res = method(bed, top_plane)
        assert res.n_removed == 0 and res.bed.n == bed.n
        assert res.mean_distance == 0.0 and res.n_intersected == 36
    res = iterative_plane(bed, top_plane)
    assert res.status == "converged" and res.iterations == 1 and res.plane_height == top_plane


def test_plane_started_off_the_layer_moves_to_it():
    # step 5: the plane goes to the centroid of what it cuts, here the top layer
    bed = lattice_bed(R, 6, 6, 3)
    res = iterative_plane(bed, 5.3 * R)
    assert res.status == "converged" and res.iterations == 2
    assert res.plane_height == pytest.approx(5 * R, abs=1e-12 * R)
    assert res.n_removed == 0
    np.testing.assert_allclose(res.history["plane_height"], [5.3 * R, 5 * R], atol=1e-12 * R)


def test_flat_layer_with_particles_sticking_out_loses_exactly_those():
    rng = np.random.default_rng(4)
    bed = defective_lattice_bed(R, 10, 10, 3, rng, jitter=0.0, protrusion_fraction=0.05, adatom_fraction=0.05)
    sticking_out = set(bed.provenance["protrusions"]) | set(bed.provenance["adatoms"])
    assert len(bed.provenance["protrusions"]) == 5 and len(bed.provenance["adatoms"]) == 5
    res = iterative_plane(bed, bed.provenance["top_layer_height"])
    assert set(res.removed_indices.tolist()) == sticking_out
    assert set(res.removed_particle_ids.tolist()) == set(bed.particle_ids[list(sticking_out)].tolist())
    assert res.status == "converged" and res.mean_distance == pytest.approx(0.0, abs=1e-12 * R)
    assert res.bed.n == bed.n - 10
    # method 1 at the same plane removes the same ones here (the layer's centres lie on it)
    assert set(cut_plane(bed, bed.provenance["top_layer_height"]).removed_indices.tolist()) == sticking_out


def test_removal_limit_is_reached_but_never_crossed():
    # 30 of 100 top-layer spheres stick out: at most 10 % of the 100 intersected may go
    rng = np.random.default_rng(5)
    bed = defective_lattice_bed(R, 10, 10, 3, rng, jitter=0.0, protrusion_fraction=0.3, adatom_fraction=0.0)
    h = bed.provenance["top_layer_height"]
    res = iterative_plane(bed, h, max_shift=0.0)
    assert res.n_bar == 100 and res.n_intersected_initial == 100
    assert res.n_intersected == math.floor(0.9 * res.n_bar) + 1 == 91      # N_X > 0.9 N̄_X, as low as allowed
    u = plane_offsets(bed, h)
    protrusions = np.array(bed.provenance["protrusions"])
    farthest = protrusions[np.argsort(-u[protrusions])][:9]
    assert set(res.removed_indices.tolist()) == set(farthest.tolist())    # farthest first
    # without the limit every protrusion goes and the layer is level
    free = iterative_plane(bed, h, limit_fraction=0.01)
    assert set(free.removed_indices.tolist()) == set(protrusions.tolist()) and free.converged


@pytest.mark.parametrize("n_bar", ["initial", "below_plane"])
def test_limit_holds_at_every_iteration_on_random_beds(n_bar):
    for seed in range(3):
        bed = random_bed(seed)
        res = iterative_plane(bed, plane_below_surface(bed, 2 * bed.radii.mean()), n_bar=n_bar)
        h = res.history
        took_some = h["n_intersected"] < h["n_intersected_initial"]
        assert np.all(h["n_intersected"][took_some] > 0.9 * h["n_bar"][took_some])
        assert np.all(h["n_intersected"] <= h["n_intersected_initial"])
        assert res.n_intersected < res.n_intersected_initial or not took_some.any()


def test_mean_intersections_below_is_the_bulk_value_of_a_lattice():
    # simple cubic, spacing 2r: every plane cuts exactly one layer (36)
    bed = lattice_bed(R, 6, 6, 4)
    assert mean_intersections_below(bed, 7 * R) == pytest.approx(36, rel=1e-12)
    assert mean_intersections_below(bed, 4 * R) == pytest.approx(36, rel=1e-12)


def _big_under_small():
    """A sparse layer of big spheres (R, spacing 3R) alternately 0.25R above and 0.35R below
    the plane (D = 0.3R), one big B raised to 0.6R, and a small s (0.5R) resting on B's
    shoulder, 0.273R above its own plane: farther than D for B, nearer for s."""
    n = 6
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    i, j = i.ravel(), j.ravel()
    h = 2 * R
    z = h + np.where((i + j) % 2 == 0, 0.25 * R, -0.35 * R)
    big = int(np.flatnonzero((i == 2) & (j == 2))[0])
    z[big] = h + 0.6 * R
    pos = np.stack([(i + 0.5) * 3 * R, (j + 0.5) * 3 * R, z], 1)
    rs, rho = 0.5 * R, 1.49 * R                       # horizontal offset < R + r_s: they overlap in x, y
    small = pos[big] + [rho / math.sqrt(2), rho / math.sqrt(2), math.sqrt((R + rs) ** 2 - rho ** 2)]
    bed = Bed(positions=np.vstack([pos, small]), radii=np.r_[np.full(n * n, R), rs],
              box_low=[0, 0, 0], box_high=[3 * R * n, 3 * R * n, 10 * R], periodic=[True, True, False])
    return bed, h, big, n * n


def test_amendment_b_keeps_a_big_particle_under_a_smaller_one():
    bed, h, big, small = _big_under_small()
    u = plane_offsets(bed, h)
    assert u[big] == pytest.approx(0.6 * R) and 0 < u[small] < 0.3 * R < u[big]   # the construction
    assert small in supported_by(bed, big)
    kw = dict(tolerance=0.35 * R)                         # level at the first plane (D ~ 0.3R)
    protected = iterative_plane(bed, h, **kw)
    assert protected.n_removed == 0                       # s stays (nearer than D), so B stays
    unprotected = iterative_plane(bed, h, protect_supporting=False, **kw)
    assert unprotected.removed_indices.tolist() == [big]  # B goes from under s: what (b) forbids
    assert removes_under_a_kept_smaller_one(bed, unprotected.removed_indices) == [(big, small)]


def test_amendment_b_holds_on_random_polydisperse_beds():
    for seed in range(3):
        bed = random_bed(10 + seed)
        h = plane_below_surface(bed, bed.radii.mean())
        for res in (iterative_plane(bed, h),
                    cut_plane(bed, h, radius_dependent_plane=True, protect_supporting=True)):
            assert res.n_removed > 0
            assert removes_under_a_kept_smaller_one(bed, res.removed_indices) == []


def _bidisperse_level_tops(n=6):
    """Big spheres (R) touching on a square lattice on the floor; small ones (0.48 R) resting
    in every other hollow, their tops 0.084 R below the big tops."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    big = np.stack([(i.ravel() + 0.5) * 2 * R, (j.ravel() + 0.5) * 2 * R, np.full(n * n, R)], 1)
    rs = 0.48 * R
    zs = R + math.sqrt((R + rs) ** 2 - 2 * R ** 2)
    hollows = [(p, q) for p in range(n) for q in range(n) if (p + q) % 2 == 0]
    small = np.array([((p + 1) * 2 * R, (q + 1) * 2 * R, zs) for p, q in hollows]) % [2 * R * n, 2 * R * n, 1.0]
    bed = Bed(positions=np.vstack([big, small]), radii=np.r_[np.full(n * n, R), np.full(len(small), rs)],
              box_low=[0, 0, 0], box_high=[2 * R * n, 2 * R * n, 6 * R], periodic=[True, True, False])
    return bed, np.arange(n * n, n * n + len(small))


def test_amendment_a_keeps_small_particles_whose_tops_are_level():
    bed, smalls = _bidisperse_level_tops()
    h = R                                                  # the big centres' plane
    assert np.all(bed.positions[smalls, 2] + bed.radii[smalls] < 2 * R)   # no small top above a big top
    own_plane = iterative_plane(bed, h)                    # (a): small i judged at h + R - r_i
    assert own_plane.n_removed == 0 and own_plane.converged
    common_plane = iterative_plane(bed, h, radius_dependent_plane=False, limit_fraction=0.5)
    assert set(common_plane.removed_indices.tolist()) == set(smalls.tolist())   # centres above h
    assert set(cut_plane(bed, h).removed_indices.tolist()) == set(smalls.tolist())
    assert cut_plane(bed, h, radius_dependent_plane=True).n_removed == 0


# --------------------------------------------------------------------------- random beds


def test_method2_is_smoother_than_method1_on_layered_random_beds():
    # jittered close-packed layers with random protrusions and adatoms (the seed's Fig. 3.4 case):
    # method 1 also cuts away the top-layer spheres that sit a hair above the plane
    for seed in range(4):
        bed = defective_lattice_bed(R, 8, 8, 3, np.random.default_rng(seed), jitter=0.1)
        h = bed.provenance["top_layer_height"]
        m1, m2 = cut_plane(bed, h), iterative_plane(bed, h)
        assert m2.surface.rms_roughness < 0.9 * m1.surface.rms_roughness   # measured 0.73 vs 0.95 r
        assert m2.n_removed < m1.n_removed
        # (peak-to-valley is no guide here: both show the gaps down to the layer below, ~3.4 r)


def test_method2_is_as_even_as_method1_on_random_deposition_beds():
    # random (unlayered) beds: a plane cuts centres spread over +-r whatever is removed, so the
    # two methods leave the same roughness within the seed-to-seed scatter (+-6 % here);
    # method 2 gets there removing fewer particles.  Non-inferiority margin: 5 % on the mean.
    rough1, rough2 = [], []
    for seed in range(6):
        bed = random_bed(seed)
        h = plane_below_surface(bed, 2 * bed.radii.mean())
        m1, m2 = cut_plane(bed, h), iterative_plane(bed, h)
        assert m2.n_removed < m1.n_removed
        assert m2.status in ("stationary", "converged", "cycle", "shift_limit")
        r_max = bed.radii.max()
        assert m1.bed.top <= h + r_max                     # no centre above the plane
        assert m2.bed.top < m2.plane_height + 2 * r_max    # nothing left wholly above its own plane
        rough1.append(m1.surface.rms_roughness)
        rough2.append(m2.surface.rms_roughness)
    assert np.mean(rough2) <= 1.05 * np.mean(rough1)


# --------------------------------------------------------------------------- iteration, results, API


def test_iterations_are_bounded_and_the_status_says_why():
    bed = lattice_bed(R, 6, 6, 3)
    one = iterative_plane(bed, 5.3 * R, max_iterations=1)
    assert one.status == "max_iterations" and one.iterations == 1 and one.plane_height == 5.3 * R
    held = iterative_plane(bed, 5.6 * R, max_shift=0.2 * R)
    assert held.status == "shift_limit" and held.plane_height == pytest.approx(5.4 * R)
    random = iterative_plane(random_bed(1), plane_below_surface(random_bed(1), 2 * R))
    assert random.status != "converged" and random.iterations <= 50     # D ~ 0.45 r > 0.1 r
    assert 0.3 < random.mean_distance / random.bed.radii.mean() < 0.6


def test_result_carries_the_levelled_bed_and_a_json_summary(tmp_path):
    bed = random_bed(2)
    res = level(bed, plane_below_surface(bed, R), method="iterative_plane")
    kept = np.setdiff1d(np.arange(bed.n), res.removed_indices)
    np.testing.assert_array_equal(res.bed.particle_ids, bed.particle_ids[kept])
    np.testing.assert_array_equal(res.removed_particle_ids, bed.particle_ids[res.removed_indices])
    summary = json.loads(json.dumps(res.summary()))
    assert summary["n_removed"] == res.n_removed and summary["n_particles_after"] == bed.n - res.n_removed
    assert summary["surface"]["rms_roughness_m"] == res.surface.rms_roughness
    assert res.bed.provenance["levelling"]["method"] == "iterative_plane"
    loaded = Bed.load(res.bed.save(tmp_path / "levelled"))
    assert loaded.n == res.bed.n and loaded.provenance["levelling"]["status"] == res.status
    assert res.surface.mean_height == pytest.approx(surface_measures(res.bed).mean_height)


def test_both_methods_share_one_signature():
    assert list(inspect.signature(cut_plane).parameters) == list(inspect.signature(iterative_plane).parameters)
    bed = lattice_bed(R, 4, 4, 2)
    assert level(bed, 3 * R, method="cut_plane").method == "cut_plane"
    with pytest.raises(ValueError, match="method"):
        level(bed, 3 * R, method="blade")


@pytest.mark.parametrize("method", [cut_plane, iterative_plane])
def test_bad_input_is_refused_with_the_argument_and_range(method):
    bed = lattice_bed(R, 4, 4, 2)
    with pytest.raises(ValueError, match=r"plane_height = .*must be in \[0, .*\] m"):
        method(bed, -1e-6)                                           # below the floor
    with pytest.raises(ValueError, match=r"plane_height .*between the floor and the bed top"):
        method(bed, bed.top + 1e-6)                                  # above the bed
    with pytest.raises(ValueError, match="plane_height"):
        method(bed, float("nan"))
    for tol in (0.0, -1e-6, float("nan")):
        with pytest.raises(ValueError, match=r"tolerance = .*> 0"):
            method(bed, 3 * R, tolerance=tol)
    empty = Bed(positions=np.zeros((0, 3)), radii=[], box_low=[0, 0, 0], box_high=[1e-3, 1e-3, 1e-3],
                periodic=[True, True, False])
    with pytest.raises(ValueError, match="bed: has no particles"):
        method(empty, 0.0)
    with pytest.raises(ValueError, match="max_iterations"):
        method(bed, 3 * R, max_iterations=0)
    with pytest.raises(ValueError, match=r"limit_fraction .*\(0, 1\)"):
        method(bed, 3 * R, limit_fraction=1.5)
    with pytest.raises(ValueError, match="n_bar"):
        method(bed, 3 * R, n_bar="bulk")
    with pytest.raises(ValueError, match="min_distance"):
        method(bed, 3 * R, min_distance=-1.0)
    with pytest.raises(TypeError, match="Bed"):
        method(bed.positions, 3 * R)
    with pytest.raises(ValueError, match="cell_size"):
        surface_measures(bed, cell_size=0.0)


def test_levelling_and_surface_import_without_yade():
    code = ("import sys; sys.modules['yade'] = None; sys.path.insert(0, sys.argv[1]); "
            "import yadelib.levelling, analysis.surface, yadelib.synthetic; "
            "assert not any(m.startswith('yade.') for m in sys.modules)")
    root = __file__.rsplit("/tests/", 1)[0]
    subprocess.run([sys.executable, "-c", code, root], check=True)


def test_level_experiment_writes_report_beds_and_figures(tmp_path):
    from experiments.level import run

    bed = random_bed(3, n=300)
    report = run(bed, str(tmp_path))
    for name in ("levelling.json", "levelling_side_views.png", "levelling_height_maps.png",
                 "levelled_cut_plane.npz", "levelled_iterative_plane.npz"):
        assert (tmp_path / name).stat().st_size > 0
    saved = json.loads((tmp_path / "levelling.json").read_text())
    assert set(saved["methods"]) == {"cut_plane", "iterative_plane"}
    for name, entry in saved["methods"].items():
        levelled = Bed.load(tmp_path / f"levelled_{name}.npz")
        assert levelled.n == bed.n - entry["n_removed"]
        assert not set(levelled.particle_ids.tolist()) & set(entry["removed_particle_ids"])
        assert entry["unevenness"]["rms_roughness_m"] > 0
    assert report["start_plane_height_m"] == pytest.approx(plane_below_surface(bed, bed.diameters.mean()))
