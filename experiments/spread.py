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

With plate.kind = "bed" the plate is a powder bed deposited and levelled first (yadelib.recoater.
deposit_bed_plate: OUT/bed_plate.npz as deposited, OUT/bed_plate_levelled.npz, OUT/bed_plate/ its run);
not checkpointed yet (--checkpoint-every exits 2).
With recoater.layers = N > 1 the run spreads N layers (yadelib.recoater.spread_layers: before each pass
after the first the platform is lowered by recoater.layer_thickness and a new supply dosed): each
layer's bed.npz (the stack after its pass), supply.npz, layer.json, report.html and vtk/ in
OUT/layer_KK/; OUT/layer.json is the last layer's record with "layers", every layer's record; OUT/layers.html a
table of them; OUT/bed.npz and OUT/report.html the last stack.  Such a run is not checkpointed yet (--checkpoint-every exits 2).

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

from deposit import EXIT, open_run_folder  # noqa: E402
from experiments_common import command_scene  # noqa: E402
from yadelib.config import ConfigError, spreading_warnings  # noqa: E402
from yadelib.spreading import write_layer_json  # noqa: E402


def runnable(checkpointed=False):
    """The pre-run checks of a spreading run (ConfigError naming the field)."""
    def check(scene):
        from yadelib import deposition, recoater

        recoater.check_runnable(scene, checkpointed)
        deposition.check_scene_runnable(scene, checkpointed=checkpointed)
        if scene.plate.kind == "bed":
            deposition.check_scene_runnable(recoater.bed_plate_scene(scene))
        if checkpointed and scene.recoater.layers > 1:
            raise deposition.OptionError("--checkpoint-every", "given", f"a run of recoater.layers = "
                                         f"{scene.recoater.layers} is not checkpointed yet: leave it out")

    return check


