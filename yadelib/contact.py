"""Contact-law parameters from material properties (E, nu, rho, e, mu); no engine needed.

Pair quantities (seed eq. 3.2-3.3; SI units):
  effective modulus      E* = [ (1 - nu_i^2)/E_i + (1 - nu_j^2)/E_j ]^-1        [Pa]
  effective shear mod.   G* = [ 2(2 - nu_i)(1 + nu_i)/E_i + 2(2 - nu_j)(1 + nu_j)/E_j ]^-1  [Pa]
  effective radius       R_e = R_i R_j / (R_i + R_j)     (sphere on a plane: R_e = R)  [m]
  effective mass         m* = m_i m_j / (m_i + m_j)      (sphere on a fixed wall: m* = m) [kg]

Hertz-Mindlin spring-dashpot (eq. 3.2-3.3, YADE ``Law2_ScGeom_MindlinPhys_Mindlin``):
  F_n = 4/3 E* sqrt(R_e) delta^(3/2) + c_n v_n,   c_n = 2 beta sqrt(m* k_n),  k_n = 2 E* sqrt(R_e delta)
  F_t: incremental spring k_t = 8 G* sqrt(R_e delta) with history, Coulomb limit |F_t| <= mu |F_n|.
  This damping scales as sqrt(m*) delta^(1/4) (Tsuji et al. 1992), so the restitution e depends
  on beta alone, not on size, speed or stiffness; beta(e) is found here from the exact
  dimensionless equation of motion (``tsuji_damping_ratio``).  The normal force is never
  attractive (clipped at 0), which the equation includes.  YADE's own ``en`` input uses an
  approximate closed form that misses e near 1 (e_in = 0.99 gives 0.979), so we pass ``betan``.

Viscoelastic (YADE ``ViscElMat``, linear spring-dashpot): YADE sets, per pair,
  k_n = m* (pi^2 + ln^2 e_in) / t_c^2,   c_n = -2 m* ln(e_in) / t_c,
  so every pair has the contact time t_c.  With the clipped (never attractive) force the
  contact ends early and the measured e exceeds e_in; ``viscoelastic_input_restitution``
  inverts the exact solution.

Time step: the Rayleigh time of the smallest particle
  T_R = pi R_min sqrt(rho / G) / (0.1631 nu + 0.8766)   [s]
and a fraction of it (Hertz-Mindlin), or a fraction of t_c (viscoelastic), but never more
than the step that resolves the dashpot to ``RESTITUTION_TOLERANCE`` (``scene_time_step``).
"""
from __future__ import annotations

import functools
import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq


def effective_modulus(E1, nu1, E2, nu2):
    """E* [Pa] of two elastic bodies (Hertz)."""
    return 1.0 / ((1.0 - nu1 ** 2) / E1 + (1.0 - nu2 ** 2) / E2)


def effective_shear_modulus(E1, nu1, E2, nu2):
    """G* [Pa] of two elastic bodies (Mindlin)."""
    return 1.0 / (2.0 * (2.0 - nu1) * (1.0 + nu1) / E1 + 2.0 * (2.0 - nu2) * (1.0 + nu2) / E2)


def effective_radius(R1, R2=math.inf):
    """R_e = R1 R2 / (R1 + R2) [m]; R2 = inf for a plane."""
    return R1 if math.isinf(R2) else R1 * R2 / (R1 + R2)


def effective_mass(m1, m2=math.inf):
    """m* = m1 m2 / (m1 + m2) [kg]; m2 = inf for a fixed wall."""
    return m1 if math.isinf(m2) else m1 * m2 / (m1 + m2)


def sphere_mass(radius, density):
    """4/3 pi R^3 rho [kg]."""
    return 4.0 / 3.0 * math.pi * radius ** 3 * density


def rayleigh_time_step(radius, density, youngs_modulus, poisson_ratio):
    """Rayleigh time T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) [s], G = E / (2(1+nu))."""
    G = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    return math.pi * radius * math.sqrt(density / G) / (0.1631 * poisson_ratio + 0.8766)


def hertz_contact_time(m_eff, R_eff, E_eff, speed):
    """Duration of an elastic Hertz impact, 2.868 (m*^2 / (R_e E*^2 v))^(1/5) [s]."""
    return 2.868 * (m_eff ** 2 / (R_eff * E_eff ** 2 * speed)) ** 0.2


