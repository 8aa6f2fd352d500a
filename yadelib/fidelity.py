"""Fidelity presets: the settings that model only what a bed needs, computed from the scene.

A scene's ``fidelity`` is ``"reference"`` (the default: the scene runs as written) or
``"fast"``.  The fast preset computes, from the scene as written, at load (never from stored
literals, so ``--set`` of E, the density, the PSD or the drop height changes them):

1. **Stiffness softening factor** f (every material's E x f).  The largest expected impact is
   the first group landing on the floor from the top of the insertion volume:
   v = sqrt(v0^2 + 2 g H), H = ``insertion.z_top`` (following the surface: its gap plus the
   volume's thickness), v0 = ``insertion.velocity``; the same speed with the pour velocity
   rule.  Its elastic Hertz overlap (``contact.hertz_max_overlap``, over the stiffest,
   lightest contacts of ``contact.smallest_pairs``, the floor's R_e = R/2 included) scales as
   E^(-2/5), and f is chosen so that it is ``FAST_IMPACT_OVERLAP`` = 2.37 % of d_min, but never
   below ``FAST_MIN_STIFFNESS_FACTOR`` = 0.3, the softening the data covers (Z rises as E falls:
   E x 0.3 gave ΔZ +0.02..+0.10, E x 0.1 +0.09..+0.18; a stiff scene softened to a fixed
   overlap would be far outside that): f = min(1, max(0.3, (delta(E) / (0.0237 d_min))^(5/2))).
   A scene already that soft is not softened, nor is a scene with adhesion (any surface energy
   > 0: on the adhesive study scene at Bo = 100, E x 10 stiffer gave phi 0.029 higher and Z 0.23
   lower, so softening is outside the budget there; Δt and KE* below held: Δφ +0.0007, ΔZ +0.08).
   Above Bo = 100 (mean pair, ``adhesive_bond_number``) the time step falls back to 0.1 T_R.
2. **Time step** Δt = ``FAST_TIME_STEP_FRACTION`` = 0.6 x the Rayleigh time of the softened
   stiffness (``contact.scene_rayleigh_time``), past the dashpot's restitution cap of the
   reference rule (about 0.13 T_R at e = 0.8) by design, but only while the pair restitution
   error stays within ``FAST_RESTITUTION_ERROR`` = 5 % (worst contact-start phase, every pair of
   ``contact.smallest_pairs`` at ``contact.reference_speed``, ``laws.leapfrog_restitution``);
   where 0.6 T_R exceeds it, the largest fraction (in steps of 0.05 T_R, first crossing from
   below) that does not.
3. **KE\\* threshold** ``FAST_KE_THRESHOLD`` = 1e-3.

Overrides (``[fidelity]`` ``stiffness_factor``, ``time_step_fraction``, ``ke_threshold``;
0 = computed) replace one setting each; one that cannot work is refused: a factor whose impact
overlap exceeds ``checks.max_overlap_fraction``, a Δt above the softened T_R (the stability
limit) or whose pair restitution error exceeds 5 %.

Calibration (``reports/speed_error/``, bench scene: the reference cut to 300 x 300 um, 576
particles; errors against a converged run, Δt 0.05 T_R and KE\\* < 1e-5, 5 seeds; budget
|Δφ| <= 0.005, |ΔZ| <= 0.1): point ``fast_dt0.6`` (E x 0.3, 0.6 T_R, KE\\* 1e-3; 8 runs)
Δφ +0.000 +- 0.0025, ΔZ +0.017 +- 0.021 at 11 M particle-steps against the reference
settings' 130 M.  On the reference scene the floor impact from z_top (0.163 m/s) overlaps
1.46 % of d_min at 1.7 MPa, so f = 0.3002 there; the same rule gives 3.7 % at E x 0.1 (row
fast_E0.1: ΔZ +0.097, the budget's edge) and 9.2 % at E x 0.01 (unstable: overlaps above the
5 % check at the first impacts).  Pair restitution: -2.5..+3.4 % at 0.6 T_R (0.8 T_R: +8.3 %).
KE\\* 1e-3: the same trajectory stopped at 1e-3 or 1e-5 has the same φ to 4 digits, Z 0.04
lower (row ke1e-3).  The reference preset's own error (row ``default``, 3 seeds): Δφ +0.0012,
ΔZ +0.001.

Validation across five small scenes (``benchmarks/fidelity_validation.py``,
reports/fidelity/validation.md: mono-sized frictionless spheres, a 316L powder at E/1000 in a
walled box, a PA12/glass mixture of size ratio 3, coarse glass at mu = 0.3, the reference cut to
256 spheres; 160-256 spheres, so one bed's window s.e. is 0.003-0.017 in φ and 0.04-0.4 in Z).
Two scenes were outside, each caught by a **fallback** rule (``fallback_reason``: the fast
preset then runs the scene at its reference settings, and the record says why): mono-sized
frictionless spheres (22 seeds, reports/fidelity/frictionless.md: the fast settings ordered 3 beds
of 22 against the converged run's 12, and their disordered beds stopped 0.67 below converged's Z):
every material mu < 0.1, run at the reference Δt and stopped at ``LOW_FRICTION_KE_THRESHOLD`` =
1e-5, since the reference settings' KE* 1e-4 leaves a disordered frictionless bed 0.23 short in Z;
the PA12/glass mixture (not softened, ΔZ -0.49): the impact overlap as written > 3.7 % of d_min.
Made again with 3 seeds (reports/fidelity/README.md): fast inside in the mean on the reference
bench and coarse glass (seed scatter of the same order as the budget), the metal powder
unresolved (31-41 spheres in its window); on the two fallback scenes the reference settings are
unresolved themselves (the mixture: Δφ -0.007 over 3 seeds, then -0.000 +- 0.013 over the same 3 seeds on
later code, reports/fidelity/mixture.md; frictionless beds crystallise or not by chance).

Engine-free; config applies the settings (``config.Fidelity``).
"""
from __future__ import annotations

