"""Fidelity presets (yadelib.fidelity): the fast preset's settings are computed from the scene
at load, by the stated rules, and an override that cannot work is refused naming the field.

The rules are checked against formulas written out here: Hertz's peak overlap
(15 m* v^2 / (16 E* sqrt(R_e)))^(2/5), the Rayleigh time pi r sqrt(rho / G) / (0.1631 nu + 0.8766)."""
import math
import os

import numpy as np
import pytest

from yadelib import contact, fidelity
from yadelib.config import ConfigError, dumps_scene, load_scene, loads_scene

from conftest import REFERENCE_SCENE, ROOT

FAST_FILE = os.path.join(ROOT, "experiments", "scenes", "reference_fast.toml")
SMALL = os.path.join(ROOT, "tests", "scenes", "small.toml")


def rayleigh(r, rho, E, nu):
    return math.pi * r * math.sqrt(rho / (E / (2 * (1 + nu)))) / (0.1631 * nu + 0.8766)


def expected_fast(scene):
    """(stiffness factor, T_R of the softened stiffness) of the fast preset for a one-material
    scene, from the formulas."""
    m = next(iter(scene.materials.values()))
    d_min = min(scene.powder.components[0].size_distribution.diameters)
    r = d_min / 2
    mass = 4 / 3 * math.pi * r ** 3 * m.density
    E_star = 1 / (2 * (1 - m.poisson_ratio ** 2) / m.youngs_modulus)
    v = math.sqrt(2 * scene.gravity * scene.insertion.z_top)
    hertz = lambda m_, R_: (15 * m_ * v ** 2 / (16 * E_star * math.sqrt(R_))) ** 0.4  # noqa: E731
    overlap = max(hertz(mass / 2, r / 2), hertz(mass, r / 2)) / d_min  # pair of smallest; smallest on the floor
    f = min(1.0, max(0.3, (overlap / 0.0237) ** 2.5))
    return f, rayleigh(r, m.density, f * m.youngs_modulus, m.poisson_ratio)


@pytest.fixture(scope="module")
def fast():
    return load_scene(FAST_FILE)


def test_the_fast_file_is_the_reference_scene_at_fidelity_fast(fast):
    ref = load_scene(REFERENCE_SCENE)
    assert fast.fidelity.preset == "fast" and ref.fidelity.preset == "reference"
    assert fast == ref.with_overrides({"name": "reference_fast", "fidelity": "fast"})


def test_on_the_reference_scene_the_preset_gives_the_calibrated_point(fast):
    """E x 0.3, dt 0.6 T_R of the softened stiffness, KE* 1e-3 (reports/speed_error, fast_dt0.6)."""
    s = fidelity.settings(fast)
    assert s.stiffness_factor == pytest.approx(0.3, rel=1e-3)
    assert fast.materials["PA12_soft"].youngs_modulus == pytest.approx(5.1e5, rel=1e-3)
    assert fast.time_step.rule == "fixed" and fast.time_step.value == pytest.approx(2.608054456439556e-06, rel=1e-3)
    assert s.time_step_fraction == 0.6 and fast.stopping.ke_threshold == 1e-3
    assert s.impact_overlap_fraction == pytest.approx(fidelity.FAST_IMPACT_OVERLAP, rel=1e-9)  # the overlap rule governs
    lo, hi = s.pair_restitution_error
    assert -0.05 <= lo < 0 < hi <= 0.05


@pytest.mark.parametrize("overrides", [
    {},
    {"materials.PA12_soft.youngs_modulus": 3.4e6},
    {"materials.PA12_soft.youngs_modulus": 2.0e5},  # already soft: not softened further
    {"materials.PA12_soft.density": 4000.0},
    {"powder.components.0.size_distribution.diameters": [52.5e-6, 60e-6, 67.5e-6, 75e-6, 82.5e-6, 90e-6, 97.5e-6]},
    {"insertion.z_top": 2.5e-3, "box.height": 3.0e-3},
])
def test_the_preset_is_computed_from_the_scene_not_stored(fast, overrides):
    s = fast.with_overrides(overrides)
    given = fidelity.given_scene(s)
    f, t_r = expected_fast(given)
    settings = fidelity.settings(s)
    assert settings.stiffness_factor == pytest.approx(f, rel=1e-9)
    assert s.materials["PA12_soft"].youngs_modulus == pytest.approx(f * given.materials["PA12_soft"].youngs_modulus, rel=1e-12)
    # 0.6 T_R of the softened stiffness, unless that loses more than 5 % of the pair restitution
    lo, hi = fidelity.restitution_error(s, 0.6 * t_r)
    fraction = 0.6 if max(-lo, hi) <= 0.05 else settings.time_step_fraction
    assert fraction in (0.6, 0.55) and s.time_step.value == pytest.approx(fraction * t_r, rel=1e-9)
    if overrides:
        assert s.time_step.value != pytest.approx(fast.time_step.value, rel=1e-3)
    if overrides.get("materials.PA12_soft.youngs_modulus") == 2.0e5:
        assert f == 1.0
    if overrides.get("materials.PA12_soft.youngs_modulus") == 3.4e6:
        assert f == 0.3  # never softer than the calibrated factor


