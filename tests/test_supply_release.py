"""The supply's release (``yadelib.spreading.supply_release``), one rule in YADE and in LAMMPS: a
supply that never reaches its KE* threshold is released ``supply.max_settle_time`` after the last
insertion, whatever its KE*, and the tool spreads it; without that cap the same supply holds the
run to ``stopping.max_time`` and the tool never starts.  Each bed says which rule released it.
The scene: 60 spheres in a dosing column (``test_lammps_spread.TINY``), seconds a run."""
import os
import re

import pytest

from yadelib.config import ConfigError, load_scene

from conftest import ROOT

SPREAD_SMALL = os.path.join(ROOT, "experiments", "scenes", "spread_small.toml")
TINY = {
    "box.length_x": 900e-6, "box.length_y": 150e-6,
    "box.height": 1.0e-3, "insertion.x_min": 110e-6, "insertion.x_max": 400e-6, "insertion.z_bottom": 250e-6,
    "insertion.z_top": 550e-6, "insertion.group_size": 30, "insertion.target_value": 60, "plate.length_x": 600e-6,
    "recoater.x_end": 700e-6, "recoater.speed": 0.1, "stopping.max_time": 0.045, "supply.kind": "column",
    "supply.ke_threshold": 1e-12,  # never reached by these 60 spheres in 45 ms
}
CAP = 0.025  # [s] after the last insertion; twice the fall from insertion.z_top is 0.021 s


def tiny(**more):
    return load_scene(SPREAD_SMALL).with_overrides({**TINY, **more})


def yade_pass(scene, out):
    """(bed, the pass's record, the last insertion's simulated time [s])."""
    from yadelib.recoater import spread_layer

    bed, run, pass_ = spread_layer(scene, str(out), progress=False, vtk=False)
    return bed, bed.provenance["extra"]["stages"][0], run.last_insertion_time - run.t0


def lammps_pass(scene, out):
    from yadelib import lammps
    from yadelib.lammps_spread import spread_layer, spread_setup

    bed, _, _ = spread_layer(scene, out)
    log = open(os.path.join(out, lammps.LOG_NAME)).read()
    last_step = int(re.findall(r"^YADELIB_INSERTED group=\d+ step=(\d+)", log, re.M)[-1])
    return bed, bed.provenance["extra"], last_step * spread_setup(scene).dt


PASSES = {"yade": yade_pass, "lammps": lammps_pass}


@pytest.mark.parametrize("engine", sorted(PASSES))
def test_a_supply_that_never_settles_is_released_by_the_cap_and_spread(engine, tmp_path):
    scene = tiny(**{"supply.max_settle_time": CAP})
    bed, record, last_insertion = PASSES[engine](scene, tmp_path / "run")
    release = record["supply_release"]
    assert record["phase"] == "done" and release["rule"] == "capped"
    assert release["ke_star"] >= scene.supply.ke_threshold  # the threshold was never met
    waited = release["time_s"] - last_insertion
    assert CAP - 1e-9 <= waited <= CAP + scene.stopping.check_interval + 1e-9  # at the first check past the cap
    assert record["conserved"] and record["particles_on_plate"] > 0 and record["particles_past_far_edge"] > 0


@pytest.mark.parametrize("engine", sorted(PASSES))
def test_without_the_cap_the_same_supply_holds_the_run_and_the_tool_never_starts(engine, tmp_path):
    bed, record, _ = PASSES[engine](tiny(), tmp_path / "run")
    assert record["phase"] == "supply" and record["supply_release"] is None
    assert bed.status == "not settled" and record["particles_past_far_edge"] == 0 and record["particles_on_plate"] == 0


def test_a_cap_the_run_would_never_reach_is_refused_naming_the_field():
    with pytest.raises(ConfigError) as err:
        tiny(**{"supply.max_settle_time": CAP, "stopping.max_settle_time": CAP})
    assert err.value.field == "supply.max_settle_time" and "stopping.max_settle_time" in str(err.value)
    assert tiny(**{"supply.max_settle_time": CAP, "stopping.max_settle_time": 2 * CAP}).supply.max_settle_time == CAP


def test_the_release_threshold_is_the_supplys_own_or_the_scenes():
    from yadelib.spreading import supply_release

    assert supply_release(tiny()) == (1e-12, 0.0)
    default = tiny(**{"supply.ke_threshold": 0.0, "supply.max_settle_time": CAP})
    assert supply_release(default) == (default.stopping.ke_threshold, CAP)
    # the fields at their defaults are not written: the scenes' identities (their runs' folders) stay
    assert load_scene(SPREAD_SMALL).with_overrides({"supply.ke_threshold": 0.0, "supply.max_settle_time": 0.0}
                                                   ).identity() == load_scene(SPREAD_SMALL).identity()
