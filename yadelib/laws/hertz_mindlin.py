"""Hertz-Mindlin with Tsuji damping (seed eq. 3.2-3.3): ``contact.law = "hertz_mindlin"``.

  F_n = 4/3 E* sqrt(R_e) delta^(3/2) + c_n v_n,   c_n = 2 beta sqrt(m* k_n),  k_n = 2 E* sqrt(R_e delta)
  F_t: incremental spring k_t = 8 G* sqrt(R_e delta) with history, Coulomb limit |F_t| <= mu |F_n|.

This damping scales as sqrt(m*) delta^(1/4) (Tsuji et al. 1992), so the restitution e depends
on beta alone, not on size, speed or stiffness; beta(e) is found from the exact
dimensionless equation of motion x'' = -x^(3/2) - a x^(1/4) x', a = 2 sqrt(3/2) beta
(``tsuji_alpha``), whose force is never attractive (``tsuji_damping_ratio``).  YADE's own ``en``
input uses an approximate closed form that misses e near 1 (e_in = 0.99 gives 0.979), so the
law is given ``betan``.

YADE: ``FrictMat`` + ``Ip2_FrictMat_FrictMat_MindlinPhys(betan, betas, frictAngle)`` +
``Law2_ScGeom_MindlinPhys_Mindlin``; pair values (``contact.pair_restitution`` /
``pair_friction``) through MatchMakers.

LAMMPS (``yadelib/lammps.py`` has the full table of where each number comes from), two forms:
  "granular_tsuji" (default; the law YADE runs): ``pair_style granular``, per type pair and
  wall ``hertz kn e_in damping tsuji tangential mindlin/force kt xgammat mu limit_damping`` with
  kn = 4/3 E*, kt = 8 G*, xgammat = sqrt(4 G*/E*) (= sqrt(k_s/k_n) of YADE's k_n = 2 E* a_c,
  k_s = 8 G* a_c: YADE's betas = betan),
  and e_in the input whose LAMMPS polynomial (``lammps_tsuji_alpha``) equals a(e).
  "hertz_history" (the seed's eq. 3.2-3.3 as written): ``pair_style gran/hertz/history kn kt
  gamma_n gamma_t mu 1``; its damping scales as m* sqrt(delta), so gamma_n is calibrated for
  two mean particles (wall: one on the plane) at ``contact.reference_speed``; one global set,
  so the powder must be of one material.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .. import contact
from .base import ContactLaw


# --------------------------------------------------------------------------- the impact


def tsuji_alpha_of_beta(beta: float) -> float:
    """a = 2 sqrt(3/2) beta: the damping of the dimensionless impact x'' = -x^1.5 - a x^0.25 x'
    for YADE's c_n = 2 beta sqrt(m* k_n) (k_n = 2 E* sqrt(R_e delta), time unit
    ``contact.hertz_time_scale``); LAMMPS' ``damping tsuji`` alpha is this a."""
    return 2.0 * math.sqrt(1.5) * beta


def tsuji_restitution(a: float) -> float:
    """Restitution of x'' = -x^(3/2) - a x^(1/4) x' with the force never attractive: the
    dimensionless Hertz impact with Tsuji damping (a = ``tsuji_alpha_of_beta``)."""
    return contact.damped_hertz_restitution(a, 0.25, True)


@functools.lru_cache(maxsize=256)
def tsuji_damping_ratio(restitution: float) -> float:
    """beta for YADE's ``Ip2_FrictMat_FrictMat_MindlinPhys(betan=beta)`` giving ``restitution``
    exactly (in the limit of small time steps); c_n = 2 beta sqrt(m* k_n)."""
    if not 0.0 < restitution <= 1.0:
        raise ValueError(f"restitution must be in (0, 1], got {restitution}")
    if restitution == 1.0:
        return 0.0
    return float(brentq(lambda b: tsuji_restitution(tsuji_alpha_of_beta(b)) - restitution, 0.0, 10.0, xtol=1e-13))


def tsuji_alpha(restitution: float) -> float:
    """a that gives ``restitution`` in x'' = -x^1.5 - a x^0.25 x' (clipped force)."""
    return tsuji_alpha_of_beta(tsuji_damping_ratio(restitution))


# --------------------------------------------------------------------------- LAMMPS numbers


