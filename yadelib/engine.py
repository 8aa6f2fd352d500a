"""The YADE side of a scene: materials, contact laws, box, engines, time step; bed read-out.

Importing this module imports YADE (from Debian's Python it adds YADE's path itself; under
``yade -x`` it uses the running YADE).  YADE takes its thread count from ``OMP_NUM_THREADS``
at that import (1 when nothing set it): a command sets the scene's count first
(``yadelib.threads.set_before_import``); ``check_threads`` compares the two afterwards.

Contact laws: the scene's law (``yadelib.laws.of(scene)``) gives each material's YADE
material and the Ip2/Law2 functors, with its pair values through MatchMakers
(``pair_table``); see ``yadelib/laws/``.
``NewtonIntegrator(damping=0)``: YADE's default numerical damping (0.2) is not physics.

The floor (and the side walls of a walled box) are thin fixed ``Box`` bodies; in a periodic
cell the floor spans 2 x FLOOR_PERIODS periods in x and y (``allowBiggerThanPeriod``): YADE does
not wrap positions and ``Ig2_Box_Sphere_ScGeom`` ignores periodic images, so a floor three
periods wide let a small sphere that had drifted more than one period sideways fall through.  Boxes get a
mass of 1 kg so that the viscoelastic law's reduced mass against them is the sphere's mass.
The collider sorts along z (``sortAxis=2``): its full (re)initialisation walks the sort axis
from each body's lower to its upper bound, and along x a floor wider than the period wraps
so that a sphere already within the floor's bounds (a bed restarted from a file, a sphere
placed near the floor) got no interaction and fell through; along z the floor is thin.
"""
from __future__ import annotations

import os
import sys

from . import contact, laws
from .bed import FLOOR, X_HIGH, X_LOW, Y_HIGH, Y_LOW, Bed, bed_from_scene_box

YADE_PY = "/usr/lib/x86_64-linux-gnu/yade-double/py"


def import_yade(threads: int = 1):
    """Import YADE (once) and return the ``yade`` module; ``threads`` is its thread count
    unless ``OMP_NUM_THREADS`` is set (YADE reads it at the import, never again).

    From a plain Python, YADE's start-up imports IPython only to read its version
    (``yade.runtime.ipython_version``, for YADE's interactive shell, which a script never
    starts): the whole of IPython cost 0.3 s of CPU of the 0.95 s the import took
    (``benchmarks/time_to_bed.py``).  While YADE is imported, ``IPython`` is a stand-in module
    that carries the installed version and nothing else; it is taken out again afterwards, so
    a later ``import IPython`` gets the real one."""
    if "yade" not in sys.modules:
        os.environ.setdefault("OMP_NUM_THREADS", str(threads))
        if YADE_PY not in sys.path:
            sys.path.insert(0, YADE_PY)
        stand_in = _ipython_version_stand_in()
        try:
            import yade  # noqa: F401
        finally:
            if stand_in is not None and sys.modules.get("IPython") is stand_in:
                del sys.modules["IPython"]
    import yade  # noqa: F401,F811

    return yade


def _ipython_version_stand_in():
    """Put a module ``IPython`` holding only ``__version__`` (the installed IPython's, from its
    package metadata) into ``sys.modules`` and return it; None (nothing done) when IPython is
    already imported or its version cannot be read, so YADE imports the real one."""
    if "IPython" in sys.modules:
        return None
    import importlib.metadata
    import types

    try:
        version = importlib.metadata.version("ipython")
    except importlib.metadata.PackageNotFoundError:
        return None
    module = types.ModuleType("IPython", "stand-in while YADE is imported (yadelib.engine.import_yade)")
    module.__version__ = version
    sys.modules["IPython"] = module
    return module


yade = import_yade()
from yade import utils  # noqa: E402
from yade.wrapper import (  # noqa: E402
    Bo1_Box_Aabb, Bo1_Facet_Aabb, Bo1_Sphere_Aabb, ForceResetter, Ig2_Box_Sphere_ScGeom, Ig2_Facet_Sphere_ScGeom,
    Ig2_Sphere_Sphere_ScGeom,
    InsertionSortCollider, InteractionLoop, NewtonIntegrator, Omega,
)

O = Omega()
WALL_MASS = 1.0  # kg, see module docstring
FLOOR_PERIODS = 1000  # half-width of the periodic floor in box lengths (see _add_walls)
SORT_AXIS = 2  # the collider's sort axis, z (module docstring); the deposition inserts groups in its order


