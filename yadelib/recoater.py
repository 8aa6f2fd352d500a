"""The recoater pass in YADE: an act stage (``yadelib.stages``) that spreads the supply over the plate.

``RecoaterPass(scene)`` is passed as ``Deposition(scene, out, stages=[pass_])``; ``prepare(run)``
builds the plate before the run.  Phases (``phase``):

* ``supply``: the deposition pours the supply (the scene's insertion, into its x sub-rectangle
  in front of the tool at rest) and it settles: every particle in, the last group out of the
  insertion volume and KE* below the release threshold at ``stopping.quiet_checks`` successive
  checks, or ``supply.max_settle_time`` after the last insertion (``spreading.supply_release``,
  the rule LAMMPS' pass applies too; ``record`` keeps which); a dosing column's walls are then taken out (``engine.retire_bodies``: a
  heap released on a smooth plate runs off it, spheres without rolling resistance rolling for
  ever) and the tool starts;
* ``traverse``: the tool, facets of the box's wall material (``geometry.recoater_triangles``:
  each piece below 0.4 of the period along every axis, so that it meets the spheres' periodic
  images), moves along +x at ``recoater.speed`` from x_start to x_end, driven by YADE's
  ``TranslationEngine`` (a roller: combined with a ``RotationEngine`` about its moving axis,
  counter-rotating: ``CombinedKinematicEngine``);
* ``done``: the tool stands at x_end; the run settles the spread layer by its own rule.

Work.  A YADE ``PyRunner`` after the integrator sums, every step, the work the tool does on
the particles, dW = -(F . v + T . w) dt, F and T the force and torque (about the roller's axis)
the particles exert on the tool (``utils.sumForces`` / ``utils.sumTorques`` over its facets),
v its velocity and w its angular velocity; the energy invariant counts it (``work``).

Collector.  At every check the spheres whose centre has passed the plate's far edge (x >
``plate.length_x``), or its back edge (x < 0: powder that flowed back under the tool at rest
and would roll on the smooth floor for ever), are taken out (``Deposition.remove_particles``)
and counted (``collected``, their persistent ids).  ``accounting(run)``: particles in = on the plate
(centre behind the tool's rear face) + in front of the tool + collected past the edge.

Checkpoints.  ``state()`` / ``restore(run, state)`` keep the pass in checkpoint.json: its phase,
the tool's travel (its position x_start + travelled; its velocity and, for a roller, its turning
axis are the kinematic engines', which come back with YADE's file), the work it has done, the
body ids of the tool, the plate and a dosing column, the collector's particles, the quiet checks
of the supply and the VTK frame count; ``restore`` hands the per-step account back to the pass.
A checkpointed run passes through YADE's save/load at every check (``Deposition.round_trip``),
so a resumed pass is bit-identical to the checkpointed run not interrupted (``tests/test_recoater.py``:
a blade's pass killed halfway through the traverse; a roller's, whose turning axis is kept in
YADE's file, was checked once the same way: reports/spreading/yade_small.md).  An earlier attempt saw
the 750-sphere column of spread_small fail to settle with the reloads (KE* 3-5e-3 where the run
without them went below 1e-3), before retired bodies were moved out of the collider's reach
(``engine.retire_bodies``); with that, its supply settles with the reloads too
(reports/spreading/yade_small.md).

Several layers.  ``spread_layers`` runs recoater.layers passes on one simulation: before each pass
after the first the platform is lowered by the layer thickness, run as the tool and a new supply
raised over the layers below (``layer_scene``); each pass's accounting counts its own layer's
particles, and the spheres of the layers below it pushes off (``lower_layers_collected``).

Plate.  ``smooth``: the floor.  ``rough``: a square layer of fixed spheres of the wall
material (``geometry.square_layer``), not particles of the bed.  ``bed``: a powder bed of the
scene's powder deposited in a build chamber over the plate and levelled (``deposit_bed_plate``),
its particles layer 0 and the spread layer's 1.
"""
from __future__ import annotations

import math
import os
import time

import numpy as np

from . import geometry, spreading
from .psd import powder_diameter_bounds
from .stages import Stage