import dataclasses
import math

from . import contact, laws, psd

PRESETS = ("reference", "fast")
OVERRIDES = ("stiffness_factor", "time_step_fraction", "ke_threshold")

FAST_IMPACT_OVERLAP = 0.0237
"""Largest expected impact overlap / d_min the fast preset softens to (the calibrated point's)."""
FAST_MIN_STIFFNESS_FACTOR = 0.3
"""The most the fast preset softens: the calibrated point's factor."""
FAST_TIME_STEP_FRACTION = 0.6
"""Δt / Rayleigh time of the softened stiffness."""
FAST_RESTITUTION_ERROR = 0.05
"""Largest relative pair restitution error the fast preset's Δt may give (worst phase)."""
FAST_KE_THRESHOLD = 1e-3
FALLBACK_FRACTION_STEP = 0.05
FAST_MAX_BOND_NUMBER = 100.0
"""The largest Bond number (mean pair) at which the fast Δt was measured to hold on an adhesive bed."""
ADHESIVE_FALLBACK_FRACTION = 0.1
"""Δt / T_R above ``FAST_MAX_BOND_NUMBER``: the reference rule's fraction."""
CALIBRATED_MIN_FRICTION = 0.1
"""Below this Coulomb friction (every material) the fast preset falls back to reference settings."""
LOW_FRICTION = "low friction"
"""The name of the low-friction fallback rule: the start of its ``fallback_reason``."""
LOW_FRICTION_KE_THRESHOLD = 1e-5
"""KE* threshold of the low-friction fallback (the converged run's): at the reference settings' 1e-4 a
disordered frictionless bed stops before it is jammed, Z 0.23 +- 0.04 below converged; at 1e-5 it is
+0.02 +- 0.03, with the same share of ordered beds (reports/fidelity/frictionless.md, 22 seeds)."""
CALIBRATED_MAX_IMPACT_OVERLAP = 0.037
"""Above this impact overlap / d_min of the scene as written the fast preset falls back to reference
settings: the calibration's softest point (E x 0.1, overlap 3.7 %) sat on the Z budget's edge."""

