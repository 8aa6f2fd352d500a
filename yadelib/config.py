"""The scene: one typed, validated configuration that YADE, LAMMPS and analysis all read.

A scene is written as a TOML file (read with ``tomllib``) and held as a frozen
:class:`Scene` dataclass.  Loading validates every field before anything runs; a
bad value raises :class:`ConfigError` whose message names the field, the value
and what is allowed.  ``save_scene`` writes TOML back so that
``load -> save -> load`` gives an equal object.

All quantities are SI: lengths in m, times in s, moduli in Pa, densities in
kg/m^3.  The floor of the box is the plane z = 0; the box spans
[0, length_x] x [0, length_y] x [0, height].

Example (the reference scene of the seed, see ``experiments/scenes/reference.toml``)::

    name = "reference"
    seed = 1
    [materials.PA12_soft]
    base = "PA12"
    youngs_modulus = 1.7e6
    [[powder.components]]
    material = "PA12_soft"
    size_distribution = {kind = "discrete", basis = "number",
                         diameters = [35e-6, 40e-6, 45e-6, 50e-6, 55e-6, 60e-6, 65e-6],
                         fractions = [0.037, 0.111, 0.217, 0.270, 0.217, 0.111, 0.037]}
    [box]
    kind = "periodic"
    length_x = 500e-6
    length_y = 500e-6
    height = 2.5e-3
    [insertion]
    z_bottom = 850e-6
    z_top = 1350e-6
    group_size = 200
    target_kind = "particles"
    target_value = 1600
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field, fields
from typing import Any, Optional, Union

from . import fidelity as fidelity_rules
from . import laws
from .fileio import atomic_write
from .materials import CATALOGUE, TABLE_3_1_FRICTION, TABLE_3_1_RESTITUTION
from .psd import powder_diameter_bounds


# A periodic side must exceed 2 x (largest diameter + 2 Verlet distances): with the engine's
# Verlet distance of at most 0.05 d_max, 2.2 d_max.  Below it YADE's collider (with
# allowBiggerThanPeriod, which the floor needs) silently misses contacts across the boundary.
PERIODIC_MIN_LENGTH = 2.2

# Names that reach an engine's input (the LAMMPS script, YADE's labels, file and folder names):
# the scene name, material names, component names.  Letters, digits, '_', '.', '-', at most
# NAME_MAX_LENGTH characters, starting with a letter, a digit or '_' (never an option-like '-'
# or a hidden-file '.').  No space, quote, '#', '$', '&', newline: nothing an input parser or a
# shell reads as syntax.
NAME_MAX_LENGTH = 64
NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,%d}" % (NAME_MAX_LENGTH - 1))
NAME_CHARACTERS = f"1 to {NAME_MAX_LENGTH} characters from A-Z a-z 0-9 _ . - (not starting with . or -)"
NAME_RULE = f"must be a name of {NAME_CHARACTERS}"


# A field added to the scene after scenes were run: written out (to_dict, TOML, identity) only
# when it differs from its default, so that the identity of every scene that leaves it alone
# stays what it was.
ADDED_LATER = {"written": "when not at its default"}

VELOCITY_RULES = ("constant", "pour")
"""``insertion.velocity_rule``: ``constant``, every sphere starts at ``insertion.velocity`` (the
seed's text, Table 3.1: 0); ``pour``, the speed of a fall from the top of the insertion volume
starting at ``insertion.velocity``, v = -sqrt(v0^2 + 2 g (z_top - z)) (LAMMPS' fix pour, the
seed's LAMMPS practice)."""


class ConfigError(ValueError):
    """A scene field has a bad value.  ``field`` is its dotted path."""

    def __init__(self, field_path: str, value: Any, allowed: str):
        self.field = field_path
        self.value = value
        self.allowed = allowed
        super().__init__(f"scene field '{field_path}' = {value!r}: {allowed}")


class SceneFileError(ConfigError):
    """A scene file that cannot be read (missing, a folder, not UTF-8, not TOML).  ``field`` is
    ``"<file>"``, ``value`` the path."""

    def __init__(self, path, problem: str):
        super().__init__("<file>", str(path), problem)
        self.args = (f"scene file {str(path)!r}: {problem}",)

    def __str__(self):
        return self.args[0]


def check_name(path: str, value) -> str:
    """``value`` if it is a safe name (``NAME_PATTERN``), else ConfigError naming ``path``."""
    if not isinstance(value, str) or not NAME_PATTERN.fullmatch(value):
        raise ConfigError(path, value, NAME_RULE)
    return value


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class Material:
    """Solid and contact properties of one material (SI).

    density [kg/m^3], youngs_modulus E [Pa], poisson_ratio nu [-],
    restitution e in (0, 1] (normal coefficient of restitution, Table 3.1),
    friction mu >= 0 (Coulomb coefficient, Table 3.1).
    law_fields: the fields the scene's contact law adds per material (``yadelib.laws``)."""

    name: str
    density: float
    youngs_modulus: float
    poisson_ratio: float
    restitution: float = TABLE_3_1_RESTITUTION
    friction: float = TABLE_3_1_FRICTION
    source: str = ""
    law_fields: dict = field(default_factory=dict)


@dataclass(frozen=True)
class SizeDistribution:
    """A particle size distribution of diameters [m].

    kind:
      - ``discrete``: ``diameters`` with ``fractions`` (the seed's "frequency distribution");
      - ``normal`` / ``lognormal``: ``mean`` and ``std`` of the diameter, truncated to
        [``d_min``, ``d_max``];
      - ``d10_d50_d90``: the three quantiles of a powder data sheet, truncated to
        [``d_min``, ``d_max``] (log-normal on each side of D50, exact at the three quantiles).
    basis: ``number`` or ``volume``: what the fractions (or the distribution) count.
    """

    kind: str
    basis: str = "number"
    diameters: tuple = ()
    fractions: tuple = ()
    mean: float = 0.0
    std: float = 0.0
    d_min: float = 0.0
    d_max: float = 0.0
    d10: float = 0.0
    d50: float = 0.0
    d90: float = 0.0


@dataclass(frozen=True)
class Component:
    """One powder component: a material and its size distribution.

    ``fraction`` is the component's share of the mixture, by number or by volume as
    ``Powder.fraction_basis`` says."""

    material: str
    size_distribution: SizeDistribution
    fraction: float = 1.0
    name: str = ""


@dataclass(frozen=True)
class Powder:
    components: tuple
    fraction_basis: str = "number"


@dataclass(frozen=True)
class Box:
    """The box: ``periodic`` in x and y with a floor at z = 0, or ``walled`` (floor and four
    side walls).  Lengths [m].  ``wall_material`` defaults to the first component's material."""

    kind: str
    length_x: float
    length_y: float
    height: float
    wall_material: str = ""


@dataclass(frozen=True)
class Insertion:
    """Timed insertion of groups into a volume above the bed (seed Fig. 3.3).

    The insertion volume spans the box area (less one r_max from side walls) and heights
    [z_bottom, z_top] [m].  With ``follow_surface`` the volume is moved so that its bottom
    stays ``surface_gap`` [m] above the current bed surface (same thickness).
    ``interval`` [s] between groups; ``"auto"`` inserts the next group as soon as every
    particle of the previous one has fallen below z_bottom.
    ``target_kind``: ``particles`` (a count), ``solid_volume`` [m^3], or ``bed_height`` [m]
    (converted to a count with ``assumed_packing_fraction``).
    ``velocity`` [m/s] is the dropping velocity (Table 3.1: 0); ``velocity_rule``
    (``VELOCITY_RULES``): ``constant`` gives every sphere that velocity, ``pour`` the speed of a
    fall from the volume's top starting at it, v = -sqrt(v0^2 + 2 g (z_top - z)).
    ``x_min``, ``x_max``, ``y_min``, ``y_max`` [m]: the volume's lateral extent, a sub-rectangle
    of the box (default, None: the whole cross-section); in a sub-rectangle every sphere lies
    inside it (its centre one radius from its edges)."""

    z_bottom: float
    z_top: float
    group_size: int
    target_kind: str
    target_value: float
    interval: Union[float, str] = "auto"
    follow_surface: bool = False
    surface_gap: float = 0.0
    velocity: float = 0.0
    assumed_packing_fraction: float = 0.58
    max_attempts: int = 200
    velocity_rule: str = field(default="constant", metadata=ADDED_LATER)
    x_min: Optional[float] = field(default=None, metadata=ADDED_LATER)
    x_max: Optional[float] = field(default=None, metadata=ADDED_LATER)
    y_min: Optional[float] = field(default=None, metadata=ADDED_LATER)
    y_max: Optional[float] = field(default=None, metadata=ADDED_LATER)

    def lateral_bounds(self, box) -> tuple:
        """(x_min, x_max, y_min, y_max) [m] of the insertion volume in ``box``."""
        return (self.x_min if self.x_min is not None else 0.0,
                self.x_max if self.x_max is not None else box.length_x,
                self.y_min if self.y_min is not None else 0.0,
                self.y_max if self.y_max is not None else box.length_y)

    def full_axes(self) -> tuple:
        """(x, y): True where the volume spans the box's whole length."""
        return (self.x_min is None and self.x_max is None, self.y_min is None and self.y_max is None)


@dataclass(frozen=True)
class Contact:
    """Contact law: a name registered in ``yadelib.laws`` (``laws.names()``): ``hertz_mindlin``
    (seed eq. 3.2-3.3), ``viscoelastic``.  ``law_fields`` holds the fields that law adds to
    [contact] (``ContactLaw.fields``).

    ``contact_time`` [s] is used by the viscoelastic law only; 0 means "the Hertz contact
    time of two mean particles at the reference impact speed", so that both laws are
    equally stiff on average.  ``reference_speed`` [m/s] (0: the speed of a fall from
    the middle of the insertion volume) is used where a law needs one speed."""

    law: str = "hertz_mindlin"
    contact_time: float = 0.0
    reference_speed: float = 0.0
    law_fields: dict = field(default_factory=dict)


@dataclass(frozen=True)
class TimeStep:
    """Time step rule: ``rayleigh``: fraction x T_R of the smallest particle;
    ``contact_time``: fraction x t_c (viscoelastic); ``fixed``: ``value`` [s]."""

    rule: str = "rayleigh"
    fraction: float = 0.1
    value: float = 0.0


@dataclass(frozen=True)
class Stopping:
    """The run is settled when all particles are in and
    KE* = (translational + rotational KE) / (N m_mean g d_mean) < ke_threshold.
    ``max_time`` [s] of simulated time ends the run as "not settled", and so does
    ``max_settle_time`` [s] counted from the last insertion (0: no such cap);
    ``check_interval`` [s] of simulated time between checks and progress lines;
    ``quiet_checks``: successive checks with KE* below the threshold that make it settled."""

    ke_threshold: float = 1e-4
    max_time: float = 1.0
    check_interval: float = 1e-3
    max_settle_time: float = field(default=0.0, metadata=ADDED_LATER)
    quiet_checks: int = field(default=2, metadata=ADDED_LATER)


@dataclass(frozen=True)
class Checks:
    """Invariants checked during a run.  ``max_overlap_fraction``: largest allowed overlap /
    diameter of the smaller particle; ``track_energy``: YADE's energy tracking (``O.trackEnergy``),
    whose work of gravity bounds the kinetic energy in the invariant check and is kept in the
    history (costs time)."""

    max_overlap_fraction: float = 0.05
    track_energy: bool = False
    threads: Union[int, str] = 1  # OpenMP threads of a YADE run, or "auto" (chosen by N: yadelib.threads)
    ranks: int = field(default=1, metadata=ADDED_LATER)  # MPI processes of a run (yadelib.ranks); 1: no MPI


@dataclass(frozen=True)
class Fidelity:
    """The scene's fidelity preset (``yadelib.fidelity``): ``reference`` (the scene as written) or
    ``fast`` (E softened, Δt and the KE* threshold computed from the scene at load).  Overrides
    of the fast preset: ``stiffness_factor`` (0, 1], ``time_step_fraction`` (of the softened
    Rayleigh time) and ``ke_threshold``; 0 = computed.  ``given`` holds the values the preset
    replaced, as written (each material's youngs_modulus [Pa], the time_step section, the KE*
    threshold): the scene is written out with them, so loading it again computes the same."""

    preset: str = "reference"
    stiffness_factor: float = 0.0
    time_step_fraction: float = 0.0
    ke_threshold: float = 0.0
    given: dict = field(default_factory=dict)


PLATE_KINDS = ("smooth", "rough", "bed")
SUPPLY_KINDS = ("heap", "column")
RECOATER_KINDS = ("blade", "roller")
RECOATER_MAX_SPEED = 1.0  # m/s: machines traverse at 0.01-0.2 m/s; above 1 m/s a spread is no experiment
TYPICAL_SPEED = (0.01, 0.2)  # m/s, warned about outside
TYPICAL_GAP_D90 = (1.5, 4.0)  # gap / D90, warned about outside
# the fields one kind of plate or tool reads, and the kinds that read them
PLATE_KIND_FIELDS = {"sphere_diameter": ("rough",), "bed_height": ("bed",)}
RECOATER_KIND_FIELDS = {"thickness": ("blade",), "edge_radius": ("blade",), "height": ("blade",),
                        "radius": ("roller",), "angular_speed": ("roller",)}


@dataclass(frozen=True)
class Plate:
    """The build plate a recoater spreads onto (``[plate]``), spanning x in [0, ``length_x``]
    [m] and the box's width in y; its top is the plate height.  Spheres whose centre passes
    its far edge x = ``length_x`` fall into the collector: they are removed and counted.

    kind: ``smooth``, the floor z = 0, rigid (plate height 0); ``rough``, a square layer of
    fixed spheres of diameter ``sphere_diameter`` [m] (0: the powder's smallest) resting on the
    floor (plate height = that diameter); ``bed``, a powder bed of the scene's powder deposited
    over the plate and levelled at ``bed_height`` [m] (the plate height)."""

    kind: str = "smooth"
    length_x: float = 0.0
    sphere_diameter: float = 0.0
    bed_height: float = 0.0


@dataclass(frozen=True)
class Supply:
    """The powder in front of the recoater (``[supply]``): the scene's insertion, poured into the
    insertion volume (its x extent ``insertion.x_min``..``x_max``) and settled by the scene's
    stopping rule before the tool moves.  kind: ``heap``, poured freely; ``column``, a dosed
    column held between two walls at insertion.x_min and x_max while it settles, released (walls
    removed) as the tool starts.  The release (``yadelib.spreading.supply_release``): the tool starts
    once every particle is in, the last group has left the insertion volume and KE* <
    ``ke_threshold`` (0: the scene's ``stopping.ke_threshold``) at ``stopping.quiet_checks``
    successive checks, or, with ``max_settle_time`` [s] > 0, once that much simulated time has passed
    since the last insertion, whatever KE* is then (a supply whose spheres keep spinning on the spot,
    e.g. about z on a smooth plate, is released instead of holding the run to ``stopping.max_time``);
    the bed's provenance says which rule released it and at what KE*."""

    kind: str = "heap"
    ke_threshold: float = field(default=0.0, metadata=ADDED_LATER)
    max_settle_time: float = field(default=0.0, metadata=ADDED_LATER)


@dataclass(frozen=True)
class Recoater:
    """The spreading tool (``[recoater]``), a kinematic body of the box's wall material that
    moves along +x at ``speed`` [m/s] from ``x_start`` to ``x_end`` [m] (the x of its axis: the
    blade's mid-plane, the roller's axis) with its lowest point ``gap`` [m] above the plate (the
    layer thickness).  kind: ``blade``, a vertical plate of ``thickness`` [m] and ``height`` [m]
    (0: up to box.height less the largest diameter) whose lower leading edge is rounded with ``edge_radius`` [m] (0:
    a sharp edge); ``roller``, a cylinder of ``radius`` [m] along y turning at
    ``angular_speed`` [rad/s], counter-rotating (its lowest line moves along +x, against
    rolling).  Several layers: ``layers`` N >= 1 passes; before each pass after the first the
    platform is lowered by ``layer_thickness`` T [m] (0: the gap) -- run as the tool and a new
    supply raised by T over the spread layers (``yadelib.recoater.spread_layers``)."""

    kind: str
    speed: float
    gap: float
    x_start: float
    x_end: float
    thickness: float = 0.0
    edge_radius: float = 0.0
    height: float = 0.0
    radius: float = 0.0
    angular_speed: float = 0.0
    layers: int = field(default=1, metadata=ADDED_LATER)
    layer_thickness: float = field(default=0.0, metadata=ADDED_LATER)

    @property
    def half_width(self) -> float:
        """Half the tool's extent in x [m]."""
        return self.thickness / 2 if self.kind == "blade" else self.radius


@dataclass(frozen=True)
class Scene:
    name: str
    materials: dict
    powder: Powder
    box: Box
    insertion: Insertion
    seed: int = 1
    gravity: float = 9.81
    contact: Contact = field(default_factory=Contact)
    time_step: TimeStep = field(default_factory=TimeStep)
    stopping: Stopping = field(default_factory=Stopping)
    checks: Checks = field(default_factory=Checks)
    fidelity: Fidelity = field(default_factory=Fidelity, metadata=ADDED_LATER)
    plate: Optional[Plate] = field(default=None, metadata=ADDED_LATER)
    supply: Optional[Supply] = field(default=None, metadata=ADDED_LATER)
    recoater: Optional[Recoater] = field(default=None, metadata=ADDED_LATER)

    # ---------------------------------------------------------------- derived values
    @property
    def wall_material(self) -> Material:
        return self.materials[self.box.wall_material]

    @property
    def plate_height(self) -> float:
        """Height [m] of the build plate's top (0 without a plate: the floor)."""
        if self.plate is None or self.plate.kind == "smooth":
            return 0.0
        if self.plate.kind == "rough":
            return self.plate.sphere_diameter
        return self.plate.bed_height

    @property
    def material_names(self) -> list:
        """Material names in a fixed order; a bed's ``material_ids`` index this list."""
        return sorted(self.materials)

    def material_index(self, name: str) -> int:
        return self.material_names.index(name)

    def to_dict(self) -> dict:
        return scene_to_dict(self)

    def identity(self) -> str:
        """A short hash of the canonical parameters (sorted-key JSON): the run id."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def with_assignments(self, assignments) -> "Scene":
        """``with_overrides`` from command-line strings ``"dotted.path=VALUE"`` (VALUE as TOML)."""
        overrides = {}
        for text in assignments:
            path, sep, value = text.partition("=")
            if not sep:
                raise ConfigError(text, text, "an override must read dotted.path=VALUE")
            try:
                overrides[path.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
            except tomllib.TOMLDecodeError:
                raise ConfigError(path.strip(), value, "must be a TOML value (quote strings)") from None
        return self.with_overrides(overrides)

    def with_overrides(self, overrides: dict) -> "Scene":
        """A new validated scene with dotted-path overrides, e.g.
        ``{"materials.PA12_soft.friction": 0.3, "insertion.group_size": 100}``."""
        data = self.to_dict()
        for path, value in overrides.items():
            if path.startswith("fidelity.") and isinstance(data.get("fidelity"), str):
                data["fidelity"] = {"preset": data["fidelity"]}  # a preset name is the table's preset
            _set_path(data, path, value)
        return scene_from_dict(data)


# --------------------------------------------------------------------------- parsing

_SECTIONS = {
    "powder": Powder, "box": Box, "insertion": Insertion, "contact": Contact,
    "time_step": TimeStep, "stopping": Stopping, "checks": Checks,
}


def _list_index(node: list, keys: list, i: int) -> int:
    """keys[i] as an index of the list ``node``, else ConfigError naming the path so far."""
    try:
        k = int(keys[i])
        node[k]
    except (ValueError, IndexError):
        raise ConfigError(".".join(keys[: i + 1]), keys[i],
                          f"no such list element: {'.'.join(keys[:i]) or 'the list'} has {len(node)} "
                          f"(indices 0 to {len(node) - 1})") from None
    return k


def _set_path(data: dict, path: str, value):
    keys = path.split(".")
    node = data
    for i, key in enumerate(keys[:-1]):
        if isinstance(node, list):
            node = node[_list_index(node, keys, i)]
        else:
            if key not in node or not isinstance(node[key], (dict, list)):
                node[key] = {}
            node = node[key]
        if not isinstance(node, (dict, list)):
            raise ConfigError(".".join(keys[: i + 1]), node, f"is a value, it has no field {keys[i + 1]!r}")
    if isinstance(node, list):
        node[_list_index(node, keys, len(keys) - 1)] = value
    else:
        node[keys[-1]] = value


def _check_keys(cls, data: dict, where: str, ignore=()):
    if not isinstance(data, dict):
        raise ConfigError(where, data, "must be a table")
    names = {f.name for f in fields(cls)}
    for key in data:
        if key not in names and key not in ignore:
            raise ConfigError(f"{where}.{key}" if where else key, data[key],
                              f"unknown key; allowed keys: {', '.join(sorted(names - {'name'} if cls is Material else names))}")
    for f in fields(cls):
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if required and f.name not in data and f.name not in ignore:
            raise ConfigError(f"{where}.{f.name}" if where else f.name, None, "required key is missing")


def _number(path, value, *, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(path, value, "must be a number")
    if integer:
        if isinstance(value, float) and not value.is_integer():
            raise ConfigError(path, value, "must be a whole number")
        return int(value)
    if not math.isfinite(value):
        raise ConfigError(path, value, "must be finite")
    return float(value)


def _positive(path, value, *, integer=False):
    v = _number(path, value, integer=integer)
    if v <= 0:
        raise ConfigError(path, value, "must be > 0")
    return v


def _threads(value):
    """``checks.threads``: an integer > 0, or "auto" (``yadelib.threads.resolve``)."""
    if value == "auto":
        return value
    if isinstance(value, str):
        raise ConfigError("checks.threads", value, 'must be an integer > 0 or "auto"')
    return _positive("checks.threads", value, integer=True)


def _choice(path, value, allowed):
    if value not in allowed:
        raise ConfigError(path, value, f"must be one of {', '.join(repr(a) for a in allowed)}")
    return value


def _law_fields(law, section: str, data: dict, where: str) -> dict:
    """The values of ``law``'s fields of ``section`` ("contact" or "material") taken out of
    ``data``, checked, defaults filled in."""
    out = {}
    for f in law.fields:
        if f.section != section:
            continue
        value = data.pop(f.name, f.default)
        try:
            out[f.name] = f.check(value)
        except ValueError as exc:
            raise ConfigError(f"{where}.{f.name}", value, f"{exc} (contact.law = {law.name!r}: {f.doc})") from None
    return out


def _refuse_other_laws_fields(law, section: str, data: dict, where: str) -> None:
    """A field that another registered law reads (``surface_energy`` of ``hertz_mindlin_dmt``
    under ``viscoelastic``) is refused naming the laws that read it."""
    for key in data:
        if any(f.section == section and f.name == key for f in law.fields):
            continue
        readers = [n for n in laws.names() if any(f.section == section and f.name == key for f in laws.get(n).fields)]
        if readers:
            raise ConfigError(f"{where}.{key}", data[key],
                              f"is read by contact.law = {', '.join(repr(n) for n in readers)} only, not by "
                              f"contact.law = {law.name!r}")


def _material(name: str, data: dict, law) -> Material:
    where = f"materials.{name}"
    data = dict(data)
    base = data.pop("base", None)
    _refuse_other_laws_fields(law, "material", data, where)
    law_fields = _law_fields(law, "material", data, where)
    values = {}
    if base is not None:
        if not isinstance(base, str) or base not in CATALOGUE:
            raise ConfigError(f"{where}.base", base, f"must be one of the catalogue: {', '.join(CATALOGUE)}")
        values.update(CATALOGUE[base])
    _check_keys(Material, data, where, ignore=("name", "density", "youngs_modulus", "poisson_ratio"))
    values.update(data)
    for key in ("density", "youngs_modulus", "poisson_ratio"):
        if key not in values:
            raise ConfigError(f"{where}.{key}", None, "required key is missing (or give base = a catalogue name)")
    values["name"] = name
    values["density"] = _positive(f"{where}.density", values["density"])
    values["youngs_modulus"] = _positive(f"{where}.youngs_modulus", values["youngs_modulus"])
    nu = _number(f"{where}.poisson_ratio", values["poisson_ratio"])
    if not -1.0 < nu < 0.5:
        raise ConfigError(f"{where}.poisson_ratio", nu, "must be in (-1, 0.5)")
    values["poisson_ratio"] = nu
    e = _number(f"{where}.restitution", values.get("restitution", TABLE_3_1_RESTITUTION))
    if not 0.0 < e <= 1.0:
        raise ConfigError(f"{where}.restitution", e, "must be in (0, 1]")
    values["restitution"] = e
    mu = _number(f"{where}.friction", values.get("friction", TABLE_3_1_FRICTION))
    if mu < 0:
        raise ConfigError(f"{where}.friction", mu, "must be >= 0")
    values["friction"] = mu
    values["source"] = str(values.get("source", ""))
    if base is not None and "base" not in values["source"]:
        overridden = sorted(k for k in data if k in ("density", "youngs_modulus", "poisson_ratio"))
        note = f"catalogue {base}" + (f", overridden: {', '.join(overridden)}" if overridden else "")
        values["source"] = f"{note}; {CATALOGUE[base]['source']}" if not data.get("source") else values["source"]
    values["law_fields"] = law_fields
    return Material(**values)


def _size_distribution(where: str, data: dict) -> SizeDistribution:
    _check_keys(SizeDistribution, data, where)
    kind = _choice(f"{where}.kind", data["kind"], ("discrete", "normal", "lognormal", "d10_d50_d90"))
    basis = _choice(f"{where}.basis", data.get("basis", "number"), ("number", "volume"))
    values = dict(kind=kind, basis=basis)
    if kind == "discrete":
        for key in ("diameters", "fractions"):
            if key not in data:
                raise ConfigError(f"{where}.{key}", None, "required for kind = 'discrete'")
            if not isinstance(data[key], (list, tuple)) or not data[key]:
                raise ConfigError(f"{where}.{key}", data[key], "must be a non-empty list")
        d = tuple(_positive(f"{where}.diameters[{i}]", x) for i, x in enumerate(data["diameters"]))
        f = tuple(_number(f"{where}.fractions[{i}]", x) for i, x in enumerate(data["fractions"]))
        if len(d) != len(f):
            raise ConfigError(f"{where}.fractions", list(f), f"must have as many entries as diameters ({len(d)})")
        if any(x < 0 for x in f):
            raise ConfigError(f"{where}.fractions", list(f), "must all be >= 0")
        if abs(sum(f) - 1.0) > 1e-6:
            raise ConfigError(f"{where}.fractions", list(f), f"must sum to 1 (they sum to {sum(f):.6g})")
        if len(set(d)) != len(d):
            raise ConfigError(f"{where}.diameters", list(d), "must be distinct")
        values.update(diameters=d, fractions=f)
    else:
        for key in ("d_min", "d_max"):
            if key not in data:
                raise ConfigError(f"{where}.{key}", None, f"required for kind = {kind!r} (truncation bound)")
        dmin = _positive(f"{where}.d_min", data["d_min"])
        dmax = _positive(f"{where}.d_max", data["d_max"])
        if dmax <= dmin:
            raise ConfigError(f"{where}.d_max", dmax, f"must be > d_min ({dmin})")
        values.update(d_min=dmin, d_max=dmax)
        if kind in ("normal", "lognormal"):
            for key in ("mean", "std"):
                if key not in data:
                    raise ConfigError(f"{where}.{key}", None, f"required for kind = {kind!r}")
            mean = _positive(f"{where}.mean", data["mean"])
            std = _number(f"{where}.std", data["std"])
            if std < 0:
                raise ConfigError(f"{where}.std", std, "must be >= 0")
            if kind == "lognormal" and std == 0:
                raise ConfigError(f"{where}.std", std, "must be > 0 for a lognormal (use discrete for one size)")
            if not dmin <= mean <= dmax:
                raise ConfigError(f"{where}.mean", mean, f"must lie in [d_min, d_max] = [{dmin}, {dmax}]")
            values.update(mean=mean, std=std)
        else:
            q = {}
            for key in ("d10", "d50", "d90"):
                if key not in data:
                    raise ConfigError(f"{where}.{key}", None, "required for kind = 'd10_d50_d90'")
                q[key] = _positive(f"{where}.{key}", data[key])
            if not dmin < q["d10"] < q["d50"] < q["d90"] < dmax:
                raise ConfigError(f"{where}.d50", q["d50"], "need d_min < d10 < d50 < d90 < d_max")
            values.update(q)
    return SizeDistribution(**values)


def _powder(data: dict, materials: dict) -> Powder:
    _check_keys(Powder, data, "powder")
    basis = _choice("powder.fraction_basis", data.get("fraction_basis", "number"), ("number", "volume"))
    comps = data["components"]
    if not isinstance(comps, list) or not comps:
        raise ConfigError("powder.components", comps, "must be a non-empty list of components")
    out = []
    for i, c in enumerate(comps):
        where = f"powder.components[{i}]"
        _check_keys(Component, c, where)
        mat = c["material"]
        if not isinstance(mat, str) or mat not in materials:
            raise ConfigError(f"{where}.material", mat, f"must name a material of [materials]: {', '.join(sorted(materials))}")
        frac = _number(f"{where}.fraction", c.get("fraction", 1.0))
        if not 0 < frac <= 1:
            raise ConfigError(f"{where}.fraction", frac, "must be in (0, 1]")
        psd = _size_distribution(f"{where}.size_distribution", c["size_distribution"])
        name = check_name(f"{where}.name", c["name"]) if c.get("name", "") != "" else mat
        out.append(Component(material=mat, size_distribution=psd, fraction=frac, name=name))
    total = sum(c.fraction for c in out)
    if abs(total - 1.0) > 1e-6:
        raise ConfigError("powder.components.fraction", [c.fraction for c in out], f"must sum to 1 (they sum to {total:.6g})")
    return Powder(components=tuple(out), fraction_basis=basis)


def _lateral_bounds(ins: dict, box, d_max: float) -> dict:
    """insertion.x_min ... y_max checked: inside the box, at least 1.1 d_max wide (room for the
    largest sphere); a bound on the box's edge is stored as None (the default), so that a
    volume written out to the full cross-section is the default one."""
    out = {}
    for axis, length in (("x", box.length_x), ("y", box.length_y)):
        lo_key, hi_key = f"{axis}_min", f"{axis}_max"
        lo = _number(f"insertion.{lo_key}", ins[lo_key]) if lo_key in ins else 0.0
        hi = _number(f"insertion.{hi_key}", ins[hi_key]) if hi_key in ins else length
        if not 0.0 <= lo < length:
            raise ConfigError(f"insertion.{lo_key}", lo, f"must be in [0, box.length_{axis} = {length}) [m]")
        if not lo < hi <= length:
            raise ConfigError(f"insertion.{hi_key}", hi, f"must be in (insertion.{lo_key} = {lo}, box.length_{axis} = "
                                                         f"{length}] [m]")
        full = lo == 0.0 and hi == length
        if not full and hi - lo < 1.1 * d_max:  # (the box's own width has the rules of box.length_x/y)
            raise ConfigError(f"insertion.{hi_key}", hi, f"must leave the volume at least 1.1 x the largest diameter "
                                                         f"({1.1 * d_max:.4g} m) wide (insertion.{lo_key} = {lo})")
        out[lo_key] = None if full else lo
        out[hi_key] = None if full else hi
    return out


def _finite_or_auto(path, value):
    if value == "auto":
        return value
    return _positive(path, value)


def scene_from_dict(data: dict) -> Scene:
    """Build and validate a :class:`Scene` from plain data (as read from TOML)."""
    data = copy.deepcopy(data)
    _check_keys(Scene, data, "")
    name = check_name("name", data["name"])
    seed = _number("seed", data.get("seed", 1), integer=True)
    if seed < 0:
        raise ConfigError("seed", seed, "must be >= 0")
    gravity = _positive("gravity", data.get("gravity", 9.81))

    mats = data["materials"]
    if not isinstance(mats, dict) or not mats:
        raise ConfigError("materials", mats, "must be a table with at least one material")
    for k in mats:
        if not NAME_PATTERN.fullmatch(k):
            raise ConfigError("materials", k, f"a material's name must have {NAME_CHARACTERS}")
        if not isinstance(mats[k], (dict, str)):
            raise ConfigError(f"materials.{k}", mats[k], "must be a table of material fields or a catalogue name")
    c = data.get("contact", {})
    if not isinstance(c, dict):
        raise ConfigError("contact", c, "must be a table")
    law_name = c.get("law", "hertz_mindlin")
    if law_name not in laws.names():
        raise ConfigError("contact.law", law_name, f"must be one of {', '.join(repr(a) for a in laws.names())}")
    law = laws.get(law_name)
    materials = {k: _material(k, v if isinstance(v, dict) else {"base": v}, law) for k, v in mats.items()}

    powder = _powder(data["powder"], materials)

    b = data["box"]
    _check_keys(Box, b, "box")
    box = Box(
        kind=_choice("box.kind", b["kind"], ("periodic", "walled")),
        length_x=_positive("box.length_x", b["length_x"]),
        length_y=_positive("box.length_y", b["length_y"]),
        height=_positive("box.height", b["height"]),
        wall_material=b.get("wall_material", "") or powder.components[0].material,
    )
    if not isinstance(box.wall_material, str) or box.wall_material not in materials:
        raise ConfigError("box.wall_material", box.wall_material, f"must name a material of [materials]: {', '.join(sorted(materials))}")

    d_min, d_max = powder_diameter_bounds(powder)
    for axis in ("length_x", "length_y"):
        length = getattr(box, axis)
        if box.kind == "periodic" and length < PERIODIC_MIN_LENGTH * d_max * (1 - 1e-12):
            raise ConfigError(f"box.{axis}", length, f"must be >= {PERIODIC_MIN_LENGTH} x the largest diameter "
                              f"({PERIODIC_MIN_LENGTH * d_max:.4g} m) in a periodic box: YADE's periodic collider "
                              "misses contacts of a sphere whose bounding box exceeds half the period")
        if box.kind == "walled" and length <= d_max:
            raise ConfigError(f"box.{axis}", length, f"must be > the largest diameter ({d_max:.4g} m)")

    ins = data["insertion"]
    _check_keys(Insertion, ins, "insertion")
    z_bottom = _number("insertion.z_bottom", ins["z_bottom"])
    z_top = _number("insertion.z_top", ins["z_top"])
    if z_bottom < 0:
        raise ConfigError("insertion.z_bottom", z_bottom, "must be >= 0 (the floor is z = 0)")
    if z_top - z_bottom < d_max:
        raise ConfigError("insertion.z_top", z_top, f"must be at least one largest diameter ({d_max:.4g} m) above z_bottom ({z_bottom})")
    if z_top > box.height:
        raise ConfigError("insertion.z_top", z_top, f"must be <= box.height ({box.height})")
    target_kind = _choice("insertion.target_kind", ins["target_kind"], ("particles", "solid_volume", "bed_height"))
    target_value = _positive("insertion.target_value", ins["target_value"], integer=target_kind == "particles")
    if target_kind == "bed_height" and target_value >= z_bottom:
        raise ConfigError("insertion.target_value", target_value, f"a bed_height target must lie below insertion.z_bottom ({z_bottom})")
    phi_assumed = _number("insertion.assumed_packing_fraction", ins.get("assumed_packing_fraction", 0.58))
    if not 0 < phi_assumed < 0.75:
        raise ConfigError("insertion.assumed_packing_fraction", phi_assumed, "must be in (0, 0.75)")
    insertion = Insertion(
        z_bottom=z_bottom, z_top=z_top,
        group_size=_positive("insertion.group_size", ins["group_size"], integer=True),
        target_kind=target_kind, target_value=target_value,
        interval=_finite_or_auto("insertion.interval", ins.get("interval", "auto")),
        follow_surface=bool(_choice("insertion.follow_surface", ins.get("follow_surface", False), (True, False))),
        surface_gap=_number("insertion.surface_gap", ins.get("surface_gap", 0.0)),
        velocity=_number("insertion.velocity", ins.get("velocity", 0.0)),
        assumed_packing_fraction=phi_assumed,
        max_attempts=_positive("insertion.max_attempts", ins.get("max_attempts", 200), integer=True),
        velocity_rule=_choice("insertion.velocity_rule", ins.get("velocity_rule", "constant"), VELOCITY_RULES),
        **_lateral_bounds(ins, box, d_max),
    )
    if insertion.surface_gap < 0:
        raise ConfigError("insertion.surface_gap", insertion.surface_gap, "must be >= 0")
    if insertion.follow_surface and insertion.surface_gap <= 0:
        raise ConfigError("insertion.surface_gap", insertion.surface_gap,
                          "must be > 0 with insertion.follow_surface = true: a group that has just landed is the "
                          "surface, so with no gap it never leaves the insertion volume")
    if insertion.velocity > 0:
        raise ConfigError("insertion.velocity", insertion.velocity, "must be <= 0 (downwards, m/s) or 0")

    c = dict(c)
    _refuse_other_laws_fields(law, "contact", c, "contact")
    contact_law_fields = _law_fields(law, "contact", c, "contact")
    _check_keys(Contact, c, "contact")
    contact = Contact(
        law=law_name,
        contact_time=_number("contact.contact_time", c.get("contact_time", 0.0)),
        reference_speed=_number("contact.reference_speed", c.get("reference_speed", 0.0)),
        law_fields=contact_law_fields,
    )
    if contact.contact_time < 0:
        raise ConfigError("contact.contact_time", contact.contact_time, "must be >= 0 (0 = automatic)")
    if contact.reference_speed < 0:
        raise ConfigError("contact.reference_speed", contact.reference_speed, "must be >= 0 (0 = automatic)")

    for problem in law.check(contact, materials):
        raise ConfigError(*problem)

    t = data.get("time_step", {})
    _check_keys(TimeStep, t, "time_step")
    rule = _choice("time_step.rule", t.get("rule", law.default_time_step_rule), ("rayleigh", "contact_time", "fixed"))
    default_fraction = 0.02 if rule == "contact_time" else 0.1
    time_step = TimeStep(rule=rule, fraction=_positive("time_step.fraction", t.get("fraction", default_fraction)),
                         value=_number("time_step.value", t.get("value", 0.0)))
    if rule == "fixed" and time_step.value <= 0:
        raise ConfigError("time_step.value", time_step.value, "must be > 0 with rule = 'fixed'")
    if rule == "contact_time" and not law.has_contact_time:
        with_tc = ", ".join(repr(n) for n in laws.names() if laws.get(n).has_contact_time)
        raise ConfigError("time_step.rule", rule, f"'contact_time' applies to a law with a fixed contact time "
                          f"(contact.law = {with_tc}) only")
    if time_step.fraction > 1:
        raise ConfigError("time_step.fraction", time_step.fraction, "must be in (0, 1]")

    s = data.get("stopping", {})
    _check_keys(Stopping, s, "stopping")
    stopping = Stopping(
        ke_threshold=_positive("stopping.ke_threshold", s.get("ke_threshold", 1e-4)),
        max_time=_positive("stopping.max_time", s.get("max_time", 1.0)),
        check_interval=_positive("stopping.check_interval", s.get("check_interval", 1e-3)),
        max_settle_time=_number("stopping.max_settle_time", s.get("max_settle_time", 0.0)),
        quiet_checks=_positive("stopping.quiet_checks", s.get("quiet_checks", 2), integer=True),
    )
    if stopping.max_settle_time < 0:
        raise ConfigError("stopping.max_settle_time", stopping.max_settle_time,
                          "must be >= 0 [s] (0: no cap after the last insertion)")
    k = data.get("checks", {})
    _check_keys(Checks, k, "checks")
    checks = Checks(
        max_overlap_fraction=_positive("checks.max_overlap_fraction", k.get("max_overlap_fraction", 0.05)),
        track_energy=bool(_choice("checks.track_energy", k.get("track_energy", False), (True, False))),
        threads=_threads(k.get("threads", 1)),
        ranks=_positive("checks.ranks", k.get("ranks", 1), integer=True),
    )
    if checks.max_overlap_fraction >= 1:
        raise ConfigError("checks.max_overlap_fraction", checks.max_overlap_fraction, "must be in (0, 1)")
    plate, supply, recoater = _spreading(data, box, insertion, powder, stopping, gravity)
    scene = Scene(name=name, seed=seed, gravity=gravity, materials=materials, powder=powder, box=box,
                  insertion=insertion, contact=contact, time_step=time_step, stopping=stopping, checks=checks,
                  plate=plate, supply=supply, recoater=recoater)
    default_time_step = TimeStep(rule=law.default_time_step_rule,
                                 fraction=0.02 if law.default_time_step_rule == "contact_time" else 0.1)
    return _apply_fidelity(scene, data.get("fidelity", "reference"), default_time_step)


def _section_fields(cls, data: dict, where: str, kind: str, own: dict):
    """Refuse the fields of ``where`` that belong to another kind than ``kind``: ``own`` maps each
    kind-specific field to the kinds that read it."""
    for key, kinds in own.items():
        if key in data and kind not in kinds:
            raise ConfigError(f"{where}.{key}", data[key], f"is read with {where}.kind = "
                              f"{' or '.join(repr(k) for k in kinds)} only, not {kind!r}")


def _spreading(data: dict, box: Box, insertion: Insertion, powder: Powder, stopping: Stopping,
               gravity: float) -> tuple:
    """(plate, supply, recoater) of the optional sections [plate], [supply], [recoater], checked
    against the box, the insertion volume (the supply), the powder and the stopping rule (the
    supply's release cap); (None, None, None) for a scene without them."""
    from .psd import powder_diameter_bounds

    p, u, r = data.get("plate"), data.get("supply"), data.get("recoater")
    if r is None:
        for key, value in (("plate", p), ("supply", u)):
            if value is not None:
                raise ConfigError(key, value, "needs a [recoater] section (a plate and a supply are spread by a recoater)")
        return None, None, None
    d_min, d_max = powder_diameter_bounds(powder)
    _check_keys(Recoater, r, "recoater")
    kind = _choice("recoater.kind", r["kind"], RECOATER_KINDS)
    _section_fields(Recoater, r, "recoater", kind, RECOATER_KIND_FIELDS)
    speed = _positive("recoater.speed", r["speed"])
    if speed > RECOATER_MAX_SPEED:
        raise ConfigError("recoater.speed", speed, f"must be in (0, {RECOATER_MAX_SPEED}] m/s (machines spread at "
                                                   f"{TYPICAL_SPEED[0]}-{TYPICAL_SPEED[1]} m/s)")
    gap = _number("recoater.gap", r["gap"])
    if gap <= 0:
        raise ConfigError("recoater.gap", gap, "must be > 0 [m] (the layer thickness: the tool's lowest point above "
                                               "the plate; at 0 or below it would cut into the plate)")
    x_start, x_end = _number("recoater.x_start", r["x_start"]), _number("recoater.x_end", r["x_end"])
    n_layers = _positive("recoater.layers", r.get("layers", 1), integer=True)
    layer_thickness = _number("recoater.layer_thickness", r.get("layer_thickness", 0.0))
    if layer_thickness < 0:
        raise ConfigError("recoater.layer_thickness", layer_thickness, "must be >= 0 [m] (how far the platform is "
                                                                       "lowered before each later layer; 0: the gap)")
    many = {"layers": n_layers, "layer_thickness": layer_thickness}
    if kind == "blade":
        if "thickness" not in r:
            raise ConfigError("recoater.thickness", None, "required with recoater.kind = 'blade' [m]")
        thickness = _positive("recoater.thickness", r["thickness"])
        edge = _number("recoater.edge_radius", r.get("edge_radius", 0.0))
        if not 0 <= edge <= thickness / 2:
            raise ConfigError("recoater.edge_radius", edge, f"must be in [0, recoater.thickness / 2 = {thickness / 2}] [m]")
        height = _number("recoater.height", r.get("height", 0.0))
        if height < 0:
            raise ConfigError("recoater.height", height, "must be >= 0 [m] (0: up to box.height less the largest "
                                                         "diameter)")
        recoater = Recoater(kind=kind, speed=speed, gap=gap, x_start=x_start, x_end=x_end, thickness=thickness,
                            edge_radius=edge, height=height, **many)
    else:
        for key in ("radius", "angular_speed"):
            if key not in r:
                raise ConfigError(f"recoater.{key}", None, "required with recoater.kind = 'roller'")
        radius = _positive("recoater.radius", r["radius"])
        omega = _number("recoater.angular_speed", r["angular_speed"])
        if omega < 0:
            raise ConfigError("recoater.angular_speed", omega, "must be >= 0 [rad/s] (the roller counter-rotates: "
                                                               "its lowest line moves along +x)")
        recoater = Recoater(kind=kind, speed=speed, gap=gap, x_start=x_start, x_end=x_end, radius=radius,
                            angular_speed=omega, **many)
    if box.kind != "periodic":
        raise ConfigError("box.kind", box.kind, "must be 'periodic' with a [recoater]: the width (y) is periodic and "
                                                "the spreading direction (x) open, ending in the collector")
    half = recoater.half_width
    if x_start - half < 0:
        raise ConfigError("recoater.x_start", x_start, f"must be >= the tool's half width ({half:.4g} m): the tool "
                                                       "starts inside the box")
    if x_end <= x_start:
        raise ConfigError("recoater.x_end", x_end, f"must be > recoater.x_start = {x_start} [m]")

    p = {} if p is None else p
    _check_keys(Plate, p, "plate")
    pkind = _choice("plate.kind", p.get("kind", "smooth"), PLATE_KINDS)
    _section_fields(Plate, p, "plate", pkind, PLATE_KIND_FIELDS)
    if "length_x" not in p:
        raise ConfigError("plate.length_x", None, "required key is missing (the plate's far edge [m])")
    length = _positive("plate.length_x", p["length_x"])
    room = 4 * d_max
    if length > box.length_x - room:
        raise ConfigError("plate.length_x", length, f"must be <= box.length_x - 4 x the largest diameter "
                                                    f"({box.length_x - room:.4g} m): room for the collector")
    if x_end + half > box.length_x - 2 * d_max:
        raise ConfigError("recoater.x_end", x_end, f"must leave the tool 2 x the largest diameter inside the box: "
                                                   f"x_end + half width <= {box.length_x - 2 * d_max - half:.4g} m")
    diameter = _number("plate.sphere_diameter", p.get("sphere_diameter", 0.0))
    if diameter < 0:
        raise ConfigError("plate.sphere_diameter", diameter, "must be >= 0 [m] (0: the powder's smallest diameter)")
    if pkind == "rough" and diameter == 0:
        diameter = d_min
    bed_height = _number("plate.bed_height", p.get("bed_height", 0.0))
    if pkind == "bed" and not 2 * d_max <= bed_height < insertion.z_bottom:
        raise ConfigError("plate.bed_height", bed_height, f"must be in [2 x the largest diameter = {2 * d_max:.4g}, "
                                                          f"insertion.z_bottom = {insertion.z_bottom}) [m]")
    plate = Plate(kind=pkind, length_x=length, sphere_diameter=diameter, bed_height=bed_height)
    plate_top = {"smooth": 0.0, "rough": diameter, "bed": bed_height}[pkind]

    u = {} if u is None else u
    _check_keys(Supply, u, "supply")
    supply = Supply(kind=_choice("supply.kind", u.get("kind", "heap"), SUPPLY_KINDS),
                    ke_threshold=_number("supply.ke_threshold", u.get("ke_threshold", 0.0)),
                    max_settle_time=_number("supply.max_settle_time", u.get("max_settle_time", 0.0)))
    if supply.ke_threshold < 0:
        raise ConfigError("supply.ke_threshold", supply.ke_threshold,
                          "must be >= 0 (0: the scene's stopping.ke_threshold releases the supply)")
    if supply.max_settle_time < 0:
        raise ConfigError("supply.max_settle_time", supply.max_settle_time,
                          "must be >= 0 [s] (0: no cap, the supply is released only by its KE*)")
    if supply.max_settle_time > 0:
        fall = math.sqrt(2.0 * max(insertion.z_top - plate_top, 0.0) / gravity) if gravity > 0 else 0.0
        if supply.max_settle_time < 2.0 * fall:
            raise ConfigError("supply.max_settle_time", supply.max_settle_time,
                              f"must be >= twice the free-fall time from insertion.z_top to the plate "
                              f"({2.0 * fall:.4g} s): a shorter cap releases a supply whose last group is still falling")
        if stopping.max_settle_time > 0 and supply.max_settle_time >= stopping.max_settle_time:
            raise ConfigError("supply.max_settle_time", supply.max_settle_time,
                              f"must be < stopping.max_settle_time = {stopping.max_settle_time} s, which would end "
                              "the run before the cap releases the supply")
        if supply.max_settle_time >= stopping.max_time:
            raise ConfigError("supply.max_settle_time", supply.max_settle_time,
                              f"must be < stopping.max_time = {stopping.max_time} s, which would end the run first")
    x_lo, x_hi = insertion.x_min, insertion.x_max
    if x_lo is None and x_hi is None:
        raise ConfigError("insertion.x_min", None, "must be set with a [recoater]: the supply is poured into an "
                                                   "insertion sub-rectangle (insertion.x_min, x_max) in front of the tool")
    x_lo = 0.0 if x_lo is None else x_lo
    if x_lo < x_start + half:
        raise ConfigError("insertion.x_min", x_lo, f"must be >= recoater.x_start + the tool's half width "
                                                   f"({x_start + half:.4g} m): the supply lies in front of the tool "
                                                   "(every sphere of an insertion sub-rectangle lies inside it)")
    if (x_hi if x_hi is not None else box.length_x) > length:
        raise ConfigError("insertion.x_max", x_hi, f"must be <= plate.length_x = {length} [m]: the supply lies on "
                                                   "the plate")
    if insertion.y_min is not None or insertion.y_max is not None:
        raise ConfigError("insertion.y_min", insertion.y_min, "must be left out with a [recoater]: the supply spans "
                                                              "the periodic width")
    if insertion.follow_surface:
        raise ConfigError("insertion.follow_surface", True, "must be false with a [recoater] (the supply is poured "
                                                             "once, onto the plate)")
    if insertion.z_bottom < plate_top + gap + d_max:
        raise ConfigError("insertion.z_bottom", insertion.z_bottom, f"must be >= the plate height + recoater.gap + the "
                                                                    f"largest diameter ({plate_top + gap + d_max:.4g} m)")
    if kind == "blade" and recoater.height and plate_top + gap + recoater.height > box.height:
        raise ConfigError("recoater.height", recoater.height, f"must keep the blade below box.height = {box.height} m")
    if kind == "roller" and plate_top + gap + 2 * recoater.radius > box.height:
        raise ConfigError("recoater.radius", recoater.radius, f"must keep the roller below box.height = {box.height} m")
    if n_layers > 1:
        if pkind == "bed":
            raise ConfigError("recoater.layers", n_layers, "must be 1 with plate.kind = 'bed'")
        rise = (n_layers - 1) * (layer_thickness or gap)  # the last layer's supply and tool, above the first's
        if insertion.z_top + rise > box.height - 2 * d_max:
            raise ConfigError("recoater.layers", n_layers, f"leaves the last layer's supply (insertion.z_top + "
                                                           f"{n_layers - 1} x the layer thickness = "
                                                           f"{insertion.z_top + rise:.4g} m) above box.height - 2 x the "
                                                           f"largest diameter ({box.height - 2 * d_max:.4g} m)")
        top = plate_top + gap + rise + (2 * recoater.radius if kind == "roller" else recoater.height)
        if top > box.height:
            raise ConfigError("recoater.layers", n_layers, f"lifts the last layer's tool above box.height = {box.height} m")
    return plate, supply, recoater


def spreading_warnings(scene) -> list:
    """Warnings (str) about a spreading scene's values that are allowed but unusual: a traverse
    speed outside TYPICAL_SPEED, a gap outside TYPICAL_GAP_D90 x D90."""
    from .psd import powder_volume_quantile

    r = scene.recoater
    if r is None:
        return []
    out = []
    if not TYPICAL_SPEED[0] <= r.speed <= TYPICAL_SPEED[1]:
        out.append(f"recoater.speed = {r.speed} m/s is outside the {TYPICAL_SPEED[0]}-{TYPICAL_SPEED[1]} m/s of "
                   "powder-bed machines")
    d90 = powder_volume_quantile(scene.powder, 0.9)
    lo, hi = TYPICAL_GAP_D90
    if not lo * d90 <= r.gap <= hi * d90:
        out.append(f"recoater.gap = {r.gap} m is {r.gap / d90:.2f} x D90 ({d90:.4g} m), outside the usual "
                   f"{lo}-{hi} x D90")
    return out


def _fidelity_section(value) -> tuple:
    """(preset, {override: value > 0}) of the scene's ``fidelity``: a preset name, or a table
    with ``preset`` and overrides."""
    data = {"preset": value} if isinstance(value, str) else value
    if not isinstance(data, dict):
        raise ConfigError("fidelity", value, f"must be a preset name ({', '.join(map(repr, fidelity_rules.PRESETS))}) "
                                             "or a table with preset and overrides")
    _check_keys(Fidelity, data, "fidelity", ignore=("given",))
    if "given" in data:
        raise ConfigError("fidelity.given", data["given"], "is not a scene field (the values a preset replaced)")
    preset = _choice("fidelity.preset", data.get("preset", "reference"), fidelity_rules.PRESETS)
    overrides = {}
    for key in fidelity_rules.OVERRIDES:
        if key in data:
            v = _number(f"fidelity.{key}", data[key])
            if v < 0 or (key == "stiffness_factor" and v > 1):
                raise ConfigError(f"fidelity.{key}", v, "must be in (0, 1] (0: computed by the preset)"
                                  if key == "stiffness_factor" else "must be > 0 (0: computed by the preset)")
            if v > 0:
                overrides[key] = v
    if overrides and preset == "reference":
        k = next(iter(overrides))
        raise ConfigError(f"fidelity.{k}", overrides[k], "overrides the fast preset only; with fidelity = "
                          "'reference' set the scene's own fields (materials, time_step, stopping)")
    return preset, overrides


def _apply_fidelity(scene: Scene, value, default_time_step: TimeStep) -> Scene:
    """``scene`` with its fidelity preset applied (``yadelib.fidelity``): for ``fast``, E x the
    computed factor, the computed Δt (rule 'fixed') and KE* threshold, the values as written kept
    in ``Fidelity.given``."""
    preset, overrides = _fidelity_section(value)
    if preset == "reference":
        return scene
    if scene.time_step != default_time_step:
        raise ConfigError("time_step", scene_to_dict(scene)["time_step"],
                          f"is computed by fidelity = {preset!r}; leave [time_step] out (or at its default) and "
                          "override with fidelity.time_step_fraction")
    if scene.stopping.ke_threshold != Stopping().ke_threshold:
        raise ConfigError("stopping.ke_threshold", scene.stopping.ke_threshold,
                          f"is computed by fidelity = {preset!r}; leave it out (or at its default) and override "
                          "with fidelity.ke_threshold")
    settings, problems = fidelity_rules.fast_settings(scene, overrides)
    for problem in problems:
        raise ConfigError(*problem)
    given = {"youngs_modulus": {k: m.youngs_modulus for k, m in scene.materials.items()},
             "time_step": scene.time_step, "ke_threshold": scene.stopping.ke_threshold}
    run = fidelity_rules.softened(scene, settings.stiffness_factor)
    return dataclasses.replace(
        run, time_step=TimeStep(rule="fixed", fraction=scene.time_step.fraction, value=settings.time_step),
        stopping=dataclasses.replace(scene.stopping, ke_threshold=settings.ke_threshold),
        fidelity=Fidelity(preset=preset, given=given, **overrides))


def _stored(cls, data, where: str, rest: str = None):
    """``cls`` from stored plain data: known keys as stored (lists as tuples), missing ones at
    their defaults, other keys into the dict field ``rest`` (a law's fields) or ignored."""
    if not isinstance(data, dict):
        raise ConfigError(where, data, "must be a table (the stored scene cannot be read)")
    known = {f.name for f in fields(cls)}
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k in known}
    if rest is not None and rest not in data:
        values[rest] = {k: v for k, v in data.items() if k not in known}
    for f in fields(cls):
        if f.name not in values and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{where}.{f.name}" if where else f.name, None,
                              "required key is missing (the stored scene cannot be read)")
    return cls(**values)


def scene_from_stored(data: dict) -> Scene:
    """The scene a bed stored (``bed.scene``), read for analysis: every stored value is used as it
    is, keys added to the scene since default, unknown keys are ignored (a material's or
    [contact]'s are kept as law fields).  None of the rules of :func:`scene_from_dict` is
    applied: they are checked before a run, and a bed saved before a rule existed stays
    readable.  ConfigError only when a value the analysis needs is absent."""
    data = copy.deepcopy(data) if isinstance(data, dict) else data
    if not isinstance(data, dict) or not data:
        raise ConfigError("scene", data, "the bed stores no scene")
    mats = data.get("materials")
    if not isinstance(mats, dict) or not mats:
        raise ConfigError("materials", mats, "must be a table with at least one material (the stored scene cannot be read)")
    materials = {}
    for k, v in mats.items():
        v = {"base": v} if isinstance(v, str) else v
        if isinstance(v, dict) and isinstance(v.get("base"), str) and v["base"] in CATALOGUE:
            v = {**CATALOGUE[v["base"]], **{x: y for x, y in v.items() if x != "base"}}
        materials[k] = _stored(Material, dict(v, name=k) if isinstance(v, dict) else v, f"materials.{k}", "law_fields")
    p = data.get("powder")
    _stored(Powder, p, "powder")  # its keys
    comps = p["components"] if isinstance(p["components"], (list, tuple)) else [p["components"]]
    components = []
    for i, c in enumerate(comps):
        where = f"powder.components[{i}]"
        if not isinstance(c, dict):
            raise ConfigError(where, c, "must be a table (the stored scene cannot be read)")
        comp = _stored(Component, dict(c, size_distribution=_stored(SizeDistribution, c.get("size_distribution"),
                                                                    f"{where}.size_distribution")), where)
        components.append(dataclasses.replace(comp, name=comp.name or comp.material))
    powder = Powder(components=tuple(components), fraction_basis=p.get("fraction_basis", "number"))
    box = _stored(Box, data.get("box"), "box")
    if not box.wall_material:
        box = dataclasses.replace(box, wall_material=components[0].material)
    top = {"name": ""} | {k: data[k] for k in ("name", "seed", "gravity") if k in data}
    return Scene(**top, materials=materials, powder=powder, box=box,
                 insertion=_stored(Insertion, data.get("insertion"), "insertion"),
                 contact=_stored(Contact, data.get("contact", {}), "contact", "law_fields"),
                 time_step=_stored(TimeStep, data.get("time_step", {}), "time_step"),
                 stopping=_stored(Stopping, data.get("stopping", {}), "stopping"),
                 checks=_stored(Checks, data.get("checks", {}), "checks"),
                 fidelity=_stored(Fidelity, _stored_fidelity(data.get("fidelity", {})), "fidelity"),
                 **{k: _stored(cls, data[k], k) for k, cls in (("plate", Plate), ("supply", Supply),
                                                               ("recoater", Recoater)) if data.get(k) is not None})


def _stored_fidelity(value) -> dict:
    """A stored ``fidelity`` as a table (a preset name alone is the table's ``preset``); the values
    stored are the scene as written, so nothing is kept as replaced."""
    data = {"preset": value} if isinstance(value, str) else dict(value) if isinstance(value, dict) else value
    if isinstance(data, dict):
        data.pop("given", None)
    return data


def _default(f):
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def scene_to_dict(scene: Scene) -> dict:
    """Plain data of a scene, the form written to TOML and JSON."""
    def plain(obj):
        if dataclasses.is_dataclass(obj):
            return {f.name: plain(getattr(obj, f.name)) for f in fields(obj)
                    if not (f.metadata.get("written") and getattr(obj, f.name) == _default(f))}
        if isinstance(obj, (list, tuple)):
            return [plain(x) for x in obj]
        if isinstance(obj, dict):
            return {k: plain(v) for k, v in obj.items()}
        return obj

    d = plain(scene)
    for m in d["materials"].values():
        m.pop("name")
        m.update(m.pop("law_fields"))
    d["contact"].update(d["contact"].pop("law_fields"))
    for section, own in (("plate", PLATE_KIND_FIELDS), ("recoater", RECOATER_KIND_FIELDS)):
        if section in d:  # the fields of the section's kind only
            d[section] = {k: v for k, v in d[section].items() if k not in own or d[section]["kind"] in own[k]}
    fid = d.pop("fidelity", None)
    if fid is not None:
        # the scene as written: the values the preset replaced, then the preset and its overrides
        given = scene.fidelity.given
        if given:
            for k, e in given["youngs_modulus"].items():
                d["materials"][k]["youngs_modulus"] = e
            d["time_step"] = plain(given["time_step"])
            d["stopping"]["ke_threshold"] = given["ke_threshold"]
        over = {k: fid[k] for k in fidelity_rules.OVERRIDES if fid[k]}
        d["fidelity"] = dict(preset=fid["preset"], **over) if over else fid["preset"]
    return d


def read_scene_file(path) -> dict:
    """The plain data of a scene TOML file; :class:`SceneFileError` if it cannot be read."""
    if not os.path.exists(path):
        raise SceneFileError(path, "no such file")
    if os.path.isdir(path):
        raise SceneFileError(path, "is a folder, not a scene file")
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except UnicodeDecodeError as exc:
        raise SceneFileError(path, f"is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneFileError(path, f"is not valid TOML: {exc}") from None
    except OSError as exc:
        raise SceneFileError(path, f"cannot be read: {exc.strerror}") from None


def load_scene(path) -> Scene:
    """Read and validate a scene TOML file."""
    return scene_from_dict(read_scene_file(path))


def loads_scene(text: str) -> Scene:
    return scene_from_dict(tomllib.loads(text))


# --------------------------------------------------------------------------- TOML writing


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} to TOML")


def _toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def dumps_scene(scene: Scene) -> str:
    """TOML text of a scene (every field explicit)."""
    d = scene_to_dict(scene)
    lines = []
    for key in ("name", "seed", "gravity"):
        lines.append(f"{key} = {_toml_value(d[key])}")
    if isinstance(d.get("fidelity"), str):
        lines.append(f"fidelity = {_toml_value(d['fidelity'])}")
    for mname, m in d["materials"].items():
        lines.append(f"\n[materials.{_toml_key(mname)}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in m.items()]
    lines.append("\n[powder]")
    lines.append(f"fraction_basis = {_toml_value(d['powder']['fraction_basis'])}")
    for comp in d["powder"]["components"]:
        lines.append("\n[[powder.components]]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in comp.items()]
    for section in ("box", "insertion", "contact", "time_step", "stopping", "checks", "fidelity", "plate", "supply",
                    "recoater"):
        if section in ("fidelity", "plate", "supply", "recoater") and not isinstance(d.get(section), dict):
            continue
        lines.append(f"\n[{section}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in d[section].items()]
    return "\n".join(lines) + "\n"


def save_scene(scene: Scene, path):
    atomic_write(path, dumps_scene(scene))