class YadeScene:
    """A scene built into YADE's ``O``: material ids, wall bodies, time step.

    ``wall_ids`` maps a YADE body id to the bed's wall code (``bed.FLOOR``, ...)."""

    def __init__(self, scene, build=True):
        self.scene = scene
        self.material_ids = {}
        self.wall_ids = {}
        self.sphere_ids = []
        self.particle_ids = {}  # YADE body id -> persistent particle id
        self.layers = {}  # YADE body id -> layer number
        self.dt = laws.scene_time_step(scene)
        if build:
            self._build()

    def state(self) -> dict:
        """What is needed, beside ``O.save``, to attach to a saved simulation again."""
        return {"material_ids": self.material_ids, "wall_ids": {str(k): v for k, v in self.wall_ids.items()},
                "sphere_ids": self.sphere_ids, "particle_ids": {str(k): v for k, v in self.particle_ids.items()},
                "layers": {str(k): v for k, v in self.layers.items()}, "dt": self.dt}

    @classmethod
    def attach(cls, scene, state: dict) -> "YadeScene":
        """A handle on a simulation restored with ``O.load`` (see ``state``)."""
        ys = cls(scene, build=False)
        ys.material_ids = dict(state["material_ids"])
        ys.wall_ids = {int(k): v for k, v in state["wall_ids"].items()}
        ys.sphere_ids = list(state["sphere_ids"])
        ys.particle_ids = {int(k): v for k, v in state["particle_ids"].items()}
        ys.layers = {int(k): v for k, v in state["layers"].items()}
        ys.dt = state["dt"]
        return ys

    # ------------------------------------------------------------------ construction
    def _build(self):
        scene = self.scene
        O.reset()
        box = scene.box
        O.periodic = box.kind == "periodic"
        if O.periodic:
            O.cell.setBox(box.length_x, box.length_y, box.height)
        law = laws.of(scene)
        for name in scene.material_names:
            self.material_ids[name] = O.materials.append(law.yade_material(scene, scene.materials[name], name))
        self._add_walls()
        self._engines(law)
        O.dt = self.dt
        O.trackEnergy = scene.checks.track_energy

    def pair_table(self, value):
        """MatchMaker matches ((id_i, id_j, value(mat_i, mat_j)), ...) over all material pairs."""
        names = self.scene.material_names
        out = []
        for a, na in enumerate(names):
            for nb in names[a:]:
                ma, mb = self.scene.materials[na], self.scene.materials[nb]
                out.append((self.material_ids[na], self.material_ids[nb], value(ma, mb)))
        return out

    def _engines(self, law):
        scene = self.scene
        ip2, law2 = law.yade_functors(scene, self.pair_table)
        verlet = contact.verlet_distance(scene)
        bounds, geoms = [Bo1_Sphere_Aabb(), Bo1_Box_Aabb()], [Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()]
        if scene.recoater is not None:  # the tool is made of facets (yadelib.recoater)
            bounds.append(Bo1_Facet_Aabb())
            geoms.append(Ig2_Facet_Sphere_ScGeom())
        O.engines = [
            ForceResetter(),
            InsertionSortCollider(bounds, verletDist=verlet, allowBiggerThanPeriod=True, sortAxis=SORT_AXIS, label="collider"),
            InteractionLoop(geoms, [ip2], [law2], label="loop"),
            NewtonIntegrator(damping=0.0, gravity=(0, 0, -scene.gravity), label="newton"),
        ]

    def _add_walls(self):
        box = self.scene.box
        Lx, Ly, H = box.length_x, box.length_y, box.height
        from .psd import powder_diameter_bounds

        t = powder_diameter_bounds(self.scene.powder)[1]
        mat = self.material_ids[box.wall_material]
        if box.kind == "periodic":
            # YADE keeps unwrapped positions and the box-sphere geometry ignores periodic images,
            # so the floor must reach wherever a sphere may drift: FLOOR_PERIODS periods each way
            walls = {FLOOR: ((Lx / 2, Ly / 2, -t / 2), (FLOOR_PERIODS * Lx, FLOOR_PERIODS * Ly, t / 2))}
        else:
            walls = {
                FLOOR: ((Lx / 2, Ly / 2, -t / 2), (Lx / 2 + t, Ly / 2 + t, t / 2)),
                X_LOW: ((-t / 2, Ly / 2, H / 2), (t / 2, Ly / 2 + t, H / 2 + t)),
                X_HIGH: ((Lx + t / 2, Ly / 2, H / 2), (t / 2, Ly / 2 + t, H / 2 + t)),
                Y_LOW: ((Lx / 2, -t / 2, H / 2), (Lx / 2 + t, t / 2, H / 2 + t)),
                Y_HIGH: ((Lx / 2, Ly + t / 2, H / 2), (Lx / 2 + t, t / 2, H / 2 + t)),
            }
        for code, (center, extents) in walls.items():
            body = utils.box(center=center, extents=extents, fixed=True, material=mat, wire=True)
            body.state.mass = WALL_MASS
            self.wall_ids[O.bodies.append(body)] = code

    # ------------------------------------------------------------------ particles
    def add_spheres(self, positions, radii, material_names, velocity=0.0, particle_ids=None, layer=0):
        """Add spheres (positions [m], radii [m], material name each, vertical velocity [m/s]: one
        for all or one each); returns their body ids.  ``particle_ids`` are the persistent ids
        (default: body ids)."""
        import numpy as np

        bodies = []
        speeds = np.broadcast_to(np.asarray(velocity, float), (len(radii),))
        for p, r, mname, vz in zip(positions, radii, material_names, speeds):
            b = utils.sphere(tuple(float(x) for x in p), float(r), material=self.material_ids[mname])
            b.state.vel = (0.0, 0.0, float(vz))
            bodies.append(b)
        ids = list(O.bodies.append(bodies))
        self.sphere_ids.extend(ids)
        for k, bid in enumerate(ids):
            self.particle_ids[bid] = int(particle_ids[k]) if particle_ids is not None else bid
            self.layers[bid] = int(layer)
        return ids

    def remove_spheres(self, body_ids, erase=True):
        """Erase spheres (e.g. those a levelling removed) from the simulation; with ``erase`` False
        they stay in YADE and are only no longer particles of the bed."""
        gone = set(int(b) for b in body_ids)
        for bid in gone:
            if erase:
                O.bodies.erase(bid)
            self.particle_ids.pop(bid, None)
            self.layers.pop(bid, None)
        self.sphere_ids = [b for b in self.sphere_ids if b not in gone]

    def sphere_arrays(self):
        """(positions (N,3) unwrapped, velocities (N,3), angular velocities (N,3), radii (N,), masses (N,)).

        One pass over the bodies, reading each state once and the vectors by component (it runs
        at every check; converting every Vector3 to a tuple was several times slower)."""
        import numpy as np

        out = np.empty((len(self.sphere_ids), 11))
        bodies = O.bodies
        for k, i in enumerate(self.sphere_ids):
            b = bodies[i]
            s = b.state
            p, v, w = s.pos, s.vel, s.angVel
            out[k] = (p[0], p[1], p[2], v[0], v[1], v[2], w[0], w[1], w[2], b.shape.radius, s.mass)
        return tuple(np.ascontiguousarray(out[:, a:b]) for a, b in ((0, 3), (3, 6), (6, 9))) + (out[:, 9].copy(), out[:, 10].copy())

    # ------------------------------------------------------------------ read-out
    def to_bed(self, status="unknown", provenance=None, history=None) -> Bed:
        """The spheres now in YADE as a :class:`Bed`, with the contact list (pair indices,
        overlaps, normal forces).  In a periodic box x and y are wrapped into the cell; z is
        not (the cell's z period is only YADE's), so a sphere that fell through the floor or
        flew off is saved where it is, as an unstable run's message reports it."""
        import numpy as np

        ids = [i for i in self.sphere_ids if O.bodies[i] is not None]
        index = {bid: k for k, bid in enumerate(ids)}
        names = self.scene.material_names
        mat_index = {self.material_ids[n]: k for k, n in enumerate(names)}
        pos = np.array([_wrap_xy(O.bodies[i].state.pos) if O.periodic else tuple(O.bodies[i].state.pos)
                        for i in ids]).reshape(-1, 3)
        radii = np.array([O.bodies[i].shape.radius for i in ids])
        vel = np.array([tuple(O.bodies[i].state.vel) for i in ids]).reshape(-1, 3)
        angvel = np.array([tuple(O.bodies[i].state.angVel) for i in ids]).reshape(-1, 3)
        mats = np.array([mat_index[O.bodies[i].material.id] for i in ids], int)
        pairs, overlaps, forces = [], [], []
        for I in O.interactions:
            if not I.isReal:
                continue
            a, b = I.id1, I.id2
            if a in self.wall_ids:
                a, b = b, a
            if a not in index:
                continue
            j = self.wall_ids.get(b, index.get(b))
            if j is None:
                continue
            pairs.append((index[a], j))
            depth = I.geom.penetrationDepth
            if depth != depth:  # NaN: a contact YADE restored (a load, yade.mpy's merge) before its next step
                depth = self._geometric_overlap(a, b, I)
            overlaps.append(depth)
            forces.append(I.phys.normalForce.norm())
        bed = bed_from_scene_box(
            self.scene, pos, radii, material_ids=mats, velocities=vel, angular_velocities=angvel,
            particle_ids=np.array([self.particle_ids.get(i, i) for i in ids], int),
            layers=np.array([self.layers.get(i, 0) for i in ids], int),
            contact_pairs=np.array(pairs, int).reshape(-1, 2), contact_overlaps=np.array(overlaps),
            contact_normal_forces=np.array(forces), status=status, engine="yade",
            provenance=provenance or {}, history=history or {},
        )
        return bed

    def _geometric_overlap(self, a, b, interaction) -> float:
        """Overlap [m] of sphere ``a`` with body ``b`` from their positions: r_a + r_b - distance
        (with the interaction's periodic shift), or against a wall of ``_add_walls`` (the floor's
        top at z = 0, the side walls' inner faces at 0 and L), as YADE's geometry measures it."""
        pa, ra = O.bodies[a].state.pos, O.bodies[a].shape.radius
        code = self.wall_ids.get(b)
        if code is None:
            shift = O.cell.hSize * interaction.cellDist if O.periodic else (0, 0, 0)
            pb = O.bodies[b].state.pos
            sign = 1 if interaction.id1 == a else -1  # YADE's shift applies to id2
            d = [pa[k] - pb[k] - sign * shift[k] for k in range(3)]
            return ra + O.bodies[b].shape.radius - sum(x * x for x in d) ** 0.5
        box = self.scene.box
        inside = {FLOOR: pa[2], X_LOW: pa[0], X_HIGH: box.length_x - pa[0], Y_LOW: pa[1], Y_HIGH: box.length_y - pa[1]}
        return ra - inside[code]


