"""A spreading study: what ``analysis.studies`` measures of a row whose scene spreads a layer
(a scene with a ``[recoater]``, run by ``yadelib.batchrun`` as one pass).

Each finished row's bed is the spread layer; its numbers are those of
``analysis.spreading.layer_metrics`` over the measurement window the caller gives (the plate
less one tool width at each end: ``yadelib.spreading.layer_window``, which ``experiments/study.py``
passes), plus the pass's particle accounting, the tool's work and the run's cost from the bed's
provenance (the recoater stage's record).  ``spread_measures(window)`` gives the
:class:`analysis.studies.Measures` of such a study: the four panels are layer packing fraction, coverage, surface roughness Rq and
mass per area against the varied parameter.
"""
from __future__ import annotations

import numpy as np

from yadelib.bed import sphere_kinetic_energy

from .spreading import LAYER_QUANTITIES, layer_metrics
from .studies import Measures

PLOTTED = (
    ("layer_packing_fraction", "layer packing fraction \u03c6 [-]", 1.0),
    ("coverage", "coverage [-]", 1.0),
    ("surface_rq", "surface roughness Rq [\u00b5m]", 1e6),
    ("mass_per_area", "mass per area [kg/m\u00b2]", 1.0),
)
# from the pass's record in the bed's provenance (extra.stages), with their units
PASS_QUANTITIES = {
    "particles_in": ("-", "particles poured into the supply"),
    "particles_on_plate": ("-", "particles behind the tool's rear face at the end"),
    "particles_past_far_edge": ("-", "particles collected past the plate's far edge"),
    "particles_past_back_edge": ("-", "particles collected past the plate's back edge x = 0"),
    "tool_work_j": ("J", "work of the tool on the particles"),
    "run_cpu_s": ("s", "CPU time of the whole run (supply, traverse, settling)"),
    "max_particle_speed": ("m/s", "largest translational speed of the bed's spheres at the end (a layer at rest: ~0)"),
    "max_vertical_spin": ("rad/s", "largest |angular velocity about z| of the bed's spheres at the end"),
    "supply_release_ke_star": ("-", "KE* of the supply when it was released (the tool started)"),
    "supply_released_by_cap": ("-", "1 where supply.max_settle_time released the supply, 0 where its KE* did"),
}
TABULATED = tuple(k for k, _, _ in PLOTTED) + (
    "layer_packing_fraction_sd", "surface_ra", "layer_thickness", "gap_packing_fraction", "empty_patch_area",
    "layer_to_supply_mean_diameter", "segregation_depth", "particles_on_plate", "particles_past_far_edge",
    "particles_past_back_edge", "tool_work_j", "run_cpu_s", "max_particle_speed", "max_vertical_spin",
    "supply_release_ke_star", "supply_released_by_cap")
UNITS = {k: v[0] for k, v in {**LAYER_QUANTITIES, **PASS_QUANTITIES}.items()}


def recoater_record(bed) -> dict:
    """The recoater stage's record in ``bed.provenance`` (``extra.stages``), as the pass left it
    when the bed was saved; empty where the bed holds none."""
    stages = ((bed.provenance or {}).get("extra") or {}).get("stages") or []
    return next((s for s in stages if s.get("stage") == "recoater"), {})


def pass_numbers(bed) -> dict:
    """The accounting, the tool's work [J], the supply's release and the run's CPU time [s] from
    the recoater stage's record in ``bed.provenance`` (empty where the bed holds none)."""
    prov = bed.provenance or {}
    rec = recoater_record(bed)
    out = {k: rec[k] for k in PASS_QUANTITIES if k in rec}
    if "work_j" in rec:
        out["tool_work_j"] = rec["work_j"]
    if rec.get("supply_release"):  # (beds from before the release rule lack it)
        out["supply_release_ke_star"] = rec["supply_release"]["ke_star"]
        out["supply_released_by_cap"] = float(rec["supply_release"]["rule"] == "capped")
    if prov.get("cpu_time_s") is not None:
        out["run_cpu_s"] = prov["cpu_time_s"]
    return out


def layer_numbers(bed, *, plate_height, gap, x_range) -> dict:
    """{quantity: value} of one spread layer: ``analysis.spreading.layer_metrics`` (plate top
    ``plate_height`` [m], nominal thickness ``gap`` [m], window ``x_range`` (x0, x1) [m]),
    :func:`pass_numbers` and ``max_particle_speed`` [m/s], the largest translational speed of the
    bed's spheres, and ``max_vertical_spin`` [rad/s], the largest |omega_z|: a layer kept "not
    settled" by spheres spinning in place about the vertical (no twisting resistance in the law) has
    the first ~0 and the second large.

    Raises ValueError for a bed whose tool never moved (the pass's record ends in phase "supply":
    the supply never reached its release KE*, and the run ran out of time): it is the supply as it
    lay, not a spread layer, and a study must not average it in (the row is reported as failed)."""
    if recoater_record(bed).get("phase") == "supply":
        raise ValueError("the tool never moved: the supply never settled to its release KE* before the run "
                         "ended (phase 'supply'), so the bed is not a spread layer")
    numbers = dict(layer_metrics(bed, plate_height=plate_height, gap=gap, x_range=x_range))
    numbers.update(pass_numbers(bed))
    v = np.asarray(bed.velocities, float).reshape(-1, 3)
    numbers["max_particle_speed"] = float(np.max(np.linalg.norm(v, axis=1))) if len(v) else 0.0
    if bed.angular_velocities is not None:
        numbers["max_vertical_spin"] = max_vertical_spin(bed.angular_velocities)
    return numbers


def max_vertical_spin(angular_velocities) -> float:
    """The largest |omega_z| [rad/s] of (N, 3) angular velocities [rad/s]; 0 for none."""
    w = np.asarray(angular_velocities, float).reshape(-1, 3)
    return float(np.max(np.abs(w[:, 2]))) if len(w) else 0.0


def vertical_spin_numbers(bed) -> dict:
    """Of a bed's kinetic energy, the share in spin about the vertical (``ke_spin_z_share``:
    sum 1/5 m r^2 w_z^2 / KE; nan at rest), and ``max_vertical_spin`` [rad/s]: what holds KE* at
    its floor when the spheres are otherwise at rest (no twisting resistance in the law)."""
    rho = np.array([bed.scene["materials"][name]["density"] for name in bed.material_names])[bed.material_ids]
    m, r, w = 4.0 / 3.0 * np.pi * bed.radii ** 3 * rho, bed.radii, bed.angular_velocities
    ke = sphere_kinetic_energy(m, r, bed.velocities, w)
    spin = 0.2 * float(np.sum(m * r ** 2 * w[:, 2] ** 2))
    return {"ke_spin_z_share": spin / ke if ke > 0 else float("nan"), "max_vertical_spin": max_vertical_spin(w)}


def spread_measures(window) -> Measures:
    """The :class:`analysis.studies.Measures` of a spreading study; ``window(scene)`` -> (x0, x1)
    [m], the measurement window of a row's scene."""
    def numbers(bed, scene):
        return layer_numbers(bed, plate_height=scene.plate_height, gap=scene.recoater.gap, x_range=window(scene))

    return Measures(plotted=PLOTTED, tabulated=TABULATED, numbers=numbers, units=UNITS, overlays=False,
                    description="numbers of <code>analysis.spreading.layer_metrics</code> over the plate less one "
                                "tool width at each end, and the pass's accounting from the bed's provenance")
