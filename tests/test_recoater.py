"""The recoater pass (YADE): particles are conserved through a pass, a gap below the smallest sphere lets
nothing under the blade, a roller spreads too, the layer's mass per area stays below gap x rho x 0.74,
and a pass killed mid-traverse and resumed ends with the layer of the run not killed, bit for bit.
Tiny scenes (60 spheres in a 150 um wide periodic strip), seconds each."""
import os
import subprocess

import numpy as np
import pytest

from yadelib.config import load_scene

from conftest import ROOT

SPREAD_SMALL = os.path.join(ROOT, "experiments", "scenes", "spread_small.toml")
TINY = {  # the small spreading scene cut down: 60 spheres
    "box.length_x": 900e-6, "box.length_y": 150e-6,
    "box.height": 1.0e-3, "insertion.x_min": 110e-6, "insertion.x_max": 400e-6, "insertion.z_bottom": 250e-6,
    "insertion.z_top": 550e-6, "insertion.group_size": 30, "insertion.target_value": 60, "plate.length_x": 600e-6,
    "recoater.x_end": 700e-6, "recoater.speed": 0.1, "stopping.max_time": 0.06,
}


def tiny(**more):
    return load_scene(SPREAD_SMALL).with_overrides({**TINY, **more})


def spread(scene, out=None, **kw):
    from yadelib.recoater import spread_layer

    return spread_layer(scene, str(out) if out else None, progress=False, vtk=False, **kw)


@pytest.fixture(scope="module")
def blade_pass(tmp_path_factory):
    out = tmp_path_factory.mktemp("blade")
    bed, run, pass_ = spread(tiny(), out)
    return bed, run, pass_, out


def test_every_particle_is_accounted_for_through_a_pass(blade_pass):
    bed, run, pass_, _ = blade_pass
    acc = pass_.accounting(run)
    # (a few spheres roll on the smooth plate for ever: the run ends at stopping.max_time, "not settled")
    assert bed.status in ("settled", "not settled") and pass_.done(run)
    assert pass_.travelled == pytest.approx(pass_.distance, abs=pass_.tool.speed * run.engine.O.dt)
    assert acc["particles_in"] == 60 == acc["particles_on_plate"] + acc["particles_in_front"] + acc["particles_past_edge"]
    assert bed.n + acc["particles_past_edge"] == 60 and len(set(pass_.collected)) == len(pass_.collected)
    # the tool ended past the plate's edge: what it pushed is collected, a layer is left behind
    assert acc["particles_past_far_edge"] > 0 and acc["particles_on_plate"] > 0 and acc["particles_in_front"] == 0
    assert acc["particles_past_edge"] == acc["particles_past_far_edge"] + acc["particles_past_back_edge"]
    assert pass_.work(run) > 0  # it pushed the heap
    record = bed.provenance["extra"]["stages"][0]
    assert record["tool"]["kind"] == "blade" and record["tool"]["gap"] == 180e-6 and record["tool"]["speed"] == 0.1
    assert record["particles_past_edge"] == acc["particles_past_edge"]


def test_the_layer_mass_per_area_stays_below_gap_times_density_times_0_74(blade_pass):
    from analysis.spreading import layer_metrics

    bed, run, pass_, _ = blade_pass
    scene = run.scene
    gap, rho = scene.recoater.gap, scene.materials["PA12_soft"].density
    x0, x1 = scene.recoater.x_start + 3 * scene.recoater.half_width, scene.plate.length_x - 2 * scene.recoater.half_width
    metrics = layer_metrics(bed, plate_height=0.0, gap=gap, x_range=(x0, x1))
    # directly from the sphere volumes whose centres lie over the window
    x = np.mod(bed.positions[:, 0], bed.box_lengths[0])
    inside = (x >= x0) & (x < x1)
    direct = rho * np.sum(bed.volumes[inside]) / ((x1 - x0) * bed.box_lengths[1])
    assert 0 < metrics["mass_per_area"] <= gap * rho * 0.74
    assert 0 < direct <= gap * rho * 0.74


def test_a_gap_below_the_smallest_sphere_lets_nothing_under_the_blade(tmp_path):
    scene = tiny(**{"recoater.gap": 0.8 * 35e-6})
    bed, run, pass_ = spread(scene, tmp_path)
    acc = pass_.accounting(run)
    assert pass_.done(run)
    assert acc["particles_on_plate"] == 0  # no centre behind the blade's rear face
    assert acc["particles_past_far_edge"] == 60 and bed.n == 0