def hertz_max_overlap(m_eff, R_eff, E_eff, speed):
    """Peak overlap of an elastic Hertz impact, (15 m* v^2 / (16 sqrt(R_e) E*))^(2/5) [m]."""
    return (15.0 * m_eff * speed ** 2 / (16.0 * math.sqrt(R_eff) * E_eff)) ** 0.4


# --------------------------------------------------------------------------- restitution


def damped_hertz_restitution(b: float, exponent: float, limit_damping: bool) -> float:
    """Restitution of the dimensionless Hertz impact x'' = -x^1.5 - b x^exponent x',
    x(0) = 0, x'(0) = 1 (x the overlap over its scale, t over the impact time scale).
    exponent 0.25: Tsuji damping (YADE's Mindlin with betan, LAMMPS ``damping tsuji``);
    exponent 0.5: LAMMPS ``gran/hertz/history`` (seed eq. 3.2).  ``limit_damping``: the
    force is never attractive (YADE; LAMMPS ``limit_damping``)."""
    if b == 0:
        return 1.0

    def rhs(t, y):
        x, v = y
        xp = max(x, 0.0)
        acc = -xp ** 1.5 - b * xp ** exponent * v
        return [v, min(acc, 0.0) if limit_damping else acc]

    def separated(t, y):
        return y[0] if t > 1e-9 else 1.0

    separated.terminal, separated.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 200.0), [0.0, 1.0], events=separated, rtol=1e-10, atol=1e-13, max_step=0.01)
    if len(sol.y_events[0]) == 0:  # so overdamped that it has not come apart: e -> 0
        return 0.0
    return float(-sol.y_events[0][0][1])


def tsuji_restitution(a: float) -> float:
    """Restitution of x'' = -x^(3/2) - a x^(1/4) x' with the force never attractive: the
    dimensionless Hertz impact with Tsuji damping.  For YADE's Mindlin law with
    ``betan = beta``: a = 2 beta sqrt(3/2)."""
    return damped_hertz_restitution(a, 0.25, True)


@functools.lru_cache(maxsize=256)
def tsuji_damping_ratio(restitution: float) -> float:
    """beta for YADE's ``Ip2_FrictMat_FrictMat_MindlinPhys(betan=beta)`` giving ``restitution``
    exactly (in the limit of small time steps); c_n = 2 beta sqrt(m* k_n)."""
    if not 0.0 < restitution <= 1.0:
        raise ValueError(f"restitution must be in (0, 1], got {restitution}")
    if restitution == 1.0:
        return 0.0
    return float(brentq(lambda b: tsuji_restitution(2.0 * b * math.sqrt(1.5)) - restitution, 0.0, 10.0, xtol=1e-13))


def linear_clipped_restitution(nominal_restitution: float) -> float:
    """Measured e of a linear spring-dashpot whose force is never attractive, for the nominal
    e_in = exp(-gamma t_c) used to set k_n and c_n (YADE's viscoelastic law).  Exact:
    the contact ends when k x + c x' = 0, at omega_d t* = pi - atan2(2 gamma omega_d,
    omega_d^2 - gamma^2)."""
    if nominal_restitution >= 1.0:
        return 1.0
    wd = math.pi
    g = -math.log(nominal_restitution)
    theta = math.pi - math.atan2(2.0 * g * wd, wd ** 2 - g ** 2)
    t = theta / wd
    return float(-math.exp(-g * t) * (wd * math.cos(theta) - g * math.sin(theta)) / wd)


# With k_n and c_n tied to t_c as YADE does, the damping ratio stays below critical, and the
# clipped contact cannot return less than this (-> exp(-2) = 0.135 as e_in -> 0).
VISCOELASTIC_MIN_RESTITUTION = 0.14


@functools.lru_cache(maxsize=256)
def viscoelastic_input_restitution(restitution: float) -> float:
    """e_in to give YADE's ``ViscElMat(en=e_in)`` so that the measured e equals ``restitution``.
    Reachable for restitution >= ``VISCOELASTIC_MIN_RESTITUTION``."""
    if not VISCOELASTIC_MIN_RESTITUTION <= restitution <= 1.0:
        raise ValueError(f"restitution {restitution} is outside what the viscoelastic law can give "
                         f"([{VISCOELASTIC_MIN_RESTITUTION}, 1]; use hertz_mindlin below)")
    if restitution >= 1.0:
        return 1.0
    return float(brentq(lambda e: linear_clipped_restitution(e) - restitution, 1e-12, 1.0 - 1e-15, xtol=1e-15))


