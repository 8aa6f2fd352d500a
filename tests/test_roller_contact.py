"""A sphere on the roller in LAMMPS (the small roller scene: Rc = 100 um, spheres 17.5-32.5 um,
mu_r = 0.3): LAMMPS' ``region cylinder ... side out`` takes R_L = 2 R Rc / (R + 2 Rc) for R
(``contact.lammps_wall_effective_radius``) where YADE's flat facets take R, so the roller's numbers
(``LammpsSetup.tool_coeffs``) are the flat facet's times c = (R_m + 2 Rc) / (2 Rc) at the mean
radius R_m = 25 um: kn, kt times sqrt(c), mu_r and the surface energy times c, k_roll times c^2.

Measured in LAMMPS (``yadelib.impact.lammps_roller_contact`` / ``lammps_roller_rolling_cap``): a
sphere of R_m resting on the cylinder's top line has YADE's facet R* = 2R/3 from its rest overlap,
the rolling cap (3/4) mu_r R |F_n| and the rolling stiffness krot (1e-6); with the flat facet's
numbers (the roller before) R*, the cap are 1/c = 0.889 of them, the rolling stiffness 1/c^2.  At
the PSD's ends the correction is c(R_m) / c(R): R* and the cap +3.4 % at 17.5 um, -3.2 % at
32.5 um.  The dosing column's walls are flat blocks and keep the flat facet's numbers.
Engine-free checks, then about 1 s of LAMMPS."""
import math
import os

import pytest

from yadelib import contact, impact
from yadelib.config import load_scene

from conftest import ROOT

ROLLER = os.path.join(ROOT, "experiments", "scenes", "spread_small_roller.toml")
BLADE = os.path.join(ROOT, "experiments", "scenes", "spread_small.toml")


def roller_scene(**more):
    return load_scene(ROLLER).with_overrides(more) if more else load_scene(ROLLER)


def test_lammps_cylinder_radius_is_the_mean_curvature_radius_and_flat_walls_keep_r():
    R, Rc = 25e-6, 100e-6
    assert contact.lammps_wall_effective_radius(R, Rc) == pytest.approx(1.0 / (1.0 / R + 1.0 / (2.0 * Rc)), rel=1e-15)
    assert contact.lammps_wall_curvature_factor(R, Rc) == pytest.approx(1.125, rel=1e-15)
    assert contact.lammps_wall_effective_radius(R, 0.0) == R and contact.lammps_wall_curvature_factor(R) == 1.0
    with pytest.raises(ValueError, match="wall_radius"):
        contact.lammps_wall_effective_radius(R, -Rc)


@pytest.mark.parametrize("pair", ["granular_dmt", "granular_tsuji"])
def test_the_rollers_numbers_are_the_flat_facets_corrected_at_the_mean_radius(pair):
    from yadelib.lammps_spread import spread_setup

    gamma = 0.02 if pair == "granular_dmt" else 0.0  # J/m^2: so that the pull-off's factor shows
    scene = roller_scene(**{"materials.PA12_soft.surface_energy": gamma})
    setup = spread_setup(scene, pair)
    (t,) = setup.tool_coeffs
    tool, flat = setup.tool_coeffs[t], setup.facet_coeffs[t]
    R_m = contact.material_mean_radius(scene, "PA12_soft")
    c = (R_m + 2.0 * scene.recoater.radius) / (2.0 * scene.recoater.radius)
    assert R_m == pytest.approx(25e-6, rel=1e-12) and c == pytest.approx(1.125, rel=1e-12)
    assert tool.kn == pytest.approx(math.sqrt(c) * flat.kn, rel=1e-12)
    assert tool.kt == pytest.approx(math.sqrt(c) * flat.kt, rel=1e-12)
    assert tool.rolling_friction == pytest.approx(c * flat.rolling_friction, rel=1e-12)
    assert flat.rolling_friction == pytest.approx(0.75 * 0.3, rel=1e-12)  # YADE's facet cap, (3/4) mu_r R |F_n|
    assert tool.rolling_stiffness == pytest.approx(c ** 2 * flat.rolling_stiffness, rel=1e-12)
    assert tool.surface_energy == pytest.approx(c * flat.surface_energy, rel=1e-12)
    assert flat.surface_energy == pytest.approx(2.0 / 3.0 * gamma, rel=1e-12)
    for name in ("restitution", "friction", "xgammat", "tsuji_input"):
        assert getattr(tool, name) == getattr(flat, name)
    # the floor is not touched, and a blade's tool is the flat facet's
    blade = spread_setup(load_scene(BLADE))
    assert blade.tool_coeffs == blade.facet_coeffs


