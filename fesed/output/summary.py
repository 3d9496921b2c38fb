"""Run summaries: the short text printed at the end of a run or a check, and summary.json on disk."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from fesed.scene.dem_derived import Derived
from fesed.scene.tables import Scene


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars/arrays, tuples and paths turned into JSON types; NaN and Inf become None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def platform_info() -> dict:
    """The ``platform`` entry of every summary.json."""
    import platform

    return {"python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine()}


def threads_info(scene: Scene, **used: int) -> dict:
    """The ``threads`` entry of summary.json: the Numba threads each part ran with (a scene's "auto"
    resolved by fesed.scene.checks.resolve_threads), what the scene asked for, and the threads this
    process could start (with where that number came from)."""
    from fesed.scene.threads import available_threads

    n, source = available_threads()
    asked = {"dem": scene.dem.threads if scene.dem is not None else None,
             "coupling": scene.coupling.threads if scene.coupling is not None else None}
    return {**{k: int(v) for k, v in used.items()}, "scene": {k: asked[k] for k in used},
            "available": n, "available_from": source}


def write_summary(path: str | Path, summary: dict) -> None:
    """Write ``summary`` as indented JSON, via a temporary file so a reader never sees half of it."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(jsonable(summary), indent=2) + "\n")
    os.replace(tmp, path)


def format_check(scene: Scene, derived: Derived) -> str:
    """The resolved essentials of a valid scene, as printed by ``fesed check``."""
    dom, dem, c = scene.domain, scene.dem, scene.contact
    box = " x ".join(f"{h - lo:.4g}" for lo, h in zip(dom.lo, dom.hi))
    periodic = "".join(ax for ax, p in zip("xyz", dom.periodic) if p) or "none"
    lines = [
        f"scene {scene.name}: OK - {scene.description}",
        f"  particles   {derived.n_particles}",
        f"  domain      {box} m, periodic {periodic}, {len(scene.walls)} wall(s)",
        (
            (f"  contact     kn = {c.kn:.4g} N/m, kt = {c.kt:.4g} N/m, " if c.law == "linear" else
             f"  contact     hertz-mindlin E = {c.youngs_modulus:.4g} Pa, nu = {c.poisson_ratio:.4g}, ")
            + f"e = {c.restitution:.4g}" + ("" if c.law == "linear" else f" at {c.impact_speed:.4g} m/s")
            + f", mu = {c.friction:.4g} (walls {c.wall_friction:.4g})"
        ),
        (
            f"  time step   dt = {dem.dt:.4g} s = t_c/{1 / derived.dt_over_tc:.1f} "
            f"(t_c = {derived.contact_time:.4g} s)"
        ),
        (
            f"  run         t_end = {scene.run.t_end:.4g} s: {derived.nsteps} steps, "
            f"{derived.n_snapshots} snapshots, skin = {dem.skin:.4g} m, "
            f"max speed = {dem.max_speed:.4g} m/s, {_threads_text(dem.threads)}"
        ),
    ]
    lines += [f"  warning: {w}" for w in derived.warnings]
    return "\n".join(lines)


def _threads_text(threads: int | str) -> str:
    from fesed.scene.threads import resolve_threads

    return f"{resolve_threads(threads)} thread(s)" + (" (auto)" if threads == "auto" else "")


def format_thermo(thermo: dict | None) -> str | None:
    """One line on a run's last thermo row (summary.json ``thermo``, fesed.runs.thermo), or None."""
    last = (thermo or {}).get("last")
    if not last:
        return None
    def g(v, spec):
        return "n/a" if v is None else format(v, spec)

    text = (f"at step {last['step']}: kinetic energy {g(last['kinetic_energy_J'], '.4g')} J, max overlap "
            f"{g(last['max_overlap_d'], '.3g')} d, {last['contacts']} contacts")
    if last.get("q_m2_s") is not None:
        text += f", q = {last['q_m2_s']:.4g} m^2/s"
    return text + f" ({thermo['file']}, every {thermo['every_steps']} steps)"


def format_shares(timers: dict, total: float) -> str:
    """The wall-time shares of a run's top-level phases (``timers_s`` without dotted sub-timers) [%]."""
    parts = [f"{k} {100 * v / total:.0f}%" for k, v in timers.items() if "." not in k and total > 0 and v > 0]
    return "phases: " + ", ".join(parts)


def format_summary(summary: dict, verbose: bool = False) -> str:
    """A few lines describing a finished run (from the dict that run_dem_scene returns); ``verbose``: with
    the phases' shares of the wall time."""
    lines = [
        (
            f"{summary['scene_name']}: {summary['status']} after {summary['nsteps']} of "
            f"{summary['nsteps_planned']} steps (t = {summary['time_reached']:.4g} s), "
            f"{summary['n_particles']} particles"
        ),
        (
            f"  wall {summary['wall_time_s']:.3g} s, {summary['particle_steps_per_second']:.3g} "
            f"particle-steps/s, dt = t_c/{1 / summary['dt_over_tc']:.1f}"
        ),
    ]
    slab = summary.get("measurements", {}).get("slab")
    if slab:
        lines.append(
            f"  slab y = [{slab['ylo']:.4g}, {slab['yhi']:.4g}] m: "
            f"solid fraction {slab['solid_fraction']:.4f}, mean contacts {slab['mean_contacts']:.3f} "
            f"({slab['n_particles']} particles)"
        )
    col = summary.get("measurements", {}).get("collision")
    if col and col.get("restitution") is not None:
        lines.append(
            f"  collision: e = {col['restitution']:.4f} (input {col['restitution_input']:.4g}), "
            f"t_c = {col['contact_time_s']:.4g} s (analytic {col['contact_time_analytic_s']:.4g} s)"
        )
    elif col:
        lines.append("  collision: the particles never touched")
    thermo = format_thermo(summary.get("thermo"))
    if thermo:
        lines.append(f"  {thermo}")
    if verbose:
        lines.append(f"  {format_shares(summary['timers_s'], summary['wall_time_s'])}")
    lines += format_endings(summary, "blow_up")
    snaps = summary.get("snapshots", {})
    extra = f"{snaps['count']} snapshots in {snaps['pvd']}, " if snaps.get("count") else ""
    lines.append(f"  output: {summary['out_dir']} ({extra}summary.json)")
    return "\n".join(lines)


def format_endings(summary: dict, failure: str) -> list[str]:
    """The closing lines of a run's text: its checkpoints, the message of its ``failure`` entry
    ("blow_up", "failure") and its error, where it has them."""
    lines = []
    if summary.get("checkpoints"):
        lines.append(f"  {format_checkpoints(summary['checkpoints'])}")
    if summary.get(failure):
        lines.append(f"  {summary[failure]['message']}")
    if summary.get("error"):
        lines.append(f"  error: {summary['error']}")
    return lines


def format_checkpoints(ck: dict) -> str:
    """One line on a run's checkpoints (summary.json ``checkpoints``)."""
    if not ck.get("last"):
        return f"checkpoints: none written (every {ck['every_s']:.4g} s)"
    restarts = f", {len(ck['restarts'])} restart(s)" if ck.get("restarts") else ""
    return (
        f"checkpoints: {ck['written']} written (every {ck['every_s']:.4g} s, {ck['bytes'] / 1e6:.3g} MB, "
        f"{ck['write_seconds_total']:.3g} s in all{restarts}), last {ck['last']} at "
        f"t = {ck['last_time_s']:.6g} s"
    )
