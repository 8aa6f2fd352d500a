"""Deposit a powder bed from a scene file and write the bed, its summary and first pictures.

Usage (Debian's python, or yade):
    /usr/bin/python3 experiments/deposit.py --scene experiments/scenes/reference.toml --out results/reference
    yade -n -x experiments/deposit.py --scene ... --out ...
Under yade-batch the parameters come from the batch table (see experiments/batch.py).
Writes OUT/bed.npz, OUT/bed.json (summary), OUT/summary.json, OUT/side_view.png, OUT/ke_star.png.
OUT is checked, created and locked before anything runs; a folder that already holds a finished
bed or a checkpoint is refused (a finished result is never overwritten; use --resume).

--checkpoint-every S: a checkpoint every S s of wall time; --resume goes on from the last one,
with the same --scene and --set (a difference is refused, naming the fields), bit for bit as the
run would have gone on.  --resume on a finished run says so and leaves it alone, with the exit
status of that run.  Bit for bit costs a save/load round trip in memory at every check, which
at 1e5 spheres takes minutes (YADE's collider re-sorts every bound after a load);
--no-round-trips (with --checkpoint-every) leaves it out: the checkpoints still lose nothing,
but a resumed run goes on as another realisation of the run (within the seed-to-seed spread).
--set checks.ranks=N (N > 1): the run goes on N MPI processes of yade.mpy (yadelib.distributed):
this command checks the scene and the folder, then starts itself as mpirun -np N; rank 0 drives
the run and writes the same files, merged into one bed.  A rank count the particles do not
allow, no mpirun or no mpi4py exits 2 before MPI starts.
Exit status 0: settled; 3: not settled (data saved); 4: unstable (state saved); 2: bad input
(scene, option, output folder, nothing to resume), refused before anything runs.  No other exit
status is expected.
"""
import argparse
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(sys.argv[0] if sys.argv[0].endswith(".py") else __file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from experiments_common import command_scene  # noqa: E402
from yadelib.config import ConfigError  # noqa: E402
from yadelib.fileio import OutputFolderError, prepare_and_lock  # noqa: E402

EXIT = {"settled": 0, "not settled": 3, "unstable": 4}


def runnable(limits, checkpointed):
    """The pre-run checks of a YADE deposition (ConfigError naming the field)."""
    from yadelib import deposition

    def check(scene):
        if scene.recoater is not None:
            raise ConfigError("recoater", scene.to_dict()["recoater"]["kind"],
                              "a spreading scene runs with experiments/spread.py, not deposit.py")
        deposition.check_scene_runnable(scene, limits, checkpointed)

    return check


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", required=True, help="scene TOML file")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="override a scene field, e.g. --set materials.PA12_soft.friction=0.3 (value as TOML)")
    ap.add_argument("--checkpoint-every", type=float, default=None, help="checkpoint every S seconds of wall time")
    ap.add_argument("--resume", action="store_true", help="resume from OUT/checkpoint.*")
    ap.add_argument("--no-round-trips", action="store_true",
                    help="with --checkpoint-every: no save/load round trip at every check (a resume is then "
                         "another realisation, not bit for bit)")
    ap.add_argument("--max-memory-gb", type=float, default=None,
                    help="refuse a run estimated to need more memory [GiB] (default 8)")
    ap.add_argument("--max-cpu-hours", type=float, default=None,
                    help="refuse a run estimated to need more CPU time [h] (default 48)")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(argv)
    from yadelib import deposition, ranks

    try:
        deposition.check_checkpoint_every(args.checkpoint_every)
        if args.no_round_trips and (not args.checkpoint_every or args.resume):
            raise deposition.OptionError("--no-round-trips", "given", "goes with --checkpoint-every on a new run "
                                         "(a resumed run keeps its checkpoint's choice)")
        limits = deposition.RunLimits(
            deposition.DEFAULT_MAX_MEMORY_BYTES if args.max_memory_gb is None else args.max_memory_gb * 2 ** 30,
            deposition.DEFAULT_MAX_CPU_SECONDS if args.max_cpu_hours is None else args.max_cpu_hours * 3600.0)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # exit 2 on a bad scene, before YADE starts
    scene = command_scene(args.scene, args.set, check=runnable(limits, bool(args.checkpoint_every)))
    distributed = scene.checks.ranks > 1
    if distributed and ranks.world_rank() > 0:  # a worker of yade.mpy: rank 0 checks, writes and drives
        from yadelib import distributed as mpi_run

        return mpi_run.serve(scene)
    lock, code = open_run_folder(args.out, args.resume, deposition)
    if lock is None:
        return code
    if distributed and ranks.world_size() == 1:  # checked here: now the same command on N MPI processes
        lock.release()
        command = ranks.mpirun_command(scene.checks.ranks) + [sys.executable, os.path.join(HERE, "deposit.py")] + argv
        return subprocess.run(command, env=ranks.mpi_environment()).returncode
    from experiments_common import finish_run  # noqa: E402
    try:
        if args.resume:
            run = deposition.Deposition.resume(args.out, checkpoint_every=args.checkpoint_every, scene=scene)
        elif distributed:
            from yadelib.distributed import DistributedDeposition

            run = DistributedDeposition(scene, args.out, limits=limits)
        else:
            run = deposition.Deposition(scene, args.out, checkpoint_every=args.checkpoint_every, limits=limits,
                                        round_trips=not args.no_round_trips)
    except (deposition.ResumeError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        bed = run.run()
    except deposition.UnstableRun as exc:
        print(f"UNSTABLE: {exc}\n(state so far saved in {args.out}/bed.npz)", file=sys.stderr)
        return 4
    finish_run(bed, args.out)
    lock.release()
    return EXIT[bed.status]


def open_run_folder(out, resume, deposition):
    """Check, create and lock the output folder before the first step (the lock is held until the
    process ends) and, with ``resume``, read its checkpoint.  Returns ``(lock, None)``, or
    ``(None, exit code)`` once the reason is printed: a finished run's status on --resume, 2 for
    a folder or checkpoint that cannot be used."""
    try:
        lock = prepare_and_lock(out)
        if resume:
            deposition.read_checkpoint(out)  # a finished run or no checkpoint: said before YADE starts
        else:
            refuse_used_folder(out, deposition)
    except deposition.RunFinished as exc:
        print(exc, file=sys.stderr)
        return None, EXIT[exc.status]
    except (ConfigError, OutputFolderError, deposition.ResumeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None, 2
    return lock, None


def refuse_used_folder(out, deposition):
    """A new run never overwrites a finished bed, nor starts over an unfinished one."""
    status = deposition.finished_status(out)
    if status is not None:
        raise OutputFolderError(f"--out: {out} holds a finished run ({status}); a finished result is never "
                                "overwritten: choose another folder")
    if os.path.exists(os.path.join(out, deposition.CHECKPOINT_JSON)):
        raise OutputFolderError(f"--out: {out} holds the checkpoint of an unfinished run: add --resume to go on "
                                "with it, or choose another folder")


if __name__ == "__main__":
    sys.exit(main())
