"""The LAMMPS reference of a scene: input written from the scene, ``lmp`` run, bed read back.

Engine-free: imports neither YADE nor a LAMMPS Python module; LAMMPS (Debian's ``lmp``,
29 Sep 2021, GRANULAR package) runs as a subprocess in a run folder.

    bed = deposit(scene, "results/lammps/run1", pair="granular_tsuji", seed=1)

Where every LAMMPS number comes from (SI, ``units si``; ``yadelib.contact`` and the scene's
contact law, ``yadelib.laws``, give the formulas and the pair arguments, so YADE and LAMMPS
read one source; the law's ``lammps_forms`` are the ``pair`` values)::

  LAMMPS                      from the scene
  -------------------------   ---------------------------------------------------------------
  timestep                    laws.scene_time_step(scene), the same rule as YADE
  neighbor skin               contact.verlet_distance(scene) = min(0.2 r_min, 0.05 d_max), as
                              YADE's InsertionSortCollider.verletDist
  fix gravity                 scene.gravity, -z
  processors px py 1          checks.ranks > 1: the run is ``mpirun -np N lmp`` on the lateral
                              grid of yadelib.ranks.processor_grid (no cut along z: the bed lies on
                              its floor); fix pour draws per rank, so a bed differs from the
                              serial one of the same seed as another seed's would
  create_box types            one atom type per scene material (type = material_index + 1)
  fix pour dens               material density
  fix pour diam one           one fix per (slab, material, size class) per group; the class
                              counts from psd.powder_particles over all N particles (as for
                              YADE), cut into groups in order, each group shared equally
                              among the slabs of the insertion volume
  fix wall/gran               floor zplane 0 (walled box: also xplane 0 Lx, yplane 0 Ly),
                              one fix per material group with that material's pair values
                              against box.wall_material (sphere-plane: R_e = R, m* = m)

  pair "granular_tsuji" (default; the law YADE runs, Law2_ScGeom_MindlinPhys_Mindlin):
    pair_style granular, per type pair i j and per wall:
      hertz kn e_in damping tsuji tangential mindlin/force kt xgammat mu limit_damping
    kn      = 4/3 E*      (F_n = kn sqrt(R_e delta) delta, the seed's eq. 3.2 elastic term);
                           'hertz' with kn = 4/3 E* is what 'hertz/material E nu' computes for one
                           material (test_lammps checks they agree), but it can also express a
                           pair of two materials and the walls, so we give kn ourselves
    kt      = 8 G*        (F_t increment = kt sqrt(R_e delta) d xi: Mindlin's tangent stiffness;
                           'mindlin/force' accumulates the force incrementally as YADE does)
    e_in    = the input whose LAMMPS polynomial alpha(e_in) (``lammps_tsuji_alpha``) equals
              a = 2 sqrt(3/2) beta(e), beta = hertz_mindlin.tsuji_damping_ratio(e); LAMMPS damps
              with alpha sqrt(m* kn a_c) v_n (a_c = sqrt(R_e delta)), which in the
              dimensionless impact x'' = -x^1.5 - a x^0.25 x' is a = alpha, the same equation
              as YADE's c_n = 2 beta sqrt(m* k_n). 'limit_damping' keeps the normal force
              repulsive, as YADE does, so e is that of hertz_mindlin.tsuji_restitution. There is no
              'damping coeff_restitution' in this LAMMPS, and giving e itself is wrong: its
              polynomial maps 0.8 to alpha = 0.113, e = 0.858.
    xgammat = sqrt(4 G*/E*) = sqrt(k_t/k_n) (tangential/normal damping ratio of YADE's
              betas = betan: c_s/c_n = sqrt(k_s/k_n) with k_n = 2E* a_c, k_s = 8G* a_c)
    mu      = contact.pair_friction, e = contact.pair_restitution
    (yadelib.laws.hertz_mindlin: ContactParameters, tsuji_input_restitution)

  pair "hertz_history" (the seed's eq. 3.2-3.3 as written, LAMMPS' classic style):
    pair_style gran/hertz/history kn kt gamma_n gamma_t mu 1  (and fix wall/gran hertz/history)
      F = sqrt(R_e delta) [(kn delta - m* gamma_n v_n) n - (kt s_t + m* gamma_t v_t)]
    kn = 4/3 E*, kt = 8 G* (as above; beta_Kn, beta_Kt of eq. 3.2-3.3), one global set, so
    the powder must be of one material (else ConfigError); the walls get their own set.
    gamma_n [1/(m s)]: this damping scales as m* sqrt(delta), so e depends on size and speed:
      x'' = -x^1.5 - b x^0.5 x',  b = gamma_n sqrt(R_e X) X / v,  X = (m* v^2 / (kn sqrt R_e))^(2/5);
      gamma_n is set so that e = the scene's restitution for two mean particles (wall: one
      mean particle on the plane) at contact.reference_speed. No limit_damping (the classic
      style as the seed used it; the force may turn attractive at the end of a contact, as in
      the ODE).
    gamma_t = xgammat gamma_n (same ratio as above).

Insertion (seed Fig. 3.3): the groups of ``insertion.group_size`` are dropped into the block
[0, Lx] x [0, Ly] x [z_bottom, z_top] (walled: inset by r_max from the side walls), one
group every ``insertion.interval`` (``"auto"``: when every particle of the previous group is
entirely below z_bottom).  ``fix pour`` details that matter:

* Its count per insertion is int(vol_fraction V / V_particle) with V = dx max(dy, 1) dz: it
  clamps dy to >= 1 (for quasi-2d runs), which in SI makes V absurdly large and makes it try
  to insert everything at once.  We give each fix ``vol`` = (n + 1/2) V_particle / V with that
  same clamped V, so the count per insertion is exactly that fix's n (checked in the log).
* A fix with particles left re-inserts on every new ``run``; each of ours inserts its whole
  count on its first step and is removed right after (``unfix``), so later runs insert nothing.
* It places centres at heights h = z_top - u^2 (z_top - z_bottom), u uniform: the density
  diverges at the top (a third of a group lands in the top tenth), so a whole group put in
  at once cannot find room there.  We cut the volume into ceil(dz / d_max) horizontal slabs
  with one fix each and equal shares of the group: heights are then uniform over the volume
  as in YADE, up to that lean within each slab.  x, y are random; on overlap with any
  particle in or near the slab it re-draws x, y only, at the same height
  (``insertion.max_attempts`` per particle), so in a crowded group a particle whose height is
  blocked is not placed however many attempts it has (tests/scenes/small.toml lost 2 of 150
  that way).  Such particles get rounds of new heights: each round, one fix pour per size
  class still short, over the whole volume, for one step (``_retry_lines``), at most
  ``insertion.max_attempts`` rounds; a group still short after them stops the run with an error.
* It gives v_z = -sqrt(v0^2 + 2 g (top - h)) (v0 from ``vel``, top = the slab's): the speed
  of a fall from the top of its region.  ``insertion.velocity_rule = "constant"`` (default) sets
  the new particles' velocity to ``insertion.velocity`` (Table 3.1: 0) after that first step, as
  YADE inserts them; ``"pour"`` keeps fix pour's fall speed (the seed's LAMMPS practice; YADE
  gives the same, ``insertion.insertion_speeds``), with each slab's v0 set so that it is the
  speed of a fall from z_top starting at ``insertion.velocity``.
  The one step each particle moves with the pour speed is <= sqrt(2 g dz) dt (~4e-8 m here).
* ``atom_modify map array`` crashes with fix pour; we never set it.

Settling (the rule of ``Stopping``): after the last group has left the insertion volume (so
that particles put at rest in the air do not count as settled), ``fix halt`` checks
KE* = (KE_trans + KE_rot) / (N m_mean g d_mean) every ``check_interval`` and ends the run below
``ke_threshold`` at ``quiet_checks`` successive checks (the rule of ``yadelib.deposition``);
``max_time`` of simulated time, or ``max_settle_time`` after the last insertion, ends it as
"not settled".  A sub-rectangle ``insertion.x_min`` ... ``y_max`` is the fix pour region, inset
by r_max as in a walled box.

Differences from the YADE side that remain (granular_tsuji): the floor is a true plane here
(R_e = R, m* = m; YADE's Box contact uses a smaller effective radius, slightly softer);
LAMMPS applies Coulomb's limit to spring + dashpot and keeps tangential damping while
sliding (YADE limits the spring only and drops the dashpot while sliding); within each slab
fix pour's heights lean to the slab top (mean +dz_slab/6 above uniform, dz_slab <= d_max);
fix halt checks only every check_interval, so "auto" intervals and the settling time are
resolved to one check_interval.

Output: ``write_dump`` of id type x y z radius v omega with ``format float %.17g`` (exact
doubles; the default precision hides micrometre overlaps), read into a :class:`Bed`
(engine "lammps"); contacts from that geometry (overlap > 0), normal forces their elastic
Hertz part kn sqrt(R_e) delta^1.5 (the damping part vanishes in a settled bed).
"""
from __future__ import annotations

