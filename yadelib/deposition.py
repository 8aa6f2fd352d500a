"""Dynamic packing in YADE: timed insertion of groups until the bed is static (seed 3.2.1).

``Deposition(scene, out_dir).run()`` builds the scene in YADE, draws every particle of the
target amount at the start (sizes and components by the scene's PSD, counts per class equal
to the fractions up to rounding), and then repeats:

* insert the next group at random, without overlap, into the insertion volume with the
  dropping velocity (Table 3.1: 0; ``insertion.velocity_rule = "pour"``: the speed of a fall
  from the volume's top, ``insertion.insertion_speeds``) -- at fixed ``insertion.interval`` [s], or (``"auto"``)
  once every particle of the previous group has fallen below the volume; particles that do
  not fit are deferred to the next group (``yadelib.insertion``);
* advance YADE by one check interval (``stopping.check_interval`` of simulated time) and check
  the invariants: particle count, finite positions and velocities, every particle inside the
  box, the largest overlap below ``checks.max_overlap_fraction`` of the smaller diameter,
  and the kinetic energy not above the potential energy released since insertion (plus the
  energy given at insertion; with ``checks.track_energy`` also YADE's own ``gravWork``, kept
  in the history with the kinetic energy; with an attractive law also the work adhesion has
  done on the contacts present, ``ContactLaw.adhesion_energy``; plus the work of the moving
  tools of the stages).  A violation stops the run with :class:`UnstableRun`, a message
  naming the particle, the step and the time step, and the state so far saved with status
  ``unstable``;
* record KE* = (translational + rotational KE) / (N m_mean g d_mean);
* act: call the ``stages`` plugged in (``yadelib.stages``: moving tools), until each is done.

The run is ``settled`` when all particles are in, every stage is done, the last group has left the insertion volume
(particles just put there at rest are not a settled bed) and KE* < ``stopping.ke_threshold`` at
``stopping.quiet_checks`` successive checks (default two: one check can catch a lone bouncing
particle at its apex) -- the same rule as the LAMMPS setup (``yadelib.lammps``); after
``stopping.max_time`` of simulated time, or ``stopping.max_settle_time`` after the last
insertion, it ends as ``not settled``, its data saved.  Either
way the bed (``yadelib.bed.Bed``, with provenance and history) is written atomically to
``out_dir/bed.npz`` (+ ``bed.json``).  With ``out_dir`` the folder is checked, created and
locked (``yadelib.fileio``) before anything is built.  With ``checkpoint_every`` [s of wall
time, > 0] the run saves a checkpoint generation (``checkpoint.<step>.yade.gz``, then the
atomic switch ``checkpoint.json``; see :meth:`Deposition.checkpoint`), and
``Deposition.resume(out_dir)`` goes on from the last complete one, bit for bit as the run
would have gone on (see :meth:`Deposition.resume`).  A finished run's checkpoint is removed
once its bed is saved.  Before YADE starts, :func:`check_scene_runnable` refuses what cannot
run (and a run estimated above its :class:`RunLimits`); :func:`restitution_warning` warns of a
time step that spoils the restitution.
"""
from __future__ import annotations

import json
import math
import os
import time

import numpy as np

from . import contact, fidelity, laws, locality, psd, ranks, threads
from .bed import sphere_kinetic_energy
from .config import ConfigError, scene_from_dict
from .fileio import OutputLock, atomic_write, prepare_output_folder
from .geometry import sphere_contacts
from .insertion import (check_group_fits, height_of_particles, insertion_region, insertion_speeds, place_group,
                        region_inset, target_particle_count)
from .provenance import build as build_provenance, git_commit, particle_steps_from_history  # noqa: F401 (git_commit: re-exported)

SETTLED, NOT_SETTLED, UNSTABLE, RUNNING = "settled", "not settled", "unstable", "running"


class UnstableRun(RuntimeError):
    """The simulation broke an invariant (NaN, particle out of the box, overlap, energy)."""


MIN_CHECK_STEPS = 10  # stopping.check_interval must span at least this many time steps

# YADE 2023.02a's InsertionSortCollider (pkg/common/InsertionSortCollider.cpp,
# InsertionSortCollider::action, line 267 at yade commit f0f116f4 of July 2022, the version read;
# its messages match the strings of Debian's libpkg_common.so and tests/test_insertion_sweep.py
# checks the threshold against the installed YADE) re-sorts its bound lists from scratch when the
# bounds added since its last run are more than this fraction of those it holds:
#     if (BBsize == 0 || ((2 * nBodies - BBsize) / double(BBsize)) > 0.2) doInitSort = true;
# and then (findOverlaps) walks each body's bounds along its sort axis (engine.SORT_AXIS, z), testing
# every body whose lower bound it meets: in a bed much wider than tall a whole layer of the bed
# per body, minutes at 1e5 spheres.  Below the fraction the new bounds are insertion-sorted into
# the lists instead, each new lower bound passing about half of the old bounds on each lateral
# axis with a pair test at every upper bound it passes: slower still for a large group.  So
# inserting a group in chunks small enough to stay below the fraction does not help (measured,
# benchmarks/insertion_collider.py); the group is inserted at once and the collider run after it
# re-sorts along the lateral axis that tests fewest pairs (lateral_sweep_axis).
YADE_RESORT_FRACTION = 0.2
# That lateral re-sort is taken only when what YADE would do (the sweep along z, or the insertion
# sort) tests at least this many times the pairs (locality.sweep_tests, insertion_sort_tests): the
# same pairs are found in another order (so the contact forces are summed in another order), the
# floor's interactions must be restored after a lateral sweep (engine.step_sweeping_along), and
# below a factor of 2 the saving is not worth a different run; the reference scene's counts stay
# below it at every insertion, so its run is unchanged.
LATERAL_SWEEP_GAIN = 2.0


def yade_resorts(n_bodies_before: int, n_new: int) -> bool:
    """Whether YADE's collider re-sorts from scratch at its next run after ``n_new`` bodies were
    appended to ``n_bodies_before`` (every body slot, walls included): YADE_RESORT_FRACTION."""
    before = 2 * n_bodies_before
    return before == 0 or (2 * n_new) / before > YADE_RESORT_FRACTION