def viscoelastic_stiffness(m_eff, contact_time, nominal_restitution):
    """(k_n [N/m], c_n [N s/m]) that YADE's viscoelastic law uses for one pair."""
    ln_e = math.log(nominal_restitution)
    return (m_eff * (math.pi ** 2 + ln_e ** 2) / contact_time ** 2, -2.0 * m_eff * ln_e / contact_time)


# --------------------------------------------------------------------------- pair rules


def pair_restitution(mat_i, mat_j) -> float:
    """Restitution of a pair of materials: the smaller of the two (the lossier surface governs)."""
    return min(mat_i.restitution, mat_j.restitution)


def pair_friction(mat_i, mat_j) -> float:
    """Friction of a pair of materials: the smaller of the two (YADE's FrictMat convention)."""
    return min(mat_i.friction, mat_j.friction)


# --------------------------------------------------------------------------- the scene's numbers


def reference_speed(scene) -> float:
    """Impact speed [m/s] used where a law needs one: ``contact.reference_speed``, else the
    speed of a fall from the middle of the insertion volume onto the floor, sqrt(g (z_b + z_t))."""
    if scene.contact.reference_speed > 0:
        return scene.contact.reference_speed
    return math.sqrt(scene.gravity * (scene.insertion.z_bottom + scene.insertion.z_top))


def _extreme_particles(scene):
    from .psd import diameter_bounds, moment

    out = []
    for c in scene.powder.components:
        lo, hi = diameter_bounds(c.size_distribution)
        out.append((c, scene.materials[c.material], lo / 2, moment(c.size_distribution, 1) / 2))
    return out


def viscoelastic_contact_time(scene) -> float:
    """t_c [s]: ``contact.contact_time``, else the Hertz contact time of two mean particles of
    the first component at ``reference_speed`` (so that both laws are about equally stiff)."""
    if scene.contact.contact_time > 0:
        return scene.contact.contact_time
    _, mat, _, r_mean = _extreme_particles(scene)[0]
    m = sphere_mass(r_mean, mat.density)
    E_eff = effective_modulus(mat.youngs_modulus, mat.poisson_ratio, mat.youngs_modulus, mat.poisson_ratio)
    return hertz_contact_time(effective_mass(m, m), effective_radius(r_mean, r_mean), E_eff, reference_speed(scene))


def scene_rayleigh_time(scene) -> float:
    """Smallest Rayleigh time [s] over the components' smallest particles."""
    return min(rayleigh_time_step(r_min, m.density, m.youngs_modulus, m.poisson_ratio)
               for _, m, r_min, _ in _extreme_particles(scene))


# --------------------------------------------------------------------------- the discrete impact

RESTITUTION_TOLERANCE = 0.004
"""Largest relative restitution error |e_measured / e - 1| the time-step rule allows, at the
worst contact-start phase (0.4 %: inside the 0.5 % that the verification tests demand)."""

WALL_RADIUS_FACTOR = 0.5
"""YADE's ``Ig2_Box_Sphere_ScGeom`` gives a sphere on a box refR1 = refR2 = R, so Hertz-Mindlin
uses R_e = R/2 against the floor and walls (Hertz's sphere on a plane has R_e = R): the
contact is softer, 2^(1/5) = 1.149 times longer and deeper; the restitution does not change."""

_FIRST_OVERLAPS = (np.arange(32) + 0.5) / 32
_STEP_CAP = 0.5


def hertz_time_scale(m_eff, R_eff, E_eff, speed):
    """T = delta_0 / v with delta_0 = (m* v^2 / (4/3 E* sqrt(R_e)))^(2/5) [s], the unit of time
    of the dimensionless Hertz impact; the elastic contact lasts 3.218 T."""
    return (m_eff * speed ** 2 / (4.0 / 3.0 * E_eff * math.sqrt(R_eff))) ** 0.4 / speed


