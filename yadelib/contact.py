"""Contact formulas that do not depend on the contact law; no engine needed.

Pair quantities (seed eq. 3.2-3.3; SI units):
  shear modulus          G = E / (2 (1 + nu))                                      [Pa]
  effective modulus      E* = [ (1 - nu_i^2)/E_i + (1 - nu_j^2)/E_j ]^-1        [Pa]
  effective shear mod.   G* = [ 2(2 - nu_i)(1 + nu_i)/E_i + 2(2 - nu_j)(1 + nu_j)/E_j ]^-1  [Pa]
  effective radius       R_e = R_i R_j / (R_i + R_j)     (sphere on a plane: R_e = R)  [m]
  effective mass         m* = m_i m_j / (m_i + m_j)      (sphere on a fixed wall: m* = m) [kg]

Hertz theory (elastic contact time, peak overlap, the impact's unit of time), the
dimensionless damped Hertz impact (``damped_hertz_restitution``), the pair rules for e and
mu, the Rayleigh time of the smallest particle
  T_R = pi R_min sqrt(rho / G) / (0.1631 nu + 0.8766)   [s],
the scene's stiffest, lightest contacts (``smallest_pairs``) and the collider's Verlet
distance.  What a law adds (its forces, its YADE and LAMMPS objects, its time-step limit)
is in ``yadelib.laws``; the time-step rule is ``yadelib.laws.scene_time_step``.
"""
from __future__ import annotations

import math

from scipy.integrate import solve_ivp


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


def shear_modulus(youngs_modulus, poisson_ratio):
    """G = E / (2 (1 + nu)) [Pa] of an isotropic elastic solid."""
    return youngs_modulus / (2.0 * (1.0 + poisson_ratio))


def rayleigh_time_step(radius, density, youngs_modulus, poisson_ratio):
    """Rayleigh time T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) [s], G = ``shear_modulus``."""
    G = shear_modulus(youngs_modulus, poisson_ratio)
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
    exponent 0.25: Tsuji damping (YADE's Mindlin with betan, LAMMPS ``damping tsuji``;
    ``yadelib.laws.hertz_mindlin``);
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


def extreme_particles(scene):
    """((component, material, r_min [m], number-mean r [m]), ...) per powder component."""
    from .psd import diameter_bounds, moment

    out = []
    for c in scene.powder.components:
        lo, hi = diameter_bounds(c.size_distribution)
        out.append((c, scene.materials[c.material], lo / 2, moment(c.size_distribution, 1) / 2))
    return out


def scene_rayleigh_time(scene) -> float:
    """Smallest Rayleigh time [s] over the components' smallest particles."""
    return min(rayleigh_time_step(r_min, m.density, m.youngs_modulus, m.poisson_ratio)
               for _, m, r_min, _ in extreme_particles(scene))


# --------------------------------------------------------------------------- the stiffest contacts

RESTITUTION_TOLERANCE = 0.004
"""Largest relative restitution error |e_measured / e - 1| the time-step rule allows, at the
worst contact-start phase (0.4 %: inside the 0.5 % that the verification tests demand)."""

YADE_WALL_RADII = {"box": (1.0, 1.0), "facet": (2.0, 1.0)}
"""(refR1, refR2) / R that YADE 2023.02a's geometry functors give a sphere of radius R against a
wall body: ``Ig2_Box_Sphere_ScGeom`` (the floor, a walled box's sides) R and R,
``Ig2_Facet_Sphere_ScGeom`` (the recoater's tool, a dosing column's walls) 2R and R.
``Ip2_FrictMat_FrictMat_MindlinPhys`` builds the contact from them once, at its first step:
R* = R1 R2 / (R1 + R2) in kno = 4/3 E* sqrt(R*), kso = 4 G sqrt(R*) / (2 - nu) and the DMT
adhesion 4 pi gamma R*, and the rolling cap eta (R1 + R2)/2 |F_n| (eta one number for every
contact); ``yade_wall_radii``.  Hertz's sphere on a plane has R* = R; no parameter of these
functors gives it (measured: ``yadelib.impact.yade_wall_contact``).  A roller is flat facets in
YADE too (R* = 2R/3 on a face), a curved wall in LAMMPS (``lammps_wall_curvature_factor``)."""


def yade_wall_radii(kind: str) -> tuple:
    """(R* / R, R_mean / R) of YADE's contact of a sphere of radius R with a wall body of
    ``kind`` ("box": 1/2, 1; "facet": 2/3, 3/2): the effective radius of its Hertz stiffness and
    adhesion, and the radius its rolling cap eta R_mean |F_n| takes (``YADE_WALL_RADII``)."""
    try:
        a, b = YADE_WALL_RADII[kind]
    except KeyError:
        raise ValueError(f"wall kind must be one of {sorted(YADE_WALL_RADII)}, got {kind!r}") from None
    return a * b / (a + b), (a + b) / 2.0


