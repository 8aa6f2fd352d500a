"""What every contact law provides, and the rules built on it; engine-free.

A law is an instance of a :class:`ContactLaw` subclass.  Engine-free: its scene fields and
their checks, its time-step limit and its exact dimensionless impact.  YADE (imported inside
the methods, lazily): its ``Material`` per scene material and its ``Ip2``/``Law2`` functors.
LAMMPS: the forms it can run as (``lammps_forms``), each form's numbers per pair of
materials and the ``pair_style``/``pair_coeff``/``fix wall/gran`` arguments written from them.

The time-step rule (``scene_time_step``) and the discrete impact (``leapfrog_restitution``)
are the same for every law; a law brings its normal force and its unit of time.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from scipy.optimize import brentq

from .. import contact


@dataclass(frozen=True)
class LawField:
    """A scene field that only one law reads: ``section`` "contact" ([contact] NAME) or
    "material" ([materials.M] NAME), its ``default``, ``check`` (value -> value; raises
    ``ValueError`` with what is allowed) and ``doc`` (meaning [unit]).  The scene keeps it in
    ``Contact.law_fields`` / ``Material.law_fields`` under ``name``."""

    section: str
    name: str
    default: Any
    check: Callable[[Any], Any]
    doc: str = ""


def non_negative_number(value) -> float:
    """A finite number >= 0 (a ``LawField.check``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError("must be a finite number")
    if value < 0:
        raise ValueError("must be >= 0")
    return float(value)


class ContactLaw:
    """One contact law.  Subclasses set ``name`` (the scene's ``contact.law``) and override
    what they support; the defaults say "not supported"."""

    name: str = ""
    fields: tuple = ()                    # LawField, beyond the fields every scene has
    has_contact_time: bool = False        # time_step.rule = "contact_time" applies
    default_time_step_rule: str = "rayleigh"
    lammps_forms: tuple = ()              # LAMMPS forms the law can run as; the first is the default

    # ------------------------------------------------------------------ engine-free
    def check(self, contact_section, materials) -> list:
        """Problems of a scene under this law, as [(field, value, what is allowed), ...]
        (``contact_section``: the parsed ``Contact``; ``materials``: name -> ``Material``)."""
        return []

    def contact_time(self, scene) -> float:
        """t_c [s] of the ``contact_time`` time-step rule (laws with ``has_contact_time``)."""
        raise NotImplementedError(f"contact law {self.name!r} has no fixed contact time")

    def dimensionless_normal_force(self, restitution: float) -> Callable:
        """f(x, u) >= 0 of the dimensionless normal impact (x overlap, u = dx/dt, x(0) = 0,
        u(0) = 1), in the law's unit of time (``impact_time_unit``), for a pair whose
        restitution is ``restitution``."""
        raise NotImplementedError

    def impact_time_unit(self, scene, m_eff, R_eff, E_eff, speed) -> float:
        """The unit of time [s] of ``dimensionless_normal_force`` for a pair (m* [kg], R_e [m],
        E* [Pa]) meeting at ``speed`` [m/s]."""
        raise NotImplementedError

    # ------------------------------------------------------------------ YADE
    def yade_material(self, scene, material, label: str):
        """The YADE material of one scene ``Material``."""
        raise NotImplementedError

    def yade_functors(self, scene, pair_table) -> tuple:
        """(Ip2 functor, Law2 functor).  ``pair_table(value)`` gives the ``MatchMaker``
        matches of ``value(mat_i, mat_j)`` over the scene's material pairs."""
        raise NotImplementedError

    # ------------------------------------------------------------------ LAMMPS
    def lammps_check(self, scene, form: str) -> list:
        """Problems of running ``scene`` as LAMMPS ``form``, as in ``check``."""
        return []

    def lammps_parameters(self, scene, mat_i: str, mat_j, form: str, speed=None, wall=None, wall_radius=0.0):
        """The LAMMPS numbers of a pair of materials (``mat_j`` None: against the wall; ``wall``
        the YADE wall body whose contact they express, ``wall_radius`` [m] the radius of a curved
        LAMMPS wall, 0: flat; ``hertz_mindlin.HertzMindlin.lammps_parameters``)."""
        raise NotImplementedError

    def lammps_pair_commands(self, form: str, setup) -> list:
        """[(command, arguments, comment), ...]: the ``pair_style`` and ``pair_coeff`` lines of
        ``setup`` (a ``yadelib.lammps.LammpsSetup``: ``scene``, ``pair_coeffs`` {(type_i, type_j):
        parameters}, ``wall_coeffs`` {type: parameters})."""
        raise NotImplementedError

    def lammps_wall_args(self, form: str, parameters) -> str:
        """The ``fix wall/gran`` arguments before the wall's geometry."""
        raise NotImplementedError

    def adhesion_energy(self, scene, r_eff, overlap) -> float:
        """Kinetic energy [J] the law's attraction can have given the contacts of effective
        radii ``r_eff`` [m] with overlaps ``overlap`` [m] (arrays), beyond gravity's work: the
        energy invariant adds it to what the run may hold.  0 for a law that never attracts."""
        return 0.0

    def lammps_normal_stiffness(self, parameters) -> float:
        """kn [Pa] of F_n = kn sqrt(R_e delta) delta, the elastic force read back from a bed."""
        return parameters.kn

    def __repr__(self):
        return f"<contact law {self.name!r}>"


# --------------------------------------------------------------------------- the discrete impact

_FIRST_OVERLAPS = (np.arange(32) + 0.5) / 32
_STEP_CAP = 0.5


def leapfrog_restitution(law: ContactLaw, restitution, step, first_overlaps=_FIRST_OVERLAPS) -> np.ndarray:
    """Restitution that YADE's integration gives for a normal impact with time step ``step``
    (dimensionless: dt over the law's ``impact_time_unit``), one value per contact-start
    phase: ``first_overlaps`` is the overlap at the first step in contact, in units of v dt,
    in (0, 1].

    The scheme is YADE's: the force at step n uses the overlap x_n and the velocity of the
    half step before, u_(n-1/2) (``NewtonIntegrator`` leapfrog; Mindlin and ViscEl laws take
    the bodies' current, half-step velocities), is clipped at 0, and is absent while x_n < 0.
    The contact start at a random point within a step and the half-step velocity in the
    dashpot make the error first order in dt, and largest at low e.  It reproduces the e
    that YADE measures to 1e-6 (``tests/test_contact_laws.py``)."""
    f = law.dimensionless_normal_force(restitution)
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
    raise RuntimeError(f"impact did not end (law {law.name}, e {restitution}, step {step})")


@functools.lru_cache(maxsize=256)
def restitution_step_limit(law: ContactLaw, restitution: float,
                           tolerance: float = contact.RESTITUTION_TOLERANCE) -> float:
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
            raise ValueError(f"no time step resolves restitution {restitution} for {law.name} within {tolerance}")
    step = math.log(1.05)
    while lo + step <= math.log(_STEP_CAP):
        if excess(lo + step) > 0:
            return math.exp(brentq(excess, lo, lo + step, xtol=1e-4))
        lo += step
    return _STEP_CAP


def restitution_time_step(law: ContactLaw, scene) -> float:
    """Largest time step [s] that keeps every pair's restitution within
    ``contact.RESTITUTION_TOLERANCE`` (worst contact-start phase) for impacts up to
    ``contact.reference_speed``: min over the pairs of ``contact.smallest_pairs`` of
    h(e) x the law's ``impact_time_unit``, h = ``restitution_step_limit``."""
    v = contact.reference_speed(scene)
    return min(restitution_step_limit(law, e) * law.impact_time_unit(scene, m, R, E, v)
               for m, R, E, e in contact.smallest_pairs(scene))