CALIBRATION = "reports/speed_error (bench scene = the reference scene cut to 300 x 300 um, 576 particles)"
PREDICTED_ERROR = {
    # against the converged run (Δt 0.05 T_R, KE* < 1e-5, 5 seeds): mean difference, its standard error
    "fast": {"packing_fraction": (0.000, 0.0025), "coordination_number": (0.017, 0.021),
             "point": "fast_dt0.6 (E x 0.3, 0.6 T_R, KE* 1e-3), 8 runs"},
    "reference": {"packing_fraction": (0.0012, None), "coordination_number": (0.001, None),
                  "point": "default (0.1 T_R, KE* 1e-4), 3 seeds"},
    "low_friction": {"packing_fraction": (0.0007, 0.0015), "coordination_number": (0.023, 0.025),
                     "point": "mono-sized frictionless spheres at 0.1 T_R, KE* 1e-5, the disordered beds (crystalline "
                              "share < 0.25: 10 against 10 converged; 22 seeds each, 10 and 12 with a share > 0.5), "
                              "reports/fidelity/frictionless.md"},
}
VALIDATION = ("calibrated on the reference scene; validated on five small scenes (reports/fidelity/validation.md), "
              "whose windows resolve large errors only; low friction and an impact overlap above 3.7 % fall back "
              "to reference settings")


def impact_speed(scene) -> float:
    """Speed [m/s] of the largest expected impact: the first group on the floor from the top of the
    insertion volume, sqrt(v0^2 + 2 g H) (either velocity rule), or a recoater's traverse speed
    (plus its roller's surface speed) if that is larger."""
    ins = scene.insertion
    height = ins.surface_gap + ins.z_top - ins.z_bottom if ins.follow_surface else ins.z_top
    fall = math.sqrt(ins.velocity ** 2 + 2.0 * scene.gravity * height)
    tool = scene.recoater
    if tool is None:
        return fall
    return max(fall, tool.speed + tool.radius * tool.angular_speed)


def impact_overlap_fraction(scene) -> float:
    """Largest elastic Hertz overlap at ``impact_speed`` over the contacts of
    ``contact.smallest_pairs``, divided by the smallest diameter."""
    v = impact_speed(scene)
    d_min = psd.powder_diameter_bounds(scene.powder)[0]
    return max(contact.hertz_max_overlap(m, R, E, v) for m, R, E, _ in contact.smallest_pairs(scene)) / d_min


def softened(scene, factor: float):
    """``scene`` with every material's Young's modulus times ``factor``."""
    if factor == 1.0:
        return scene
    mats = {k: dataclasses.replace(m, youngs_modulus=m.youngs_modulus * factor) for k, m in scene.materials.items()}
    return dataclasses.replace(scene, materials=mats)


def has_adhesion(scene) -> bool:
    """Whether any material of ``scene`` has a surface energy > 0 (``hertz_mindlin_dmt``)."""
    return any(m.law_fields.get("surface_energy", 0.0) > 0 for m in scene.materials.values())


def computed_stiffness_factor(scene) -> float:
    """f = min(1, max(0.3, (overlap at E / FAST_IMPACT_OVERLAP)^(5/2))) (overlap ~ E^(-2/5)); 1 for a
    scene with adhesion (any ``surface_energy`` > 0): softer adhesive spheres stick more, and E / 10
    loosened an adhesive bed by 0.029 in phi at Bo = 100 (reports/cohesion/README.md), six times the
    budget, while the fast time step and KE* threshold held there."""
    if has_adhesion(scene):
        return 1.0
    return min(1.0, max(FAST_MIN_STIFFNESS_FACTOR, (impact_overlap_fraction(scene) / FAST_IMPACT_OVERLAP) ** 2.5))


def restitution_error(scene, dt: float) -> tuple:
    """(worst low, worst high) relative pair restitution error at time step ``dt`` [s]: every pair
    of ``contact.smallest_pairs`` at ``contact.reference_speed``, over the contact-start phases."""
    law, v = laws.of(scene), contact.reference_speed(scene)
    lo, hi = math.inf, -math.inf
    for m, R, E, e in contact.smallest_pairs(scene):
        err = laws.leapfrog_restitution(law, e, dt / law.impact_time_unit(scene, m, R, E, v)) / e - 1.0
        lo, hi = min(lo, float(err.min())), max(hi, float(err.max()))
    return lo, hi


def _within(err: tuple) -> bool:
    return max(-err[0], err[1]) <= FAST_RESTITUTION_ERROR


def adhesive_bond_number(scene) -> float:
    """The largest Bo = F_po / (m g) [-] of a material's mean pair (``hertz_mindlin_dmt.bond_number``
    at the material's number-mean radius); 0 without adhesion."""
    from .laws.hertz_mindlin_dmt import bond_number

    return max((bond_number(m.law_fields.get("surface_energy", 0.0), contact.material_mean_radius(scene, name),
                            m.density, scene.gravity) for name, m in scene.materials.items() if has_adhesion(scene)),
               default=0.0)


