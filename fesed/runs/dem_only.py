"""Run a DEM-only scene: scene -> ``fesed.dem.DEM`` -> steps in chunks -> snapshots, checks, summary.

The loop is: write the resolved scene, build the engine, snapshot t = 0, then advance in chunks that end
at every output time (and, for the progress bar and the blow-up check, at every 1 % of the run), and
finally measure the bed or the collision and write ``summary.json``.
"""

from __future__ import annotations

import importlib
import math
import time
import warnings
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

import numpy as np

from fesed import __version__, parallel
from fesed.scene.active_terms import active_terms
from fesed.runs.checkpoint import (Checkpointer, Restart, instability_advice, random_state, set_random_state,
                              start_checkpointing)
from fesed.runs.outside import STOPPED, GrainsOutside, OutsidePolicy, beyond, open_box
from fesed.runs.progress import Progress
from fesed.runs.control import execute
from fesed.scene.tables import Scene
from fesed.scene.checks import contact_time, derive, effective_gravity, resolve_threads
from fesed.output.summary import platform_info, threads_info, write_summary
from fesed.output.vtk import ParticleSeries


class OutputDirError(RuntimeError):
    """The output folder cannot be used: not empty (without --overwrite), not a folder, or not writable."""


def _engine(engine: ModuleType | None) -> ModuleType:
    return engine if engine is not None else importlib.import_module("fesed.dem")


def initial_particles(scene: Scene, engine: ModuleType | None = None) -> dict[str, np.ndarray | None]:
    """Arrays x (m), radius (m), density (kg/m3), v (m/s), omega (rad/s), frozen of the scene's particles.

    A sheet-flow bed (``[particles.bed]``) is built or loaded from its cache (:mod:`fesed.sheetflow.bed`;
    ``cache = "run"`` has no output folder here, so the bed is built without a cache).
    """
    p = scene.particles
    if p.bed is not None:
        from fesed.sheetflow.bed import scene_bed

        return scene_bed(scene).particles()
    if p.lattice is not None:
        lat = p.lattice
        # Sites pushed across a periodic face by the jitter are wrapped by the engine, as in LAMMPS.
        x = _engine(engine).lattice_positions(
            counts=lat.counts, spacing=lat.spacing, origin=lat.origin, jitter=lat.jitter, seed=scene.run.seed
        )
        n = len(x)
        return {
            "x": x,
            "radius": np.full(n, lat.diameter / 2.0),
            "density": np.full(n, lat.density),
            "v": None,
            "omega": None,
            "frozen": None,
        }
    return {
        "x": np.array([s.position for s in p.list], dtype=np.float64),
        "radius": np.array([s.diameter / 2.0 for s in p.list]),
        "density": np.array([s.density for s in p.list]),
        "v": np.array([s.velocity for s in p.list], dtype=np.float64),
        "omega": np.array([s.omega for s in p.list], dtype=np.float64),
        "frozen": np.array([s.frozen for s in p.list], dtype=bool),
    }


def apply_buoyancy(dem, scene: Scene) -> None:
    """Buoyancy -rho_f V g (N) as an external force, for scenes whose particles differ in density.

    With one density the engine's gravity is simply reduced by (1 - rho_f/rho_s) instead (see build_dem).
    The engine adds ``f_ext`` every step and keeps its particle order, so setting it once is enough.
    """
    volume = 4.0 / 3.0 * math.pi * np.asarray(dem.radius) ** 3
    dem.f_ext[:] = -scene.body.buoyancy_density * volume[:, None] * np.asarray(scene.body.gravity)


def _needs_buoyancy_force(scene: Scene) -> bool:
    """Whether buoyancy must be an external force: a fluid density and particles of several densities."""
    p = scene.particles
    return scene.body.buoyancy_density > 0 and p.lattice is None and len({s.density for s in p.list}) > 1


