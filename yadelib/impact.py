"""Two-body normal impacts in YADE and in LAMMPS, set up as the depositions are.

``yade_collision``: two equal spheres (or one sphere and the floor) built with
``yadelib.engine.YadeScene(scene)``, gravity off, stepped until they part; the measured
restitution is the separation speed over the approach speed.  ``lammps_collision``: the same
impact in LAMMPS (``lmp``), with the pair arguments of the scene's law
(``ContactLaw.lammps_pair_commands``) that ``yadelib.lammps.deposit`` writes.
``impact_scene`` makes the one-size scene both take; ``hertz_expectation`` is Hertz theory's
peak overlap and contact time.  Importing this module imports neither engine: YADE is
imported by ``yade_collision`` only, LAMMPS runs as a subprocess.  Used by
``benchmarks/restitution.py``, ``benchmarks/lammps_restitution.py`` and the contact tests.
"""
from __future__ import annotations

import math
import os
import tempfile
import types
from dataclasses import dataclass

import numpy as np

from . import contact, laws
from .fileio import atomic_write
from .lammps import LammpsError, contact_parameters, pair_forms, read_thermo, run_lammps


def impact_scene(base, law, diameter, restitution, speed_max=1.0, time_step=None):
    """``base`` with one particle size [m], the restitution of its (first) material, the law,
    ``contact.reference_speed`` = ``speed_max`` [m/s] (default 1 m/s, the largest speed the
    benchmark and the tests use, so that the time-step rule resolves every impact) and
    ``time_step`` (a [time_step] table;
    default: the law's default rule, as ``yadelib.config`` gives it)."""
    material = base.powder.components[0].material
    if time_step is None:
        time_step = {"rule": laws.get(law).default_time_step_rule}
    return base.with_overrides({
        "powder.components.0.size_distribution": {
            "kind": "discrete", "basis": "number", "diameters": [diameter], "fractions": [1.0]},
        f"materials.{material}.restitution": restitution,
        "contact.law": law,
        "contact.reference_speed": speed_max,
        "time_step": time_step,
    })


@dataclass(frozen=True)
class Impact:
    """One measured impact: ``restitution`` (separation / approach speed), ``peak_overlap`` [m],
    ``contact_time`` [s] (overlap > 0, crossings interpolated linearly), ``steps`` in contact,
    ``dt`` [s]."""

    restitution: float
    peak_overlap: float
    contact_time: float
    steps: int
    dt: float


def _newton():
    from .engine import O

    return next(e for e in O.engines if type(e).__name__ == "NewtonIntegrator")


def yade_collision(scene, target, speed, first_overlap=0.5, approach_steps=2, capture=False) -> Impact:
    """Run one normal impact in YADE (``yadelib.engine.YadeScene(scene)``, gravity off).

    ``target``: "particle" (two spheres, each at speed/2 towards the other, along z) or
    "floor" (one sphere falling onto the floor at ``speed``).  ``first_overlap`` in (0, 1]:
    the overlap at the first step in contact, in units of speed x dt.  ``capture``: an
    adhesive pair may stick; it is followed for 200 Hertz contact times and, still touching,
    returned with restitution 0 (otherwise not parting within 5 is an error)."""
    from .engine import O, YadeScene

    if not 0.0 < first_overlap <= 1.0:
        raise ValueError(f"first_overlap must be in (0, 1], got {first_overlap}")
    ys = YadeScene(scene)
    _newton().gravity = (0.0, 0.0, 0.0)
    comp = scene.powder.components[0]
    d = comp.size_distribution.diameters[0]
    R = d / 2
    dt = O.dt
    gap0 = (approach_steps + 1 - first_overlap) * speed * dt
    x, y = scene.box.length_x / 2, scene.box.length_y / 2
    if target == "floor":
        (a,) = ys.add_spheres([(x, y, R + gap0)], [R], [comp.material])
        O.bodies[a].state.vel = (0.0, 0.0, -speed)

        def gap_and_speed():
            s = O.bodies[a].state
            return s.pos[2] - R, s.vel[2]
    elif target == "particle":
        z = scene.box.height / 2
        a, b = ys.add_spheres([(x, y, z), (x, y, z + d + gap0)], [R, R], [comp.material] * 2)
        O.bodies[a].state.vel = (0.0, 0.0, speed / 2)
        O.bodies[b].state.vel = (0.0, 0.0, -speed / 2)

        def gap_and_speed():
            sa, sb = O.bodies[a].state, O.bodies[b].state
            return sb.pos[2] - sa.pos[2] - d, sb.vel[2] - sa.vel[2]
    else:
        raise ValueError(f"target must be 'particle' or 'floor', got {target!r}")

    times, gaps = [O.time], [gap_and_speed()[0]]
    mat = scene.materials[comp.material]
    E_eff = contact.effective_modulus(mat.youngs_modulus, mat.poisson_ratio, mat.youngs_modulus, mat.poisson_ratio)
    law = laws.of(scene)
    longest = max(contact.hertz_contact_time(contact.sphere_mass(R, mat.density), R / 2, E_eff, speed),
                  law.contact_time(scene) if law.has_contact_time else 0.0)
    max_steps = approach_steps + 10 + int((200 if capture else 5) * longest / dt)
    for _ in range(max_steps):
        O.step()
        g, w = gap_and_speed()
        times.append(O.time)
        gaps.append(g)
        if g > 0 and w > 0 and min(gaps) < 0:
            break
    else:
        if capture and gaps[-1] < 0:
            return Impact(restitution=0.0, peak_overlap=float(-min(gaps)), contact_time=math.inf,
                          steps=int(np.sum(np.array(gaps) < 0)), dt=dt)
        raise RuntimeError(f"the impact did not end within {max_steps} steps (target {target}, v {speed})")
    t, g = np.array(times), np.array(gaps)
    inside = np.flatnonzero(g < 0)
    i0, i1 = inside[0], inside[-1]
    t_in = t[i0 - 1] + (t[i0] - t[i0 - 1]) * g[i0 - 1] / (g[i0 - 1] - g[i0])
    t_out = t[i1] + (t[i1 + 1] - t[i1]) * g[i1] / (g[i1] - g[i1 + 1])
    k = int(np.argmin(g))
    peak = -g[k]
    if 0 < k < len(g) - 1:  # parabola through the three samples around the deepest one
        gm, g0_, gp = g[k - 1], g[k], g[k + 1]
        denom = gm - 2 * g0_ + gp
        if denom > 0:
            peak = -(g0_ - (gp - gm) ** 2 / (8 * denom))
    return Impact(restitution=w / speed, peak_overlap=float(peak), contact_time=float(t_out - t_in),
                  steps=int(len(inside)), dt=dt)