import functools
import math
import os
import re
import shutil
import subprocess
import time
from dataclasses import dataclass, field

import numpy as np

from . import contact, fidelity, laws, psd, ranks
from .bed import FLOOR, X_HIGH, X_LOW, Y_HIGH, Y_LOW, Bed, bed_from_scene_box, sphere_kinetic_energy
from .config import NAME_RULE, VELOCITY_RULES, ConfigError, Scene, check_name
from .fileio import atomic_write
from .geometry import periods, sphere_contacts
from .insertion import region_inset, target_particle_count
from .provenance import build as build_provenance
from .threads import for_scene as threads_for_scene

LMP = os.environ.get("YADELIB_LMP", "lmp")


def pair_forms() -> tuple:
    """The LAMMPS forms (``pair`` values) of the registered contact laws (``ContactLaw.lammps_forms``)."""
    return tuple(dict.fromkeys(form for name in laws.names() for form in laws.get(name).lammps_forms))


PAIRS = pair_forms()  # those of the shipped laws (the command line's choices)
INSERTION_VELOCITIES = VELOCITY_RULES
"""The scene's ``insertion.velocity_rule`` values; ``deposit``/``lammps_setup``'s
``insertion_velocity`` sets that field of the scene (None: the scene's own)."""
INPUT_NAME, LOG_NAME, SCREEN_NAME, DUMP_NAME = "in.deposit", "log.lammps", "screen.txt", "bed.dump"
SEED_MAX = 900_000_000  # LAMMPS' Park-Miller generator wants 0 < seed < 2^31 - 1


class LammpsError(RuntimeError):
    """LAMMPS failed or did not do what the input asked; the message quotes LAMMPS."""


# --------------------------------------------------------------------------- parameters


def contact_parameters(scene: Scene, mat_i: str, mat_j: str = None, pair: str = "granular_tsuji",
                       speed: float = None, wall: str = None, wall_radius: float = 0.0):
    """The LAMMPS parameters of materials ``mat_i``-``mat_j`` (``mat_j=None``: a particle of
    ``mat_i`` against the wall, whose material is ``box.wall_material``) in the LAMMPS form
    ``pair`` of the scene's law (``ContactLaw.lammps_parameters``).  ``wall``: the YADE wall body
    ("box", "facet") whose contact the wall's numbers express (None: a plane, R* = R);
    ``wall_radius`` [m]: the radius of the LAMMPS wall's curved face (a roller's ``region
    cylinder``, corrected at the mean radius: ``contact.lammps_wall_curvature_factor``; 0: flat)."""
    return laws.of(scene).lammps_parameters(scene, mat_i, mat_j, pair, speed, wall=wall, wall_radius=wall_radius)


@dataclass(frozen=True)
class PourFix:
    """One fix pour: ``count`` spheres of ``diameter`` [m] and ``material`` (atom ``type``) into
    the horizontal slab number ``slab`` of the insertion volume."""

    material: str
    type: int
    diameter: float
    density: float
    count: int
    seed: int
    slab: int = 0


@dataclass
class LammpsSetup:
    """Everything the input script needs, derived from the scene (see the module docstring)."""

    scene: Scene
    pair: str
    insertion_velocity: str
    dt: float
    skin: float
    n_particles: int
    groups: list                      # list of lists of PourFix
    n_interval: int                   # steps between groups (0: "auto")
    n_check: int
    n_max: int
    ke_scale: float
    pair_coeffs: dict                 # (type_i, type_j) -> the law's parameters (lammps_parameters)
    wall_coeffs: dict                 # type -> the law's parameters against the floor (YADE's box)
    tool_coeffs: dict                 # type -> ... against the recoater's tool (YADE's facets; a roller's
                                      #   cylinder corrected for LAMMPS' curvature at the mean radius)
    facet_coeffs: dict                # type -> ... against a flat wall YADE builds of facets (a column's wall)
    insertion_box: tuple              # (x0, x1, y0, y1, z0, z1)
    n_slabs: int = 1                  # horizontal slabs of the insertion volume, one fix pour each
    n_settle: int = 0                 # steps from the last insertion to the settling cap (0: none)
    processors: tuple = (1, 1, 1)     # LAMMPS' processor grid of checks.ranks (yadelib.ranks.processor_grid)
    materials_in_powder: list = field(default_factory=list)

    @property
    def material_names(self):
        return self.scene.material_names