SUPPLY, TRAVERSE, DONE = "supply", "traverse", "done"
MOTION_LABEL, ACCOUNT_LABEL = "recoater_motion", "recoater_account"
PERIOD_FRACTION = 0.4  # a facet's extent along each axis, at most this fraction of the period
_ACTIVE = {}  # the pass whose per-step account the PyRunner calls


def _step():
    _ACTIVE["pass"].step()


class RecoaterPass(Stage):
    """The recoater's act stage (see the module docstring).  ``vtk_dir``: a folder for a VTK time
    series of the pass (spheres and tool, ``yade.export.VTKExporter``), ``vtk_frames`` frames
    over the traverse; ``supply_path``: where the settled supply is saved as a bed (``.npz``)
    when the traverse starts; ``progress_every`` [s of wall time] between progress lines."""

    def __init__(self, scene, vtk_dir=None, vtk_frames=40, supply_path=None, progress_every=5.0, layer=0,
                 column_base=0.0):
        self.scene, self.tool, self.plate, self.supply = scene, scene.recoater, scene.plate, scene.supply
        # the layer spread (0 the first; a later one spreads over the layers below, spread_layers) and the
        # lowest height [m] a dosing column's walls stand on (see _column_base)
        self.layer, self.column_base = int(layer), float(column_base)
        self.bed_plate = None  # what deposit_bed_plate did, for a bed plate
        self.vtk_dir, self.vtk_frames, self.supply_path, self.progress_every = vtk_dir, vtk_frames, supply_path, progress_every
        self.phase = SUPPLY
        self.quiet = 0
        self.release = None  # how the supply was released: {"rule", "ke_star", "time_s"} (see _start)
        self.travelled = 0.0
        self.total_work = 0.0
        self.tool_ids, self.plate_ids, self.column_ids = [], [], []
        self.collected = []  # persistent ids of the particles taken out past the plate's edges
        self.collected_back = []  # those of them that left over its back edge, x = 0
        self.vtk_frame = 0
        self.next_vtk_time = math.inf
        self.traverse_times = None  # (simulated, wall) time [s] when the traverse began
        self.traverse_duration = None  # (simulated, wall) time [s] the traverse took
        self._last_line = 0.0
        self._exporter = None

    # ------------------------------------------------------------------ geometry
    @property
    def distance(self) -> float:
        """The traverse [m]."""
        return self.tool.x_end - self.tool.x_start

    @property
    def x(self) -> float:
        """x of the tool's axis now [m]."""
        return self.tool.x_start + self.travelled

    @property
    def bottom(self) -> float:
        """z of the tool's lowest point [m] (``spreading.tool_bottom``)."""
        return spreading.tool_bottom(self.scene)

    def _axis_point(self):
        return (self.x, self.scene.box.length_y / 2, self.bottom + self.tool.radius)

    # ------------------------------------------------------------------ stage interface
    def prepare(self, run) -> None:
        """Before the run: build the plate (a rough plate's fixed spheres), a dosing column's walls
        and the tool, at rest at x_start behind the supply (it holds the heap's back while it
        settles, as a machine's blade does)."""
        from yade import utils

        from . import engine

        O, box = engine.O, self.scene.box
        mat = run.ys.material_ids[box.wall_material]
        if self.layer > 0:  # the pass below left its (dead) engines: this pass's go by the same labels
            O.engines = [e for e in O.engines if e.label not in (MOTION_LABEL, ACCOUNT_LABEL)]
        if self.plate.kind == "rough" and self.layer == 0:
            d = self.plate.sphere_diameter
            bodies = [utils.sphere(tuple(p), d / 2, fixed=True, material=mat)
                      for p in geometry.square_layer(self.plate.length_x, box.length_y, d)]
            self.plate_ids = list(O.bodies.append(bodies))
        if self.supply.kind == "column":
            # two walls of facets at the inner faces of spreading.column_walls (a YADE box as tall
            # as these was missed by the collider after a reload, a sphere inside its bounds
            # getting no contact)
            (back, front), top = spreading.column_walls(self.scene)
            for x in (back[1], front[0]):
                self.column_ids += _wall(run.ys, self.scene, x, self._column_base(run, x), top)
        self._build_tool(run)

    def _column_base(self, run, x) -> float:
        """z [m] a dosing column's wall at x [m] stands on: the floor (``column_base``, 0) on the first
        layer; over the layers below, just above the highest sphere its plane x cuts (it meets none)."""
        if self.layer == 0 or not run.ys.sphere_ids:
            return self.column_base
        pos, _, _, radii, _ = run.ys.sphere_arrays()
        cut = np.abs(pos[:, 0] - x) < radii
        d_min = powder_diameter_bounds(self.scene.powder)[0]
        return max(self.column_base, float(np.max(pos[cut, 2] + radii[cut])) + 1e-3 * d_min if cut.any() else 0.0)

    def _build_tool(self, run):
        d_min = powder_diameter_bounds(self.scene.powder)[0]
        self.tool_ids = _facets(run.ys, self.scene, geometry.recoater_triangles(
            self.tool, self.tool.x_start, self.bottom, spreading.tool_top(self.scene), self.scene.box.length_y,
            _piece_limit(self.scene),
            segment_length=d_min / 2))

    def every_chunk(self, run) -> None:
        """The collector works after every check, the traverse done or not; the check after the
        traverse ended writes the VTK series' last frame (the tool at its end; ``on_chunk`` is no
        longer called once the pass is done)."""
        self._collect(run)
        if self.phase == DONE and self.next_vtk_time < math.inf:
            self._export_vtk(run, last=True)

    def on_chunk(self, run) -> None:
        if self.phase == SUPPLY:
            from . import engine

            threshold, cap = spreading.supply_release(self.scene)
            ke_star = run.history["ke_star"][-1]
            settled = not run.queue and run.last_group_has_left() and ke_star < threshold
            self.quiet = self.quiet + 1 if settled else 0
            waited = None if run.queue or run.last_insertion_time is None else engine.O.time - run.last_insertion_time
            if self.quiet >= self.scene.stopping.quiet_checks:
                self._start(run, spreading.SETTLED_RELEASE, ke_star)
            elif cap > 0 and waited is not None and waited >= cap:
                self._start(run, spreading.CAPPED_RELEASE, ke_star)
        elif self.phase == TRAVERSE:
            self._progress(run)
        self._export_vtk(run)

    def done(self, run) -> bool:
        return self.phase == DONE

    def work(self, run) -> float:
        return self.total_work

    # ------------------------------------------------------------------ the traverse
    def _start(self, run, rule, ke_star):
        """Release the supply (by ``rule``, ``spreading.SETTLED_RELEASE`` or ``CAPPED_RELEASE``, at
        ``ke_star``) and start the traverse."""
        from yade.wrapper import PyRunner, RotationEngine, TranslationEngine

        from . import engine

        O, tool = engine.O, self.tool
        self.release = {"rule": rule, "ke_star": float(ke_star), "time_s": float(O.time - run.t0)}
        if self.supply_path:
            run.ys.to_bed(status="supply settled").save(self.supply_path)
        if self.column_ids:  # the dosed column is released as the tool starts
            engine.retire_bodies(self.column_ids)
            self.column_ids = []
        motion = TranslationEngine(ids=self.tool_ids, translationAxis=(1, 0, 0), velocity=tool.speed)
        if tool.kind == "roller":
            motion = motion + RotationEngine(ids=self.tool_ids, rotationAxis=(0, -1, 0), angularVelocity=tool.angular_speed,
                                             rotateAroundZero=True, zeroPoint=self._axis_point())
            motion.ids = self.tool_ids
        motion.label = MOTION_LABEL
        runner = PyRunner(command="import yadelib.recoater; yadelib.recoater._step()", iterPeriod=1, label=ACCOUNT_LABEL)
        engines = list(O.engines)
        k = next(i for i, e in enumerate(engines) if type(e).__name__ == "NewtonIntegrator")
        O.engines = engines[:k] + [motion] + engines[k:] + [runner]
        _ACTIVE["pass"] = self
        self.phase = TRAVERSE
        self.traverse_times = (float(O.time), time.time())
        self.next_vtk_time = float(O.time)
        how = "settled" if rule == spreading.SETTLED_RELEASE else f"released by supply.max_settle_time at KE* {ke_star:.3g}"
        run.log(f"[{self.scene.name}] supply {how} ({run.n_total} particles): the {tool.kind} starts at x = "
                f"{tool.x_start * 1e3:.3f} mm, {tool.speed} m/s, gap {tool.gap * 1e6:.1f} um")

    def _engine(self, label):
        from . import engine

        return next(e for e in engine.O.engines if e.label == label)

    def step(self):
        """One step's account (called by the PyRunner after the integrator)."""
        from yade import utils

        from . import engine

        O, tool = engine.O, self.tool
        dt = O.dt
        power = tool.speed * utils.sumForces(self.tool_ids, (1, 0, 0))
        if tool.kind == "roller":
            # the tool has moved this step: its axis with it
            axis = (self.x + tool.speed * dt, self.scene.box.length_y / 2, self.bottom + tool.radius)
            power += tool.angular_speed * utils.sumTorques(self.tool_ids, (0, -1, 0), axis)
        self.total_work -= power * dt  # the force on the tool is minus the force on the particles
        self.travelled += tool.speed * dt
        motion = self._engine(MOTION_LABEL)
        if tool.kind == "roller":
            motion.comb[1].zeroPoint = self._axis_point()
        if self.travelled >= self.distance - 0.5 * tool.speed * dt:
            motion.dead = True
            self._engine(ACCOUNT_LABEL).dead = True
            for b in self.tool_ids:
                O.bodies[b].state.vel = (0.0, 0.0, 0.0)
                O.bodies[b].state.angVel = (0.0, 0.0, 0.0)
            self.phase = DONE
            self.traverse_duration = (float(O.time) - self.traverse_times[0], time.time() - self.traverse_times[1])

    def _progress(self, run):
        if time.time() - self._last_line < self.progress_every:
            return
        self._last_line = time.time()
        wall = time.time() - self.traverse_times[1]
        left = self.distance - self.travelled
        eta = f"{wall * left / self.travelled:.0f} s" if self.travelled > 0 else "unknown"
        run.log(f"[{self.scene.name}] {self.tool.kind} at x = {self.x * 1e3:.3f} of {self.tool.x_end * 1e3:.3f} mm  "
                f"work {self.total_work:.3g} J  collected {len(self.collected)}  ETA {eta} of the traverse")

    def _collect(self, run):
        if not run.ys.sphere_ids:
            return
        pos = run.ys.sphere_arrays()[0]
        far, back = pos[:, 0] > self.plate.length_x, pos[:, 0] < 0.0
        out = [run.ys.sphere_ids[k] for k in np.flatnonzero(far | back)]
        if out:
            self.collected += [int(run.ys.particle_ids.get(b, b)) for b in out]
            self.collected_back += [int(run.ys.particle_ids.get(run.ys.sphere_ids[k], run.ys.sphere_ids[k]))
                                    for k in np.flatnonzero(back)]
            run.remove_particles(out)

    def _export_vtk(self, run, last=False):
        from . import engine

        O = engine.O
        if not self.vtk_dir or self.phase == SUPPLY or (not last and O.time < self.next_vtk_time - 0.5 * O.dt):
            return
        if self._exporter is None:
            from yade import export

            os.makedirs(self.vtk_dir, exist_ok=True)
            self._exporter = export.VTKExporter(os.path.join(self.vtk_dir, "pass"), startSnap=self.vtk_frame)
        what = {"velocity": "b.state.vel"}
        self._exporter.exportSpheres(ids=list(run.ys.sphere_ids) + self.plate_ids, what=what, numLabel=self.vtk_frame)
        self._exporter.exportFacets(ids=self.tool_ids, what=what, numLabel=self.vtk_frame)
        self.vtk_frame += 1
        self.next_vtk_time = O.time + self.distance / self.tool.speed / self.vtk_frames
        if self.phase == DONE:
            self.next_vtk_time = math.inf  # the last frame: the tool at its end

    # ------------------------------------------------------------------ results
    def accounting(self, run) -> dict:
        """``spreading.particle_accounting`` of the run now: particles in = on the plate + in front
        of the tool + collected past the plate's edges, for the particles of this pass's layer (the
        run's own); ``lower_layers_collected``: spheres of the layers below that left the plate during
        this pass."""
        ys = run.ys
        mine = [k for k, b in enumerate(ys.sphere_ids) if ys.layers.get(b, 0) == self.layer]
        pos = ys.sphere_arrays()[0][mine] if mine else np.zeros((0, 3))
        own = range(run.first_particle_id, run.first_particle_id + run.n_total)
        far = sum(1 for p in self.collected if p in own) - sum(1 for p in self.collected_back if p in own)
        back = sum(1 for p in self.collected_back if p in own)
        out = spreading.particle_accounting(pos[:, 0], self.scene, self.x, run.n_total, far, back)
        if self.layer > 0:
            out["lower_layers_collected"] = sum(1 for p in self.collected if p not in own)
        return out

    def record(self, run) -> dict:
        """What a bed's provenance keeps of the pass."""
        extra = {"bed_plate": self.bed_plate} if self.bed_plate else {}
        return {**extra, "stage": "recoater", "layer": self.layer, "tool": self.scene.to_dict()["recoater"], "plate": self.scene.to_dict()["plate"],
                "supply": self.scene.to_dict()["supply"], "phase": self.phase, "supply_release": self.release,
                "travelled_m": self.travelled,
                "tool_x_m": self.x, "work_j": self.total_work, "traverse_simulated_s": (self.traverse_duration or (None,))[0],
                "traverse_wall_s": (self.traverse_duration or (None, None))[1], **self.accounting(run)}


    # ------------------------------------------------------------------ checkpoints
    _STATE = ("phase", "quiet", "release", "travelled", "total_work", "tool_ids", "plate_ids", "column_ids", "collected",
              "collected_back", "vtk_frame", "next_vtk_time", "traverse_duration")

    def state(self) -> dict:
        """The pass's plain state for checkpoint.json (floats kept exactly by JSON); the traverse's
        wall-clock start is kept as the wall time [s] the traverse had taken so far."""
        state = {k: getattr(self, k) for k in self._STATE}
        if self.traverse_times is not None:
            state["traverse_times"] = [self.traverse_times[0], time.time() - self.traverse_times[1]]
        return state

    def restore(self, run, state) -> None:
        """Take the state of :meth:`state` back, on a pass made anew for ``Deposition.resume`` (its
        bodies and engines come back with YADE's file: :meth:`prepare` is not called)."""
        for k in self._STATE:
            value = state.get(k) if k == "release" else state[k]  # (checkpoints before the release rule lack it)
            setattr(self, k, tuple(value) if k == "traverse_duration" and value is not None else value)
        if "traverse_times" in state:
            simulated, wall = state["traverse_times"]
            self.traverse_times = (simulated, time.time() - wall)
        if self.phase == TRAVERSE:
            _ACTIVE["pass"] = self  # the PyRunner restored with YADE's file calls _step()