def fast_time_step_fraction(soft) -> float:
    """0.6, or where the pair restitution error at 0.6 T_R exceeds 5 %, the largest multiple of
    0.05 below the first one (going up) that exceeds it; ``ADHESIVE_FALLBACK_FRACTION`` = 0.1
    above ``FAST_MAX_BOND_NUMBER`` = 100 (0.55 T_R held at Bo = 100 on the PA12 study scene; at
    Bo = 139 a 316L bed never settled at 0.6 T_R and settled at 0.1 T_R with the same phi,
    reports/cohesion/README.md)."""
    if adhesive_bond_number(soft) > FAST_MAX_BOND_NUMBER:
        return ADHESIVE_FALLBACK_FRACTION
    t_r = contact.scene_rayleigh_time(soft)
    if _within(restitution_error(soft, FAST_TIME_STEP_FRACTION * t_r)):
        return FAST_TIME_STEP_FRACTION
    best = 0.0
    for k in range(1, int(round(FAST_TIME_STEP_FRACTION / FALLBACK_FRACTION_STEP))):
        fraction = k * FALLBACK_FRACTION_STEP
        if not _within(restitution_error(soft, fraction * t_r)):
            break
        best = fraction
    return best


@dataclasses.dataclass(frozen=True)
class Settings:
    """What a preset computed for a scene [SI]: the softening factor, Δt [s] and its fraction of
    the softened Rayleigh time, the KE* threshold, the impact speed [m/s] and overlap / d_min it
    was chosen from (at the softened stiffness), the pair restitution error at Δt, which
    settings were overridden, and the error the calibration predicts."""

    preset: str
    stiffness_factor: float
    time_step: float
    time_step_fraction: float
    rayleigh_time: float
    ke_threshold: float
    impact_speed: float
    impact_overlap_fraction: float
    pair_restitution_error: tuple
    overridden: tuple = ()
    time_step_rule: str = ""
    fallback: str = ""

    def record(self) -> dict:
        """Plain data for a bed's provenance, with the predicted error and its source."""
        calibrated = ("low_friction" if self.fallback.startswith(LOW_FRICTION) else
                      "reference" if self.fallback else self.preset)
        pred = PREDICTED_ERROR[calibrated] if not self.overridden else None
        return {
            "preset": self.preset, "stiffness_factor": self.stiffness_factor, "time_step_s": self.time_step,
            "time_step_fraction_of_rayleigh": self.time_step_fraction, "rayleigh_time_s": self.rayleigh_time,
            "ke_threshold": self.ke_threshold, "impact_speed_m_s": self.impact_speed,
            "impact_overlap_fraction_of_d_min": self.impact_overlap_fraction,
            "pair_restitution_error": list(self.pair_restitution_error), "overridden": list(self.overridden),
            "time_step_rule": self.time_step_rule, "fallback": self.fallback,
            "predicted_error": None if pred is None else {
                "dphi": pred["packing_fraction"][0], "dphi_se": pred["packing_fraction"][1],
                "dZ": pred["coordination_number"][0], "dZ_se": pred["coordination_number"][1],
                "against": "converged run (dt 0.05 T_R, KE* < 1e-5)", "point": pred["point"],
                "calibration": CALIBRATION},
            "validation": VALIDATION if pred is not None else "overridden settings: no calibrated error",
        }


def fallback_reason(given) -> str:
    """Why the fast preset cannot be trusted on the scene as written, ``given`` ("" when it can):
    a case the validation across scenes (reports/fidelity/validation.md) found outside the budget,
    detected from the scene.  Low friction: every material's mu < ``CALIBRATED_MIN_FRICTION``.  Soft
    already: the largest impact overlaps more than ``CALIBRATED_MAX_IMPACT_OVERLAP`` of d_min at
    the stiffness as written (the preset would not soften, only coarsen Δt and KE*)."""
    mu = max(m.friction for m in given.materials.values())
    if mu < CALIBRATED_MIN_FRICTION:
        return (f"{LOW_FRICTION} (mu = {mu:g} < {CALIBRATED_MIN_FRICTION:g} for every material): a frictionless bed's "
                "ordering and Z follow the contact stiffness, the time step and the stop (mono-sized frictionless "
                "spheres, 22 seeds: the fast settings ordered 3 beds against the converged run's 12, p = 0.01, and "
                "their disordered beds stopped 0.67 below converged's Z); the calibration has mu = 0.5. The "
                f"reference settings run, stopped at KE* {LOW_FRICTION_KE_THRESHOLD:g}")
    overlap = impact_overlap_fraction(given)
    if overlap > CALIBRATED_MAX_IMPACT_OVERLAP and not has_adhesion(given):  # adhesion has its own rules
        return (f"impact overlap above the calibrated range ({overlap:.2%} of d_min as written > "
                f"{CALIBRATED_MAX_IMPACT_OVERLAP:.1%}, the calibration's softest point, on the Z budget's edge; "
                "validation: the PA12/glass mixture at 4.5 %, fast ΔZ -0.49 against converged, 2 seeds; "
                "-0.07 +- 0.26 with 3 seeds later, inside the noise of its window: unresolved)")
    return ""


