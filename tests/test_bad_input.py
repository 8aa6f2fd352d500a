"""Bad input to every command that reads a scene: exit status 2, a message naming the file or the
field on stderr, no traceback, nothing written.  Each case is a subprocess (seconds in all: the
commands stop before YADE or LAMMPS start)."""
import os
import subprocess
import sys

import pytest

from conftest import REFERENCE_SCENE, ROOT

REFERENCE_TEXT = open(REFERENCE_SCENE).read()


def scene_file(tmp_path, case):
    """(path of the scene file of ``case``, what the message must name)."""
    path = tmp_path / f"{case}.toml"
    if case == "missing":
        return path, str(path)
    if case == "folder":
        return tmp_path, str(tmp_path)
    if case == "not_utf8":
        path.write_bytes(REFERENCE_TEXT.replace('name = "reference"', 'name = "caf\xe9"').encode("latin-1"))
        return path, str(path)
    if case == "not_toml":
        path.write_text("name = \n")
        return path, str(path)
    if case == "base_list":
        path.write_text(REFERENCE_TEXT.replace('base = "PA12"', 'base = ["PA12"]'))
        return path, "materials.PA12_soft.base"
    if case == "material_list":
        path.write_text(REFERENCE_TEXT.replace('material = "PA12_soft"', 'material = ["PA12_soft"]'))
        return path, "powder.components[0].material"
    if case == "command_in_name":
        path.write_text(REFERENCE_TEXT.replace('name = "reference"', 'name = "x\\nshell touch FILE\\n#"'))
        return path, "'name'"
    raise ValueError(case)


def run(script, *args):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "experiments", script), *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=120, cwd=ROOT)


def assert_refused(proc, names):
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert names in proc.stderr, proc.stderr



assert all(s in REFERENCE_TEXT for s in ('base = "PA12"', 'material = "PA12_soft"', 'name = "reference"'))
CASES = ["missing", "folder", "not_utf8", "not_toml", "base_list", "material_list", "command_in_name"]


@pytest.mark.parametrize("case", CASES)
def test_deposit_refuses_a_bad_scene_file(tmp_path, case):
    scene, names = scene_file(tmp_path, case)
    out = tmp_path / "out"
    assert_refused(run("deposit.py", "--scene", scene, "--out", out), names)
    assert not out.exists()


@pytest.mark.parametrize("assignment,names", [
    ("materials.PA12_soft=[1]", "materials.PA12_soft"),
    ("powder.components.x=1", "powder.components.x"),
    ("powder.components.0.material=[\"PA12_soft\"]", "powder.components[0].material"),
    ("name=\"a b\"", "'name'"),
    ("friction", "dotted.path=VALUE"),
])
def test_deposit_refuses_a_bad_set(tmp_path, assignment, names):
    out = tmp_path / "out"
    assert_refused(run("deposit.py", "--scene", REFERENCE_SCENE, "--out", out, "--set", assignment), names)
    assert not out.exists()


@pytest.mark.parametrize("case", ["missing", "folder", "material_list", "command_in_name"])
def test_lammps_deposit_refuses_a_bad_scene_file_before_lammps_starts(tmp_path, case):
    scene, names = scene_file(tmp_path, case)
    out = tmp_path / "out"
    assert_refused(run("lammps_deposit.py", "--scene", scene, "--out", out), names)
    assert not out.exists()
    assert not list(tmp_path.rglob("FILE"))


@pytest.mark.parametrize("script,extra", [
    ("layers.py", ["--layers", "2", "--layer-thickness", "120e-6", "--out", "{out}"]),
    ("compare_lammps.py", ["--runs", "{out}"]),
    ("level.py", ["--synthetic", "--out", "{out}"]),
    ("calibrate_surface_energy.py", ["--target", "0.45", "--bracket", "1e-5", "1e-3", "--out", "{out}"]),
])
@pytest.mark.parametrize("case", ["missing", "not_utf8", "base_list"])
def test_every_command_reading_a_scene_refuses_it_the_same_way(tmp_path, script, extra, case):
    scene, names = scene_file(tmp_path, case)
    out = tmp_path / "out"
    proc = run(script, "--scene", scene, *[a.format(out=out) for a in extra])
    assert_refused(proc, names)
    assert not out.exists()


@pytest.mark.parametrize("script,extra", [("analyse.py", ["--out", "{out}/r.html"]), ("level.py", ["--out", "{out}"])])
@pytest.mark.parametrize("case", ["missing", "not_a_bed"])
def test_a_missing_or_broken_bed_file_exits_2_naming_it(tmp_path, script, extra, case):
    bed = tmp_path / "bed.npz"
    if case == "not_a_bed":
        bed.write_text("not a bed\n")
    out = tmp_path / "out"
    args = [bed] if script == "analyse.py" else ["--bed", bed]
    proc = run(script, *args, *[a.format(out=out) for a in extra])
    assert_refused(proc, f"bed file {str(bed)!r}")


