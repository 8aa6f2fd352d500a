"""The LAMMPS counterpart of a spreading run: the same scene, the same sequence, the same accounting.

    bed, record = spread_layer(scene, "results/lammps_spread/run1", seed=1)

One LAMMPS input (``in.deposit``) built on ``yadelib.lammps`` (its insertion, its settling rule,
its contact law arguments from ``yadelib.laws``, its safe names and ``%.17g`` numbers):

1. **supply**: the scene's insertion (fix pour into the insertion sub-rectangle in front of the
   tool, as ``lammps.deposit``) settles by YADE's release rule (``spreading.supply_release``: the
   last group has left the insertion volume, KE* below the release threshold at ``quiet_checks``
   successive checks, or ``supply.max_settle_time`` after the last insertion, whatever KE* is)
   with the tool standing at ``recoater.x_start`` behind it and, for ``supply.kind = "column"``,
   the column's two walls (``yadelib.spreading.column_walls``) in place; the settled supply is
   dumped (``supply.dump``) and the column's walls removed;
2. **traverse**: the tool moves along +x at ``recoater.speed`` from x_start to x_end (a whole
   number of steps, round(distance / (speed dt))), then stands.  Its region and its fix are the
   supply phase's, moved by variables that were 0 until now: LAMMPS drops a fix's contact history
   when the fix is deleted, so remaking the tool at the release (as this did until 22 Dec) reset the
   tangential and rolling springs of the spheres leaning on it, which YADE's tool keeps;
3. **settle**: the spread layer settles by the same rule, up to ``stopping.max_time`` of the
   whole run; then ``bed.dump``.

Once every group is in, ``fix evaporate`` takes out, at every check interval, the spheres whose
centre has passed the plate's far edge (x > plate.length_x) or its back edge (x < 0), the
collectors (``collector_lines``); their counts are read back.  The
accounting (``yadelib.spreading.particle_accounting``) is YADE's: in = on the plate (behind the
tool's rear face) + in front of the tool + collected past the plate's far edge or back edge x = 0.  The measurement window and layer.json
are ``yadelib.spreading``'s, the metrics ``analysis.spreading``'s.

The tools in LAMMPS and how they differ from YADE's (``yadelib.recoater``):

* plate ``smooth``: ``fix wall/gran zplane 0`` (the floor of a deposition), a true plane (m* = m)
  whose numbers give it YADE's box contact (``lammps.LammpsSetup.wall_coeffs``: R* = R/2, the
  rolling cap (mu_r / 2) R |F_n|; ``contact.YADE_WALL_RADII``); YADE's floor is a box body.
  ``rough`` and ``bed`` are refused (not yet set up here).
* blade: ``region block`` x in [x - t/2, x + t/2], z in [bottom, top], ``side out``, moved by
  ``move v_x NULL NULL``, as ``fix wall/gran/region`` with the wall material's pair values (the
  same as the floor's).  YADE builds the blade of facets, which meet the spheres at their
  faces, edges and vertices as a sphere-triangle contact; LAMMPS' block meets them at the
  nearest point of the exact box.  Sharp edges only: LAMMPS' block has no rounded edge, so
  ``recoater.edge_radius`` > 0 is refused.
* roller: ``region cylinder y`` of radius R, its axis at (x, bottom + R), ``side out``, moved
  by ``move v_x NULL NULL`` and turned by ``rotate v_theta`` about -y (counter-rotating: its
  lowest line moves along +x), as ``fix wall/gran/region``: LAMMPS takes the contact point's
  velocity from the region's translation and rotation, so the roller's spin drags the spheres
  as YADE's rotating facets do.  LAMMPS' cylinder is exact; YADE's is a polygon of facets whose
  chords lie within (d_min/2)^2 / 8R of the circle.
* both: the tool's region spans y in [-Ly, 2Ly] (LAMMPS' regions do not wrap; the tool only has
  to cover the periodic width of the owned spheres).  Tool-sphere and column-wall contacts have
  the numbers of YADE's facet contact (R* = 2R/3, the rolling cap (3/4) mu_r R |F_n|), LAMMPS'
  region giving R* = R at a flat face: the blade and the column's walls ``LammpsSetup.facet_coeffs``.
  On the roller's cylinder LAMMPS takes R_L = 2 R Rc / (R + 2 Rc) for R (``region cylinder``
  gives rwall = 2 Rc, ``contact.LAMMPS_CYLINDER_CURVATURE``) in its Hertz stiffness, DMT pull-off,
  rolling displacement, torque and cap, where YADE's flat facets take R: the roller's numbers
  (``LammpsSetup.tool_coeffs``) are the flat facet's times c = (R_m + 2 Rc) / (2 Rc) at the mean
  radius R_m (kn, kt times sqrt(c); mu_r, the surface energy times c; k_roll times c^2;
  ``contact.lammps_wall_curvature_factor``), exact at R_m only: elsewhere R* and the cap are
  c(R_m) / c(R) of YADE's (spread_small_roller, Rc = 100 um, R_m = 25 um, c = 1.125: +3.4 % at
  R = 17.5 um, -3.2 % at 32.5 um; before the correction -8 % to -14 %, ``tests/test_roller_contact.py``).
* the tool's work on the particles is not summed here (YADE's run counts it in its energy
  invariant); LAMMPS checks no energy invariant.
* collectors: both remove a sphere at the first check after its centre passed an edge; LAMMPS'
  start once every group is in (``collector_lines``), YADE's from the start.

Checked on Debian 12's LAMMPS (29 Sep 2021 - Update 2): ``fix wall/gran/region`` with a region
moved by ``move`` and turned by ``rotate`` (equal-style variables of the step), ``fix evaporate``,
``region ... side out``; LAMMPS' ``min()`` is a special function there, so the tool's steps are
capped with logical factors.  Not run on other LAMMPS versions.
"""
from __future__ import annotations