def _derived_seed(scene_seed: int, *keys) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(scene_seed), *keys]))


def lammps_setup(scene: Scene, pair: str = "granular_tsuji", insertion_velocity: str = None, *,
                 spreading: bool = False) -> LammpsSetup:
    """Check that LAMMPS can express ``scene`` and derive all its numbers.  Raises
    :class:`ConfigError` (naming the scene field) or ``ValueError`` (argument) before anything runs.
    ``insertion_velocity`` (``INSERTION_VELOCITIES``) sets the scene's ``insertion.velocity_rule``
    (None: leave it).  ``spreading``: the scene's recoater is run by ``yadelib.lammps_spread``, which
    adds the tool to this deposition's input (without it a scene with a recoater is refused)."""
    if pair not in pair_forms():
        raise ValueError(f"pair must be one of {', '.join(pair_forms())}, got {pair!r}")
    if insertion_velocity is not None and insertion_velocity not in INSERTION_VELOCITIES:
        raise ValueError(f"insertion_velocity must be one of {', '.join(INSERTION_VELOCITIES)}, got {insertion_velocity!r}")
    if insertion_velocity is not None and insertion_velocity != scene.insertion.velocity_rule:
        scene = scene.with_overrides({"insertion.velocity_rule": insertion_velocity})
    ins, box = scene.insertion, scene.box
    law = laws.of(scene)
    if pair not in law.lammps_forms:
        runs = [n for n in laws.names() if pair in laws.get(n).lammps_forms]
        raise ConfigError("contact.law", scene.contact.law,
                          f"LAMMPS form {pair!r} runs contact.law = {', '.join(repr(n) for n in runs)}"
                          + (f"; this law runs as {', '.join(law.lammps_forms)}" if law.lammps_forms
                             else "; this law has no LAMMPS form"))
    if scene.recoater is not None and not spreading:
        raise ConfigError("recoater", scene.recoater.kind, "is spread by experiments/lammps_spread.py (yadelib.lammps_spread), "
                                                           "not deposited")
    if ins.follow_surface:
        raise ConfigError("insertion.follow_surface", True,
                          "must be false for LAMMPS: fix pour's volume is fixed (its 'rate' moves it at a "
                          "constant speed, it cannot follow the bed surface)")
    for i, c in enumerate(scene.powder.components):
        if c.size_distribution.kind != "discrete":
            raise ConfigError(f"powder.components[{i}].size_distribution.kind", c.size_distribution.kind,
                              "must be 'discrete' for LAMMPS (fix pour inserts size classes); "
                              "give the PSD as a table of diameters and fractions")
    powder_materials = sorted({c.material for c in scene.powder.components})
    for problem in law.lammps_check(scene, pair):
        raise ConfigError(*problem)
    ranks.check_ranks(scene, "lammps")
    ranks.check_mpi_available(scene, "lammps")

    dt = laws.scene_time_step(scene)
    d_min, d_max = psd.powder_diameter_bounds(scene.powder)
    r_min, r_max = d_min / 2, d_max / 2
    n_total = target_particle_count(scene)
    n_max = int(math.ceil(scene.stopping.max_time / dt))
    n_check = max(1, int(round(scene.stopping.check_interval / dt)))
    n_interval = 0 if ins.interval == "auto" else max(1, int(round(ins.interval / dt)))
    n_groups = -(-n_total // ins.group_size)
    if n_interval and (n_groups - 1) * n_interval >= n_max:
        raise ConfigError("stopping.max_time", scene.stopping.max_time,
                          f"must exceed the insertion time ({n_groups - 1} intervals of {ins.interval} s)")

    rng = _derived_seed(scene.seed, 6)
    diameters, comp = psd.powder_particles(scene.powder, n_total, rng)
    d_max = 2.0 * r_max
    n_slabs = max(1, int(math.ceil((ins.z_top - ins.z_bottom) / d_max - 1e-9)))
    groups = []
    for g in range(n_groups):
        lo, hi = g * ins.group_size, min(n_total, (g + 1) * ins.group_size)
        # the group's particles (already in random order) go to the slabs in equal shares
        slab = (np.arange(hi - lo) * n_slabs) // (hi - lo)
        keys = sorted({(int(m), int(k), float(d)) for m, k, d in zip(slab, comp[lo:hi], diameters[lo:hi])},
                      key=lambda t: (t[0], -t[2], t[1]))
        fixes = []
        for m, k, d in keys:
            mat = scene.powder.components[k].material
            count = int(np.sum((slab == m) & (comp[lo:hi] == k) & (diameters[lo:hi] == d)))
            fixes.append(PourFix(material=mat, type=scene.material_index(mat) + 1, diameter=d,
                                 density=scene.materials[mat].density, count=count,
                                 seed=int(rng.integers(1, SEED_MAX)), slab=m))
        groups.append(fixes)

    names = scene.material_names
    pair_coeffs = {(i + 1, j + 1): contact_parameters(scene, a, names[j], pair)
                   for i, a in enumerate(names) for j in range(i, len(names))}
    # the walls express YADE's contacts with its wall bodies (contact.YADE_WALL_RADII): the floor and a
    # walled box's sides are boxes there, a recoater's tool and a dosing column's walls facets.  A
    # roller's LAMMPS cylinder takes R 2Rc / (R + 2Rc) for R where YADE's flat facets take R: its
    # numbers are corrected at the mean radius (contact.lammps_wall_curvature_factor); the column's
    # walls and a blade are flat blocks and keep the flat facet's numbers
    wall_coeffs = {scene.material_index(n) + 1: contact_parameters(scene, n, None, pair, wall="box")
                   for n in powder_materials}
    facet_coeffs = {scene.material_index(n) + 1: contact_parameters(scene, n, None, pair, wall="facet")
                    for n in powder_materials}
    tool_coeffs = facet_coeffs
    if scene.recoater is not None and scene.recoater.kind == "roller":
        tool_coeffs = {scene.material_index(n) + 1: contact_parameters(scene, n, None, pair, wall="facet",
                                                                       wall_radius=scene.recoater.radius)
                       for n in powder_materials}

    # fix pour keeps centres inside its region: inset it by r_max where spheres must stay inside
    # (walled box, sub-rectangle), as YADE keeps each sphere one radius inside
    x0, x1, y0, y1 = ins.lateral_bounds(box)
    ix, iy = (r_max if flag else 0.0 for flag in region_inset(scene))
    insertion_box = (x0 + ix, x1 - ix, y0 + iy, y1 - iy, ins.z_bottom, ins.z_top)
    settle_cap = scene.stopping.max_settle_time
    if spreading and scene.supply.max_settle_time > 0:  # the supply's release cap (below stopping's: config)
        settle_cap = scene.supply.max_settle_time
    n_settle = max(1, int(round(settle_cap / dt))) if settle_cap > 0 else 0
    grid = ranks.processor_grid(scene.checks.ranks, box.length_x, box.length_y, d_max)
    return LammpsSetup(scene=scene, pair=pair, insertion_velocity=ins.velocity_rule, dt=dt, n_settle=n_settle,
                       processors=grid,
                       skin=contact.verlet_distance(scene), n_particles=n_total, groups=groups, n_interval=n_interval,
                       n_check=n_check, n_max=n_max, ke_scale=contact.ke_star_scale(scene),
                       pair_coeffs=pair_coeffs, wall_coeffs=wall_coeffs, tool_coeffs=tool_coeffs,
                       facet_coeffs=facet_coeffs,
                       insertion_box=insertion_box,
                       n_slabs=n_slabs, materials_in_powder=powder_materials)


# --------------------------------------------------------------------------- the input script


def _g(x) -> str:
    """Every number of the input script: a finite float or int, written exactly (``%.17g``)."""
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) or not math.isfinite(x):
        raise ValueError(f"the LAMMPS input takes finite numbers only, got {x!r}")
    return f"{float(x):.17g}" if not isinstance(x, (int, np.integer)) else str(int(x))