def _dimensionless_normal_force(law, restitution):
    """f(x, u) >= 0 of the dimensionless impact, x = overlap, u = dx/dt (x(0) = 0, u(0) = 1).
    hertz_mindlin: x^(3/2) + a x^(1/4) u (unit of time T, ``hertz_time_scale``);
    viscoelastic: (pi^2 + g^2) x + 2 g u, g = -ln e_in (unit of time t_c)."""
    if law == "hertz_mindlin":
        a = 2.0 * tsuji_damping_ratio(restitution) * math.sqrt(1.5)
        return lambda x, u: np.maximum(x ** 1.5 + a * x ** 0.25 * u, 0.0)
    if law == "viscoelastic":
        g = -math.log(viscoelastic_input_restitution(restitution))
        w2 = math.pi ** 2 + g ** 2
        return lambda x, u: np.maximum(w2 * x + 2.0 * g * u, 0.0)
    raise ValueError(f"law must be 'hertz_mindlin' or 'viscoelastic', got {law!r}")


def leapfrog_restitution(law, restitution, step, first_overlaps=_FIRST_OVERLAPS) -> np.ndarray:
    """Restitution that YADE's integration gives for a normal impact with time step ``step``
    (dimensionless: dt / T for hertz_mindlin, dt / t_c for viscoelastic), one value per
    contact-start phase: ``first_overlaps`` is the overlap at the first step in contact, in
    units of v dt, in (0, 1].

    The scheme is YADE's: the force at step n uses the overlap x_n and the velocity of the
    half step before, u_(n-1/2) (``NewtonIntegrator`` leapfrog; Mindlin and ViscEl laws take
    the bodies' current, half-step velocities), is clipped at 0, and is absent while x_n < 0.
    The contact start at a random point within a step and the half-step velocity in the
    dashpot make the error first order in dt, and largest at low e.  It reproduces the e
    that YADE measures to 1e-6 (``tests/test_contact_laws.py``)."""
    f = _dimensionless_normal_force(law, restitution)
    x = np.asarray(first_overlaps, float) * step
    u = np.ones_like(x)
    out = np.full(x.shape, np.nan)
    for _ in range(int(20.0 / step) + 100):
        force = np.where(x >= 0.0, f(np.maximum(x, 0.0), u), 0.0)
        apart = (force == 0.0) & (u < 0.0)
        out = np.where(np.isnan(out) & apart, -u, out)
        if not np.isnan(out).any():
            return out
        u = u - force * step
        x = x + u * step
    raise RuntimeError(f"impact did not end (law {law}, e {restitution}, step {step})")


@functools.lru_cache(maxsize=256)
def restitution_step_limit(law: str, restitution: float, tolerance: float = RESTITUTION_TOLERANCE) -> float:
    """Dimensionless step h (see ``leapfrog_restitution``) below which the restitution error
    stays within ``tolerance`` at every contact-start phase (32 sampled); at most 0.5.

    At coarse steps (e >= 0.8, about 20 steps per contact) the error wiggles with h; h is
    the first crossing of ``tolerance`` going up from small steps."""
    if restitution >= 1.0:
        return _STEP_CAP

    def excess(log_h):
        e = leapfrog_restitution(law, restitution, math.exp(log_h))
        return float(np.max(np.abs(e / restitution - 1.0))) - tolerance

    # the error is about proportional to h: start at half the linear estimate, then go up
    h0 = 1e-3
    err0 = excess(math.log(h0)) + tolerance
    lo = math.log(min(_STEP_CAP, 0.5 * h0 * tolerance / max(err0, 1e-12)))
    while excess(lo) > 0:
        lo -= math.log(2.0)
        if lo < math.log(1e-7):
            raise ValueError(f"no time step resolves restitution {restitution} for {law} within {tolerance}")
    step = math.log(1.05)
    while lo + step <= math.log(_STEP_CAP):
        if excess(lo + step) > 0:
            return math.exp(brentq(excess, lo, lo + step, xtol=1e-4))
        lo += step
    return _STEP_CAP