def measure_layer(bed, scene, run):
    """(layer record for layer.json, LayerAnalysis); ``run``: the Deposition (its supply's radii)."""
    from analysis.spread_studies import recoater_record
    from analysis.spreading import layer_analysis
    from yadelib.spreading import layer_window

    la = layer_analysis(bed, plate_height=scene.plate_height, gap=scene.recoater.gap, x_range=layer_window(scene),
                        supply_radii=run.radii)
    record = dict(la.metrics)
    # the pass's record as the bed was saved (a later layer's pass changes the simulation afterwards)
    rec = recoater_record(bed)
    record.update({k: v for k, v in rec.items() if k.startswith("particles_") or k in ("conserved", "lower_layers_collected")})
    p = bed.provenance
    record.update({"status": bed.status, "engine": "yade", "phase": rec["phase"], "tool": rec["tool"], "plate": rec["plate"], "supply": rec["supply"],
                   "supply_release": rec.get("supply_release"), "tool_work_j": rec["work_j"], "traverse_simulated_s": rec["traverse_simulated_s"],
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
    lock, code = open_run_folder(args.out, args.resume, deposition)
    if lock is None:
        return code
    if scene.recoater.layers > 1:
        if args.resume:
            print(f"error: --resume: a run of recoater.layers = {scene.recoater.layers} is not checkpointed yet",
                  file=sys.stderr)
            return 2
        status = spread_many(scene, args.out, vtk=not args.no_vtk)
        lock.release()
        return status
    from yadelib.recoater import spreading_run

    try:
        run, _ = spreading_run(scene, args.out, vtk=not args.no_vtk, checkpoint_every=args.checkpoint_every,
                                   resume=args.resume)
    except (deposition.ResumeError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        bed = run.run()
    except deposition.UnstableRun as exc:
        print(f"UNSTABLE: {exc}\n(state so far saved in {args.out}/bed.npz)", file=sys.stderr)
        return 4
    record, la = measure_layer(bed, scene, run)
    write_layer_json(args.out, record)
    write_report(args.out, bed, la)
    print(json.dumps({k: record.get(k) for k in (
        "status", "layer_packing_fraction", "layer_packing_fraction_sd", "coverage", "surface_rq", "mass_per_area",
        "particles_in", "particles_on_plate", "particles_in_front", "particles_past_edge", "traverse_wall_s")}, indent=2))
    lock.release()
    return EXIT[bed.status]


def spread_many(scene, out, vtk=True):
    """recoater.layers passes (yadelib.recoater.spread_layers): each layer's layer.json and report.html in
    OUT/layer_KK/ beside its bed.npz (the stack after that pass) and supply.npz, measured as the stack
    between the plate and its surface with the nominal thickness gap + (k - 1) T, plus the layer's own
    spheres (``own_*``: their mass per area, their solid volume over T x the window's area, their coverage);
    OUT/layer.json: the last layer's record with ``layers``, every layer's; OUT/report.html the last
    stack's page; OUT/bed.npz the last stack.  The exit status of the last layer run."""
    from analysis.spreading import layer_metrics
    from yadelib import deposition
    from yadelib.recoater import layer_scene, layer_thickness, spread_layers
    from yadelib.spreading import layer_window

    try:
        results = spread_layers(scene, out, vtk=vtk)
    except deposition.UnstableRun as exc:
        print(f"UNSTABLE: {exc}\n(state so far saved in the layer's folder under {out})", file=sys.stderr)
        return 4
    thickness = layer_thickness(scene)
    records = []
    for k, (bed, run, _) in enumerate(results):
        ls = layer_scene(scene, k)
        sub = os.path.join(out, f"layer_{k + 1:02d}")
        record, la = measure_layer(bed, ls, run)
        own = layer_metrics(bed.subset(bed.layers == k), plate_height=ls.plate_height, gap=thickness,
                            x_range=layer_window(ls))
        record.update({"layer": k + 1, "platform_lowered_m": k * thickness, "own_mass_per_area": own["mass_per_area"],
                       "own_gap_packing_fraction": own["gap_packing_fraction"], "own_coverage": own["coverage"],
                       "own_particles_in_window": own["n_particles_in_window"]})
        write_layer_json(sub, record)
        write_report(sub, bed, la)
        records.append(record)
    top = dict(records[-1])
    top.update({"n_layers": scene.recoater.layers, "layers_run": len(records), "layer_thickness_m": thickness,
                "layers": records})
    write_layer_json(out, top)
    write_report(out, results[-1][0], la, before_dir=os.path.join(out, f"layer_{len(results):02d}"))
    write_layers_page(out, scene, records, thickness)
    print(json.dumps([{k: r.get(k) for k in ("layer", "status", "layer_packing_fraction", "coverage", "surface_rq",
                                             "mass_per_area", "own_mass_per_area", "particles_in", "particles_on_plate",
                                             "particles_past_edge")} for r in records], indent=1))
    return EXIT[results[-1][0].status]


LAYER_COLUMNS = (("layer", "layer", ""), ("status", "status", ""), ("gap", "nominal stack thickness [um]", 1e6),
                 ("layer_packing_fraction", "stack phi", 1), ("layer_packing_fraction_sd", "phi s.d. (cells)", 1),
                 ("coverage", "coverage", 1), ("surface_rq", "Rq [um]", 1e6), ("mass_per_area", "stack mass/area [kg/m2]", 1),
                 ("own_mass_per_area", "layer's own mass/area [kg/m2]", 1), ("own_coverage", "layer's own coverage", 1),
                 ("particles_in", "in", ""), ("particles_on_plate", "on plate", ""), ("particles_in_front", "in front", ""),
                 ("particles_past_edge", "past edge", ""), ("lower_layers_collected", "lower layers' spheres pushed off", ""),
                 ("tool_work_j", "tool work [J]", 1))


def write_layers_page(out, scene, records, thickness):
    """OUT/layers.html: one row per layer (the stack after its pass, and the layer's own spheres), each
    linking its page OUT/layer_KK/report.html."""
    import html

    from analysis import pages

    head = "".join(f"<th>{html.escape(title)}</th>" for _, title, _ in LAYER_COLUMNS)
    rows = []
    for r in records:
        cells = []
        for key, _, scale in LAYER_COLUMNS:
            v = r.get(key)
            text = "" if v is None else (f"{v * scale:.4g}" if isinstance(scale, (int, float)) and not isinstance(v, str)
                                         else str(v))
            if key == "layer":
                text = f'<a href="layer_{v:02d}/report.html">{v}</a>'
            cells.append(f"<td>{text}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    body = [f"<h1>{html.escape(scene.name)}: {len(records)} layers</h1>",
            f"<p>Before each pass after the first the platform is lowered by {thickness * 1e6:.1f} um "
            "and a new supply dosed (yadelib.recoater.spread_layers). The stack's metrics count from the plate to the "
            "surface over the window; the layer's own are of its own spheres (analysis.spreading).</p>",
            f"<table><tr>{head}</tr>{''.join(rows)}</table>"]
    return pages.write_page(os.path.join(out, "layers.html"), f"{scene.name}: layers", body)


def write_report(out, bed, la, before_dir=None):
    """OUT/report.html of the layer (analysis.spreading.write_layer_report), the settled supply as "before"."""
    from yadelib.bed import Bed

    from analysis.spreading import write_layer_report

    supply = os.path.join(before_dir or out, "supply.npz")
    before = Bed.load(supply) if os.path.exists(supply) else None
    scene = bed.scene
    return write_layer_report(out, bed, la.metrics, la.maps, before=before,
                              title=f"{scene['name']}: YADE {scene['recoater']['kind']}, seed {scene.get('seed', '')}")


if __name__ == "__main__":
    sys.exit(main())