def check_runnable(scene, checkpointed=False):
    """Refuse (ConfigError naming the field) what the YADE pass cannot run yet."""
    from .config import ConfigError

    if scene.recoater is None:
        raise ConfigError("recoater", None, "a spreading run needs a [recoater] section")
    x0, x1 = spreading.layer_window(scene)
    if not x0 < x1:
        raise ConfigError("plate.length_x", scene.plate.length_x,
                          f"leaves no window to measure the layer in: the plate behind the tool's start less a tool "
                          f"width at each end spans x = {x0:.4g} to {x1:.4g} m; lengthen the plate or start the tool "
                          "nearer x = 0")
    if scene.plate.kind == "bed" and checkpointed:
        raise ConfigError("plate.kind", "bed", "is not checkpointed yet: leave out --checkpoint-every, or use a "
                                               "'smooth' or 'rough' plate")


def bed_plate_scene(scene):
    """The deposition that makes a ``plate.kind = "bed"`` plate: the scene's powder and insertion
    rules, without its spreading sections, poured over the plate (x in [0, plate.length_x], the whole
    width), N = plate area x (bed_height + d_max) x insertion.assumed_packing_fraction / the mean
    particle volume, from above the bed that many make (insertion.z_bottom, or bed_height + 3 d_max if
    higher, the insertion's thickness kept)."""
    from .config import scene_from_dict
    from .psd import mixture_mean_particle_volume

    d_max = powder_diameter_bounds(scene.powder)[1]
    plate, ins = scene.plate, scene.insertion
    data = scene.to_dict()
    for key in ("plate", "supply", "recoater"):
        data.pop(key, None)
    n = math.ceil(plate.length_x * scene.box.length_y * (plate.bed_height + d_max) * ins.assumed_packing_fraction
                   / mixture_mean_particle_volume(scene.powder))
    z_bottom = max(ins.z_bottom, plate.bed_height + 3 * d_max)
    data["insertion"].update(x_min=0.0, x_max=plate.length_x, target_kind="particles", target_value=n,
                             z_bottom=z_bottom, z_top=z_bottom + ins.z_top - ins.z_bottom)
    data["name"] = f"{scene.name}_bed_plate"
    return scene_from_dict(data)


