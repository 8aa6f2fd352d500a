"""What every experiment does after a run: the summary line and the first pictures."""
import json
import os

from yadelib.fileio import atomic_write


def finish_run(bed, out_dir):
    """Print and write OUT/summary.json; draw the side view and KE* curve when analysis is there."""
    p = bed.provenance
    summary = {
        "status": bed.status, "n_particles": bed.n, "bed_top_m": bed.top,
        "ke_star_final": float(bed.history["ke_star"][-1]) if len(bed.history.get("ke_star", [])) else None,
        "steps": p.get("steps"), "simulated_time_s": p.get("simulated_time_s"), "wall_time_s": p.get("wall_time_s"),
        "particle_steps_per_s": (p.get("steps", 0) * bed.n / p["wall_time_s"]) if p.get("wall_time_s") else None,
        "dt_s": p.get("dt_s"), "scene_id": p.get("scene_id"),
    }
    atomic_write(os.path.join(out_dir, "summary.json"), json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return summary
