"""Spread-layer metrics (analysis.spreading) on made-up layers with known answers: a square
lattice monolayer (cap-height packing, coverage pi/4, mass per area), a half-covered plate
(coverage 1/2, one empty patch of known area), a tilted surface (Rq = a L / sqrt 12), a hole
across the periodic y boundary (one patch), the mass bound gap rho 0.74 on a random layer,
size segregation along x and with depth, bad input."""
import json
import math

import numpy as np
import pytest

from analysis.spreading import empty_patches, layer_analysis, layer_metrics
from yadelib.bed import Bed
from yadelib.synthetic import lattice_bed, sequential_deposition

pytestmark = pytest.mark.engine_free

R = 25e-6
RHO = 1010.0


def cap_volume(h, r):
    return math.pi * h * h * (3 * r - h) / 3


def sheet(radius, xs, ys, z, box_x, box_y, periodic_x=False):
    """Spheres of ``radius`` at every (x, y) of the grid xs x ys, centre heights z(x) (a
    function of x), in a box [box_x] x [box_y], periodic in y."""
    x, y = np.meshgrid(xs, ys, indexing="ij")
    x, y = x.ravel(), y.ravel()
    pos = np.column_stack([x, y, z(x)])
    return Bed(positions=pos, radii=np.full(len(pos), radius), box_low=[box_x[0], box_y[0], 0.0],
               box_high=[box_x[1], box_y[1], 1.0], periodic=[periodic_x, True, False])


def test_square_monolayer_packs_to_its_cap_height_and_covers_pi_over_4():
    bed = lattice_bed(R, 20, 8, 1)  # touching spheres on the plate, spacing 2 R
    a = layer_analysis(bed, plate_height=0.0, gap=2 * R, x_range=(7 * R, 39 * R), densities=[RHO],
                       nominal_packing_fraction=math.pi / 6)  # the window cuts spheres through their centres
    m = a.metrics
    # mean height of the caps of a square monolayer: 5 pi R / 12 (grid error below 1 %)
    assert m["mean_surface_height"] == pytest.approx(5 * math.pi * R / 12, rel=0.01)
    assert m["coverage"] == pytest.approx(math.pi / 4, rel=0.01)
    assert m["surface_rq"] == pytest.approx(R * math.sqrt(17 * math.pi / 24 - 25 * math.pi ** 2 / 144), rel=0.015)
    # the packing fraction between plate and H is exactly the cap volume below H per lattice cell
    h = m["mean_surface_height"]
    assert m["layer_packing_fraction"] == pytest.approx(cap_volume(h, R) / (4 * R * R * h), rel=1e-9)
    # one layer of simple cubic in a slab of 2 R: pi / 6; the gap is 2 R
    assert m["gap_packing_fraction"] == pytest.approx(math.pi / 6, rel=1e-9)
    assert m["mass_per_area"] == pytest.approx(RHO * math.pi * R / 3, rel=1e-9)
    assert m["mass_per_area_ratio"] == pytest.approx(1.0, rel=1e-9)
    # equal cells: the map's mean is the layer's value; every cell holds the same lattice
    assert np.mean(a.maps.phi) == pytest.approx(m["layer_packing_fraction"], rel=1e-9)
    assert m["layer_packing_fraction_sd"] < 1e-9
    assert m["n_particles_in_window"] == 16 * 8
    assert m["layer_mean_diameter"] == pytest.approx(2 * R)
    # every interstice is its own empty patch (16 in each row; the window ends pass through centres)
    assert m["empty_patch_count"] == 16 * 8
    assert m["empty_patch_area"] == pytest.approx((1 - m["coverage"]) * m["window_area"], rel=1e-12)
    json.dumps(m, allow_nan=False)


def test_two_lattice_layers_give_twice_the_mass_per_area_and_pi_over_6_in_their_slab():
    bed = lattice_bed(R, 10, 6, 2)
    bed.scene = {"materials": {"steel": {"density": 7990.0}}}
    bed.material_names = ["steel"]
    m = layer_metrics(bed, plate_height=0.0, gap=4 * R, x_range=(3 * R, 15 * R))  # density from the scene
    assert m["mass_per_area"] == pytest.approx(2 * 7990.0 * math.pi * R / 3, rel=1e-9)
    assert m["gap_packing_fraction"] == pytest.approx(math.pi / 6, rel=1e-9)
    assert m["layer_solid_density"] == pytest.approx(7990.0)