def _piece_limit(scene):
    """The largest extent [m] of one facet along x, y, z: PERIOD_FRACTION of the period."""
    box = scene.box
    return PERIOD_FRACTION * np.array([box.length_x, box.length_y, box.height])


def _facets(ys, scene, triangles) -> list:
    """Body ids of fixed facets of the scene's wall material, one per triangle [m]."""
    from yade import utils

    from . import engine

    mat = ys.material_ids[scene.box.wall_material]
    bodies = []
    for tri in triangles:
        b = utils.facet([tuple(map(float, v)) for v in tri], fixed=True, material=mat, wire=True)
        b.state.mass = engine.WALL_MASS
        bodies.append(b)
    return list(engine.O.bodies.append(bodies))


def _wall(ys, scene, x, z0, z1):
    """Body ids of fixed facets of the wall material filling the plane x [m] from z0 to z1 [m] across
    the width (pieces below PERIOD_FRACTION of the period): a dosing column's wall, a bed plate's
    chamber."""
    return _facets(ys, scene, geometry.rectangle_triangles((x, 0.0, z0), (0.0, 0.0, z1 - z0),
                                                           (0.0, scene.box.length_y, 0.0), _piece_limit(scene)))


def deposit_bed_plate(scene, out_dir=None, *, progress=True, log=None, limits=None):
    """The powder bed of ``plate.kind = "bed"``: (YadeScene, particles deposited, record).  The
    scene's powder is poured (``bed_plate_scene``) into a build chamber over the plate -- walls of
    facets at x = 0 and x = plate.length_x -- and settled; it is levelled by the seed's cut plane
    (``yadelib.levelling``, method 1) at bed_height - r_max, so that no sphere of it reaches above
    bed_height (the plate height the tool's gap and the layer's metrics count from), the removed
    particles erased; the chamber's walls are then cut down to bed_height (the spread powder passes
    over the far one into the collector).  Its particles have layer = 0; the deposited bed is saved
    as out_dir/bed_plate.npz, the levelled one as out_dir/bed_plate_levelled.npz."""
    from . import deposition, threads
    from .levelling import level

    threads.set_before_import(scene)
    from . import engine

    plate = scene.plate
    bed_scene = bed_plate_scene(scene)
    sub = os.path.join(out_dir, "bed_plate") if out_dir else None
    ys = engine.YadeScene(scene)  # the spreading scene's engines (facets), its floor
    walls = []
    for x in (0.0, plate.length_x):
        walls += _wall(ys, scene, x, 0.0, bed_scene.insertion.z_top + powder_diameter_bounds(scene.powder)[1])
    run = deposition.Deposition(bed_scene, sub, ys=ys, layer=0, progress=progress, log=log, limits=limits)
    deposited = run.run()
    if deposited.status != deposition.SETTLED:
        raise deposition.UnstableRun(f"the bed plate did not settle ({deposited.status}: {run.message})")
    r_max = float(deposited.radii.max())
    result = level(deposited, plate.bed_height - r_max, method="cut_plane")
    body_of = {pid: bid for bid, pid in ys.particle_ids.items()}
    ys.remove_spheres([body_of[int(i)] for i in result.removed_particle_ids])
    engine.retire_bodies(walls)
    _wall(ys, scene, 0.0, 0.0, plate.bed_height)
    _wall(ys, scene, plate.length_x, 0.0, plate.bed_height)
    levelled = ys.to_bed(status="bed plate")
    if out_dir:
        deposited.save(os.path.join(out_dir, "bed_plate.npz"))
        levelled.save(os.path.join(out_dir, "bed_plate_levelled.npz"))
    record = {"n_deposited": int(deposited.n), "n_removed_by_levelling": int(result.n_removed),
              "levelling_plane_m": float(result.plane_height), "n_bed": int(levelled.n),
              "bed_top_m": float(np.max(levelled.positions[:, 2] + levelled.radii)) if levelled.n else 0.0,
              "deposition_status": deposited.status}
    run.log(f"[{scene.name}] bed plate: {deposited.n} deposited, {result.n_removed} levelled off at "
            f"{result.plane_height * 1e6:.1f} um, {levelled.n} left")
    return ys, run.n_total, record