def hertz_expectation(scene, target):
    """(peak overlap [m], contact time [s]) of Hertz theory for an elastic impact at the
    scene's reference speed: two equal spheres (m* = m/2, R_e = R/2), or a sphere on a plane
    (m* = m, R_e = R)."""
    comp = scene.powder.components[0]
    mat = scene.materials[comp.material]
    R = comp.size_distribution.diameters[0] / 2
    m = contact.sphere_mass(R, mat.density)
    wall = scene.wall_material
    if target == "particle":
        args = (m / 2, R / 2, contact.effective_modulus(mat.youngs_modulus, mat.poisson_ratio,
                                                          mat.youngs_modulus, mat.poisson_ratio))
    else:
        args = (m, R, contact.effective_modulus(mat.youngs_modulus, mat.poisson_ratio,
                                                 wall.youngs_modulus, wall.poisson_ratio))
    v = contact.reference_speed(scene)
    return contact.hertz_max_overlap(*args, v), contact.hertz_contact_time(*args, v)


# --------------------------------------------------------------------------- LAMMPS


def _g(x) -> str:
    return f"{x:.17g}"


def lammps_collision(scene, pair: str = "granular_tsuji", speed: float = None, diameter: float = None,
                     target: str = "particle", dt: float = None, folder=None, material: str = None,
                     pair_coeff: str = None, capture: bool = False) -> dict:
    """A head-on impact in LAMMPS with the parameters ``deposit`` uses: two equal spheres of
    ``material`` (default: the first powder component's) and ``diameter`` (default: its number
    mean) meeting at relative speed ``speed`` (default ``contact.reference_speed``), or one
    sphere hitting the floor (``target="wall"``), without gravity.  ``pair_coeff`` replaces
    the law's coefficient arguments of ``pair_coeff`` and ``fix wall/gran`` (e.g. a
    'hertz/material ...' string for ``granular_tsuji``) for checks.

    Returns {"restitution": -v_after/v_before, "contact_time" [s], "max_overlap" [m],
    "dt" [s], "parameters": the law's parameters (``ContactLaw.lammps_parameters``),
    "hertz_contact_time" [s], "hertz_max_overlap" [m] (Hertz theory with E* = 3/4 kn)}.
    ``capture``: as in ``yade_collision``, an adhesive pair still touching after 200 Hertz
    contact times has restitution 0."""
    if target not in ("particle", "wall"):
        raise ValueError(f"target must be 'particle' or 'wall', got {target!r}")
    if pair not in pair_forms():
        raise ValueError(f"pair must be one of {', '.join(pair_forms())}, got {pair!r}")
    mat = material or scene.powder.components[0].material
    m = scene.materials[mat]
    d = diameter if diameter is not None else 2.0 * contact.material_mean_radius(scene, mat)
    v = speed if speed is not None else contact.reference_speed(scene)
    dt = dt if dt is not None else laws.scene_time_step(scene)
    params = contact_parameters(scene, mat, None if target == "wall" else mat, pair)
    r = d / 2.0
    mass = contact.sphere_mass(r, m.density)
    m_eff, r_eff = (mass, r) if target == "wall" else (mass / 2.0, r / 2.0)
    law = laws.of(scene)
    E_eff = 3.0 / 4.0 * law.lammps_normal_stiffness(params)
    t_c = contact.hertz_contact_time(m_eff, r_eff, E_eff, v)
    gap = 2.0 * v * dt
    n_steps = int(math.ceil((gap / v + (200.0 if capture else 2.5) * t_c) / dt)) + 10
    one_type = types.SimpleNamespace(scene=scene, pair_coeffs={(1, 1): params}, wall_coeffs={1: params})
    commands = [(c, a) for c, a, _ in law.lammps_pair_commands(pair, one_type)]
    wall = law.lammps_wall_args(pair, params)
    if pair_coeff is not None:
        commands = [(c, f"* * {pair_coeff}" if c == "pair_coeff" else a) for c, a in commands]
        wall = f"{wall.split()[0]} {pair_coeff}"
    style = [f"{c} {a}" for c, a in commands]
    L = 20.0 * d
    lines = ["units si", "atom_style sphere", "atom_modify map array", "comm_modify vel yes"]
    if target == "particle":
        lines += ["boundary f f f", f"region box block {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} units box",
                  "create_box 1 box", *style,
                  f"create_atoms 1 single {_g(-(r + gap / 2))} 0 0 units box",
                  f"create_atoms 1 single {_g(r + gap / 2)} 0 0 units box",
                  f"set atom * diameter {_g(d)}", f"set atom * density {_g(m.density)}",
                  "velocity all set 0 0 0 units box", f"set atom 1 vx {_g(v / 2)}", f"set atom 2 vx {_g(-v / 2)}",
                  f"variable overlap equal {_g(d)}-(x[2]-x[1])", "variable v_rel equal vx[2]-vx[1]"]
    else:
        lines += ["boundary p p f", f"region box block {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} 0 {_g(L)} units box",
                  "create_box 1 box", *style, f"fix floor all wall/gran {wall} zplane 0 NULL",
                  f"create_atoms 1 single 0 0 {_g(r + gap)} units box",
                  f"set atom * diameter {_g(d)}", f"set atom * density {_g(m.density)}",
                  f"velocity all set 0 0 {_g(-v)} units box",
                  f"variable overlap equal {_g(r)}-z[1]", "variable v_rel equal -vz[1]"]
    lines += ["fix integrate all nve/sphere", f"neighbor {_g(0.2 * r)} bin", "neigh_modify delay 0 every 1 check yes",
              f"timestep {_g(dt)}", "thermo_style custom step v_overlap v_v_rel",
              "thermo_modify format float %.17g", "thermo 1", f"run {n_steps}"]
    with tempfile.TemporaryDirectory() as tmp:
        where = os.fspath(folder) if folder is not None else tmp
        os.makedirs(where, exist_ok=True)
        path = os.path.join(where, "in.collision")
        atomic_write(path, "\n".join(lines) + "\n")
        result = run_lammps(path, where)
    th = read_thermo(result["log"])
    overlap, v_rel = th["v_overlap"], th["v_v_rel"]
    touching = overlap > 0
    if capture and touching.any() and touching[-1]:
        return {"restitution": 0.0, "contact_time": math.inf, "max_overlap": float(overlap.max()), "dt": dt,
                "parameters": params, "hertz_contact_time": t_c,
                "hertz_max_overlap": contact.hertz_max_overlap(m_eff, r_eff, E_eff, v)}
    if not touching.any() or touching[-1]:
        raise LammpsError(f"the collision did not {'start' if not touching.any() else 'end'} within {n_steps} steps")
    return {"restitution": float(-v_rel[-1] / v_rel[0]), "contact_time": float(touching.sum() * dt),
            "max_overlap": float(overlap.max()), "dt": dt, "parameters": params, "hertz_contact_time": t_c,
            "hertz_max_overlap": contact.hertz_max_overlap(m_eff, r_eff, E_eff, v)}