def lateral_sweep_axis(scene, positions, radii, n_new: int, n_bodies_before: int):
    """(axis, force, tests) for the collider run after ``n_new`` spheres were appended to
    ``n_bodies_before`` bodies (``positions`` (n, 3) [m], ``radii`` (n,) [m] of every sphere, the
    new ones last): ``axis`` the lateral axis (0 or 1) along which it should re-sort from scratch,
    or None to leave the collider as it is; ``force`` whether that re-sort must be asked for
    (YADE would insertion-sort the new bounds instead, :func:`yade_resorts`; a fresh collider,
    ``engine.renew_collider``, re-sorts); ``tests`` the counted pair tests: those of a sweep along x, y, z
    (:func:`locality.sweep_tests`) and, last, those of the insertion sort
    (:func:`locality.insertion_sort_tests` over the three axes), each sphere's bound taken as its
    radius plus the Verlet distance.  A lateral axis only in a periodic box without a recoater
    (whose bodies are then the floor and the spheres), and only when what YADE would do (the
    sweep along z if it re-sorts, else the insertion sort) tests at least LATERAL_SWEEP_GAIN
    times as many pairs as the sweep along the better lateral axis."""
    box = scene.box
    if box.kind != "periodic" or scene.recoater is not None or n_new <= 0:
        return None, False, None
    half = np.asarray(radii, float) + contact.verlet_distance(scene)
    p = np.asarray(positions, float)
    lengths = (box.length_x, box.length_y, 0.0)
    tests = [locality.sweep_tests(p[:, a] - half, p[:, a] + half, lengths[a]) for a in range(3)]
    old, new = slice(0, len(p) - n_new), slice(len(p) - n_new, len(p))
    tests.append(sum(locality.insertion_sort_tests(p[old, a] + half[old], p[new, a] - half[new], lengths[a])
                     for a in range(3)))
    resorts = yade_resorts(n_bodies_before, n_new)
    axis = int(np.argmin(tests[:2]))
    if tests[axis] * LATERAL_SWEEP_GAIN > (tests[2] if resorts else tests[3]):
        return None, False, tests
    return axis, not resorts, tests



def resort_plan(scene, positions, radii, n_new: int, n_bodies_before: int):
    """(axis, force, tests) of the collider run after ``n_new`` spheres were appended, as the
    deposition takes it (arguments as :func:`lateral_sweep_axis`): the lateral axis that rule
    picks; or, where it applies (``tests`` not None: a periodic box without a recoater) but
    keeps z and YADE re-sorts anyway (:func:`yade_resorts`), (SORT_AXIS = 2, False, tests): the
    same re-sort along z, made by a fresh collider (``engine.step_sweeping_along``,
    ``engine.renew_collider``), because YADE's own leaves the periods of the bounds wrong and
    its next runs carry those bounds through the whole list; else (None, False, tests)."""
    axis, force, tests = lateral_sweep_axis(scene, positions, radii, n_new, n_bodies_before)
    if axis is None and tests is not None and yade_resorts(n_bodies_before, n_new):
        return 2, False, tests
    return axis, force, tests

# What a run costs, for the estimate made before it starts (``estimate_run``):
# memory: 8.0e3 B per sphere measured in YADE 2023.02a (Hertz-Mindlin, 12800 spheres of a
# slightly overlapping lattice, 3 contacts each: the rise of the resident set after 3 steps),
# plus the driver's own per-particle state (queues, dicts, the arrays of every check), rounded
# up to 1e4 B; the in-memory save/load of a checkpointed run doubles YADE's part.
BYTES_PER_PARTICLE = 1.0e4
BYTES_PER_PARTICLE_CHECKPOINTED = 1.8e4
# CPU time per particle-step of one thread against the bed's size N, the YADE rows of
# reports/speed_error/scaling.md (settled bench bed tiled sideways, Hertz-Mindlin): between
# the rows it is interpolated in log N, beyond them held at the ends.
SECONDS_PER_PARTICLE_STEP = ((1152, 6.99e-7), (3456, 7.59e-7), (9216, 9.08e-7), (17280, 1.34e-6),
                             (32256, 1.76e-6), (104832, 2.19e-6))
# beds settled 50-65 ms of simulated time after the last group (/work notes on YADE, "Measuring")
SETTLING_TIME = 0.065
DEFAULT_MAX_MEMORY_BYTES = 8 * 2 ** 30
DEFAULT_MAX_CPU_SECONDS = 48 * 3600.0
RESTITUTION_WARNING = 0.01  # warn when the leapfrog scheme moves a pair's e by more than this