def half_covered_plate():
    """Overlapping spheres (spacing R < sqrt 2 R: no line of sight between them) covering
    the window [0, L] up to x = L/2 exactly, bare beyond; surface cells R / 2, so every cell
    centre short of L/2 is covered and none past it."""
    L, W = 80 * R, 16 * R
    xs = np.arange(0.0, L / 2 - R + 1e-12 * L, R)  # the last column's edge at L/2
    ys = np.arange(0.0, W - 1e-12 * W, R) + 0.5 * R
    return sheet(R, xs, ys, lambda x: np.full_like(x, R), (-2 * R, L + 2 * R), (0.0, W)), L, W


def test_half_covered_plate_has_coverage_one_half_and_one_empty_patch_of_half_the_area():
    bed, L, W = half_covered_plate()
    m = layer_metrics(bed, plate_height=0.0, gap=3 * R, x_range=(0.0, L), densities=[RHO], surface_cell_size=R / 2)
    assert m["coverage"] == 0.5
    assert m["empty_patch_count"] == 1
    assert m["empty_patch_area"] == pytest.approx(0.5 * L * W, rel=1e-12)
    assert m["largest_empty_patch_area"] == pytest.approx(0.5 * L * W, rel=1e-12)
    assert m["empty_patch_count_d50"] == 1


def test_a_hole_across_the_periodic_y_boundary_is_one_patch():
    covered = np.ones((10, 8), bool)
    covered[3:6, :2] = False
    covered[3:6, -1:] = False
    covered[8, 4] = False
    labels, count = empty_patches(covered, periodic_y=True)
    assert count == 2
    assert len(np.unique(labels[~covered])) == 2 and np.all(labels[covered] == 0)
    assert np.sum(labels == labels[3, 0]) == 9
    assert empty_patches(covered, periodic_y=False)[1] == 3


def test_tilted_surface_has_the_roughness_of_a_plane():
    # overlapping spheres whose tops follow z = a x: the caps add a roughness of order 0.1 r,
    # negligible against a L / sqrt 12 at r = L / 200
    L, a = 1e-3, 0.2
    r = L / 200
    xs = np.arange(-0.1 * L, 1.1 * L + 1e-12, r)
    ys = np.arange(20) * r
    bed = sheet(r, xs, ys, lambda x: r + a * (x + 0.1 * L), (-0.2 * L, 1.2 * L), (0.0, 20 * r))
    m = layer_metrics(bed, plate_height=0.0, gap=0.3 * L, x_range=(0.0, L), densities=[RHO])
    assert m["coverage"] == 1.0 and m["empty_patch_count"] == 0
    assert m["surface_rq"] == pytest.approx(a * L / math.sqrt(12), rel=1e-3)
    assert m["surface_ra"] == pytest.approx(a * L / 4, rel=1e-3)
    assert m["mean_surface_height"] == pytest.approx(2 * r + a * 0.6 * L, abs=0.1 * r)  # caps: up to 0.1 r lower


def test_a_random_layer_below_the_gap_never_exceeds_gap_rho_0_74():
    rng = np.random.default_rng(3)
    radii = rng.uniform(17.5e-6, 32.5e-6, 1500)
    bed = sequential_deposition(radii, 1.2e-3, 0.4e-3, rng, n_trials=80)
    gap = 100e-6
    layer = bed.subset(bed.positions[:, 2] + bed.radii <= gap)  # what a blade at the gap would leave
    a = layer_analysis(layer, plate_height=0.0, gap=gap, x_range=(0.1e-3, 1.1e-3), densities=[RHO],
                       nominal_packing_fraction=0.74)
    m = a.metrics
    assert 0.3 < m["gap_packing_fraction"] and m["mass_per_area"] <= gap * RHO * 0.74
    assert m["mass_per_area_ratio"] <= 1.0
    assert np.mean(a.maps.phi) == pytest.approx(m["layer_packing_fraction"], rel=1e-9)
    assert m["layer_packing_fraction_sd"] > 0
    assert 0.5 < m["coverage"] < 1.0
    assert m["empty_patch_area"] == pytest.approx((1 - m["coverage"]) * m["window_area"], rel=1e-12)
    # the mass is the exact cut volume: the column's volume plus the parts outside it make the whole
    full = layer_metrics(layer, plate_height=0.0, gap=gap, x_range=(0.0, 1.2e-3), densities=[RHO])
    assert full["solid_volume_per_area"] * 1.2e-3 * 0.4e-3 == pytest.approx(layer.volumes.sum(), rel=1e-9)
    json.dumps(m, allow_nan=False)


