"""The LAMMPS pass (yadelib.lammps_spread): particles are conserved through a pass and the layer is
measured by the same analysis; a blade whose edge passes above the heap leaves it as a blade far above it does; a
roller turning as a region spreads too; what LAMMPS cannot express is refused before it starts.
Tiny scenes (60 soft spheres in a 150 um wide periodic strip, a dosed column: a heap on a smooth plate runs off it while it settles, as spheres without rolling resistance do),
seconds each."""
import json
import os
import subprocess

import numpy as np
import pytest

from yadelib.config import ConfigError, load_scene

from conftest import ROOT

SPREAD_SMALL = os.path.join(ROOT, "experiments", "scenes", "spread_small.toml")
# Without rolling resistance the spheres a blade leaves on a smooth plate roll on and off its edges
# (YADE's pass does the same on this scene): the runs stop 15 ms after the traverse, not settled,
# with the layer still on the plate.
TINY = {  # the small spreading scene cut down: 60 spheres in a dosing column
    "box.length_x": 900e-6, "box.length_y": 150e-6,
    "box.height": 1.0e-3, "insertion.x_min": 110e-6, "insertion.x_max": 400e-6, "insertion.z_bottom": 250e-6,
    "insertion.z_top": 550e-6, "insertion.group_size": 30, "insertion.target_value": 60, "plate.length_x": 600e-6,
    "recoater.x_end": 700e-6, "recoater.speed": 0.1, "stopping.max_time": 0.045, "supply.kind": "column",
    "fidelity.ke_threshold": 1e-3,  # the preset's, not the scene's 1e-4: these passes test mechanics, in seconds
}


ROLLER_CAP = 0.03  # [s]: the roller scene's supply.max_settle_time (0.05 s) is not below TINY's max_time


def tiny(**more):
    return load_scene(SPREAD_SMALL).with_overrides({**TINY, **more})


@pytest.fixture(scope="module")
def blade_pass(tmp_path_factory):
    from yadelib.lammps_spread import spread_layer

    scene = tiny()
    return scene, spread_layer(scene, tmp_path_factory.mktemp("lammps_blade"))


def test_every_particle_is_accounted_for_through_a_lammps_pass(blade_pass):
    scene, (bed, supply, acc) = blade_pass
    assert bed.engine == "lammps" and supply.n == 60
    assert acc["particles_in"] == 60 == acc["particles_on_plate"] + acc["particles_in_front"] + acc["particles_past_edge"]
    assert bed.n + acc["particles_past_edge"] == 60
    # the blade ended past the plate's edge: what it pushed is collected, a layer is left behind
    assert acc["particles_past_edge"] > 0 and acc["particles_on_plate"] > 0 and acc["particles_in_front"] == 0
    assert np.all(np.mod(bed.positions[:, 0], bed.box_lengths[0]) <= scene.plate.length_x + scene.recoater.speed * 0.01)
    extra = bed.provenance["extra"]
    assert extra["tool"]["kind"] == "blade" and extra["fix"] == "wall/gran/region" and extra["phase"] == "done"
    assert extra["traverse_frames"] >= 20 and 0 < extra["max_overlap_fraction_traverse"] < 0.15  # the pass's frames
    assert bed.provenance["engine"] == "lammps" and bed.provenance["scene_id"] == scene.identity()
    assert extra["supply_release"]["rule"] == "settled" and extra["supply_release"]["ke_star"] < 1e-3


def test_the_lammps_layer_is_measured_by_the_shared_analysis(blade_pass):
    from analysis.spreading import layer_metrics
    from yadelib.spreading import layer_window

    scene, (bed, supply, acc) = blade_pass
    gap, rho = scene.recoater.gap, scene.materials["PA12_soft"].density
    x0, x1 = layer_window(scene)
    m = layer_metrics(bed, plate_height=scene.plate_height, gap=gap, x_range=(x0, x1), supply_radii=supply.radii)
    x = np.mod(bed.positions[:, 0], bed.box_lengths[0])
    inside = (x >= x0) & (x < x1)
    direct = rho * np.sum(bed.volumes[inside]) / ((x1 - x0) * bed.box_lengths[1])
    assert 0 < m["mass_per_area"] <= gap * rho * 0.74 and 0 < direct <= gap * rho * 0.74
    assert 0 < m["layer_packing_fraction"] < 0.74 and 0 < m["coverage"] <= 1
    assert m["n_particles_in_window"] == int(inside.sum())