def spreading_run(scene, out_dir=None, *, vtk=True, progress=True, log=None, limits=None, checkpoint_every=None,
                  resume=False):
    """(run, pass) of a spreading run of ``scene``, not yet run: the
    :class:`yadelib.deposition.Deposition` with its :class:`RecoaterPass` (with ``out_dir``: the
    settled supply goes to out_dir/supply.npz and, with ``vtk``, the pass's VTK series to
    out_dir/vtk/).  ``checkpoint_every`` [s of wall time]: checkpoints as a deposition's;
    ``resume``: go on from out_dir's checkpoint (``Deposition.resume``, which refuses a scene that
    differs from the checkpoint's)."""
    from . import deposition
    from .config import ConfigError

    check_runnable(scene, checkpointed=bool(checkpoint_every))
    if scene.recoater.layers > 1:
        raise ConfigError("recoater.layers", scene.recoater.layers, "one pass spreads one layer: several are run by "
                                                                    "spread_layers (experiments/spread.py)")
    vtk_dir = os.path.join(out_dir, "vtk") if out_dir and vtk else None
    supply = os.path.join(out_dir, "supply.npz") if out_dir else None
    bed = scene.plate.kind == "bed"
    pass_ = RecoaterPass(scene, vtk_dir=vtk_dir, supply_path=supply, layer=1 if bed else 0,
                         column_base=scene.plate_height if bed else 0.0)
    if bed:  # the bed plate is layer 0, the spread layer 1
        ys, n_bed, pass_.bed_plate = deposit_bed_plate(scene, out_dir, progress=progress, log=log, limits=limits)
        run = deposition.Deposition(scene, out_dir, ys=ys, layer=1, first_particle_id=n_bed, stages=[pass_],
                                    progress=progress, log=log, limits=limits)
        _count_lower_layers(run)
        pass_.prepare(run)
        return run, pass_
    if resume:
        run = deposition.Deposition.resume(out_dir, progress=progress, checkpoint_every=checkpoint_every, log=log,
                                           scene=scene, stages=[pass_])
        return run, pass_
    run = deposition.Deposition(scene, out_dir, stages=[pass_], progress=progress, log=log, limits=limits,
                                checkpoint_every=checkpoint_every)
    pass_.prepare(run)
    return run, pass_