# --------------------------------------------------------------------------- adhesion and rolling


def _two_spheres_or_floor(scene, target):
    """(R [m], R* [m] of the contact as the engine's geometry has it, E* [Pa]) for one sphere of
    the scene's first size against another (``target`` "particle") or the floor ("floor" in
    YADE, whose box contact has R* = R/2; "wall" in LAMMPS, the bare plane: R* = R, not the runs' walls,
    which have YADE's contact: ``lammps_wall_contact``)."""
    comp = scene.powder.components[0]
    R = comp.size_distribution.diameters[0] / 2
    mat = scene.materials[comp.material]
    other = mat if target == "particle" else scene.wall_material
    E_eff = contact.effective_modulus(mat.youngs_modulus, mat.poisson_ratio, other.youngs_modulus, other.poisson_ratio)
    return R, (R if target == "wall" else R / 2), E_eff


def _start_overlap(scene, r_eff, E_eff):
    """2 delta_0 (adhesive law) or a small overlap without adhesion [m]: where the pulls start."""
    from .laws.hertz_mindlin_dmt import dmt_zero_force_overlap

    law = laws.of(scene)
    gamma = law.surface_energy(scene) if hasattr(law, "surface_energy") else 0.0
    return 2.0 * dmt_zero_force_overlap(gamma, r_eff, E_eff) if gamma > 0 else 1e-3 * r_eff


def yade_pull_off(scene, target, steps=20000):
    """Pull a sphere off another ("particle") or off the floor ("floor") in YADE, quasi-statically.

    Both bodies are kinematic (``dynamic = False``, gravity off); the upper one starts at twice
    the zero-force overlap and moves up at a speed that covers it in ``steps`` steps.  Returns
    (largest tensile force on the moving body [N], R* of the contact [m]); the dashpot's share
    vanishes with the speed and with the overlap."""
    from .engine import O, YadeScene

    ys = YadeScene(scene)
    _newton().gravity = (0.0, 0.0, 0.0)
    R, r_eff, E_eff = _two_spheres_or_floor(scene, target)
    delta = _start_overlap(scene, r_eff, E_eff)
    mat = scene.powder.components[0].material
    x, y = scene.box.length_x / 2, scene.box.length_y / 2
    if target == "floor":
        (b,) = ys.add_spheres([(x, y, R - delta)], [R], [mat])
        moving = [b]
    elif target == "particle":
        z = scene.box.height / 2
        a, b = ys.add_spheres([(x, y, z), (x, y, z + 2 * R - delta)], [R, R], [mat, mat])
        O.bodies[a].dynamic = False
        moving = [a, b]
    else:
        raise ValueError(f"target must be 'particle' or 'floor', got {target!r}")
    O.bodies[b].dynamic = False
    speed = delta / (steps * O.dt)
    O.bodies[b].state.vel = (0.0, 0.0, speed)
    tensile, touched = 0.0, False
    for _ in range(steps + 100):
        O.step()
        fz = O.forces.f(b)[2]
        touched = touched or fz != 0.0
        tensile = max(tensile, -fz)
        if touched and O.interactions.countReal() == 0:
            break
    else:
        raise RuntimeError(f"the pair did not part within {steps + 100} steps")
    assert moving
    return tensile, r_eff


