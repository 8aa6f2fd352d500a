"""Shared test set-up: the repository root on sys.path, the reference scene."""
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import pytest  # noqa: E402

REFERENCE_SCENE = os.path.join(ROOT, "experiments", "scenes", "reference.toml")


@pytest.fixture
def reference_scene():
    from yadelib.config import load_scene

    return load_scene(REFERENCE_SCENE)
