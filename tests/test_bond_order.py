"""Steinhardt bond order (analysis.bond_order): the known values of perfect lattices, rotation
invariance, and a random bed far from them."""
import math

import numpy as np
import pytest

from analysis.bond_order import BondOrder, bond_order, bonds
from yadelib.bed import Bed
from yadelib.synthetic import FCC_BASIS, fcc_bed, ideal_gas_bed, lattice_sites, simple_cubic_bed

# first-shell Q6 of perfect lattices (Steinhardt et al. 1983; e.g. Lechner & Dellago 2008, table I)
Q6_FCC, Q6_HCP, Q6_BCC, Q6_SC = 0.57452, 0.48476, 0.62854, 0.35355


def _all(bed, **kw):
    return BondOrder(window="all", **kw).compute(bed)


def test_fcc_lattice_gives_its_q6_and_is_crystalline_everywhere():
    b = _all(fcc_bed(cells=(4, 4, 4)))
    inner = b.neighbours == 12  # the floor and top layers miss bonds
    assert inner.sum() > 50
    assert np.allclose(b.local[inner], Q6_FCC, atol=1e-4)
    assert b.crystalline[inner].all()


def test_fully_periodic_lattices_give_the_reference_values():
    """Periodic in x, y and z (a cube of cells, no floor): every sphere has its whole first shell."""
    def periodic(basis, cells, a, radius):
        pos = lattice_sites(basis, cells, a) + 0.25 * a  # off the box faces
        n = np.asarray(cells) * a
        return Bed(positions=pos, radii=np.full(len(pos), radius), box_low=[0, 0, 0], box_high=n,
                   periodic=[True, True, True])

    fcc = _all(periodic(FCC_BASIS, (4, 4, 4), 1.0, 1 / (2 * math.sqrt(2))))
    sc = _all(periodic([(0, 0, 0)], (6, 6, 6), 1.0, 0.5))
    bcc = _all(periodic([(0, 0, 0), (0.5, 0.5, 0.5)], (5, 5, 5), 1.0, math.sqrt(3) / 4), cutoff=1.1)
    for b, q6, k in ((fcc, Q6_FCC, 12), (sc, Q6_SC, 6), (bcc, Q6_BCC, 8)):
        assert np.all(b.neighbours == k)
        assert b.global_order == pytest.approx(q6, abs=1e-4)
        assert b.mean_local == pytest.approx(q6, abs=1e-4)
    assert fcc.crystalline_fraction == 1.0 and bcc.crystalline_fraction == 1.0
    assert sc.crystalline_fraction == 0.0  # 6 bonds: fewer than the 7 solid-like bonds the rule asks for


def test_hcp_lattice_gives_its_q6():
    a = 1.0  # sphere diameter = nearest-neighbour distance
    c = a * math.sqrt(8 / 3)
    nx, ny, nz = 6, 6, 4  # orthorhombic cell: a, sqrt(3) a, c with 4 sites
    basis = [(0, 0, 0), (0.5, 0.5, 0), (0.5, 1 / 6, 0.5), (0, 2 / 3, 0.5)]
    cell = np.array([a, math.sqrt(3) * a, c])
    grid = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    pos = ((grid[:, None, :] + np.array(basis)[None]) * cell).reshape(-1, 3) + 0.1
    bed = Bed(positions=pos, radii=np.full(len(pos), 0.5), box_low=[0, 0, 0], box_high=cell * [nx, ny, nz],
              periodic=[True, True, True])
    b = _all(bed)
    assert np.all(b.neighbours == 12)
    assert b.global_order == pytest.approx(Q6_HCP, abs=1e-4)


def test_order_does_not_depend_on_how_the_lattice_is_turned():
    """Q_l is a rotation invariant: a turned fcc cluster (no periodic axes) gives the same local q6."""
    bed = fcc_bed(cells=(4, 4, 4))
    centre = bed.positions.mean(axis=0)
    rot = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))[0]
    turned = bed.replace(positions=(bed.positions - centre) @ rot.T + 10.0, box_low=[0, 0, 0],
                         box_high=[20.0, 20.0, 20.0], periodic=[False, False, False])
    plain = _all(bed.replace(periodic=[False, False, False], box_high=[20.0, 20.0, 20.0]))
    b = _all(turned)
    assert np.array_equal(b.neighbours, plain.neighbours)
    assert np.allclose(b.local, plain.local, atol=1e-9)


def test_random_spheres_are_far_from_any_lattice():
    gas = ideal_gas_bed(3000, lengths=(1.0, 1.0, 1.0), radius=0.04, rng=np.random.default_rng(1))
    b = _all(gas)
    assert b.global_order < 0.05  # ~ 1 / sqrt(bonds)
    assert b.crystalline_fraction < 0.02
    assert b.mean_neighbours > 1.0


def test_bonds_use_the_minimum_image_and_the_cutoff():
    bed = simple_cubic_bed(cells=(6, 6, 3))
    pairs, vec = bonds(bed.positions, bed.radii, bed.box_low, [6.0, 6.0, 0.0], cutoff=1.2)
    assert len(pairs) == 6 * 6 * 3 * 2 + 6 * 6 * 2  # x and y bonds of every sphere (periodic), z between layers
    assert np.allclose(np.linalg.norm(vec, axis=1), 1.0)
    pairs_sq, _ = bonds(bed.positions, bed.radii, bed.box_low, [6.0, 6.0, 0.0], cutoff=1.5)  # sqrt 2 joins in
    assert len(pairs_sq) > len(pairs)


def test_summary_dict_and_bad_parameters():
    d = bond_order(fcc_bed(cells=(4, 4, 6)), margin=0.5)
    assert d["global_q6"] == pytest.approx(Q6_FCC, abs=1e-3) and d["crystalline_fraction"] == 1.0
    with pytest.raises(ValueError, match="cutoff"):
        BondOrder(cutoff=0, window="all").compute(fcc_bed())
    with pytest.raises(ValueError, match="periodic length along x"):  # 2 cells of 1: a bond could wrap twice
        BondOrder(window="all").compute(simple_cubic_bed(cells=(2, 6, 3)))
    with pytest.raises(ValueError, match="BondOrder window='bulk'"):
        BondOrder(window="bulk").compute(fcc_bed())
    with pytest.raises(ValueError, match="degree"):
        BondOrder(degree=0)
    with pytest.raises(ValueError, match="min_solid_bonds"):
        BondOrder(min_solid_bonds=0)
