"""The ``fesed run`` command: check the scene (or the checkpoint to restart from), claim and lock the output
folder, run, and print the headline results.

What it prints on stdout (``-q``: the headline and errors only; ``-v``: more):

* before the run: the active terms, one line of steps and sizes, warnings (on stderr);
* during the run: thermo rows (fesed.runs.thermo; ``--thermo N``), the progress bar on stderr (a terminal);
* at the end: the headline results (fesed.output.summary.format_summary, and the fluid and coupled
  formatters): for a sheet flow the transport peak and its phase, the net rate once a whole period after
  spin-up is done, and the path of ``report.md``, which the run writes itself (fesed.sheetflow.report);
  ``-v`` adds the wall-time shares of the phases.

PETSc options after the scene (``-fesed_pressure_ksp_type cg``, ``-ksp_monitor``) go into PETSc's options
database for the run (fesed.runs.petsc_options); ``PETSC_OPTIONS`` works too.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from fesed import parallel
from fesed.runs.checkpoint import (DEFAULT_KEEP, CheckpointError, check_restart, checkpoint_folders, find_restart,
                                   preserve_previous_outputs)
from fesed.runs.control import RunIOError
from fesed.runs.dispatch import RunFailed, check_outside_policy, run_scene, summary_text
from fesed.runs.lock import OutputDirError, lock_folder
from fesed.runs.out_dir import check_name_lengths, check_writable, claim_out_dir
from fesed.plugins import record_plugins
from fesed.runs.petsc_options import format_options, petsc_options
from fesed.runs.plan import plan_run, run_step
from fesed.runs.thermo import AUTO
from fesed.scene.active_terms import active_terms, format_active_terms
from fesed.scene.schema import Interval, SceneError, out_of_range
from fesed.scene.tables import load_scene

EXIT_OK, EXIT_INVALID, EXIT_BLOW_UP, EXIT_IO_ERROR, EXIT_INTERRUPTED = 0, 2, 3, 4, 130
DEFAULT_SCENE = "sheetflow-mini"  # also the default of ./run
QUIET, NORMAL, VERBOSE = -1, 0, 1


def _say(args: argparse.Namespace, text: str, level: int = NORMAL, err: bool = False) -> None:
    """Print ``text`` (stdout, or stderr with ``err``) when the command's verbosity (``-q``: QUIET, ``-v``:
    VERBOSE) is at least ``level``."""
    if getattr(args, "verbosity", NORMAL) >= level:
        print(text, file=sys.stderr if err else sys.stdout, flush=True)


def _run_options(args: argparse.Namespace) -> dict:
    """The keyword arguments of the run functions that come from the command line."""
    return {"progress": not args.no_progress and args.verbosity > QUIET, **args.ck}


def _thermo_options(args: argparse.Namespace) -> dict:
    """``thermo_every`` (``--thermo N``; without it every 10 % of the run) and ``thermo_echo`` (rows on
    stdout unless ``-q``) of the DEM and coupled runs."""
    return {"thermo_every": AUTO if args.thermo is None else args.thermo, "thermo_echo": args.verbosity > QUIET}


def print_error(message: object) -> int:
    print(f"fesed: error: {message}", file=sys.stderr)
    return EXIT_INVALID


def checkpoint_interval(text: str | None, scene) -> float | None:
    """``--checkpoint-every`` as seconds of simulated time (None: no checkpoints); SceneError if it is not a
    finite number of at least one time step."""
    if text is None:
        return None
    try:
        every = float(text)
    except ValueError:
        raise SceneError(f"--checkpoint-every = {text!r} is not a number: give the interval in simulated "
                         f"seconds (units: s), e.g. --checkpoint-every 0.01") from None
    dt = run_step(plan_run(scene))
    if not math.isfinite(every) or every < dt * (1 - 1e-9):
        raise SceneError(out_of_range("--checkpoint-every", every, Interval(dt), "s",
                                      "at least one time step of the run"))
    return every


def checkpoint_keep(text: str | None, every: float | None, default: int = DEFAULT_KEEP) -> int:
    """``--checkpoint-keep`` as the number of newest checkpoints a run keeps (``default`` if not given);
    SceneError if it is not an integer of at least 1, or given without checkpoints."""
    if text is None:
        return default
    try:
        keep = int(text.strip())
    except ValueError:
        raise SceneError(f"--checkpoint-keep = {text!r} is not an integer: give how many of the newest "
                         f"checkpoints to keep, in the allowed range [1, inf), e.g. --checkpoint-keep 3") \
            from None
    if keep < 1:
        raise SceneError(out_of_range("--checkpoint-keep", keep, Interval(1), None,
                                      "the number of newest checkpoints kept (at least the newest)"))
    if every is None:
        raise SceneError(f"--checkpoint-keep = {keep} without --checkpoint-every: no checkpoints are "
                         f"written; add --checkpoint-every T")
    return keep


def _prepare_restart(args: argparse.Namespace):
    """(scene, folder, checkpoint, interval, keep, skipped, folders) of ``--restart DIR``, everything checked
    before anything is written; SceneError / CheckpointError / OutputDirError naming the problem. The
    checkpoint is the newest intact one; ``skipped`` names the newer corrupt ones (the caller reports them
    once the folder is locked); ``folders``: the checkpoint folders as listed then."""
    if not args.restart.strip():
        raise CheckpointError(f"--restart = {args.restart!r}: an empty folder name; give the run folder")
    check_name_lengths(args.restart, "--restart")
    run_dir = Path(args.restart)
    if args.scene is not None:
        raise SceneError(f"SCENE = {args.scene!r} with --restart {run_dir}: give one of them (a restart "
                         f"reads {run_dir / 'scene.toml'})")
    if args.out is not None:
        raise SceneError(f"--out = {args.out!r} with --restart {run_dir}: a restart continues in its own "
                         f"folder; leave --out out")
    if not run_dir.is_dir():
        raise CheckpointError(f"--restart = {str(run_dir)!r}: no such folder")
    restart, skipped = find_restart(run_dir)
    scene = load_scene(run_dir / "scene.toml", args.overrides)
    text = args.checkpoint_every
    if text is None:  # go on at the checkpointed run's interval
        text = repr(restart.meta["checkpoint_every"])
    every = checkpoint_interval(text, scene)
    keep = checkpoint_keep(args.checkpoint_keep, every,
                           int(restart.meta.get("checkpoint_keep", DEFAULT_KEEP)))
    comm = parallel.world()
    errs = check_restart(restart, scene, ranks=1 if comm is None else comm.Get_size())
    if errs:
        raise SceneError(errs, f"--restart {run_dir}")
    check_writable(run_dir)
    return scene, run_dir, restart, every, keep, skipped, checkpoint_folders(run_dir)


def cmd_run(args: argparse.Namespace) -> int:
    """Validate, claim and lock the output folder (or read the checkpoint to restart from and lock its
    folder), then run and summarise; the lock is held until the run has ended."""
    restart, held = None, {}  # held["lock"]: this run's FolderLock (rank 0's under mpirun)
    comm = parallel.world()
    try:
        if args.restart is not None:
            prepared = _lock_restart(args, _prepare_restart(args), held)
            scene, out_dir, restart, every, keep, skipped = prepared
            check_outside_policy(scene)
            if skipped:
                _say(args, f"fesed: warning: skipped corrupt checkpoint(s): {'; '.join(skipped)}; restarting "
                     f"from the newest intact one, {restart.path} (t = {restart.meta['time']:.6g} s)", err=True)
        else:
            scene = load_scene(DEFAULT_SCENE if args.scene is None else args.scene, args.overrides)
            every = checkpoint_interval(args.checkpoint_every, scene)
            keep = checkpoint_keep(args.checkpoint_keep, every)
            check_outside_policy(scene)

            def claim():
                path, held["lock"] = claim_out_dir(scene.name, args.out, args.overwrite)
                return path

            # under mpirun rank 0 claims (runs/<name>-k must be the same folder on every rank)
            out_dir = parallel.on_root(comm, claim)
    except (SceneError, OutputDirError, CheckpointError) as e:
        if "lock" in held:
            held.pop("lock").release()
        return print_error(e)
    try:
        return _run_locked(scene, out_dir, restart, every, keep, args)
    finally:
        if "lock" in held:
            held["lock"].release()


def _lock_restart(args: argparse.Namespace, prepared: tuple, held: dict) -> tuple:
    """Lock the folder of a checked ``--restart`` (rank 0, into ``held["lock"]``) and return ``prepared``,
    checked again if another run wrote a newer checkpoint there before the lock was taken."""
    comm = parallel.world()
    seen = prepared[-1]  # the checkpoint folders as _prepare_restart listed them

    def take():
        held["lock"] = lock_folder(prepared[1])
        return checkpoint_folders(prepared[1]) != seen

    if not parallel.on_root(comm, take):
        return prepared[:-1]
    try:
        return _prepare_restart(args)[:-1]
    except Exception:
        if "lock" in held:
            held.pop("lock").release()
        raise


def _run_locked(scene, out_dir: Path, restart, every, keep, args: argparse.Namespace) -> int:
    """Run ``scene`` into the claimed (locked) ``out_dir``; the exit status."""
    args.ck = {"checkpoint_every": every, "checkpoint_keep": keep, "restart": restart}
    _say(args, "fesed: " + format_active_terms(active_terms(scene)))
    petsc = getattr(args, "petsc", {})
    if petsc:
        _say(args, f"fesed: PETSc options: {format_options(petsc)}", VERBOSE)
    comm = parallel.world()
    if getattr(args, "plugin", None):  # for --restart (fesed.plugins)
        parallel.on_root(comm, record_plugins, out_dir, args.plugin)
    # (under mpirun: DEM-only scenes: slab-decomposed DEM; fluid-only scenes: DOLFINx's mesh; coupled 1DV
    # column: the column on every rank, the DEM in slabs; coupled channel: mesh and DEM in the same x slabs)
    if restart is not None:
        kept = parallel.on_root(comm, preserve_previous_outputs, out_dir,
                                len(restart.meta.get("restarts", [])) + 1)
        _say(args, f"fesed: restarting {scene.name} from {restart.path} (t = {restart.meta['time']:.6g} s, "
             f"step {restart.meta['step']})" + (f"; previous {', '.join(kept)} kept" if kept else ""))
    try:
        with petsc_options(petsc):  # (before any solver is built; taken out again at the end)
            summary = run_scene(scene, out_dir, **_run_options(args), **_thermo_options(args),
                                say=lambda text: _say(args, text),
                                warn=lambda text: _say(args, f"fesed: warning: {text}", err=True))
    except OutputDirError as e:
        return print_error(e)
    except (RunFailed, RunIOError) as e:  # RunIOError: an output could not be written mid-run; summary.json
        print(f"fesed: error: {e}", file=sys.stderr)  # says so where it could
        return EXIT_BLOW_UP if isinstance(e, RunFailed) else EXIT_IO_ERROR
    return _exit_status(summary, summary_text(summary, verbose=args.verbosity >= VERBOSE), args)


def _exit_status(summary: dict, text: str, args: argparse.Namespace | None = None) -> int:
    """Print a finished run's summary ``text``; exit 3 on a blow-up, a solver failure or grains outside
    under the policy "error" (its message on stderr), 130 when interrupted, else 0; a warning line when
    grains left the domain and were reflected, frozen or removed."""
    from fesed.runs.outside import STOPPED

    print(text)
    failure = summary.get("blow_up") or summary.get("failure")
    if summary["status"] in ("blow-up", "solver-failure"):
        print(f"fesed: error: {failure['message']}", file=sys.stderr)
        return EXIT_BLOW_UP
    outside = summary.get("outside") or {}
    if summary["status"] == STOPPED:
        print(f"fesed: error: {outside['message']}", file=sys.stderr)
        return EXIT_BLOW_UP
    if outside.get("count") and getattr(args, "verbosity", NORMAL) > QUIET:
        print(f"fesed: warning: {outside['message']}; status {summary['status']}", file=sys.stderr)
    ck = summary.get("checkpoints") or {}
    if summary["status"] == "interrupted" and ck.get("last"):
        print(f"fesed: interrupted at t = {summary['time_reached']:.6g} s; checkpoint {ck['last']}; continue "
              f"with: {ck['restart_command']}", file=sys.stderr)
    return EXIT_INTERRUPTED if summary["status"] == "interrupted" else EXIT_OK


__all__ = ["DEFAULT_SCENE", "EXIT_BLOW_UP", "EXIT_INTERRUPTED", "EXIT_INVALID", "EXIT_IO_ERROR", "EXIT_OK",
           "checkpoint_interval", "checkpoint_keep", "cmd_run", "print_error"]