def test_segregation_along_x_and_with_depth():
    small, large = 20e-6, 30e-6
    W = 240e-6
    ys = np.arange(0.0, W - 1e-12, 2 * large)
    # along x: small spheres in the first half, large in the second
    left = sheet(small, np.arange(small, 600e-6, 2 * small), ys, lambda x: np.full_like(x, small), (0, 1.2e-3), (0, W))
    right = sheet(large, np.arange(600e-6 + large, 1.2e-3, 2 * large), ys, lambda x: np.full_like(x, large),
                  (0, 1.2e-3), (0, W))
    bed = Bed(positions=np.vstack([left.positions, right.positions]),
              radii=np.concatenate([left.radii, right.radii]), box_low=left.box_low, box_high=left.box_high,
              periodic=left.periodic)
    m = layer_metrics(bed, plate_height=0.0, gap=100e-6, x_range=(0.0, 1.2e-3), densities=[RHO], cell_size=100e-6)
    along = m["mean_diameter_along_x"]
    assert along["mean_diameter"][0] == pytest.approx(2 * small) and along["mean_diameter"][-1] == pytest.approx(2 * large)
    assert m["segregation_x"] > 0.2
    # with depth: large spheres resting on a layer of small ones
    top = sheet(large, np.arange(large, 1.2e-3, 2 * large), ys, lambda x: np.full_like(x, 2 * small + large),
                (0, 1.2e-3), (0, W))
    bottom = sheet(small, np.arange(small, 1.2e-3, 2 * small), np.arange(0.0, W - 1e-12, 2 * small),
                   lambda x: np.full_like(x, small), (0, 1.2e-3), (0, W))
    bed = Bed(positions=np.vstack([bottom.positions, top.positions]),
              radii=np.concatenate([bottom.radii, top.radii]), box_low=top.box_low, box_high=top.box_high,
              periodic=top.periodic)
    m = layer_metrics(bed, plate_height=0.0, gap=100e-6, x_range=(0.0, 1.2e-3), densities=[RHO],
                      supply_radii=np.array([small, large]))
    depth = m["mean_diameter_with_depth"]
    filled = [d for d in depth["mean_diameter"] if d is not None]
    assert filled[0] == pytest.approx(2 * small) and filled[-1] == pytest.approx(2 * large)
    assert m["segregation_depth"] > 0.2
    assert m["supply_mean_diameter"] == pytest.approx(small + large)
    assert m["layer_to_supply_mean_diameter"] == pytest.approx(m["layer_mean_diameter"] / (small + large))


def test_an_empty_plate_is_bare_and_weighs_nothing():
    bed = Bed(positions=np.zeros((0, 3)), radii=np.zeros(0), box_low=[0, 0, 0], box_high=[1e-3, 2e-4, 1e-3],
              periodic=[False, True, False])
    m = layer_metrics(bed, plate_height=0.0, gap=1e-4, x_range=(0.0, 1e-3), densities=[RHO], cell_size=1e-4)
    assert m["coverage"] == 0.0 and m["empty_patch_count"] == 1
    assert m["empty_patch_area"] == pytest.approx(1e-3 * 2e-4)
    assert m["layer_packing_fraction"] == 0.0 and m["mass_per_area"] == 0.0 and m["n_particles_in_window"] == 0
    with pytest.raises(ValueError, match="cell_size"):
        layer_metrics(bed, plate_height=0.0, gap=1e-4, x_range=(0.0, 1e-3), densities=[RHO])