# LAMMPS reads '$' as a variable, '#' as a comment, quotes and '&' (continuation) as syntax and a
# newline as a new command, which may be 'shell'.  Scene text is validated when the scene is
# loaded (yadelib.config.NAME_PATTERN); the script builder refuses unsafe text once more, so a
# Scene made without load_scene cannot put a command into the input either.
_SCRIPT_UNSAFE = re.compile(r"[\n\r&$#\"'\\]")


def _text(what: str, value) -> str:
    """``value`` (scene field ``what``) as text of the input script, or ConfigError."""
    if not isinstance(value, str) or _SCRIPT_UNSAFE.search(value):
        raise ConfigError(what, value, f"cannot go into the LAMMPS input: {NAME_RULE}")
    return check_name(what, value)


def slab_bounds(setup: LammpsSetup, m: int) -> tuple:
    """(z_lo, z_hi) [m] of slab ``m`` of the insertion volume."""
    z0, z1 = setup.insertion_box[4:]
    h = (z1 - z0) / setup.n_slabs
    return z0 + m * h, (z1 if m == setup.n_slabs - 1 else z0 + (m + 1) * h)


def pour_volume(setup: LammpsSetup) -> float:
    """A slab's volume as fix pour computes it: dx max(dy, 1) dz [m^3] (its quasi-2d clamp)."""
    x0, x1, y0, y1, z0, z1 = setup.insertion_box
    return (x1 - x0) * max(y1 - y0, 1.0) * (z1 - z0) / setup.n_slabs


def pour_volume_fraction(count: int, diameter: float, volume: float) -> float:
    """``vol`` for fix pour so that int(vol V / V_particle) = count."""
    return (count + 0.5) * (math.pi / 6.0 * diameter ** 3) / volume


def _retry_lines(setup: LammpsSetup, g: int, fixes: list, expected: int, wanted: dict, volume: float,
                 vz: float) -> list:
    """Input lines that place what the slabs' fixes of group ``g`` could not.

    fix pour draws a particle's height once and retries only x, y at that height, so in a
    crowded group a particle whose height is blocked fails however many attempts it has.  Each
    round gives every size class still short (counted by atom type and mass) a new fix pour
    over the whole insertion volume for one step: new heights, ``insertion.max_attempts`` each.
    At most ``insertion.max_attempts`` rounds: a particle gets that many heights, each with that
    many positions (YADE gives a particle ``max_attempts`` positions in the whole volume and
    defers it to the next group if none is free); what is still short after them is left to
    YADELIB_SHORT_INSERTION.  With rule "constant" the group is put at ``insertion.velocity`` before
    the rounds, so that it does not fall at fix pour's speed while they run (one step each)."""
    ins, s = setup.scene.insertion, setup.scene
    vel = f" vel 0 0 0 0 {_g(vz)}" if vz != 0.0 else ""
    tag = _g(g + 1)
    out = [f"# particles fix pour could not place at their drawn height: new heights, round after round",
           f"variable        round{tag} loop {_g(ins.max_attempts)}",
           f"label           retry{tag}",
           f"if \"$(count(all)) >= {_g(expected)}\" then \"jump SELF placed{tag}\""]
    if setup.insertion_velocity == "constant":
        out[1:1] = [f"group           new id > {_g(expected - sum(f.count for f in fixes))}",
                    f"velocity        new set 0 0 {_g(ins.velocity)} units box",
                    "group           new delete"]
    classes = sorted({(f.type, f.diameter, f.density) for f in fixes}, key=lambda c: (c[0], -c[1]))
    for k, (t, d, rho) in enumerate(classes):
        mass = 4.0 / 3.0 * math.pi * (d / 2.0) ** 3 * rho  # LAMMPS' rmass of a sphere of that class
        seed = int(np.random.SeedSequence([int(s.seed), 7, g, k]).generate_state(1)[0]) % (SEED_MAX - 10 ** 8) + 1
        out += [f"variable        cls atom \"type=={_g(t)} && abs(mass-{_g(mass)})<{_g(1e-9 * mass)}\"",
                "group           cls variable cls",
                f"variable        short equal $({_g(wanted[(t, d)])}-count(cls))",
                "group           cls delete",
                f"if \"${{short}} > 0\" then \"fix retry m{_g(t)} pour ${{short}} {_g(t)} $({_g(seed)}+step) region ins "
                f"diam one {_g(d)} dens {_g(rho)} {_g(rho)} vol $((v_short+0.5)*{_g(math.pi / 6.0 * d ** 3)}/{_g(volume)}) "
                f"{_g(ins.max_attempts)}{vel}\" \"run 1 post no\" \"unfix retry\""]
    out += [f"next            round{tag}",
            f"jump            SELF retry{tag}",
            f"label           placed{tag}"]
    return out


