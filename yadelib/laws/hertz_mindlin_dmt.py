"""Hertz-Mindlin with DMT adhesion and a rolling-torque limit: ``contact.law = "hertz_mindlin_dmt"``.

The elastic, damping and friction parts are those of ``hertz_mindlin`` (Tsuji damping from
the exact impact, ``betan``); this law adds two scene fields:

  ``materials.M.surface_energy`` gamma [J/m^2], default 0: the surface energy of one surface.
      Pair rule: gamma_ij = sqrt(gamma_i gamma_j) (Girifalco-Good / Fowkes geometric mean for
      dispersive surfaces); the work of adhesion is w_ij = 2 gamma_ij and the DMT pull-off force
        F_po = 4 pi gamma_ij R* = 2 pi w_ij R*   (``dmt_pull_off_force``),
      the convention of both engines.  The normal force is F_n = 4/3 E* sqrt(R*) delta^1.5 - F_po
      + dashpot for overlap delta >= 0 and 0 once the spheres part (no force at a gap): a pair
      is pulled off at delta = 0 by a tensile force F_po.
  ``contact.rolling_friction`` mu_r [-], default 0: the rolling torque is elastic (stiffness
      ``rolling_stiffness``) and capped at mu_r R* |F_n|.

YADE 2023.02 (pkg/dem/HertzMindlin.cpp): ``Ip2_FrictMat_FrictMat_MindlinPhys(gamma=...)`` gives
every contact ``adhesionForce`` = 4 pi R gamma, R = R1 R2/(R1 + R2) of the geometry, and
``Law2_ScGeom_MindlinPhys_Mindlin(includeAdhesion=True)`` subtracts it from the Hertz force
while the overlap is >= 0; so YADE's ``gamma`` is the surface energy gamma above.  Its
``gamma`` is one number for every pair (not a MatchMaker): the scene check refuses materials
with different surface energies.  YADE's floor is a box, whose contact has R = R/2 for a
sphere of radius R (``Ig2_Box_Sphere_ScGeom``; ``contact.YADE_WALL_RADII``), so its pull-off from
the floor is 2 pi gamma R, half of a sphere on a plane (4 pi gamma R, which LAMMPS' plane gives;
the LAMMPS runs give their walls YADE's numbers).  Where the net normal force is
attractive YADE limits the dashpot's attraction to ``adhesionForce``; its Coulomb limit with
adhesion is mu (F_po + |F_n|), F_n the net normal force with the dashpot (= mu (F_Hertz - F_damp)
in compression).  Rolling: ``includeMoment=True`` with ``krot`` [N m/rad] (one number) and
``eta``: the bending moment is incremental, M += -krot dtheta, and capped at
eta R_mean |F_n| (R_mean = (R1 + R2)/2, F_n the net normal force); the law gives eta = mu_r/2,
exact (mu_r R* |F_n|) for equal spheres and within 4 % of it for size ratios up to 1.5.
No twisting moment (``ktwist`` = 0).

LAMMPS 29 Sep 2021 (src/GRANULAR/pair_granular.cpp, ``PairGranular::compute``), form
"granular_dmt": ``pair_style granular`` with ``dmt E e_in nu gamma damping tsuji tangential
mindlin/force kt xgammat mu`` [+ ``rolling sds k_roll 0 mu_r``]: Fne = kn a delta - 4 pi gamma R*
(a = sqrt(R* delta), kn = 4/3 mix(E, E, nu, nu)), so LAMMPS' gamma is the same surface energy
and F_po = 4 pi gamma R* (R* = R for LAMMPS' wall, whose numbers ``lammps_parameters(wall=...)``
scales to give YADE's box or facet contact).  The law writes E = 2 E* and nu = 0, which give
kn = 4/3 E* in both the pair and ``fix wall/gran`` (whose E(1 - nu) form differs from the
pair's E(1 - nu^2) except at nu = 0).  No ``limit_damping`` (it sets a negative total normal force
to zero, which would remove the adhesion), so the dashpot may pull at the end of a contact and
the Tsuji input is the one for an unlimited force (``unlimited_tsuji_input_restitution``; the
limited one would give e = 0.791 for 0.8).  Differences from YADE in the same source: the
friction and rolling limits use Fncrit = |Fne + 2 F_pulloff|, the elastic force without the
dashpot, where F_pulloff = 4 pi coh R* reads ``coh``, which that function sets in its JKR block
only: for DMT F_pulloff = 0 and Fncrit = |F_Hertz - F_po| (measured: the rolling limit is
mu_r R* |F_Hertz - F_po|, ``tests/test_adhesion.py``); the dashpot's attraction is not limited.  At gamma = 0 this is still not
YADE's law: YADE's Coulomb limit is mu |F_Hertz + F_damp| clipped at 0, which LAMMPS' ``hertz``
model with ``limit_damping`` has (Fncrit = |Fntot|): form "granular_tsuji" (the ``hertz_mindlin``
pair arguments, + ``rolling sds``), allowed for gamma = 0 only.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from scipy.optimize import brentq

from .. import contact
from .base import LawField, non_negative_number
from .hertz_mindlin import (HertzMindlin, _curved_wall_radius, lammps_tsuji_alpha, tsuji_damping_ratio,
                            tsuji_input_restitution)


# --------------------------------------------------------------------------- the physics


def pair_surface_energy(gamma_i: float, gamma_j: float) -> float:
    """gamma_ij = sqrt(gamma_i gamma_j) [J/m^2]: the pair rule (work of adhesion w_ij = 2 gamma_ij)."""
    return math.sqrt(gamma_i * gamma_j)


def dmt_pull_off_force(gamma: float, r_eff: float) -> float:
    """F_po = 4 pi gamma R* [N] (DMT; = 2 pi w R*, w = 2 gamma): the tensile force that parts a
    pair of effective radius ``r_eff`` [m] with pair surface energy ``gamma`` [J/m^2]."""
    return 4.0 * math.pi * gamma * r_eff


def dmt_zero_force_overlap(gamma: float, r_eff: float, E_eff: float) -> float:
    """delta_0 [m] where 4/3 E* sqrt(R*) delta^1.5 = F_po: the overlap of a pair at rest with no
    load (held by adhesion alone)."""
    return (dmt_pull_off_force(gamma, r_eff) / (4.0 / 3.0 * E_eff * math.sqrt(r_eff))) ** (2.0 / 3.0)


def dmt_oscillation_period(m_eff: float, gamma: float, r_eff: float, E_eff: float) -> float:
    """2 pi sqrt(m* / k0) [s]: the small oscillation of a pair held by adhesion alone about
    ``dmt_zero_force_overlap``, k0 = 2 E* sqrt(R* delta_0) the Hertz tangent stiffness there.
    The time step must resolve it (the stiffest contacts of a bed are still the impacts)."""
    d0 = dmt_zero_force_overlap(gamma, r_eff, E_eff)
    return 2.0 * math.pi * math.sqrt(m_eff / (2.0 * E_eff * math.sqrt(r_eff * d0)))


def bond_number(gamma: float, radius: float, density: float, gravity: float = 9.81) -> float:
    """Bo = F_po / (m g) [-] of two equal spheres of ``radius`` [m]: F_po = 4 pi gamma R/2
    (R* = R/2), m = 4/3 pi R^3 rho; Bo = 3 gamma / (2 rho g R^2)."""
    return dmt_pull_off_force(gamma, radius / 2.0) / (contact.sphere_mass(radius, density) * gravity)


# --------------------------------------------------------------------------- LAMMPS numbers


@functools.lru_cache(maxsize=256)
def unlimited_tsuji_input_restitution(restitution: float) -> float:
    """The LAMMPS ``damping tsuji`` input that gives ``restitution`` when the normal force is not
    limited at 0 (``dmt`` without ``limit_damping``: the dashpot may pull at the end of the
    contact): a with e(x'' = -x^1.5 - a x^0.25 x', unclipped) = restitution, then LAMMPS'
    polynomial inverted.  e = 0.8 needs a = 0.1499 here against 0.1580 clipped; the clipped
    input would give 0.791."""
    if not 0.0 < restitution <= 1.0:
        raise ValueError(f"restitution must be in (0, 1], got {restitution}")
    if restitution == 1.0:
        return 1.0
    a = brentq(lambda a: contact.damped_hertz_restitution(a, 0.25, False) - restitution, 0.0, 10.0, xtol=1e-13)
    if a > lammps_tsuji_alpha(0.0):
        raise ValueError(f"restitution {restitution} is below what LAMMPS' damping tsuji can give unlimited")
    if a <= lammps_tsuji_alpha(1.0):
        return 1.0
    return float(brentq(lambda c: lammps_tsuji_alpha(c) - a, 0.0, 1.0, xtol=1e-14))


@dataclass(frozen=True)
class DmtParameters:
    """LAMMPS numbers of one contact: kn = 4/3 E* [Pa], kt = 8 G* [Pa], ``restitution``, friction
    ``mu``, ``xgammat`` (as ``hertz_mindlin.ContactParameters``), ``tsuji_input``, the pair's
    ``surface_energy`` [J/m^2], ``rolling_friction`` mu_r and ``rolling_stiffness`` k_roll [N/m]
    (LAMMPS' sds: torque = k_roll R*^2 theta)."""

    kn: float
    kt: float
    restitution: float
    friction: float
    xgammat: float
    tsuji_input: float
    surface_energy: float
    rolling_friction: float
    rolling_stiffness: float

    def rolling_args(self) -> str:
        if self.rolling_friction <= 0:
            return ""
        return f" rolling sds {self.rolling_stiffness:.17g} 0 {self.rolling_friction:.17g}"

    def tangential_args(self) -> str:
        return f"damping tsuji tangential mindlin/force {self.kt:.17g} {self.xgammat:.17g} {self.friction:.17g}"

    def dmt_args(self) -> str:
        return (f"dmt {1.5 * self.kn:.17g} {self.tsuji_input:.17g} 0 {self.surface_energy:.17g} "
                f"{self.tangential_args()}{self.rolling_args()}")

    def hertz_args(self) -> str:
        return (f"hertz {self.kn:.17g} {self.tsuji_input:.17g} {self.tangential_args()} limit_damping"
                f"{self.rolling_args()}")


# --------------------------------------------------------------------------- the law


def _surface_energy(scene_or_materials) -> float:
    materials = getattr(scene_or_materials, "materials", scene_or_materials)
    values = {m.law_fields["surface_energy"] for m in materials.values()}
    return values.pop() if len(values) == 1 else max(values)


class HertzMindlinDmt(HertzMindlin):
    name = "hertz_mindlin_dmt"
    lammps_forms = ("granular_dmt", "granular_tsuji")
    fields = (
        LawField("material", "surface_energy", 0.0, non_negative_number,
                 "surface energy gamma of one surface [J/m^2]; pair gamma_ij = sqrt(gamma_i gamma_j), "
                 "pull-off 4 pi gamma_ij R*"),
        LawField("contact", "rolling_friction", 0.0, non_negative_number,
                 "rolling friction mu_r [-]: rolling torque limit mu_r R* |F_n|"),
    )

    def check(self, contact_section, materials):
        gammas = {name: m.law_fields["surface_energy"] for name, m in materials.items()}
        if len(set(gammas.values())) > 1:
            name = sorted(gammas, key=lambda n: (gammas[n], n))[-1]
            return [(f"materials.{name}.surface_energy", gammas[name],
                     "must equal every other material's surface_energy "
                     f"({', '.join(f'{k} = {v:g}' for k, v in sorted(gammas.items()))}): YADE's "
                     "Ip2_FrictMat_FrictMat_MindlinPhys takes one gamma for every pair")]
        return []

    # ------------------------------------------------------------------ engine-free
    @staticmethod
    def surface_energy(scene) -> float:
        """The scene's gamma [J/m^2] (one value for every pair, ``check``)."""
        return _surface_energy(scene)

    def pull_off_force(self, scene, r_eff: float) -> float:
        """F_po [N] of a contact of effective radius ``r_eff`` [m] in ``scene``."""
        return dmt_pull_off_force(self.surface_energy(scene), r_eff)

    def adhesion_energy(self, scene, r_eff, overlap) -> float:
        """Work [J] adhesion has done on the contacts of effective radii ``r_eff`` [m] and
        overlaps ``overlap`` [m] since they touched: F_po delta summed over delta > 0 (the DMT
        adhesive force is constant while in contact and absent at a gap, so this is all the
        kinetic energy adhesion can have given)."""
        import numpy as np

        r_eff, overlap = np.asarray(r_eff, float), np.asarray(overlap, float)
        gamma = self.surface_energy(scene)
        return float(4.0 * math.pi * gamma * np.sum(r_eff * np.maximum(overlap, 0.0)))

    def rolling_stiffness(self, scene) -> float:
        """k_r [N m/rad] of the rolling moment, M = k_r theta: 2.25 mu_r^2 R*^2 k_n (Ai et al.
        2011, Powder Technol. 206, 269) for two mean particles of the first component, k_n =
        2 E* sqrt(R* delta) the Hertz tangent stiffness at the peak overlap of their impact at
        ``contact.reference_speed``.  One number for every pair (YADE's ``krot``)."""
        mu_r = scene.contact.law_fields["rolling_friction"]
        _, mat, _, r_mean = contact.extreme_particles(scene)[0]
        r_eff = r_mean / 2.0
        m_eff = contact.sphere_mass(r_mean, mat.density) / 2.0
        E_eff = contact.effective_modulus(mat.youngs_modulus, mat.poisson_ratio, mat.youngs_modulus, mat.poisson_ratio)
        delta = contact.hertz_max_overlap(m_eff, r_eff, E_eff, contact.reference_speed(scene))
        k_n = 2.0 * E_eff * math.sqrt(r_eff * delta)
        return 2.25 * mu_r ** 2 * r_eff ** 2 * k_n

    def rolling_stiffness_r_eff(self, scene) -> float:
        """R* [m] of two mean particles, the pair whose sds stiffness matches ``rolling_stiffness``."""
        return contact.extreme_particles(scene)[0][3] / 2.0

    # ------------------------------------------------------------------ YADE
    def yade_functors(self, scene, pair_table):
        from yade.wrapper import Ip2_FrictMat_FrictMat_MindlinPhys, Law2_ScGeom_MindlinPhys_Mindlin, MatchMaker

        gamma = self.surface_energy(scene)
        mu_r = scene.contact.law_fields["rolling_friction"]
        beta = pair_table(lambda a, b: tsuji_damping_ratio(contact.pair_restitution(a, b)))
        ip2 = Ip2_FrictMat_FrictMat_MindlinPhys(
            betan=MatchMaker(matches=beta), betas=MatchMaker(matches=beta),
            frictAngle=MatchMaker(matches=pair_table(lambda a, b: math.atan(contact.pair_friction(a, b)))),
            gamma=gamma, krot=self.rolling_stiffness(scene), ktwist=0.0, eta=mu_r / 2.0)
        return ip2, Law2_ScGeom_MindlinPhys_Mindlin(includeAdhesion=gamma > 0, includeMoment=mu_r > 0)

    # ------------------------------------------------------------------ LAMMPS
    def lammps_check(self, scene, form):
        problems = [p for p in super().lammps_check(scene, "granular_tsuji")]
        if form == "granular_tsuji":
            for name in scene.material_names:
                g = scene.materials[name].law_fields["surface_energy"]
                if g > 0:
                    problems.append((f"materials.{name}.surface_energy", g,
                                     "must be 0 with pair='granular_tsuji' (LAMMPS' hertz model has no adhesion); "
                                     "use pair='granular_dmt'"))
        return problems

    def lammps_parameters(self, scene, mat_i, mat_j=None, form="granular_dmt", speed=None, wall=None,
                          wall_radius=0.0):
        """``DmtParameters`` of materials ``mat_i``-``mat_j`` (``mat_j`` None: against the wall,
        LAMMPS' sphere-plane contact, R* = R).

        ``wall`` ("box", "facet"; None: the plane as Hertz has it) makes the wall's numbers
        express YADE's contact with that wall body (``contact.yade_wall_radii``: R* = f R, the
        rolling cap eta R_mean |F_n| with eta = mu_r / 2, R_mean = g R): kn and kt times sqrt(f)
        (``HertzMindlin.lammps_parameters``), the surface energy times f (pull-off 4 pi gamma f R),
        mu_r times g / 2 (box: mu_r / 2, facet: 3 mu_r / 4; LAMMPS' cap is mu_r R |F_n|) and
        k_roll = krot / R_m^2, R_m the mean radius of the first component (LAMMPS' wall torque is
        k_roll R^2 theta, YADE's krot theta: equal at R_m).

        ``wall_radius`` [m] (0: a flat LAMMPS wall) is the radius Rc of the LAMMPS wall's curved
        face, a ``region cylinder ... side out`` (the roller), where LAMMPS' ``FixWallGran::granular``
        takes R_L = R / c for R (``contact.lammps_wall_curvature_factor``: c = (R + 2 Rc) / (2 Rc)) in
        everything it scales by the radius: the Hertz force and its tangent stiffness kn sqrt(R_L
        delta) (the Tsuji dashpot and Mindlin's kt sqrt(R_L delta) follow), the DMT pull-off 4 pi
        gamma R_L, the rolling displacement R_L dtheta and the rolling torque R_L k_roll xi, capped at
        mu_r R_L |F_n|.  So on top of the flat facet's numbers: kn and kt times sqrt(c), the surface
        energy and mu_r times c, c at R_m, the number-mean radius of ``mat_i``'s particles
        (``contact.material_mean_radius``), and k_roll = krot / R_L(R_ref)^2 at the rolling
        stiffness' reference radius R_ref (``rolling_stiffness_r_eff``, the first component's
        mean radius): the contact is YADE's facet contact at R_m only."""
        if form not in self.lammps_forms:
            raise ValueError(f"pair must be one of {self.lammps_forms}, got {form!r}")
        wall_radius = _curved_wall_radius(mat_j, wall, wall_radius)
        a = scene.materials[mat_i]
        b = scene.materials[mat_j if mat_j is not None else scene.box.wall_material]
        E = contact.effective_modulus(a.youngs_modulus, a.poisson_ratio, b.youngs_modulus, b.poisson_ratio)
        G = contact.effective_shear_modulus(a.youngs_modulus, a.poisson_ratio, b.youngs_modulus, b.poisson_ratio)
        e = contact.pair_restitution(a, b)
        r_ref = self.rolling_stiffness_r_eff(scene)
        f, mu_r_factor = 1.0, 1.0
        if mat_j is None and wall is not None:
            f, g = contact.yade_wall_radii(wall)
            mu_r_factor = g / 2.0
            # R* of LAMMPS' wall is R_L: the mean particle's radius on a flat wall, less on a curved one
            r_ref = contact.lammps_wall_effective_radius(2.0 * r_ref, wall_radius)
        if wall_radius:
            c = contact.lammps_wall_curvature_factor(contact.material_mean_radius(scene, mat_i), wall_radius)
            f, mu_r_factor = c * f, c * mu_r_factor
        s = math.sqrt(f)
        return DmtParameters(
            kn=s * 4.0 / 3.0 * E, kt=s * 8.0 * G, restitution=e, friction=contact.pair_friction(a, b),
            xgammat=math.sqrt(4.0 * G / E),
            tsuji_input=unlimited_tsuji_input_restitution(e) if form == "granular_dmt" else tsuji_input_restitution(e),
            surface_energy=f * pair_surface_energy(a.law_fields["surface_energy"], b.law_fields["surface_energy"]),
            rolling_friction=mu_r_factor * scene.contact.law_fields["rolling_friction"],
            rolling_stiffness=self.rolling_stiffness(scene) / r_ref ** 2)

    def lammps_pair_commands(self, form, setup):
        args = (lambda c: c.dmt_args()) if form == "granular_dmt" else (lambda c: c.hertz_args())
        return [("pair_style", "granular", "")] + [
            ("pair_coeff", f"{i} {j} {args(c)}",
             f"e = {c.restitution:g} -> tsuji input {c.tsuji_input:.6f}; gamma = {c.surface_energy:g} J/m^2")
            for (i, j), c in setup.pair_coeffs.items()]

    def lammps_wall_args(self, form, parameters):
        return f"granular {parameters.dmt_args() if form == 'granular_dmt' else parameters.hertz_args()}"


LAW = HertzMindlinDmt()


# --------------------------------------------------------------------------- the adhesive impact


def adhesive_impact_restitution(m_eff, r_eff, E_eff, gamma, speed, restitution, engine="yade",
                                max_contact_times=200.0) -> float:
    """Exact (continuous-time) restitution of a head-on DMT impact at ``speed`` [m/s]: m* x'' =
    -F, x the overlap, F = 4/3 E* sqrt(R*) x^1.5 - F_po + c(x) x', c = a sqrt(m* 4/3 E* sqrt(R* x))
    (Tsuji), until x < 0 again; 0.0 when the pair is captured (still in contact after
    ``max_contact_times`` Hertz contact times).  ``engine`` picks the dashpot rule:

      "yade": a from ``tsuji_damping_ratio(restitution)``; where F < 0 and |c x'| > F_po the
          dashpot's share is F_po (Law2_ScGeom_MindlinPhys_Mindlin with includeAdhesion);
      "lammps": a from ``unlimited_tsuji_input_restitution`` (the input the law gives LAMMPS),
          the force never limited (``dmt`` without ``limit_damping``).

    At gamma = 0 both give ``restitution``."""
    import numpy as np
    from scipy.integrate import solve_ivp

    from .hertz_mindlin import tsuji_alpha

    kno = 4.0 / 3.0 * E_eff * math.sqrt(r_eff)
    f_po = dmt_pull_off_force(gamma, r_eff)
    if engine == "yade":
        a, limited = tsuji_alpha(restitution), True
    elif engine == "lammps":
        a, limited = lammps_tsuji_alpha(unlimited_tsuji_input_restitution(restitution)), False
    else:
        raise ValueError(f"engine must be 'yade' or 'lammps', got {engine!r}")

    def rhs(t, y):
        x, u = y
        xp = max(x, 0.0)
        elastic = kno * xp ** 1.5 - f_po
        viscous = a * math.sqrt(m_eff * kno * math.sqrt(xp)) * u
        force = elastic + viscous
        if limited and f_po == 0.0:
            force = max(force, 0.0)
        elif limited and force < 0.0 and abs(viscous) > f_po:
            force = elastic + math.copysign(f_po, viscous)
        return [u, -force / m_eff]

    def parted(t, y):
        return y[0]
    parted.terminal, parted.direction = True, -1
    t_c = contact.hertz_contact_time(m_eff, r_eff, E_eff, speed)
    sol = solve_ivp(rhs, (0.0, max_contact_times * t_c), [0.0, speed], events=parted, rtol=1e-10, atol=1e-14,
                    max_step=t_c / 50.0, first_step=t_c * 1e-6)
    if not sol.t_events[0].size:
        return 0.0
    return float(-sol.y_events[0][0][1] / speed)