class RunLimits:
    """The largest run ``check_scene_runnable`` lets start: memory [B] and CPU time [s], as
    estimated by :func:`estimate_run` (``experiments/deposit.py --max-memory-gb / --max-cpu-hours``)."""

    def __init__(self, max_memory_bytes=DEFAULT_MAX_MEMORY_BYTES, max_cpu_seconds=DEFAULT_MAX_CPU_SECONDS):
        for option, value in (("--max-memory-gb", max_memory_bytes), ("--max-cpu-hours", max_cpu_seconds)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 or math.isnan(value):
                raise OptionError(option, value, "must be a number > 0")
        self.max_memory_bytes = float(max_memory_bytes)
        self.max_cpu_seconds = float(max_cpu_seconds)


def estimate_run(scene, checkpointed=False) -> dict:
    """Order-of-magnitude estimate of a deposition before it starts: particles N, simulated
    time [s], time step [s], particle-steps, CPU time [s] of one thread and peak memory [B].

    Simulated time: the groups inserted (fixed ``insertion.interval``, or for ``"auto"`` the
    fall of a group through the insertion volume, sqrt(2 thickness / g)), then the fall of the
    last group to the bed and ``SETTLING_TIME``, at most ``stopping.max_time``; the particles in
    the box grow from 0 to N during insertion (N/2 on average).  Costs: the constants above."""
    from . import laws

    n = target_particle_count(scene)
    ins, g = scene.insertion, scene.gravity
    dt = laws.scene_time_step(scene)
    groups = max(1, math.ceil(n / ins.group_size))
    thickness = ins.z_top - ins.z_bottom
    per_group = ins.interval if ins.interval != "auto" else math.sqrt(2 * thickness / g)
    drop = ins.surface_gap + thickness if ins.follow_surface else ins.z_top
    t_insert = min((groups - 1) * per_group, scene.stopping.max_time)
    t_after = min(math.sqrt(2 * drop / g) + SETTLING_TIME, max(scene.stopping.max_time - t_insert, 0.0))
    particle_steps = (0.5 * n * t_insert + n * t_after) / dt
    sizes, costs = zip(*SECONDS_PER_PARTICLE_STEP)
    cost = float(np.interp(math.log(max(n, 1)), np.log(sizes), costs))
    per_particle = BYTES_PER_PARTICLE_CHECKPOINTED if checkpointed else BYTES_PER_PARTICLE
    return {"n_particles": n, "simulated_time_s": t_insert + t_after, "dt_s": dt, "particle_steps": particle_steps,
            "cpu_time_s": particle_steps * cost, "memory_bytes": n * per_particle}


def restitution_warning(scene):
    """A warning (str) when the time step is so coarse that YADE's leapfrog integration moves
    a pair's restitution by more than ``RESTITUTION_WARNING`` (``laws.leapfrog_restitution``
    for the stiffest, lightest pairs at ``contact.reference_speed``, worst contact-start
    phase); None otherwise."""
    from . import laws

    law, dt, v = laws.of(scene), laws.scene_time_step(scene), contact.reference_speed(scene)
    limit, worst = math.inf, (0.0, None, None)
    for m, R, E, e in contact.smallest_pairs(scene):
        unit = law.impact_time_unit(scene, m, R, E, v)
        limit = min(limit, laws.restitution_step_limit(law, e, RESTITUTION_WARNING) * unit)
        if dt > limit:
            got = laws.leapfrog_restitution(law, e, dt / unit)
            k = int(np.argmax(np.abs(got / e - 1.0)))
            if abs(got[k] / e - 1.0) > abs(worst[0]):
                worst = (got[k] / e - 1.0, e, got[k])
    if dt <= limit or worst[1] is None:
        return None
    err, e, got = worst
    return (f"time step {dt:.4g} s is above the {limit:.4g} s that keeps every pair's restitution within "
            f"{RESTITUTION_WARNING:.0%}: YADE's integration gives e = {got:.4f} for a pair of e = {e} ({err:+.1%}, "
            f"contact.leapfrog_restitution); a smaller time step (time_step) keeps it")


def check_scene_runnable(scene, limits=None, checkpointed=False):
    """Checks before a YADE deposition starts, all before YADE does: the run's estimated size
    within ``limits`` (:class:`RunLimits`), a check interval of at least ``MIN_CHECK_STEPS``
    time steps, room in the box for the largest particle, a placeable group, a bed below the
    insertion volume.  Raises ConfigError naming the field."""
    from . import laws

    limits = limits or RunLimits()
    if scene.checks.ranks > 1:
        check_distributable(scene, checkpointed)
    est = estimate_run(scene, checkpointed)
    if est["memory_bytes"] > limits.max_memory_bytes or est["cpu_time_s"] > limits.max_cpu_seconds:
        raise ConfigError("insertion.target_value", scene.insertion.target_value,
                          f"the run is estimated at {est['n_particles']} particles, {est['memory_bytes'] / 2 ** 30:.3g} GiB "
                          f"of memory and {est['cpu_time_s'] / 3600:.3g} CPU hours ({est['particle_steps']:.3g} "
                          f"particle-steps of {est['dt_s']:.3g} s over {est['simulated_time_s']:.3g} s simulated), above "
                          f"the limits of {limits.max_memory_bytes / 2 ** 30:.3g} GiB and {limits.max_cpu_seconds / 3600:.3g} "
                          "CPU hours (--max-memory-gb, --max-cpu-hours): make the bed smaller or raise the limits")
    dt = laws.scene_time_step(scene)
    if scene.stopping.check_interval < MIN_CHECK_STEPS * dt:
        raise ConfigError("stopping.check_interval", scene.stopping.check_interval,
                          f"must span at least {MIN_CHECK_STEPS} time steps ({MIN_CHECK_STEPS * dt:.3g} s at the time step "
                          f"of {dt:.3g} s)")
    r_max = psd.powder_diameter_bounds(scene.powder)[1] / 2
    if scene.box.kind == "walled":
        for axis in ("length_x", "length_y"):
            if getattr(scene.box, axis) < 2 * r_max * 1.0001:
                raise ConfigError(f"box.{axis}", getattr(scene.box, axis), "leaves no room to insert the largest particle")
    group_volume = scene.insertion.group_size * psd.mixture_mean_particle_volume(scene.powder)
    check_group_fits(scene, group_volume)
    ins = scene.insertion
    if not ins.follow_surface:
        # the bed must stay below the insertion volume: its height at the assumed packing
        # fraction, plus one largest diameter for the spheres that stick out of its surface
        # (the run itself stops if the surface does reach the volume)
        phi = ins.assumed_packing_fraction
        height = height_of_particles(scene, target_particle_count(scene))
        if height + 2 * r_max > ins.z_bottom:
            raise ConfigError("insertion.z_bottom", ins.z_bottom,
                              f"must lie above the bed: {target_particle_count(scene)} particles make a bed about "
                              f"{height:.3g} m high (at insertion.assumed_packing_fraction = {phi}); raise z_bottom "
                              f"above {height + 2 * r_max:.3g} m or set insertion.follow_surface = true")


def check_distributable(scene, checkpointed=False):
    """What a run on ``checks.ranks`` > 1 processes of ``yade.mpy`` (``yadelib.distributed``)
    needs, before YADE starts: a rank count the particles allow and MPI present
    (``yadelib.ranks``), at most 2 ranks in a periodic box (more stalled in mpy's collider), no
    energy tracking (YADE's tracker sums per rank) and no checkpoints (a merged mpy scene holds
    its sub-domain bodies).  Raises ConfigError naming the field."""
    ranks.check_ranks(scene, "yade")
    ranks.check_mpi_available(scene, "yade")
    if scene.box.kind == "periodic" and scene.checks.ranks > 2:
        raise ConfigError("checks.ranks", scene.checks.ranks,
                          "at most 2 with box.kind = \"periodic\": with two or more yade.mpy workers in a periodic cell "
                          "the collider run by mpy's parallelCollide stalled the run (reports/scale/README.md); "
                          "a walled box runs on more ranks")
    if scene.checks.track_energy:
        raise ConfigError("checks.track_energy", True, f"cannot be used with checks.ranks = {scene.checks.ranks}: "
                          "YADE's energy tracker counts each rank's bodies apart under yade.mpy")
    if checkpointed:
        raise OptionError("--checkpoint-every", "given", f"a run on checks.ranks = {scene.checks.ranks} processes "
                          "is not checkpointed (its merged scene holds yade.mpy's sub-domain bodies): leave it out, "
                          "or run with checks.ranks = 1")


class OptionError(ConfigError):
    """A bad value of a run option that is not a scene field (``field`` is the option)."""

    def __init__(self, option, value, allowed):
        self.field, self.value, self.allowed = option, value, allowed
        ValueError.__init__(self, f"{option} = {value!r}: {allowed}")


def check_checkpoint_every(value, field="--checkpoint-every"):
    """A checkpoint interval is None (no checkpoints) or a finite number of seconds > 0."""
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value < math.inf):
        raise OptionError(field, value, "must be a finite number of seconds of wall time > 0 "
                                        "(leave it out for no checkpoints)")