def test_the_scene_is_written_as_given_and_loads_back_the_same(fast):
    text = dumps_scene(fast)
    assert 'fidelity = "fast"' in text and "youngs_modulus = 1700000.0" in text and 'rule = "rayleigh"' in text
    again = loads_scene(text)
    assert again == fast and again.identity() == fast.identity()
    over = fast.with_overrides({"fidelity.time_step_fraction": 0.4, "fidelity.ke_threshold": 1e-4})
    assert "[fidelity]" in dumps_scene(over) and loads_scene(dumps_scene(over)) == over
    assert over.time_step.value == pytest.approx(0.4 / 0.6 * fast.time_step.value, rel=1e-12)
    assert over.stopping.ke_threshold == 1e-4 and fidelity.record(over)["predicted_error"] is None


def test_where_0_6_rayleigh_times_lose_too_much_restitution_the_step_is_smaller(fast):
    lossy = fast.with_overrides({"materials.PA12_soft.restitution": 0.5})
    s = fidelity.settings(lossy)
    assert s.time_step_fraction < 0.6
    assert max(-s.pair_restitution_error[0], s.pair_restitution_error[1]) <= 0.05
    lo, hi = fidelity.restitution_error(lossy, 0.6 * s.rayleigh_time)
    assert max(-lo, hi) > 0.05


@pytest.mark.parametrize("overrides, field, words", [
    ({"fidelity.time_step_fraction": 1.5}, "fidelity.time_step_fraction", "Rayleigh time of the softened stiffness"),
    ({"fidelity.time_step_fraction": 0.9}, "fidelity.time_step_fraction", "pair restitution error"),
    ({"fidelity.stiffness_factor": 0.01}, "fidelity.stiffness_factor", "checks.max_overlap_fraction"),
    ({"fidelity.stiffness_factor": 1.5}, "fidelity.stiffness_factor", "(0, 1]"),
    ({"fidelity.ke_threshold": -1e-3}, "fidelity.ke_threshold", "> 0"),
    ({"fidelity.preset": "faster"}, "fidelity.preset", "'reference', 'fast'"),
    ({"time_step.fraction": 0.2}, "time_step", "fidelity.time_step_fraction"),
    ({"stopping.ke_threshold": 1e-5}, "stopping.ke_threshold", "fidelity.ke_threshold"),
])
def test_an_override_that_cannot_work_is_refused_naming_the_field(fast, overrides, field, words):
    with pytest.raises(ConfigError) as err:
        fast.with_overrides(overrides)
    assert err.value.field == field and words in str(err.value)


def test_the_reference_preset_takes_no_override():
    with pytest.raises(ConfigError, match=r"fidelity\.stiffness_factor.*fast preset only"):
        load_scene(REFERENCE_SCENE).with_overrides({"fidelity.stiffness_factor": 0.5})


def test_a_bed_records_its_fidelity_settings_and_predicted_error(tmp_path):
    from yadelib.deposition import deposit

    scene = load_scene(SMALL).with_overrides({"fidelity": "fast", "stopping.max_time": 0.005})
    bed = deposit(scene, str(tmp_path), progress=False)
    rec = bed.provenance["extra"]["fidelity"]
    assert rec["preset"] == "fast" and rec["time_step_s"] == bed.provenance["dt_s"] == scene.time_step.value
    assert rec["stiffness_factor"] == pytest.approx(expected_fast(fidelity.given_scene(scene))[0], rel=1e-9) == 1.0
    assert rec["ke_threshold"] == 1e-3 and rec["predicted_error"]["dZ"] == 0.017
    assert "validated on five small scenes" in rec["validation"] and rec["fallback"] == ""
    assert bed.scene["materials"]["PA12_soft"]["youngs_modulus"] == 1.7e5  # the scene as written
    assert load_scene(SMALL).with_overrides({}).fidelity.preset == "reference"
    ref = deposit(load_scene(SMALL).with_overrides({"stopping.max_time": 0.002}), str(tmp_path / "ref"), progress=False)
    assert ref.provenance["extra"]["fidelity"]["preset"] == "reference" and ref.provenance["extra"]["fidelity"]["stiffness_factor"] == 1.0
    assert ref.provenance["extra"]["fidelity"]["predicted_error"]["dphi"] == 0.0012
    assert np.isclose(ref.provenance["extra"]["fidelity"]["time_step_s"], ref.provenance["dt_s"], rtol=1e-12)