def layer_thickness(scene) -> float:
    """How far [m] the platform is lowered before each layer after the first: recoater.layer_thickness,
    or the gap when it is 0."""
    return scene.recoater.layer_thickness or scene.recoater.gap


def layer_scene(scene, k):
    """The scene of layer ``k`` (0 the first) of a run of recoater.layers: the platform lowered by k
    layer thicknesses T, run as the tool (its gap) and the supply's insertion volume raised by k T
    over the layers below (gravity, plate and collector are the same); a single layer."""
    if k == 0 and scene.recoater.layers == 1:
        return scene
    rise = k * layer_thickness(scene)
    return scene.with_overrides({"recoater.gap": scene.recoater.gap + rise, "recoater.layers": 1,
                                 "recoater.layer_thickness": 0.0,
                                 "insertion.z_bottom": scene.insertion.z_bottom + rise,
                                 "insertion.z_top": scene.insertion.z_top + rise})


def _count_lower_layers(run):
    """The energy invariant of a run over the layers below counts the potential energy their spheres
    release from where they are now (pushed or dragged down by the pass) as it counts the new
    particles' (``Deposition.z0``, ``mass_of``)."""
    O = run.engine.O
    for b in run.ys.sphere_ids:
        if b not in run.z0:
            run.z0[b] = float(O.bodies[b].state.pos[2])
            run.mass_of[b] = float(O.bodies[b].state.mass)