class Deposition:
    """One deposition run (see the module docstring).

    ``ys``: an existing :class:`yadelib.engine.YadeScene` to deposit onto (layer by layer);
    ``layer``: layer number given to the new particles; ``first_particle_id``: persistent id
    of the first new particle; ``z_surface``: bed surface height [m] for
    ``insertion.follow_surface`` (default: measured)."""

    distributed = False  # True in yadelib.distributed.DistributedDeposition (yade.mpy)

    def __init__(self, scene, out_dir=None, *, ys=None, layer=0, first_particle_id=0, progress=True,
                 checkpoint_every=None, log=None, limits=None, stages=(), round_trips=True):
        check_checkpoint_every(checkpoint_every)
        if checkpoint_every and not all(hasattr(stage, "state") for stage in stages):
            raise OptionError("checkpoint_every", checkpoint_every, "a run with these stages cannot be checkpointed "
                                                                    "(a stage without state() keeps state a "
                                                                    "checkpoint does not)")
        check_scene_runnable(scene, limits, checkpointed=bool(checkpoint_every))
        if scene.checks.ranks > 1 and not self.distributed:
            raise ConfigError("checks.ranks", scene.checks.ranks,
                              "runs on MPI processes: start it with experiments/deposit.py (it launches mpirun), "
                              "or under mpirun with yadelib.distributed")
        if stages and self.distributed:
            raise OptionError("stages", stages, "a run on several MPI processes takes no stages")
        lock = _lock_output(out_dir)  # before any work: the result must have a place to go
        threads.set_before_import(scene)  # YADE reads its thread count when it is imported
        from . import engine  # imports YADE

        self._start(engine, scene, out_dir, progress, log, checkpoint_every)
        self._lock = lock
        warning = restitution_warning(scene)
        if warning:
            self.log(f"[{scene.name}] warning: {warning}")
        # see resume; round_trips=False: checkpoints without the round trip at every check (each
        # costs minutes at 1e5 spheres: YADE's collider re-sorts every bound after a load), so a
        # resume goes on as another realisation of the run, not bit for bit
        self.round_trips = bool(checkpoint_every) and bool(round_trips)
        self.stages = list(stages)  # the act stages (yadelib.stages)
        self.layer = layer
        self.rng = np.random.default_rng(scene.seed + 7919 * layer)
        n = target_particle_count(scene)
        d, comp = psd.powder_particles(scene.powder, n, self.rng)
        self.radii = d / 2
        self.material_names = [scene.powder.components[k].material for k in comp]
        self.first_particle_id = first_particle_id
        self.queue = list(range(n))
        self.ys = ys if ys is not None else engine.YadeScene(scene)
        # particles already in the simulation (a lower layer) and their kinetic energy [J]
        self.preexisting = len(self.ys.sphere_ids)
        self.preexisting_energy = 0.0
        if self.preexisting:
            _, vel, _, radii, mass = self.ys.sphere_arrays()
            self.preexisting_energy = 0.5 * float(np.sum(mass * np.sum(vel ** 2, 1)))
        self.z0 = {}  # body id -> z at insertion (plus the fall its pour speed stands for) [m]
        self.last_group = []
        self.next_insert_time = engine.O.time
        self.t0 = engine.O.time
        self.history = {"time": [], "ke_star": [], "n_inserted": []}
        self.quiet_checks = 0
        self.last_insertion_time = None  # simulated time [s] of the insertion that emptied the queue
        self.steps0 = engine.O.iter
        self.particle_steps = 0  # sum over the steps of the particles in the simulation
        self.r_max = float(self.radii.max())
        self.mass_of = {}
        self.deferred_total = 0
        self.n_removed = 0  # particles a stage took out (remove_particles)
        self.released_by_removed = 0.0  # the potential energy [J] they had released when taken out
        self.gravity_work0 = -float(dict(engine.O.energy.items()).get("gravWork", 0.0)) if scene.checks.track_energy else 0.0

    # driver state a checkpoint keeps as plain JSON under the attribute's own name; the rest of
    # it (scene, YADE scene, z0, mass_of, radii, rng, wall time) is converted in checkpoint/resume
    _PLAIN_STATE = ("queue", "last_group", "next_insert_time", "t0", "history", "quiet_checks", "last_insertion_time",
                    "steps0", "layer",
                    "first_particle_id", "preexisting", "preexisting_energy", "gravity_work0", "deferred_total",
                    "material_names", "n_removed", "released_by_removed")

    def _start(self, engine, scene, out_dir, progress, log, checkpoint_every, wall_before=0.0, cpu_before=0.0):
        """The fields of a run that are not saved: set by __init__ and resume alike."""
        self.engine = engine
        self.scene = scene
        self.out_dir = out_dir
        self.progress = progress
        self.log = log or (lambda msg: print(msg, flush=True))
        engine.check_threads(threads.for_scene(scene), self.log)
        self.checkpoint_every = checkpoint_every
        self.wall_start = time.time()
        self.wall_before = wall_before
        self.cpu_start = time.process_time()
        self.cpu_before = cpu_before
        self.status = RUNNING
        self.message = ""
        self.ke_scale = contact.ke_star_scale(scene)
        self._last_checkpoint = time.time()
        self._sweep_axis = None  # (axis, force) of the re-sort after the group just inserted (sweep_axis)

    # ------------------------------------------------------------------ pieces
    @property
    def n_total(self):
        return len(self.radii)

    @property
    def n_inserted(self):
        return self.n_total - len(self.queue)

    def surface_height(self) -> float:
        """Bed surface [m]: the top of the highest resting sphere, i.e. one that is slow (speed
        < 0.05 sqrt(g d)) and touches something (a particle at the apex of a bounce or just
        inserted is slow too, but touches nothing)."""
        if not self.ys.sphere_ids:
            return 0.0
        O = self.engine.O
        pos, vel, _, radii, _ = self.ys.sphere_arrays()
        slow = np.flatnonzero(np.linalg.norm(vel, axis=1) < 0.05 * math.sqrt(self.scene.gravity * 2 * radii.mean()))
        tops = pos[slow, 2] + radii[slow]
        for k in np.argsort(-tops):
            body = O.bodies[self.ys.sphere_ids[slow[k]]]
            if any(i.isReal for i in body.intrs()):
                return float(tops[k])
        return 0.0

    def insertion_bottom(self, surface=None) -> float:
        """Bottom of the insertion volume [m]; ``surface`` (if already measured) saves a look."""
        ins = self.scene.insertion
        if not ins.follow_surface:
            return ins.z_bottom
        zb = max((self.surface_height() if surface is None else surface) + ins.surface_gap, 0.0)
        if zb + (ins.z_top - ins.z_bottom) > self.scene.box.height:
            raise UnstableRun(f"the insertion volume following the surface ({zb:.4g} m + thickness) "
                              f"reaches above box.height = {self.scene.box.height} m")
        return zb

    def insert_group(self):
        ins, box = self.scene.insertion, self.scene.box
        take = self.queue[: ins.group_size]
        surface = self.surface_height()
        zb = self.insertion_bottom(surface)
        if surface > zb:
            raise UnstableRun(f"the bed surface ({surface:.4g} m) has reached the insertion volume (bottom {zb:.4g} m) "
                              f"with {len(self.queue)} particles still to insert: raise insertion.z_bottom or "
                              "set insertion.follow_surface = true")
        low, high = insertion_region(self.scene, zb)
        per = (box.length_x, box.length_y) if box.kind == "periodic" else (0.0, 0.0)
        # particles already in (or near) the insertion volume must not be overlapped
        existing_pos, existing_r = None, None
        if self.ys.sphere_ids:
            pos, _, _, radii, _ = self.ys.sphere_arrays()
            if box.kind == "periodic":
                pos[:, :2] = np.mod(pos[:, :2], [box.length_x, box.length_y])
            near = pos[:, 2] + radii > low[2] - self.r_max
            existing_pos, existing_r = pos[near], radii[near]
        positions, placed, deferred = place_group(self.radii[take], low, high, self.rng, per, existing_pos,
                                                  existing_r, ins.max_attempts, region_inset(self.scene))
        # bodies near in space get near ids (memory order): the group sorted along the collider's axis
        order = locality.sweep_order(positions, self.engine.SORT_AXIS)  # (yadelib.locality)
        positions, placed = positions[order], placed[order]
        chosen = [take[k] for k in placed]
        if not chosen:
            raise UnstableRun(f"no particle of a group of {len(take)} could be placed in the insertion volume "
                              f"(z {low[2]:.4g}-{high[2]:.4g} m) in {ins.max_attempts} attempts each: it is full")
        speeds = insertion_speeds(self.scene, positions[:, 2], high[2])
        ids = self.ys.add_spheres(positions, self.radii[chosen], [self.material_names[k] for k in chosen],
                                  velocity=speeds, particle_ids=[self.first_particle_id + k for k in chosen],
                                  layer=self.layer)
        if existing_pos is not None:
            self._sweep_axis = self.sweep_axis(np.vstack([pos, positions]), np.concatenate([radii, self.radii[chosen]]),
                                               len(ids))
        for bid, p, v in zip(ids, positions, speeds):
            # the height from which a fall from rest at insertion.velocity gives the body its speed
            self.z0[bid] = float(p[2]) + (float(v) ** 2 - ins.velocity ** 2) / (2.0 * self.scene.gravity)
            self.mass_of[bid] = self.engine.O.bodies[bid].state.mass
        deferred_ids = [take[k] for k in deferred]
        self.deferred_total += len(deferred_ids)
        self.queue = deferred_ids + self.queue[ins.group_size:]
        self.last_group = ids
        if not self.queue:
            self.last_insertion_time = float(self.engine.O.time)
        if deferred_ids:
            self.log(f"insertion: {len(deferred_ids)} of {len(take)} particles found no free place; "
                     "deferred to the next group")
        if ins.interval != "auto":
            self.next_insert_time += ins.interval

    def sweep_axis(self, positions, radii, n_new):
        """(axis, force) of the collider run after ``n_new`` spheres were appended (``positions``
        (n, 3) [m], ``radii`` (n,) [m] of every sphere, the new ones last), or None to leave it
        as it is (:func:`lateral_sweep_axis`; never with stages, whose tools may be wider than
        the cell, nor on several processes), or (SORT_AXIS, False) for YADE's own re-sort along z
        made by a fresh collider (:func:`resort_plan`)."""
        if self.distributed or self.stages:
            return None
        axis, force, tests = resort_plan(self.scene, positions, radii, n_new, len(self.engine.O.bodies) - n_new)
        if axis is None:
            return None
        if axis == self.engine.SORT_AXIS:
            return axis, force
        what = "re-sort asked for" if force else "re-sort"
        self.log(f"[{self.scene.name}] collider {what} after {n_new} new spheres, swept along "
                 f"{'xy'[axis]}: {tests[axis]:.3g} pair tests instead of "
                 f"{tests[3] if force else tests[2]:.3g} ({'insertion sort' if force else 'sweep along z'})")
        return axis, force

    def insertion_due(self) -> bool:
        if not self.queue:
            return False
        ins = self.scene.insertion
        O = self.engine.O
        if ins.interval != "auto":
            return O.time >= self.next_insert_time - 0.5 * O.dt
        if not self.last_group:
            return True
        if self.last_group_has_left():
            return True
        # a group at rest inside the volume means the bed has grown into it: insert_group says so
        return all(O.bodies[b].state.vel.norm() < 1e-3 * math.sqrt(self.scene.gravity * self.r_max) for b in self.last_group)

    def last_group_has_left(self) -> bool:
        """Every particle of the last group is below the insertion volume."""
        O = self.engine.O
        zb = self.insertion_bottom() if self.scene.insertion.follow_surface else self.scene.insertion.z_bottom
        return all(O.bodies[b].state.pos[2] + O.bodies[b].shape.radius < zb for b in self.last_group)

    def remove_particles(self, body_ids):
        """Take particles out of the run (a stage's collector): each body is retired in YADE
        (``engine.retire_bodies``) and no longer a particle of the bed; the particle count and the energy invariant
        go on without them (the potential energy they had released stays a source)."""
        body_ids = [int(b) for b in body_ids]
        if not body_ids:
            return
        O = self.engine.O
        for b in body_ids:
            if b in self.z0:
                self.released_by_removed += self.released_energy(b, O.bodies[b].state.pos[2])
                del self.z0[b], self.mass_of[b]
        self.ys.remove_spheres(body_ids, erase=False)
        self.engine.retire_bodies(body_ids)
        gone = set(body_ids)
        self.last_group = [b for b in self.last_group if b not in gone]
        self.n_removed += len(body_ids)

    # ------------------------------------------------------------------ invariants
    def released_energy(self, body_id, z):
        """Energy [J] body ``body_id``, now at height ``z`` [m], has been given since insertion:
        the potential energy released from ``z0`` plus the kinetic energy of insertion.velocity."""
        return self.mass_of[body_id] * (self.scene.gravity * (self.z0[body_id] - z)
                                        + 0.5 * self.scene.insertion.velocity ** 2)

    def check_invariants(self):
        """Raise UnstableRun naming particle, step and time step when an invariant fails."""
        O, scene = self.engine.O, self.scene
        ids = self.ys.sphere_ids
        where = f"at step {O.iter} (t = {O.time:.6g} s, time step {O.dt:.4g} s = {O.dt / contact.scene_rayleigh_time(scene):.3g} T_R)"
        expected = self.n_inserted + self.preexisting - self.n_removed
        if len(ids) != expected:
            raise UnstableRun(f"particle count {len(ids)} differs from the {expected} inserted (less those taken out) "
                              f"{where}")
        if not ids:
            return 0.0
        pos, vel, angvel, radii, mass = self.ys.sphere_arrays()
        pid = lambda k: self.ys.particle_ids.get(ids[k], ids[k])  # noqa: E731
        bad = np.flatnonzero(~np.isfinite(pos).all(1) | ~np.isfinite(vel).all(1) | ~np.isfinite(angvel).all(1))
        if len(bad):
            raise UnstableRun(f"particle {pid(bad[0])} has a non-finite position or velocity {where}: "
                              "the time step is too large or the contact law unstable")
        box = scene.box
        tol = scene.checks.max_overlap_fraction
        # overlap with the floor (and side walls) over the diameter; beyond 1 the centre is through
        wall_overlap = {"floor": (radii - pos[:, 2]) / (2 * radii)}
        if box.kind == "walled":
            for ax, length, low, high in ((0, box.length_x, "x_low", "x_high"), (1, box.length_y, "y_low", "y_high")):
                wall_overlap[low] = (radii - pos[:, ax]) / (2 * radii)
                wall_overlap[high] = (pos[:, ax] + radii - length) / (2 * radii)
        for wall, ratio in wall_overlap.items():
            k = int(np.argmax(ratio))
            if ratio[k] > 0.5:
                raise UnstableRun(f"particle {pid(k)} left the box through the {wall} {where}: position "
                                  f"{pos[k].tolist()} m, radius {radii[k]:.4g} m")
            if ratio[k] > tol:
                raise UnstableRun(f"particle {pid(k)} overlaps the {wall} by {ratio[k]:.3g} of its diameter (limit "
                                  f"checks.max_overlap_fraction = {tol}) {where}: the contact is too soft for the load "
                                  "or the impact speed (raise youngs_modulus), or the time step too large")
        above = pos[:, 2] - radii > box.height
        if above.any():
            k = int(np.flatnonzero(above)[0])
            raise UnstableRun(f"particle {pid(k)} left the box through its top (box.height = {box.height} m) {where}: "
                              f"position {pos[k].tolist()} m")
        # largest overlap between spheres, from geometry (periodic in x, y)
        periodic_lengths = (box.length_x, box.length_y, 0.0) if box.kind == "periodic" else (0.0, 0.0, 0.0)
        pairs, overlap = sphere_contacts(pos, radii, (0.0, 0.0, 0.0), periodic_lengths)
        if len(pairs):
            ratio = overlap / (2 * np.minimum(radii[pairs[:, 0]], radii[pairs[:, 1]]))
            k = int(np.argmax(ratio))
            if ratio[k] > tol:
                i, j = pairs[k]
                raise UnstableRun(f"particles {pid(i)} and {pid(j)} overlap by {ratio[k]:.3g} of the smaller diameter "
                                  f"(limit checks.max_overlap_fraction = {tol}) {where}: the contact is too soft for "
                                  "the load or the impact speed (raise youngs_modulus), or the time step too large")
        ke = sphere_kinetic_energy(mass, radii, vel, angvel)
        z_now = dict(zip(ids, pos[:, 2]))  # the positions just read, not a second look at every body
        released = sum(self.released_energy(b, z_now[b]) for b in self.z0) + self.released_by_removed
        if scene.checks.track_energy:
            # YADE's own account of the work gravity has done on every body since this run began
            gravity_work = -float(dict(O.energy.items()).get("gravWork", 0.0)) - self.gravity_work0
            self.history.setdefault("gravity_work", []).append(gravity_work)
            self.history.setdefault("kinetic_energy", []).append(ke)
            if not self.stages:  # YADE's gravWork also counts a moving tool's own (kinematic) fall
                released = max(released, gravity_work)
        if self.stages:  # the work of moving tools (yadelib.stages) on the particles is a source too
            released += sum(stage.work(self) for stage in self.stages)
        allowance = 0.02 * abs(released) + 1e-3 * len(ids) * self.ke_scale
        # an attractive law (adhesion) gives back what it stores in the contacts present now;
        # YADE's box contacts (floor, walls) have R* = R/2
        law = laws.of(scene)
        walls = np.concatenate([ratio * 2 * radii for ratio in wall_overlap.values()])
        adhesion = law.adhesion_energy(scene, np.tile(radii / 2, len(wall_overlap)), walls)
        if len(pairs):
            ri, rj = radii[pairs[:, 0]], radii[pairs[:, 1]]
            adhesion += law.adhesion_energy(scene, ri * rj / (ri + rj), overlap)
        if ke > released + adhesion + allowance + self.preexisting_energy:
            source = "gravity and the moving tools have" if self.stages else "gravity has"
            raise UnstableRun(f"kinetic energy {ke:.4g} J exceeds the {released:.4g} J that {source} supplied "
                              f"(+ {adhesion:.4g} J of adhesion) {where}: "
                              "energy is being created, the integration is unstable (reduce time_step.fraction)")
        return ke

    # ------------------------------------------------------------------ the run
    def provenance(self) -> dict:
        """The run's provenance (``yadelib.provenance``), YADE's own in ``extra``."""
        O = self.engine.O
        stage_records = [r for r in (stage.record(self) for stage in self.stages) if r is not None]
        return build_provenance(
            engine="yade", engine_version=self.engine.yade_version(), threads=self.engine.yade_threads(),
            ranks=self.scene.checks.ranks,
            scene_id=self.scene.identity(), seed=self.scene.seed, dt_s=O.dt, steps=int(O.iter - self.steps0),
            simulated_time_s=float(O.time - self.t0), wall_time_s=self.wall_time(), cpu_time_s=self.cpu_time(),
            particle_steps=self.particle_steps, status_message=self.message,
            extra={"rayleigh_time_s": contact.scene_rayleigh_time(self.scene),
                   "n_particles": self.n_inserted + self.preexisting, "n_deferred_at_insertion": self.deferred_total,
                   "layer": self.layer, "fidelity": fidelity.record(self.scene),
                   **({"stages": stage_records} if stage_records else {})})

    def wall_time(self):
        return self.wall_before + time.time() - self.wall_start

    def cpu_time(self):
        """CPU time [s] of every thread of this process since the run began."""
        return self.cpu_before + time.process_time() - self.cpu_start

    def bed(self):
        hist = {k: np.asarray(v) for k, v in self.history.items()}
        return self.ys.to_bed(status=self.status, provenance=self.provenance(), history=hist)

    def save(self):
        if self.out_dir is None:
            return None
        os.makedirs(self.out_dir, exist_ok=True)
        return self.bed().save(os.path.join(self.out_dir, "bed.npz"))

    def run(self):
        """Insert, act (the ``stages``, ``yadelib.stages``) and settle; returns the :class:`Bed`.
        Raises UnstableRun (state saved)."""
        O, scene = self.engine.O, self.scene
        chunk = max(1, int(round(scene.stopping.check_interval / O.dt)))
        last_print = 0.0
        try:
            while True:
                if self.insertion_due():
                    self.insert_group()
                steps = chunk
                if self.queue and scene.insertion.interval != "auto":
                    steps = max(1, min(chunk, int(math.ceil((self.next_insert_time - O.time) / O.dt - 1e-9))))
                it0, w0 = O.iter, time.time()
                if self._sweep_axis is not None:  # the step whose collider re-sorts after the group
                    restored = self.engine.step_sweeping_along(*self._sweep_axis, self.ys.wall_ids, self.ys.sphere_ids)
                    self._sweep_axis = None
                    if restored:
                        self.log(f"[{scene.name}] {restored} floor interaction(s) the lateral sweep missed restored")
                    steps -= 1
                if steps > 0:
                    self.advance(steps)
                self.particle_steps += (O.iter - it0) * len(self.ys.sphere_ids)
                ke = self.check_invariants()
                n_now = len(self.ys.sphere_ids)
                ke_star = ke / (max(n_now, 1) * self.ke_scale)
                self.history["time"].append(O.time - self.t0)
                self.history["ke_star"].append(ke_star)
                self.history["n_inserted"].append(self.n_inserted)
                if self.progress and time.time() - last_print > 5.0:
                    rate = (O.iter - it0) / max(time.time() - w0, 1e-9)
                    self.log(f"[{scene.name}] inserted {self.n_inserted}/{self.n_total}  KE* {ke_star:.3e}  "
                             f"t {O.time - self.t0:.4f} s  {rate:.0f} steps/s  {rate * n_now:.3g} particle-steps/s")
                    last_print = time.time()
                for stage in self.stages:
                    stage.every_chunk(self)
                acting = [stage for stage in self.stages if not stage.done(self)]
                for stage in acting:
                    stage.on_chunk(self)
                stop = scene.stopping
                if (not self.queue and ke_star < stop.ke_threshold and self.last_group_has_left()
                        and all(stage.done(self) for stage in acting)):
                    self.quiet_checks += 1
                    if self.quiet_checks >= stop.quiet_checks:
                        self.status = SETTLED
                        self.message = f"KE* {ke_star:.3g} < {stop.ke_threshold} at {stop.quiet_checks} checks"
                        break
                else:
                    self.quiet_checks = 0
                settle_capped = (stop.max_settle_time > 0 and self.last_insertion_time is not None
                                 and O.time - self.last_insertion_time >= stop.max_settle_time)
                if O.time - self.t0 >= stop.max_time or settle_capped:
                    self.status = NOT_SETTLED
                    cap = (f"stopping.max_settle_time = {stop.max_settle_time} s after the last insertion" if settle_capped
                           else f"stopping.max_time = {stop.max_time} s")
                    self.message = (f"{cap} reached with KE* {ke_star:.3g} "
                                    f"(threshold {stop.ke_threshold}) and {len(self.queue)} particles not inserted")
                    self.log(f"[{scene.name}] NOT SETTLED: {self.message}")
                    break
                if self.checkpoint_every and time.time() - self._last_checkpoint > self.checkpoint_every:
                    self.checkpoint()
                if self.round_trips:
                    self.round_trip()
            self.save()
            self.remove_checkpoint()
        except UnstableRun as exc:
            self.status = UNSTABLE
            self.message = str(exc)
            self.save()
            self.remove_checkpoint()
            raise
        finally:
            self._unlock()
        return self.bed()

    def advance(self, steps):
        """Run YADE ``steps`` time steps (``yadelib.distributed`` runs them on its ranks)."""
        self.engine.O.run(steps, True)

    def _unlock(self):
        if getattr(self, "_lock", None) is not None:
            self._lock.release()
            self._lock = None

    # ------------------------------------------------------------------ checkpoints
    def round_trip(self):
        """Pass the simulation through YADE's save/load (in memory) at a check, as a resume
        does through its file; see :meth:`resume` for why a checkpointed run needs it."""
        O = self.engine.O
        O.saveTmp(ROUND_TRIP_MARK)
        O.loadTmp(ROUND_TRIP_MARK)

    def checkpoint(self):
        """Save the simulation and the driver state to out_dir as one whole generation.

        The simulation goes to ``checkpoint.<step>.yade.gz`` (through a temporary name, then
        renamed once complete), then ``checkpoint.json`` (the driver state, naming that file)
        replaces the previous one atomically: that rename is the switch.  Only then is the
        previous generation removed, so a kill at any moment leaves one complete pair."""
        if self.out_dir is None:
            return
        O = self.engine.O
        name = f"{CHECKPOINT_STEM}.{O.iter}.yade.gz"
        sim = os.path.join(self.out_dir, name)
        tmp = os.path.join(self.out_dir, f"{CHECKPOINT_STEM}.{O.iter}.{os.getpid()}.tmp.yade.gz")
        try:
            O.save(tmp)
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp, sim)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
        state = {k: getattr(self, k) for k in self._PLAIN_STATE}
        state.update({
            "scene": self.scene.to_dict(), "ys": self.ys.state(),
            "z0": {str(k): v for k, v in self.z0.items()}, "mass_of": {str(k): v for k, v in self.mass_of.items()},
            "rng": self.rng.bit_generator.state, "radii": self.radii.tolist(), "wall_time": self.wall_time(),
            "sim_file": name, "time": O.time, "iter": O.iter, "round_trips": self.round_trips,
            "checkpoint_every": self.checkpoint_every,
            "cpu_time": self.cpu_time(), "particle_steps": self.particle_steps,
            "stages": [stage.state() for stage in self.stages],
        })
        atomic_write(os.path.join(self.out_dir, CHECKPOINT_JSON), json.dumps(state))
        remove_stale_checkpoint_files(self.out_dir, keep=name)
        self._last_checkpoint = time.time()
        self.log(f"[{self.scene.name}] checkpoint at t = {O.time:.4f} s ({self.n_inserted}/{self.n_total} inserted)")

    def remove_checkpoint(self):
        """A finished run's checkpoint is of no more use: remove it (after the bed is saved)."""
        if self.out_dir is None:
            return
        path = os.path.join(self.out_dir, CHECKPOINT_JSON)
        if os.path.exists(path):
            os.remove(path)
        remove_stale_checkpoint_files(self.out_dir, keep=None)

    @classmethod
    def resume(cls, out_dir, progress=True, checkpoint_every=None, log=None, scene=None, stages=()):
        """Continue a run from out_dir/checkpoint.* (written by :meth:`checkpoint`).

        ``stages``: the run's act stages, made anew as for the run; each takes its state back from
        the checkpoint (``stage.restore(run, state)``), its bodies and engines from the YADE file.
        ``scene``: the scene the caller means to run; a scene that differs from the
        checkpoint's raises :class:`ResumeError` naming the fields.  A finished run (its
        ``bed.npz`` saved with a final status) raises :class:`RunFinished` and is left alone;
        no checkpoint raises :class:`ResumeError`.  Temporary files and generations that a
        killed run left are removed.

        Bit for bit: YADE's save/load keeps every body and interaction exactly, but not the
        collider's state (its sort lists and the virtual interactions of overlapping bounds):
        the fresh collider after a load orders the interactions differently, so contact
        forces are summed in another order (1.7e-21 m/s after one step, grown by the chaos of
        settling to positions several diameters apart).  A run with ``checkpoint_every``
        therefore passes through the same save/load in memory (``O.saveTmp``/``O.loadTmp``)
        at every check (:meth:`round_trip`), and its resumed run is bit-identical to it
        whenever and however often it was killed.  A run without checkpoints does not, and
        differs from a checkpointed one only within the seed-to-seed spread; nor does a run
        checkpointed with ``round_trips=False`` (``deposit.py --no-round-trips``), whose resume
        goes on from the checkpoint with a fresh collider: another realisation of the same run."""
        state = read_checkpoint(out_dir)
        if state is None:
            raise ResumeError(f"{out_dir}: no checkpoint to resume from ({CHECKPOINT_JSON} is missing)")
        saved = scene_from_dict(state["scene"])
        if scene is not None:
            differ = scene_differences(saved, scene)
            if differ:
                raise ResumeError(f"{out_dir}: the scene given differs from the checkpoint's in "
                                  + ", ".join(differ) + "; resume with the scene (and --set) the run was started with")
        scene = saved
        check_checkpoint_every(checkpoint_every)
        if checkpoint_every is None:
            checkpoint_every = state.get("checkpoint_every")
        lock = _lock_output(out_dir)
        remove_stale_checkpoint_files(out_dir, keep=state["sim_file"])
        threads.set_before_import(scene)  # YADE reads its thread count when it is imported
        from . import engine  # imports YADE

        engine.O.load(os.path.join(out_dir, state["sim_file"]))
        if abs(engine.O.time - state["time"]) > 1e-12 or engine.O.iter != state["iter"]:
            raise ResumeError(f"checkpoint files in {out_dir} do not belong together")
        ys = engine.YadeScene.attach(scene, state["ys"])
        self = cls.__new__(cls)
        self._start(engine, scene, out_dir, progress, log, checkpoint_every, wall_before=state["wall_time"],
                    cpu_before=state.get("cpu_time", 0.0))
        for k in cls._PLAIN_STATE:
            setattr(self, k, state[k] if k in state or k not in ("n_removed", "released_by_removed") else 0)
        self.ys = ys
        self._lock = lock
        self.stages = list(stages)
        saved_stages = state.get("stages", [])
        if len(saved_stages) != len(self.stages):
            raise ResumeError(f"{out_dir}: the checkpoint holds {len(saved_stages)} stage(s), the run has "
                              f"{len(self.stages)}")
        self.round_trips = bool(state.get("round_trips", False))
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = state["rng"]
        self.radii = np.array(state["radii"])
        self.r_max = float(self.radii.max())
        self.particle_steps = state.get("particle_steps", particle_steps_from_history(state["history"], engine.O.dt))
        self.z0 = {int(k): v for k, v in state["z0"].items()}
        self.mass_of = {int(k): v for k, v in state["mass_of"].items()}
        for stage, saved in zip(self.stages, saved_stages):
            stage.restore(self, saved)
        self.log(f"[{scene.name}] resumed at t = {engine.O.time:.4f} s ({self.n_inserted}/{self.n_total} inserted)")
        return self