def test_a_counter_rotating_roller_spreads_a_layer_and_conserves_the_particles(tmp_path):
    scene = load_scene(os.path.join(ROOT, "experiments", "scenes", "spread_small_roller.toml")).with_overrides(
        {**TINY, "insertion.x_min": 210e-6, "insertion.x_max": 500e-6, "recoater.x_start": 105e-6,
         "recoater.x_end": 650e-6, "recoater.speed": 0.05,
         # the rigid roller presses the spheres it rolls over into the plate: more overlap than a pour
         "checks.max_overlap_fraction": 0.15})
    bed, run, pass_ = spread(scene, tmp_path)
    acc = pass_.accounting(run)
    assert pass_.done(run)
    assert acc["particles_in"] == 60 == acc["particles_on_plate"] + acc["particles_in_front"] + acc["particles_past_edge"]
    assert acc["particles_on_plate"] > 0 and acc["particles_past_edge"] > 0 and pass_.work(run) > 0


def test_a_pass_killed_mid_traverse_and_resumed_ends_with_the_layer_of_the_run_not_killed(tmp_path):
    """A checkpointed pass writes a checkpoint halfway through the traverse and goes on to the end
    (the reference); that checkpoint, copied aside as a kill would leave it, is resumed by
    spread.py in a fresh process: the same layer bit for bit (positions, velocities, steps, KE*
    history) and the same layer.json (metrics and accounting) and tool record (travel, work)."""
    import json
    import shutil
    import sys

    from yadelib import recoater

    sys.path.insert(0, os.path.join(ROOT, "experiments"))
    from spread import measure_layer

    more = {"stopping.max_time": 0.045}
    scene = tiny(**more)
    ref, killed = tmp_path / "reference", tmp_path / "killed"
    killed.mkdir()
    run, pass_ = recoater.spreading_run(scene, str(ref), vtk=False, progress=False, checkpoint_every=1e9)
    copied = {}
    on_chunk, checkpoint = pass_.on_chunk, run.checkpoint

    def mid_traverse(r):
        on_chunk(r)
        if pass_.phase == recoater.TRAVERSE and pass_.travelled > pass_.distance / 2 and not copied:
            r._last_checkpoint = -1e10  # a checkpoint at this check

    def checkpoint_and_copy():
        checkpoint()
        state = json.loads((ref / "checkpoint.json").read_text())
        for name in ("checkpoint.json", state["sim_file"], "supply.npz"):
            shutil.copy(ref / name, killed / name)
        copied["state"] = state

    pass_.on_chunk, run.checkpoint = mid_traverse, checkpoint_and_copy
    bed = run.run()
    saved = copied["state"]["stages"][0]
    assert saved["phase"] == "traverse" and 0.5 * pass_.distance < saved["travelled"] < pass_.distance
    assert pass_.done(run) and bed.n > 0
    sets = [f"--set={k}={v!r}" for k, v in {**TINY, **more}.items()]
    proc = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "experiments", "spread.py"), "--scene", SPREAD_SMALL,
                           "--out", str(killed), "--resume", "--no-vtk", *sets], env=dict(os.environ, OMP_NUM_THREADS="1"),
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode in (0, 3) and "resumed at" in proc.stdout, proc.stderr[-3000:]
    from yadelib.bed import Bed

    resumed = Bed.load(killed / "bed.npz")
    assert resumed.status == bed.status and resumed.n == bed.n
    order, ref_order = np.argsort(resumed.particle_ids), np.argsort(bed.particle_ids)
    assert np.array_equal(resumed.particle_ids[order], bed.particle_ids[ref_order])
    assert np.array_equal(resumed.positions[order], bed.positions[ref_order])
    assert np.array_equal(resumed.velocities[order], bed.velocities[ref_order])
    assert resumed.provenance["steps"] == bed.provenance["steps"]
    assert np.array_equal(resumed.history["ke_star"], bed.history["ke_star"])
    ref_stage, got_stage = bed.provenance["extra"]["stages"][0], resumed.provenance["extra"]["stages"][0]
    for key in ("phase", "travelled_m", "tool_x_m", "work_j", "traverse_simulated_s", "particles_in",
                "particles_on_plate", "particles_in_front", "particles_past_far_edge", "particles_past_back_edge"):
        assert got_stage[key] == ref_stage[key], key
    expected, _ = measure_layer(bed, scene, run, pass_)
    layer = json.loads((killed / "layer.json").read_text())
    for key in ("layer_packing_fraction", "layer_packing_fraction_sd", "coverage", "surface_rq", "mass_per_area",
                "particles_in", "particles_on_plate", "particles_in_front", "particles_past_edge", "tool_work_j"):
        assert layer[key] == expected[key], key
    assert not (killed / "checkpoint.json").exists()  # a finished run keeps no checkpoint