def lammps_tsuji_alpha(e_input: float) -> float:
    """alpha(e) of LAMMPS 2021 ``damping tsuji`` (its fitted polynomial, pair_granular.cpp)."""
    c = e_input
    return (1.2728 - 4.2783 * c + 11.087 * c ** 2 - 22.348 * c ** 3 + 27.467 * c ** 4
            - 18.022 * c ** 5 + 4.8218 * c ** 6)


TSUJI_MIN_RESTITUTION = tsuji_restitution(lammps_tsuji_alpha(0.0))
"""e at alpha(0), the lowest restitution LAMMPS' ``damping tsuji`` polynomial can give."""


@functools.lru_cache(maxsize=256)
def tsuji_input_restitution(restitution: float) -> float:
    """The number to give LAMMPS ``damping tsuji`` so that the restitution is ``restitution``
    (inverse of ``lammps_tsuji_alpha`` at ``tsuji_alpha(restitution)``; e = 1 gives 1.0,
    whose alpha = 3e-4 means e = 0.9996)."""
    if not 0.0 < restitution <= 1.0:
        raise ValueError(f"restitution must be in (0, 1], got {restitution}")
    alpha = tsuji_alpha(restitution)
    if alpha > lammps_tsuji_alpha(0.0):
        raise ValueError(f"restitution {restitution} is below what LAMMPS' damping tsuji can give "
                         f"({TSUJI_MIN_RESTITUTION:.4f}, its alpha(0) = {lammps_tsuji_alpha(0.0)})")
    if alpha <= lammps_tsuji_alpha(1.0):
        return 1.0
    return float(brentq(lambda c: lammps_tsuji_alpha(c) - alpha, 0.0, 1.0, xtol=1e-14))


def hertz_history_overlap_scale(kn, r_eff, m_eff, speed):
    """X = (m* v^2 / (kn sqrt(R_e)))^(2/5) [m], the overlap scale of the impact."""
    return (m_eff * speed ** 2 / (kn * math.sqrt(r_eff))) ** 0.4


def hertz_history_b(gamma_n, kn, r_eff, m_eff, speed) -> float:
    """Dimensionless damping b = gamma_n sqrt(R_e X) X / v of gran/hertz/history."""
    X = hertz_history_overlap_scale(kn, r_eff, m_eff, speed)
    return gamma_n * math.sqrt(r_eff * X) * X / speed


@functools.lru_cache(maxsize=64)
def _hertz_history_b_for(restitution: float) -> float:
    if restitution >= 1.0:
        return 0.0
    f = lambda b: contact.damped_hertz_restitution(b, 0.5, False) - restitution  # noqa: E731
    hi = 1.0
    while f(hi) > 0:
        hi *= 2.0
        if hi > 1e4:
            raise ValueError(f"restitution {restitution} is out of reach of gran/hertz/history")
    return float(brentq(f, 0.0, hi, xtol=1e-13))


def hertz_history_gamma_n(restitution, kn, r_eff, m_eff, speed) -> float:
    """gamma_n [1/(m s)] of gran/hertz/history that gives ``restitution`` for a pair with
    R_e, m* hitting at ``speed`` (the force is not limited, as in that LAMMPS style)."""
    b = _hertz_history_b_for(float(restitution))
    X = hertz_history_overlap_scale(kn, r_eff, m_eff, speed)
    return b * speed / (math.sqrt(r_eff * X) * X)


def hertz_history_restitution(gamma_n, kn, r_eff, m_eff, speed) -> float:
    """e of gran/hertz/history for one pair and impact speed (depends on both)."""
    return contact.damped_hertz_restitution(hertz_history_b(gamma_n, kn, r_eff, m_eff, speed), 0.5, False)


def _curved_wall_radius(mat_j, wall, wall_radius) -> float:
    """``wall_radius`` [m] of ``lammps_parameters``, checked: a curved LAMMPS wall is a wall
    (``mat_j`` None) expressing one of YADE's wall bodies (``wall``)."""
    if wall_radius and (mat_j is not None or wall is None):
        raise ValueError(f"wall_radius {wall_radius!r} is the radius of a curved wall: it needs mat_j=None and a wall "
                         f"body (got mat_j={mat_j!r}, wall={wall!r})")
    return wall_radius