def settle_lines(setup: LammpsSetup, end: str, loop: str, finish: str, threshold: float = None) -> list:
    """Input lines that run until KE* < ``threshold`` (None: ``stopping.ke_threshold``) at
    ``stopping.quiet_checks`` successive checks (the rule of yadelib.deposition) or step ``end``,
    then jump to label ``finish``; ``loop`` names the loop's label (labels are unique in a script)."""
    q = setup.scene.stopping.quiet_checks
    thr = _g(setup.scene.stopping.ke_threshold if threshold is None else threshold)
    out = [f"label           {loop}",
           f"fix             settle all halt {_g(setup.n_check)} v_ke_star < {thr} error continue",
           f"if \"$(step) < {end}\" then \"run {end} upto post no\"",
           "unfix           settle",
           f"if \"$(step) >= {end}\" then \"jump SELF {finish}\""]
    for k in range(2, q):
        out += [f"run             {_g(setup.n_check)} post no    # check {_g(k)}, one check interval later",
                f"if \"$(v_ke_star) >= {thr}\" then \"jump SELF {loop}\""]
    if q >= 2:
        out += [f"run             {_g(setup.n_check)} post no    # the {'second' if q == 2 else 'last'} check, "
                "one check interval later",
                f"if \"$(v_ke_star) < {thr}\" then \"jump SELF {finish}\"",
                f"jump            SELF {loop}"]
    return out


def dump_line(name: str) -> str:
    """The write_dump line of a bed (exact doubles, the columns ``read_dump`` and ``read_run`` take)."""
    return (f"write_dump      all custom {name} id type x y z radius vx vy vz omegax omegay omegaz "
            "modify format float %.17g")


def input_script(setup: LammpsSetup, extra_walls: list = (), after_insertion: list = (),
                 after_settling: list = None, settle_threshold: float = None) -> str:
    """The LAMMPS input of a deposition (``in.deposit``).  ``extra_walls``: lines added after the
    floor's (more walls, e.g. a tool); ``after_insertion``: lines run once every group is in (and
    its count checked); ``after_settling``: lines that replace the final dump
    (they must end with the bed's dump and the ``YADELIB_END`` marker); ``settle_threshold``: the
    settling's KE* threshold (None: ``stopping.ke_threshold``; a supply's release threshold)."""
    s = setup.scene
    box, ins = s.box, s.insertion
    names = [_text("materials", n) for n in setup.material_names]
    periodic = box.kind == "periodic"
    L = []
    add = L.append
    add(f"# yadelib.lammps: deposition of scene {_text('name', s.name)} (identity {s.identity()}), seed {_g(s.seed)}")
    add(f"# pair {_text('pair', setup.pair)}, insertion velocity {_text('insertion_velocity', setup.insertion_velocity)}; "
        "see yadelib/lammps.py for every number")
    add("units           si")
    add("atom_style      sphere")
    add("dimension       3")
    add(f"boundary        {'p p f' if periodic else 'f f f'}")
    add("comm_modify     vel yes")
    if setup.processors != (1, 1, 1):
        add(f"processors      {' '.join(_g(p) for p in setup.processors)}    # checks.ranks = {_g(s.checks.ranks)}: "
            "lateral sub-domains, the bed lies on its floor (yadelib.ranks.processor_grid)")
    add(f"region          box block 0 {_g(box.length_x)} 0 {_g(box.length_y)} 0 {_g(box.height)} units box")
    add(f"create_box      {_g(len(names))} box")
    for k, n in enumerate(names):
        add(f"group           m{_g(k + 1)} type {_g(k + 1)}    # material {n}")
    law = laws.of(s)
    law_name = _text("contact.law", s.contact.law)
    add(f"# contact law {law_name} as {_text('pair', setup.pair)}: mu = min, e = min of the pair "
        f"(yadelib/laws/{law_name}.py)")
    for command, args, comment in law.lammps_pair_commands(setup.pair, setup):
        add(f"{command:<15} {args}" + (f"    # {comment}" if comment else ""))
    add(f"neighbor        {_g(setup.skin)} bin    # contact.verlet_distance, as YADE's verletDist")
    add("neigh_modify    delay 0 every 1 check yes")
    add(f"timestep        {_g(setup.dt)}    # laws.scene_time_step ({_text('time_step.rule', s.time_step.rule)}, "
        f"fraction {_g(s.time_step.fraction)})")
    add(f"fix             gravity all gravity {_g(s.gravity)} vector 0 0 -1")
    add("fix             integrate all nve/sphere")
    add("# walls: their numbers express YADE's contact with a box (R* = R/2, rolling cap mu_r/2 R |F_n|; "
        "yadelib/contact.py YADE_WALL_RADII), LAMMPS' plane having R* = R")
    walls = [("floor", "zplane 0 NULL")]
    if not periodic:
        walls += [("xwalls", f"xplane 0 {_g(box.length_x)}"), ("ywalls", f"yplane 0 {_g(box.length_y)}")]
    for t, c in setup.wall_coeffs.items():
        for wname, geom in walls:
            add(f"fix             {wname}{_g(t)} m{_g(t)} wall/gran {law.lammps_wall_args(setup.pair, c)} {geom}")
    L += list(extra_walls)
    x0, x1, y0, y1, z0, z1 = setup.insertion_box
    add(f"# insertion volume [{_g(z0)}, {_g(z1)}] m in {setup.n_slabs} slabs (equal shares of each group: "
        "uniform heights, not fix pour's top-heavy h = z_top - u^2 dz)")
    for m in range(setup.n_slabs):
        lo, hi = slab_bounds(setup, m)
        add(f"region          slab{_g(m + 1)} block {_g(x0)} {_g(x1)} {_g(y0)} {_g(y1)} {_g(lo)} {_g(hi)} units box")
    add(f"region          ins block {_g(x0)} {_g(x1)} {_g(y0)} {_g(y1)} {_g(z0)} {_g(z1)} units box    "
        "# retries of particles a slab's fix could not place")
    add("compute         ke_t all ke")
    add("compute         ke_r all erotate/sphere")
    add(f"variable        ke_star equal (c_ke_t+c_ke_r)/((count(all)+1.0e-300)*{_g(setup.ke_scale)})    # m_mean g d_mean")
    add("compute         radius all property/atom radius")
    add("variable        top_new atom (z+c_radius)*(id>0)")
    add("compute         top_new all reduce max v_top_new")
    add("variable        top_new_max equal c_top_new")
    add("thermo_style    custom step time atoms v_ke_star c_ke_t c_ke_r")
    add("thermo_modify   norm no lost error flush yes")
    add(f"thermo          {_g(setup.n_check)}")
    volume = pour_volume(setup)
    volume_all = volume * setup.n_slabs  # the whole insertion volume as fix pour counts it
    vz = ins.velocity if setup.insertion_velocity == "pour" else 0.0
    inserted = 0
    placed_before = {}  # (type, diameter) -> particles of that class asked for up to this group
    end = _g(setup.n_max)  # the last step: max_time, then (with max_settle_time) ${n_end}
    for g, fixes in enumerate(setup.groups):
        n_group = sum(f.count for f in fixes)
        add(f"# ---- group {_g(g + 1)} of {_g(len(setup.groups))}: {_g(n_group)} particles")
        for k, f in enumerate(fixes):
            vol = pour_volume_fraction(f.count, f.diameter, volume)
            # fall speed from z_top at the slab's top, so that fix pour's v = -sqrt(vz^2 + 2 g (top - h))
            # is that of a fall from z_top (rule pour; rule constant resets it after the first step)
            vel = ""
            if setup.insertion_velocity == "pour":
                v_top = -math.sqrt(vz ** 2 + 2.0 * s.gravity * (z1 - slab_bounds(setup, f.slab)[1]))
                vel = f" vel 0 0 0 0 {_g(v_top)}" if v_top != 0.0 else ""
            add(f"fix             pour{_g(k + 1)} m{_g(f.type)} pour {_g(f.count)} {_g(f.type)} {_g(f.seed)} region slab{_g(f.slab + 1)} "
                f"diam one {_g(f.diameter)} dens {_g(f.density)} {_g(f.density)} "
                f"vol {_g(vol)} {_g(ins.max_attempts)}{vel}")
        add("run             1 post no")
        for k in range(len(fixes)):
            add(f"unfix           pour{_g(k + 1)}")
        expected = inserted + n_group
        for f in fixes:
            placed_before[(f.type, f.diameter)] = placed_before.get((f.type, f.diameter), 0) + f.count
        L += _retry_lines(setup, g, fixes, expected, placed_before, volume_all, vz)
        add(f"if \"$(count(all)) < {_g(expected)}\" then \"print 'YADELIB_SHORT_INSERTION group={_g(g + 1)} "
            f"atoms=$(count(all)) expected={_g(expected)}'\" \"jump SELF finish\"")
        add(f"print           \"YADELIB_INSERTED group={_g(g + 1)} step=$(step) atoms=$(count(all))\"")
        if setup.insertion_velocity == "constant":
            add(f"group           new id > {_g(inserted)}")
            add(f"velocity        new set 0 0 {_g(ins.velocity)} units box    # insertion.velocity, as YADE")
            add("group           new delete")
        add(f"variable        top_new atom (z+c_radius)*(id>{_g(inserted)})    # top of group {_g(g + 1)}'s spheres")
        inserted = expected
        last = g == len(setup.groups) - 1
        if last:
            L += list(after_insertion)
        if last and setup.n_settle:
            add(f"variable        n_end equal {end}    # stopping.max_time, or max_settle_time after this insertion")
            add(f"if \"$(step+{_g(setup.n_settle)}) < {end}\" then \"variable n_end equal $(step+{_g(setup.n_settle)})\"")
            end = "${n_end}"
        if setup.n_interval and not last:
            nxt = (g + 1) * setup.n_interval
            add(f"if \"$(step) < {_g(nxt)}\" then \"run {_g(nxt)} upto post no\"")
        else:
            why = "the last group leaves the insertion volume" if last else "auto interval"
            add(f"fix             wait all halt {_g(setup.n_check)} v_top_new_max < {_g(ins.z_bottom)} error continue    # {why}")
            add(f"if \"$(step) < {end}\" then \"run {end} upto post no\"")
            add("unfix           wait")
        add(f"if \"$(step) >= {end}\" then \"jump SELF finish\"")
    q = s.stopping.quiet_checks
    add(f"# ---- settling: KE* < ke_threshold at {'two' if q == 2 else _g(q)} successive checks (as yadelib.deposition), "
        "until max_time")
    L += settle_lines(setup, end, "settle_loop", "finish", settle_threshold)
    add("label           finish")
    if after_settling is not None:
        L += list(after_settling)
    else:
        add(dump_line(DUMP_NAME))
        add("print           \"YADELIB_END step=$(step) atoms=$(count(all))\"")
    return "\n".join(L) + "\n"


