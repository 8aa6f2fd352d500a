"""Running one row of a parameter study: identity, skip-if-done, resume, error records.

A row's folder is OUT/<run id>, the run id being ``Scene.identity()`` (a hash of the canonical
scene, bookkeeping kept apart).  A row is done when OUT/<run id>/bed.npz exists; a row with a
checkpoint resumes from it; a row that fails writes OUT/<run id>/error.json.
"""
import json
import os
import traceback

from .fileio import atomic_write


def row_folder(scene, out):
    return os.path.join(out, scene.identity())


def run_row(scene, out, description="", overrides=None, checkpoint_every=120.0, log=None):
    """Deposit ``scene`` into OUT/<run id> unless done; returns the status."""
    from . import deposition

    folder = row_folder(scene, out)
    os.makedirs(folder, exist_ok=True)
    info = {"description": description, "overrides": overrides or {}, "scene_id": scene.identity()}
    atomic_write(os.path.join(folder, "row.json"), json.dumps(info, indent=2, default=str))
    if os.path.exists(os.path.join(folder, "bed.npz")):
        print(f"[{description}] done already: {folder}/bed.npz", flush=True)
        return "done"
    try:
        if os.path.exists(os.path.join(folder, "checkpoint.json")):
            run = deposition.Deposition.resume(folder, checkpoint_every=checkpoint_every, log=log)
        else:
            run = deposition.Deposition(scene, folder, checkpoint_every=checkpoint_every, log=log)
        bed = run.run()
    except Exception as exc:  # the row fails, the study goes on
        atomic_write(os.path.join(folder, "error.json"),
                     json.dumps(dict(info, error=str(exc), kind=type(exc).__name__,
                                     traceback=traceback.format_exc()), indent=2))
        print(f"[{description}] FAILED: {exc}", flush=True)
        return "failed"
    for name in ("checkpoint.json", "checkpoint.yade.gz"):
        path = os.path.join(folder, name)
        if os.path.exists(path):
            os.remove(path)
    return bed.status