@pytest.mark.parametrize("kwargs, field", [
    (dict(gap=0.0), "gap"),
    (dict(gap=float("nan")), "gap"),
    (dict(x_range=(5e-4, 1e-4)), "x_range"),
    (dict(x_range=(0.0, 5.0)), "x_range"),
    (dict(x_range="wide"), "x_range"),
    (dict(plate_height="low"), "plate_height"),
    (dict(cell_size=-1.0), "cell_size"),
    (dict(nominal_packing_fraction=1.5), "nominal_packing_fraction"),
    (dict(densities=None), "densities"),
    (dict(densities={"unobtainium": 1.0}), "densities"),
    (dict(densities=[-5.0]), "densities"),
])
def test_bad_arguments_are_refused_naming_them(kwargs, field):
    bed = lattice_bed(R, 10, 4, 1)  # no scene: no densities to default to
    args = dict(plate_height=0.0, gap=2 * R, x_range=(2 * R, 18 * R), densities=[RHO]) | kwargs
    with pytest.raises(ValueError, match=field):
        layer_metrics(bed, **args)


def test_the_layer_page_holds_every_metric_its_definition_and_the_figures(tmp_path):
    import matplotlib.pyplot as plt

    from analysis.spreading import LAYER_QUANTITIES, layer_side_view, write_layer_report
    from yadelib.fileio import OutputFolderError

    rng = np.random.default_rng(5)
    before = sequential_deposition(rng.uniform(17.5e-6, 32.5e-6, 400), 0.8e-3, 0.3e-3, rng)
    after = before.subset(before.positions[:, 2] + before.radii <= 80e-6)
    a = layer_analysis(after, plate_height=0.0, gap=80e-6, x_range=(0.1e-3, 0.7e-3), densities=[RHO])
    path = write_layer_report(tmp_path / "out", after, a.metrics, a.maps, before=before)
    page = open(path, encoding="utf-8").read()
    assert path.endswith("report.html") and page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    for key in ("layer_packing_fraction", "coverage", "surface_rq", "mass_per_area", "empty_patch_count"):
        assert f"<td class='key'>{key}</td>" in page and LAYER_QUANTITIES[key][1] in page
    assert page.count("<figure>") >= 5  # phi map, height map, side view after and before, segregation
    assert "Local packing fraction (radical Voronoi)" in page
    for title in ("Local packing fraction map", "Surface height map", "Side view after the pass",
                  "Side view before the pass", "Size segregation"):
        assert title in page
    fig, ax = plt.subplots()
    layer_side_view(ax, before, plate_height=0.0, x_range=(0.1e-3, 0.7e-3), gap=80e-6)
    assert len(ax.collections) == 1 and len(ax.collections[0].get_offsets()) >= before.n
    plt.close(fig)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputFolderError, match="out_dir"):
        write_layer_report(tmp_path / "file", after, a.metrics, a.maps)


def test_vertical_spin_share_of_a_bed_with_one_spinning_and_one_moving_sphere():
    """One sphere spins about z at w (KE 1/5 m r^2 w^2), one translates at v (KE 1/2 m v^2): the
    share is the first over their sum, and the largest |w_z| is w."""
    from analysis.spread_studies import vertical_spin_numbers

    w, v = 300.0, 1e-3
    bed = Bed(positions=[[1e-4, 1e-4, R], [3e-4, 1e-4, R]], radii=[R, R], box_low=[0, 0, 0],
              box_high=[4e-4, 2e-4, 1e-3], periodic=[False, True, False],
              velocities=[[0, 0, 0], [v, 0, 0]], angular_velocities=[[0, 0, -w], [0, 0, 0]],
              material_names=["PA12"], scene={"materials": {"PA12": {"density": RHO}}})
    m = 4.0 / 3.0 * math.pi * R ** 3 * RHO
    spin, move = 0.2 * m * R ** 2 * w ** 2, 0.5 * m * v ** 2
    out = vertical_spin_numbers(bed)
    assert out["ke_spin_z_share"] == pytest.approx(spin / (spin + move), rel=1e-12)
    assert out["max_vertical_spin"] == w
