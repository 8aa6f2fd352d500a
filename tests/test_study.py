"""Comparison studies: ``yadelib.batchrun`` reads a yade-batch table and the state of each
row's results, ``analysis.studies`` groups rows by the varied parameter, averages over seeds
and reports the rows that failed; ``experiments/study.py`` exits non-zero when a row failed.

The aggregation is checked on synthetic beds (``yadelib.synthetic.sequential_deposition``
saved where the batch would put them; a second or so), and end to end on a tiny table
(``tests/scenes/small.toml``, two good rows and an invalid one) through yade-batch
(about 20 s).  yade-batch itself (one folder per row, rerun skip, a bad row's error.json) is
``tests/test_deposition.py::test_yade_batch_gives_one_result_per_row_and_keeps_going_past_a_bad_row``.
"""
import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from analysis import studies
from analysis.measure import measure
from yadelib import batchrun
from yadelib.batchrun import row_folder
from yadelib.config import load_scene

from conftest import ROOT, synthetic_bed, write_table

SMALL = os.path.join(ROOT, "tests", "scenes", "small.toml")
FRICTION = "materials.PA12_soft.friction"




def collect(table, out=None, xs=None):
    """The study's rows as experiments/study.py gathers them."""
    records, table_xs = batchrun.collect(str(table), out=out)
    xs = list(xs or table_xs or batchrun.varied_columns([r.row for r in records]))
    return studies.study_rows(records, xs), xs


@pytest.fixture
def synthetic_study(tmp_path):
    """Friction 0.2 and 0.6, seeds 1-3 finished; one invalid row, one whose run wrote
    error.json, one not settled, one not run."""
    out = tmp_path / "runs"
    table = tmp_path / "study.table"
    header = ["description", "scene", "out", "materials__PA12_soft__friction", "seed"]
    rows = [[f"mu{mu}_s{s}", f"'{SMALL}'", f"'{out}'", mu, s] for mu in (0.2, 0.6) for s in (1, 2, 3)]
    rows += [["bad", f"'{SMALL}'", f"'{out}'", -0.5, 1], ["crashed", f"'{SMALL}'", f"'{out}'", 0.6, 7],
             ["restless", f"'{SMALL}'", f"'{out}'", 0.6, 8], ["waiting", f"'{SMALL}'", f"'{out}'", 0.6, 9]]
    write_table(table, header, rows)
    base = load_scene(SMALL)
    numbers = {}
    for k, (mu, s) in enumerate([(mu, s) for mu in (0.2, 0.6) for s in (1, 2, 3)]):
        scene = base.with_overrides({FRICTION: mu, "seed": s})
        bed = synthetic_bed(scene, 100 + k)
        bed.save(os.path.join(row_folder(scene, str(out)), "bed.npz"))
        numbers[(mu, s)] = measure(bed)
    crashed = row_folder(base.with_overrides({FRICTION: 0.6, "seed": 7}), str(out))
    os.makedirs(crashed)
    with open(os.path.join(crashed, "error.json"), "w") as fh:
        json.dump({"error": "particle 12 left the box", "kind": "UnstableRun"}, fh)
    restless = base.with_overrides({FRICTION: 0.6, "seed": 8})
    synthetic_bed(restless, 99, status="not settled").save(os.path.join(row_folder(restless, str(out)), "bed.npz"))
    return table, numbers


def test_points_are_seed_means_and_sample_deviations_grouped_by_the_varied_parameter(synthetic_study):
    table, numbers = synthetic_study
    rows, xs = collect(table)
    assert xs == ["materials__PA12_soft__friction"]
    points = studies.summarise(rows)
    assert [p["x"] for p in points] == [[0.2], [0.6]]
    for p in points:
        mu = p["x"][0]
        assert p["n"] == 3 and sorted(p["seeds"]) == [1, 2, 3]
        for q in ("packing_fraction", "coordination_number_mean", "g_first_peak_position", "bed_height"):
            vals = np.array([numbers[(mu, s)][q] for s in (1, 2, 3)])
            assert p["mean"][q] == pytest.approx(vals.mean(), rel=1e-12)
            assert p["std"][q] == pytest.approx(np.sqrt(np.sum((vals - vals.mean()) ** 2) / 2), rel=1e-9)
    # the synthetic beds differ from seed to seed: a zero deviation would hide a grouping error
    assert all(p["std"]["packing_fraction"] > 0 for p in points)


