"""The recoater pass (YADE): particles are conserved through a pass, a gap below the smallest sphere lets
nothing under the blade, a tool over an empty plate or above a heap touches nothing and does no work,
a roller spreads too, the layer's mass per area stays below gap x rho x 0.74,
a pass killed mid-traverse and resumed ends with the layer of the run not killed, bit for bit, and two
layers (the platform lowered between the passes) are each accounted for.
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
    "fidelity.ke_threshold": 1e-3,  # the preset's, not the scene's 1e-4: these passes test mechanics, in seconds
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
    # released by its KE* (the scene's threshold: no supply.ke_threshold), no cap
    assert record["supply_release"]["rule"] == "settled" and record["supply_release"]["ke_star"] < 1e-3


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
         "recoater.x_end": 650e-6, "recoater.speed": 0.05, "plate.length_x": 630e-6,  # a window to measure in
         # the rigid roller presses the spheres it rolls over into the plate: more overlap than a pour
         "checks.max_overlap_fraction": 0.15})
    bed, run, pass_ = spread(scene, tmp_path)
    acc = pass_.accounting(run)
    assert pass_.done(run)
    assert acc["particles_in"] == 60 == acc["particles_on_plate"] + acc["particles_in_front"] + acc["particles_past_edge"]
    assert acc["particles_on_plate"] > 0 and acc["particles_past_edge"] > 0 and pass_.work(run) > 0


# A heap that stays put: 30 spheres poured freely (supply.kind = "heap") onto a rough plate (fixed spheres of
# d_min), with rolling resistance (hertz_mindlin_dmt, mu_r = 0.3, no adhesion) and e = 0.5, between x = 300
# and 550 um, 190 um ahead of the tool's front at rest.
HEAP = {"supply.kind": "heap", "plate.kind": "rough", "contact.law": "hertz_mindlin_dmt", "contact.rolling_friction": 0.3,
        "materials.PA12_soft.restitution": 0.5, "insertion.x_min": 300e-6, "insertion.x_max": 550e-6, "plate.length_x": 630e-6,
        "insertion.target_value": 30, "insertion.group_size": 30, "stopping.max_time": 0.1}
# Between the settled supply and the end of the run, with no tool touching it, spheres of that heap crept
# by up to 0.2 d_min (one realisation) and 0.57 d_min (another, after the insertion order changed), most by
# less than 0.02 d_min; a blade that touched it (a gap of 80 um, below the heap's top of 154 um) pushed 11
# of its 28 spheres off the plate and moved those it left by up to 2.7 d_min.
CREEP = 1.0 * 35e-6


def heap_pass(tmp_path, gap, x_end, **more):
    """A pass over HEAP (and ``more``) with the tool's lowest point ``gap`` [m] above the plate, stopping at
    ``x_end`` [m]: (bed, run, pass, supply bed, largest |force| [N] on the tool, along x, y or z, at any step)."""
    from yadelib import recoater
    from yadelib.bed import Bed

    z_bottom = 35e-6 + gap + 70e-6  # the pour starts above the tool's lowest point (a scene rule)
    scene = tiny(**{**HEAP, **more}, **{"recoater.gap": gap, "recoater.x_end": x_end, "insertion.z_bottom": z_bottom,
                            "insertion.z_top": z_bottom + 250e-6})
    run, pass_ = recoater.spreading_run(scene, str(tmp_path), vtk=False, progress=False)
    from yade import utils  # imported by the run

    largest = [0.0]
    step = pass_.step

    def step_and_force():  # the per-step account, then the force on the tool's facets
        step()
        largest[0] = max([largest[0]] + [abs(utils.sumForces(pass_.tool_ids, axis))
                                         for axis in ((1, 0, 0), (0, 1, 0), (0, 0, 1))])

    pass_.step = step_and_force  # what the pass's PyRunner calls every step of the traverse
    bed = run.run()
    return bed, run, pass_, Bed.load(str(tmp_path / "supply.npz")), largest[0]


def displacement(before, after) -> float:
    """Largest displacement [m] of a particle of ``after`` since ``before`` (minimum image in x, y)."""
    index = {int(p): k for k, p in enumerate(before.particle_ids)}
    d = after.positions - before.positions[[index[int(p)] for p in after.particle_ids]]
    d[:, :2] -= after.box_lengths[:2] * np.round(d[:, :2] / after.box_lengths[:2])
    return float(np.max(np.linalg.norm(d, axis=1)))


def test_a_tool_over_an_empty_plate_moves_nothing_and_does_no_work(tmp_path):
    """The blade, its lowest point 100 um above the rough plate's top, crosses the 70 um of the plate behind
    the supply, which a dosing column held between x = 300 and 550 um while it settled (poured freely, a few
    spheres thrown off the heap landed under the tool's path).  It touches nothing: the force on its facets
    is zero at every step (so it moved nothing: by Newton's third law it pushed no body), and so is its work.
    (The released column slumps by itself, by up to 4 d_min: the spheres are not compared before and after.)"""
    bed, run, pass_, supply, force = heap_pass(tmp_path, 100e-6, 130e-6, **{"supply.kind": "column"})
    x = np.mod(supply.positions[:, 0], supply.box_lengths[0])
    assert np.all(x - supply.radii > 130e-6 + pass_.tool.half_width)  # the plate under its path was empty
    assert pass_.done(run) and pass_.travelled == pytest.approx(70e-6, abs=pass_.tool.speed * run.engine.O.dt)
    assert force == 0.0 and pass_.work(run) == 0.0  # not a contact, with the plate or a sphere, at any step
    assert len(run.engine.O.bodies[pass_.tool_ids[0]].intrs()) == 0
    acc = pass_.accounting(run)
    assert acc["particles_on_plate"] == 0 and acc["particles_in_front"] == bed.n > 20  # nothing went under it


def test_a_gap_above_the_heap_leaves_it_unchanged(tmp_path):
    bed, run, pass_, supply, force = heap_pass(tmp_path, 170e-6, 700e-6)
    x = np.mod(supply.positions[:, 0], supply.box_lengths[0])
    # the heap's top (and every sphere thrown off it) a sphere's width below the blade's edge
    assert supply.top < pass_.bottom - 35e-6
    assert pass_.done(run) and np.all(x + supply.radii < pass_.x - pass_.tool.half_width)  # it passed the heap whole
    assert force == 0.0 and pass_.work(run) == 0.0  # not a contact at any step
    assert bed.n == supply.n > 20 and displacement(supply, bed) < CREEP  # none pushed off, none moved
    assert pass_.accounting(run)["particles_on_plate"] == bed.n  # the heap lies behind the blade, on the plate


def test_a_pass_killed_mid_traverse_and_resumed_ends_with_the_layer_of_the_run_not_killed(tmp_path):
    """A checkpointed pass writes a checkpoint halfway through the traverse and goes on to the end
    (the reference); that checkpoint, copied aside as a kill would leave it, is resumed by
    spread.py in a fresh process: the same layer bit for bit (positions, velocities, steps, KE*
    history) and the same layer.json (metrics and accounting) and tool record (travel, work); its VTK series
    goes on from the frame the checkpoint had reached."""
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
    run, pass_ = recoater.spreading_run(scene, str(ref), vtk=True, progress=False, checkpoint_every=1e9)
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
                           "--out", str(killed), "--resume", *sets], env=dict(os.environ, OMP_NUM_THREADS="1"),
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
    expected, _ = measure_layer(bed, scene, run)
    layer = json.loads((killed / "layer.json").read_text())
    for key in ("layer_packing_fraction", "layer_packing_fraction_sd", "coverage", "surface_rq", "mass_per_area",
                "particles_in", "particles_on_plate", "particles_in_front", "particles_past_edge", "tool_work_j"):
        assert layer[key] == expected[key], key
    assert not (killed / "checkpoint.json").exists()  # a finished run keeps no checkpoint
    # the resumed run goes on with the pass's VTK series (spheres and tool) from the frame it had reached,
    # frame for frame the reference's
    frames = {kind: sorted(int(p.name.rsplit("-", 1)[1].split(".")[0]) for p in (killed / "vtk").glob(f"pass-{kind}-*.vtk"))
              for kind in ("spheres", "facets")}
    first = saved["vtk_frame"]
    assert first > 0 and frames["spheres"] == frames["facets"] == list(range(first, first + len(frames["facets"])))
    assert len(frames["facets"]) >= 2
    for k in frames["facets"]:
        for kind in ("spheres", "facets"):
            name = f"pass-{kind}-{k:08d}.vtk"
            assert (killed / "vtk" / name).read_bytes() == (ref / "vtk" / name).read_bytes(), name
    tool_x = [vtk_points(ref / "vtk" / f"pass-facets-{k:08d}.vtk")[:, 0].max() for k in range(first + len(frames["facets"]))]
    assert np.all(np.diff(tool_x) > 0)  # the tool moves on from frame to frame
    # the last frame: the tool at its end (to within a step of its travel; VTK keeps 6 digits)
    assert tool_x[-1] == pytest.approx(pass_.tool.x_end + pass_.tool.half_width, abs=pass_.tool.speed * run.engine.O.dt)


def vtk_points(path):
    """The POINTS of a legacy VTK file [m], (n, 3)."""
    words = path.read_text().split()
    k = words.index("POINTS")
    n = int(words[k + 1])
    return np.array(words[k + 3:k + 3 + 3 * n], float).reshape(n, 3)


def test_two_layers_lower_the_platform_and_spread_again_each_accounted_for(tmp_path):
    """recoater.layers = 2 through spread.py: the second pass runs its tool T higher over the first
    layer, with a new supply of 60 particles (layer 1, ids 60-119); each pass conserves its own particles;
    the spheres of the first layer the second pass pushes off are counted; the stack stays below each
    pass's tool and within (gap + T) x rho x 0.74 per area; layer.json holds one record per layer."""
    import json

    from yadelib.bed import Bed

    out = tmp_path / "two"
    # T below the released second column's top (about 160 um above the first layer), so that the second tool meets it
    thickness, gap = 40e-6, load_scene(SPREAD_SMALL).recoater.gap
    more = {"recoater.layers": 2, "recoater.layer_thickness": thickness, "stopping.max_time": 0.1}
    sets = [f"--set={k}={v!r}" for k, v in {**TINY, **more}.items()]
    cmd = ["/usr/bin/python3", os.path.join(ROOT, "experiments", "spread.py"), "--scene", SPREAD_SMALL, "--out", str(out),
           "--no-vtk", *sets]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    refused = subprocess.run(cmd[:-len(sets)] + sets + ["--checkpoint-every", "60"], env=env, capture_output=True,
                             text=True, timeout=120, cwd=ROOT)
    assert refused.returncode == 2 and "recoater.layers" in refused.stderr and "Traceback" not in refused.stderr
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode in (0, 3), proc.stderr[-3000:]
    layers = json.loads((out / "layer.json").read_text())["layers"]
    assert [r["layer"] for r in layers] == [1, 2] and layers[1]["gap"] == pytest.approx(gap + thickness)
    page = (out / "layers.html").read_text()  # one row per layer, each linking its own page
    assert all(f'href="layer_{k:02d}/report.html"' in page and (out / f"layer_{k:02d}" / "report.html").exists()
               for k in (1, 2))
    beds = [Bed.load(out / f"layer_{k:02d}" / "bed.npz") for k in (1, 2)]
    assert np.array_equal(Bed.load(out / "bed.npz").positions, beds[1].positions)
    rho = load_scene(SPREAD_SMALL).materials["PA12_soft"].density
    for k, (record, bed) in enumerate(zip(layers, beds)):
        assert record["particles_in"] == 60 == (record["particles_on_plate"] + record["particles_in_front"]
                                                + record["particles_past_edge"])
        assert record["phase"] == "done" and record["tool"]["gap"] == pytest.approx(gap + k * thickness)
        # the stack the pass leaves in the window: below its tool's lowest point, and at most close-packed
        x = np.mod(bed.positions[:, 0], bed.box_lengths[0])
        inside = (x >= record["layer_x_range_m"][0]) & (x < record["layer_x_range_m"][1])
        assert np.max(bed.positions[inside, 2] + bed.radii[inside]) <= gap + k * thickness + 0.05 * 35e-6
        assert 0 < record["mass_per_area"] <= (gap + k * thickness) * rho * 0.74
    assert layers[1]["tool_work_j"] > 0  # the second tool met its supply
    first, second = beds
    assert set(first.particle_ids) <= set(range(60)) and set(second.particle_ids[second.layers == 1]) <= set(range(60, 120))
    assert set(second.particle_ids[second.layers == 0]) <= set(first.particle_ids)  # none of layer 0 is made anew
    # the first layer's spheres after the second pass: those left by the first, less those the second pushed off
    assert np.sum(second.layers == 0) == layers[0]["particles_on_plate"] - layers[1]["lower_layers_collected"]
    assert np.sum(second.layers == 1) == layers[1]["particles_on_plate"] + layers[1]["particles_in_front"]


def test_a_bed_plate_is_deposited_levelled_and_spread_over_with_its_particles_counted(tmp_path):
    """plate.kind = "bed": the scene's powder poured into a build chamber over the plate and levelled so
    that no sphere reaches above bed_height; the supply is then spread over it: the spread layer
    (layer 1) is accounted for on its own and the bed's spheres (layer 0) the pass pushes off are counted."""
    from yadelib.bed import Bed

    height = 140e-6
    # the blade 100 um above the bed, below the top of the released column (about 160 um high on the bed)
    scene = tiny(**{"plate.kind": "bed", "plate.bed_height": height, "recoater.gap": 100e-6,
                    "insertion.z_bottom": 400e-6, "insertion.z_top": 700e-6, "stopping.max_time": 0.1})
    assert scene.plate_height == height
    bed, run, pass_ = spread(scene, tmp_path)
    made = pass_.bed_plate
    levelled = Bed.load(str(tmp_path / "bed_plate_levelled.npz"))
    assert made["deposition_status"] == "settled" and made["n_deposited"] > made["n_bed"] == levelled.n > 40
    assert np.all(levelled.positions[:, 2] + levelled.radii <= height)  # levelled: nothing above bed_height
    x = np.mod(levelled.positions[:, 0], levelled.box_lengths[0])
    assert np.all((x > 0) & (x < scene.plate.length_x))  # the bed lies over the plate, held by the chamber
    assert pass_.done(run) and pass_.bottom == pytest.approx(height + scene.recoater.gap)
    acc = pass_.accounting(run)
    assert acc["particles_in"] == 60 == acc["particles_on_plate"] + acc["particles_in_front"] + acc["particles_past_edge"]
    assert acc["particles_on_plate"] > 0 and pass_.work(run) > 0
    assert np.sum(bed.layers == 1) == acc["particles_on_plate"] + acc["particles_in_front"]
    assert np.sum(bed.layers == 0) == levelled.n - acc["lower_layers_collected"]
    assert bed.provenance["extra"]["stages"][0]["bed_plate"] == made