LAMMPS_CYLINDER_CURVATURE = 2.0
"""rwall / Rc that LAMMPS gives the curved face of a ``region cylinder`` of radius Rc, ``side out``
(``RegCylinder::surface_exterior``: ``crad = 2.0 * radius``, "radius of curvature for granular";
its flat end caps and a ``block`` give 0).  ``fix wall/gran/region`` passes it as ``rwall`` to
``FixWallGran::granular``/``hertz_history``, which take R_L = R rwall / (R + rwall) for the sphere's
R (R for rwall = 0).  Measured on Debian 12's LAMMPS 29 Sep 2021 - Update 2 (a sphere resting on
a 100 um cylinder: R_L / R = 2Rc / (R + 2Rc) to 6 digits, ``tests/test_roller_contact.py``);
the 2 makes R_L the mean-curvature radius, 1/R_L = 1/R + 1/(2Rc), of a sphere on a cylinder."""


def lammps_wall_effective_radius(radius: float, wall_radius: float = 0.0) -> float:
    """R_L [m] that LAMMPS' granular wall takes for a sphere of ``radius`` [m] on a wall of
    ``wall_radius`` [m]: a ``region cylinder ... side out`` of that radius (rwall = 2 Rc,
    ``LAMMPS_CYLINDER_CURVATURE``), R_L = 2 R Rc / (R + 2 Rc); ``wall_radius`` 0: a flat wall (a
    plane, a block, a cylinder's end cap), R_L = R."""
    if wall_radius < 0 or not math.isfinite(wall_radius):
        raise ValueError(f"wall_radius must be a finite number >= 0 [m] (0: a flat wall), got {wall_radius!r}")
    if wall_radius == 0:
        return radius
    rwall = LAMMPS_CYLINDER_CURVATURE * wall_radius
    return radius * rwall / (radius + rwall)


def lammps_wall_curvature_factor(radius: float, wall_radius: float = 0.0) -> float:
    """c = R / R_L = (R + 2 Rc) / (2 Rc) [-] (``lammps_wall_effective_radius``; 1 for a flat wall):
    how much smaller LAMMPS' curved wall makes the effective radius of a sphere of ``radius`` [m]
    than its flat wall does.  The LAMMPS roller's numbers are those of a flat wall times this c
    at the powder's mean radius (``HertzMindlin.lammps_parameters(wall_radius=...)``)."""
    return radius / lammps_wall_effective_radius(radius, wall_radius)


WALL_RADIUS_FACTOR = yade_wall_radii("box")[0]
"""R_e / R = 1/2 of YADE's floor and walls (boxes; ``YADE_WALL_RADII``): Hertz-Mindlin's floor
contact is softer than a sphere on a plane (R_e = R), 2^(1/5) = 1.149 times longer and deeper;
the restitution does not change."""

def hertz_time_scale(m_eff, R_eff, E_eff, speed):
    """T = delta_0 / v with delta_0 = (m* v^2 / (4/3 E* sqrt(R_e)))^(2/5) [s], the unit of time
    of the dimensionless Hertz impact; the elastic contact lasts 3.218 T."""
    return (m_eff * speed ** 2 / (4.0 / 3.0 * E_eff * math.sqrt(R_eff))) ** 0.4 / speed


def smallest_pairs(scene):
    """((m* [kg], R_e [m], E* [Pa], e), ...) of the stiffest, lightest contacts: the smallest
    particles of every pair of components, and of every component on the walls (fixed, so
    m* = m; R_e = ``WALL_RADIUS_FACTOR`` R as in YADE)."""
    parts = extreme_particles(scene)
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


def ke_star_scale(scene) -> float:
    """N-independent energy scale m_mean g d_mean [J] of KE* = KE / (N m_mean g d_mean)."""
    from .psd import component_number_fractions, mean_particle_volume, moment

    f = component_number_fractions(scene.powder)
    m_mean = sum(fi * mean_particle_volume(c.size_distribution) * scene.materials[c.material].density
                 for fi, c in zip(f, scene.powder.components))
    d_mean = sum(fi * moment(c.size_distribution, 1) for fi, c in zip(f, scene.powder.components))
    return float(m_mean * scene.gravity * d_mean)


def material_mean_radius(scene, material_name) -> float:
    """Number-mean radius [m] of the particles of one material (of the whole powder if none is
    of that material)."""
    from .psd import component_number_fractions, moment

    f = component_number_fractions(scene.powder)
    comps = [(fi, c) for fi, c in zip(f, scene.powder.components) if c.material == material_name]
    if not comps:
        comps = [(fi, c) for fi, c in zip(f, scene.powder.components)]
    w = sum(fi for fi, _ in comps)
    return sum(fi * moment(c.size_distribution, 1) for fi, c in comps) / w / 2.0


# --------------------------------------------------------------------------- neighbour search

VERLET_RADIUS_FRACTION = 0.2
"""The Verlet distance (YADE's ``InsertionSortCollider.verletDist``, LAMMPS' ``neighbor``
skin) is this fraction of the smallest radius ..."""
VERLET_DIAMETER_CAP = 0.05
"""... but at most this fraction of the largest diameter, which keeps every bounding box below
half a period (``config.PERIODIC_MIN_LENGTH``)."""


def verlet_distance(scene) -> float:
    """The Verlet distance [m] of both engines: min(0.2 r_min, 0.05 d_max).  It only sets how
    often the neighbour lists are rebuilt, not which contacts exist."""
    from .psd import powder_diameter_bounds

    d_min, d_max = powder_diameter_bounds(scene.powder)
    return min(VERLET_RADIUS_FRACTION * (d_min / 2), VERLET_DIAMETER_CAP * d_max)