CHECKPOINT_STEM, CHECKPOINT_JSON = "checkpoint", "checkpoint.json"
ROUND_TRIP_MARK = "deposition_round_trip"
FINAL_STATUSES = (SETTLED, NOT_SETTLED, UNSTABLE)


class ResumeError(RuntimeError):
    """A run cannot be resumed from its folder (no checkpoint, another scene, broken pair)."""


class RunFinished(ResumeError):
    """The run in the folder has finished: its bed is saved and is left alone."""

    def __init__(self, out_dir, status):
        super().__init__(f"{out_dir}: the run has finished ({status}); its bed.npz is left as it is")
        self.status = status


def finished_status(out_dir):
    """The status of the bed saved in ``out_dir`` if it is a final one, else None."""
    path = os.path.join(out_dir, "bed.npz")
    if not os.path.exists(path):
        return None
    try:
        with open(os.path.join(out_dir, "bed.json")) as fh:
            status = json.load(fh).get("status")
    except (OSError, ValueError):
        from .bed import Bed

        status = Bed.load(path).status
    return status if status in FINAL_STATUSES else None


def read_checkpoint(out_dir):
    """The driver state of ``out_dir/checkpoint.json`` (None when there is none).  Raises
    :class:`RunFinished` when the folder holds a finished bed, :class:`ResumeError` when the
    simulation file it names is missing."""
    status = finished_status(out_dir)
    if status is not None:
        raise RunFinished(out_dir, status)
    path = os.path.join(out_dir, CHECKPOINT_JSON)
    if not os.path.exists(path):
        return None
    with open(path) as fh:
        state = json.load(fh)
    if not os.path.exists(os.path.join(out_dir, state["sim_file"])):
        raise ResumeError(f"{path} names {state['sim_file']}, which is missing")
    return state