def spread_layers(scene, out_dir=None, *, vtk=True, progress=True, log=None, limits=None):
    """Spread recoater.layers layers of ``scene`` in YADE, one pass each: [(bed, run, pass), ...], a
    layer's bed the whole stack after its pass.  Layer k (from 0) runs ``layer_scene(scene, k)`` on the
    simulation as the pass below left it (its spheres, their contacts, the plate): the tool below is
    taken out (``engine.retire_bodies``), a new one stands at x_start k T higher, a new supply (the
    scene's insertion, k T higher; its particles have layer = k and persistent ids after those below)
    is poured in front of it and settled -- a dosing column's walls standing just above the highest
    sphere of the layers below that their planes cut -- and spread.  A
    layer that does not settle ends the run there.  With ``out_dir``: each layer's files in
    out_dir/layer_KK/ (K from 1: bed.npz, supply.npz, vtk/), the last stack also as out_dir/bed.npz."""
    from . import deposition

    check_runnable(scene)
    results, ys, first, below = [], None, 0, None
    for k in range(scene.recoater.layers):
        ls = layer_scene(scene, k)
        sub = os.path.join(out_dir, f"layer_{k + 1:02d}") if out_dir else None
        pass_ = RecoaterPass(ls, vtk_dir=os.path.join(sub, "vtk") if sub and vtk else None,
                             supply_path=os.path.join(sub, "supply.npz") if sub else None, layer=k,
                             column_base=ls.plate_height)
        run = deposition.Deposition(ls, sub, ys=ys, layer=k, first_particle_id=first, stages=[pass_],
                                    progress=progress, log=log, limits=limits)
        if below is not None:
            run.engine.retire_bodies(below.tool_ids)
            pass_.plate_ids = below.plate_ids
            _count_lower_layers(run)
        pass_.prepare(run)
        bed = run.run()
        results.append((bed, run, pass_))
        if bed.status != deposition.SETTLED:
            break
        ys, first, below = run.ys, first + run.n_total, pass_
    if out_dir:
        results[-1][0].save(os.path.join(out_dir, "bed.npz"))
    return results


def spread_layer(scene, out_dir=None, *, vtk=True, progress=True, log=None, limits=None, round_trips=None,
                 checkpoint_every=None, resume=False):
    """Spread one layer of ``scene`` in YADE: (bed, run, pass) -- the spread layer as a settled (or
    not settled) :class:`yadelib.bed.Bed` (saved to out_dir/bed.npz by the run, its provenance
    holding the pass's ``record``), the :class:`yadelib.deposition.Deposition` and the
    :class:`RecoaterPass` (see :func:`spreading_run`).  ``round_trips``: pass through YADE's
    save/load at every check (as a checkpointed run does) without writing checkpoints."""
    run, pass_ = spreading_run(scene, out_dir, vtk=vtk, progress=progress, log=log, limits=limits,
                               checkpoint_every=checkpoint_every, resume=resume)
    if round_trips is not None:
        run.round_trips = bool(round_trips)
    bed = run.run()
    return bed, run, pass_
