"""Spread one layer of a scene with LAMMPS (the counterpart of experiments/spread.py) and measure it.

    /usr/bin/python3 experiments/lammps_spread.py --scene experiments/scenes/spread_small.toml \
        --out results/lammps_spread_small [--seed N] [--set path=value] [--pair granular_tsuji]

The run (yadelib/lammps_spread.py, which also says where LAMMPS' tool differs from YADE's): the
supply poured by the scene's insertion and settled -> the tool's traverse -> the spread layer
settled -> measured over the plate less the first and last tool widths (yadelib.spreading,
analysis.spreading), as experiments/spread.py does.
Writes OUT/bed.npz + OUT/bed.json (the spread layer, engine "lammps"; its provenance holds the
tool, the accounting and the traverse), OUT/supply.npz (the settled supply), OUT/layer.json (the
layer's metrics and the accounting: particles in = on the plate + in front of the tool +
collected past the plate's far or back edge), OUT/report.html, OUT/scene.toml and OUT/lammps/ (in.deposit,
log.lammps, supply.dump, bed.dump).
Exit status 0: settled; 3: not settled (data saved); 4: LAMMPS failed (its log in OUT/lammps/);
2: bad input (scene, argument, a tool LAMMPS cannot express, an output folder holding a finished
run), before LAMMPS starts.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from experiments_common import command_scene  # noqa: E402
from yadelib import lammps, lammps_spread, spreading  # noqa: E402
from yadelib.config import ConfigError, save_scene, spreading_warnings  # noqa: E402
from yadelib.fileio import OutputFolderError, prepare_and_lock  # noqa: E402

PROG = "lammps_spread"


def measure_layer(bed, supply, scene):
    """(layer record for layer.json, LayerAnalysis) of a LAMMPS spread layer."""
    from analysis.spreading import layer_analysis

    radii = supply.radii if supply is not None else None
    la = layer_analysis(bed, plate_height=scene.plate_height, gap=scene.recoater.gap,
                        x_range=spreading.layer_window(scene), supply_radii=radii)
    p = bed.provenance
    extra = p.get("extra", {})
    record = dict(la.metrics)
    record.update({k: extra[k] for k in ("particles_in", "particles_on_plate", "particles_in_front",
                                         "particles_past_edge", "particles_past_far_edge", "particles_past_back_edge")})
    record.update({"status": bed.status, "engine": "lammps", "phase": extra["phase"], "tool": extra["tool"], "plate": extra["plate"],
                   "supply": extra["supply"], "supply_release": extra["supply_release"], "lammps_tool": extra["lammps_tool"],
                   "supply_spilled": extra["supply_spilled"],
                   "max_overlap_fraction_traverse": extra["max_overlap_fraction_traverse"], "traverse_simulated_s": extra["traverse_simulated_s"],
                   "run_wall_s": p["wall_time_s"], "run_cpu_s": p["cpu_time_s"], "particle_steps": p["particle_steps"],
                   "layer_x_range_m": list(spreading.layer_window(scene)), "scene_id": scene.identity(),
                   "seed": scene.seed})
    return record, la


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", required=True, help="scene TOML file with [plate], [supply], [recoater]")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="override a scene field, e.g. --set recoater.speed=0.1 (value as TOML)")
    ap.add_argument("--seed", type=int, default=None, help="overrides the scene's seed")
    ap.add_argument("--pair", default="granular_tsuji", choices=lammps.PAIRS, help="the LAMMPS form of the law")
    ap.add_argument("--timeout", type=float, default=None, help="seconds before LAMMPS is stopped")
    args = ap.parse_args(argv)
    overrides = {} if args.seed is None else {"seed": args.seed}
    scene = command_scene(args.scene, args.set, overrides=overrides or None,
                          check=lambda s: lammps_spread.spread_setup(s, args.pair), prog=PROG)
    for warning in spreading_warnings(scene):
        print(f"{PROG}: warning: {warning}", file=sys.stderr)
    try:
        lock = prepare_and_lock(args.out)
        if os.path.exists(os.path.join(args.out, "bed.npz")):
            raise OutputFolderError(f"--out: {args.out} holds a finished run (bed.npz); a finished result is never "
                                    "overwritten: choose another folder")
    except OutputFolderError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    try:
        bed, supply, account = lammps_spread.spread_layer(scene, os.path.join(args.out, "lammps"), pair=args.pair,
                                                          timeout=args.timeout)
    except (ConfigError, ValueError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    except lammps.LammpsError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 4
    save_scene(scene, os.path.join(args.out, "scene.toml"))
    if supply is not None:
        supply.save(os.path.join(args.out, "supply.npz"))
    record, la = measure_layer(bed, supply, scene)
    spreading.write_layer_json(args.out, record)
    from analysis.spreading import write_layer_report

    write_layer_report(args.out, bed, la.metrics, la.maps, before=supply,
                       title=f"{scene.name}: LAMMPS {scene.recoater.kind}, seed {scene.seed}")
    bed.save(os.path.join(args.out, "bed.npz"))  # last: a folder with bed.npz is a finished run
    lock.release()
    print(json.dumps({k: record.get(k) for k in (
        "status", "layer_packing_fraction", "layer_packing_fraction_sd", "coverage", "surface_rq", "mass_per_area",
        "particles_in", "particles_on_plate", "particles_in_front", "particles_past_edge", "run_wall_s")}, indent=2))
    return 0 if bed.status == "settled" else 3


if __name__ == "__main__":
    sys.exit(main())
