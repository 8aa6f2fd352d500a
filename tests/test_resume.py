"""Checkpoints and --resume: a run killed (SIGKILL) at random moments and resumed each time
ends with the bed of the uninterrupted run, bit for bit; no file is ever half-written.

The scene is ``tests/scenes/small.toml`` (150 particles, a few seconds of YADE).  The kill
moments come from a fixed seed; how far the run got by then depends on the machine's load,
which is the point: the result must not."""
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from yadelib.bed import Bed
from yadelib.config import load_scene

from conftest import ROOT

SMALL = os.path.join(ROOT, "tests", "scenes", "small.toml")
DEPOSIT = os.path.join(ROOT, "experiments", "deposit.py")
ENV = dict(os.environ, OMP_NUM_THREADS="1")


def deposit(*args, timeout=300):
    return subprocess.run([sys.executable, DEPOSIT, "--scene", SMALL, *args], capture_output=True, text=True,
                          timeout=timeout, env=ENV)


def assert_checkpoint_whole(out):
    """checkpoint.json parses, and the simulation file it names is there and a complete gzip."""
    import gzip

    state = json.loads((out / "checkpoint.json").read_text())
    with gzip.open(out / state["sim_file"]) as fh:
        while fh.read(1 << 20):
            pass
    return state


def run_until_killed(cmd, rng):
    """Start ``cmd``; once it has written (or resumed from) a checkpoint, SIGKILL it after a
    random delay.  Returns True if it was killed, False if it ended first."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)
    ready = threading.Event()
    lines = []

    def read():
        for line in proc.stdout:
            lines.append(line)
            if "checkpoint at" in line or "resumed at" in line:
                ready.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    delay = rng.uniform(0.0, 1.0)
    while not ready.wait(0.05):
        if proc.poll() is not None:
            break
    if proc.poll() is None:
        time.sleep(delay)
    killed = proc.poll() is None
    if killed:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    reader.join(5)
    assert killed or proc.returncode == 0, "".join(lines)[-3000:]
    return killed


def test_a_run_killed_five_times_and_resumed_ends_with_the_uninterrupted_bed(tmp_path):
    from yadelib.deposition import Deposition

    reference = Deposition(load_scene(SMALL), str(tmp_path / "reference"), progress=False,
                           checkpoint_every=1e9).run()
    assert reference.status == "settled"
    out = tmp_path / "killed"
    rng = np.random.default_rng(2024)
    kills, starts = 0, 0
    while kills < 5:
        resume = (out / "checkpoint.json").exists()
        if kills == 2:  # what a kill inside a checkpoint write leaves: must be ignored, then removed
            (out / "checkpoint.99999.4242.tmp.yade.gz").write_bytes(b"half a file")
            (out / "checkpoint.json.4242.tmp").write_text("{\"half")
        cmd = [sys.executable, DEPOSIT, "--scene", SMALL, "--out", str(out), "--checkpoint-every", "0.05"]
        killed = run_until_killed(cmd + (["--resume"] if resume else []), rng)
        starts += 1
        assert starts < 20
        if not killed:
            break
        kills += 1
        assert not (out / "bed.npz").exists()
        assert_checkpoint_whole(out)  # whatever moment the kill came at
    assert kills == 5
    if not (out / "bed.npz").exists():
        res = deposit("--out", str(out), "--resume")
        assert res.returncode == 0, res.stderr[-2000:]
    bed = Bed.load(out / "bed.npz")
    assert bed.status == "settled" and bed.n == 150
    assert sorted(bed.particle_ids) == list(range(150))
    order, ref_order = np.argsort(bed.particle_ids), np.argsort(reference.particle_ids)
    assert np.array_equal(bed.positions[order], reference.positions[ref_order])
    assert np.array_equal(bed.velocities[order], reference.velocities[ref_order])
    assert bed.provenance["steps"] == reference.provenance["steps"]
    for key in ("time", "ke_star", "n_inserted"):
        assert np.array_equal(bed.history[key], reference.history[key])
    # a finished run keeps no checkpoint, temporary file, stale generation or lock
    assert sorted(p.name for p in out.iterdir() if "checkpoint" in p.name or ".tmp" in p.name or "lock" in p.name) == []


@pytest.fixture(scope="module")
def checkpointed(tmp_path_factory):
    """A run stopped right after its first checkpoint (an os._exit, as a kill would)."""
    out = tmp_path_factory.mktemp("checkpointed")
    code = (f"import os, sys; sys.path.insert(0, {ROOT!r})\n"
            "from yadelib.config import load_scene\nfrom yadelib.deposition import Deposition\n"
            f"run = Deposition(load_scene({SMALL!r}), {str(out)!r}, progress=False, checkpoint_every=1e9)\n"
            "run._last_checkpoint = -1e10\n"
            "real = run.checkpoint\n"
            "def stop():\n    real(); os._exit(0)\n"
            "run.checkpoint = stop\nrun.run()\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=ENV)
    assert res.returncode == 0, res.stderr
    assert (out / "checkpoint.json").exists() and not (out / "bed.npz").exists()
    return out


def test_resume_refuses_a_changed_scene_naming_the_fields(checkpointed):
    res = deposit("--out", str(checkpointed), "--resume", "--set", "seed=9",
                  "--set", "materials.PA12_soft.friction=0.3")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "differs from the checkpoint's in materials.PA12_soft.friction, seed" in res.stderr
    assert (checkpointed / "checkpoint.json").exists()


def test_a_new_run_into_a_folder_with_a_checkpoint_is_refused(checkpointed):
    res = deposit("--out", str(checkpointed))
    assert res.returncode == 2 and "--resume" in res.stderr and "Traceback" not in res.stderr


def test_resume_without_a_checkpoint_says_so(tmp_path):
    res = deposit("--out", str(tmp_path), "--resume")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "no checkpoint to resume from" in res.stderr


def test_resume_of_a_finished_run_leaves_its_bed_alone(tmp_path):
    from yadelib.deposition import Deposition

    out = tmp_path / "done"
    Deposition(load_scene(SMALL).with_overrides({"stopping.max_time": 0.005}), str(out), progress=False).run()
    before = (out / "bed.npz").read_bytes()
    mtime = os.stat(out / "bed.npz").st_mtime_ns
    res = deposit("--out", str(out), "--resume", "--set", "stopping.max_time=0.005")
    assert res.returncode == 3, res.stderr  # the status of the finished run: not settled
    assert "has finished (not settled)" in res.stderr
    res = deposit("--out", str(out), "--set", "stopping.max_time=0.005")
    assert res.returncode == 2 and "never overwritten" in res.stderr
    assert (out / "bed.npz").read_bytes() == before and os.stat(out / "bed.npz").st_mtime_ns == mtime


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf"])
def test_a_checkpoint_interval_that_is_not_a_positive_time_is_refused(tmp_path, value):
    res = deposit("--out", str(tmp_path / "x"), f"--checkpoint-every={value}")
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "--checkpoint-every" in res.stderr and "must be a finite number of seconds" in res.stderr
    assert not (tmp_path / "x").exists()


def test_no_round_trips_without_checkpoints_or_on_a_resume_is_refused(tmp_path):
    for args in (["--no-round-trips"], ["--no-round-trips", "--resume", "--checkpoint-every", "5"]):
        res = deposit("--out", str(tmp_path / "x"), *args)
        assert res.returncode == 2 and "Traceback" not in res.stderr
        assert "--no-round-trips" in res.stderr and "--checkpoint-every" in res.stderr
        assert not (tmp_path / "x").exists()


def test_a_run_checkpointed_without_round_trips_never_reloads_and_its_checkpoint_resumes(tmp_path):
    # --no-round-trips: the checkpoints are written, the running run never passes through YADE's
    # save/load, and a resume from the checkpoint finishes the bed with every particle
    out = tmp_path / "no_trips"
    code = (f"import os, sys; sys.path.insert(0, {ROOT!r})\n"
            "from yadelib.config import load_scene\nfrom yadelib.deposition import Deposition\n"
            f"run = Deposition(load_scene({SMALL!r}), {str(out)!r}, progress=False, checkpoint_every=1e9, "
            "round_trips=False)\n"
            "def trip():\n    raise SystemExit('round trip in a run without round trips')\n"
            "run.round_trip = trip\nrun._last_checkpoint = -1e10\n"
            "real, written = run.checkpoint, []\n"
            "def stop():\n    real(); written.append(run.engine.O.iter)\n"
            "    if len(written) == 1 and run.queue: run._last_checkpoint = -1e10\n"
            "    else: os._exit(0)\n"
            "run.checkpoint = stop\nrun.run()\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=ENV)
    assert res.returncode == 0, res.stderr[-2000:]
    state = assert_checkpoint_whole(out)
    assert state["round_trips"] is False and len(state["queue"]) > 0  # stopped mid-run, at its 2nd checkpoint
    res = deposit("--out", str(out), "--resume")
    assert res.returncode == 0, res.stderr[-2000:]
    bed = Bed.load(out / "bed.npz")
    assert bed.status == "settled" and sorted(bed.particle_ids) == list(range(150))