import os
import re

import numpy as np

from . import contact, lammps, laws, spreading
from .config import ConfigError, Scene
from .lammps import _g

SUPPLY_DUMP, BED_DUMP, TRAVERSE_DUMPS = "supply.dump", lammps.DUMP_NAME, "traverse.*.dump"
TRAVERSE_FRAMES = 40  # frames of the pass dumped, for its largest overlaps
TOOL, COLLECTOR = "tool", "collector"


def check_runnable(scene: Scene) -> None:
    """Refuse (ConfigError naming the field) what the LAMMPS pass cannot express, before LAMMPS starts."""
    if scene.recoater is None:
        raise ConfigError("recoater", None, "a spreading run needs a [recoater] section")
    if scene.plate.kind != "smooth":
        raise ConfigError("plate.kind", scene.plate.kind, "is not set up for LAMMPS: use 'smooth' (the floor as "
                                                          "fix wall/gran zplane)")
    if scene.recoater.kind == "blade" and scene.recoater.edge_radius > 0:
        raise ConfigError("recoater.edge_radius", scene.recoater.edge_radius,
                          "must be 0 for LAMMPS: its block region has sharp edges")


def spread_setup(scene: Scene, pair: str = "granular_tsuji") -> lammps.LammpsSetup:
    """The deposition set-up of the supply (``lammps.lammps_setup``), after ``check_runnable``."""
    check_runnable(scene)
    return lammps.lammps_setup(scene, pair, spreading=True)


def traverse_steps(setup: lammps.LammpsSetup) -> int:
    """Steps of the traverse: round((x_end - x_start) / (speed dt)), at least 1."""
    tool = setup.scene.recoater
    return max(1, int(round((tool.x_end - tool.x_start) / (tool.speed * setup.dt))))


def _tool_region(scene: Scene) -> str:
    """The tool's region at x_start, moved by ``v_tool_dx`` (and a roller turned by ``v_tool_theta``),
    which stay 0 until the traverse (``pass_lines``)."""
    tool, Ly = scene.recoater, scene.box.length_y
    bottom = spreading.tool_bottom(scene)
    y = f"{_g(-Ly)} {_g(2 * Ly)}"
    motion = " move v_tool_dx NULL NULL"
    if tool.kind == "blade":
        x0, x1 = tool.x_start - tool.thickness / 2, tool.x_start + tool.thickness / 2
        return (f"region          {TOOL} block {_g(x0)} {_g(x1)} {y} {_g(bottom)} {_g(spreading.tool_top(scene))} "
                f"side out units box{motion}")
    zc = bottom + tool.radius
    rotate = (f" rotate v_tool_theta {_g(tool.x_start)} {_g(Ly / 2)} {_g(zc)} 0 -1 0"
              if tool.angular_speed > 0 else "")
    return (f"region          {TOOL} cylinder y {_g(tool.x_start)} {_g(zc)} {_g(tool.radius)} {y} "
            f"side out units box{motion}{rotate}")