def yade_rolling_torque(scene, overlap_factor=3.0, rotation_steps=400, rotation=3.0):
    """The rolling moment of two equal spheres in YADE, held at ``overlap_factor`` x the start
    overlap of ``yade_pull_off`` and counter-rotated about x at equal and opposite angular
    velocities (no sliding at the contact: pure relative rotation), kinematic, gravity off; they
    turn through ``rotation`` x the elastic rotation to the limit (mu_r R* F / ``rolling_stiffness``,
    F = F_Hertz + F_po) in ``rotation_steps`` steps.
    Returns (moment on the lower sphere [N m] at the end, net normal force [N] on it, R* [m])."""
    from .engine import O

    ys, R, r_eff, E_eff, delta, a, b = _yade_held_pair(scene, overlap_factor)
    law = laws.of(scene)
    kr = law.rolling_stiffness(scene)
    mu_r = scene.contact.law_fields["rolling_friction"]
    f_hertz = 4.0 / 3.0 * E_eff * math.sqrt(r_eff) * delta ** 1.5
    theta = rotation * mu_r * r_eff * (f_hertz + law.pull_off_force(scene, r_eff)) / kr
    omega = theta / (rotation_steps * O.dt) / 2.0
    for body, w in ((a, omega), (b, -omega)):
        O.bodies[body].dynamic = False
        O.bodies[body].state.angVel = (w, 0.0, 0.0)
    for _ in range(rotation_steps):
        O.step()
    return float(O.forces.t(a).norm()), float(-O.forces.f(a)[2]), r_eff


def _lammps_pair_lines(scene, pair, target):
    """The ``pair_style``/``pair_coeff`` (and ``fix wall/gran`` arguments) of the scene's law for
    one sphere type, as ``lammps_collision`` writes them."""
    mat = scene.powder.components[0].material
    params = contact_parameters(scene, mat, None if target == "wall" else mat, pair)
    one_type = types.SimpleNamespace(scene=scene, pair_coeffs={(1, 1): params}, wall_coeffs={1: params})
    law = laws.of(scene)
    return [f"{c} {a}" for c, a, _ in law.lammps_pair_commands(pair, one_type)], law.lammps_wall_args(pair, params)


def _lammps_run(lines, folder):
    with tempfile.TemporaryDirectory() as tmp:
        where = os.fspath(folder) if folder is not None else tmp
        os.makedirs(where, exist_ok=True)
        path = os.path.join(where, "in.two_body")
        atomic_write(path, "\n".join(lines) + "\n")
        return read_thermo(run_lammps(path, where)["log"])


def lammps_pull_off(scene, target, pair="granular_dmt", steps=20000, folder=None):
    """``yade_pull_off`` in LAMMPS: two spheres (``target`` "particle") or a sphere and the
    ``fix wall/gran`` plane ("wall"), moved by ``fix move linear`` (the lower sphere held), from
    twice the zero-force overlap apart over ``steps`` steps.  Returns (largest tensile force
    [N], R* [m])."""
    if target not in ("particle", "wall"):
        raise ValueError(f"target must be 'particle' or 'wall', got {target!r}")
    R, r_eff, E_eff = _two_spheres_or_floor(scene, target)
    delta = _start_overlap(scene, r_eff, E_eff)
    dt = laws.scene_time_step(scene)
    speed = delta / (steps * dt)
    d, rho = 2 * R, scene.materials[scene.powder.components[0].material].density
    style, wall = _lammps_pair_lines(scene, pair, target)
    L = 20.0 * d
    lines = ["units si", "atom_style sphere", "atom_modify map array", "comm_modify vel yes"]
    if target == "particle":
        lines += ["boundary f f f", f"region box block {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} units box",
                  "create_box 1 box", *style,
                  "create_atoms 1 single 0 0 0 units box", f"create_atoms 1 single 0 0 {_g(d - delta)} units box",
                  f"set atom * diameter {_g(d)}", f"set atom * density {_g(rho)}",
                  "group held id 1", "group pulled id 2", "fix hold held move linear 0 0 0",
                  "variable f equal -fz[2]"]
    else:
        lines += ["boundary p p f", f"region box block {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} 0 {_g(L)} units box",
                  "create_box 1 box", *style, f"fix floor all wall/gran {wall} zplane 0 NULL",
                  f"create_atoms 1 single 0 0 {_g(R - delta)} units box",
                  f"set atom * diameter {_g(d)}", f"set atom * density {_g(rho)}", "group pulled id 1",
                  "variable f equal -fz[1]"]
    lines += [f"fix pull pulled move linear 0 0 {_g(speed)}", f"neighbor {_g(0.2 * R)} bin",
              "neigh_modify delay 0 every 1 check yes", f"timestep {_g(dt)}", "thermo_style custom step v_f",
              "thermo_modify format float %.17g", "thermo 1", f"run {steps + 100}"]
    th = _lammps_run(lines, folder)
    f = th["v_f"]
    if f[-1] != 0.0:
        raise LammpsError(f"the pair did not part within {steps + 100} steps")
    return float(f.max()), r_eff