def fast_settings(given, overrides: dict) -> tuple:
    """(Settings, problems) of the fast preset for the scene as written, ``given``; ``overrides``
    {name: value > 0} replace single settings.  ``problems``: [(field, value, what is allowed)]."""
    problems = []
    reason = "" if overrides else fallback_reason(given)
    if reason:  # fall back to the scene's reference settings, recorded as such
        ref = reference_settings(given)
        ke = min(ref.ke_threshold, LOW_FRICTION_KE_THRESHOLD) if reason.startswith(LOW_FRICTION) else ref.ke_threshold
        return dataclasses.replace(ref, preset="fast", overridden=(), fallback=reason, ke_threshold=ke,
                                   time_step_rule="fixed: the reference rule's time step (fallback)"), problems
    f = overrides.get("stiffness_factor") or computed_stiffness_factor(given)
    soft = softened(given, f)
    overlap = impact_overlap_fraction(soft)
    if "stiffness_factor" in overrides and overlap > given.checks.max_overlap_fraction:
        problems.append(("fidelity.stiffness_factor", f,
                         f"softens the contacts so far that the largest impact ({impact_speed(given):.3g} m/s on the "
                         f"floor) overlaps {overlap:.3g} of d_min, above checks.max_overlap_fraction = "
                         f"{given.checks.max_overlap_fraction}: the run would stop as unstable"))
    t_r = contact.scene_rayleigh_time(soft)
    fraction = overrides.get("time_step_fraction") or fast_time_step_fraction(soft)
    if fraction <= 0:
        problems.append(("fidelity.stiffness_factor" if "stiffness_factor" in overrides else "fidelity",
                         "fast", f"no time step of the softened stiffness keeps the pair restitution within "
                                 f"{FAST_RESTITUTION_ERROR:.0%}"))
        fraction = FALLBACK_FRACTION_STEP
    dt = fraction * t_r
    err = restitution_error(soft, dt)
    if "time_step_fraction" in overrides:
        if fraction > 1.0:
            problems.append(("fidelity.time_step_fraction", fraction,
                             f"must be <= 1: above the Rayleigh time of the softened stiffness ({t_r:.4g} s, "
                             f"stiffness factor {f:.4g}) the integration is unstable"))
        elif not _within(err):
            problems.append(("fidelity.time_step_fraction", fraction,
                             f"gives a pair restitution error of {err[0]:+.1%}..{err[1]:+.1%} at the softened stiffness "
                             f"(stiffness factor {f:.4g}); the fast preset allows {FAST_RESTITUTION_ERROR:.0%}"))
    settings = Settings(preset="fast", stiffness_factor=f, time_step=dt, time_step_fraction=fraction,
                        rayleigh_time=t_r, ke_threshold=overrides.get("ke_threshold") or FAST_KE_THRESHOLD,
                        impact_speed=impact_speed(given), impact_overlap_fraction=overlap,
                        pair_restitution_error=err, overridden=tuple(k for k in OVERRIDES if k in overrides),
                        time_step_rule="fixed: fraction x T_R of the softened stiffness")
    return settings, problems


