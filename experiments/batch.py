"""One deposition per row of a yade-batch table.

    mkdir -p results/batch-logs
    yade-batch -j2 --job-threads 1 --log 'results/batch-logs/@.log' experiments/tables/friction_restitution.table experiments/batch.py

Columns (values are Python expressions, strings quoted; '=' repeats the value above):
  scene   scene TOML file (default experiments/scenes/reference.toml)
  out     results folder (default results/batch); each row writes OUT/<run id>/
  any scene field, its dotted path written with '__', e.g. materials__PA12_soft__friction,
  insertion__group_size, seed, contact__law.
The run id is the scene's identity (a hash of its canonical parameters), so a rerun skips
rows whose bed is already there and resumes the rest.  A row whose scene is invalid writes
OUT/<description>.error.json with the config error and exits non-zero; other rows go on.
Runs outside yade-batch too (defaults only): yade -n -x experiments/batch.py
"""
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(sys.argv[0]))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from yadelib.config import ConfigError, load_scene  # noqa: E402
from yadelib.fileio import atomic_write  # noqa: E402


def row_parameters():
    """(scene path, out folder, {dotted path: value}, description) of this batch row."""
    import yade
    from yade import utils

    utils.readParamsFromTable(unknownOk=True, scene=os.path.join(ROOT, "experiments", "scenes", "reference.toml"),
                              out=os.path.join(ROOT, "results", "batch"))
    table = {name: getattr(yade.params.table, name) for name in yade.params.table.__all__}
    scene_path = table.pop("scene")
    out = table.pop("out")
    overrides = {k.replace("__", "."): v for k, v in table.items()}
    try:
        description = O.tags["description"]
    except KeyError:
        description = "default"
    return scene_path, out, overrides, description


def main():
    from yadelib.batchrun import run_row

    scene_path, out, overrides, description = row_parameters()
    try:
        scene = load_scene(scene_path if os.path.isabs(scene_path) else os.path.join(ROOT, scene_path)).with_overrides(overrides)
    except ConfigError as exc:
        os.makedirs(out, exist_ok=True)
        atomic_write(os.path.join(out, f"{description}.error.json"),
                     json.dumps({"description": description, "overrides": overrides, "error": str(exc)}, indent=2))
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    status = run_row(scene, out, description, overrides)
    from yade import utils
    utils.waitIfBatch()
    sys.exit(0 if status in ("settled", "done") else 3)


main()