def test_lammps_runs_the_fast_settings_and_records_them(fast, tmp_path):
    from yadelib import lammps

    small = {"box.length_x": 300e-6, "box.length_y": 300e-6, "insertion.group_size": 100,
             "insertion.target_value": 100}
    s = fast.with_overrides(small)
    setup = lammps.lammps_setup(s)
    assert setup.dt == s.time_step.value == pytest.approx(0.6 * fidelity.settings(s).rayleigh_time, rel=1e-12)
    assert f"v_ke_star < {lammps._g(1e-3)}" in lammps.input_script(setup)
    bed = lammps.deposit(s.with_overrides({"stopping.max_time": 3 * setup.dt}), tmp_path)
    rec = bed.provenance["extra"]["fidelity"]
    assert rec["preset"] == "fast" and rec["time_step_s"] == setup.dt and rec["predicted_error"]["dphi"] == 0.0


def test_shipped_scenes_use_the_preset_not_a_literal_time_step():
    """A shipped scene that wants faster settings says fidelity = "fast"; a literal dt
    (time_step.rule = "fixed") would go wrong silently under a --set of E, density or PSD."""
    import glob

    paths = sorted(glob.glob(os.path.join(ROOT, "experiments", "scenes", "**", "*.toml"), recursive=True))
    paths += sorted(glob.glob(os.path.join(ROOT, "tests", "scenes", "*.toml")))
    assert len(paths) >= 10
    # the scene as written (a fast scene runs at the fixed dt its preset computed)
    fixed = [p for p in paths if fidelity.given_scene(load_scene(p)).time_step.rule == "fixed"]
    assert fixed == []
    assert load_scene(FAST_FILE).fidelity.preset == "fast"


def test_the_governing_rule_is_named_for_each_kind_of_scene(reference_scene):
    fast = reference_scene.with_overrides({"fidelity": "fast"})
    assert fidelity.governing_rules(reference_scene) == "-"
    assert fidelity.governing_rules(fast) == "overlap rule; Δt 0.6 T_R"
    # ten times stiffer: the overlap target would need more than x 0.3, the floor holds
    assert fidelity.governing_rules(fast.with_overrides({"materials.PA12_soft.youngs_modulus": 1.7e7})).startswith("floor 0.3")
    # ten times softer: already above the target overlap (3.68 %), inside the calibrated range, not softened
    soft = fast.with_overrides({"materials.PA12_soft.youngs_modulus": 1.7e5})
    assert fidelity.governing_rules(soft).startswith("not softened") and fidelity.settings(soft).stiffness_factor == 1.0
    over = fast.with_overrides({"fidelity": {"preset": "fast", "time_step_fraction": 0.4}})
    assert fidelity.governing_rules(over) == "overlap rule; Δt override"


def test_the_fast_preset_does_not_soften_a_scene_with_adhesion():
    """Softer adhesive spheres stick more (E / 10 loosened the adhesive study bed by 0.029 in phi):
    with a surface energy the preset keeps E, and still computes its time step and KE* threshold."""
    base = load_scene(os.path.join(ROOT, "experiments", "scenes", "cohesive_small.toml")).with_overrides(
        {"fidelity": "fast", "materials.PA12_soft.youngs_modulus": 1.7e6})
    dry = base.with_overrides({"materials.PA12_soft.surface_energy": 0.0})
    assert 0.3 <= fidelity.settings(dry).stiffness_factor < 0.5  # the overlap rule softens it without adhesion
    sticky = fidelity.settings(base)
    assert sticky.stiffness_factor == 1.0 and sticky.ke_threshold == 1e-3
    assert sticky.time_step == pytest.approx(sticky.time_step_fraction * contact.scene_rayleigh_time(fidelity.given_scene(base)))
    assert fidelity.governing_rules(base).startswith("not softened (adhesion)")
    assert next(iter(base.materials.values())).youngs_modulus == 1.7e6


