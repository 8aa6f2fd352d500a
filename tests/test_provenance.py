"""Provenance (yadelib.provenance): one schema for YADE and LAMMPS beds, particle-steps summed
over the steps with the particles present at each, and the thread count that really ran
(``checks.threads``, "auto" by N, yadelib.threads).

The runs are of ``tests/scenes/small.toml`` (150 particles in two groups of 75: seconds in either
engine), or of 60 of its particles in two groups of 30 where every group fits at once; the thread
runs are subprocesses, since YADE takes its thread count when it is imported."""
import os
import subprocess
import sys

import numpy as np
import pytest

from yadelib import provenance, threads
from yadelib.bed import Bed
from yadelib.config import ConfigError, load_scene
from yadelib.provenance import KEYS, ProvenanceError

from conftest import ROOT

SMALL = os.path.join(ROOT, "tests", "scenes", "small.toml")
TWO_GROUPS = {"insertion.target_value": 60, "insertion.group_size": 30}


def tiny_scene():
    return load_scene(SMALL).with_overrides(TWO_GROUPS)


@pytest.fixture(scope="module")
def yade_run():
    """A YADE deposition with an engine that counts, at every step, the spheres present:
    (bed, steps counted, particle-steps counted)."""
    import __main__

    from yadelib import engine
    from yadelib.deposition import Deposition

    dep = Deposition(load_scene(SMALL), None, progress=False)
    count = {"steps": 0, "particle_steps": 0}

    def count_step():
        count["steps"] += 1
        count["particle_steps"] += sum(1 for b in engine.O.bodies if b is not None and b.id not in dep.ys.wall_ids)

    __main__.provenance_count_step = count_step  # PyRunner commands run in __main__
    engine.O.engines = engine.O.engines + [engine.yade.wrapper.PyRunner(
        command="provenance_count_step()", iterPeriod=1, initRun=True)]
    bed = dep.run()
    return bed, count["steps"], count["particle_steps"]


@pytest.fixture(scope="module")
def lammps_bed(tmp_path_factory):
    from yadelib import lammps

    return lammps.deposit(load_scene(SMALL), tmp_path_factory.mktemp("lammps_provenance"))


def test_a_yade_bed_and_a_lammps_bed_carry_the_same_keys(yade_run, lammps_bed, tmp_path):
    yade_bed = yade_run[0]
    assert yade_bed.status == lammps_bed.status == "settled" and yade_bed.n == lammps_bed.n == 150
    for bed, engine in ((yade_bed, "yade"), (lammps_bed, "lammps")):
        p = Bed.load(bed.save(tmp_path / f"{engine}.npz")).provenance
        assert set(p) == set(KEYS) and p["engine"] == engine and p["schema"] == provenance.SCHEMA
        assert p["threads"] == 1 and p["ranks"] == 1
        assert p["simulated_time_s"] == pytest.approx(p["steps"] * p["dt_s"], rel=1e-9)
        assert 0 < p["cpu_time_s"] and 0 < p["wall_time_s"]
        # insertion in two groups: fewer particle-steps than the final count at every step
        assert 75 * p["steps"] < p["particle_steps"] < 150 * p["steps"]
        assert provenance.read(p) == p  # a bed of this schema reads as it is
    y, lm = yade_bed.provenance, lammps_bed.provenance
    assert y["scene_id"] == lm["scene_id"] == load_scene(SMALL).identity() and y["seed"] == lm["seed"] == 3
    assert y["dt_s"] == lm["dt_s"]
    assert "n_deferred_at_insertion" in y["extra"] and "pair" in lm["extra"]


def test_yade_particle_steps_are_the_particles_present_summed_over_every_step(yade_run):
    bed, steps, particle_steps = yade_run
    assert bed.provenance["steps"] == steps
    assert bed.provenance["particle_steps"] == particle_steps


def test_lammps_particle_steps_follow_its_insertion_steps(tmp_path):
    """Where every group fits at once, fix pour puts it in during a one-step run that ends at
    the logged insertion step s_g: 30 particles from s_1 to s_2 - 1, 60 from s_2 to the end."""
    from yadelib import lammps

    p = lammps.deposit(tiny_scene(), tmp_path).provenance
    s1, s2 = p["extra"]["insertion_steps"]
    assert s1 == 1
    assert p["particle_steps"] == 30 * (s2 - s1) + 60 * (p["steps"] - s2 + 1)


def test_beds_saved_before_the_schema_read_into_it():
    history = {"time": np.array([1e-5, 2e-5, 3e-5]), "n_inserted": np.array([20, 50, 50]), "ke_star": np.ones(3)}
    old_yade = {"engine": "yade", "yade_version": "2023.02a", "python": "3.11.2", "seed": 1, "scene_id": "abc",
                "dt_s": 1e-6, "steps": 30, "simulated_time_s": 3e-5, "wall_time_s": 2.0, "omp_threads": "2",
                "rayleigh_time_s": 1e-5, "status_message": "settled", "levelling": {"method": "cut_plane"}}
    p = provenance.read(old_yade, history)
    assert set(KEYS) <= set(p) and p["engine_version"] == "2023.02a" and p["python_version"] == "3.11.2"
    assert p["threads"] == 2 and p["ranks"] == 1 and p["cpu_time_s"] is None
    assert p["particle_steps"] == 10 * (20 + 50 + 50)
    assert p["extra"] == {"rayleigh_time_s": 1e-5} and p["levelling"] == {"method": "cut_plane"}
    assert provenance.particle_steps_per_s(p) == pytest.approx(1200 / 2.0)
    old_lammps = {"engine": "lammps", "lammps_version": "29 Sep 2021", "dt": 2e-7, "scene_identity": "def",
                  "particle_steps": 1000, "particle_steps_per_s": 250.0, "pair": "granular_tsuji", "steps": 10}
    p = provenance.read(old_lammps)
    assert (p["dt_s"], p["scene_id"], p["engine_version"], p["particle_steps"]) == (2e-7, "def", "29 Sep 2021", 1000)
    assert p["extra"]["pair"] == "granular_tsuji" and p["threads"] is None