def _wall_fixes(setup: lammps.LammpsSetup, name: str, region: str, coeffs: dict) -> list:
    """``fix wall/gran/region`` of the tool or a column's wall, one per sphere type of ``coeffs``:
    YADE builds both of facets, so the numbers are the facet contact's (``setup.tool_coeffs`` for
    the tool, a roller's corrected for its curvature; ``setup.facet_coeffs`` for the flat column walls)."""
    law = laws.of(setup.scene)
    return [f"fix             {name}{_g(t)} m{_g(t)} wall/gran/region {law.lammps_wall_args(setup.pair, c)} region {region}"
            for t, c in coeffs.items()]


def _unfix(setup: lammps.LammpsSetup, name: str) -> list:
    return [f"unfix           {name}{_g(t)}" for t in setup.facet_coeffs]


def tool_lines(setup: lammps.LammpsSetup) -> list:
    """The walls of the supply phase: the tool at x_start, a column's walls, the collector."""
    s = setup.scene
    L = ["variable        all_in equal 0    # 1 once every group is in",
         "variable        far equal 0    # the collectors' counts, once they run",
         "variable        back equal 0",
         f"# ---- spreading: the {s.recoater.kind} at rest at x_start = {_g(s.recoater.x_start)} m while the supply settles "
         "(yadelib/lammps_spread.py); its region and fix stay through the traverse, so its contacts keep their "
         "history, as YADE's tool keeps its interactions",
         "variable        tool_dx equal 0    # the tool's travel [m], 0 until the traverse"]
    if s.recoater.kind == "roller" and s.recoater.angular_speed > 0:
        L.append("variable        tool_theta equal 0    # the roller's turn [rad], 0 until the traverse")
    L += [_tool_region(s)] + _wall_fixes(setup, "tool", TOOL, setup.tool_coeffs)
    if s.supply.kind == "column":
        (a, b), height = spreading.column_walls(s)
        for k, (x0, x1) in enumerate((a, b)):
            L.append(f"region          column{_g(k + 1)} block {_g(x0)} {_g(x1)} {_g(-s.box.length_y)} "
                     f"{_g(2 * s.box.length_y)} 0 {_g(height)} side out units box    # the dosing column's wall")
            L += _wall_fixes(setup, f"column{_g(k + 1)}_", f"column{_g(k + 1)}", setup.facet_coeffs)
    return L


def collector_lines(setup: lammps.LammpsSetup) -> list:
    """The collectors: every check interval, the spheres whose centre is past the plate's far edge
    (x > plate.length_x) or its back edge (x < 0) are deleted (``fix evaporate``, its scalar the
    count).  The box is periodic in x, as YADE's: a sphere that rolls back over x = 0 is wrapped
    to x < box.length_x at the next neighbour-list update, so the back collector also takes x
    beyond the middle of the collector's gap, (plate.length_x + box.length_x) / 2 (the far
    collector takes the rest: spheres move far less than that gap between two checks).  The
    collectors start once every group is in: fix pour's top-up rounds count the particles present,
    so a deletion during the insertion would make them insert more than asked."""
    s = setup.scene
    mid = 0.5 * (s.plate.length_x + s.box.length_x)
    seed = lammps._derived_seed(s.seed, 8)
    return [f"region          {COLLECTOR}_far block {_g(s.plate.length_x)} {_g(mid)} INF INF INF INF units box    "
            "# past the plate's far edge",
            "region          behind block INF 0 INF INF INF INF units box",
            f"region          wrapped block {_g(mid)} INF INF INF INF INF units box",
            f"region          {COLLECTOR}_back union 2 behind wrapped    # past the plate's back edge x = 0",
            f"fix             {COLLECTOR}_far all evaporate {_g(setup.n_check)} {_g(setup.n_particles)} {COLLECTOR}_far "
            f"{_g(int(seed.integers(1, lammps.SEED_MAX)))}",
            f"fix             {COLLECTOR}_back all evaporate {_g(setup.n_check)} {_g(setup.n_particles)} "
            f"{COLLECTOR}_back {_g(int(seed.integers(1, lammps.SEED_MAX)))}",
            "variable        all_in equal 1",
            f"variable        far equal f_{COLLECTOR}_far",
            f"variable        back equal f_{COLLECTOR}_back"]