def lammps_rolling_torque(scene, pair="granular_dmt", overlap_factor=3.0, rotation_steps=400, rotation=3.0,
                          folder=None):
    """``yade_rolling_torque`` in LAMMPS: the two spheres at a fixed overlap, counter-rotating
    (``set atom N omega``, no time integration, so positions and angular velocities stay as
    set while the rolling history grows).  Returns (torque on atom 1 [N m], normal force on it
    [N, + repulsive], R* [m])."""
    R, r_eff, E_eff = _two_spheres_or_floor(scene, "particle")
    delta = overlap_factor * _start_overlap(scene, r_eff, E_eff)
    dt = laws.scene_time_step(scene)
    law = laws.of(scene)
    mu_r = scene.contact.law_fields["rolling_friction"]
    f_hertz = 4.0 / 3.0 * E_eff * math.sqrt(r_eff) * delta ** 1.5
    theta = rotation * mu_r * r_eff * (f_hertz + law.pull_off_force(scene, r_eff)) / law.rolling_stiffness(scene)
    omega = theta / (rotation_steps * dt) / 2.0
    d, rho = 2 * R, scene.materials[scene.powder.components[0].material].density
    style, _ = _lammps_pair_lines(scene, pair, "particle")
    L = 20.0 * d
    lines = ["units si", "atom_style sphere", "atom_modify map array", "comm_modify vel yes", "boundary f f f",
             f"region box block {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} units box", "create_box 1 box",
             *style, "create_atoms 1 single 0 0 0 units box", f"create_atoms 1 single 0 0 {_g(d - delta)} units box",
             f"set atom * diameter {_g(d)}", f"set atom * density {_g(rho)}",
             f"set atom 1 omega {_g(omega)} 0 0", f"set atom 2 omega {_g(-omega)} 0 0",
             "compute tq all property/atom tqx tqy tqz", "variable tx equal c_tq[1][1]",
             "variable ty equal c_tq[1][2]", "variable tz equal c_tq[1][3]", "variable fn equal -fz[1]",
             f"neighbor {_g(0.2 * R)} bin", f"timestep {_g(dt)}",
             "thermo_style custom step v_tx v_ty v_tz v_fn", "thermo_modify format float %.17g", "thermo 1",
             f"run {rotation_steps}"]
    th = _lammps_run(lines, folder)
    torque = math.sqrt(th["v_tx"][-1] ** 2 + th["v_ty"][-1] ** 2 + th["v_tz"][-1] ** 2)
    return torque, float(th["v_fn"][-1]), r_eff


def _slide_speed(scene, r_eff, E_eff, delta, steps, slide, dt):
    """Tangential speed [m/s] that slides a pair through ``slide`` x the elastic displacement
    to the Coulomb limit mu (F_Hertz + F_po) / k_t (k_t = 8 G* sqrt(R* delta)) in ``steps`` steps."""
    mat = scene.materials[scene.powder.components[0].material]
    G_eff = contact.effective_shear_modulus(mat.youngs_modulus, mat.poisson_ratio, mat.youngs_modulus, mat.poisson_ratio)
    law = laws.of(scene)
    f_hertz = 4.0 / 3.0 * E_eff * math.sqrt(r_eff) * delta ** 1.5
    limit = mat.friction * (f_hertz + law.pull_off_force(scene, r_eff))
    return slide * limit / (8.0 * G_eff * math.sqrt(r_eff * delta)) / (steps * dt)


def yade_sliding_force(scene, overlap_factor=3.0, slide_steps=400, slide=3.0):
    """The Coulomb limit of two equal spheres in YADE: held at ``overlap_factor`` x the start
    overlap of ``yade_pull_off`` (normal along z), the upper one moved along x (kinematic,
    gravity off) through ``slide`` x the elastic displacement to the limit.  Returns (tangential
    force on the lower sphere [N], its normal force [N, + repulsive], the Hertz force [N])."""
    from .engine import O

    ys, R, r_eff, E_eff, delta, a, b = _yade_held_pair(scene, overlap_factor)
    for body in (a, b):
        O.bodies[body].dynamic = False
    O.bodies[b].state.vel = (_slide_speed(scene, r_eff, E_eff, delta, slide_steps, slide, O.dt), 0.0, 0.0)
    for _ in range(slide_steps):
        O.step()
    f = O.forces.f(a)
    gap = O.bodies[b].state.pos - O.bodies[a].state.pos
    n = gap / gap.norm()
    fn = -f.dot(n)
    return float((f + fn * n).norm()), float(fn), 4.0 / 3.0 * E_eff * math.sqrt(r_eff) * (2 * R - gap.norm()) ** 1.5


def lammps_sliding_force(scene, pair="granular_dmt", overlap_factor=3.0, slide_steps=400, slide=3.0, folder=None):
    """``yade_sliding_force`` in LAMMPS (``fix move linear`` along x for the upper sphere, the
    lower held).  Returns (tangential force on atom 1 [N], its normal force [N], the Hertz force [N])."""
    R, r_eff, E_eff = _two_spheres_or_floor(scene, "particle")
    delta = overlap_factor * _start_overlap(scene, r_eff, E_eff)
    dt = laws.scene_time_step(scene)
    speed = _slide_speed(scene, r_eff, E_eff, delta, slide_steps, slide, dt)
    d, rho = 2 * R, scene.materials[scene.powder.components[0].material].density
    style, _ = _lammps_pair_lines(scene, pair, "particle")
    L = 20.0 * d
    lines = ["units si", "atom_style sphere", "atom_modify map array", "comm_modify vel yes", "boundary f f f",
             f"region box block {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} units box", "create_box 1 box",
             *style, "create_atoms 1 single 0 0 0 units box", f"create_atoms 1 single 0 0 {_g(d - delta)} units box",
             f"set atom * diameter {_g(d)}", f"set atom * density {_g(rho)}", "group held id 1", "group slid id 2",
             "fix hold held move linear 0 0 0", f"fix slide slid move linear {_g(speed)} 0 0",
             "variable fx equal fx[1]", "variable fy equal fy[1]", "variable fz equal fz[1]",
             "variable dx equal x[2]-x[1]", "variable dz equal z[2]-z[1]",
             f"neighbor {_g(0.2 * R)} bin", f"timestep {_g(dt)}",
             "thermo_style custom step v_fx v_fy v_fz v_dx v_dz", "thermo_modify format float %.17g", "thermo 1",
             f"run {slide_steps}"]
    th = _lammps_run(lines, folder)
    f = np.array([th["v_fx"][-1], th["v_fy"][-1], th["v_fz"][-1]])
    gap = np.array([th["v_dx"][-1], 0.0, th["v_dz"][-1]])
    dist = float(np.linalg.norm(gap))
    n = gap / dist
    fn = -float(f @ n)
    return float(np.linalg.norm(f + fn * n)), fn, 4.0 / 3.0 * E_eff * math.sqrt(r_eff) * (d - dist) ** 1.5


