"""Normal impacts in YADE through the project's own set-up: measured restitution against the
requested one, for both contact laws, particle-particle and particle-floor.

What it checks (SI units): two equal spheres (diameter d) approach each other at relative
speed v, or one sphere hits the floor at v, with gravity switched off; the measured
restitution is the separation speed over v.  The scene is the reference scene
(``experiments/scenes/reference.toml``, PA12_soft) with one size, the requested e, the law,
``contact.reference_speed`` = the largest speed of the table, and the law's default time-step
rule (``yadelib.contact.scene_time_step``).  Each impact is run at several contact-start
phases (the overlap at the first step in contact, in units of v dt); the table gives the
worst and the mean relative error over the phases.  A second table gives the error against
a fixed dt (no restitution limit) at v = 1 m/s, with the prediction of
``contact.leapfrog_restitution``, the figure behind the time-step rule.  A third compares an
elastic impact (e = 1) with Hertz theory: peak overlap and contact time.

Deterministic (single thread, fixed inputs).  Run:

    OMP_NUM_THREADS=1 /usr/bin/python3 benchmarks/restitution.py          # all tables, about 10 s
    OMP_NUM_THREADS=1 /usr/bin/python3 benchmarks/restitution.py --quick  # one phase

The functions ``impact_scene`` and ``measure_impact`` are what the tests use too.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import dataclass

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from yadelib import contact  # noqa: E402
from yadelib.config import load_scene  # noqa: E402

REFERENCE = os.path.join(ROOT, "experiments", "scenes", "reference.toml")
DIAMETERS = (20e-6, 50e-6, 100e-6)
SPEEDS = (0.01, 0.1, 1.0)
RESTITUTIONS = {"hertz_mindlin": (0.1, 0.5, 0.8, 0.99), "viscoelastic": (0.5, 0.8, 0.99)}
PHASES = tuple((k + 0.5) / 8 for k in range(8))


def impact_scene(base, law, diameter, restitution, speed_max=max(SPEEDS), time_step=None):
    """``base`` with one particle size [m], the restitution of its (first) material, the law,
    ``contact.reference_speed`` = ``speed_max`` [m/s] and ``time_step`` (a [time_step] table;
    default: the law's default rule, as ``yadelib.config`` gives it)."""
    material = base.powder.components[0].material
    if time_step is None:
        time_step = {"rule": "rayleigh"} if law == "hertz_mindlin" else {"rule": "contact_time"}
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
    from yadelib.engine import O

    return next(e for e in O.engines if type(e).__name__ == "NewtonIntegrator")


def measure_impact(scene, target, speed, first_overlap=0.5, approach_steps=2) -> Impact:
    """Run one normal impact in YADE (``yadelib.engine.YadeScene(scene)``, gravity off).

    ``target``: "particle" (two spheres, each at speed/2 towards the other, along z) or
    "floor" (one sphere falling onto the floor at ``speed``).  ``first_overlap`` in (0, 1]:
    the overlap at the first step in contact, in units of speed x dt."""
    from yadelib.engine import O, YadeScene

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
    longest = max(contact.hertz_contact_time(contact.sphere_mass(R, mat.density), R / 2, E_eff, speed),
                  contact.viscoelastic_contact_time(scene))
    max_steps = approach_steps + 10 + int(5 * longest / dt)
    for _ in range(max_steps):
        O.step()
        g, w = gap_and_speed()
        times.append(O.time)
        gaps.append(g)
        if g > 0 and w > 0 and min(gaps) < 0:
            break
    else:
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


# --------------------------------------------------------------------------- tables


def restitution_table(base, phases):
    print("## Measured restitution, law's default time-step rule, reference_speed = 1 m/s")
    print(f"## worst and mean relative error over contact-start phases {phases}")
    print(f"{'law':14s} {'target':8s} {'d[um]':>6s} {'v[m/s]':>7s} {'e_req':>6s} {'dt/T_R':>8s} "
          f"{'e_worst':>9s} {'err_worst':>10s} {'err_mean':>9s}")
    worst_all = {}
    for law, es in RESTITUTIONS.items():
        for target in ("particle", "floor"):
            for d in DIAMETERS:
                for v in SPEEDS:
                    for e in es:
                        scene = impact_scene(base, law, d, e)
                        meas = np.array([measure_impact(scene, target, v, s).restitution for s in phases])
                        err = meas / e - 1
                        k = int(np.argmax(np.abs(err)))
                        TR = contact.scene_rayleigh_time(scene)
                        print(f"{law:14s} {target:8s} {d * 1e6:6.0f} {v:7.2f} {e:6.2f} {contact.scene_time_step(scene) / TR:8.4f} "
                              f"{meas[k]:9.5f} {err[k]:+10.3%} {err.mean():+9.3%}", flush=True)
                        key = (law, e)
                        worst_all[key] = max(worst_all.get(key, 0.0), abs(err[k]))
    print("## largest |error| per law and e:",
          ", ".join(f"{law} e={e}: {w:.3%}" for (law, e), w in worst_all.items()))


def step_table(base, phases):
    print("\n## Error against a fixed dt (no restitution limit), d = 50 um, v = 1 m/s, "
          "particle-particle; worst phase; YADE vs contact.leapfrog_restitution")
    print(f"{'law':14s} {'e_req':>6s} {'dt/T_R':>8s} {'dt/t_c':>8s} {'h':>8s} {'yade_err':>9s} {'model_err':>10s}")
    for law, es in (("hertz_mindlin", (0.1, 0.5, 0.8, 0.99)), ("viscoelastic", (0.14, 0.2, 0.5, 0.8, 0.99))):
        for e in es:
            probe = impact_scene(base, law, 50e-6, e)
            TR = contact.scene_rayleigh_time(probe)
            tc = contact.viscoelastic_contact_time(probe)
            R, mat = 25e-6, probe.materials[probe.powder.components[0].material]
            m = contact.sphere_mass(R, mat.density)
            T = contact.hertz_time_scale(m / 2, R / 2, contact.effective_modulus(
                mat.youngs_modulus, mat.poisson_ratio, mat.youngs_modulus, mat.poisson_ratio), 1.0)
            fractions = (0.2, 0.1, 0.05, 0.02, 0.01, 0.005) if law == "hertz_mindlin" else (0.05, 0.02, 0.01, 0.005, 0.002)
            for f in fractions:
                dt = f * (TR if law == "hertz_mindlin" else tc)
                scene = impact_scene(base, law, 50e-6, e, time_step={"rule": "fixed", "value": dt})
                meas = np.array([measure_impact(scene, "particle", 1.0, s).restitution for s in phases])
                h = dt / (T if law == "hertz_mindlin" else tc)
                model = contact.leapfrog_restitution(law, e, h, np.array(phases))
                k = int(np.argmax(np.abs(meas / e - 1)))
                print(f"{law:14s} {e:6.2f} {dt / TR:8.4f} {dt / tc:8.4f} {h:8.4f} {meas[k] / e - 1:+9.3%} "
                      f"{model[k] / e - 1:+10.3%}", flush=True)


def hertz_table(base):
    print("\n## Elastic impact (e = 1), Hertz-Mindlin, dt = 0.02 T_R: YADE / Hertz theory")
    print("## floor: Hertz's sphere on a plane has R_e = R; YADE's box gives R_e = R/2")
    print(f"{'target':8s} {'d[um]':>6s} {'v[m/s]':>7s} {'overlap':>9s} {'t_contact':>10s} "
          f"{'overlap(R/2)':>13s} {'t_c(R/2)':>9s}")
    for target in ("particle", "floor"):
        for d in DIAMETERS:
            for v in SPEEDS:
                scene = impact_scene(base, "hertz_mindlin", d, 1.0, speed_max=v,
                                     time_step={"rule": "rayleigh", "fraction": 0.02})
                imp = measure_impact(scene, target, v)
                overlap, tc = hertz_expectation(scene, target)
                soft = 2 ** 0.2 if target == "floor" else 1.0  # R_e = R/2 instead of R
                print(f"{target:8s} {d * 1e6:6.0f} {v:7.2f} {imp.peak_overlap / overlap:9.4f} "
                      f"{imp.contact_time / tc:10.4f} {imp.peak_overlap / (overlap * soft):13.4f} "
                      f"{imp.contact_time / (tc * soft):9.4f}", flush=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="one contact-start phase (0.0625) instead of eight")
    args = p.parse_args(argv)
    phases = (0.0625,) if args.quick else PHASES
    base = load_scene(REFERENCE)
    from yadelib.engine import yade_version

    print(f"# YADE {yade_version()}, scene {REFERENCE}, material PA12_soft "
          f"(E = {base.materials['PA12_soft'].youngs_modulus:g} Pa), "
          f"RESTITUTION_TOLERANCE = {contact.RESTITUTION_TOLERANCE}")
    restitution_table(base, phases)
    step_table(base, phases)
    hertz_table(base)


if __name__ == "__main__":
    main()
