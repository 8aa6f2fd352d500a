"""measure(bed): the numbers of a bed in one place (analysis.measure), on lattices with
known answers and on a poly-disperse bed with a scene, a contact list and a history."""
import json
import math

import numpy as np
import pytest

from analysis.measure import QUANTITIES, analyse, measure
from yadelib.synthetic import (FCC_PACKING_FRACTION, fcc_bed, ideal_gas_bed, lattice_bed, sequential_deposition,
                              simple_cubic_bed)
from yadelib import psd
from yadelib.bed import FLOOR, bed_from_scene_box


def test_measure_fcc_lattice():
    bed = fcc_bed((5, 5, 12))
    m = measure(bed, gap=1e-9)
    d = 1 / math.sqrt(2)
    assert m["n_particles"] == bed.n and m["mean_diameter"] == pytest.approx(d)
    assert m["bed_height"] == pytest.approx(bed.top, abs=0.2 * d)  # mean of the height map of sphere tops
    assert m["window_z_low"] == pytest.approx(3 * d) and m["window_z_high"] == pytest.approx(m["bed_height"] - 3 * d)
    # the window is not a whole number of lattice periods tall: phi within 0.5/11 periods
    assert m["packing_fraction"] == pytest.approx(FCC_PACKING_FRACTION, abs=1e-3)
    assert m["porosity"] == pytest.approx(1 - m["packing_fraction"], abs=1e-15)
    assert m["packing_fraction_profile_mean"] == pytest.approx(m["packing_fraction"], abs=2e-3)
    assert m["coordination_number_mean"] == 12 and m["rattler_fraction"] == 0
    assert m["coordination_distribution"][12] == 1.0
    assert m["floor_contacts"] == 50  # the bottom layer: 2 spheres per cell of the 5 x 5
    assert abs(m["g_first_peak_position"] - 1) <= m["g_bin_width"]
    assert m["g_first_peak_height"] > 10
    assert "coordination_number_mean_contacts" not in m  # no contact list: absent, not NaN
    assert "psd_ks_number" not in m  # no scene
    assert set(m) <= set(QUANTITIES)
    json.dumps(m)


def test_measure_bed_with_scene_contacts_and_history(reference_scene):
    rng = np.random.default_rng(4)
    diameters, _ = psd.powder_particles(reference_scene.powder, 3000, rng)
    base = ideal_gas_bed(3000, (500e-6, 500e-6, 600e-6), rng=rng, radii=diameters / 2)
    bed = bed_from_scene_box(reference_scene, base.positions, base.radii)
    # a contact list: the geometric contacts plus the floor contacts, as an engine would give
    from analysis.coordination import geometric_contacts, geometric_wall_contacts

    pairs, ov = geometric_contacts(bed)
    wi, wc, wov = geometric_wall_contacts(bed)
    bed = bed.replace(contact_pairs=np.concatenate([pairs, np.column_stack([wi, wc])]),
                      contact_overlaps=np.concatenate([ov, wov]), contact_normal_forces=np.ones(len(ov) + len(wov)),
                      history={"time": [0.0, 0.01], "ke_star": [1.0, 1e-5], "n_inserted": [200, 3000]})
    a = analyse(bed)
    m = a.numbers
    assert m["coordination_number_mean_contacts"] == pytest.approx(m["coordination_number_mean"])
    assert m["rattler_fraction_contacts"] == pytest.approx(m["rattler_fraction"])
    assert m["floor_contacts_contacts"] == np.count_nonzero(wc == FLOOR) == m["floor_contacts"]
    # an ideal gas of the reference PSD: g(xi) flat at 1 near contact (no structure), PSD as sampled
    assert 0.0 <= m["psd_ks_number"] <= 7 / 3000 + 1e-12  # stratified: < 1 particle per class off
    assert m["d50_number_requested"] == pytest.approx(50e-6)
    assert np.nanmax(np.abs(a.pair_correlation.g_xi[a.pair_correlation.xi > 0.5] - 1)) < 0.25
    assert set(m) <= set(QUANTITIES)


def test_measure_options_change_the_window():
    bed = simple_cubic_bed((4, 4, 14), spacing=1e-4)
    m1 = measure(bed, gap=1e-12)
    m2 = measure(bed, gap=1e-12, margin=2e-4)
    assert m2["window_z_low"] == pytest.approx(2e-4) and m2["n_bulk"] > m1["n_bulk"]
    assert m1["coordination_number_mean"] == m2["coordination_number_mean"] == 6
    with pytest.raises(ValueError, match="margin"):
        measure(bed, margin=-1.0)


def test_thin_bed_gets_a_smaller_default_margin_and_says_so():
    d = 1e-4
    bed = simple_cubic_bed((4, 4, 5), spacing=d)  # 5 diameters thick
    m = measure(bed, gap=1e-12)
    assert m["margin"] == pytest.approx(2 * d)  # (5 d - d) / 2
    assert m["window_z_high"] - m["window_z_low"] == pytest.approx(d)
    assert m["packing_fraction"] == pytest.approx(math.pi / 6, abs=1e-9)  # one whole lattice period
    with pytest.raises(ValueError, match="too thin"):
        measure(simple_cubic_bed((4, 4, 2), spacing=d))
    assert measure(simple_cubic_bed((4, 4, 2), spacing=d), margin=0.5 * d, gap=1e-12)["n_bulk"] == 16