def retire_bodies(body_ids):
    """Take bodies out of the simulation without erasing them (erasing bodies mid-run was seen to
    hang YADE's periodic collider, InsertionSortCollider::insertionSortPeri): each is held at rest,
    its ``mask`` set to 0 (it meets nothing more), moved half the cell's height down (z; with its
    mask alone the collider gave it back the contacts whose bounds still overlapped, a fixed
    obstacle) and its interactions erased."""
    shift = 0.5 * O.cell.size[2] if O.periodic else 1.0
    for b in body_ids:
        body = O.bodies[int(b)]
        body.mask = 0
        body.dynamic = False
        body.state.vel = body.state.angVel = (0.0, 0.0, 0.0)
        p = body.state.pos
        body.state.pos = (p[0], p[1], p[2] - shift)
        for i in list(body.intrs()):
            O.interactions.erase(i.id1, i.id2)


def collider():
    """The scene's InsertionSortCollider (the engine labelled ``collider``)."""
    return next(e for e in O.engines if e.label == "collider")


def renew_collider():
    """Put a fresh InsertionSortCollider with the present one's attributes (its bound functors,
    Verlet distance, sort axis, label, counters ``numReinit`` and ``numAction``) in its place in
    ``O.engines`` and return it; its next run re-sorts from scratch (its bound lists are empty).

    Why, in a periodic cell: YADE 2023.02a's re-sort does not record the periods of the bounds
    right.  In ``InsertionSortCollider::action`` (pkg/common/InsertionSortCollider.cpp, lines
    435-439 at yade commit f0f116f4, the file's last change before 2023.02a) every bound's
    coordinate is first shifted by the period it holds, ``coord = bound - cellDim * period``,
    and then, only when re-sorting, wrapped with ``cellWrap(coord, 0, cellDim, period)``, which
    overwrites ``period`` with the wrap count of the already shifted coordinate: the period
    relative to the old one, not the absolute one.  Every bound that held a period other than 0
    (a sphere's lower bound below the floor's top at z = 0, a bound across x or y = 0 or L, the
    floor's ±FLOOR_PERIODS) comes out of the re-sort with period 0 (or ±1) while it lies that
    many periods away.  At the collider's next runs each such bound is placed whole periods off,
    and ``insertionSortPeri`` carries it through the whole list, with a pair test
    (``handleBoundInversionPeri``) at every upper bound it passes.  Measured
    (benchmarks/insertion_collider.py ``--trace``, reports/scale/insertion.md): on a 6000-sphere
    lattice bed with a group of 1000, the two collider runs after a re-sort took 2 s of CPU each
    against 0.01 s after an insertion sort; the interactions made were the same.  A fresh
    collider holds no periods (all 0, as at a run's first step or after ``O.load``), so its
    first sort records the absolute ones and the runs after it cost what they cost after an
    insertion sort."""
    old = collider()
    attrs = old.dict()
    attrs.pop("newton", None)  # found again at the first run
    attrs["doSort"] = False  # an empty collider re-sorts anyway
    new = InsertionSortCollider()
    new.updateAttrs(attrs)
    O.engines = [new if e.label == old.label else e for e in O.engines]
    return collider()


