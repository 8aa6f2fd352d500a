"""Engine-free checks of the recoater pass: its progress line (made from the pass's own account, no
YADE) shows the tool's position against its end and an ETA from the traverse's wall time so far; a
scene that leaves no window to measure the layer in is refused before the run."""
import os
import time

from yadelib.config import load_scene
from yadelib.recoater import RecoaterPass

from conftest import ROOT

SPREAD_SMALL = os.path.join(ROOT, "experiments", "scenes", "spread_small.toml")


class Run:
    def __init__(self):
        self.lines = []

    def log(self, line):
        self.lines.append(line)


def test_the_progress_line_shows_the_tool_position_and_the_time_left():
    pass_ = RecoaterPass(load_scene(SPREAD_SMALL), progress_every=0.0)
    tool = pass_.tool
    pass_.traverse_times = (0.0, time.time() - 10.0)  # the traverse has taken 10 s of wall time
    pass_.travelled = 0.25 * pass_.distance  # a quarter of the way: 30 s left at that pace
    run = Run()
    pass_._progress(run)
    x = tool.x_start + 0.25 * (tool.x_end - tool.x_start)
    assert f"blade at x = {x * 1e3:.3f} of {tool.x_end * 1e3:.3f} mm" in run.lines[0]
    eta = float(run.lines[0].split("ETA ")[1].split(" s of the traverse")[0])
    assert 29.0 <= eta <= 31.5


def test_the_progress_line_comes_at_most_once_per_interval():
    pass_ = RecoaterPass(load_scene(SPREAD_SMALL), progress_every=3600.0)
    pass_.traverse_times = (0.0, time.time())
    run = Run()
    for _ in range(3):
        pass_._progress(run)
    assert len(run.lines) == 1 and "ETA unknown" in run.lines[0]  # nothing travelled yet: no pace to go by


def test_a_scene_with_no_measurement_window_is_refused_before_the_run():
    import pytest

    from yadelib.config import ConfigError
    from yadelib.recoater import check_runnable

    roller = load_scene(os.path.join(ROOT, "experiments", "scenes", "spread_small_roller.toml"))
    check_runnable(roller)
    # window x = 405 um (start 105 + radius 100 + a width 200) to 400 um (plate 600 less a width)
    short = roller.with_overrides({"plate.length_x": 600e-6, "insertion.x_max": 590e-6, "recoater.x_end": 800e-6})
    with pytest.raises(ConfigError, match=r"plate\.length_x.*no window"):
        check_runnable(short)