def test_failed_unsettled_and_missing_rows_are_reported_with_their_error_and_left_out(synthetic_study, tmp_path):
    table, _ = synthetic_study
    rows, xs = collect(table)
    state = {r.description: (r.state, r.error) for r in rows}
    assert state["bad"][0] == "failed" and "materials.PA12_soft.friction" in state["bad"][1] \
        and "must be >= 0" in state["bad"][1]
    assert state["crashed"] == ("failed", "UnstableRun: particle 12 left the box")
    assert state["restless"][0] == "not settled"
    assert state["waiting"][0] == "not run"
    assert sum(r.ok for r in rows) == 6
    report = tmp_path / "report"
    studies.write_report(str(report), str(table), rows, studies.summarise(rows), xs)
    page = (report / "index.html").read_text()
    assert "must be &gt;= 0" in page and "particle 12 left the box" in page and "not settled" in page
    with open(report / "points.csv") as fh:
        points = list(csv.DictReader(fh))
    assert [int(p["n_seeds"]) for p in points] == [3, 3]
    with open(report / "rows.csv") as fh:
        assert {r["description"]: r["state"] for r in csv.DictReader(fh)}["crashed"] == "failed"


def test_a_point_with_fewer_than_three_seeds_is_flagged(synthetic_study, tmp_path):
    table, _ = synthetic_study
    rows, xs = collect(table)
    rows = [r for r in rows if r.description != "mu0.6_s3"]
    points = studies.summarise(rows)
    assert [p["n"] for p in points] == [3, 2]
    studies.write_report(str(tmp_path / "r"), str(table), rows, points, xs)
    assert "fewer than 3 seeds" in (tmp_path / "r" / "index.html").read_text()


def test_psd_width_is_the_number_sd_over_mean_and_groups_a_size_study(tmp_path):
    base = load_scene(SMALL)
    # the reference fractions over 7 classes 5 um apart: s.d. = 1.40996 x 5 um, mean 50 um
    assert studies.psd_width(base) == pytest.approx(1.40996 * 5 / 50, rel=1e-5)
    mono = base.with_overrides({"powder.components.0.size_distribution.diameters": [50e-6],
                                "powder.components.0.size_distribution.fractions": [1.0]})
    assert studies.psd_width(mono) == 0.0
    table = tmp_path / "psd.table"
    table.write_text("# study-x: psd_width\n"
                     "description  scene  powder__components__0__size_distribution__diameters  "
                     "powder__components__0__size_distribution__fractions  seed\n"
                     f"mono  '{SMALL}'  [50e-6]  [1.0]  1\n"
                     f"ref  '{SMALL}'  [35e-6,40e-6,45e-6,50e-6,55e-6,60e-6,65e-6]  "
                     "[0.037,0.111,0.217,0.270,0.217,0.111,0.037]  1\n")
    rows, xs = collect(table)
    assert xs == ["psd_width"]
    assert [r.x[0] for r in rows] == pytest.approx([0.0, 0.140996], rel=1e-5)


