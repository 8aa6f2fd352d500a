"""The output folder: checked (and created) before any work, and locked against a second writer.

Engine-free; the commands are run as subprocesses and must stop at once with exit status 2
and a message naming the path, never a traceback."""
import os
import signal
import subprocess
import sys
import time

import pytest

from yadelib.fileio import LOCK_NAME, OutputFolderError, OutputLock, prepare_and_lock, prepare_output_folder

from conftest import ROOT

SMALL = os.path.join(ROOT, "tests", "scenes", "small.toml")


def unwritable_folder(tmp_path):
    """A folder nobody may write to: chmod for a normal user; for root, a kernel folder."""
    if os.geteuid() == 0:
        return "/sys/kernel"
    folder = tmp_path / "read_only"
    folder.mkdir()
    folder.chmod(0o500)
    return str(folder)


def test_a_missing_folder_is_created(tmp_path):
    out = tmp_path / "a" / "b"
    assert prepare_output_folder(out) == str(out)
    assert out.is_dir() and os.listdir(out) == []  # the write probe is gone


def test_a_file_a_path_under_a_file_and_an_unwritable_folder_are_refused(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(OutputFolderError, match=rf"--out: {f} is a file"):
        prepare_output_folder(f)
    with pytest.raises(OutputFolderError, match=rf"{f / 'sub'} lies under {f}, which is a file"):
        prepare_output_folder(f / "sub")
    ro = unwritable_folder(tmp_path)
    with pytest.raises(OutputFolderError, match=rf"cannot write to {ro}"):
        prepare_output_folder(ro)
    assert f.read_text() == "x"


def test_the_lock_holds_the_pid_refuses_a_second_writer_and_is_removed_after(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c",
                               f"import sys, time; sys.path.insert(0, {ROOT!r})\n"
                               "from yadelib.fileio import prepare_and_lock\n"
                               f"lock = prepare_and_lock({str(tmp_path)!r}); print('locked', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert (tmp_path / LOCK_NAME).read_text().strip() == str(holder.pid)
        with pytest.raises(OutputFolderError, match=rf"in use by process {holder.pid}"):
            OutputLock(tmp_path).acquire()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    # the holder was killed: its lock (file still there, dead PID) is taken over
    assert (tmp_path / LOCK_NAME).read_text().strip() == str(holder.pid)
    lock = OutputLock(tmp_path).acquire()
    assert lock.stale_pid == holder.pid
    assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())
    again = prepare_and_lock(tmp_path)  # re-entrant within one process
    again.release()
    assert (tmp_path / LOCK_NAME).exists()
    lock.release()
    assert not (tmp_path / LOCK_NAME).exists()


def run_command(args, timeout=120):
    t = time.time()
    res = subprocess.run([sys.executable] + args, capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                         env=dict(os.environ, OMP_NUM_THREADS="1"))
    return res, time.time() - t


@pytest.mark.parametrize("command", ["deposit", "lammps_deposit", "layers", "level", "analyse"])
def test_every_command_refuses_an_output_it_cannot_write_before_any_work(tmp_path, command):
    f = tmp_path / "a_file"
    f.write_text("keep me")
    out = f / "sub" if command != "analyse" else f / "report.html"
    script = os.path.join(ROOT, "experiments", f"{command}.py")
    args = {
        "deposit": ["--scene", SMALL, "--out", str(out)],
        "lammps_deposit": ["--scene", SMALL, "--out", str(out)],
        "layers": ["--scene", SMALL, "--layers", "2", "--layer-thickness", "1e-4", "--out", str(out)],
        "level": ["--synthetic", "--scene", SMALL, "--out", str(out)],
        "analyse": [os.path.join(ROOT, "tests", "no_such_bed.npz"), "--out", str(out)],
    }[command]
    res, _ = run_command([script] + args)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert "is a file" in res.stderr and str(f) in res.stderr
    assert f.read_text() == "keep me"


def test_a_second_deposit_into_a_folder_in_use_is_refused_naming_the_pid(tmp_path):
    lock = prepare_and_lock(tmp_path)
    try:
        res, _ = run_command([os.path.join(ROOT, "experiments", "deposit.py"), "--scene", SMALL, "--out", str(tmp_path)])
    finally:
        lock.release()
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"in use by process {os.getpid()}" in res.stderr
    assert not (tmp_path / "bed.npz").exists()


def test_a_deposition_refuses_its_output_folder_before_building_anything(tmp_path):
    from yadelib.config import load_scene
    from yadelib.deposition import Deposition

    f = tmp_path / "bed"
    f.write_text("x")
    with pytest.raises(OutputFolderError, match=r"out_dir: .* is a file"):
        Deposition(load_scene(SMALL), str(f), progress=False)


def test_a_report_page_made_again_keeps_what_was_written_by_hand_below_its_marker(tmp_path):
    from yadelib.fileio import WRITTEN_BY_HAND, write_report_page

    page = tmp_path / "report.md"
    write_report_page(page, "# table\n| a | 1 |\n")
    assert page.read_text() == "# table\n| a | 1 |\n"  # a page without the marker is simply written
    page.write_text(page.read_text() + f"\n{WRITTEN_BY_HAND}\n\n## Findings\nthe engines agree\n")
    write_report_page(page, "# table\n| a | 2 |\n")
    text = page.read_text()
    assert text.startswith("# table\n| a | 2 |\n") and "| a | 1 |" not in text
    assert text.endswith(f"{WRITTEN_BY_HAND}\n\n## Findings\nthe engines agree\n") and text.count(WRITTEN_BY_HAND) == 1
    write_report_page(page, "# table\n| a | 3 |\n")  # made a third time: the findings once, still
    assert page.read_text().count("## Findings") == 1 and "| a | 3 |" in page.read_text()