GOOD = dict(engine="yade", engine_version="x", threads=1, ranks=1, scene_id="abc", seed=1, dt_s=1e-6, steps=10,
            simulated_time_s=1e-5, wall_time_s=1.0, cpu_time_s=1.0, particle_steps=100)


@pytest.mark.parametrize("key, value", [("engine", "gromacs"), ("threads", 0), ("ranks", 1.5), ("steps", -1),
                                        ("particle_steps", 0), ("dt_s", 0.0), ("wall_time_s", float("nan")),
                                        ("simulated_time_s", 2e-5), ("cpu_time_s", -1.0)])
def test_an_impossible_provenance_is_refused_naming_the_key(key, value):
    assert provenance.build(**GOOD)["particle_steps"] == 100
    with pytest.raises(ProvenanceError, match=f"'{key}'"):
        provenance.build(**dict(GOOD, **{key: value}))


# --------------------------------------------------------------------------- threads


def test_auto_threads_follow_the_measured_crossover_and_stay_one_under_yade_batch(monkeypatch):
    monkeypatch.delenv("YADE_BATCH", raising=False)
    assert threads.resolve("auto", 1152, cores=2) == 1  # two threads measured no faster here
    assert threads.resolve("auto", 3456, cores=2) == 2  # ... and 1.22x faster here
    assert threads.resolve("auto", 104832, cores=2) == 2 and threads.resolve("auto", 104832, cores=1) == 1
    assert threads.resolve("auto", 104832, cores=64) == 104832 // threads.PARTICLES_PER_THREAD
    assert threads.resolve(3, 100, cores=1) == 3  # a count asked for is kept
    monkeypatch.setenv("YADE_BATCH", "")  # yade-batch defines it, even empty
    assert threads.resolve("auto", 104832, cores=64) == 1
    scene = load_scene(SMALL)
    assert threads.for_scene(scene.with_overrides({"checks.threads": "auto"})) == 1


@pytest.mark.parametrize("value", [0, -2, 1.5, "two", True])
def test_bad_thread_counts_are_refused(value):
    with pytest.raises(ConfigError, match="checks.threads"):
        load_scene(SMALL).with_overrides({"checks.threads": value})
    assert load_scene(SMALL).with_overrides({"checks.threads": "auto"}).checks.threads == "auto"


WIDE = {  # 3456 particles (auto: 2 threads where 2 cores are free) of which one group of 20 runs one check
    "box.length_x": 1.2e-3, "box.length_y": 1.2e-3, "insertion.target_value": 3456, "insertion.group_size": 20,
    "stopping.max_time": 1e-3}


@pytest.mark.serial
@pytest.mark.parametrize("asked, environment, over", [(2, "1", {}), (1, "2", {}), ("auto", "1", WIDE)])
def test_a_deposition_runs_yade_with_the_scene_s_threads_and_records_them(tmp_path, asked, environment, over):
    """A fresh process (as experiments/deposit.py is): the scene's count wins over the
    environment's OMP_NUM_THREADS, and the provenance has what YADE reports."""
    over = {"insertion.target_value": 20, "insertion.group_size": 20, "stopping.max_time": 1e-3,
            "checks.threads": asked, **over}
    code = (f"import sys; sys.path.insert(0, {ROOT!r})\n"
            "from yadelib.config import load_scene\nfrom yadelib.deposition import deposit\n"
            f"bed = deposit(load_scene({SMALL!r}).with_overrides({over!r}), {str(tmp_path)!r}, progress=False)\n"
            "import yade; print(bed.status, yade.Omega().numThreads)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, OMP_NUM_THREADS=environment))
    assert res.returncode == 0, res.stderr[-2000:]
    expected = asked if asked != "auto" else min(threads.available_cores(), 2)
    assert res.stdout.strip().splitlines()[-1] == f"not settled {expected}"  # one check interval, then saved
    assert Bed.load(tmp_path / "bed.npz").provenance["threads"] == expected
    assert "checks.threads asks for" not in res.stderr


def test_a_yade_already_running_with_other_threads_is_named_and_recorded(tmp_path):
    from yadelib import engine
    from yadelib.deposition import Deposition

    running = engine.yade_threads()
    scene = tiny_scene().with_overrides({"checks.threads": running + 1, "stopping.max_time": 1e-3})
    with pytest.warns(RuntimeWarning, match=f"checks.threads asks for {running + 1} thread.*YADE was started with {running}"):
        dep = Deposition(scene, None, progress=False)
    assert dep.run().provenance["threads"] == running
