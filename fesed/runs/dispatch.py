"""Run any scene: the one place that sends a resolved scene to its run loop by kind.

DEM-only scenes run in :mod:`fesed.runs.dem_only`, fluid-only scenes (a ``[fluid]`` table, no particles)
in :mod:`fesed.runs.fluid_only`, coupled scenes (both) in :mod:`fesed.runs.coupled`. The ``fesed run``
command (fesed.cli) and the Python API (:func:`fesed.run`) both call :func:`run_scene`, so a scene gives
the same summary.json either way.

The caller owns the output folder (claimed and locked, fesed.runs.lock); :func:`run_scene` only runs.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from fesed import parallel
from fesed.runs.checkpoint import DEFAULT_KEEP
from fesed.runs.control import RunIOError
from fesed.runs.dem_only import run_dem_scene
from fesed.runs.lock import OutputDirError
from fesed.runs.plan import plan_run
from fesed.scene.dem_derived import derive
from fesed.scene.fluid_derived import derive_fluid
from fesed.scene.schema import SceneError

Say = Callable[[str], None]


class RunFailed(RuntimeError):
    """A coupled run stopped on an exception of the fluid solver or the coupling (not a blow-up the run
    caught itself); its summary.json records the failure. The message names the exception and, where the
    summary gives one, how to go on with a smaller step; ``__cause__`` is the original exception."""


def check_outside_policy(scene) -> None:
    """SceneError if the scene's outside policy (fesed.runs.outside) cannot run on this many MPI ranks."""
    from fesed.runs.outside import mpi_problem

    comm = parallel.world()
    ranks = 1 if comm is None else comm.Get_size()
    if scene.kind == "coupled":
        problem = mpi_problem(scene.coupling.outside, "coupling.outside", ranks)
    elif scene.kind == "dem":
        problem = mpi_problem(scene.dem.outside, "dem.outside", ranks)
    else:
        problem = None
    if problem:
        raise SceneError(problem)


def run_scene(scene, out_dir: Path, *, progress: bool = True, checkpoint_every: float | None = None,
              checkpoint_keep: int = DEFAULT_KEEP, restart=None, say: Say | None = None,
              warn: Say | None = None, thermo_every=None, thermo_echo: bool = False) -> dict:
    """Run the resolved ``scene`` into the claimed folder ``out_dir``; its summary (as in summary.json).

    ``say``: receives the start line (particles, steps, dt, output folder); ``warn``: each warning of the
    scene's derived values (e.g. a DEM step above t_c/50); both ignored when None. ``checkpoint_every``
    [s of simulated time], ``checkpoint_keep`` and ``restart`` (a checked checkpoint,
    fesed.runs.checkpoint) as for ``fesed run``. ``thermo_every``: thermo rows every N run steps of a DEM
    or coupled run (fesed.runs.thermo; None: none, "auto": every 10 % of the run), echoed on stdout with
    ``thermo_echo``. Raises OutputDirError (folder not writable), RunIOError (an output failed mid-run)
    and, for coupled scenes, RunFailed on any other exception of the run. A blow-up or solver failure the
    run caught is not raised: the summary's ``status`` says so."""
    say = say or (lambda text: None)
    warn = warn or (lambda text: None)
    ck = {"checkpoint_every": checkpoint_every, "checkpoint_keep": checkpoint_keep, "restart": restart}
    thermo = {"thermo_every": thermo_every, "thermo_echo": thermo_echo}
    if scene.kind == "fluid":
        return _run_fluid(scene, out_dir, progress, ck, say, warn)
    if scene.kind == "coupled":
        return _run_coupled(scene, out_dir, progress, ck, thermo, say, warn)
    return _run_dem(scene, out_dir, progress, ck, thermo, say, warn)


def summary_text(summary: dict, verbose: bool = False) -> str:
    """The closing lines of a run (its kind's format_*_summary; ``verbose`` adds the phase shares)."""
    if summary["kind"] == "fluid":
        from fesed.runs.fluid_only import format_fluid_summary

        return format_fluid_summary(summary)
    if summary["kind"] == "coupled":
        from fesed.runs.coupled import format_coupled_summary

        return format_coupled_summary(summary, verbose=verbose)
    from fesed.output.summary import format_summary

    return format_summary(summary, verbose=verbose)


def _run_dem(scene, out_dir: Path, progress: bool, ck: dict, thermo: dict, say: Say, warn: Say) -> dict:
    derived = derive(scene)
    for warning in derived.warnings:
        warn(warning)
    say(f"fesed: {scene.name}: {derived.n_particles} particles, {derived.nsteps} steps of "
        f"dt = {scene.dem.dt:.4g} s = t_c/{1 / derived.dt_over_tc:.1f}, output in {out_dir}")
    return run_dem_scene(scene, out_dir, plan=plan_run(scene), progress=progress, **ck, **thermo)


def _run_fluid(scene, out_dir: Path, progress: bool, ck: dict, say: Say, warn: Say) -> dict:
    from fesed.runs.fluid_only import format_fluid_start, run_fluid_scene

    derived = derive_fluid(scene)
    for warning in derived.warnings:
        warn(warning)
    say(format_fluid_start(scene, derived, out_dir))
    return run_fluid_scene(scene, out_dir, progress=progress, **ck)


def _run_coupled(scene, out_dir: Path, progress: bool, ck: dict, thermo: dict, say: Say, warn: Say) -> dict:
    from fesed.runs.coupled import run_coupled_scene

    plan = plan_run(scene)
    derived = derive(scene)
    for warning in derived.warnings:
        warn(warning)
    dt_f = plan.fluid.dt
    say(f"fesed: {scene.name}: coupled CFD-DEM ({plan.fluid.mode}), {derived.n_particles} particles, "
        f"fluid dt = {dt_f:.4g} s with {round(dt_f / scene.dem.dt)} DEM sub-steps of {scene.dem.dt:.4g} s "
        f"(t_c/{1 / derived.dt_over_tc:.1f}), drag {scene.coupling.drag}, output in {out_dir}")
    try:
        return run_coupled_scene(scene, out_dir, plan=plan, derived=derived, progress=progress, **ck, **thermo)
    except (OutputDirError, RunIOError):
        raise
    except Exception as e:  # the fluid solver or the coupling failed; summary.json records it
        raise RunFailed(f"coupled run failed: {type(e).__name__}: {e}{_restart_hint(out_dir)}") from e


def _restart_hint(out_dir: Path) -> str:
    """"; <how to go on with a smaller step>" from a failed run's summary.json, or ""."""
    import json

    try:
        hint = json.loads((out_dir / "summary.json").read_text()).get("restart")
    except (OSError, ValueError):
        return ""
    return f"; {hint}" if hint else ""