def test_an_archived_bed_whose_scene_breaks_a_newer_rule_still_measures(reference_scene, tmp_path):
    """A bed stored before today's rules (a periodic side below 2.2 d_max, keys added or removed
    since) is read as stored for analysis; the rules apply before a run only."""
    from yadelib.bed import Bed
    from yadelib.config import ConfigError, scene_from_dict

    rng = np.random.default_rng(5)
    diameters, _ = psd.powder_particles(reference_scene.powder, 400, rng)
    base = ideal_gas_bed(400, (130e-6, 130e-6, 3e-3), rng=rng, radii=diameters / 2)
    import dataclasses

    small_box = dataclasses.replace(reference_scene.box, length_x=130e-6, length_y=130e-6)  # < 2.2 x 65 um
    bed = bed_from_scene_box(dataclasses.replace(reference_scene, box=small_box), base.positions, base.radii)
    stale = bed.scene
    del stale["checks"]["threads"], stale["insertion"]["max_attempts"], stale["materials"]["PA12_soft"]["friction"]
    stale["insertion"]["old_rule_key"] = 1  # a key that no longer exists
    with pytest.raises(ConfigError, match="box.length_x"):
        scene_from_dict(stale)
    again = Bed.load(bed.replace(scene=stale).save(tmp_path / "old.npz"))
    m = measure(again)
    assert m["psd_ks_number"] <= 7 / 400 + 1e-12 and m["d50_number_requested"] == pytest.approx(50e-6)
    assert m["n_particles"] == 400 and 0 < m["packing_fraction"] < 1
    from analysis.report import write_report

    write_report(str(tmp_path / "old.html"), [again], labels=["old"])
    assert "scene not readable" not in (tmp_path / "old.html").read_text()


def test_a_stored_scene_reads_back_as_the_scene(reference_scene):
    from yadelib.config import scene_from_stored

    assert scene_from_stored(reference_scene.to_dict()) == reference_scene
    assert scene_from_stored(reference_scene.to_dict()).identity() == reference_scene.identity()


def test_window_standard_errors_vanish_on_a_lattice():
    # simple cubic, 12 x 12 periods: the 2-diameter blocks are identical copies
    n = measure(lattice_bed(1.0, 12, 12, 12), gap=1e-6)
    assert n["se_blocks"] == 36 and n["coordination_number_mean"] == 6.0
    assert n["packing_fraction_se"] < 1e-12 and n["coordination_number_se"] == 0.0


def test_window_standard_errors_shrink_as_one_over_the_root_of_the_window_area():
    # random beds 10 diameters deep, 6 and 12 diameters wide: 4x the area should halve the s.e.
    se = {}
    for width in (6.0, 12.0):
        vals = []
        for seed in (1, 2):
            count = int(width * width * 10 * 0.55 / (math.pi / 6))
            bed = sequential_deposition(np.full(count, 0.5), width, width, np.random.default_rng(seed))
            n = measure(bed, gap=1e-9)
            vals.append((n["packing_fraction_se"], n["coordination_number_se"], n["se_blocks"]))
        se[width] = np.mean(vals, axis=0)
    assert se[6.0][2] == 9 and se[12.0][2] == 36
    for k in (0, 1):
        assert 0 < se[12.0][k] and 0.3 < se[12.0][k] / se[6.0][k] < 0.75


@pytest.mark.parametrize("case", ["periodic", "walled", "periodic_part"])
def test_each_block_reads_every_sphere_with_volume_in_it(case):
    # window_uncertainty reads per block only the spheres near it (block_members): that must be
    # every sphere with volume in the block and every centre in it, periodic images included
    # (centres given outside the cell), also for a window shorter than the period
    from analysis.measure import block_members, lateral_blocks
    from analysis.packing import BulkWindow

    rng = np.random.default_rng({"periodic": 1, "walled": 2, "periodic_part": 3}[case])
    L, n = 10.0, 3000
    radii = rng.uniform(0.2, 0.6, n)
    pos = rng.uniform(0.0, L, (n, 3))
    periods = (0.0, 0.0, 0.0) if case == "walled" else (L, L, 0.0)
    if case != "walled":
        pos[:, :2] += L * rng.integers(-1, 2, (n, 2))  # unwrapped positions
    lo, hi = ((1.3, 0.7, 2.0), (8.9, 9.4, 7.5)) if case != "periodic" else ((0.0, 0.0, 2.0), (L, L, 7.5))
    blocks = lateral_blocks(BulkWindow(lo, hi, periods), 2.0)
    members = block_members(pos, blocks, radii.max())
    assert len(blocks) == (25 if case == "periodic" else 12)
    for b, near in zip(blocks, members):
        vol = b.sphere_volumes(pos, radii)
        assert set(np.flatnonzero(vol > 0)) <= set(near.tolist())
        assert set(np.flatnonzero(b.contains(pos))) <= set(near.tolist())
        assert np.sum(b.sphere_volumes(pos[near], radii[near])) == pytest.approx(np.sum(vol), rel=1e-12)
        assert len(near) < n / 3  # a block's neighbourhood, not the bed
