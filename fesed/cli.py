"""The ``fesed`` command: run, check and list scenes.

    fesed run [SCENE] [--out DIR] [--overwrite] [--set key=value ...] [--checkpoint-every T]
              [--checkpoint-keep N] [--thermo N] [-q | -v] [--plugin FILE ...] [PETSc options ...]
    fesed run --restart DIR [--set run.t_end=...] [--checkpoint-every T] [--checkpoint-keep N]
    fesed check SCENE [--set key=value ...] [--plugin FILE ...]
    fesed scenes
    fesed schema
    fesed report RUN_DIR

SCENE is a built-in scene name (see ``fesed scenes``) or a path to a .toml file. DEM-only scenes run in
:mod:`fesed.runs.dem_only`, fluid-only scenes (a ``[fluid]`` table, no particles) in :mod:`fesed.runs.fluid_only`,
coupled scenes (both) in :mod:`fesed.runs.coupled`; the ``run`` command itself is :mod:`fesed.runs.command`.
PETSc options after the scene (``fesed run stokes-layer -fesed_pressure_ksp_type cg -ksp_monitor``) go into
PETSc's options database for the run (:mod:`fesed.runs.petsc_options`); so does ``PETSC_OPTIONS``.
``--thermo N``: a thermo row (step, t, kinetic energy, max overlap / d, contacts; q for a sheet flow) every
N steps on stdout and in OUT/thermo.csv (:mod:`fesed.runs.thermo`; default every 10 % of the run, 0: none).
``-q``: only errors and the headline results; ``-v``: also the PETSc options and the phases' time shares.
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
import os
import sys

from fesed import __version__, parallel
from fesed.plugins import PluginError, load_plugin, recorded_plugins
from fesed.output.summary import format_check
from fesed.runs.command import (DEFAULT_SCENE, EXIT_INTERRUPTED, EXIT_INVALID, EXIT_OK, QUIET, VERBOSE, NORMAL,
                                checkpoint_interval, cmd_run, print_error)
from fesed.runs.checkpoint import DEFAULT_KEEP
from fesed.runs.control import abort_all
from fesed.runs.petsc_options import split_petsc_args
from fesed.runs.plan import fluid_part
from fesed.scene.dem_derived import derive
from fesed.scene.fluid_derived import derive_fluid
from fesed.scene.schema import SceneError, choices_text, conditional_text, default_text, is_table_array, type_text
from fesed.scene.sources import builtin_scenes, read_raw
from fesed.scene.tables import load_scene, schema_fields

__all__ = ["DEFAULT_SCENE", "build_parser", "checkpoint_interval", "main", "parse_args"]


def cmd_check(args: argparse.Namespace) -> int:
    """Validate only; print the resolved essentials."""
    try:
        scene = load_scene(args.scene, args.overrides)
    except SceneError as e:
        return print_error(e)
    if scene.particles is not None:
        print(format_check(scene, derive(scene)))
    if scene.fluid is not None:
        from fesed.runs.fluid_only import format_fluid_check

        print(format_fluid_check(scene, derive_fluid(scene)))
    if scene.kind == "coupled":
        c = scene.coupling
        n = round(fluid_part(scene.fluid).dt / scene.dem.dt)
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
        return print_error(e)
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
        "run", help="run a scene", description="Run a scene; snapshots and summary.json go to --out.",
        epilog="PETSc options may follow the scene, e.g. `fesed run stokes-layer -fesed_pressure_ksp_type cg "
        "-ksp_monitor`: they go into PETSc's options database for the run; each sub-solve reads those of its "
        "prefix fesed_<sub-solve>_ (fesed_momentum_, fesed_pressure_, fesed_column_momentum_, ...). The "
        "environment variable PETSC_OPTIONS works too; options on the command line win.",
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
    loud = run.add_mutually_exclusive_group()
    loud.add_argument("-q", "--quiet", dest="verbosity", action="store_const", const=QUIET, default=NORMAL,
                      help="print only errors and the headline results (no start lines, warnings, thermo "
                      "rows or progress bar)")
    loud.add_argument("-v", "--verbose", dest="verbosity", action="store_const", const=VERBOSE,
                      help="print more: the PETSc options given, the wall-time shares of the phases")
    run.add_argument(
        "--thermo", metavar="N", type=_thermo_every, default=None,
        help="a thermo row every N steps (DEM steps in DEM runs, coupling steps in coupled runs) on stdout "
        "and in OUT/thermo.csv: step, t, kinetic energy, max overlap / d, contacts (and q for a sheet flow); "
        "default every 10 %% of the run; 0: none",
    )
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
    run.add_argument(
        "--plugin", metavar="FILE", action="append", default=[],
        help="a Python file (or importable module) loaded before the scene is read, which registers drag "
        "laws, grain forces, momentum terms or closures that the scene names (fesed.plugins); repeatable",
    )
    run.set_defaults(func=cmd_run)

    check = sub.add_parser("check", help="validate a scene and print its resolved essentials")
    check.add_argument("scene", help="built-in name or .toml path")
    check.add_argument("--set", **overrides)
    check.add_argument("--plugin", metavar="FILE", action="append", default=[],
                       help="a Python file (or module) loaded before the scene is read (as for run)")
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


def _thermo_every(text: str) -> int:
    """``--thermo N`` as an integer >= 0 (argparse type)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--thermo = {text!r} is not an integer: give the rows' interval in "
                                         f"steps, in the allowed range [0, inf) (0: no thermo)") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"--thermo = {n} is outside the allowed range [0, inf) (steps "
                                         f"between thermo rows; 0: none)")
    return n


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The parsed command line; for ``run``, the PETSc options after the scene in ``args.petsc`` (name ->
    value or None, fesed.runs.petsc_options)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    petsc = {}
    if argv and argv[0] == "run":
        rest, petsc = split_petsc_args(argv[1:])
        argv = ["run", *rest]
    args = build_parser().parse_args(argv)
    args.petsc = petsc
    return args


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``fesed`` command; returns the exit status."""
    args = parse_args(argv)
    with parallel.serial_mpi_defaults():
        return _main(args)


def _main(args: argparse.Namespace) -> int:
    comm = _mpi_setup()
    try:
        specs = list(getattr(args, "plugin", None) or ())
        if not specs and getattr(args, "restart", None):  # the restarted run's own plugins
            specs = recorded_plugins(args.restart)
        for spec in specs:  # before the scene is read: its names validate
            try:
                load_plugin(spec)
            except PluginError as e:
                print(f"fesed: error: {e}", file=sys.stderr)
                return EXIT_INVALID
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