SPREAD_SMALL = os.path.join(ROOT, "experiments", "scenes", "spread_small.toml")
BAD_SPREADING = [
    ("recoater.gap=0.0", "recoater.gap"),
    ("recoater.gap=-1e-4", "recoater.gap"),
    ("recoater.speed=50.0", "recoater.speed"),
    ("recoater.kind=\"brush\"", "recoater.kind"),
    ("recoater.x_end=1.0", "recoater.x_end"),
    ("plate.kind=\"glass\"", "plate.kind"),
    ("supply.kind=\"pile\"", "supply.kind"),
    ("supply.ke_threshold=-1e-4", "supply.ke_threshold"),
    ("supply.ke_threshold=\"low\"", "supply.ke_threshold"),
    ("supply.max_settle_time=-0.1", "supply.max_settle_time"),
    ("supply.max_settle_time=0.01", "supply.max_settle_time"),  # below twice the fall from insertion.z_top
    ("supply.max_settle_time=0.5", "supply.max_settle_time"),  # not below stopping.max_time
    ("supply.colour=1", "supply.colour"),
]


@pytest.mark.parametrize("assignment,names", BAD_SPREADING)
def test_a_bad_recoater_plate_or_supply_field_is_refused_naming_it(tmp_path, assignment, names):
    out = tmp_path / "out"
    proc = run("spread.py", "--scene", SPREAD_SMALL, "--out", out, "--set", assignment)
    assert_refused(proc, f"scene field '{names}'")
    assert not out.exists()


@pytest.mark.parametrize("case", ["missing", "not_toml", "base_list"])
def test_spread_refuses_a_bad_scene_file(tmp_path, case):
    scene, names = scene_file(tmp_path, case)
    out = tmp_path / "out"
    assert_refused(run("spread.py", "--scene", scene, "--out", out), names)
    assert not out.exists()


def test_spread_refuses_a_scene_without_a_recoater_and_a_checkpointed_bed_plate(tmp_path):
    out = tmp_path / "out"
    assert_refused(run("spread.py", "--scene", REFERENCE_SCENE, "--out", out), "'recoater'")
    assert_refused(run("spread.py", "--scene", SPREAD_SMALL, "--out", out, "--set", "plate.kind=\"bed\"",
                       "--set", "plate.bed_height=200e-6", "--checkpoint-every", "60"), "plate.kind")
    assert not out.exists()


def test_deposit_refuses_a_spreading_scene_naming_the_command_that_runs_it(tmp_path):
    out = tmp_path / "out"
    assert_refused(run("deposit.py", "--scene", SPREAD_SMALL, "--out", out), "experiments/spread.py")
    assert not out.exists()


POUR_SCENE = os.path.join(ROOT, "experiments", "scenes", "reference_pour.toml")


def test_the_comparison_and_the_insertion_velocity_report_refuse_a_bad_set_or_swapped_scenes(tmp_path):
    out = tmp_path / "out"
    assert_refused(run("compare_lammps.py", "--scene", REFERENCE_SCENE, "--runs", out, "--set", 'fidelity="faster"'),
                   "scene field 'fidelity.preset'")
    common = ["--zero-runs", out, "--pour-runs", out, "--report", out / "r"]
    assert_refused(run("insertion_velocity.py", "--zero-scene", REFERENCE_SCENE, "--pour-scene", POUR_SCENE, *common,
                       "--set", "insertion.velocity_rule=\"fall\""), "scene field 'insertion.velocity_rule'")
    assert_refused(run("insertion_velocity.py", "--zero-scene", POUR_SCENE, "--pour-scene", REFERENCE_SCENE, *common),
                   "--zero-scene needs insertion.velocity_rule = 'constant'")
    assert not out.exists()


COHESIVE_SCENE = os.path.join(ROOT, "experiments", "scenes", "cohesive_small.toml")


@pytest.mark.parametrize("scene,extra,names", [
    (REFERENCE_SCENE, ["--bracket", "1e-5", "1e-3"], "materials.PA12_soft.surface_energy"),  # a law without adhesion
    (COHESIVE_SCENE, ["--bracket", "1e-3", "1e-5"], "--bracket"),
    (COHESIVE_SCENE, ["--bracket", "1e-5", "1e-3", "--set", "contact.rolling_friction=-0.1"], "contact.rolling_friction"),
])
def test_the_surface_energy_calibration_refuses_what_cannot_run(tmp_path, scene, extra, names):
    out = tmp_path / "out"
    assert_refused(run("calibrate_surface_energy.py", "--scene", scene, "--target", "0.45", "--out", out, *extra), names)
    assert not out.exists()