def test_above_bo_100_the_fast_preset_takes_the_reference_time_step_fraction():
    """0.55 T_R held at Bo = 100 on the adhesive study scene; a 316L bed at Bo = 139 never settled
    at 0.6 T_R and settled at 0.1 T_R: above Bo = 100 the preset falls back to 0.1 T_R."""
    base = load_scene(os.path.join(ROOT, "experiments", "scenes", "cohesive_small.toml")).with_overrides({"fidelity": "fast"})
    at_100 = base.with_overrides({"materials.PA12_soft.surface_energy": 4.128e-4})
    above = base.with_overrides({"materials.PA12_soft.surface_energy": 6.2e-4})
    assert 99.9 < fidelity.adhesive_bond_number(at_100) <= 100.0
    assert fidelity.adhesive_bond_number(above) == pytest.approx(150.2, rel=1e-3)
    assert fidelity.settings(at_100).time_step_fraction == 0.55
    fallback = fidelity.settings(above)
    assert fallback.time_step_fraction == 0.1 and fallback.stiffness_factor == 1.0 and fallback.ke_threshold == 1e-3
    assert fallback.time_step == pytest.approx(0.1 * contact.scene_rayleigh_time(fidelity.given_scene(above)))
    assert fidelity.governing_rules(above).endswith("Δt adhesion fallback 0.1 T_R (Bo > 100)")
    assert fidelity.adhesive_bond_number(base.with_overrides({"materials.PA12_soft.surface_energy": 0.0})) == 0.0


def test_a_frictionless_scene_falls_back_to_its_reference_settings_and_says_why(reference_scene):
    from yadelib import laws

    frictionless = reference_scene.with_overrides({"materials.PA12_soft.friction": 0.0})
    fast = frictionless.with_overrides({"fidelity": "fast"})
    x = fidelity.settings(fast)
    assert x.stiffness_factor == 1.0 and fast.materials["PA12_soft"].youngs_modulus == 1.7e6
    assert fast.time_step.value == pytest.approx(laws.scene_time_step(frictionless), rel=1e-12)
    # stopped at the converged KE* (frictionless beds at the scene's 1e-4 stop before they jam)
    assert frictionless.stopping.ke_threshold == 1e-4 and fast.stopping.ke_threshold == 1e-5
    rec = fidelity.record(fast)
    assert rec["preset"] == "fast" and rec["fallback"].startswith("low friction")
    assert rec["predicted_error"]["point"] == fidelity.PREDICTED_ERROR["low_friction"]["point"]
    assert fidelity.governing_rules(fast) == "fallback to reference settings, KE* 1e-05: low friction"
    # at the calibrated friction limit the preset applies; an explicit override is the user's choice
    assert fidelity.settings(fast.with_overrides({"materials.PA12_soft.friction": 0.1})).stiffness_factor < 1.0
    over = fast.with_overrides({"fidelity": {"preset": "fast", "time_step_fraction": 0.4}})
    assert not fidelity.settings(over).fallback and fidelity.record(over)["predicted_error"] is None


def test_a_scene_already_softer_than_the_calibrated_range_falls_back_to_its_reference_settings(reference_scene):
    # the reference softened 100x: the floor impact overlaps 9.2 % of d_min, above the calibrated 3.7 %
    soft = reference_scene.with_overrides({"materials.PA12_soft.youngs_modulus": 1.7e4, "checks.max_overlap_fraction": 0.2,
                                           "fidelity": "fast"})
    assert fidelity.impact_overlap_fraction(fidelity.given_scene(soft)) > fidelity.CALIBRATED_MAX_IMPACT_OVERLAP
    x = fidelity.settings(soft)
    assert x.fallback.startswith("impact overlap above the calibrated range") and x.stiffness_factor == 1.0
    from yadelib import laws

    assert x.time_step == laws.scene_time_step(fidelity.given_scene(soft)) and x.ke_threshold == 1e-4
    assert soft.time_step.value == x.time_step and soft.materials["PA12_soft"].youngs_modulus == 1.7e4
    # tests/scenes/small.toml (2.83 %) is inside it: not softened, but fast
    small = load_scene(SMALL).with_overrides({"fidelity": "fast"})
    assert not fidelity.settings(small).fallback and fidelity.settings(small).ke_threshold == 1e-3
