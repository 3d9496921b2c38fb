"""The ``fesed`` command: run, check and list scenes.

    fesed run [SCENE] [--out DIR] [--overwrite] [--set key=value ...] [--checkpoint-every T]
              [--checkpoint-keep N]
    fesed run --restart DIR [--set run.t_end=...] [--checkpoint-every T] [--checkpoint-keep N]
    fesed check SCENE [--set key=value ...]
    fesed scenes
    fesed schema
    fesed report RUN_DIR

SCENE is a built-in scene name (see ``fesed scenes``) or a path to a .toml file. DEM-only scenes run in
:mod:`fesed.runs.dem_only`, fluid-only scenes (a ``[fluid]`` table, no particles) in :mod:`fesed.runs.fluid_only`,
coupled scenes (both) in :mod:`fesed.runs.coupled`.
Exit status: 0 success (also when grains left the domain and ``coupling.outside`` / ``dem.outside``
reflected, froze or removed them: status "grains-reflected" / "grains-frozen" / "grains-removed", a
warning line names them), 2 invalid scene, arguments or output folder, or a folder another run is using
(nothing written), 3 numerical blow-up, fluid solver failure, or grains that left the domain under the
policy "error" (status "grains-outside"), 4 an output file could not be written mid-run (named; the last
complete state checkpointed where possible), 130 interrupted (Ctrl-C, SIGTERM, SIGUSR1).

One run per folder: a run holds the lock ``OUT/.fesed.lock`` (fesed.runs.lock) from before it writes
anything until its summary is written, restarts included.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import tempfile
from pathlib import Path

from fesed import __version__
from fesed.scene.active_terms import active_terms, format_active_terms
from fesed.runs.checkpoint import (DEFAULT_KEEP, CheckpointError, check_restart, checkpoint_folders, find_restart,
                              preserve_previous_outputs)
from fesed.runs.dem_only import OutputDirError
from fesed.runs.dispatch import RunFailed, check_outside_policy, run_scene, summary_text
from fesed.scene.sources import builtin_scenes, read_raw
from fesed.scene.tables import load_scene, schema_fields
from fesed.scene.fluid_config import fluid_dt, fluid_config
from fesed.scene.dem_derived import derive
from fesed.scene.fluid_derived import derive_fluid
from fesed.scene.schema import (Interval, SceneError, choices_text, conditional_text, default_text, is_table_array,
                          out_of_range, type_text)
from fesed import parallel
from fesed.runs.control import RunIOError, abort_all
from fesed.runs.lock import FolderBusyError, FolderLock, folder_entries, lock_folder
from fesed.output.summary import format_check

EXIT_OK, EXIT_INVALID, EXIT_BLOW_UP, EXIT_IO_ERROR, EXIT_INTERRUPTED = 0, 2, 3, 4, 130
DEFAULT_SCENE = "sheetflow-mini"  # also the default of ./run


def _non_empty(path: Path) -> bool:
    return path.is_dir() and bool(folder_entries(path))  # (a run's lock file alone is not content)


def choose_out_dir(
    scene_name: str, out: str | None, overwrite: bool = False, runs: Path = Path("runs")
) -> Path:
    """The output folder for a run, checked but not created.

    ``out`` given: used as is; an existing non-empty folder is an error unless ``overwrite``. Otherwise
    ``runs/<scene_name>``, or ``runs/<scene_name>-2``, ``-3``, ... if that exists and is not empty.
    """
    if out is not None:
        if not out.strip():
            raise OutputDirError(f"--out = {out!r}: an empty folder name; give a folder, or leave --out out "
                                 f"for runs/<scene name>")
        _check_name_lengths(out)
        path = Path(out)
        if path.exists() and not path.is_dir():
            raise OutputDirError(f"output folder {path} exists and is not a folder")
        if _non_empty(path) and not overwrite:
            raise OutputDirError(
                f"output folder {path} is not empty; choose another --out or add --overwrite "
                f"(files of the same name are then replaced; nothing is deleted)"
            )
    else:
        path, k = runs / scene_name, 1
        while path.exists() and (not path.is_dir() or _non_empty(path)):  # an empty folder is reused
            k += 1
            path = runs / f"{scene_name}-{k}"
    _check_writable(path)
    return path


def _check_name_lengths(out: str, option: str = "--out") -> None:
    """Each component of ``out`` within the file system's name length (NAME_MAX, 255 bytes on Linux)."""
    for part in Path(out).parts:
        size = len(os.fsencode(part))
        if size > 255:
            raise OutputDirError(f"{option} = {out[:40]!r}...: the component {part[:20]!r}... is {size} "
                                 "bytes "
                                 f"long, outside the allowed range [1, 255] bytes of a file name")


