"""A spreading study (experiments/study.py over a table whose scene has a [recoater]): each row is
measured by its spread layer (analysis/spread_studies.py), not by a poured bed's bulk numbers;
a row of such a table runs one pass through yade-batch (yadelib.batchrun)."""
import csv
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from yadelib.batchrun import row_folder
from yadelib.config import load_scene
from yadelib.synthetic import lattice_bed

from conftest import ROOT, write_table

pytestmark = pytest.mark.yade  # the tables are read with yade.utils.TableParamReader

SPREAD_SMALL = os.path.join(ROOT, "experiments", "scenes", "spread_small.toml")
R = 25e-6


def made_up_layer(scene, keep_fraction, on_plate, cpu, phase="done"):
    """A square monolayer of touching spheres (R = 25 um) over the plate, the spheres with x above
    ``keep_fraction`` of the box left out, carrying a recoater record as a pass leaves one."""
    bed = lattice_bed(R, 36, 6, 1)  # 1.8 mm x 0.3 mm: the scene's box
    keep = bed.positions[:, 0] < keep_fraction * 1.8e-3
    bed = bed.subset(keep)
    bed.scene, bed.status, bed.material_names = scene.to_dict(), "settled", ["PA12_soft"]
    bed.provenance = {"cpu_time_s": cpu, "extra": {"stages": [{
        "stage": "recoater", "phase": phase, "work_j": 2e-10, "particles_in": 450, "particles_on_plate": on_plate,
        "particles_past_far_edge": 450 - on_plate - 3, "particles_past_back_edge": 3}]}}
    return bed


