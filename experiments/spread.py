"""Spread one layer with a recoater (YADE) and measure it.

Usage (Debian's python):
    /usr/bin/python3 experiments/spread.py --scene experiments/scenes/spread_small.toml --out results/spread_small
The scene's [plate], [supply] and [recoater] sections say what is spread (README, "Spreading").
The run: the supply poured and settled -> the tool's traverse -> the spread layer settled -> measured.
Writes OUT/bed.npz + OUT/bed.json (the spread layer; its provenance holds the tool, gap, speed and
the particle accounting), OUT/supply.npz (the settled supply, before the pass), OUT/layer.json (the
layer's metrics, analysis.spreading, over the plate less the first and last tool widths, and the
accounting: particles in = on the plate + in front of the tool + collected past the edge),
OUT/report.html and OUT/vtk/ (VTK series of the pass: pass-spheres-NNNNNNNN.vtk, pass-facets-NNNNNNNN.vtk, the last frame with the tool at its end).
OUT is checked, created and locked before anything runs; a finished result is never overwritten.

--checkpoint-every S: a checkpoint every S s of wall time, through the supply, the traverse and the
settling; --resume goes on from the last one with the same --scene and --set (a difference is
refused, naming the fields), bit for bit as the checkpointed run would have gone on (yadelib.recoater,
"Checkpoints").  --resume on a finished run says so and leaves it alone, with that run's exit status.
Exit status 0: settled; 3: not settled (data saved); 4: unstable (state saved); 2: bad input,
refused before anything runs.
"""
import argparse
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(sys.argv[0] if sys.argv[0].endswith(".py") else __file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from deposit import EXIT, refuse_used_folder  # noqa: E402
from experiments_common import command_scene  # noqa: E402
from yadelib.config import ConfigError, spreading_warnings  # noqa: E402
from yadelib.fileio import OutputFolderError, prepare_and_lock  # noqa: E402
from yadelib.spreading import write_layer_json  # noqa: E402


def runnable(checkpointed=False):
    """The pre-run checks of a spreading run (ConfigError naming the field)."""
    def check(scene):
        from yadelib import deposition, recoater

        recoater.check_runnable(scene)
        deposition.check_scene_runnable(scene, checkpointed=checkpointed)

    return check


def measure_layer(bed, scene, run, pass_):
    """(layer record for layer.json, LayerAnalysis)."""
    from analysis.spreading import layer_analysis
    from yadelib.spreading import layer_window

    la = layer_analysis(bed, plate_height=scene.plate_height, gap=scene.recoater.gap, x_range=layer_window(scene),
                        supply_radii=run.radii)
    record = dict(la.metrics)
    record.update(pass_.accounting(run))
    rec = pass_.record(run)
    p = bed.provenance
    record.update({"status": bed.status, "engine": "yade", "phase": rec["phase"], "tool": rec["tool"], "plate": rec["plate"], "supply": rec["supply"],
                   "tool_work_j": rec["work_j"], "traverse_simulated_s": rec["traverse_simulated_s"],
                   "traverse_wall_s": rec["traverse_wall_s"], "run_wall_s": p["wall_time_s"],
                   "run_cpu_s": p["cpu_time_s"], "particle_steps": p["particle_steps"], "seed": scene.seed,
                   "layer_x_range_m": list(layer_window(scene)), "scene_id": scene.identity()})
    return record, la


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", required=True, help="scene TOML file with [plate], [supply], [recoater]")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="override a scene field, e.g. --set recoater.speed=0.1 (value as TOML)")
    ap.add_argument("--no-vtk", action="store_true", help="write no VTK series")
    ap.add_argument("--checkpoint-every", type=float, default=None, help="checkpoint every S seconds of wall time")
    ap.add_argument("--resume", action="store_true", help="resume from OUT/checkpoint.*")
    args = ap.parse_args(argv)
    from yadelib import deposition

    try:
        deposition.check_checkpoint_every(args.checkpoint_every)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    scene = command_scene(args.scene, args.set, check=runnable(bool(args.checkpoint_every)))
    for warning in spreading_warnings(scene):
        print(f"warning: {warning}", file=sys.stderr)
    try:
        lock = prepare_and_lock(args.out)
        if args.resume:
            deposition.read_checkpoint(args.out)  # a finished run or no checkpoint: said before YADE starts
        else:
            refuse_used_folder(args.out, deposition)
    except deposition.RunFinished as exc:
        print(exc, file=sys.stderr)
        return EXIT[exc.status]
    except (ConfigError, OutputFolderError, deposition.ResumeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from yadelib.recoater import spreading_run

    try:
        run, pass_ = spreading_run(scene, args.out, vtk=not args.no_vtk, checkpoint_every=args.checkpoint_every,
                                   resume=args.resume)
    except (deposition.ResumeError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        bed = run.run()
    except deposition.UnstableRun as exc:
        print(f"UNSTABLE: {exc}\n(state so far saved in {args.out}/bed.npz)", file=sys.stderr)
        return 4
    record, la = measure_layer(bed, scene, run, pass_)
    write_layer_json(args.out, record)
    write_report(args.out, bed, la)
    print(json.dumps({k: record.get(k) for k in (
        "status", "layer_packing_fraction", "layer_packing_fraction_sd", "coverage", "surface_rq", "mass_per_area",
        "particles_in", "particles_on_plate", "particles_in_front", "particles_past_edge", "traverse_wall_s")}, indent=2))
    lock.release()
    return EXIT[bed.status]


def write_report(out, bed, la):
    """OUT/report.html of the layer (analysis.spreading.write_layer_report), the settled supply as "before"."""
    from yadelib.bed import Bed

    from analysis.spreading import write_layer_report

    supply = os.path.join(out, "supply.npz")
    before = Bed.load(supply) if os.path.exists(supply) else None
    scene = bed.scene
    return write_layer_report(out, bed, la.metrics, la.maps, before=before,
                              title=f"{scene['name']}: YADE {scene['recoater']['kind']}, seed {scene.get('seed', '')}")


if __name__ == "__main__":
    sys.exit(main())