@dataclass(frozen=True)
class ContactParameters:
    """LAMMPS numbers of one contact (type pair or type-wall), SI.

    kn = 4/3 E* [Pa], kt = 8 G* [Pa], restitution e and friction mu of the pair, damping:
    ``tsuji_input`` (granular_tsuji) or ``gamma_n`` [1/(m s)] (hertz_history), tangential/normal
    damping ratio ``xgammat``; ``r_eff``, ``m_eff`` of the calibration pair (hertz_history)."""

    kn: float
    kt: float
    restitution: float
    friction: float
    xgammat: float
    tsuji_input: float = 0.0
    gamma_n: float = 0.0
    r_eff: float = 0.0
    m_eff: float = 0.0

    def granular_args(self) -> str:
        return (f"hertz {self.kn:.17g} {self.tsuji_input:.17g} damping tsuji "
                f"tangential mindlin/force {self.kt:.17g} {self.xgammat:.17g} {self.friction:.17g} limit_damping")

    def hertz_history_args(self) -> str:
        return (f"{self.kn:.17g} {self.kt:.17g} {self.gamma_n:.17g} {self.xgammat * self.gamma_n:.17g} "
                f"{self.friction:.17g} 1")


# --------------------------------------------------------------------------- the law


class HertzMindlin(ContactLaw):
    name = "hertz_mindlin"
    lammps_forms = ("granular_tsuji", "hertz_history")

    def dimensionless_normal_force(self, restitution):
        """x^(3/2) + a x^(1/4) u, a = ``tsuji_alpha``; unit of time ``contact.hertz_time_scale``."""
        a = tsuji_alpha(restitution)
        return lambda x, u: np.maximum(x ** 1.5 + a * x ** 0.25 * u, 0.0)

    def impact_time_unit(self, scene, m_eff, R_eff, E_eff, speed):
        return contact.hertz_time_scale(m_eff, R_eff, E_eff, speed)

    # ------------------------------------------------------------------ YADE
    def yade_material(self, scene, material, label):
        from yade.wrapper import FrictMat

        return FrictMat(young=material.youngs_modulus, poisson=material.poisson_ratio, density=material.density,
                        frictionAngle=math.atan(material.friction), label=label)

    def yade_functors(self, scene, pair_table):
        from yade.wrapper import Ip2_FrictMat_FrictMat_MindlinPhys, Law2_ScGeom_MindlinPhys_Mindlin, MatchMaker

        beta = pair_table(lambda a, b: tsuji_damping_ratio(contact.pair_restitution(a, b)))
        ip2 = Ip2_FrictMat_FrictMat_MindlinPhys(
            betan=MatchMaker(matches=beta), betas=MatchMaker(matches=beta),
            frictAngle=MatchMaker(matches=pair_table(lambda a, b: math.atan(contact.pair_friction(a, b)))))
        return ip2, Law2_ScGeom_MindlinPhys_Mindlin()

    # ------------------------------------------------------------------ LAMMPS
    def lammps_check(self, scene, form):
        problems = []
        powder_materials = sorted({c.material for c in scene.powder.components})
        if form == "hertz_history" and len(powder_materials) > 1:
            problems.append(("powder.components", powder_materials,
                             "gran/hertz/history has one global set of coefficients (and one gamma_n): the powder "
                             "must be of one material (use pair='granular_tsuji' for mixtures)"))
        if form == "granular_tsuji":
            for name in scene.material_names:
                e = scene.materials[name].restitution
                if tsuji_alpha(e) > lammps_tsuji_alpha(0.0):
                    problems.append((f"materials.{name}.restitution", e,
                                     f"must be >= {TSUJI_MIN_RESTITUTION:.4f} with LAMMPS damping tsuji (its "
                                     f"polynomial's alpha(0) = {lammps_tsuji_alpha(0.0)} is the most it damps)"))
        return problems

    def lammps_parameters(self, scene, mat_i, mat_j=None, form="granular_tsuji", speed=None, wall=None,
                          wall_radius=0.0):
        """``ContactParameters`` of materials ``mat_i``-``mat_j`` (``mat_j`` None: a particle of
        ``mat_i`` against the wall, whose material is ``box.wall_material``; LAMMPS' wall is a
        sphere-plane contact, R_e = R, m* = m).  ``speed`` for the hertz_history calibration
        defaults to ``contact.reference_speed``.

        ``wall`` ("box", "facet"; None: the plane as Hertz has it) makes the wall's numbers
        express YADE's contact with that wall body (``contact.yade_wall_radii``: R* = f R): kn and
        kt times sqrt(f), so that LAMMPS' kn sqrt(R delta) delta is YADE's 4/3 E* sqrt(f R)
        delta^1.5 (and the tangential stiffness, the Tsuji dashpot sqrt(m* k) and so the
        restitution follow).

        ``wall_radius`` [m] (0: a flat LAMMPS wall) is the radius Rc of the LAMMPS wall's curved
        face, a ``region cylinder ... side out`` (the roller), where LAMMPS takes R_L = R / c for R
        (``contact.lammps_wall_curvature_factor``: c = (R + 2 Rc) / (2 Rc)): kn and kt get a further
        sqrt(c), c at R_m, the number-mean radius of ``mat_i``'s particles
        (``contact.material_mean_radius``), so the contact is YADE's at R_m only (hertz_history:
        gamma_n is calibrated on R_m / c, the R its dashpot sqrt(R_L delta) takes)."""
        wall_radius = _curved_wall_radius(mat_j, wall, wall_radius)
        a = scene.materials[mat_i]
        b = scene.materials[mat_j if mat_j is not None else scene.box.wall_material]
        E = contact.effective_modulus(a.youngs_modulus, a.poisson_ratio, b.youngs_modulus, b.poisson_ratio)
        G = contact.effective_shear_modulus(a.youngs_modulus, a.poisson_ratio, b.youngs_modulus, b.poisson_ratio)
        e, mu = contact.pair_restitution(a, b), contact.pair_friction(a, b)
        kn, kt = 4.0 / 3.0 * E, 8.0 * G
        c = 1.0  # the curved LAMMPS wall's R / R_L at the mean radius
        if mat_j is None and wall is not None:
            s = math.sqrt(contact.yade_wall_radii(wall)[0])
            kn, kt = s * kn, s * kt
        if wall_radius:
            c = contact.lammps_wall_curvature_factor(contact.material_mean_radius(scene, mat_i), wall_radius)
            kn, kt = math.sqrt(c) * kn, math.sqrt(c) * kt
        xgammat = math.sqrt(4.0 * G / E)
        if form == "granular_tsuji":
            return ContactParameters(kn=kn, kt=kt, restitution=e, friction=mu, xgammat=xgammat,
                                     tsuji_input=tsuji_input_restitution(e))
        if form != "hertz_history":
            raise ValueError(f"pair must be one of {self.lammps_forms}, got {form!r}")
        v = contact.reference_speed(scene) if speed is None else speed
        ri = contact.material_mean_radius(scene, mat_i)
        mi = contact.sphere_mass(ri, a.density)
        if mat_j is None:
            r_eff, m_eff = ri / c, mi
        else:
            rj = contact.material_mean_radius(scene, mat_j)
            r_eff, m_eff = contact.effective_radius(ri, rj), contact.effective_mass(mi, contact.sphere_mass(rj, b.density))
        return ContactParameters(kn=kn, kt=kt, restitution=e, friction=mu, xgammat=xgammat,
                                 gamma_n=hertz_history_gamma_n(e, kn, r_eff, m_eff, v), r_eff=r_eff, m_eff=m_eff)

    def lammps_pair_commands(self, form, setup):
        if form == "granular_tsuji":
            return [("pair_style", "granular", "")] + [
                ("pair_coeff", f"{i} {j} {c.granular_args()}", f"e = {c.restitution:g} -> tsuji input {c.tsuji_input:.6f}")
                for (i, j), c in setup.pair_coeffs.items()]
        (t,) = setup.wall_coeffs  # one powder material (lammps_check)
        c = setup.pair_coeffs[(t, t)]
        return [("pair_style", f"gran/hertz/history {c.hertz_history_args()}",
                 f"gamma_n for e = {c.restitution:g} at {contact.reference_speed(setup.scene):.4g} m/s, "
                 f"R_e = {c.r_eff:.4g} m"), ("pair_coeff", "* *", "")]

    def lammps_wall_args(self, form, parameters):
        if form == "granular_tsuji":
            return f"granular {parameters.granular_args()}"
        return f"hertz/history {parameters.hertz_history_args()}"


LAW = HertzMindlin()