def test_a_spreading_table_is_measured_by_its_layers_and_their_accounting(tmp_path):
    out, report = tmp_path / "runs", tmp_path / "report"
    table = tmp_path / "speed.table"
    rows = [[f"v{v}_s{s}", f"'{SPREAD_SMALL}'", f"'{out}'", v, s] for v in (0.05, 0.1) for s in (1, 2, 3)]
    write_table(table, ["description", "scene", "out", "recoater__speed", "seed"], rows)
    base = load_scene(SPREAD_SMALL)
    for k, (v, s) in enumerate((v, s) for v in (0.05, 0.1) for s in (1, 2, 3)):
        scene = base.with_overrides({"recoater.speed": v, "seed": s})
        # 0.05 m/s: the whole window covered by the monolayer; 0.1 m/s: only up to x = 0.9 mm
        made_up_layer(scene, 1.0 if v == 0.05 else 0.5, 200 + k, 10.0 + k).save(
            os.path.join(row_folder(scene, str(out)), "bed.npz"))
    res = subprocess.run([sys.executable, os.path.join(ROOT, "experiments", "study.py"), str(table), "--report",
                          str(report)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    study = json.loads((report / "study.json").read_text())
    assert study["x"] == ["recoater__speed"] and [p["x"] for p in study["points"]] == [[0.05], [0.1]]
    full, half = study["points"]
    # a square monolayer covers pi / 4 of the plate; the 0.1 m/s layers end at x = 0.9 mm of a
    # window 0.21-1.2 mm: (0.9 - 0.21) / 0.99 of it
    assert full["mean"]["coverage"] == pytest.approx(math.pi / 4, rel=0.01)
    assert half["mean"]["coverage"] == pytest.approx(math.pi / 4 * 0.69 / 0.99, rel=0.02)
    assert full["mean"]["mass_per_area"] == pytest.approx(1010.0 * math.pi * R / 3, rel=0.02)  # window ends cut spheres
    # the accounting and the cost come from the pass's record: seeds 200-202 and 203-205 on the plate
    assert full["mean"]["particles_on_plate"] == pytest.approx(201) and full["std"]["particles_on_plate"] == pytest.approx(1)
    assert half["mean"]["particles_on_plate"] == pytest.approx(204) and half["mean"]["run_cpu_s"] == pytest.approx(14.0)
    assert full["mean"]["particles_past_back_edge"] == 3 and full["mean"]["tool_work_j"] == pytest.approx(2e-10)
    with open(report / "points.csv") as fh:
        head = next(csv.reader(fh))
    assert "layer_packing_fraction_mean" in head and "surface_rq_std" in head and "packing_fraction_mean" not in head
    page = (report / "index.html").read_text()
    assert "analysis.spreading.layer_metrics" in page and "coverage" in page


def test_a_row_whose_tool_never_moved_is_not_averaged_as_a_layer(tmp_path):
    """A pass whose supply never reached its release KE* (the run ran out of time in phase
    "supply") left the supply as it lay: the study reports the row as failed, naming why, and
    the point is the mean of the other seeds only."""
    out, report = tmp_path / "runs", tmp_path / "report"
    table = tmp_path / "speed.table"
    write_table(table, ["description", "scene", "out", "recoater__speed", "seed"],
                [[f"s{s}", f"'{SPREAD_SMALL}'", f"'{out}'", 0.05, s] for s in (1, 2, 3)])
    base = load_scene(SPREAD_SMALL)
    for s in (1, 2, 3):
        scene = base.with_overrides({"recoater.speed": 0.05, "seed": s})
        # seed 2: a full monolayer that the made-up pass never spread; seeds 1 and 3: half the window
        made_up_layer(scene, 1.0 if s == 2 else 0.5, 200, 10.0, phase="supply" if s == 2 else "done").save(
            os.path.join(row_folder(scene, str(out)), "bed.npz"))
    res = subprocess.run([sys.executable, os.path.join(ROOT, "experiments", "study.py"), str(table), "--report",
                          str(report)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    study = json.loads((report / "study.json").read_text())
    (point,) = study["points"]
    assert point["n"] == 2 and point["seeds"] == [1, 3]
    assert point["mean"]["coverage"] == pytest.approx(math.pi / 4 * 0.69 / 0.99, rel=0.02)
    failed = [r for r in study["rows"] if r["state"] == "failed"]
    assert [r["description"] for r in failed] == ["s2"] and "the tool never moved" in failed[0]["error"]
    assert res.returncode != 0  # a study with a failed row says so by its exit status


def test_a_spreading_row_runs_one_pass_through_yade_batch(tmp_path):
    """One row of a tiny spreading scene (60 spheres): the row's bed is the spread layer with the
    pass's record, and the study reports its layer."""
    out, logs, report = tmp_path / "runs", tmp_path / "logs", tmp_path / "report"
    tiny = {"box__length_x": 900e-6, "box__length_y": 150e-6, "box__height": 1.0e-3, "insertion__x_min": 110e-6,
            "insertion__x_max": 400e-6, "insertion__z_bottom": 250e-6, "insertion__z_top": 550e-6,
            "insertion__group_size": 30, "insertion__target_value": 60, "plate__length_x": 600e-6,
            "recoater__x_end": 700e-6, "recoater__speed": 0.1, "stopping__max_time": 0.06}
    table = tmp_path / "tiny.table"
    write_table(table, ["description", "scene", "out", "allow_not_settled"] + list(tiny),
                [["tiny", f"'{SPREAD_SMALL}'", f"'{out}'", True] + list(tiny.values())])
    res = subprocess.run([sys.executable, os.path.join(ROOT, "experiments", "study.py"), str(table), "--report",
                          str(report), "--run", "-j", "1", "--logs", str(logs), "--x", "recoater.speed"],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    (row,) = json.loads((report / "study.json").read_text())["rows"]
    assert row["state"] == "ok" and row["x"] == [0.1]
    n = row["numbers"]
    assert n["particles_on_plate"] > 0 and n["particles_past_far_edge"] > 0 and n["tool_work_j"] > 0
    assert 0 < n["coverage"] <= 1 and 0 < n["layer_packing_fraction"] < 0.74 and n["run_cpu_s"] > 0
    # released by its KE* below the scene's threshold (spread_small: 1e-4), not by a cap
    assert n["supply_released_by_cap"] == 0.0 and 0 < n["supply_release_ke_star"] < 1e-4
    folder = os.path.join(ROOT, row["folder"])
    assert os.path.exists(os.path.join(folder, "supply.npz")) and not os.path.exists(os.path.join(folder, "vtk"))
    from yadelib.bed import Bed

    bed = Bed.load(os.path.join(folder, "bed.npz"))
    (stage,) = bed.provenance["extra"]["stages"]
    assert stage["stage"] == "recoater" and stage["phase"] == "done"
    assert stage["particles_in"] == 60 == bed.n + stage["particles_past_edge"]  # the bed: on the plate + in front
    assert np.all(np.mod(bed.positions[:, 0], bed.box_lengths[0]) <= 600e-6)
