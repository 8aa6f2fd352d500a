"""The engine-free rules of a spreading run, read from the scene, that YADE and LAMMPS share.

* the tool's extent: its lowest point ``tool_bottom`` (plate height + gap) and a blade's top
  ``tool_top`` (bottom + recoater.height, or up to box.height less the largest diameter when the
  height is 0) [m];
* a dosing column's walls (``column_walls``): two walls one largest diameter thick against
  insertion.x_min and insertion.x_max, from the floor to insertion.z_top + that thickness;
* the measurement window (``layer_window``): the plate behind the tool's start to its far
  edge, less one tool width at each end [m];
* the particle accounting (``particle_accounting``): particles in = on the plate (centre behind
  the tool's rear face) + in front of the tool (the rest still in the run) + collected past the
  plate's far edge or its back edge x = 0;
* the layer record (``write_layer_json``): D/layer.json, the layer's metrics and the accounting.
"""
from __future__ import annotations

import json
import os

import numpy as np

from .fileio import atomic_write
from .psd import powder_diameter_bounds

LAYER_JSON = "layer.json"
LAYER_JSON_KEYS = ("layer_packing_fraction", "layer_packing_fraction_sd", "coverage", "surface_rq", "mass_per_area",
                   "particles_in", "particles_on_plate", "particles_in_front", "particles_past_edge")
"""The keys every layer.json holds (the checks read them)."""


def tool_bottom(scene) -> float:
    """z of the tool's lowest point [m]: the plate height + recoater.gap."""
    return scene.plate_height + scene.recoater.gap


def tool_top(scene) -> float:
    """z of a blade's top [m]: its lowest point + recoater.height (0: up to box.height less the
    largest diameter, so that nothing the blade pushes up its face goes over it: a blade only as
    tall as insertion.z_top let spheres flung up the face of a small gap fall behind it)."""
    bottom, tool = tool_bottom(scene), scene.recoater
    return bottom + tool.height if tool.height else scene.box.height - powder_diameter_bounds(scene.powder)[1]


SETTLED_RELEASE, CAPPED_RELEASE = "settled", "capped"
"""How a supply was released (``supply_release``): by its KE*, or by ``supply.max_settle_time``."""


def supply_release(scene) -> tuple:
    """(KE* threshold, cap [s]) of the supply's release, the rule both engines apply (``Supply``):
    the tool starts at KE* < the threshold at ``stopping.quiet_checks`` successive checks (the
    threshold ``supply.ke_threshold``, or the scene's ``stopping.ke_threshold`` where that is 0),
    or once the cap has passed since the last insertion (0: no cap)."""
    supply = scene.supply
    return supply.ke_threshold or scene.stopping.ke_threshold, supply.max_settle_time


def column_walls(scene) -> tuple:
    """A dosing column's walls: ([(x_lo, x_hi) of the back wall, of the front wall], height) [m],
    each wall one largest diameter thick, its inner face at insertion.x_min / x_max, from the floor
    to insertion.z_top + that thickness."""
    t = powder_diameter_bounds(scene.powder)[1]
    lo, hi = scene.insertion.x_min, scene.insertion.x_max
    return [(lo - t, lo), (hi, hi + t)], scene.insertion.z_top + t


def layer_window(scene) -> tuple:
    """(x0, x1) [m]: the plate behind the tool's start to its far edge, less one tool width at each end."""
    tool, width = scene.recoater, 2 * scene.recoater.half_width
    return tool.x_start + tool.half_width + width, scene.plate.length_x - width


def particle_accounting(x, scene, tool_x: float, particles_in: int, past_far_edge: int, past_back_edge: int = 0) -> dict:
    """The accounting of a pass: ``x`` [m] the centres' x of the particles still in the run, the
    tool's axis at ``tool_x`` [m]; on the plate: centre behind the tool's rear face (tool_x - half
    width); in front: the rest; past the edge: collected past the plate's far edge (where the tool
    pushes the excess) and past its back edge x = 0 (powder that flowed back under the tool at rest).
    ``conserved``: in = on the plate + in front + past the edge."""
    x = np.asarray(x, float)
    on_plate = int(np.sum(x < tool_x - scene.recoater.half_width))
    out = {"particles_in": int(particles_in), "particles_on_plate": on_plate,
           "particles_in_front": int(len(x) - on_plate), "particles_past_edge": int(past_far_edge + past_back_edge),
           "particles_past_far_edge": int(past_far_edge), "particles_past_back_edge": int(past_back_edge)}
    out["conserved"] = out["particles_in"] == on_plate + out["particles_in_front"] + out["particles_past_edge"]
    return out


def write_layer_json(out_dir, record: dict) -> str:
    """Write ``record`` (the layer's metrics, the accounting and what the run adds) as
    out_dir/layer.json, atomically; ValueError naming a missing key of LAYER_JSON_KEYS."""
    missing = [k for k in LAYER_JSON_KEYS if k not in record]
    if missing:
        raise ValueError(f"layer.json needs {', '.join(missing)}")
    path = os.path.join(os.fspath(out_dir), LAYER_JSON)
    atomic_write(path, json.dumps(record, indent=2) + "\n")
    return path