def remove_stale_checkpoint_files(out_dir, keep):
    """Remove the temporary files and old simulation generations a run (or a killed run)
    left in ``out_dir``, except the generation ``keep`` (a file name)."""
    for name in os.listdir(out_dir):
        stale_sim = name.startswith(CHECKPOINT_STEM + ".") and name.endswith(".yade.gz") and name != keep
        if stale_sim or ".tmp" in name:
            try:
                os.remove(os.path.join(out_dir, name))
            except FileNotFoundError:
                pass


def scene_differences(a, b) -> list:
    """The dotted field names whose values differ between two scenes."""
    def flat(d, prefix=""):
        out = {}
        items = d.items() if isinstance(d, dict) else enumerate(d)
        for k, v in items:
            key = f"{prefix}.{k}" if prefix and isinstance(d, dict) else (f"{prefix}[{k}]" if prefix else str(k))
            out.update(flat(v, key) if isinstance(v, (dict, list)) and v else {key: v})
        return out

    fa, fb = flat(a.to_dict()), flat(b.to_dict())
    return sorted(k for k in set(fa) | set(fb) if fa.get(k, "<absent>") != fb.get(k, "<absent>"))


def _lock_output(out_dir):
    """Check and create ``out_dir`` and take its lock (None without a folder).  Raises
    :class:`yadelib.fileio.OutputFolderError`."""
    if out_dir is None:
        return None
    return OutputLock(prepare_output_folder(out_dir, "out_dir")).acquire()


def deposit(scene, out_dir=None, **kwargs):
    """Run one deposition of ``scene``; returns the settled (or not settled) :class:`Bed`."""
    return Deposition(scene, out_dir, **kwargs).run()