def test_a_gap_above_the_heap_leaves_it_unchanged_in_lammps(tmp_path):
    """With no rolling resistance the spheres of a released column on a smooth plate still creep (KE*
    below the threshold is not rest), so the heap after a blade passing above it is compared with
    the heap after the same traverse of a blade far above it: the same, to the last bit."""
    from yadelib.lammps_spread import spread_layer

    high = {"insertion.z_bottom": 700e-6, "insertion.z_top": 900e-6}
    above, supply, acc = spread_layer(tiny(**high, **{"recoater.gap": 300e-6}), tmp_path / "above")
    far, far_supply, far_acc = spread_layer(tiny(**high, **{"recoater.gap": 600e-6}), tmp_path / "far")
    assert supply.top < 300e-6  # the heap was below the blade's edge
    assert above.provenance["extra"]["phase"] == "done" == far.provenance["extra"]["phase"]  # both passes ran
    assert supply.positions.tolist() == far_supply.positions.tolist()  # the same supply
    assert acc == far_acc and acc["particles_in_front"] == 0 and acc["particles_on_plate"] > 0
    assert above.positions.tolist() == far.positions.tolist()
    assert above.velocities.tolist() == far.velocities.tolist()


def test_a_counter_rotating_lammps_roller_spreads_a_layer_and_conserves_the_particles(tmp_path):
    from yadelib.lammps_spread import spread_layer, spread_script, spread_setup

    scene = load_scene(os.path.join(ROOT, "experiments", "scenes", "spread_small_roller.toml")).with_overrides(
        {**TINY, "insertion.x_min": 210e-6, "insertion.x_max": 500e-6, "recoater.x_start": 105e-6,
         "recoater.x_end": 650e-6, "supply.max_settle_time": ROLLER_CAP})
    script = spread_script(spread_setup(scene))
    assert "cylinder y" in script and "rotate v_tool_theta" in script and " 0 -1 0" in script
    bed, supply, acc = spread_layer(scene, tmp_path)
    assert bed.provenance["extra"]["phase"] == "done"
    assert acc["particles_in"] == 60 == acc["particles_on_plate"] + acc["particles_in_front"] + acc["particles_past_edge"]
    assert acc["particles_on_plate"] > 0 and acc["particles_past_edge"] > 0


@pytest.mark.parametrize("recoater", ["spread_small.toml", "spread_small_roller.toml"])
def test_the_tool_keeps_its_contacts_through_the_release(recoater):
    """LAMMPS drops a fix's contact history when the fix is deleted.  The tool's fix wall/gran/region
    is made once, before the supply settles, on a region moved (a roller also turned) by variables
    that are 0 until the release and are redefined then: the spheres leaning on the tool keep their
    tangential and rolling springs into the traverse, as YADE's tool keeps its interactions (it was
    unfixed and made anew at the release)."""
    from yadelib.lammps_spread import spread_script, spread_setup

    roller = {"insertion.x_min": 210e-6, "insertion.x_max": 500e-6, "recoater.x_start": 105e-6, "recoater.x_end": 650e-6,
              "supply.max_settle_time": ROLLER_CAP}
    setup = spread_setup(load_scene(os.path.join(ROOT, "experiments", "scenes", recoater)).with_overrides(
        {**TINY, **(roller if "roller" in recoater else {})}))
    lines = spread_script(setup).splitlines()
    tool_fixes = [k for k, L in enumerate(lines) if L.startswith("fix ") and L.endswith("region tool")]
    regions = [k for k, L in enumerate(lines) if L.startswith("region          tool ")]
    settle = lines.index("label           settle_loop")
    release = next(k for k, L in enumerate(lines) if L.startswith('print           "YADELIB_SUPPLY '))
    traverse = next(k for k, L in enumerate(lines) if L.startswith("run ") and k > release)
    assert len(tool_fixes) == len(setup.tool_coeffs) and max(tool_fixes) < settle  # made once, before the supply settles
    assert len(regions) == 1 and regions[0] < settle and "move v_tool_dx NULL NULL" in lines[regions[0]]
    assert not [L for L in lines if L.startswith("unfix") and L.split()[1].startswith("tool")]
    assert "region          tool delete" not in lines
    travel = [k for k, L in enumerate(lines) if L.startswith("variable        tool_dx equal ")]
    assert len(travel) == 2 and lines[travel[0]].split()[3] == "0" and travel[0] < regions[0]
    assert release < travel[1] < traverse  # the travel starts at the release
    if setup.scene.recoater.kind == "roller":
        assert "rotate v_tool_theta" in lines[regions[0]]
        turn = [k for k, L in enumerate(lines) if L.startswith("variable        tool_theta equal ")]
        assert len(turn) == 2 and lines[turn[0]].split()[3] == "0" and release < turn[1] < traverse