# --------------------------------------------------------------------------- running LAMMPS


@functools.lru_cache(maxsize=1)
def lammps_version() -> str:
    """LAMMPS' version line, e.g. '29 Sep 2021 - Update 2'."""
    exe = shutil.which(LMP)
    if exe is None:
        raise LammpsError(f"LAMMPS executable '{LMP}' not found on PATH (Debian package 'lammps'; tools/setup.sh)")
    out = subprocess.run([exe, "-h"], capture_output=True, text=True, timeout=60).stdout
    m = re.search(r"Simulator - (.+)$", out, re.M)
    return m.group(1).strip() if m else "unknown"


def lammps_errors(text: str) -> list:
    """The ERROR lines of LAMMPS output, each with the 'Last command' that followed it."""
    lines = text.splitlines()
    out = []
    for i, line in enumerate(lines):
        if line.startswith("ERROR"):
            extra = [lines[k] for k in range(i + 1, min(i + 3, len(lines))) if lines[k].startswith("Last command")]
            out.append(" | ".join([line.strip()] + extra))
    return out


def run_lammps(input_path, folder, timeout=None, threads: int = 1, n_ranks: int = 1) -> dict:
    """Run ``lmp -in input_path`` in ``folder`` (with ``n_ranks`` > 1 under ``mpirun -np n_ranks``,
    ``yadelib.ranks.mpirun_command``); returns {'screen', 'log', 'wall_time_s'}.
    Raises :class:`LammpsError` with LAMMPS' own error message when it fails."""
    exe = shutil.which(LMP)
    if exe is None:
        raise LammpsError(f"LAMMPS executable '{LMP}' not found on PATH (Debian package 'lammps'; tools/setup.sh)")
    folder = os.fspath(folder)
    env = dict(ranks.mpi_environment() if n_ranks > 1 else os.environ, OMP_NUM_THREADS=str(threads))
    launcher = ranks.mpirun_command(n_ranks) if n_ranks > 1 else []
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(launcher + [exe, "-in", os.path.basename(input_path), "-log", LOG_NAME, "-nocite"],
                              cwd=folder, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired as exc:
        raise LammpsError(f"LAMMPS did not finish within {timeout} s in {folder}") from exc
    wall = time.perf_counter() - t0
    screen = proc.stdout + proc.stderr
    atomic_write(os.path.join(folder, SCREEN_NAME), screen)
    log_path = os.path.join(folder, LOG_NAME)
    log = open(log_path).read() if os.path.exists(log_path) else ""
    errors = lammps_errors(screen) or lammps_errors(log)
    if proc.returncode != 0 or errors:
        msg = "; ".join(errors) if errors else (screen.strip().splitlines() or ["(no output)"])[-1]
        raise LammpsError(f"LAMMPS failed (exit {proc.returncode}) in {folder}: {msg}")
    return {"screen": screen, "log": log, "wall_time_s": wall}


def read_dump(path) -> dict:
    """Columns of a one-snapshot ``dump custom`` file, as float arrays by name, sorted by id."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    try:
        at = lines.index("ITEM: NUMBER OF ATOMS")
        n = int(lines[at + 1])
        head = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ATOMS"))
    except (ValueError, StopIteration) as exc:
        raise LammpsError(f"{path} is not a LAMMPS dump file") from exc
    names = lines[head].split()[2:]
    data = np.loadtxt(lines[head + 1: head + 1 + n], ndmin=2) if n else np.zeros((0, len(names)))
    if len(data) != n:
        raise LammpsError(f"{path} has {len(data)} atom rows, its header says {n}")
    cols = {name: data[:, k] for k, name in enumerate(names)}
    order = np.argsort(cols["id"], kind="stable")
    return {k: v[order] for k, v in cols.items()}


def read_thermo(log_text: str) -> dict:
    """Thermo rows of a LAMMPS log as arrays by column name (duplicate steps dropped)."""
    rows, names = {}, None
    for line in log_text.splitlines():
        parts = line.split()
        if parts and parts[0] == "Step":
            names = parts
            continue
        if names is None:
            continue
        if line.startswith("Loop time") or len(parts) != len(names):
            names = None if line.startswith("Loop time") else names
            continue
        try:
            values = [float(p) for p in parts]
        except ValueError:
            continue
        rows[int(values[0])] = dict(zip(names, values))
    steps = sorted(rows)
    if not steps:
        return {}
    keys = rows[steps[0]].keys()
    return {k: np.array([rows[s].get(k, np.nan) for s in steps]) for k in keys}


# --------------------------------------------------------------------------- the bed


def kinetic_energy_star(setup: LammpsSetup, cols: dict) -> float:
    """KE* of dumped particles: (sum 1/2 m v^2 + 1/2 (2/5 m r^2) w^2) / (N m_mean g d_mean)."""
    n = len(cols["id"])
    if n == 0:
        return 0.0
    rho = np.array([setup.scene.materials[setup.material_names[int(t) - 1]].density for t in cols["type"]])
    r = cols["radius"]
    m = 4.0 / 3.0 * np.pi * r ** 3 * rho
    ke = sphere_kinetic_energy(m, r, np.stack([cols["vx"], cols["vy"], cols["vz"]], 1),
                               np.stack([cols["omegax"], cols["omegay"], cols["omegaz"]], 1))
    return float(ke / (n * setup.ke_scale))


def geometric_contacts(bed: Bed, setup: LammpsSetup):
    """(pairs (M, 2), overlaps (M,), elastic normal forces (M,)) of a bed from its geometry:
    sphere pairs with d < r_i + r_j (:func:`yadelib.geometry.sphere_contacts`) and wall
    contacts (floor z < r; side walls of a walled box)."""
    pos, r = bed.positions, bed.radii
    n = bed.n
    if n == 0:
        return np.zeros((0, 2), int), np.zeros(0), np.zeros(0)
    L = bed.box_lengths
    particle_pairs, overlap = sphere_contacts(pos, r, bed.box_low, periods(bed))
    i, j = particle_pairs[:, 0], particle_pairs[:, 1]
    pairs = [particle_pairs]
    overlaps = [overlap]
    types = bed.material_ids
    law = laws.of(setup.scene)
    kn_pair = np.array([law.lammps_normal_stiffness(setup.pair_coeffs[tuple(sorted((int(a) + 1, int(b) + 1)))])
                        for a, b in zip(types[i], types[j])]).reshape(-1)
    r_eff = r[i] * r[j] / (r[i] + r[j])
    forces = [kn_pair * np.sqrt(r_eff) * overlap ** 1.5]
    walls = [(FLOOR, 2, 0.0, 1)]
    if not bed.periodic[0]:
        walls += [(X_LOW, 0, 0.0, 1), (X_HIGH, 0, L[0], -1), (Y_LOW, 1, 0.0, 1), (Y_HIGH, 1, L[1], -1)]
    for code, ax, plane, sign in walls:
        ov = r - sign * (pos[:, ax] - plane)
        k = np.flatnonzero(ov > 0)
        if len(k):
            kn_wall = np.array([law.lammps_normal_stiffness(setup.wall_coeffs[int(t) + 1]) for t in types[k]])
            pairs.append(np.stack([k, np.full(len(k), code)], 1))
            overlaps.append(ov[k])
            forces.append(kn_wall * np.sqrt(r[k]) * ov[k] ** 1.5)
    return (np.concatenate(pairs).astype(int).reshape(-1, 2), np.concatenate(overlaps), np.concatenate(forces))


def pour_counts(log: str) -> tuple:
    """(counts asked, counts planned) of every fix pour of a LAMMPS log: the N of each fully
    substituted 'fix ID GROUP pour N ...' line and the per-insertion count of the 'Particle
    insertion: n every' line that follows it."""
    asked, planned, pending = [], [], None
    for line in log.splitlines():
        m = re.match(r"fix\s+\S+\s+\S+\s+pour\s+(\d+)\s+\d+\s+\d+\s", line)
        if m:
            pending = int(m.group(1))
            continue
        m = re.match(r"Particle insertion: +(\d+) every", line)
        if m:
            asked.append(pending)
            planned.append(int(m.group(1)))
            pending = None
    return asked, planned


def run_segments(log_text: str) -> list:
    """The ``run`` commands of a LAMMPS log, from its "Loop time of T on P procs for S steps
    with A atoms" lines: [{"steps", "atoms", "ranks", "loop_time_s"}].  Particles enter only in
    a one-step run (fix pour inserts during it, thermo_modify lost error forbids losing any),
    so A is the count at every step of its run, and sum(S A) is the particle-steps."""
    return [{"loop_time_s": float(t), "ranks": int(p), "steps": int(n), "atoms": int(a)}
            for t, p, n, a in re.findall(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms",
                                         log_text, re.M)]


def _markers(text: str, name: str) -> list:
    return [dict(kv.split("=") for kv in m.group(1).split()) for m in re.finditer(rf"^{name} (.*)$", text, re.M)]


def deposit(scene: Scene, folder, pair: str = "granular_tsuji", seed: int = None,
            insertion_velocity: str = None, timeout: float = None) -> Bed:
    """Deposit ``scene`` with LAMMPS in ``folder`` (input, log, dump stay there) and return the
    bed (engine "lammps", status "settled" or "not settled").  ``seed`` overrides scene.seed."""
    if seed is not None:
        scene = scene.with_overrides({"seed": int(seed)})
    setup = lammps_setup(scene, pair, insertion_velocity)
    result = run_input(setup, folder, input_script(setup), timeout=timeout)
    return read_run(setup, folder, result)


def run_input(setup: LammpsSetup, folder, script: str, timeout: float = None) -> dict:
    """Write ``script`` as ``folder``/in.deposit and run it (``run_lammps``, the scene's threads and
    ranks); stale dumps and logs are removed first.  Returns run_lammps' dict plus 'cpu_time_s'."""
    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    for stale in os.listdir(folder):
        if stale == LOG_NAME or stale.endswith(".dump"):
            os.remove(os.path.join(folder, stale))
    input_path = os.path.join(folder, INPUT_NAME)
    atomic_write(input_path, script)
    import resource

    children0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = run_lammps(input_path, folder, timeout=timeout, threads=threads_for_scene(setup.scene),
                        n_ranks=setup.scene.checks.ranks)
    children1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    result["cpu_time_s"] = (children1.ru_utime + children1.ru_stime) - (children0.ru_utime + children0.ru_stime)
    return result


def bed_of_dump(setup: LammpsSetup, cols: dict, status: str, provenance=None, history=None) -> Bed:
    """The :class:`Bed` of dumped columns (``read_dump``): wrapped, with its geometric contacts."""
    bed = bed_from_scene_box(setup.scene, np.stack([cols["x"], cols["y"], cols["z"]], 1), cols["radius"],
                             material_ids=cols["type"].astype(int) - 1, particle_ids=cols["id"].astype(int),
                             velocities=np.stack([cols["vx"], cols["vy"], cols["vz"]], 1),
                             angular_velocities=np.stack([cols["omegax"], cols["omegay"], cols["omegaz"]], 1),
                             status=status, engine="lammps", provenance=provenance or {}, history=history or {}).wrapped()
    pairs, overlaps, forces = geometric_contacts(bed, setup)
    return bed.replace(contact_pairs=pairs, contact_overlaps=overlaps, contact_normal_forces=forces)


def read_run(setup: LammpsSetup, folder, result: dict, *, dump: str = DUMP_NAME, n_expected: int = None,
             extra: dict = None) -> Bed:
    """The bed of a finished run of ``input_script(setup, ...)`` in ``folder`` (``result`` from
    ``run_input``): its insertion checked (LammpsError when fix pour placed fewer than asked),
    ``dump`` read, settled when it holds ``n_expected`` particles (default: all inserted) and
    KE* is below the threshold before max_time; ``extra`` is added to the provenance's extra."""
    scene = setup.scene
    folder = os.fspath(folder)
    n_expected = setup.n_particles if n_expected is None else n_expected
    log = result["log"]
    short = _markers(log, "YADELIB_SHORT_INSERTION")
    if short:
        s = short[0]
        raise LammpsError(f"fix pour placed only {s['atoms']} of {s['expected']} particles by group {s['group']} "
                          f"(LAMMPS: {'; '.join(re.findall(r'WARNING: Less insertions.*', log)[:1]) or 'no room'}): "
                          "the insertion volume is too crowded (a round of new heights placed none); raise "
                          "insertion.max_attempts, enlarge the volume or lower insertion.group_size")
    asked, planned = pour_counts(log)
    if asked != planned or asked[: len(setup.groups[0])] != [f.count for f in setup.groups[0]]:
        raise LammpsError(f"fix pour planned {planned} particles per insertion where the input asked {asked}")
    end = _markers(log, "YADELIB_END")
    if not end:
        raise LammpsError(f"LAMMPS ended without writing the bed ({folder}/{LOG_NAME})")
    cols = read_dump(os.path.join(folder, dump))
    steps = int(end[-1]["step"])
    ke_star = kinetic_energy_star(setup, cols)
    n = len(cols["id"])
    settled = n == n_expected and ke_star < scene.stopping.ke_threshold and steps < setup.n_max
    inserted = _markers(log, "YADELIB_INSERTED")
    segments = run_segments(log)
    if sum(seg["steps"] for seg in segments) != steps:
        raise LammpsError(f"the runs of {folder}/{LOG_NAME} add up to {sum(seg['steps'] for seg in segments)} steps, "
                          f"LAMMPS ended at step {steps}")
    omp = re.search(r"using (\d+) OpenMP thread\(s\) per MPI task", log)
    thermo = read_thermo(log)
    history = {}
    if thermo:
        history = {"time": thermo["Time"], "ke_star": thermo["v_ke_star"], "n_inserted": thermo["Atoms"],
                   "step": thermo["Step"]}
    m = re.search(r"Total wall time: (\d+):(\d+):(\d+)", log)
    threshold = scene.stopping.ke_threshold
    q = scene.stopping.quiet_checks
    message = (f"KE* {ke_star:.3g} < {threshold} at {'two' if q == 2 else q} checks" if settled else
               f"stopped at step {steps} of {setup.n_max} with KE* {ke_star:.3g} (threshold {threshold}) and "
               f"{n} of {n_expected} particles")
    provenance = build_provenance(
        engine="lammps", engine_version=lammps_version(), threads=int(omp.group(1)) if omp else 1,
        ranks=max(seg["ranks"] for seg in segments), scene_id=scene.identity(), seed=scene.seed, dt_s=setup.dt,
        steps=steps, simulated_time_s=steps * setup.dt, wall_time_s=result["wall_time_s"],
        cpu_time_s=result["cpu_time_s"],
        particle_steps=sum(seg["steps"] * seg["atoms"] for seg in segments), status_message=message,
        extra={
            "lammps_executable": shutil.which(LMP), "pair": setup.pair, "insertion_velocity": setup.insertion_velocity,
            "lammps_wall_time_s": (int(m.group(1)) * 3600 + int(m.group(2)) * 60 + int(m.group(3))) if m else None,
            "ke_star_final": ke_star, "n_requested": setup.n_particles, "n_groups": len(setup.groups),
            "insertion_steps": [int(mm["step"]) for mm in inserted],
            "run_folder": os.path.abspath(folder), "input": INPUT_NAME, "fidelity": fidelity.record(scene),
            "contact": {f"{i}-{j}": vars(c) for (i, j), c in setup.pair_coeffs.items()}
            | {f"{t}-wall": vars(c) for t, c in setup.wall_coeffs.items()}
            | ({f"{t}-tool": vars(c) for t, c in setup.tool_coeffs.items()} if scene.recoater is not None else {})
            | ({f"{t}-column": vars(c) for t, c in setup.facet_coeffs.items()}
               if scene.recoater is not None and scene.supply.kind == "column" else {}),
            **(extra or {}),
        })
    return bed_of_dump(setup, cols, "settled" if settled else "not settled", provenance, history)