def _smallest_pairs(scene):
    """((m* [kg], R_e [m], E* [Pa], e), ...) of the stiffest, lightest contacts: the smallest
    particles of every pair of components, and of every component on the walls (fixed, so
    m* = m; R_e = ``WALL_RADIUS_FACTOR`` R as in YADE)."""
    parts = _extreme_particles(scene)
    wall = scene.wall_material
    out = []
    for i, (_, mi, ri, _) in enumerate(parts):
        m_i = sphere_mass(ri, mi.density)
        for _, mj, rj, _ in parts[i:]:
            m_j = sphere_mass(rj, mj.density)
            out.append((effective_mass(m_i, m_j), effective_radius(ri, rj),
                        effective_modulus(mi.youngs_modulus, mi.poisson_ratio, mj.youngs_modulus, mj.poisson_ratio),
                        pair_restitution(mi, mj)))
        out.append((m_i, WALL_RADIUS_FACTOR * ri,
                    effective_modulus(mi.youngs_modulus, mi.poisson_ratio, wall.youngs_modulus, wall.poisson_ratio),
                    pair_restitution(mi, wall)))
    return out


def restitution_time_step(scene) -> float:
    """Largest time step [s] that keeps every pair's restitution within ``RESTITUTION_TOLERANCE``
    (worst contact-start phase) for impacts up to ``reference_speed``: min over the pairs of
    ``_smallest_pairs`` of h(e) x T, T = ``hertz_time_scale`` at the reference speed
    (hertz_mindlin) or t_c (viscoelastic), h = ``restitution_step_limit``."""
    law = scene.contact.law
    pairs = _smallest_pairs(scene)
    if law == "viscoelastic":
        tc = viscoelastic_contact_time(scene)
        return min(restitution_step_limit(law, e) * tc for *_, e in pairs)
    v = reference_speed(scene)
    return min(restitution_step_limit(law, e) * hertz_time_scale(m, R, E, v) for m, R, E, e in pairs)


def scene_time_step(scene) -> float:
    """The time step [s] of the scene's ``time_step`` rule.

    ``fixed``: ``value``.  ``rayleigh`` / ``contact_time``: the smaller of ``fraction`` x T_R
    (smallest particle) or x t_c, and ``restitution_time_step``, the step that resolves the
    dashpot.  The second matters at low restitution only.  YADE's integration loses (or, for
    ViscEl, gains) restitution in proportion to dt (``leapfrog_restitution``), and far more at
    low e: Hertz-Mindlin, p-p, v = 1 m/s, dt = 0.1 T_R: e = 0.8 -> -0.41 %, 0.5 -> -1.8 %,
    0.1 -> -15 %; ViscEl at dt = t_c/50: e = 0.8 -> -0.42 %, 0.5 -> -1.9 %, 0.2 -> -9.9 %
    (worst of 8 contact-start phases; the mean over phases is 3-5 times smaller at e = 0.8;
    ``benchmarks/restitution.py``).  The steps within 0.4 % at every phase
    (``restitution_step_limit``), h = dt/T for Hertz-Mindlin (T = ``hertz_time_scale``; the
    elastic contact lasts 3.218 T) and dt/t_c for ViscEl:

        e              0.1     0.2     0.5     0.8     0.9
        Hertz-Mindlin  0.0051  0.0095  0.038   0.14    0.21
        ViscEl         -       0.00077 0.0038  0.017   0.033

    The reference scene (PA12_soft, e = 0.8, d_min = 35 um, 0.147 m/s) gets 0.134 T_R from
    the dashpot, so its 0.1 T_R stands; e = 0.5 there needs 0.035 T_R, e = 0.1 0.0047 T_R.
    ViscEl at its default t_c/50 gets t_c/59 for e = 0.8."""
    rule = scene.time_step
    if rule.rule == "fixed":
        return rule.value
    if rule.rule == "contact_time":
        base = rule.fraction * viscoelastic_contact_time(scene)
    else:
        base = rule.fraction * scene_rayleigh_time(scene)
    return min(base, restitution_time_step(scene))


def ke_star_scale(scene) -> float:
    """N-independent energy scale m_mean g d_mean [J] of KE* = KE / (N m_mean g d_mean)."""
    from .psd import component_number_fractions, mean_particle_volume, moment

    f = component_number_fractions(scene.powder)
    m_mean = sum(fi * mean_particle_volume(c.size_distribution) * scene.materials[c.material].density
                 for fi, c in zip(f, scene.powder.components))
    d_mean = sum(fi * moment(c.size_distribution, 1) for fi, c in zip(f, scene.powder.components))
    return float(m_mean * scene.gravity * d_mean)