def build_dem(scene: Scene, engine: ModuleType | None = None, particles: dict | None = None, comm=None,
              cuts=None):
    """A ``fesed.dem.DEM`` holding the scene's initial particles (or ``particles``, arrays as
    :func:`initial_particles` returns them), walls, contact law and body forces; with ``comm`` (an mpi4py
    communicator of several ranks) the ``fesed.dem.decomposition.DistributedDEM`` of this rank's slab
    (every rank passes the same global particles), its inner slab cuts fixed at ``cuts`` [m] if given
    (no rebalancing: the coupled channel's mesh slabs)."""
    eng = _engine(engine)
    make = eng.DEM
    if comm is not None:
        from functools import partial

        fixed = {} if cuts is None else {"cuts": np.asarray(cuts, dtype=float)}
        make = partial(importlib.import_module("fesed.dem.decomposition").DistributedDEM, comm=comm, **fixed)
    parts = initial_particles(scene, eng) if particles is None else particles
    c, dom, density = scene.contact, scene.domain, parts["density"]
    contact = eng.ContactParams(
        kn=c.kn,
        restitution=c.restitution,
        friction=c.friction,
        kt=c.kt,
        tangential_damping_ratio=c.tangential_damping_ratio,
        wall_friction=c.wall_friction,
        law=c.law,
        youngs_modulus=c.youngs_modulus,
        poisson_ratio=c.poisson_ratio,
        impact_speed=c.impact_speed,
    )
    walls = [eng.PlaneWall(point=w.point, normal=w.normal) for w in scene.walls]  # PlaneWall normalises
    if _needs_buoyancy_force(scene):
        gravity = scene.body.gravity
    else:
        gravity = tuple(effective_gravity(scene, float(density[0])))
    with warnings.catch_warnings():
        # the scene layer has already reported dt > t_c/50 (derive().warnings); don't say it twice
        warnings.filterwarnings("ignore", message="DEM time step")
        dem = make(
            parts["x"],
            parts["radius"],
            density,
            dom.lo,
            dom.hi,
            periodic=dom.periodic,
            contact=contact,
            dt=scene.dem.dt,
            skin=scene.dem.skin,
            walls=walls,
            gravity=gravity,
            v=parts["v"],
            omega=parts["omega"],
            frozen=parts["frozen"],
            threads=resolve_threads(scene.dem.threads),
            predict_velocity=scene.dem.predict_velocity,
            reproducible=scene.dem.reproducible,
        )
    if _needs_buoyancy_force(scene):
        apply_buoyancy(dem, scene)
    return dem


def find_blow_up(dem, max_speed: float) -> dict | None:
    """The worst particle if any position or velocity is NaN/Inf, a pair or wall overlap exceeds 10 % of
    d, or a speed exceeds ``max_speed`` (m/s); the dict also holds the fesed.runs.stability report's check,
    quantity, value, limit and location.

    Collective for a distributed engine: the report of the lowest rank that has one, with the bad
    particles of all ranks counted, on every rank."""
    bad = _find_blow_up_here(dem, max_speed)
    comm = parallel.comm_of(dem)
    if comm is None:
        return bad
    found = [r for r in comm.allgather(bad) if r is not None]
    if not found:
        return None
    return dict(found[0], n_bad_particles=sum(r["n_bad_particles"] for r in found))


def _find_blow_up_here(dem, max_speed: float) -> dict | None:
    """NaN/Inf, overlap above 10 % of d (pairs and walls) or a speed above ``max_speed`` on this rank
    (fesed.runs.stability.dem_failure), as a blow-up dict."""
    from fesed.runs.stability import dem_failure

    bad = dem_failure(dem, max_speed)
    return None if bad is None else bad.blow_up_dict()


