"""Runs on several MPI processes (``checks.ranks``, yadelib.ranks): YADE on two ``yade.mpy``
processes (yadelib.distributed: timed insertion on the master, re-split, merge at every check),
LAMMPS under ``mpirun -np 2`` on a lateral processor grid, and the counts that are refused before
an engine starts.

Physics checked: the particle count is conserved across ranks, the bed lies on its floor with
contacts no deeper than the scene allows, and the analysis reads it.  Timings are not asserted
(they are in reports/scale/)."""
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT
from yadelib import ranks
from yadelib.bed import FLOOR, Bed
from yadelib.config import ConfigError, load_scene

SMALL = os.path.join(ROOT, "tests", "scenes", "small.toml")  # 150 particles, periodic
TINY = os.path.join(ROOT, "tests", "scenes", "mpi_tiny.toml")  # 150 particles, soft: few steps


# --------------------------------------------------------------------------- engine-free rules

def test_the_grid_cuts_the_bed_sideways_only_and_along_its_longer_side():
    assert ranks.processor_grid(1, 1e-3, 1e-3, 65e-6) == (1, 1, 1)
    assert ranks.processor_grid(2, 1e-3, 1e-3, 65e-6) == (2, 1, 1)
    assert ranks.processor_grid(2, 2e-3, 1e-3, 65e-6) == (2, 1, 1)  # cut across the longer side: shorter cut
    assert ranks.processor_grid(4, 1e-3, 1e-3, 65e-6) == (2, 2, 1)  # 2 cuts of L, not 3
    assert ranks.processor_grid(3, 1e-3, 2e-3, 65e-6) == (1, 3, 1)
    assert ranks.processor_grid(5, 250e-6, 250e-6, 65e-6) is None  # 50 um sub-domains < one diameter


def test_slabs_hold_equal_counts_along_the_longer_side_across_the_periodic_seam():
    from yadelib.distributed import slab_owners

    rng = np.random.default_rng(0)
    xy = rng.random((300, 2)) * [2e-3, 1e-3]  # inside the cell
    owners = slab_owners(xy, 3, (2e-3, 1e-3), periodic=True)
    assert np.bincount(owners).tolist() == [0, 100, 100, 100]
    for k in (1, 2):  # slabs in x: every x of slab k below every x of slab k + 1
        assert xy[owners == k, 0].max() <= xy[owners == k + 1, 0].min()
    shifted = xy + [[2e-3, 0.0]]  # one period away (YADE keeps positions unwrapped): the same slabs
    assert np.array_equal(slab_owners(shifted, 3, (2e-3, 1e-3), periodic=True), owners)
    assert np.array_equal(slab_owners(xy[:, ::-1], 3, (1e-3, 2e-3), periodic=True), owners)  # longer side y


def test_yade_mpy_computes_on_every_rank_but_the_master():
    assert ranks.computing_ranks("lammps", 3) == 3 and ranks.computing_ranks("yade", 3) == 2
    assert ranks.computing_ranks("yade", 1) == 1
    assert ranks.max_ranks("lammps", 150) == 3 and ranks.max_ranks("yade", 150) == 4


@pytest.mark.parametrize("value, why", [(0, "must be > 0"), (-2, "must be > 0"), (2.5, "whole number"),
                                        ("two", "must be a number"), (True, "must be a number")])
def test_a_bad_rank_count_is_refused_naming_the_field(value, why):
    with pytest.raises(ConfigError, match=f"checks.ranks.*{why}"):
        load_scene(SMALL).with_overrides({"checks.ranks": value})


@pytest.mark.parametrize("engine, value", [("lammps", 4), ("yade", 5)])
def test_more_ranks_than_the_particles_allow_are_refused(engine, value):
    scene = load_scene(SMALL).with_overrides({"checks.ranks": value})
    with pytest.raises(ConfigError, match=r"checks.ranks.*at least 50 per rank.*at most"):
        ranks.check_ranks(scene, engine)
    ranks.check_ranks(scene.with_overrides({"checks.ranks": value - 1}), engine)  # one fewer runs


def test_a_scene_with_the_default_ranks_keeps_its_identity():
    scene = load_scene(SMALL)
    assert "ranks" not in scene.to_dict()["checks"]
    assert scene.with_overrides({"checks.ranks": 1}).identity() == scene.identity()
    assert scene.with_overrides({"checks.ranks": 2}).identity() != scene.identity()


def _command(script, *args, env=None):
    return subprocess.run([sys.executable, os.path.join(ROOT, "experiments", script), *args],
                          capture_output=True, text=True, timeout=120, env=env)


@pytest.mark.parametrize("args", [["--ranks", "0"], ["--ranks", "-1"], ["--ranks", "4"]])
def test_lammps_deposit_refuses_a_bad_rank_count_before_lammps_starts(tmp_path, args):
    proc = _command("lammps_deposit.py", "--scene", SMALL, "--out", str(tmp_path / "out"), *args)
    assert proc.returncode == 2 and "checks.ranks" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value, why", [("0", "must be > 0"), ("-1", "must be > 0"), ("2.5", "whole number"),
                                        ("5", "at least 50 per rank"), ("3", "at most 2 with box.kind")])