def reference_settings(scene) -> Settings:
    """The reference preset's settings: the scene's own."""
    dt = laws.scene_time_step(scene)
    t_r = contact.scene_rayleigh_time(scene)
    ts = scene.time_step
    default = ts.rule == "rayleigh" and ts.fraction == 0.1 and scene.stopping.ke_threshold == 1e-4
    return Settings(preset="reference", stiffness_factor=1.0, time_step=dt, time_step_fraction=dt / t_r,
                    rayleigh_time=t_r, ke_threshold=scene.stopping.ke_threshold, impact_speed=impact_speed(scene),
                    impact_overlap_fraction=impact_overlap_fraction(scene),
                    pair_restitution_error=restitution_error(scene, dt),
                    overridden=() if default else ("time_step", "stopping.ke_threshold"),
                    time_step_rule=f"{ts.rule}" + ("" if ts.rule == "fixed" else f", fraction {ts.fraction}"))


def given_scene(scene):
    """The scene as written, before its preset replaced E, the time step and the KE* threshold."""
    given = scene.fidelity.given
    if not given:
        return scene
    mats = {k: dataclasses.replace(m, youngs_modulus=given["youngs_modulus"][k]) for k, m in scene.materials.items()}
    return dataclasses.replace(scene, materials=mats, time_step=given["time_step"],
                               stopping=dataclasses.replace(scene.stopping, ke_threshold=given["ke_threshold"]))


def settings(scene) -> Settings:
    """The settings of a loaded scene's preset (recomputed from the scene as written)."""
    fid = scene.fidelity
    if fid.preset == "reference":
        return reference_settings(scene)
    overrides = {k: getattr(fid, k) for k in OVERRIDES if getattr(fid, k)}
    return fast_settings(given_scene(scene), overrides)[0]


def record(scene) -> dict:
    """The provenance record of a scene's fidelity: preset, computed settings, predicted error."""
    return settings(scene).record()


def governing_rules(scene) -> str:
    """Which rule set each fast setting of ``scene`` ("-" for the reference preset): the overlap
    rule, the x 0.3 floor or no softening (overlap already above the target); Δt at 0.6 T_R or a
    restitution fallback; overridden settings."""
    x = settings(scene)
    if x.preset != "fast":
        return "-"
    if x.fallback:
        stop = f", KE* {x.ke_threshold:g}" if x.ke_threshold != given_scene(scene).stopping.ke_threshold else ""
        return f"fallback to reference settings{stop}: " + x.fallback.split(" (")[0]  # the rule's name
    raw = (impact_overlap_fraction(given_scene(scene)) / FAST_IMPACT_OVERLAP) ** 2.5
    rules = ["stiffness override" if "stiffness_factor" in x.overridden else
             "not softened (adhesion)" if has_adhesion(scene) and raw < 1 else
             "overlap rule" if FAST_MIN_STIFFNESS_FACTOR < raw < 1 else
             f"not softened (overlap already >= {FAST_IMPACT_OVERLAP:.2%})" if raw >= 1 else
             f"floor {FAST_MIN_STIFFNESS_FACTOR:g}"]
    rules.append("Δt override" if "time_step_fraction" in x.overridden else
                 f"Δt adhesion fallback {x.time_step_fraction:g} T_R (Bo > {FAST_MAX_BOND_NUMBER:g})"
                 if adhesive_bond_number(given_scene(scene)) > FAST_MAX_BOND_NUMBER else
                 f"Δt {FAST_TIME_STEP_FRACTION:g} T_R" if x.time_step_fraction == FAST_TIME_STEP_FRACTION else
                 f"Δt restitution fallback {x.time_step_fraction:g} T_R")
    return "; ".join(rules)


def describe(scene) -> str:
    """One line: the preset and what it computed."""
    s = settings(scene)
    if s.fallback:
        return f"fidelity {s.preset}: falls back to the reference settings, {s.fallback}"
    lo, hi = s.pair_restitution_error
    return (f"fidelity {s.preset}: E x {s.stiffness_factor:.4g}, dt {s.time_step:.4g} s = {s.time_step_fraction:.3g} T_R "
            f"(softened), KE* < {s.ke_threshold:g}; impact {s.impact_speed:.3g} m/s overlaps "
            f"{s.impact_overlap_fraction:.3%} of d_min; pair e error {lo:+.1%}..{hi:+.1%}")


__all__ = ["PRESETS", "OVERRIDES", "Settings", "fast_settings", "reference_settings", "settings", "record", "describe",
           "governing_rules", "fallback_reason",
           "impact_speed", "impact_overlap_fraction", "computed_stiffness_factor", "has_adhesion",
           "adhesive_bond_number", "restitution_error", "softened",
           "given_scene"]