def _yade_held_pair(scene, overlap_factor):
    """Two equal spheres of the scene's first component in YADE, gravity off, one above the other
    (normal along z) at ``overlap_factor`` x the start overlap of ``yade_pull_off``.  Returns
    (YadeScene, R [m], R* [m], E* [Pa], overlap [m], lower body id, upper body id)."""
    from .engine import YadeScene

    ys = YadeScene(scene)
    _newton().gravity = (0.0, 0.0, 0.0)
    R, r_eff, E_eff = _two_spheres_or_floor(scene, "particle")
    delta = overlap_factor * _start_overlap(scene, r_eff, E_eff)
    mat = scene.powder.components[0].material
    x, y, z = scene.box.length_x / 2, scene.box.length_y / 2, scene.box.height / 2
    a, b = ys.add_spheres([(x, y, z), (x, y, z + 2 * R - delta)], [R, R], [mat, mat])
    return ys, R, r_eff, E_eff, delta, a, b


# --------------------------------------------------------------------------- a sphere on a wall

WALLS = ("floor", "tool")
"""The walls ``yade_wall_contact``/``lammps_wall_contact`` put a sphere on: the floor (YADE's box,
LAMMPS' ``fix wall/gran`` plane) and the recoater's tool (YADE's facets, LAMMPS' ``fix
wall/gran/region`` block); both of the wall material."""
WALL_BODY = {"floor": "box", "tool": "facet"}  # YADE's body of each (contact.YADE_WALL_RADII)


def wall_contact_expectation(scene, wall):
    """What YADE's geometry gives a sphere of the scene's first size resting on ``wall``: R* [m]
    (``contact.yade_wall_radii``), and the deceleration [m/s^2] of its steady rolling without
    slip, a = M / (7/5 m R) with the rolling cap M = (mu_r / 2) R_mean m g (the law's eta = mu_r/2)."""
    R = scene.powder.components[0].size_distribution.diameters[0] / 2
    f, g = contact.yade_wall_radii(WALL_BODY[wall])
    mu_r = scene.contact.law_fields.get("rolling_friction", 0.0)
    return {"r_eff": f * R, "rolling_deceleration": (mu_r / 2.0) * g * R * scene.gravity / (1.4 * R)}


def _rolling_fit(t, v, v0):
    """Deceleration [m/s^2] of the linear part of v(t) after a push to ``v0``: the slope of v
    fitted from 10 us after the push while v > 0.2 v0."""
    t, v = np.asarray(t, float), np.asarray(v, float)
    k = (t > t[0] + 1e-5) & (v > 0.2 * v0)
    if k.sum() < 5:
        raise RuntimeError("the rolling sphere stopped before its deceleration could be fitted")
    return float(-np.polyfit(t[k], v[k], 1)[0])


def _wall_probe(scene, wall):
    """(the scene's first component, R [m] of its first size, E* [Pa] against the wall material,
    the sphere's mass [kg]) of the sphere ``yade_wall_contact``/``lammps_wall_contact`` put on ``wall``."""
    if wall not in WALLS:
        raise ValueError(f"wall must be one of {WALLS}, got {wall!r}")
    comp = scene.powder.components[0]
    R, _, E_eff = _two_spheres_or_floor(scene, "wall")
    m = contact.sphere_mass(R, scene.materials[comp.material].density)
    return comp, R, E_eff, m


def _r_eff_from_rest(overlap, m, g, E_eff):
    """R* [m] from a sphere's rest overlap [m] under its weight: m g = 4/3 E* sqrt(R*) delta^1.5."""
    return (m * g / (4.0 / 3.0 * E_eff * overlap ** 1.5)) ** 2


def yade_wall_contact(scene, wall="floor", speed=0.01, rest_steps=5000, roll_steps=12000):
    """One sphere of the scene's first size on ``wall`` in YADE (``YadeScene(scene)``; the tool a
    horizontal rectangle of the scene's facets, as ``yadelib.recoater`` builds its tool): it
    settles for ``rest_steps`` under gravity, then is pushed to ``speed`` [m/s] along y rolling
    without slip (omega_x = -speed / R) and rolls for ``roll_steps``.  Returns {"r_eff": R* [m]
    from the rest overlap (Hertz under m g), "rolling_deceleration": [m/s^2] of v(t)}."""
    from . import geometry, recoater
    from .engine import O, YadeScene

    comp, R, E_eff, m = _wall_probe(scene, wall)
    ys = YadeScene(scene)
    x, y = scene.box.length_x / 2, scene.box.length_y / 2
    z0 = 0.0
    if wall == "tool":
        z0, L = 0.5 * scene.box.height, 0.4 * scene.box.length_y
        recoater._facets(ys, scene, geometry.rectangle_triangles((x - 5 * R, y - L, z0), (10 * R, 0.0, 0.0),
                                                                  (0.0, 2 * L, 0.0), recoater._piece_limit(scene)))
    (b,) = ys.add_spheres([(x, y - 0.3 * scene.box.length_y, z0 + R)], [R], [comp.material])
    state = O.bodies[b].state
    for _ in range(rest_steps):
        O.step()
    overlap = z0 + R - state.pos[2]
    state.vel, state.angVel = (0.0, speed, 0.0), (-speed / R, 0.0, 0.0)
    t, v = [], []
    for k in range(roll_steps):
        O.step()
        if k % 20 == 0:
            t.append(O.time)
            v.append(state.vel[1])
    return {"r_eff": _r_eff_from_rest(overlap, m, scene.gravity, E_eff), "rolling_deceleration": _rolling_fit(t, v, speed)}