@pytest.mark.parametrize("override, field", [
    ({"plate.kind": "rough", "recoater.gap": 130e-6}, "plate.kind"),
    ({"recoater.edge_radius": 20e-6}, "recoater.edge_radius"),
])
def test_a_tool_lammps_cannot_express_is_refused_naming_the_field(override, field):
    from yadelib.lammps_spread import spread_setup

    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        spread_setup(tiny(**override))


def test_the_command_writes_the_bed_the_layer_and_the_page_and_refuses_a_finished_folder(tmp_path):
    from yadelib.config import save_scene

    scene_path = tmp_path / "tiny.toml"
    save_scene(tiny(), scene_path)
    cmd = ["/usr/bin/python3", os.path.join(ROOT, "experiments", "lammps_spread.py"), "--scene", str(scene_path),
           "--out", str(tmp_path / "out")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 3, proc.stderr  # not settled (the layer rolls on), its data saved
    layer = json.load(open(tmp_path / "out" / "layer.json"))
    for key in ("layer_packing_fraction", "layer_packing_fraction_sd", "coverage", "surface_rq", "mass_per_area",
                "particles_in", "particles_on_plate", "particles_in_front", "particles_past_edge"):
        assert key in layer
    assert layer["particles_in"] == 60 and layer["engine"] == "lammps"
    assert (tmp_path / "out" / "report.html").stat().st_size > 0 and (tmp_path / "out" / "bed.npz").exists()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert again.returncode == 2 and "finished" in again.stderr and "Traceback" not in again.stderr
    bad = subprocess.run(cmd[:-1] + [str(tmp_path / "bad"), "--set", "recoater.edge_radius=20e-6"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert bad.returncode == 2 and "recoater.edge_radius" in bad.stderr and not (tmp_path / "bad").exists()


def test_layer_comparison_judges_phi_absolutely_and_mass_per_area_relative_to_the_reference():
    from analysis.compare import layer_comparison, layer_comparison_table

    yade = [{"layer_packing_fraction": p, "coverage": 0.9, "mass_per_area": m} for p, m in
            ((0.50, 0.100), (0.52, 0.102), (0.54, 0.104))]
    lammps = [{"layer_packing_fraction": p, "coverage": 0.8, "mass_per_area": m} for p, m in
              ((0.505, 0.106), (0.525, 0.108), (0.545, 0.110))]
    comp = layer_comparison(yade + lammps, ["yade"] * 3 + ["lammps"] * 3)
    s, d = comp["statistics"], comp["differences"]["lammps"]
    assert s["yade"]["layer_packing_fraction"]["mean"] == pytest.approx(0.52)
    assert s["yade"]["layer_packing_fraction"]["sd"] == pytest.approx(0.02)
    phi, mass = d["layer_packing_fraction"], d["mass_per_area"]
    assert phi["difference"] == pytest.approx(-0.005) and phi["within_tolerance"] is True
    assert mass["tolerance"] == pytest.approx(0.03 * 0.102)  # 3 % of YADE's mean
    assert mass["difference"] == pytest.approx(-0.006) and mass["within_tolerance"] is False
    assert "coverage" in layer_comparison_table(comp) and "**no**" in layer_comparison_table(comp)
