"""The work a scene plans (time steps, outputs and their volume) and the check that refuses a run that
cannot finish or would fill the disk (``run.max_steps``, ``run.max_output_gb``)."""

from __future__ import annotations

import math

from fesed.scene.dem_derived import population
from fesed.scene.fluid_config import fluid_config, fluid_dt
from fesed.scene.schema import fmt


#: measured sizes of one particle snapshot (.vtu, binary): 1.7 kB for two grains, 889 kB for bed-settle's
#: 24,800 (36 bytes per grain); fluid fields (fluid.h5): fesed.fluid.output writes u, p, eps_f and k_sgs
#: interpolated onto the mesh's first-order nodes, at most dim + 3 doubles per vertex
SNAPSHOT_BYTES, SNAPSHOT_BYTES_PER_GRAIN = 1700.0, 36.0


def planned_work(scene) -> tuple[str, float, float, float]:
    """(step key, planned steps, planned outputs, estimated output volume in bytes) of a checked scene.

    Floats, not integers: a scene with dem.dt = 1e-300 plans 4e296 steps, which must be counted, not run."""
    if scene.particles is not None:
        key, dt, t0 = "dem.dt", scene.dem.dt, 0.0
    else:
        cfg = fluid_config(scene.fluid)
        key, dt, t0 = f"fluid.{scene.fluid.mode}.dt", fluid_dt(cfg), cfg.t0
    steps = max(1.0, (scene.run.t_end - t0) / dt)
    ratio = scene.run.output_every / dt  # outputs come every round(ratio) steps, at least every step
    every = max(1.0, float(round(ratio))) if ratio < 1e15 else ratio
    outputs = 1.0 + math.ceil(steps / every)
    per_output = 0.0
    if scene.particles is not None and scene.output.particles:
        n = population(scene.particles, scene.domain).n
        per_output += SNAPSHOT_BYTES + SNAPSHOT_BYTES_PER_GRAIN * n
    if scene.fluid is not None and scene.fluid.mode == "channel" and scene.output.fields:
        cfg = fluid_config(scene.fluid)
        nodes = (cfg.nx + 1) * (cfg.ny + 1) * ((cfg.nz + 1) if cfg.dim == 3 else 1)
        per_output += 8.0 * (cfg.dim + 3) * nodes
    return key, steps, outputs, outputs * per_output


def check_work(scene) -> list[str]:
    """Refuse runs that cannot finish or would fill the disk: planned steps above run.max_steps, outputs
    above run.max_output_gb (both overridable)."""
    run, errs = scene.run, []
    key, steps, outputs, volume = planned_work(scene)
    if steps > run.max_steps:
        errs.append(f"run.t_end = {fmt(run.t_end)} s with {key} = {fmt(_step_of(scene, key))} s plans "
                    f"{steps:.3g} steps, above run.max_steps = {fmt(run.max_steps)} (the allowed range of "
                    f"steps is [1, {fmt(run.max_steps)}]): choose a larger {key} or a shorter run.t_end, or "
                    f"raise run.max_steps if the run is meant to be this long")
    elif volume > run.max_output_gb * 1e9:
        errs.append(f"run.output_every = {fmt(run.output_every)} s plans {outputs:.3g} outputs of about "
                    f"{fmt(volume / outputs / 1e6)} MB, {fmt(volume / 1e9)} GB in all, above "
                    "run.max_output_gb "
                    f"= {fmt(run.max_output_gb)} GB (allowed: (0, {fmt(run.max_output_gb)}] GB): choose a "
                    f"larger run.output_every, set output.particles = false, or raise run.max_output_gb")
    return errs


def _step_of(scene, key: str) -> float:
    return scene.dem.dt if key == "dem.dt" else fluid_dt(fluid_config(scene.fluid))