def blow_up_report(bad: dict, step_name: str, step: int, time_s: float, series) -> dict:
    """``bad`` (from :func:`find_blow_up`) completed with where and when, the last good snapshot on disk
    and a one-line ``message``."""
    entries = series.entries if series else []
    last = f"{entries[-1][1]} (t = {entries[-1][0]:.6g} s)" if entries else "none"
    pos = ", ".join(f"{c:.4g}" for c in bad["position"])
    # a fesed.runs.stability report names its own location (a fluid dof, a pair, a sub-solve)
    where = bad.get("where") or f"particle id {bad['particle_id']} at ({pos}) m"
    bad.update(
        step=step,
        time=float(time_s),
        last_good_snapshot=last,
        message=f"numerical blow-up at {step_name} {step} (t = {time_s:.6g} s): {where}, {bad['reason']}; "
        f"{bad['n_bad_particles']} particle(s) affected; last good snapshot: {last}",
    )
    return bad


class CollisionProbe:
    """Restitution |v_n after| / |v_n before| and duration of the first contact of the only two particles.

    Contact start and end times are interpolated linearly between steps where the gap (centre distance
    minus the sum of radii, m) changes sign; v_n (m/s) is the relative velocity along the line of centres.
    """

    def __init__(self, dem):
        self.t_start = self.t_end = self.v_after = None
        self._prev = (dem.time, *self._gap_and_vn(dem))
        self.v_before = self._prev[2]
        m = parallel.gather_particles(dem, {"mass": dem.mass}, root_only=False)["mass"]
        self.m_eff = float(m[0] * m[1] / (m[0] + m[1]))
        r = parallel.gather_particles(dem, {"radius": dem.radius}, root_only=False)["radius"]
        self.r_eff = float(r[0] * r[1] / (r[0] + r[1]))

    @staticmethod
    def _gap_and_vn(dem) -> tuple[float, float]:
        a = parallel.gather_particles(dem, {"x": dem.x, "v": dem.v, "radius": dem.radius}, root_only=False)
        i, j = np.argsort(a["ids"])[:2]
        x, v, r = a["x"], a["v"], a["radius"]
        dx = x[j] - x[i]
        dist = float(np.linalg.norm(dx))
        return dist - float(r[i] + r[j]), float(np.dot(v[j] - v[i], dx / dist))

    @property
    def done(self) -> bool:
        return self.t_end is not None

    def after_step(self, dem) -> None:
        t0, gap0, _ = self._prev
        t = dem.time
        gap, vn = self._gap_and_vn(dem)
        if self.t_start is None and gap < 0 <= gap0:
            self.t_start = t0 + (t - t0) * gap0 / (gap0 - gap)
        elif self.t_start is not None and self.t_end is None and gap >= 0 > gap0:
            self.t_end, self.v_after = t0 + (t - t0) * -gap0 / (gap - gap0), vn
        self._prev = (t, gap, vn)

    def result(self, scene: Scene) -> dict:
        c = scene.contact
        e_in = c.restitution
        if c.law == "hertz-mindlin":
            # the viscoelastic dashpot's e and t_c at the measured approach speed (fesed.dem.hertz)
            from fesed.dem import hertz

            e_star = hertz.effective_modulus(c.youngs_modulus, c.poisson_ratio)
            e_in, t_c = hertz.head_on(e_star, self.r_eff, self.m_eff, c.restitution, c.impact_speed,
                                      abs(self.v_before))
        else:
            t_c = contact_time(c.kn, self.m_eff, e_in)
        out = {
            "restitution_input": e_in,
            "contact_time_analytic_s": t_c,
            "approach_speed": abs(self.v_before),
            "restitution": None,
            "contact_time_s": None,
        }
        if self.done:
            e = abs(self.v_after) / abs(self.v_before)
            tc = self.t_end - self.t_start
            out.update(
                restitution=e,
                contact_time_s=tc,
                restitution_rel_error=e / e_in - 1.0,
                contact_time_rel_error=tc / t_c - 1.0,
                separation_speed=abs(self.v_after),
            )
        return out


