"""Size distributions (analysis.size_distribution): the requested PSD from the scene, the
bed's, number and volume basis, quantiles, KS distance, before/after removing particles."""
import numpy as np
import pytest

from analysis.size_distribution import (ParticleSizeDistribution, bed_distribution, compare, ks_distance,
                                        requested_distribution)
from yadelib import psd
from yadelib.bed import bed_from_scene_box


def _bed(scene, n, seed=0):
    rng = np.random.default_rng(seed)
    d, _ = psd.powder_particles(scene.powder, n, rng)
    box = scene.box
    pos = rng.random((n, 3)) * [box.length_x, box.length_y, 1e-3]
    return bed_from_scene_box(scene, pos, d / 2)


def test_requested_distribution_is_the_scene_table(reference_scene):
    req = requested_distribution(reference_scene)
    table = reference_scene.powder.components[0].size_distribution
    assert req.diameters.tolist() == list(table.diameters)
    assert np.allclose(req.number_fractions, np.asarray(table.fractions) / sum(table.fractions), atol=1e-15)
    assert np.allclose(req.fractions("volume"), psd.number_to_volume(table.diameters, table.fractions), atol=1e-15)
    # the same from the plain-data dict a bed carries
    assert np.array_equal(requested_distribution(reference_scene.to_dict()).diameters, req.diameters)
    # cumulative 0.365 below 50 um, 0.635 up to it
    assert req.quantile(0.5) == pytest.approx(50e-6)
    assert req.cdf(45e-6) == pytest.approx(0.365)
    assert req.mean_diameter == pytest.approx(psd.moment(table, 1), rel=1e-12)


def test_bed_sampled_from_the_scene_matches_it(reference_scene):
    bed = _bed(reference_scene, 1600)
    req = requested_distribution(reference_scene)
    got = bed_distribution(bed)
    # stratified sampling: class counts are N f_c up to rounding (< 1 particle per class)
    assert ks_distance(got, req, "number") <= 7 / 1600 + 1e-12
    assert ks_distance(got, req, "volume") < 0.01
    numbers = compare(bed)
    assert numbers["d50_number_bed"] == pytest.approx(50e-6)
    assert numbers["d50_number_requested"] == pytest.approx(50e-6)
    assert numbers["sauter_diameter_bed"] > numbers["mean_diameter_bed"]


def test_removing_large_particles_shows_on_the_volume_basis(reference_scene):
    """As levelling can: the top removal of the 10 % largest spheres shifts the volume CDF more."""
    bed = _bed(reference_scene, 2000, seed=1)
    big = np.flatnonzero(bed.diameters >= 60e-6 - 1e-12)
    keep = np.ones(bed.n, bool)
    keep[big[: len(big) // 2]] = False
    after = bed.subset(keep)
    before_n, before_v = compare(bed)["psd_ks_number"], compare(bed)["psd_ks_volume"]
    after_n, after_v = compare(after)["psd_ks_number"], compare(after)["psd_ks_volume"]
    assert after_n > before_n and after_v > before_v
    assert after_v > after_n


def test_continuous_requested_distribution(reference_scene):
    scene = reference_scene.with_overrides({"powder.components.0.size_distribution": {
        "kind": "normal", "basis": "number", "mean": 50e-6, "std": 7.5e-6, "d_min": 30e-6, "d_max": 70e-6}})
    req = requested_distribution(scene)
    assert req.quantile(0.5) == pytest.approx(50e-6, rel=2e-3)
    assert req.quantile(0.9) == pytest.approx(50e-6 + 1.2816 * 7.5e-6, rel=5e-3)
    bed = _bed(scene, 3000, seed=2)
    assert ks_distance(bed_distribution(bed), req) < 0.005


def test_size_distribution_bad_input():
    with pytest.raises(ValueError, match="fractions"):
        ParticleSizeDistribution([1e-5, 2e-5], [1.0])
    with pytest.raises(ValueError, match="basis"):
        ParticleSizeDistribution([1e-5], [1.0]).fractions("mass")
    with pytest.raises(ValueError, match="q="):
        ParticleSizeDistribution([1e-5], [1.0]).quantile(0.0)
    with pytest.raises(ValueError, match="scene is empty"):
        requested_distribution({})


def test_compare_before_after_levelling(reference_scene):
    from analysis.size_distribution import compare_before_after

    bed = _bed(reference_scene, 2000, seed=6)
    big = np.flatnonzero(np.isclose(bed.diameters, 65e-6))
    keep = np.ones(bed.n, bool)
    keep[big[:37]] = False  # 37 of the 74 largest spheres
    c = compare_before_after(bed, bed.subset(keep))
    assert c["removed_number_fraction"] == pytest.approx(37 / 2000)
    assert c["removed_by_size"][65e-6] == pytest.approx(0.5)
    assert all(v == 0 for d, v in c["removed_by_size"].items() if d < 64e-6)
    assert c["psd_ks_volume_before_after"] > c["psd_ks_number_before_after"] > 0
    assert c["removed_volume_fraction"] > c["removed_number_fraction"]
    same = compare_before_after(bed, bed)
    assert same["psd_ks_number_before_after"] == 0 and same["removed_volume_fraction"] == pytest.approx(0, abs=1e-15)
