"""The scene config: every documented bad input is refused with a message naming the field;
load -> save -> load is identical; overrides re-validate."""
import tomllib

import pytest

from yadelib.config import ConfigError, dumps_scene, load_scene, loads_scene, save_scene, scene_from_dict
from yadelib.materials import CATALOGUE

from conftest import REFERENCE_SCENE


def reference_data():
    with open(REFERENCE_SCENE, "rb") as fh:
        return tomllib.load(fh)


def test_reference_loads_with_its_documented_values(reference_scene):
    s = reference_scene
    m = s.materials["PA12_soft"]
    assert (m.density, m.youngs_modulus, m.poisson_ratio, m.restitution, m.friction) == (1010.0, 1.7e6, 0.4, 0.8, 0.5)
    assert s.box.kind == "periodic" and s.box.length_x == 500e-6
    assert s.insertion.group_size * 8 == s.insertion.target_value == 1600
    assert s.contact.law == "hertz_mindlin" and s.time_step.fraction == 0.1


def test_load_save_load_is_identical(tmp_path, reference_scene):
    path = tmp_path / "scene.toml"
    save_scene(reference_scene, path)
    again = load_scene(path)
    assert again == reference_scene
    assert dumps_scene(again) == dumps_scene(reference_scene)
    assert again.identity() == reference_scene.identity()


def test_catalogue_has_the_six_materials_with_sources():
    for name in ("PA12", "PA11", "316L", "Ti-6Al-4V", "AlSi10Mg", "soda-lime glass"):
        entry = CATALOGUE[name]
        assert entry["density"] > 0 and entry["youngs_modulus"] > 0 and entry["source"]


def test_mixture_by_volume_and_every_catalogue_material_loads():
    data = reference_data()
    data["materials"] = {name.replace(" ", "_"): {"base": name} for name in CATALOGUE}
    psd = {"kind": "normal", "mean": 50e-6, "std": 5e-6, "d_min": 35e-6, "d_max": 65e-6}
    data["powder"] = {"fraction_basis": "volume", "components": [
        {"material": "PA12", "fraction": 0.7, "size_distribution": psd},
        {"material": "soda-lime_glass", "fraction": 0.3, "size_distribution": psd}]}
    s = scene_from_dict(data)
    assert len(s.powder.components) == 2 and s.materials["316L"].youngs_modulus == 193e9
    assert loads_scene(dumps_scene(s)) == s


BAD = [
    # (dotted path to change, new value, field named in the message)
    ("materials.PA12_soft.restitution", 0.0, "materials.PA12_soft.restitution"),
    ("materials.PA12_soft.restitution", 1.2, "materials.PA12_soft.restitution"),
    ("materials.PA12_soft.friction", -0.1, "materials.PA12_soft.friction"),
    ("materials.PA12_soft.youngs_modulus", 0.0, "materials.PA12_soft.youngs_modulus"),
    ("materials.PA12_soft.density", -5.0, "materials.PA12_soft.density"),
    ("materials.PA12_soft.poisson_ratio", 0.5, "materials.PA12_soft.poisson_ratio"),
    ("materials.PA12_soft.base", "unobtainium", "materials.PA12_soft.base"),
    ("powder.components.0.size_distribution.diameters", [35e-6, -40e-6], "size_distribution.diameters[1]"),
    ("powder.components.0.size_distribution.fractions", [0.5, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0], "size_distribution.fractions"),
    ("powder.components.0.size_distribution.kind", "gamma", "size_distribution.kind"),
    ("powder.components.0.size_distribution.basis", "mass", "size_distribution.basis"),
    ("powder.components.0.material", "steel", "powder.components[0].material"),
    ("box.length_x", 80e-6, "box.length_x"),
    ("box.kind", "round", "box.kind"),
    ("box.height", 0.0, "box.height"),
    ("insertion.z_top", 5e-3, "insertion.z_top"),
    ("insertion.z_top", 860e-6, "insertion.z_top"),
    ("insertion.group_size", 0, "insertion.group_size"),
    ("insertion.group_size", 2.5, "insertion.group_size"),
    ("insertion.target_kind", "mass", "insertion.target_kind"),
    ("insertion.target_value", -1, "insertion.target_value"),
    ("insertion.interval", -0.01, "insertion.interval"),
    ("insertion.velocity", 1.0, "insertion.velocity"),
    ("contact.law", "jkr", "contact.law"),
    ("time_step.fraction", 0.0, "time_step.fraction"),
    ("time_step.fraction", 2.0, "time_step.fraction"),
    ("time_step.rule", "contact_time", "time_step.rule"),
    ("stopping.ke_threshold", 0.0, "stopping.ke_threshold"),
    ("stopping.max_time", -1.0, "stopping.max_time"),
    ("checks.max_overlap_fraction", 1.5, "checks.max_overlap_fraction"),
    ("seed", -3, "seed"),
    ("gravity", "down", "gravity"),
]


@pytest.mark.parametrize("path,value,named", BAD, ids=[f"{p}={v!r}" for p, v, _ in BAD])
def test_bad_value_is_refused_naming_the_field(reference_scene, path, value, named):
    with pytest.raises(ConfigError) as err:
        reference_scene.with_overrides({path: value})
    message = str(err.value)
    assert named in message
    shown = value[1] if path.endswith("diameters") else value  # a list is reported element-wise
    assert repr(shown) in message or str(shown) in message
    assert message.split(": ", 1)[1].strip()  # and says what is allowed


def test_viscoelastic_law_refuses_a_restitution_it_cannot_reach(reference_scene):
    with pytest.raises(ConfigError, match=r"materials\.PA12_soft\.restitution.*viscoelastic"):
        reference_scene.with_overrides({"contact.law": "viscoelastic", "time_step.rule": "contact_time",
                                        "time_step.fraction": 0.02, "materials.PA12_soft.restitution": 0.1})


def test_unknown_key_is_refused():
    data = reference_data()
    data["box"]["lenght_x"] = 1e-3
    with pytest.raises(ConfigError, match=r"box\.lenght_x.*unknown key"):
        scene_from_dict(data)


def test_missing_required_key_is_refused():
    data = reference_data()
    del data["insertion"]["group_size"]
    with pytest.raises(ConfigError, match=r"insertion\.group_size.*required key is missing"):
        scene_from_dict(data)
    data = reference_data()
    del data["box"]
    with pytest.raises(ConfigError, match=r"'box'.*required"):
        scene_from_dict(data)


def test_component_fractions_must_sum_to_one():
    data = reference_data()
    comp = data["powder"]["components"][0]
    comp["fraction"] = 0.6
    data["powder"]["components"] = [comp, dict(comp, fraction=0.3)]
    with pytest.raises(ConfigError, match=r"powder\.components\.fraction.*sum to 1"):
        scene_from_dict(data)


def test_not_toml_is_refused(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scene(bad)
