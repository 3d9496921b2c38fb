"""The Python API for driver scripts: run a scene, get a typed result.

::

    import fesed

    res = fesed.run("bed-settle", out="runs/bed", overrides=["run.t_end=0.01"])
    print(res.status, res.t_end, res.summary["measurements"])
    grains = res.particles()                 # the last snapshot, read with meshio

    res = fesed.read_run("runs/bed")         # the same result, from the folder, later

:func:`run` does what ``fesed run SCENE --out DIR --set ...`` does (the same checks, the same folder lock,
the same run loop through :func:`fesed.runs.dispatch.run_scene`, the same summary.json), quietly unless
``verbose``, and returns a :class:`fesed.results.RunResult` instead of an exit status. Invalid input
raises before anything is written: SceneError (a scene key, naming key, value and allowed range) or
OutputDirError (the folder); a run that blew up returns a result whose ``status`` says so.
"""
from __future__ import annotations

import warnings
from pathlib import Path
from typing import Iterable

from fesed.results import RunResult, read_run, result_of

__all__ = ["read_run", "run"]


def run(scene, out: str | Path | None = None, overrides: Iterable[str] = (), *, overwrite: bool = False,
        progress: bool = False, checkpoint_every: float | None = None, checkpoint_keep: int | None = None,
        verbose: bool = False, thermo: int | str | None = "auto") -> RunResult:
    """Run ``scene`` and return its result.

    ``scene``: a built-in scene name (``fesed scenes``), a path to a .toml file, or a
    :class:`fesed.Scene`. ``out``: the output folder (default ``runs/<scene name>``, or ``-2``, ``-3``,
    ... if that is not empty); an existing non-empty folder only with ``overwrite``. ``overrides``:
    ``"dotted.key=value"`` strings as for ``--set`` (the value a TOML literal), validated with the scene.
    ``checkpoint_every`` [s of simulated time] and ``checkpoint_keep`` as ``--checkpoint-every`` and
    ``--checkpoint-keep``. ``progress``: the progress bar on stderr. ``verbose``: print what ``fesed run``
    prints (active terms, start line, thermo rows, closing summary); the scene's warnings are Python
    warnings (UserWarning) either way. ``thermo``: ``thermo.csv`` rows every N steps of a DEM or coupled
    run, as ``--thermo N`` ("auto": every 10 % of the run, as ``fesed run``; None or 0: none).
    """
    from fesed import parallel
    from fesed.runs import command
    from fesed.runs.out_dir import claim_out_dir
    from fesed.output.summary import jsonable
    from fesed.runs.dispatch import check_outside_policy, run_scene, summary_text
    from fesed.scene.active_terms import active_terms, format_active_terms

    scene = _resolve(scene, overrides)
    every = command.checkpoint_interval(None if checkpoint_every is None else repr(float(checkpoint_every)),
                                    scene)
    keep = command.checkpoint_keep(None if checkpoint_keep is None else str(checkpoint_keep), every)
    check_outside_policy(scene)
    say = print if verbose else None
    held = {}

    def claim():
        path, held["lock"] = claim_out_dir(scene.name, None if out is None else str(out), overwrite)
        return path

    with parallel.serial_mpi_defaults():
        out_dir = parallel.on_root(parallel.world(), claim)
        try:
            if verbose:
                print("fesed: " + format_active_terms(active_terms(scene)), flush=True)
            summary = run_scene(scene, Path(out_dir), progress=progress, checkpoint_every=every,
                                checkpoint_keep=keep, say=say, warn=_warn,
                                thermo_every=thermo or None, thermo_echo=verbose)
        finally:
            if "lock" in held:
                held["lock"].release()
    if verbose:
        print(summary_text(summary))
    return result_of(Path(out_dir), jsonable(summary))  # as in summary.json (NaN there is null)


def _resolve(scene, overrides: Iterable[str]):
    """The validated Scene of a name, path or Scene, with ``overrides`` applied (as ``--set``)."""
    from fesed.scene.tables import Scene, apply_overrides, load_scene, scene_from_dict

    given = overrides
    overrides = [] if isinstance(given, str) else list(given)
    if isinstance(given, str) or not all(isinstance(o, str) for o in overrides):
        raise TypeError(f"overrides = {given!r}: give a list of 'dotted.key=value' strings")
    if isinstance(scene, Scene):
        if not overrides:
            return scene
        return scene_from_dict(apply_overrides(scene.to_dict(), overrides), f"scene {scene.name!r}")
    if not isinstance(scene, (str, Path)):
        raise TypeError(f"scene = {scene!r}: give a built-in scene name, a .toml path or a fesed.Scene")
    return load_scene(scene, overrides)


def _warn(text: str) -> None:
    warnings.warn(text, UserWarning, stacklevel=5)  # at the caller of fesed.run
