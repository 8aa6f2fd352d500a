"""A sphere on the floor and on the recoater's tool, in YADE and in LAMMPS (``yadelib.impact``'s
``yade_wall_contact``/``lammps_wall_contact``, the small spreading scene: mu_r = 0.3, 35 um): both
engines give it the contact of YADE's wall bodies (``contact.YADE_WALL_RADII``): R* = R/2 on the
floor (a box) and 2R/3 on the tool (facets), from its rest overlap under its weight (Hertz, 1e-6),
and the rolling cap (mu_r / 2) R_mean m g, R_mean = R and 3R/2, from the deceleration of its rolling
without slip, (mu_r / 2) R_mean g / (7/5 R) (1e-3).  LAMMPS' plane and block alone have R* = R and
the cap mu_r R |F_n|: a rolling sphere would stop twice as fast there (3/4 of the way on the tool).
About 5 s."""
import os

import pytest

from yadelib import impact
from yadelib.config import load_scene

from conftest import ROOT

SPREAD_SMALL = os.path.join(ROOT, "experiments", "scenes", "spread_small.toml")


@pytest.mark.yade
@pytest.mark.lammps
@pytest.mark.parametrize("wall", impact.WALLS)
def test_a_sphere_on_a_wall_has_the_same_contact_in_both_engines(wall):
    scene = load_scene(SPREAD_SMALL)
    expected = impact.wall_contact_expectation(scene, wall)
    yade, lammps = impact.yade_wall_contact(scene, wall), impact.lammps_wall_contact(scene, wall)
    for measured in (yade, lammps):
        assert measured["r_eff"] == pytest.approx(expected["r_eff"], rel=1e-6)
        assert measured["rolling_deceleration"] == pytest.approx(expected["rolling_deceleration"], rel=1e-3)
    assert lammps["rolling_deceleration"] == pytest.approx(yade["rolling_deceleration"], rel=1e-3)
