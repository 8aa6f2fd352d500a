"""What every deposition experiment does after its run: summary, first pictures, report."""
import json
import os

from yadelib.fileio import atomic_write


def finish_run(bed, out_dir, report=True):
    """Write OUT/summary.json (printed too), OUT/side_view.png (coloured by diameter),
    OUT/ke_star.png (KE* against time) and OUT/report.html (numbers, figures, provenance)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis import plots
    from analysis.measure import measure
    from analysis.report import write_report

    p = bed.provenance
    numbers = measure(bed)
    summary = {
        "status": bed.status, "n_particles": bed.n, "bed_top_m": bed.top,
        "packing_fraction": numbers.get("packing_fraction"),
        "coordination_number_mean": numbers.get("coordination_number_mean"),
        "ke_star_final": float(bed.history["ke_star"][-1]) if len(bed.history.get("ke_star", [])) else None,
        "steps": p.get("steps"), "simulated_time_s": p.get("simulated_time_s"), "wall_time_s": p.get("wall_time_s"),
        "particle_steps_per_s": (p.get("steps", 0) * bed.n / p["wall_time_s"]) if p.get("wall_time_s") else None,
        "dt_s": p.get("dt_s"), "scene_id": p.get("scene_id"),
    }
    atomic_write(os.path.join(out_dir, "summary.json"), json.dumps(summary, indent=2) + "\n")
    fig, ax = plt.subplots(figsize=(7, 5))
    plots.side_view(ax, bed, title=f"{bed.scene.get('name', '')}: {bed.n} particles, {bed.status}")
    _save(fig, os.path.join(out_dir, "side_view.png"))
    fig, ax = plt.subplots(figsize=(7, 4))
    plots.plot_kinetic_energy(ax, [bed], labels=[bed.engine])
    _save(fig, os.path.join(out_dir, "ke_star.png"))
    plt.close("all")
    if report:
        write_report(os.path.join(out_dir, "report.html"), [bed], labels=[bed.engine],
                     title=f"Bed of scene '{bed.scene.get('name', '')}'")
    print(json.dumps(summary, indent=2))
    return summary


def _save(fig, path):
    """Save a figure atomically (temporary file, then rename)."""
    tmp = f"{path}.{os.getpid()}.tmp.png"
    fig.savefig(tmp, dpi=120, bbox_inches="tight")
    os.replace(tmp, path)