def lammps_wall_contact(scene, wall="floor", pair="granular_tsuji", speed=0.01, rest_steps=5000, roll_steps=12000,
                        folder=None):
    """``yade_wall_contact`` in LAMMPS, with the walls' numbers of the scene's LAMMPS run
    (``lammps.lammps_setup``): the floor as ``fix wall/gran ... zplane`` with ``wall_coeffs``
    (YADE's box), the tool as ``fix wall/gran/region`` on a block with ``facet_coeffs`` (YADE's
    facets; flat, as the blade's and a column's walls)."""
    from .lammps import lammps_setup

    comp, R, E_eff, m = _wall_probe(scene, wall)
    law = laws.of(scene)
    setup = lammps_setup(scene, pair, spreading=scene.recoater is not None)
    coeffs = setup.wall_coeffs if wall == "floor" else setup.facet_coeffs
    params = coeffs[scene.material_index(comp.material) + 1]
    style, _ = _lammps_pair_lines(scene, pair, "particle")
    wall_args = law.lammps_wall_args(pair, params)
    d, rho, dt = 2 * R, scene.materials[comp.material].density, laws.scene_time_step(scene)
    L = 20.0 * d
    lines = ["units si", "atom_style sphere", "atom_modify map array", "comm_modify vel yes", "boundary p p f",
             f"region box block {_g(-L)} {_g(L)} {_g(-10 * L)} {_g(10 * L)} {_g(-L)} {_g(L)} units box",
             "create_box 1 box", *style]
    if wall == "floor":
        lines.append(f"fix wall all wall/gran {wall_args} zplane 0 NULL")
    else:
        lines += [f"region tool block {_g(-5 * R)} {_g(5 * R)} {_g(-10 * L)} {_g(10 * L)} {_g(-L)} 0 side out units box",
                  f"fix wall all wall/gran/region {wall_args} region tool"]
    lines += [f"create_atoms 1 single 0 0 {_g(R)} units box", f"set atom * diameter {_g(d)}",
              f"set atom * density {_g(rho)}", f"fix gravity all gravity {_g(scene.gravity)} vector 0 0 -1",
              "fix integrate all nve/sphere", f"neighbor {_g(0.2 * R)} bin", "neigh_modify delay 0 every 1 check yes",
              f"timestep {_g(dt)}", "variable z equal z[1]", "variable vy equal vy[1]",
              "thermo_style custom step time v_z v_vy", "thermo_modify format float %.17g", "thermo 20",
              f"run {rest_steps}", f"velocity all set 0 {_g(speed)} 0", f"set atom 1 omega {_g(-speed / R)} 0 0",
              f"run {roll_steps}"]
    th = _lammps_run(lines, folder)
    rest = int(np.searchsorted(th["Step"], rest_steps))
    overlap = R - th["v_z"][rest]
    return {"r_eff": _r_eff_from_rest(overlap, m, scene.gravity, E_eff),
            "rolling_deceleration": _rolling_fit(th["Time"][rest + 1:], th["v_vy"][rest + 1:], speed)}


@dataclass(frozen=True)
class _RollerProbe:
    """What both LAMMPS roller probes start from: the sphere's radius [m] and material, E* [Pa]
    against the wall material, the law, the roller's tool numbers (or the flat facet's), the time
    step [s] and the half side [m] of the probe's box."""

    radius: float
    material: object
    E_eff: float
    law: object
    params: object
    dt: float
    half_box: float


def _roller_probe(scene, radius, pair, flat_numbers, name) -> _RollerProbe:
    from .lammps import lammps_setup

    if scene.recoater is None or scene.recoater.kind != "roller":
        raise ValueError(f"{name} needs a scene whose recoater.kind is 'roller'")
    comp = scene.powder.components[0]
    R = contact.material_mean_radius(scene, comp.material) if radius is None else float(radius)
    mat, wall_mat = scene.materials[comp.material], scene.wall_material
    setup = lammps_setup(scene, pair, spreading=True)
    return _RollerProbe(
        radius=R, material=mat, law=laws.of(scene), dt=laws.scene_time_step(scene),
        E_eff=contact.effective_modulus(mat.youngs_modulus, mat.poisson_ratio, wall_mat.youngs_modulus, wall_mat.poisson_ratio),
        params=(setup.facet_coeffs if flat_numbers else setup.tool_coeffs)[scene.material_index(comp.material) + 1],
        half_box=2.0 * (scene.recoater.radius + 4.0 * R))


def _roller_probe_lines(p: _RollerProbe, scene, pair, params) -> list:
    """The LAMMPS lines of a roller probe's box, pair style and the roller (a ``region cylinder y``
    of ``recoater.radius`` whose top line is z = 0, ``side out``, under ``fix wall/gran/region``
    with ``params``)."""
    style, _ = _lammps_pair_lines(scene, pair, "particle")
    L, Rc = p.half_box, scene.recoater.radius
    return ["units si", "atom_style sphere", "atom_modify map array", "comm_modify vel yes", "boundary p p f",
            f"region box block {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} {_g(-L)} {_g(L)} units box",
            "create_box 1 box", *style,
            f"region tool cylinder y 0 {_g(-Rc)} {_g(Rc)} {_g(-L)} {_g(L)} side out units box",
            f"fix wall all wall/gran/region {p.law.lammps_wall_args(pair, params)} region tool"]