def test_the_input_gives_the_roller_its_numbers_and_the_column_walls_the_flat_ones():
    from yadelib.laws import of
    from yadelib.lammps_spread import spread_script, spread_setup

    scene = roller_scene()
    assert scene.supply.kind == "column"
    setup = spread_setup(scene)
    (t,) = setup.tool_coeffs
    law = of(scene)
    lines = spread_script(setup).splitlines()
    tool = [L for L in lines if L.startswith("fix ") and L.endswith(" region tool")]
    column = [L for L in lines if L.startswith("fix ") and " region column" in L]
    assert tool == [f"fix             tool{t} m{t} wall/gran/region {law.lammps_wall_args(setup.pair, setup.tool_coeffs[t])} "
                    "region tool"]
    assert len(column) == 2 and all(f"wall/gran/region {law.lammps_wall_args(setup.pair, setup.facet_coeffs[t])} "
                                    "region column" in L for L in column)
    assert f"{setup.tool_coeffs[t].kn:.17g}" not in " ".join(column)


def test_a_roller_contact_needs_a_wall_body():
    from yadelib.laws import of

    scene = roller_scene()
    with pytest.raises(ValueError, match="wall_radius"):
        of(scene).lammps_parameters(scene, "PA12_soft", None, "granular_tsuji", wall_radius=100e-6)
    with pytest.raises(ValueError, match="wall_radius"):
        of(scene).lammps_parameters(scene, "PA12_soft", "PA12_soft", "granular_tsuji", wall="facet", wall_radius=1e-4)


@pytest.mark.lammps
def test_a_sphere_of_the_mean_radius_has_yades_facet_contact_on_the_lammps_roller():
    scene = roller_scene()
    c = contact.lammps_wall_curvature_factor(25e-6, scene.recoater.radius)
    after, before = impact.lammps_roller_contact(scene), impact.lammps_roller_contact(scene, flat_numbers=True)
    assert after["radius"] == pytest.approx(25e-6, rel=1e-12)
    assert after["r_eff"] == pytest.approx(after["expected"], rel=1e-6)  # R* = 2R/3, YADE's facet
    assert before["r_eff"] == pytest.approx(after["expected"] / c, rel=1e-6)  # 0.889 of it: the curvature
    cap, cap_before = impact.lammps_roller_rolling_cap(scene), impact.lammps_roller_rolling_cap(scene, flat_numbers=True)
    assert cap["cap"] == pytest.approx(cap["expected"], rel=1e-6)  # (3/4) mu_r R |F_n|
    assert cap_before["cap"] == pytest.approx(cap["expected"] / c, rel=1e-6)
    assert cap["rolling_stiffness"] == pytest.approx(cap["expected_rolling_stiffness"], rel=1e-6)  # YADE's krot
    assert cap_before["rolling_stiffness"] == pytest.approx(cap["expected_rolling_stiffness"] / c ** 2, rel=1e-6)


@pytest.mark.lammps
@pytest.mark.parametrize("radius", [17.5e-6, 32.5e-6])
def test_at_the_psds_ends_the_roller_is_off_by_the_curvature_between_r_and_the_mean(radius):
    scene = roller_scene()
    Rc = scene.recoater.radius
    residual = contact.lammps_wall_curvature_factor(25e-6, Rc) / contact.lammps_wall_curvature_factor(radius, Rc)
    assert abs(residual - 1.0) == pytest.approx(0.034 if radius < 25e-6 else 0.032, abs=5e-4)
    rest = impact.lammps_roller_contact(scene, radius=radius)
    assert rest["r_eff"] == pytest.approx(residual * rest["expected"], rel=1e-6)
    cap = impact.lammps_roller_rolling_cap(scene, radius=radius)
    assert cap["cap"] == pytest.approx(residual * cap["expected"], rel=1e-6)