def _check_writable(path: Path) -> None:
    """Fail early, naming ``path``, if it (or the folder it will be created in) cannot be written."""
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise OutputDirError(f"output folder {path} cannot be created: {existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputDirError(f"output folder {path} is not writable ({existing} does not allow writing)")
    try:  # permissions aside (root, read-only mounts, /sys): try it, with a file that vanishes at once
        tempfile.TemporaryFile(dir=existing).close()
    except OSError as e:
        raise OutputDirError(f"output folder {path} is not writable ({existing}: {e.strerror or e})") \
            from None


def claim_out_dir(
    scene_name: str, out: str | None, overwrite: bool = False, runs: Path = Path("runs")
) -> tuple[Path, FolderLock]:
    """The output folder of a new run (as :func:`choose_out_dir`), created and locked (fesed.runs.lock):
    (folder, lock). ``out`` given: FolderBusyError if another run holds it, OutputDirError if it is not
    empty (checked again under the lock); a folder made here is removed again on failure. Default name:
    ``runs/<scene_name>``, ``-2``, ``-3``, ... skipping folders that are not empty or that another run has
    claimed (locked), so that runs started at the same instant get different folders."""
    if out is not None:
        path = choose_out_dir(scene_name, out, overwrite, runs)
        return path, _claim(path, overwrite)
    k = 1
    while True:
        path = runs / (scene_name if k == 1 else f"{scene_name}-{k}")
        k += 1
        if path.exists() and (not path.is_dir() or _non_empty(path)):
            continue
        _check_writable(path)
        try:
            return path, _claim(path, False)
        except FolderBusyError:
            continue
        except OutputDirError:
            if _non_empty(path):  # another run claimed it and has written into it
                continue
            raise


def _claim(path: Path, overwrite: bool) -> FolderLock:
    """Create ``path`` if needed and lock it; unless ``overwrite`` it must be empty under the lock (a run
    that held it may have written into it). On failure a folder made here is removed again."""
    made = _make_folder(path)
    try:
        lock = lock_folder(path)
    except OutputDirError:
        _remove_made(path, made)
        raise
    if not overwrite and _non_empty(path):
        lock.release()
        raise OutputDirError(f"output folder {path} is not empty; choose another --out or add --overwrite "
                             f"(files of the same name are then replaced; nothing is deleted)")
    return lock


def _make_folder(path: Path) -> Path | None:
    """Create ``path`` with its parents; the topmost folder created (None if it existed)."""
    top = None
    for p in reversed([path, *path.parents]):
        if not p.exists():
            top = p
            break
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputDirError(f"output folder {path} cannot be created: {e.strerror or e}") from None
    return top


def _remove_made(path: Path, top: Path | None) -> None:
    """Remove the empty folders from ``path`` up to ``top`` made by :func:`_make_folder`."""
    if top is None:
        return
    for p in [path, *path.parents]:
        try:
            p.rmdir()
        except OSError:
            return
        if p == top:
            return


def _error(message: object) -> int:
    print(f"fesed: error: {message}", file=sys.stderr)
    return EXIT_INVALID


def _run_dt(scene) -> float:
    """The step a run counts (and checkpoints) in: the DEM's, or the fluid's in fluid and coupled runs [s]."""
    return scene.dem.dt if scene.kind == "dem" else fluid_dt(fluid_config(scene.fluid))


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
    dt = _run_dt(scene)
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
    _check_name_lengths(args.restart, "--restart")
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
    _check_writable(run_dir)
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
                print(f"fesed: warning: skipped corrupt checkpoint(s): {'; '.join(skipped)}; restarting from "
                      f"the newest intact one, {restart.path} (t = {restart.meta['time']:.6g} s)",
                      file=sys.stderr)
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
        return _error(e)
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
    print("fesed: " + format_active_terms(active_terms(scene)), flush=True)
    comm = parallel.world()
    # (under mpirun: DEM-only scenes: slab-decomposed DEM; fluid-only scenes: DOLFINx's mesh; coupled 1DV
    # column: the column on every rank, the DEM in slabs; coupled channel: mesh and DEM in the same x slabs)
    if restart is not None:
        kept = parallel.on_root(comm, preserve_previous_outputs, out_dir,
                                len(restart.meta.get("restarts", [])) + 1)
        print(f"fesed: restarting {scene.name} from {restart.path} (t = {restart.meta['time']:.6g} s, step "
              f"{restart.meta['step']})" + (f"; previous {', '.join(kept)} kept" if kept else ""), flush=True)
    try:
        summary = run_scene(scene, out_dir, progress=not args.no_progress, say=_say, warn=_warn, **args.ck)
    except OutputDirError as e:
        return _error(e)
    except (RunFailed, RunIOError) as e:  # RunIOError: an output could not be written mid-run; summary.json
        print(f"fesed: error: {e}", file=sys.stderr)  # says so where it could
        return EXIT_BLOW_UP if isinstance(e, RunFailed) else EXIT_IO_ERROR
    return _exit_status(summary, summary_text(summary))


def _say(text: str) -> None:
    print(text, flush=True)


def _warn(text: str) -> None:
    print(f"fesed: warning: {text}", file=sys.stderr)


def _exit_status(summary: dict, text: str) -> int:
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
    if outside.get("count"):
        print(f"fesed: warning: {outside['message']}; status {summary['status']}", file=sys.stderr)
    ck = summary.get("checkpoints") or {}
    if summary["status"] == "interrupted" and ck.get("last"):
        print(f"fesed: interrupted at t = {summary['time_reached']:.6g} s; checkpoint {ck['last']}; continue "
              f"with: {ck['restart_command']}", file=sys.stderr)
    return EXIT_INTERRUPTED if summary["status"] == "interrupted" else EXIT_OK


def cmd_check(args: argparse.Namespace) -> int:
    """Validate only; print the resolved essentials."""
    try:
        scene = load_scene(args.scene, args.overrides)
    except SceneError as e:
        return _error(e)
    if scene.particles is not None:
        print(format_check(scene, derive(scene)))
    if scene.fluid is not None:
        from fesed.runs.fluid_only import format_fluid_check

        print(format_fluid_check(scene, derive_fluid(scene)))
    if scene.kind == "coupled":
        c = scene.coupling
        n = round(fluid_dt(fluid_config(scene.fluid)) / scene.dem.dt)
        print(
            f"coupling: drag {c.drag}, lift {c.lift}, pressure gradient {c.pressure_gradient}, buoyancy "
            f"{c.buoyancy}, added mass {c.added_mass}; {n} DEM sub-steps per fluid step; averaging "
            f"bandwidth {c.bandwidth:.4g} m in {c.averaging_steps} steps, eps_s cap {c.eps_s_cap}; inflow "
            f"{c.inflow:.4g} m/s"
        )
    return EXIT_OK


def cmd_scenes(args: argparse.Namespace) -> int:
    """List the built-in scenes with their one-line descriptions."""
    names = builtin_scenes()
    width = max(map(len, names), default=0)
    for name in names:
        raw, _ = read_raw(name)
        print(f"{name:<{width}}  {raw.get('description', '')}")
    return EXIT_OK


def cmd_schema(args: argparse.Namespace) -> int:
    """Print every scene key with its type, units, allowed range, default and meaning."""
    for path, f, tp in schema_fields():
        md, shown = f.metadata, path.replace("[0]", "[]")
        if dataclasses.is_dataclass(tp) or is_table_array(tp):
            brackets = ("[[", "]]") if is_table_array(tp) else ("[", "]")
            cond = conditional_text(f)
            print(f"{brackets[0]}{shown}{brackets[1]}  {md['doc']}" + (f" ({cond})" if cond else ""))
            continue
        units = f" [{md['units']}]" if md.get("units") else ""
        allowed = f" in {md['range']}" if md.get("range") else ""
        allowed += f", one of {choices_text(md['choices'])}" if md.get("choices") else ""
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        default = "required" if required else f"default {default_text(f)}"
        print(f"  {shown}{units}: {type_text(tp)}{allowed}, {default}; {md['doc']}")
    return EXIT_OK


def cmd_report(args: argparse.Namespace) -> int:
    """Write RUN_DIR/report.md, the sheet-flow validation report (fesed.sheetflow.report); exit 2 without outputs."""
    from fesed.sheetflow.report import ReportError, write_report

    try:
        path = write_report(args.run_dir)
    except ReportError as e:
        return _error(e)
    print(f"fesed: report written to {path}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fesed", description="CFD-DEM sediment transport: run and check scenes."
    )
    parser.add_argument("--version", action="version", version=f"fesed {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    overrides = {
        "action": "append",
        "dest": "overrides",
        "default": [],
        "metavar": "KEY=VALUE",
        "help": "override a scene key, e.g. --set run.t_end=0.01 (value is a TOML literal; repeatable)",
    }

    run = sub.add_parser(
        "run", help="run a scene", description="Run a scene; snapshots and summary.json go to --out."
    )
    run.add_argument(
        "scene",
        nargs="?",
        default=None,
        help=f"built-in name or .toml path (default {DEFAULT_SCENE})",
    )
    run.add_argument(
        "--out", help="output folder (default runs/<scene name>, or -2, -3, ... if that is not empty)"
    )
    run.add_argument(
        "--overwrite", action="store_true", help="allow a non-empty --out (same-named files are replaced)"
    )
    run.add_argument("--set", **overrides)
    run.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    run.add_argument(
        "--checkpoint-every", metavar="T", default=None,
        help="write a checkpoint (the complete state, atomically) every T seconds of simulated time, at the "
        "end and on Ctrl-C, into OUT/checkpoints/ (DEM, fluid and coupled runs, serial or under mpirun)",
    )
    run.add_argument(
        "--checkpoint-keep", metavar="N", default=None,
        help=f"keep the newest N checkpoints (integer >= 1, default {DEFAULT_KEEP}; a restart falls back to "
        "the newest intact one; on --restart the checkpointed run's N)",
    )
    run.add_argument(
        "--restart", metavar="DIR", default=None,
        help="continue the run in DIR from its newest intact checkpoint (checksums verified; scene from "
        "DIR/scene.toml; --set may change "
        "run.t_end, the time steps and output switches, not the physics)",
    )
    run.set_defaults(func=cmd_run)

    check = sub.add_parser("check", help="validate a scene and print its resolved essentials")
    check.add_argument("scene", help="built-in name or .toml path")
    check.add_argument("--set", **overrides)
    check.set_defaults(func=cmd_check)

    sub.add_parser("scenes", help="list the built-in scenes").set_defaults(func=cmd_scenes)
    sub.add_parser("schema", help="list every scene key with units and allowed range").set_defaults(
        func=cmd_schema
    )
    report = sub.add_parser(
        "report", help="write RUN_DIR/report.md: a sheet-flow run against the paper",
        description="Write RUN_DIR/report.md from a sheet-flow run's saved files: figures 2-9 and a table "
        "against the paper (net transport rate, transport peak and trough, PDF peaks, coordination number).",
    )
    report.add_argument("run_dir", metavar="RUN_DIR", help="output folder of a sheet-flow run")
    report.set_defaults(func=cmd_report)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``fesed`` command; returns the exit status."""
    args = build_parser().parse_args(argv)
    with parallel.serial_mpi_defaults():
        return _main(args)


def _main(args: argparse.Namespace) -> int:
    comm = _mpi_setup()
    try:
        return args.func(args)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `fesed schema | head`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except Exception:
        if comm is None:
            raise
        # one rank failed: the others may wait in a collective forever; stop them all
        abort_all(comm, sys.exc_info()[1])
        raise


def _mpi_setup():
    """Under mpirun with several ranks: COMM_WORLD, with the output (and warnings) of ranks > 0 silenced
    (rank 0 prints; a failing rank still prints its traceback); None otherwise."""
    comm = parallel.world()
    if comm is not None and comm.Get_rank() > 0:
        import warnings

        sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 - for the life of the process
        warnings.simplefilter("ignore")
    return comm


if __name__ == "__main__":
    sys.exit(main())