def lammps_roller_contact(scene, radius=None, pair="granular_tsuji", flat_numbers=False, rest_steps=5000, folder=None):
    """A sphere of ``radius`` [m] (None: R_m, the number-mean radius of the first component's
    material, ``contact.material_mean_radius``) resting under gravity on top of the scene's roller
    as LAMMPS has it: a ``region cylinder y`` of ``recoater.radius`` Rc, ``side out``, under ``fix
    wall/gran/region`` with the roller's numbers (``LammpsSetup.tool_coeffs``, corrected for
    LAMMPS' curvature at R_m; ``flat_numbers``: the flat facet's ``facet_coeffs``, as the roller
    had before).  It starts touching the cylinder's top line and settles for ``rest_steps``.
    Returns {"r_eff": R* [m] from the rest overlap (Hertz under m g with the true E*), "radius":
    R [m], "expected": YADE's facet contact 2R/3 [m] (``contact.yade_wall_radii``)}: LAMMPS'
    own R_L = 2 R Rc / (R + 2 Rc) (``contact.lammps_wall_effective_radius``) times f c."""
    p = _roller_probe(scene, radius, pair, flat_numbers, "lammps_roller_contact")
    R, mat, dt = p.radius, p.material, p.dt
    m = contact.sphere_mass(R, mat.density)
    lines = _roller_probe_lines(p, scene, pair, p.params) + [
             f"create_atoms 1 single 0 0 {_g(R)} units box", f"set atom * diameter {_g(2 * R)}",
             f"set atom * density {_g(mat.density)}", f"fix gravity all gravity {_g(scene.gravity)} vector 0 0 -1",
             "fix integrate all nve/sphere", f"neighbor {_g(0.2 * R)} bin", "neigh_modify delay 0 every 1 check yes",
             f"timestep {_g(dt)}", "variable z equal z[1]",
             "thermo_style custom step time v_z", "thermo_modify format float %.17g", f"thermo {_g(rest_steps)}",
             f"run {_g(rest_steps)}"]
    th = _lammps_run(lines, folder)
    overlap = R - th["v_z"][-1]
    return {"r_eff": _r_eff_from_rest(overlap, m, scene.gravity, p.E_eff), "radius": R,
            "expected": contact.yade_wall_radii("facet")[0] * R}


def lammps_roller_rolling_cap(scene, radius=None, pair="granular_tsuji", flat_numbers=False, spin_steps=3000,
                              folder=None):
    """The rolling cap of a sphere of ``radius`` [m] (None: R_m, as ``lammps_roller_contact``) on
    the scene's LAMMPS roller (a ``region cylinder y`` of ``recoater.radius`` under ``fix
    wall/gran/region`` with ``tool_coeffs``, or ``facet_coeffs`` with ``flat_numbers``): the sphere
    is held on the cylinder's top line at the rest overlap of YADE's facet contact under its weight
    (no gravity) and spun about y in place by ``fix move rotate``, with the wall's friction set to 0
    so that the only torque is the rolling one; its spring reaches the cap within a third of
    ``spin_steps``.  Returns {"cap": |M| / (|F_n| R) [-] measured at the end (M the torque about y,
    F_n the wall's force along z), "expected": YADE's (mu_r / 2) R_mean / R = 3 mu_r / 4 of a facet
    (``contact.yade_wall_radii``), "radius": R [m], "rolling_stiffness": M / theta [N m/rad] while
    below the cap, "expected_rolling_stiffness": YADE's krot (``rolling_stiffness`` of the law)}."""
    import dataclasses

    p = _roller_probe(scene, radius, pair, flat_numbers, "lammps_roller_rolling_cap")
    R, mat, dt, law = p.radius, p.material, p.dt, p.law
    f, g = contact.yade_wall_radii("facet")
    weight = contact.sphere_mass(R, mat.density) * scene.gravity
    overlap = (weight / (4.0 / 3.0 * p.E_eff * math.sqrt(f * R))) ** (2.0 / 3.0)
    params = dataclasses.replace(p.params, friction=0.0)
    r_l = contact.lammps_wall_effective_radius(R, scene.recoater.radius)
    xi_cap = params.rolling_friction * weight / params.rolling_stiffness  # LAMMPS' rolling displacement at the cap
    omega = 3.0 * xi_cap / (r_l * dt * spin_steps)
    lines = _roller_probe_lines(p, scene, pair, params) + [
             f"create_atoms 1 single 0 0 {_g(R - overlap)} units box", f"set atom * diameter {_g(2 * R)}",
             f"set atom * density {_g(mat.density)}",
             f"fix spin all move rotate 0 0 {_g(R - overlap)} 0 1 0 {_g(2.0 * math.pi / omega)}",
             f"neighbor {_g(0.2 * R)} bin", "neigh_modify delay 0 every 1 check yes", f"timestep {_g(dt)}",
             "compute tq all property/atom tqy", "variable fz equal fz[1]", "variable tqy equal c_tq[1]",
             "thermo_style custom step time v_fz v_tqy", "thermo_modify format float %.17g",
             f"thermo {_g(spin_steps // 10)}", f"run {_g(spin_steps)}"]
    th = _lammps_run(lines, folder)
    first = int(np.searchsorted(th["Step"], spin_steps // 10))  # still below the cap (a third of the run)
    return {"cap": abs(th["v_tqy"][-1]) / (abs(th["v_fz"][-1]) * R), "radius": R,
            "expected": scene.contact.law_fields.get("rolling_friction", 0.0) / 2.0 * g,
            "rolling_stiffness": abs(th["v_tqy"][first]) / (omega * th["Step"][first] * dt),
            "expected_rolling_stiffness": law.rolling_stiffness(scene) if hasattr(law, "rolling_stiffness") else None}