def pass_lines(setup: lammps.LammpsSetup) -> list:
    """After the supply has settled (or not): dump it, release the column, traverse, settle, dump the layer."""
    s, tool = setup.scene, setup.scene.recoater
    threshold, cap = spreading.supply_release(s)
    thr, n_trav = _g(threshold), traverse_steps(setup)
    not_settled = "\"print 'YADELIB_SUPPLY_NOT_SETTLED step=$(step)'\" \"jump SELF spread_end\""
    L = ["if \"${all_in} == 0\" then \"jump SELF spread_end\"    # a short insertion",
         f"if \"$(step) >= {_g(setup.n_max)}\" then {not_settled}    # stopping.max_time"]
    L.append("variable        capped equal 0")
    if cap > 0:  # ${n_end} is supply.max_settle_time after the last insertion (lammps_setup): released there
        L.append("if \"$(step) >= ${n_end}\" then \"variable capped equal 1\"    # supply.max_settle_time")
    elif setup.n_settle:
        L.append(f"if \"$(step) >= ${{n_end}}\" then {not_settled}    # stopping.max_settle_time")
    L.append(f"if \"${{capped}} == 0 && $(v_ke_star) >= {thr}\" then {not_settled}")
    L += [lammps.dump_line(SUPPLY_DUMP),
          "print           \"YADELIB_SUPPLY step=$(step) atoms=$(count(all)) far=$(v_far) back=$(v_back) "
          "capped=${capped} ke_star=$(v_ke_star)\""]
    if s.supply.kind == "column":
        L += _unfix(setup, "column1_") + _unfix(setup, "column2_") + ["region          column1 delete",
                                                                       "region          column2 delete"]
    L += [f"# ---- traverse: {_g(n_trav)} steps at {_g(tool.speed)} m/s from x_start to x_end"]
    # the tool's region and fix stay (tool_lines): redefining its travel starts it
    L += [f"variable        tool_s0 equal $(step)",
          f"variable        tool_n equal (step-v_tool_s0)*(step-v_tool_s0<{_g(n_trav)})"
          f"+{_g(n_trav)}*(step-v_tool_s0>={_g(n_trav)})    # steps moved, at most the traverse's",
          f"variable        tool_dx equal v_tool_n*{_g(tool.speed * setup.dt)}"]
    if tool.kind == "roller" and tool.angular_speed > 0:
        L.append(f"variable        tool_theta equal v_tool_n*{_g(tool.angular_speed * setup.dt)}")
    every = max(1, n_trav // TRAVERSE_FRAMES)
    L += [f"dump            traverse all custom {_g(every)} {TRAVERSE_DUMPS} id type x y z radius vx vy vz "
          "omegax omegay omegaz    # frames of the pass (largest overlaps)",
          "dump_modify     traverse format float %.17g",
          f"run             {_g(n_trav)} post no",
          "undump          traverse",
          f"print           \"YADELIB_TRAVERSED step=$(step) atoms=$(count(all)) far=$(v_far) back=$(v_back)\"",
          "# ---- the spread layer settles (the same rule), up to max_time of the whole run"]
    L += lammps.settle_lines(setup, _g(setup.n_max), "spread_settle_loop", "spread_end")
    L += ["label           spread_end",
          lammps.dump_line(BED_DUMP),
          f"print           \"YADELIB_END step=$(step) atoms=$(count(all)) far=$(v_far) back=$(v_back)\""]
    return L


def spread_script(setup: lammps.LammpsSetup) -> str:
    """The whole LAMMPS input of a spreading run."""
    return lammps.input_script(setup, extra_walls=tool_lines(setup), after_insertion=collector_lines(setup),
                               after_settling=pass_lines(setup), settle_threshold=spreading.supply_release(setup.scene)[0])


def _marker(log: str, name: str) -> dict:
    found = [dict(kv.split("=") for kv in m.group(1).split()) for m in re.finditer(rf"^{name} (.*)$", log, re.M)]
    return found[-1] if found else None


def tool_record(setup: lammps.LammpsSetup) -> dict:
    """What differs in LAMMPS' tool, for the provenance and the report."""
    tool = setup.scene.recoater
    form = ("region block, side out, sharp edges" if tool.kind == "blade" else
            "region cylinder y, side out, exact circle, rotate v_theta about -y")
    record = {"lammps_tool": form, "fix": "wall/gran/region", "traverse_steps": traverse_steps(setup),
              "tool_y_span_m": [-setup.scene.box.length_y, 2 * setup.scene.box.length_y]}
    if tool.kind == "roller":  # the correction of the tool's numbers for LAMMPS' curvature (lammps_setup)
        record["lammps_curvature_factor"] = {
            n: contact.lammps_wall_curvature_factor(contact.material_mean_radius(setup.scene, n), tool.radius)
            for n in setup.materials_in_powder}
    return record


def largest_overlaps(setup: lammps.LammpsSetup, folder) -> dict:
    """The largest sphere-sphere and sphere-floor overlaps during the pass, as fractions of the
    smaller diameter (the measure of YADE's checks.max_overlap_fraction), over the traverse's
    dumped frames (``TRAVERSE_FRAMES``); the tool's own contacts are not in it."""
    import glob

    worst = {"max_overlap_fraction_traverse": 0.0, "max_overlap_step": None, "traverse_frames": 0}
    for path in glob.glob(os.path.join(os.fspath(folder), TRAVERSE_DUMPS)):
        bed = lammps.bed_of_dump(setup, lammps.read_dump(path), "traverse")
        worst["traverse_frames"] += 1
        pairs, overlaps = bed.contact_pairs, bed.contact_overlaps
        if not len(overlaps):
            continue
        j = np.where(pairs[:, 1] >= 0, pairs[:, 1], pairs[:, 0])
        frac = overlaps / (2.0 * np.minimum(bed.radii[pairs[:, 0]], bed.radii[j]))
        if frac.max() > worst["max_overlap_fraction_traverse"]:
            worst.update(max_overlap_fraction_traverse=float(frac.max()),
                         max_overlap_step=int(re.search(r"traverse\.(\d+)\.dump$", path).group(1)))
    return worst


def spread_layer(scene: Scene, folder, *, pair: str = "granular_tsuji", seed: int = None, timeout: float = None):
    """Spread one layer of ``scene`` in LAMMPS in ``folder`` (input, log and dumps stay there).
    Returns (bed, supply, accounting): the spread layer as a :class:`yadelib.bed.Bed` (engine
    "lammps", "settled" or "not settled"; its provenance's extra holds the tool, the accounting
    and the traverse), the settled supply as a Bed (None if it did not settle), and the
    accounting dict (``yadelib.spreading.particle_accounting``)."""
    if seed is not None:
        scene = scene.with_overrides({"seed": int(seed)})
    setup = spread_setup(scene, pair)
    result = lammps.run_input(setup, folder, spread_script(setup), timeout=timeout)
    log = result["log"]
    end = _marker(log, "YADELIB_END")
    supply_mark, traversed = _marker(log, "YADELIB_SUPPLY"), _marker(log, "YADELIB_TRAVERSED")
    far, back = (int(float(end[k])) for k in ("far", "back")) if end else (0, 0)
    collected = far + back
    supply, spilled = None, None
    if supply_mark:
        cols = lammps.read_dump(os.path.join(os.fspath(folder), SUPPLY_DUMP))
        spilled = int(float(supply_mark["far"])) + int(float(supply_mark["back"]))  # collected while it settled
        if len(cols["id"]) + spilled != setup.n_particles:
            raise lammps.LammpsError(f"the settled supply holds {len(cols['id'])} particles and {spilled} were "
                                     f"collected, {setup.n_particles} were inserted ({folder})")
        supply = lammps.bed_of_dump(setup, cols, "supply settled")
    cols = lammps.read_dump(os.path.join(os.fspath(folder), BED_DUMP))
    tool_x = scene.recoater.x_end if traversed else scene.recoater.x_start
    account = spreading.particle_accounting(cols["x"], scene, tool_x, setup.n_particles, far, back)
    if not account["conserved"]:
        raise lammps.LammpsError(f"the pass lost particles: {account} ({folder})")
    n_trav = traverse_steps(setup)
    extra = {**largest_overlaps(setup, folder), "stage": "recoater", "tool": scene.to_dict()["recoater"], "plate": scene.to_dict()["plate"],
             "supply": scene.to_dict()["supply"], "phase": "done" if traversed else "supply", "tool_x_m": tool_x,
             "supply_settled_step": int(supply_mark["step"]) if supply_mark else None,
             "supply_release": {"rule": spreading.CAPPED_RELEASE if int(float(supply_mark["capped"])) else
                                spreading.SETTLED_RELEASE, "ke_star": float(supply_mark["ke_star"]),
                                "time_s": int(supply_mark["step"]) * setup.dt} if supply_mark else None,
             "supply_spilled": spilled,
             "traverse_simulated_s": n_trav * setup.dt if traversed else None, **tool_record(setup), **account}
    bed = lammps.read_run(setup, folder, result, dump=BED_DUMP, n_expected=setup.n_particles - collected, extra=extra)
    if not traversed and bed.status == "settled":  # the supply never settled: the pass did not run
        bed = bed.replace(status="not settled")
    return bed, supply, account