def step_sweeping_along(axis: int, force: bool, wall_ids, sphere_ids) -> int:
    """One time step whose collider run re-sorts from scratch along ``axis``
    (``InsertionSortCollider.sortAxis``, set back to SORT_AXIS afterwards), with a fresh collider
    (:func:`renew_collider`: a re-sort of YADE's own leaves the periods of the bounds wrong and
    the collider runs after it cost as much again); ``force``: whether YADE would have
    insertion-sorted instead (the re-sort is then asked for; a fresh collider re-sorts either
    way).  Along x or y, the walls' interactions such a sweep may miss are restored afterwards;
    returns how many were restored (0 along z).

    Along x or y, a body wider than the periodic cell (the floor, FLOOR_PERIODS periods each
    way) has its two bounds wrapped to arbitrary places, so the sweep pairs it with nearly
    nothing: a sphere whose bound already overlapped the floor's without an interaction (one
    whose bound was refreshed into it at that very step) would never get one and would fall
    through.  The pairs a correct sweep makes are known here: every wall with every sphere
    whose bound overlaps the wall's along z (a floor spans x and y).  Each missing one is made
    as the collider makes it, a virtual interaction (``utils.createInteraction(..,
    virtualI=True)``; the collider gives a body wider than the cell the period 0, as here);
    the interaction loop then makes it real on contact."""
    c = renew_collider()
    c.sortAxis = int(axis)
    try:
        O.run(1, True)
    finally:
        collider().sortAxis = SORT_AXIS
    if int(axis) == SORT_AXIS:
        return 0
    restored = 0
    for w in wall_ids:
        wb = O.bodies[int(w)].bound
        if wb is None:
            continue
        zlo, zhi = wb.min[2], wb.max[2]
        for s in sphere_ids:
            sb = O.bodies[s].bound
            if (sb is not None and sb.min[2] <= zhi and sb.max[2] >= zlo and O.bodies[s].mask & O.bodies[int(w)].mask
                    and not O.interactions.has(int(w), s)):
                utils.createInteraction(min(int(w), s), max(int(w), s), True)
                restored += 1
    return restored


def yade_threads() -> int:
    """The OpenMP threads YADE runs with (``O.numThreads``)."""
    return int(O.numThreads)


def check_threads(wanted: int, log=None) -> int:
    """YADE's thread count; warns (and logs) when it differs from ``wanted``, the scene's: the
    count was fixed when YADE was imported, so the run goes on with YADE's."""
    actual = yade_threads()
    if actual != wanted:
        import warnings

        msg = (f"checks.threads asks for {wanted} thread(s) but YADE was started with {actual} "
               f"(OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')} when it was imported); the run uses "
               f"{actual}: run it with experiments/deposit.py, or set OMP_NUM_THREADS={wanted} before YADE starts")
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
        if log:
            log(f"warning: {msg}")
    return actual


def _wrap_xy(pos):
    """``pos`` with x and y wrapped into the periodic cell, z as it is."""
    wrapped = O.cell.wrap(pos)
    return (wrapped[0], wrapped[1], pos[2])


def yade_version() -> str:
    try:
        return str(yade.config.version)
    except AttributeError:
        return "unknown"