def test_deposit_refuses_a_bad_rank_count_before_mpi_starts(tmp_path, value, why):
    proc = _command("deposit.py", "--scene", TINY, "--out", str(tmp_path / "out"), "--set", f"checks.ranks={value}")
    assert proc.returncode == 2 and "checks.ranks" in proc.stderr and why in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "out").exists()


def test_a_yade_mpi_run_without_mpi4py_is_refused_naming_the_field(tmp_path):
    fake = tmp_path / "no_mpi4py"
    fake.mkdir()
    (fake / "mpi4py.py").write_text("raise ImportError('mpi4py is not installed')\n")
    env = dict(os.environ, PYTHONPATH=str(fake))
    proc = _command("deposit.py", "--scene", TINY, "--out", str(tmp_path / "out"), "--set", "checks.ranks=2", env=env)
    assert proc.returncode == 2 and "checks.ranks" in proc.stderr and "mpi4py" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "out").exists()


def test_an_mpi_run_needs_what_mpy_cannot_do_refused():
    from yadelib.deposition import check_distributable

    scene = load_scene(TINY).with_overrides({"checks.ranks": 2})
    with pytest.raises(ConfigError, match="checks.track_energy"):
        check_distributable(scene.with_overrides({"checks.track_energy": True}))
    with pytest.raises(ConfigError, match="--checkpoint-every"):
        check_distributable(scene, checkpointed=True)
    with pytest.raises(ConfigError, match='checks.ranks.*at most 2 with box.kind = "periodic"'):
        check_distributable(scene.with_overrides({"checks.ranks": 3}))
    check_distributable(scene.with_overrides({"checks.ranks": 3, "box.kind": "walled"}))
    check_distributable(scene)


def test_an_mpi_run_without_mpirun_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(ranks, "MPIRUN", "no-such-mpirun-here")
    scene = load_scene(SMALL).with_overrides({"checks.ranks": 2})
    with pytest.raises(ConfigError, match="checks.ranks.*no-such-mpirun-here.*not on PATH"):
        ranks.check_mpi_available(scene, "lammps")
    ranks.check_mpi_available(scene.with_overrides({"checks.ranks": 1}), "lammps")  # no MPI, no check


# --------------------------------------------------------------------------- LAMMPS

def _assert_bed_of_the_scene(bed, scene, n_ranks, engine):
    from analysis.measure import measure

    assert bed.status == "settled" and bed.engine == engine
    assert bed.n == 150 and sorted(bed.particle_ids) == list(range(bed.particle_ids.min(), bed.particle_ids.min() + 150))
    assert bed.provenance["ranks"] == n_ranks
    floor = bed.contact_pairs[:, 1] == FLOOR
    assert floor.sum() > 5 and np.all(bed.positions[:, 2] > 0.9 * bed.radii)
    i, j = bed.contact_pairs[~floor].T
    assert np.max(bed.contact_overlaps[~floor] / np.minimum(bed.diameters[i], bed.diameters[j])) < 0.05
    assert bed.top < scene.insertion.z_bottom
    numbers = measure(bed)
    assert 0.45 < numbers["packing_fraction"] < 0.7 and 3.0 < numbers["coordination_number_mean"] < 7.0


@pytest.mark.serial
def test_lammps_on_two_ranks_settles_the_scene_with_every_particle(tmp_path):
    scene = load_scene(SMALL).with_overrides({"checks.ranks": 2})
    proc = _command("lammps_deposit.py", "--scene", SMALL, "--out", str(tmp_path / "out"), "--ranks", "2")
    assert proc.returncode == 0, proc.stderr
    text = (tmp_path / "out" / "lammps" / "in.deposit").read_text()
    assert "processors      2 1 1" in text  # slabs across x, none along z
    log = (tmp_path / "out" / "lammps" / "log.lammps").read_text()
    assert "2 by 1 by 1 MPI processor grid" in log and "on 2 procs" in log
    _assert_bed_of_the_scene(Bed.load(tmp_path / "out" / "bed.npz"), scene, 2, "lammps")


# --------------------------------------------------------------------------- YADE (yade.mpy)

@pytest.mark.serial
def test_yade_on_two_mpi_processes_settles_with_every_particle_and_contacts_that_match_the_geometry(tmp_path):
    scene = load_scene(TINY).with_overrides({"checks.ranks": 2})
    out = tmp_path / "out"
    proc = _command("deposit.py", "--scene", TINY, "--out", str(out), "--set", "checks.ranks=2")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    bed = Bed.load(out / "bed.npz")
    _assert_bed_of_the_scene(bed, scene, 2, "yade")
    assert bed.history["n_inserted"][-1] == 150 and (out / "summary.json").exists()
    # the merged contact list is the geometry's: no contact lost between the ranks or across the sides
    from yadelib.geometry import periods, sphere_contacts

    pairs, overlap = sphere_contacts(bed.positions, bed.radii, bed.box_low, periods(bed))
    sphere = bed.contact_pairs[:, 1] >= 0
    yade_pairs = {tuple(sorted(p)) for p in bed.contact_pairs[sphere].tolist()}
    lag = 1e-9  # one step of relative motion at most (the read-out follows the last geometry update)
    assert {tuple(p) for p in pairs[overlap > lag].tolist()} <= yade_pairs
    assert yade_pairs <= {tuple(p) for p in pairs.tolist()} | {tuple(p) for p in pairs[overlap > -lag].tolist()}
    assert len(yade_pairs) > bed.n