def measure_slab(dem, scene: Scene, engine: ModuleType | None = None) -> dict:
    """Solid fraction and mean pair contacts per grain of the grains with ylo < y < yhi (bed.in's slab)."""
    ylo, yhi = scene.measure.slab
    a = parallel.gather_particles(dem, {"x": dem.x, "radius": dem.radius, "counts": dem.contact_counts()},
                                  root_only=False)  # all particles on every rank (collective)
    x, radius, counts = a["x"], a["radius"], a["counts"]
    area = (scene.domain.hi[0] - scene.domain.lo[0]) * (scene.domain.hi[2] - scene.domain.lo[2])
    inside = (x[:, 1] > ylo) & (x[:, 1] < yhi)
    return {
        "ylo": ylo,
        "yhi": yhi,
        "n_particles": int(inside.sum()),
        "solid_fraction": float(_engine(engine).slab_solid_fraction(x, radius, ylo, yhi, area)),
        "mean_contacts": float(counts[inside].mean()) if inside.any() else float("nan"),
    }


def prepare_out_dir(out_dir: Path, scene: Scene) -> None:
    """Create ``out_dir`` and write the resolved ``scene.toml`` into it (which also proves it is writable)."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "scene.toml").write_text(
            f"# resolved scene written by fesed {__version__}\n" + scene.to_toml()
        )
    except OSError as e:
        raise OutputDirError(f"output folder {out_dir} is not writable: {e.strerror or e}") from None


def write_snapshot(series: ParticleSeries, dem, time_s: float | None = None,
                   extra: dict | None = None) -> None:
    """One particle snapshot of ``dem`` at ``time_s`` (default: the DEM's time), with ``extra`` point data.

    A distributed engine's particles are gathered to rank 0, sorted by id, which writes the one series
    (the gather checks that every particle is owned exactly once); collective."""
    if parallel.comm_of(dem) is not None:
        _write_gathered_snapshot(series, dem, dem.time if time_s is None else time_s, extra)
        return
    series.write(
        dem.time if time_s is None else time_s,
        np.asarray(dem.x),
        radius=dem.radius,
        velocity=dem.v,
        omega=dem.omega,
        force=dem.force,
        contacts=dem.contact_counts(),
        ids=dem.ids,
        frozen=dem.frozen,
        extra=extra,
    )


def _write_gathered_snapshot(series: ParticleSeries, dem, time_s: float, extra: dict | None) -> None:
    extra = dict(extra or {})
    data = {"x": dem.x, "radius": dem.radius, "velocity": dem.v, "omega": dem.omega, "force": dem.force,
            "contacts": dem.contact_counts(), "frozen": dem.frozen,
            **{f"extra:{k}": v for k, v in extra.items()}}
    g = parallel.gather_particles(dem, data)
    comm = parallel.comm_of(dem)

    def write():
        series.write(time_s, g["x"], radius=g["radius"], velocity=g["velocity"], omega=g["omega"],
                     force=g["force"], contacts=g["contacts"], ids=g["ids"], frozen=g["frozen"],
                     extra={k: g[f"extra:{k}"] for k in extra})

    parallel.on_root(comm, write)
    if not parallel.is_root(comm):
        series.record(time_s)


@contextmanager
def _timed(timers: dict, phase: str):
    """Add the wall seconds of the ``with`` block to ``timers[phase]``."""
    t0 = time.perf_counter()
    try:
        yield
    finally:
        timers[phase] = timers.get(phase, 0.0) + time.perf_counter() - t0


def run_dem_scene(
    scene: Scene,
    out_dir: str | Path,
    progress: bool = True,
    *,
    engine: ModuleType | None = None,
    checkpoint_every: float | None = None,
    restart: Restart | None = None,
    checkpoint_keep: int | None = None,
) -> dict:
    """Run ``scene`` with snapshots and a summary in ``out_dir`` (created); returns the summary dict.

    ``summary["status"]`` is "ok", "blow-up" (NaN/Inf or a speed above dem.max_speed; the last good
    snapshot stays on disk), "grains-outside" (grains left the box across an open face under
    ``dem.outside = "error"``), "grains-reflected", "grains-frozen", "grains-removed" (under that policy,
    grains were handled: fesed.runs.outside; the summary's ``outside`` block), "interrupted" (Ctrl-C) or
    "error" (the engine raised; re-raised once the summary is written). The caller decides whether ``out_dir`` may be non-empty; no file is deleted.
    ``engine`` replaces the ``fesed.dem`` module (tests use a stand-in). ``checkpoint_every`` [s]: write a
    checkpoint (fesed.runs.checkpoint) every that much simulated time, at the end and when interrupted;
    ``checkpoint_keep``: how many of the newest to keep (None: 2); ``restart``: continue from that
    checkpoint of this run.
    """
    run = DemRun(scene, Path(out_dir), progress=progress, engine=engine, checkpoint_every=checkpoint_every,
                 restart=restart, checkpoint_keep=checkpoint_keep)
    return execute(run)


class DemRun:
    """One run of a DEM scene: engine, snapshot series, optional collision probe and the bookkeeping.

    Wall seconds per phase go to ``timers``: setup, stepping (inside ``dem.run``), output, checks, measure.
    """

    def __init__(
        self,
        scene: Scene,
        out_dir: Path,
        *,
        progress: bool = True,
        engine: ModuleType | None = None,
        checkpoint_every: float | None = None,
        restart: Restart | None = None,
        checkpoint_keep: int | None = None,
    ):
        self._wall0 = time.perf_counter()
        self.scene, self.out_dir, self.engine = scene, out_dir, engine
        self.derived = derive(scene)
        self.timers = dict.fromkeys(["setup", "stepping", "output", "checks", "measure"], 0.0)
        self.step, self.status, self.blow_up, self.error = 0, "ok", None, None
        self.outside_stop = None  # the report of grains that left the box under dem.outside = "error"
        self._output_pending = self._redo_output = False  # (an output step's snapshot not yet written)
        # several MPI ranks (mpirun): a slab-decomposed DEM, files from rank 0 (fesed.parallel)
        self.comm = parallel.world() if engine is None else None
        with _timed(self.timers, "setup"):
            parallel.on_root(self.comm, prepare_out_dir, out_dir, scene)
            self.dem = build_dem(scene, engine, comm=self.comm)
        # the open faces of the box and what happens to grains beyond them (fesed.runs.outside)
        self.box = open_box(scene.domain, scene.walls)
        self.open = bool(np.isfinite(np.concatenate(self.box)).any())
        self.outside = OutsidePolicy(scene.dem.outside, "the box", "dem.outside", comm=self.comm)
        self.series = ParticleSeries(out_dir) if scene.output.particles else None
        self.probe = CollisionProbe(self.dem) if scene.measure.collision else None
        self.bar = Progress(
            self.derived.nsteps * scene.dem.dt, label=scene.name,
            enabled=progress and scene.run.progress and parallel.is_root(self.comm),
        )
        start_checkpointing(self, Checkpointer(out_dir, checkpoint_every, scene.dem.dt, "dem", scene, restart,
                                               keep=checkpoint_keep) if checkpoint_every else None, restart)

    # ---- checkpoints -----------------------------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """Everything the loop needs to go on from here (fesed.runs.checkpoint)."""
        return {
            "engine": self.dem.get_state(),
            "step": self.step,
            "timers": dict(self.timers),
            "series": list(self.series.entries) if self.series else [],
            "probe": dict(vars(self.probe)) if self.probe else None,
            "rng": random_state(),
            "outside": self.outside.get_state(),
            "output_pending": self._output_pending,
        }

    def restore(self, restart: Restart) -> None:
        """Continue from a checkpoint of this run (``restart.meta["dt"]`` may differ from dem.dt)."""
        state, dt = restart.state, self.scene.dem.dt
        self.dem.set_state(state["engine"])
        self.step = int(state["step"]) if restart.meta["dt"] == dt else round(self.dem.time / dt)
        self.timers.update(state["timers"])
        if self.series is not None:
            self.series.entries = [tuple(e) for e in state["series"]]
        if self.probe is not None and state["probe"] is not None:
            vars(self.probe).update(state["probe"])
        set_random_state(state["rng"])
        self.outside.set_state(state.get("outside"))
        self._redo_output = bool(state.get("output_pending", False))

    def _checkpoint(self) -> None:
        with _timed(self.timers, "checkpoint"):
            self.ckpt.write(self.checkpoint_state(), self.step, self.dem.time, self._wall())

    def _wall(self) -> float:
        return self._wall_before + time.perf_counter() - self._wall0

    def advance(self) -> None:
        """Step to the end in chunks, writing snapshots at output steps (and checkpoints); stop at a
        blow-up."""
        dem, derived, probe = self.dem, self.derived, self.probe
        if not self.resumed or self._redo_output:
            self._output()
        tick = max(1, derived.nsteps // 100)  # progress and blow-up checks every 1 % of the run
        while self.step < derived.nsteps:
            self._consistent = False
            next_output = min((self.step // derived.output_steps + 1) * derived.output_steps, derived.nsteps)
            chunk = 1 if probe is not None and not probe.done else tick
            # an open box: the outside check at fixed steps (multiples of tick), whatever the other ends are
            target = min(next_output, self.step + chunk)
            if self.open:  # (chunks join bit for bit: the extra ends change nothing else)
                target = min(target, (self.step // tick + 1) * tick)
            if self.ckpt is not None:  # DEM.run's chunks join bit for bit, so extra boundaries change nothing
                target = min(target, self.ckpt.next_step(self.step))
            with _timed(self.timers, "stepping"):
                dem.run(target - self.step)
            self.step = target
            if probe is not None and not probe.done:
                probe.after_step(dem)
            with _timed(self.timers, "checks"):
                bad = find_blow_up(dem, self.scene.dem.max_speed)
            if bad is not None:
                self._record_blow_up(bad)
                return
            if self.open and (target % tick == 0 or target == derived.nsteps):
                try:
                    self.outside.handle(dem, beyond(dem.x, *self.box), self.step, dem.time, *self.box)
                except GrainsOutside as e:
                    self._stop_outside(e)
                    return
            if target == next_output:
                self._output()
            self._consistent = True
            if self.ckpt is not None and self.ckpt.due(self.step):
                self._checkpoint()
            self.bar.update(dem.time)
            # (under MPI a Ctrl-C may reach some ranks only: all stop at this chunk or none)
            if self.defer_interrupt and parallel.any_rank(self.comm, self.stop_requested):
                raise KeyboardInterrupt

    def _stop_outside(self, e: GrainsOutside) -> None:
        """Stop where grains were found beyond an open face (dem.outside = "error"): a consistent state."""
        self.status, self.outside_stop, self._consistent = STOPPED, e.report, True
        how = (f"go on from the final checkpoint with: fesed run --restart {self.out_dir} --set "
               f"dem.outside=remove (or reflect, freeze)" if self.ckpt is not None else
               "add walls, make the axis periodic, or set dem.outside to reflect, freeze or remove")
        e.report["restart"] = how
        e.report["message"] += f"; {how}"

    def _output(self) -> None:
        """The snapshot of an output step. The state is complete before it: a checkpoint taken when it
        fails (an I/O error, fesed.runs.control) records it as pending, and the restart writes it."""
        self._consistent, self._output_pending = True, True
        self._snapshot()
        self._output_pending = False

    def _snapshot(self) -> None:
        if self.series is not None:
            with _timed(self.timers, "output"):
                write_snapshot(self.series, self.dem)  # (distributed: gathers, checking ownership)
        elif self.comm is not None:
            self.dem.check_ownership()  # every output: each particle owned by exactly one rank

    def _record_blow_up(self, bad: dict) -> None:
        report = blow_up_report(bad, "step", self.step, self.dem.time, self.series)
        report["restart"] = instability_advice(self.out_dir, self.scene, False, self.ckpt)
        report["message"] += f"; {report['restart']}"
        self.status, self.blow_up = "blow-up", report

    def measurements(self) -> dict:
        """Final measurements: the bed slab (complete runs only) and the collision probe."""
        out = {}
        with _timed(self.timers, "measure"):
            if self.status == "ok" and self.scene.measure.slab is not None:
                out["slab"] = measure_slab(self.dem, self.scene, self.engine)
            if self.probe is not None:
                out["collision"] = self.probe.result(self.scene)
        return out

    def finish(self) -> dict:
        """Close the progress bar, measure, and write and return the summary."""
        dem, scene, derived = self.dem, self.scene, self.derived
        self.bar.close(dem.time)
        if (self.ckpt is not None and self.status in ("ok", "interrupted", STOPPED) and self._consistent
                and self.ckpt.last_step != self.step):
            self._checkpoint()  # the end (to extend the run), where Ctrl-C stopped it or grains left
        measurements = self.measurements()
        self.status = self.outside.status(self.status)
        timers = dict(self.timers)
        timers.update({f"dem.{k}": v for k, v in getattr(dem, "timers", {}).items()})
        stepping = self.timers["stepping"]
        steps = int(dem.nsteps)  # the engine's count, right even when a chunk was interrupted
        entries = self.series.entries if self.series else []
        summary = {
            "fesed_version": __version__,
            "status": self.status,
            "scene_name": scene.name,
            "kind": "dem",
            "out_dir": str(self.out_dir),
            "active": active_terms(scene),
            "n_particles": parallel.n_global(dem),
            "nsteps": steps,
            "nsteps_planned": derived.nsteps,
            "time_reached": float(dem.time),
            "dt": scene.dem.dt,
            "contact_time": derived.contact_time,
            "dt_over_tc": derived.dt_over_tc,
            "warnings": list(derived.warnings),
            "wall_time_s": time.perf_counter() - self._wall0,
            "timers_s": timers,
            "particle_steps_per_second": parallel.n_global(dem) * steps / stepping if stepping > 0 else 0.0,
            "memory_bytes": dem.memory_bytes() if hasattr(dem, "memory_bytes") else None,
            "snapshots": {
                "pvd": self.series.pvd_path.name if self.series else None,
                "count": len(entries),
                "last": entries[-1][1] if entries else None,
            },
            "measurements": measurements,
            # grains beyond an open face of the box (fesed.runs.outside); None: the box has none
            "outside": self.outside_stop or (self.outside.summary() if self.open else None),
            "platform": platform_info(),
            "threads": threads_info(scene, dem=dem.threads),
            "scene": scene.to_dict(),
        }
        if self.ckpt is not None:
            summary["checkpoints"] = self.ckpt.summary()
        if self.blow_up:
            summary["blow_up"] = self.blow_up
        if self.error:
            summary["error"] = self.error
        if self.comm is not None:
            summary["mpi"] = mpi_summary(dem)
        parallel.on_root(self.comm, write_summary, self.out_dir / "summary.json", summary)
        return summary


def mpi_summary(dem) -> dict:
    """Ranks, slab bounds [m], particles, migrations and DEM phase timers [s] per rank (collective); the
    summary's ``timers_s`` and ``memory_bytes`` are rank 0's."""
    comm = dem.comm
    per_rank = comm.allgather({"particles": int(dem.n), "ghosts": int(dem.ng), "migrated": int(dem.migrated),
                               "timers_s": dict(dem.timers)})
    return {"ranks": comm.Get_size(), "decomposition": "slabs along x", "cuts_m": dem.cuts.tolist(),
            "migrated": sum(r["migrated"] for r in per_rank), "per_rank": per_rank}