@pytest.mark.serial
def test_a_tiny_table_through_yade_batch_and_the_aggregation(tmp_path):
    """Two good rows, an invalid scene field and a cell that is not Python: the report has both
    results and both errors (the bad cell's error.json too), the command exits 3 naming the
    two failed rows, and a rerun recomputes nothing."""
    out, logs, report = tmp_path / "runs", tmp_path / "logs", tmp_path / "report"
    table = tmp_path / "tiny.table"
    write_table(table, ["description", "scene", "out", "materials__PA12_soft__friction", "seed"],
                [["mu0.3", f"'{SMALL}'", f"'{out}'", 0.3, 5], ["mu0.7", "=", "=", 0.7, 5], ["mu_bad", "=", "=", -1.0, 5],
                 ["mu_typo", "=", "=", "0.7.5", 5]])
    cmd = [sys.executable, os.path.join(ROOT, "experiments", "study.py"), str(table), "--report", str(report),
           "--run", "-j", "2", "--logs", str(logs)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 3, res.stdout + res.stderr
    assert "2 rows not finished" in res.stdout
    assert "[failed] mu_bad" in res.stdout and "[failed] mu_typo" in res.stdout
    first = json.loads((report / "study.json").read_text())
    rows = {r["description"]: r for r in first["rows"]}
    for name, mu in (("mu0.3", 0.3), ("mu0.7", 0.7)):
        assert rows[name]["state"] == "ok" and rows[name]["x"] == [mu]
        assert 0.45 < rows[name]["numbers"]["packing_fraction"] < 0.70
        assert 3.0 < rows[name]["numbers"]["coordination_number_mean"] < 7.0
    assert rows["mu_bad"]["state"] == "failed" and "materials.PA12_soft.friction" in rows["mu_bad"]["error"]
    assert rows["mu_typo"]["state"] == "failed" and "0.7.5" in rows["mu_typo"]["error"]
    typo = json.loads((out / "mu_typo.error.json").read_text())  # written by the yade-batch job
    assert typo["kind"] == "TableCellError" and "materials__PA12_soft__friction" in typo["error"]
    assert [p["n"] for p in first["points"]] == [1, 1]
    beds = {name: os.path.join(ROOT, rows[name]["folder"], "bed.npz") for name in ("mu0.3", "mu0.7")}
    mtimes = {name: os.path.getmtime(p) for name, p in beds.items()}
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 3, res.stdout + res.stderr
    assert {name: os.path.getmtime(p) for name, p in beds.items()} == mtimes
    again = {r["description"]: r for r in json.loads((report / "study.json").read_text())["rows"]}
    assert all(again[n]["numbers"] == rows[n]["numbers"] for n in ("mu0.3", "mu0.7"))


def test_two_tables_make_one_series_each_and_equal_x_are_not_merged(synthetic_study, tmp_path):
    """A study of two tables (the same x reached in two ways): points group by table and x."""
    table, numbers = synthetic_study
    out = tmp_path / "runs"
    other = tmp_path / "other.table"
    write_table(other, ["description", "scene", "out", "materials__PA12_soft__friction", "gravity", "seed"],
                [[f"g5_s{s}", f"'{SMALL}'", f"'{out}'", 0.6, 5.0, s] for s in (1, 2)])
    base = load_scene(SMALL)
    other_numbers = []
    for s in (1, 2):
        scene = base.with_overrides({FRICTION: 0.6, "gravity": 5.0, "seed": s})
        bed = synthetic_bed(scene, 200 + s)
        bed.save(os.path.join(row_folder(scene, str(out)), "bed.npz"))
        other_numbers.append(measure(bed)["packing_fraction"])
    xs = ["materials__PA12_soft__friction"]
    rows = [row for t, name in ((table, "study"), (other, "other"))
            for row in studies.study_rows(batchrun.collect(str(t))[0], xs, series=name)]
    points = studies.summarise(rows)
    assert [(p["series"], p["x"], p["n"]) for p in points] == [("other", [0.6], 2), ("study", [0.2], 3), ("study", [0.6], 3)]
    assert points[0]["mean"]["packing_fraction"] == pytest.approx(np.mean(other_numbers), rel=1e-12)
    assert points[2]["mean"]["packing_fraction"] == pytest.approx(
        np.mean([numbers[(0.6, s)]["packing_fraction"] for s in (1, 2, 3)]), rel=1e-12)
    report = tmp_path / "both"
    studies.write_report(str(report), [str(table), str(other)], rows, points, xs)
    with open(report / "points.csv") as fh:
        assert [(p["series"], int(p["n_seeds"])) for p in csv.DictReader(fh)] == [("other", 2), ("study", 3), ("study", 3)]
    page = (report / "index.html").read_text()
    assert "other.table" in page and "study.table" in page
