"""Run a coupled CFD-DEM scene (``[particles]`` and ``[fluid]``, optional ``[coupling]``): the 1DV column.

scene -> ``fesed.dem.DEM`` (:func:`fesed.runs.dem_only.build_dem`) + ``fesed.column.ColumnSolver`` (from
``[fluid.column]``) -> :class:`fesed.coupling.loop.CoupledSimulation` -> coupling steps in chunks (every output
time and every 1 % of the run: progress bar, blow-up check, bed samples) -> summary.json.

Output folder, ``scene.toml``, progress and blow-up rules are those of :mod:`fesed.runs.dem_only`. Particle
snapshots (``particles.pvd``) carry, besides the DEM point data, the fluid force components of the last
coupling step: ``drag``, ``lift``, ``pressure``, ``buoyancy``, ``added_mass`` (N, zero when off) and
``fluid_force`` (their sum). A VANS channel (``fluid.mode = "channel"``) writes its fields (u, p, eps_f,
k_sgs) to ``fluid.xdmf`` at the same times (``output.fields``), named in ``summary.json``'s ``fields``.
``summary.json`` adds ``coupling`` (sub-steps, forces, feedback, bandwidth,
capped steps), ``timers_s`` with the coupling phases of ``sim.timings`` (locate, average, fluid,
evaluate, forces, dem), ``profiles`` (``y`` [m], ``t`` [s], ``eps_s``, ``ux`` [m/s] at every output time)
and ``measurements``: ``settling`` for a single grain (its final velocity against
:func:`fesed.closures.settling_velocity` of the drag law), ``bed`` for several (over the second half of
the run: mean eps_f of the bed core, between 1/4 and 3/4 of the bed height, and the pressure drop across
the column against the buoyant weight per unit area). With ``output.plots`` (default), a single grain
writes ``settling.png`` (its velocity against time, the drag law's terminal velocity and the ODE solution of
the same law, :func:`fesed.output.fluid_plots.plot_settling`) and a bed ``bed.png`` (eps_s profiles at a few output times
and the pressure-drop / buoyant-weight history, :func:`fesed.output.fluid_plots.plot_bed`); ``summary.json`` names it
in ``plot`` (null when none; a plotting failure is a warning, never a failed run).

Sheet flow (a scene with ``[particles.bed]``, :mod:`fesed.sheetflow.run`): the settled bed is built or
loaded from its cache before the simulation (timer ``bed``) and becomes the DEM's particles (frozen grains
included); with the wave forcing and ``[sheetflow]`` the ``SheetFlowRecorder`` of
:mod:`fesed.sheetflow.recorder` is called after every coupling step. ``summary.json`` then adds ``bed``,
``grains`` (conservation and top-layer velocity checks), ``sheetflow_history`` (per chunk: top-layer mean x
velocity, column top velocity and eq. 12) and the recorder's ``transport``, ``sheetflow`` and ``plots``;
the fluidized-bed measurement and ``bed.png`` are left out. ``run.t_end`` is an absolute time (a column
with ``t0`` > 0 runs from t0 to t_end).

MPI (``mpirun -n P fesed run SCENE``): the DEM in slabs (``fesed.dem.decomposition``); the 1DV column on
every rank (``fesed.coupling.loop``), so everything computed from the fluid is the same on every rank; the VANS
channel's mesh partitioned in the same x slabs (cut at cell faces, the DEM's cuts fixed to the mesh's,
:func:`build_simulation`), its profiles averaged over the ranks' owned dofs, its fields written to
``fluid.xdmf`` by every rank (DOLFINx's parallel XDMF); rank 0 creates the folder and writes scene.toml,
snapshots (grains gathered and sorted by id: one series), plots, summary.json (with the ``mpi`` block of
DEM-only runs) and checkpoints (fesed.runs.checkpoint; the channel's restart on as many ranks). Per-grain records are global: grain 0's settling speed from the rank
that owns it (by id), the bed top a max, the counts ``n_global``, the buoyant weight, mean vertical and
largest speed sums / maxima over the ranks (round-off apart from serial: the ranks' partial sums are
added). Every rank runs the same loop and calls the same collectives; the progress bar is rank 0's.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from fesed import __version__, parallel
from fesed.runs import stability
from fesed.scene.active_terms import active_terms
from fesed.runs.checkpoint import (Checkpointer, Restart, instability_advice, random_state, set_random_state,
                              start_checkpointing)
from fesed.runs.outside import STOPPED, GrainsOutside
from fesed.runs.coupled_results import (BED_PLOT, SETTLING_PLOT, buoyant_weight,  # noqa: F401
                                       coupled_measurements, plot_results)
from fesed.runs.coupled_text import format_coupled_summary, format_sheetflow_headline  # noqa: F401
from fesed.runs.coupled_build import (build_simulation, coupling_config, fluid_force_point_data,  # noqa: F401
                                     make_simulation)
from fesed.runs.dem_only import blow_up_report, find_blow_up, mpi_summary, prepare_out_dir, write_snapshot
from fesed.runs.plan import RunPlan, plan_run
from fesed.runs.progress import Progress
from fesed.runs.thermo import start_thermo
from fesed.runs.timers import timed
from fesed.runs.control import execute
from fesed.scene.tables import Scene
from fesed.scene.dem_derived import Derived, derive
from fesed.sheetflow.run import SheetFlowRun
from fesed.output.summary import platform_info, threads_info, write_summary
from fesed.output.vtk import ParticleSeries



def _fluid_velocity(fluid):
    return fluid.solver.u


def _fluid_nonfinite(fluid):
    """stability.fluid_nonfinite of the fluid velocity; on a distributed mesh collective: the report of the
    lowest rank that has one, on every rank (the 1DV column is the same on every rank)."""
    u = _fluid_velocity(fluid)
    bad = stability.fluid_nonfinite(u)
    comm = u.function_space.mesh.comm
    if comm.Get_size() == 1:
        return bad
    found = [b for b in comm.allgather(bad) if b is not None]
    return found[0] if found else None

def run_coupled_scene(scene: Scene, out_dir: str | Path, progress: bool = True, *,
                      checkpoint_every: float | None = None, restart: Restart | None = None,
                      checkpoint_keep: int | None = None, thermo_every: int | str | None = None,
                      thermo_echo: bool = False, plan: RunPlan | None = None,
                      derived: Derived | None = None) -> dict:
    """Run a coupled scene with snapshots and a summary in ``out_dir`` (created); returns the summary.

    ``status``: "ok", "blow-up" (NaN/Inf or a speed above dem.max_speed), "grains-outside" (grains left
    the fluid under ``coupling.outside = "error"``: the summary's ``outside`` names them), "grains-reflected",
    "grains-frozen", "grains-removed" (the run went on under that policy and grains were handled; its
    ``outside`` block counts them, fesed.runs.outside), "interrupted" or "error" (the solver raised; re-raised
    once the summary is written). ``checkpoint_every`` [s], ``checkpoint_keep`` and ``restart``: as
    :func:`fesed.runs.dem_only.run_dem_scene` (checkpoints at coupling steps); ``thermo_every`` [coupling
    steps] and ``thermo_echo``: as there (fesed.runs.thermo; with the sheet-flow q column). ``plan`` and
    ``derived``: the scene's fesed.runs.plan.RunPlan and fesed.scene.checks.derive if the caller has them.
    """
    return execute(CoupledRun(scene, Path(out_dir), progress=progress, checkpoint_every=checkpoint_every,
                              restart=restart, checkpoint_keep=checkpoint_keep, thermo_every=thermo_every,
                              thermo_echo=thermo_echo, plan=plan, derived=derived))


class CoupledRun:
    """One coupled run: the simulation, the snapshot series, profiles, bed samples and timers."""

    def __init__(self, scene: Scene, out_dir: Path, *, progress: bool = True,
                 checkpoint_every: float | None = None, restart: Restart | None = None,
                 checkpoint_keep: int | None = None, thermo_every: int | str | None = None,
                 thermo_echo: bool = False, plan: RunPlan | None = None, derived: Derived | None = None):
        self._wall0 = time.perf_counter()
        self.scene, self.out_dir = scene, out_dir
        # the scene read once, here: the modules below get their parts (fesed.runs.plan)
        self.plan = plan_run(scene) if plan is None else plan
        self.derived = derive(scene) if derived is None else derived
        self.timers = dict.fromkeys(["setup", "output", "checks", "measure"], 0.0)
        self.status, self.blow_up, self.error, self.step = "ok", None, None, 0
        self.outside_stop = None  # the report of grains that left the fluid under coupling.outside = "error"
        self._output_pending = self._redo_output = False  # (an output step's files not yet written)
        self.sheetflow = None  # fesed.sheetflow.run.SheetFlowRun of a scene with [particles.bed]
        # several MPI ranks (mpirun): the slab-decomposed DEM, the column on every rank, files from rank 0
        self.comm = parallel.world()
        with timed(self.timers, "setup"):
            parallel.on_root(self.comm, prepare_out_dir, out_dir, scene)
            if self.plan.sheetflow is not None:
                with timed(self.timers, "bed"):
                    self.sheetflow = SheetFlowRun(self.plan.sheetflow, out_dir, comm=self.comm)
            self.sim = make_simulation(self.plan, self.sheetflow.particles() if self.sheetflow else None,
                                       comm=self.comm)
            if self.sheetflow:
                self.sheetflow.attach(self.sim, restoring=restart is not None)
            fluid = self.sim.fluid
            import ufl
            from dolfinx import fem

            self._dp_form = fem.form(fluid.dpdy * ufl.dx) if hasattr(fluid, "dpdy") else None
            self._assemble = fem.assemble_scalar
        self.dt_f = fluid.dt
        self.nsteps = max(1, round((scene.run.t_end - self.sim.t) / self.dt_f))  # t_end: absolute time
        self.output_steps = max(1, round(scene.run.output_every / self.dt_f))
        self.series = ParticleSeries(out_dir) if scene.output.particles else None
        self.profiles = {"y": None, "t": [], "eps_s": [], "ux": []}
        self.samples = {"t": [], "dp": [], "eps_core": [], "bed_top": []}
        self.history = {"t": [], "w": [], "dp": []}  # every chunk: grain 0's settling speed, pressure drop
        self.plot, self.plot_warnings = None, []
        self.fields = None  # the VANS channel's fluid.xdmf (u, p, eps_f, k_sgs) at the outputs
        from fesed.coupling.loop import ChannelFluid

        if scene.output.fields and isinstance(self.sim.fluid, ChannelFluid):
            from fesed.fluid.output import FieldSeries

            self.fields = FieldSeries(out_dir, self.sim.fluid.solver,
                                      restart.state.get("fields") if restart else None,
                                      restart.meta if restart else None)
            if self.fields.note:
                self.plot_warnings.append(self.fields.note)
        enabled = progress and scene.run.progress and parallel.is_root(self.comm)
        self.bar = Progress(self.nsteps * self.dt_f, label=scene.name, enabled=enabled)
        self._chunk_start, self._t0 = 0, self.sim.t
        start_checkpointing(self, Checkpointer(out_dir, checkpoint_every, self.dt_f, "coupled", scene, restart,
                                               comm=self.comm, keep=checkpoint_keep)
                            if checkpoint_every else None, restart)
        self.thermo = start_thermo(out_dir, thermo_every, self.nsteps, sheetflow=self.sheetflow is not None,
                                   comm=self.comm, echo=thermo_echo, bar=self.bar, start_step=self.step)

    # ---- checkpoints -----------------------------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """The simulation's state (DEM, fluid, coupling) and the run's records (fesed.runs.checkpoint); under MPI
        collective, complete on rank 0 (the per-rank DEM and grain states gathered there)."""
        return {"sim": self.sim.get_state(), "step": self.step, "chunk_start": self._chunk_start,
                "timers": dict(self.timers),
                "profiles": self.profiles, "samples": self.samples, "history": self.history,
                "series": list(self.series.entries) if self.series else [], "rng": random_state(),
                "sheetflow": self.sheetflow.get_state() if hasattr(self.sheetflow, "get_state") else None,
                "fields": self.fields.get_state() if self.fields else None,
                "output_pending": self._output_pending}

    def restore(self, restart: Restart) -> None:
        """Continue from a checkpoint of this run (its fluid step may differ from this one's)."""
        state = restart.state
        self.sim.set_state(state["sim"])
        same = restart.meta["dt"] == self.dt_f
        self.step = int(state["step"]) if same else round((self.sim.t - self._t0) / self.dt_f)
        self._chunk_start = int(state["chunk_start"]) if same else self.step
        self.timers.update(state["timers"])
        self.profiles, self.samples, self.history = state["profiles"], state["samples"], state["history"]
        if self.series is not None:
            self.series.entries = [tuple(e) for e in state["series"]]
        if state.get("sheetflow") is not None:
            self.sheetflow.set_state(state["sheetflow"])
        set_random_state(state["rng"])
        self._redo_output = bool(state.get("output_pending", False))

    def _checkpoint(self) -> None:
        self.timers.setdefault("checkpoint", 0.0)  # (in every checkpoint's timers, the first one's too)
        with timed(self.timers, "checkpoint"):
            wall = self._wall_before + time.perf_counter() - self._wall0
            self.ckpt.write(self.checkpoint_state(), self.step, self.sim.t, wall)

    # ---- loop ------------------------------------------------------------------------------------------
    def advance(self) -> None:
        sim = self.sim
        if not self.resumed:
            self._output_step(first=True)
        elif self._redo_output:  # the files of the output step at which the checkpointed run failed
            self._consistent, self._output_pending = True, True
            self._write_outputs()
            self._output_pending = False
        self._thermo_row()
        tick = max(1, self.nsteps // 100)
        while self.step < self.nsteps:
            self._consistent = False
            next_output = min((self.step // self.output_steps + 1) * self.output_steps, self.nsteps)
            # samples at the chunk ends of the run without checkpoints, so that checkpoints change nothing
            natural = min(next_output, self._chunk_start + tick)
            target = natural if self.ckpt is None else min(natural, self.ckpt.next_step(self.step))
            if self.thermo is not None:  # (sim.run's chunks join bit for bit: rows change nothing)
                target = min(target, self.thermo.next_step(self.step))
            try:
                sim.run(steps=target - self.step,
                        callback=self.sheetflow.after_step if self.sheetflow else None)
                if target == self.nsteps:  # the grains that left in the last step (before its outputs)
                    sim.check_outside()
            except GrainsOutside as e:  # raised before the step changed anything: a consistent state
                self._stop_outside(e)
                return
            except Exception as e:
                if not stability.is_solver_error(e):
                    raise
                # a KSP / SNES divergence or NaN in the column, channel or averaging solve (fesed.runs.stability)
                self.step = int(sim.steps) + 1  # the step that failed
                self._record_blow_up(stability.solver_failure(e, self.step, sim.t).blow_up_dict())
                self.status, self.step = "solver-failure", int(sim.steps)
                return
            self.step = target
            with timed(self.timers, "checks"):
                bad = find_blow_up(sim.dem, self.scene.dem.max_speed)
                fluid_bad = None if bad is not None else _fluid_nonfinite(sim.fluid)
                bad = bad or (fluid_bad and fluid_bad.at(self.step, sim.t).blow_up_dict())
            if bad is not None:
                self._record_blow_up(bad)
                return
            if target == natural:
                self._chunk_start = target
                with timed(self.timers, "measure"):
                    self._sample()
                if target == next_output:
                    self._output_step()
            if self.thermo is not None and self.thermo.due(target, self.nsteps):
                self._thermo_row()
            self._consistent = True
            if self.ckpt is not None and self.ckpt.due(self.step):
                self._checkpoint()
            self.bar.update(sim.t)
            # (under MPI a Ctrl-C may reach some ranks only: all stop at this chunk or none)
            if self.defer_interrupt and parallel.any_rank(self.comm, self.stop_requested):
                raise KeyboardInterrupt

    def _thermo_row(self) -> None:
        """A row of thermo.csv now (fesed.runs.thermo), with the sheet-flow recorder's latest q."""
        if self.thermo is None:
            return
        rec = self.sheetflow.recorder if self.sheetflow else None
        q = rec.series["q_fluid_m2_s"][-1] if rec is not None and rec.series["q_fluid_m2_s"] else None
        with timed(self.timers, "thermo"):
            self.thermo.record(self.step, self.sim.t, self.sim.dem, q)

    def _stop_outside(self, e: GrainsOutside) -> None:
        """Stop at the step whose start found grains outside the fluid (coupling.outside = "error")."""
        self.status, self.outside_stop, self.step = STOPPED, e.report, int(self.sim.steps)
        self._consistent = True
        if self.ckpt is None:
            e.report["restart"] = ("run again with --checkpoint-every to be able to go on from here with "
                                   "another coupling.outside")
        else:
            e.report["restart"] = (f"go on from the final checkpoint with: fesed run --restart {self.out_dir} "
                                   f"--set coupling.outside=remove (or reflect, freeze)")
        e.report["message"] += f"; {e.report['restart']}"

    def _output_step(self, first: bool = False) -> None:
        """The outputs of an output step (``first``: the run's first, with its history record): profiles
        first, in memory, then the files. The state is complete before the files: a checkpoint taken when
        they fail (an I/O error, fesed.runs.control) records them as pending, and the restart writes them."""
        with timed(self.timers, "output"):
            self._record_profiles()
        if first:
            self._record_history()
        self._consistent, self._output_pending = True, True
        self._write_outputs()
        self._output_pending = False

    def _write_outputs(self) -> None:
        sim = self.sim
        n = len(self.series.entries) if self.series else 0
        try:
            with timed(self.timers, "output"):
                if self.series is not None:
                    forces = fluid_force_point_data(sim.dem.n, sim.forces)
                    write_snapshot(self.series, sim.dem, sim.t, extra=forces)
                if self.fields is not None:
                    self.fields.write(sim.t)
        except BaseException:
            if self.series:
                del self.series.entries[n:]  # (a snapshot written before the failure is written again)
            raise

    def _record_profiles(self) -> None:
        from fesed.fluid.profiles import dof_height_mean

        sim = self.sim
        y, ux = dof_height_mean(_fluid_velocity(sim.fluid))
        if sim.fields is not None:
            ye, eps_s = dof_height_mean(sim.fields.eps_s)
        else:
            ye, eps_s = y, np.zeros_like(y)
        if self.profiles["y"] is None:
            self.profiles["y"] = ye.tolist()
        self.profiles["t"].append(float(sim.t))
        self.profiles["eps_s"].append(np.interp(self.profiles["y"], ye, eps_s).tolist())
        self.profiles["ux"].append(np.interp(self.profiles["y"], y, ux).tolist())

    def _record_history(self) -> None:
        sim = self.sim
        self.history["t"].append(float(sim.t))
        if self.comm is None:
            self.history["w"].append(-float(np.asarray(sim.dem.v)[0, 1]) if sim.dem.n else math.nan)
        else:  # grain 0 (by id) from the rank that owns it
            g0 = parallel.particle_values(sim.dem, 0, {"v": sim.dem.v})
            self.history["w"].append(-float(g0["v"][1]) if g0 is not None else math.nan)
        self.history["dp"].append(-float(self._assemble(self._dp_form)) if self._dp_form else math.nan)
        if self.sheetflow:
            self.sheetflow.record()

    def _sample(self) -> None:
        from fesed.fluid.profiles import dof_height_mean

        sim = self.sim
        self._record_history()
        if (sim.fields is None or sim.t <= 0.5 * self.scene.run.t_end or parallel.n_global(sim.dem) < 2
                or not self._dp_form):
            return
        ys = np.asarray(sim.dem.x)[:, 1]
        top = float(parallel.reduce(self.comm, float(np.max(ys)) if ys.size else -math.inf, "max"))
        y, eps_f = dof_height_mean(sim.fields.eps_f)
        core = (y > 0.25 * top) & (y < 0.75 * top)
        self.samples["t"].append(float(sim.t))
        self.samples["dp"].append(-float(self._assemble(self._dp_form)))
        self.samples["eps_core"].append(float(eps_f[core].mean()) if core.any() else math.nan)
        self.samples["bed_top"].append(top)

    def _record_blow_up(self, bad: dict) -> None:
        self.status, self.blow_up = "blow-up", blow_up_report(bad, "coupling step", self.step, self.sim.t,
                                                              self.series)
        fluid_failed = bad["particle_id"] < 0  # "NaN/Inf fluid velocity"
        self.blow_up["restart"] = instability_advice(self.out_dir, self.scene, fluid_failed, self.ckpt)
        self.blow_up["message"] += f"; {self.blow_up['restart']}"

    def finish(self) -> dict:
        sim, scene = self.sim, self.scene
        self.bar.close(sim.t)
        if self.fields is not None:
            self.fields.close()
        if (self.ckpt is not None and self.status in ("ok", "interrupted", STOPPED) and self._consistent
                and self.ckpt.last_step != self.step):
            self._checkpoint()  # the end (to extend the run), where Ctrl-C stopped it or grains left
        self.status = sim.outside.status(self.status)
        with timed(self.timers, "measure"):
            measurements = coupled_measurements(self) if self.status not in ("blow-up", "solver-failure") else {}
        if self.status not in ("blow-up", "solver-failure") and scene.output.plots:
            t0 = time.perf_counter()
            bed_plot = ("settling" not in measurements and parallel.n_global(sim.dem) > 1
                        and self._dp_form is not None and not self.sheetflow)
            weight = buoyant_weight(self) if bed_plot else None  # (collective)
            self.plot, problems = parallel.on_root(self.comm, plot_results, self, measurements, weight)
            self.plot_warnings += problems
            self.timers["plot"] = time.perf_counter() - t0
        timers = dict(self.timers)
        timers.update({f"coupling.{k}": v for k, v in sim.timings.items()})
        timers["stepping"] = sum(sim.timings.values())
        entries = self.series.entries if self.series else []
        fc = sim.config.forces
        summary = {
            "fesed_version": __version__,
            "status": self.status,
            "scene_name": scene.name,
            "kind": "coupled",
            "out_dir": str(self.out_dir),
            "active": active_terms(scene),
            "n_particles": parallel.n_global(sim.dem),
            "coupling_steps": int(sim.steps),
            "coupling_steps_planned": self.nsteps,
            "dem_steps": int(sim.dem.nsteps),
            "time_reached": float(sim.t),
            "fluid_dt": self.dt_f,
            "dem_dt": scene.dem.dt,
            "contact_time": self.derived.contact_time,
            "dt_over_tc": self.derived.dt_over_tc,
            "warnings": list(self.derived.warnings) + self.plot_warnings,
            "plot": self.plot,
            "coupling": {
                "substeps": int(sim.substeps),
                "forces": list(fc.enabled),
                "feedback": list(sim.feedback),
                "pressure_model": sim.fluid.pressure_model,
                "bandwidth_m": sim.averager.params.bandwidth,
                "averaging_steps": sim.averager.params.steps,
                "eps_s_cap": sim.averager.params.cap,
                "inflow_m_s": scene.coupling.inflow,
                "n_capped_steps": int(sim.n_capped_steps),
                "capped_volume_m3": float(sim.capped_volume),
                "n_outside": int(sim.n_outside),
                "first_capped": sim.first_capped,  # fesed.runs.stability report of the first eps_s above the cap
            },
            # grains that left the fluid (fesed.runs.outside): the error stop's report, or what the policy did
            "outside": self.outside_stop or sim.outside.summary(),
            "wall_time_s": time.perf_counter() - self._wall0,
            "timers_s": timers,
            "timing_shares": {k: v for k, v in sim.timing_table().items() if k.endswith("_share")},
            "snapshots": {
                "pvd": self.series.pvd_path.name if self.series else None,
                "count": len(entries),
                "last": entries[-1][1] if entries else None,
            },
            "fields": ({"xdmf": self.fields.files[0], "count": len(self.fields.times)} if self.fields
                       else None),
            "measurements": measurements,
            "profiles": self.profiles,
            "platform": platform_info(),
            "threads": threads_info(scene, dem=sim.dem.threads, coupling=sim.config.threads),
            "scene": scene.to_dict(),
        }
        if self.ckpt is not None:
            summary["checkpoints"] = self.ckpt.summary()
        if self.sheetflow:
            with timed(timers, "sheetflow"):
                summary.update(self.sheetflow.finish(self.status))
            summary["warnings"] += summary["sheetflow_warnings"]
        if self.blow_up:
            summary["blow_up"] = self.blow_up
        if self.error:
            summary["error"] = self.error
        if self.error and self.status == "error":  # (not after an I/O error: no smaller step helps there)
            summary["restart"] = instability_advice(self.out_dir, scene, True, self.ckpt)
        if self.comm is not None:
            summary["mpi"] = mpi_summary(sim.dem)
        summary["thermo"] = self.thermo.summary() if self.thermo is not None else None
        parallel.on_root(self.comm, write_summary, self.out_dir / "summary.json", summary)
        if self.sheetflow and "transport" in summary:
            self._write_report(summary)
        return summary

    def _write_report(self, summary: dict) -> None:
        """report.md of a sheet-flow run (fesed.sheetflow.report, what ``fesed report`` writes), after
        summary.json (which it reads); its name goes into summary.json's ``report``. A failure is a warning,
        never a failed run. Rank 0 writes."""
        from fesed.sheetflow.report import write_report

        def write():
            try:
                return write_report(self.out_dir).name, None
            except Exception as e:  # noqa: BLE001 - the report never fails a run
                return None, f"report.md not written: {type(e).__name__}: {e}"

        with timed(summary["timers_s"], "report"):
            name, problem = parallel.on_root(self.comm, write)
        summary["report"] = name
        if problem:
            summary["warnings"].append(problem)
        parallel.on_root(self.comm, write_summary, self.out_dir / "summary.json", summary)


__all__ = ["CoupledRun", "build_simulation", "coupling_config", "format_coupled_summary",
           "format_sheetflow_headline", "make_simulation", "run_coupled_scene"]
