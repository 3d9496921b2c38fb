"""Run a fluid-only scene: scene -> solver (VANS channel or 1DV column) -> steps -> profiles, fields, summary.

The loop: write the resolved scene, build the solver (``fesed.fluid.channel.VANSChannel`` for
``fluid.mode = "channel"``, ``fesed.column.ColumnSolver`` for ``"column"``), sample at t0, step to
``run.t_end`` sampling every ``run.output_every`` (horizontally averaged profiles always; the XDMF fields in
channel mode), then write ``summary.json`` and ``profiles.png``. With checkpoints (fesed.runs.checkpoint) the
state of either backend (``get_state``: the solver's, the profiles so far, for the channel the fields file
and its outputs) is written at the chosen steps and a restart goes on from it.

``summary.json`` holds ``profiles``: ``y`` (m, cell-centre heights), ``t`` (s, output times), ``ux`` (m/s,
one row per output time; channel: layer averages, column: values at the cell centres) and, for a laminar
wave-driven scene (the Stokes layer), ``ux_analytic``: the exact periodic solution averaged the same way,
with the largest error relative to the free-stream amplitude in ``measurements.stokes_layer``. A solver
failure (``FluidSolveError``, ``ColumnSolverError``) stops the run with status "solver-failure": the summary
names the step, time and sub-solve; the outputs written until then stay.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fesed import __version__, parallel
from fesed.scene.active_terms import active_terms
from fesed.runs.checkpoint import (Checkpointer, Restart, instability_advice, random_state, set_random_state,
                              start_checkpointing)
from fesed.runs.progress import Progress
from fesed.runs.control import execute
from fesed.scene.tables import Scene
from fesed.scene.fluid_derived import derive_fluid
from fesed.output.summary import platform_info, write_summary
from fesed.runs.fluid_references import (MKM_FILE, channel_reference, mkm_reference,  # noqa: F401
                                         shared_data_dir, stokes_reference)
from fesed.runs.fluid_text import (format_fluid_check, format_fluid_start, format_fluid_summary,  # noqa: F401
                                   format_mode)

PLOT_NAME = "profiles.png"


# --------------------------------------------------------------------------------------------- backends
class _SolverRun:
    """What the backends share: the time, step and timings of their ``solver``."""

    solver: object

    @property
    def t(self) -> float:
        return self.solver.t

    def step(self) -> None:
        self.solver.step()

    @property
    def timings(self) -> dict:
        return dict(self.solver.timings)


class _ChannelRun(_SolverRun):
    """The VANS channel: layer-averaged profiles, XDMF fields in ``out_dir`` (when ``fields``).

    Restarted (``restart``, fesed.runs.checkpoint), the fields go on in the file the checkpointed run wrote,
    appended, when it holds exactly the outputs until the checkpoint; otherwise (it is missing, or holds later
    outputs: a restart from an older checkpoint) in a new ``fluid.restart-<k>.xdmf``, named in ``notes``."""

    def __init__(self, cfg, out_dir: Path, fields: bool, restart: Restart | None = None):
        from fesed.fluid.channel import VANSChannel
        from fesed.fluid.linear import FluidSolveError
        from fesed.fluid.output import FieldSeries

        self.errors = (FluidSolveError,)
        self.channel = VANSChannel(cfg)
        self.solver = self.channel.solver
        self.files: list[str] = []
        self.notes: list[str] = []
        self.fields = None  # the channel writes its outputs through it (VANSChannel.output)
        if fields:
            self.fields = FieldSeries(out_dir, self.solver, restart.state["backend"] if restart else None,
                                      restart.meta if restart else None)
            self.files, self.notes = self.fields.files, [self.fields.note] if self.fields.note else []
            self.channel.output = self.fields
        self.edges = np.asarray(self.channel.averager.edges)

    def sample(self) -> None:
        self.channel.sample()

    def get_state(self) -> dict:
        rec = self.channel.recorder
        return {"solver": self.solver.get_state(), "times": list(rec.t),
                "rows": {n: list(r) for n, r in rec.rows.items()},
                **(self.fields.get_state() if self.fields else {"fields_file": None, "field_times": []})}

    def set_state(self, state: dict) -> None:
        self.solver.set_state(state["solver"])
        rec = self.channel.recorder
        if set(state["rows"]) != set(rec.rows):
            raise ValueError(f"channel profiles {sorted(state['rows'])} in the checkpoint, "
                             f"{sorted(rec.rows)} in this run; restart with the same scene")
        rec.t = [float(t) for t in state["times"]]
        rec.rows = {n: [np.asarray(r) for r in rows] for n, rows in state["rows"].items()}

    def profiles(self) -> dict:
        return dict(self.channel.profiles)

    @property
    def n_dofs(self) -> int:
        return int(self.solver.num_dofs)

    def failure(self, e) -> dict:
        what = str(e).split("): ", 1)[
            -1
        ]  # FluidSolveError: "fluid sub-solve 'x' failed at step n (t = ..): what"
        return {
            "step": e.step,
            "time": e.t,
            "time_is": "end of the step",
            "subsolve": e.subsolve,
            "petsc_prefix": f"fesed_{e.subsolve}_",
            "field": None,
            "reason": what,
        }

    def close(self) -> None:
        self.channel.close()


class _ColumnRun(_SolverRun):
    """The 1DV column: profiles at the cell centres (u; k and nu_t with k-omega or mixing length)."""

    def __init__(self, cfg):
        from fesed.column import ColumnSolver, ColumnSolverError

        self.errors = (ColumnSolverError,)
        self.solver = ColumnSolver(cfg)
        self.closure = cfg.closure
        self.files: list[str] = []
        self.edges = None
        self.names = (
            ["ux"]
            + (["k", "nu_t"] if cfg.closure == "k-omega" else [])
            + (["nu_tilde", "nu_t"] if cfg.closure == "spalart-allmaras" else [])
            + (["nu_t"] if cfg.closure == "mixing-length" else [])
        )
        self.rows: dict[str, list[np.ndarray]] = {n: [] for n in self.names}
        self.times: list[float] = []
        self.y = self.solver.profile("ux")[0]

    def sample(self) -> None:
        self.times.append(float(self.solver.t))
        for name in self.names:
            self.rows[name].append(self.solver.profile(name)[1])

    def get_state(self) -> dict:
        return {"solver": self.solver.get_state(), "times": list(self.times),
                "rows": {n: list(r) for n, r in self.rows.items()}}

    def set_state(self, state: dict) -> None:
        self.solver.set_state(state["solver"])
        self.times = [float(t) for t in state["times"]]
        self.rows = {n: [np.asarray(r) for r in rows] for n, rows in state["rows"].items()}

    def profiles(self) -> dict:
        out = {"y": self.y, "t": np.asarray(self.times)}
        out.update({n: np.asarray(r).reshape(len(r), len(self.y)) for n, r in self.rows.items()})
        return out

    @property
    def n_dofs(self) -> int:
        imap = self.solver.W.dofmap.index_map
        return int(imap.size_global * self.solver.W.dofmap.index_map_bs)

    def failure(self, e) -> dict:
        sub = {"k-omega": "komega", "spalart-allmaras": "sa"}.get(self.closure, "momentum")
        what = str(e).split(f"field {e.field!r}: ", 1)[
            -1
        ]  # "1DV column: step n (from t = ..), field 'k': what"
        return {
            "step": e.step,
            "time": e.t,
            "time_is": "start of the step",
            "subsolve": sub,
            "petsc_prefix": f"fesed_column_{sub}_",
            "field": e.field,
            "reason": what,
        }

    def close(self) -> None:
        pass


# ------------------------------------------------------------------------------------------ references
def run_fluid_scene(scene: Scene, out_dir: str | Path, progress: bool = True, *,
                    checkpoint_every: float | None = None, restart: Restart | None = None,
                    checkpoint_keep: int | None = None) -> dict:
    """Run the fluid-only ``scene`` with outputs and a summary in ``out_dir`` (created); returns the summary.

    ``summary["status"]``: "ok", "solver-failure" (FluidSolveError / ColumnSolverError: ``failure``
    names step, time and sub-solve; the outputs written so far stay), "interrupted" (Ctrl-C) or "error"
    (anything else; re-raised once the summary is written). The caller checks ``out_dir``.
    ``checkpoint_every`` [s], ``checkpoint_keep`` and ``restart``: as :func:`fesed.runs.dem_only.run_dem_scene`
    (column and channel modes; the channel in serial runs).
    """
    return execute(FluidRun(scene, Path(out_dir), progress=progress, checkpoint_every=checkpoint_every,
                            restart=restart, checkpoint_keep=checkpoint_keep))


class FluidRun:
    """One run of a fluid scene: the solver backend, output bookkeeping, timers and the summary."""

    def __init__(self, scene: Scene, out_dir: Path, *, progress: bool = True,
                 checkpoint_every: float | None = None, restart: Restart | None = None,
                 checkpoint_keep: int | None = None):
        from fesed.runs.dem_only import prepare_out_dir

        self._wall0 = time.perf_counter()
        self.scene, self.out_dir = scene, out_dir
        self.derived = derive_fluid(scene)
        self.timers = dict.fromkeys(["setup", "stepping", "output", "plot"], 0.0)
        self.step, self.status, self.failure, self.error = 0, "ok", None, None
        self.warnings = list(self.derived.warnings)
        self.comm = MPI.COMM_WORLD  # the fluid's communicator: rank 0 alone writes the run's own files
        t0 = time.perf_counter()
        parallel.on_root(self.comm, prepare_out_dir, out_dir, scene)
        cfg = self.derived.config
        if self.derived.mode == "channel":
            self.backend = _ChannelRun(cfg, out_dir, scene.output.fields, restart)
            self.warnings += self.backend.notes
        else:
            self.backend = _ColumnRun(cfg)
        self.timers["setup"] = time.perf_counter() - t0
        self.bar = Progress(scene.run.t_end, label=scene.name, enabled=progress and scene.run.progress)
        start_checkpointing(self, Checkpointer(out_dir, checkpoint_every, self.derived.dt, "fluid", scene,
                                               restart, keep=checkpoint_keep)
                            if checkpoint_every else None, restart)

    def checkpoint_state(self) -> dict:
        """The solver's state, the profiles so far, counters and timers (fesed.runs.checkpoint)."""
        return {"backend": self.backend.get_state(), "step": self.step, "timers": dict(self.timers),
                "rng": random_state()}

    def restore(self, restart: Restart) -> None:
        """Continue from a checkpoint of this run (its step may differ from this one's)."""
        state, d = restart.state, self.derived
        self.backend.set_state(state["backend"])
        same = restart.meta["dt"] == d.dt
        self.step = int(state["step"]) if same else round((self.backend.t - d.t0) / d.dt)
        self.timers.update(state["timers"])
        set_random_state(state["rng"])

    def _checkpoint(self) -> None:
        self.timers.setdefault("checkpoint", 0.0)  # (in every checkpoint's timers, the first one's too)
        t0 = time.perf_counter()
        wall = self._wall_before + t0 - self._wall0
        self.ckpt.write(self.checkpoint_state(), self.step, self.backend.t, wall)
        self.timers["checkpoint"] = self.timers.get("checkpoint", 0.0) + time.perf_counter() - t0

    def _sample(self) -> None:
        t0 = time.perf_counter()
        self.backend.sample()
        self.timers["output"] += time.perf_counter() - t0

    def advance(self) -> None:
        """Step to the end, sampling at t0 and every output step; stop at a solver failure."""
        d, b = self.derived, self.backend
        if not self.resumed:
            self._sample()
        while self.step < d.nsteps:
            self._consistent = False
            t0 = time.perf_counter()
            try:
                b.step()
            except b.errors as e:
                self.timers["stepping"] += time.perf_counter() - t0
                self._record_failure(e)
                return
            self.timers["stepping"] += time.perf_counter() - t0
            self.step += 1
            if self.step % d.output_steps == 0 or self.step == d.nsteps:
                self._sample()
            self._consistent = True
            if self.ckpt is not None and self.ckpt.due(self.step):
                self._checkpoint()
            self.bar.update(b.t)
            if self.stop_requested:
                raise KeyboardInterrupt

    def _record_failure(self, e: Exception) -> None:
        from fesed.runs.stability import solver_failure

        info = self.backend.failure(e)
        report = solver_failure(e)  # the same check / quantity / value (PETSc reason) as coupled runs report
        info.update(check=report.check, quantity=report.quantity, value=report.value)
        times = self.backend.profiles()["t"]
        last = f"t = {times[-1]:.6g} s" if len(times) else "none"
        where = [f"sub-solve '{info['subsolve']}' (PETSc prefix {info['petsc_prefix']})"]
        where += [f"field '{info['field']}'"] if info["field"] else []
        when = "to" if info["time_is"] == "end of the step" else "from"
        info.update(
            last_good_output=float(times[-1]) if len(times) else None,
            error=str(e),
            message=f"fluid solver failure at step {info['step']} ({when} t = {info['time']:.6g} s) in "
            f"{', '.join(where)}: {info['reason']}; last good output: {last} (kept in summary.json profiles"
            + (f" and {self.backend.files[0]})" if self.backend.files else ")"),
        )
        info["restart"] = instability_advice(self.out_dir, self.scene, True, self.ckpt)
        info["message"] += f"; {info['restart']}"
        self.status, self.failure = "solver-failure", info

    def finish(self) -> dict:
        """Close the outputs, compare with the references, plot, write and return the summary."""
        scene, d, b = self.scene, self.derived, self.backend
        self.bar.close(b.t)
        if (self.ckpt is not None and self.status in ("ok", "interrupted") and self._consistent
                and self.ckpt.last_step != self.step):
            self._checkpoint()  # the end (to extend the run) or where Ctrl-C stopped it
        b.close()
        profiles = b.profiles()
        measurements = {}
        if d.stokes_reference:
            ua, measurements["stokes_layer"] = stokes_reference(scene, d, profiles, b.edges)
            profiles["ux_analytic"] = ua
        elif scene.fluid.forcing.kind == "pressure-gradient":
            measurements["channel"] = channel_reference(scene, d, profiles, b)
        plot = None
        if scene.output.plots and len(profiles["t"]):
            t0 = time.perf_counter()
            plot = parallel.on_root(self.comm, self._plot, profiles, measurements)  # same profiles on all ranks
            self.timers["plot"] = time.perf_counter() - t0
        stepping = self.timers["stepping"]
        summary = {
            "fesed_version": __version__,
            "status": self.status,
            "scene_name": scene.name,
            "kind": "fluid",
            "out_dir": str(self.out_dir),
            "mode": d.mode,
            "active": active_terms(scene),
            "nsteps": self.step,
            "nsteps_planned": d.nsteps,
            "time_reached": float(b.t),
            "dt": d.dt,
            "n_dofs": b.n_dofs,
            "warnings": self.warnings,
            "wall_time_s": time.perf_counter() - self._wall0,
            "timers_s": {**self.timers, **{f"solver.{k}": v for k, v in b.timings.items()}},
            "steps_per_second": self.step / stepping if stepping > 0 else 0.0,
            "outputs": {
                "count": len(profiles["t"]),
                "every_steps": d.output_steps,
                "fields": b.files[0] if b.files else None,
                "plot": plot,
            },
            "profiles": profiles,
            "measurements": measurements,
            "facts": d.facts,
            "platform": platform_info(),
            "scene": scene.to_dict(),
        }
        if self.ckpt is not None:
            summary["checkpoints"] = self.ckpt.summary()
        if self.failure:
            summary["failure"] = self.failure
        if self.error:
            summary["error"] = self.error
        parallel.on_root(self.comm, write_summary, self.out_dir / "summary.json", summary)
        return summary

    def _plot(self, profiles: dict, measurements: dict) -> str | None:
        """profiles.png; a plotting problem is a warning in the summary, never a failed run."""
        from fesed.output import fluid_plots as plots

        path = self.out_dir / PLOT_NAME
        title = f"{self.scene.name}: {format_mode(self.derived.active)}"
        try:
            if "stokes_layer" in measurements:
                plots.plot_stokes_layer(profiles, measurements["stokes_layer"], path, title=title)
            elif measurements.get("channel"):
                ch = measurements["channel"]
                mkm = mkm_reference(self.derived, ch["re_tau"])
                nu = ch["u_tau"] * self.derived.facts["height_m"] / ch["re_tau"]
                plots.plot_wall_units(
                    profiles,
                    ch["u_tau"],
                    nu,
                    path,
                    title=title,
                    height=self.derived.facts["height_m"],
                    mkm=mkm,
                )
            else:
                plots.plot_profiles(profiles, path, title=title)
        except Exception as e:  # noqa: BLE001 - a plot never fails a run
            self.warnings.append(f"{PLOT_NAME} not written: {type(e).__name__}: {e}")
            return None
        return PLOT_NAME


__all__ = ["FluidRun", "format_fluid_check", "format_fluid_start", "format_fluid_summary", "run_fluid_scene"]
