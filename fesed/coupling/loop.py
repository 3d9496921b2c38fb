r"""The CFD-DEM coupling loop (paper section 3): one fluid step per n DEM sub-steps.

One coupling step t -> t + dt_f, :meth:`CoupledSimulation.step`::

    particles x, v  --locate-->  cells, reference coordinates          (fesed.coupling.locate)
                    --average--> eps_s, eps_s U_s, force density       (fesed.coupling.averaging, eq. 10-11)
                    --fluid-->   U_f, p at t + dt_f                    (fesed.column or fesed.fluid)
                    --evaluate-> U_f, eps_f, grad p (, vorticity) at the particles  (fesed.coupling.interpolate)
                    --forces-->  drag, lift, pressure, ... per particle (fesed.closures)
                    --dem-->     n = dt_f / dt_dem sub-steps with the fluid (+ user) force frozen in dem.f_ext

Momentum exchange. The fluid receives exactly minus the particle forces that its own equations do not
already hold (``feedback``): with SediFoam's ``-eps_f grad p`` (model A, the 1DV column) all but the
pressure-gradient force and buoyancy; with ``-grad p`` (model B) all but buoyancy (the hydrostatic part is
in neither equation; :mod:`fesed.closures.drag`). The forces computed in step k act on the grains during
[t_k, t_k+1] and are deposited into the fluid in step k+1 (explicit, staggered: SediFoam's order). So
after every step ``momentum_in_transit`` = dt_f sum(f_feedback) has reached the grains but not yet the
fluid, and fluid + particles + in-transit momentum changes only by the external forces. The averaging
conserves integrals to round-off: A_t int F_fp dx = -sum f_feedback.

Sub-cycling. ``DEM.run`` starts with a half kick that uses the force of the previous run's last step, so
a new ``f_ext`` would act half a DEM step late; :func:`set_external_force` also updates that pending force,
so each coupling interval gives the grains exactly n dt_dem f_ext.

Fluids. A fluid is any :class:`fesed.coupling.protocol.CouplingFluid` (``dt``, ``t`` [s], ``rho``, ``mu``,
``pressure_model``, ``cell_size`` [m], ``locator``, ``make_averager(params)``, ``set_particle_fields(fields)``,
``step()``, ``at_particles(location, vorticity)`` (the keyword inputs of :func:`fesed.closures.fluid_forces`),
``momentum()``, ``get_state()``, ``set_state()``) with its optional parts declared in ``capabilities``
(implicit drag, turbulence, the MPI layouts); the 1DV column and the VANS channel are the adapters of
:mod:`fesed.coupling.fluids`.

Hooks and the user's force. ``sim.add_hook("after_fluid", f)`` runs f(sim) after the fluid step (the
fluid fields at t + dt_f, the grains still at t); ``sim.add_hook("before_dem", f)`` runs f(sim) after the
grain forces of the step are computed and before the DEM sub-steps: f may read or change ``sim.forces``
(each (N, 3) array acts on the grains; those named in ``sim.feedback`` are also owed to the fluid in the
next step) or ``sim.user_force``. ``sim.user_force`` (N, 3) [N] (None: none) is the user's external force on
the grains: each step the DEM's ``f_ext`` is set to the fluid forces plus it (``grain_force()``), so over a
coupling interval it gives the grains n dt_dem user_force (the fluid does not receive it). During a coupled
run ``dem.f_ext`` itself belongs to the coupling: a value written there is replaced at the next step.

Semi-implicit drag (``CouplingConfig(implicit_drag=True)``, fluids with the capability ``IMPLICIT_DRAG``):
the drag along the fluid's implicit axes is exchanged within the step, :mod:`fesed.coupling.implicit_drag`.

Turbulent dispersion (``CouplingConfig(dispersion=TurbulentDispersion())``; RANS fluids, with the
capability ``TURBULENCE``: the 1DV column). After ``at_particles`` each grain's U_f gains the
fluctuation u' of :mod:`fesed.closures.dispersion` (k and epsilon of the closure in the grain's cell), so
the drag of the step, its implicit part included, acts on U_f + u'; the fluid's implicit term keeps the
mean u, so the exchange differs by the sum of K_p u'_x, zero on average. Each grain's normalised
fluctuation is checkpointed and travels with it between ranks.

MPI: the 1DV column with a slab-decomposed DEM (``fesed.dem.decomposition.DistributedDEM``, one slab of
grains per rank): every rank holds the whole column (its mesh on COMM_SELF) and its own grains; the deposits
are summed over the ranks (``Averager.particle_comm``), so every rank solves the same column; forces are
per grain on its owner; the coupling's per-grain state of the last step (fluid forces, diameters, densities,
added-mass history) travels with migrating grains (``DistributedDEM.carried``); sums over grains (momentum in
transit, implicit drag on the grains, grains outside) are allreduced. Every rank calls :meth:`step`
(collective). A checkpoint (:meth:`CoupledSimulation.get_state`, collective) gathers each rank's per-grain
state and the DEM's per-rank states to rank 0; :meth:`~CoupledSimulation.set_state` gives each rank its
part back (same rank count: bit for bit).

MPI, the 2D/3D channel: the mesh partitioned in the DEM's x slabs (capability ``X_SLABS``), the grains
of each rank in its local cells, :mod:`fesed.coupling.placement`.
"""
from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from contextlib import contextmanager

import numba
import numpy as np

from fesed.closures import fluid_forces, total_force
from fesed.closures.dispersion import advance_fluctuation, lagrangian_time_scale, noise
from fesed.coupling.averaging import AveragedFields, AveragingParams
from fesed.coupling.config import CouplingConfig
# the fluid adapters, re-exported for the importers of fesed.coupling.loop (fesed.runs, tests, benchmarks)
from fesed.coupling.fluids import ChannelFluid, ColumnFluid  # noqa: F401
from fesed.coupling.implicit_drag import explicit_part, implicit_grain_drag
from fesed.coupling.placement import check_local, check_slabs, located_box, wrapped_positions
from fesed.coupling.protocol import IMPLICIT_DRAG, REPLICATED_MESH, TURBULENCE, X_SLABS, check_capabilities
from fesed.runs.outside import OutsidePolicy

__all__ = ["COUPLING_TIMERS", "HOOK_POINTS", "ChannelFluid", "ColumnFluid", "CoupledSimulation", "CouplingConfig",
           "set_external_force"]

#: the timed sections of a coupling step (CoupledSimulation.timings)
COUPLING_TIMERS = ("locate", "average", "fluid", "evaluate", "forces", "dem")
#: where CoupledSimulation.add_hook may hook a callable f(sim) into a step
HOOK_POINTS = ("after_fluid", "before_dem")


def _mpi():
    from mpi4py import MPI

    return MPI


def set_external_force(dem, f: np.ndarray) -> None:
    """dem.f_ext = f, effective from the first half kick of the next ``dem.run`` (module docstring)."""
    dem.set_external_force(f)


class CoupledSimulation:
    """A fluid (a :class:`fesed.coupling.protocol.CouplingFluid`: :class:`ColumnFluid`,
    :class:`ChannelFluid`) coupled two-way to a ``fesed.dem.DEM``.

    The fluid time step must be an integer multiple n of the DEM's (``substeps``). State after each
    :meth:`step`: ``forces`` (per-particle fluid forces [N] by name, (N, 3) each, and
    ``drag_coefficient`` K [kg/s], (N,)), ``fields`` (the averaged fields of the step), ``timings``
    (wall seconds per phase, summed), ``steps``, ``n_capped_steps``, ``capped_volume`` [m^3],
    ``n_outside`` (grains outside the fluid domain in the last step: no fluid force). The user's parts
    (module docstring): ``add_hook``, ``user_force`` / ``set_user_force``, ``grain_force()``.
    """

    def __init__(self, fluid, dem, config: CouplingConfig = CouplingConfig()):
        self.fluid, self.dem, self.config = fluid, dem, config
        n = fluid.dt / dem.dt
        self.substeps = round(n)
        if self.substeps < 1 or abs(n - self.substeps) > 1e-9 * n:
            raise ValueError(f"fluid dt = {fluid.dt:g} s is not an integer multiple of the DEM dt = "
                             f"{dem.dt:g} s")
        fc = config.forces
        if "buoyancy" in fc.enabled and not np.allclose(fc.gravity, dem.gravity, rtol=1e-12, atol=0.0):
            raise ValueError(f"FluidForceConfig.gravity = {fc.gravity} differs from the DEM's "
                             f"{tuple(dem.gravity)}")
        self.feedback = config.feedback_for(fluid.pressure_model)
        self.diameter = 2.0 * np.ascontiguousarray(dem.radius)
        self.rho_s = dem.mass / (np.pi / 6.0 * self.diameter**3)
        self.comm = getattr(dem, "comm", None)  # a slab-decomposed DEM: collective steps (module docstring)
        d_max = float(self.diameter.max(initial=0.0))
        caps = check_capabilities(fluid)
        # the fluid's mesh partitioned in the DEM's slabs (module docstring)
        self.slabs = self.comm is not None and X_SLABS in caps
        if self.comm is not None:
            d_max = self.comm.allreduce(d_max, op=_mpi().MAX)
            if self.slabs:
                check_slabs(fluid, dem)
            elif REPLICATED_MESH not in caps:
                raise NotImplementedError("a distributed DEM is coupled to the 1DV column (its mesh on "
                                          "COMM_SELF, replicated on every rank) or to a channel partitioned "
                                          "in its slabs")
        params = config.averaging or AveragingParams(bandwidth=6.0 * d_max)
        self.averager = fluid.make_averager(params)
        if self.slabs:
            self.averager.distributed_particles = True
        else:
            self.averager.particle_comm = self.comm
        self.forces: dict[str, np.ndarray] = {}
        self.fields: AveragedFields | None = None
        self.timings = {p: 0.0 for p in COUPLING_TIMERS}
        self.steps = self.n_capped_steps = self.n_outside = 0
        self.first_capped: dict | None = None  # fesed.runs.stability report of the first eps_s above the cap
        self.capped_volume = 0.0
        self._history = None  # (U_f at the grains, v) of the last step: the added mass's accelerations
        self.implicit_axes: tuple[int, ...] = ()
        self.implicit_drag_exchange = np.zeros((2, 3))  # (fluid, grains) implicit drag forces, last step [N]
        # grains outside the fluid mesh (fesed.runs.outside); a reflection mirrors across its non-periodic faces
        self.outside = OutsidePolicy(config.outside, "the fluid", "coupling.outside",
                                     comm=self.comm if self.comm is not None and self.comm.Get_size() > 1
                                     else None)
        self._fluid_box = located_box(fluid.locator)
        self._zeta = None  # turbulent dispersion: each grain's normalised fluctuation (n, 3)
        self.user_force: np.ndarray | None = None  # the user's external force on the grains [N] (N, 3)
        self.hooks: dict[str, list[Callable]] = {p: [] for p in HOOK_POINTS}
        if config.dispersion is not None and TURBULENCE not in caps:
            raise ValueError(f"CouplingConfig.dispersion: {type(fluid).__name__} gives no turbulence at the "
                             f"grains (a RANS fluid does: the 1DV column; an LES resolves its eddies)")
        if config.implicit_drag:
            if IMPLICIT_DRAG not in caps:
                raise ValueError(f"CouplingConfig.implicit_drag: {type(fluid).__name__} has no implicit drag "
                                 f"term (ColumnSolver(..., implicit_drag=True) or VANSSolver(..., "
                                 f"drag_coefficient=True) has)")
            self.implicit_axes = tuple(fluid.implicit_axes)
        # implicit drag: the step's averaged K [kg/(m^3 s)] and K U_s (the Averager's drag_fields)
        self.beta = self.averager.beta if self.implicit_axes else None
        self.beta_U_s = self.averager.beta_U_s if self.implicit_axes else None

    # ---- the algorithm -----------------------------------------------------------------------------
    def step(self) -> None:
        """One coupling step t -> t + dt_f (module docstring); collective."""
        dem, fluid = self.dem, self.fluid
        if self.config.threads:
            numba.set_num_threads(self.config.threads)
        with self._timer("locate"):
            loc = self._locate_applying_policy()
        implicit = bool(self.implicit_axes)
        if implicit:
            K, U_s = self._drag_coefficients(loc), dem.v.copy()
        with self._timer("average"):
            self.fields = self.averager.average(loc, dem.radius, velocity=dem.v, force=self.feedback_force())
            if implicit:  # beta and beta U_s (fesed.coupling.implicit_drag)
                self.beta, self.beta_U_s = self.averager.drag_fields(loc, K, U_s)
        with self._timer("fluid"):
            fluid.set_particle_fields(self.fields)
            if implicit:
                fluid.set_drag_fields(self.beta, self.beta_U_s)
            fluid.step()
        self._run_hooks("after_fluid")
        with self._timer("evaluate"):
            at_grains = fluid.at_particles(loc, vorticity=self.config.forces.needs("vorticity"))
            if self.config.dispersion is not None:
                at_grains["U_f"] = at_grains["U_f"] + self._fluctuation(loc)
        with self._timer("forces"):
            self.forces = self._fluid_forces(at_grains, outside=loc.cells < 0)
            if implicit:  # the drag along the implicit axes on u_new (fesed.coupling.implicit_drag)
                on_grains = implicit_grain_drag(self.forces["drag"], K, at_grains["U_f"], U_s, self.implicit_axes)
                self.implicit_drag_exchange = np.array([fluid.implicit_drag_force(),
                                                        self._sum_over_ranks(on_grains)])
        self._run_hooks("before_dem")
        with self._timer("dem"):
            set_external_force(dem, self.grain_force())
            self._run_dem()
        self._count(loc)

    def _locate_applying_policy(self):
        """The grains' Location, after the outside policy (fesed.runs.outside) has acted on the mobile grains in
        no cell: at the start of a step they left during the previous one (collective)."""
        loc = self.fluid.locator.locate(wrapped_positions(self.dem))
        if self.slabs:
            check_local(loc, self.dem, self.comm)
        if self.outside.handle(self.dem, loc.cells < 0, self.steps, self.fluid.t, *self._fluid_box,
                               step_name="coupling step"):
            if self.outside.kept is not None:
                self._cut_grains(self.outside.kept)
            loc = self.fluid.locator.locate(wrapped_positions(self.dem))
        return loc

    def check_outside(self) -> None:
        """The outside policy at the grains' current positions (a run's end; the next step would do the
        same at its start); collective."""
        self._locate_applying_policy()

    def _cut_grains(self, keep: np.ndarray) -> None:
        """The coupling's per-grain state cut to the grains the DEM kept (``remove``)."""
        self.diameter, self.rho_s = self.diameter[keep], self.rho_s[keep]
        self.forces = {k: np.ascontiguousarray(v[keep]) for k, v in self.forces.items()}
        if self.user_force is not None:
            self.user_force = np.ascontiguousarray(self.user_force[keep])
        if self._history is not None:
            self._history = tuple(a[keep] for a in self._history)
        if self._zeta is not None:
            self._zeta = np.ascontiguousarray(self._zeta[keep])

    def _run_dem(self) -> None:
        """The n DEM sub-steps; with a distributed DEM the per-grain state of this step goes along with
        grains that migrate (DistributedDEM.carried) and is read back in the DEM's new row order."""
        dem = self.dem
        if self.comm is None:
            dem.run(self.substeps)
            return
        carried = dem.carried
        carried.clear()
        carried.update({"diameter": self.diameter, "rho_s": self.rho_s})
        carried.update({"force:" + k: v for k, v in self.forces.items()})
        if self.user_force is not None:
            carried["user_force"] = self.user_force
        if self._history is not None:
            carried["history:U_f"], carried["history:v"] = self._history
        if self._zeta is not None:
            carried["dispersion:zeta"] = self._zeta
        dem.run(self.substeps)
        self.diameter, self.rho_s = carried.pop("diameter"), carried.pop("rho_s")
        self.forces = {k[6:]: carried.pop(k) for k in sorted(carried) if k.startswith("force:")}
        if self.user_force is not None:
            self.user_force = np.ascontiguousarray(carried.pop("user_force"))
        if self._history is not None:
            self._history = (carried.pop("history:U_f"), carried.pop("history:v"))
        if self._zeta is not None:
            self._zeta = np.ascontiguousarray(carried.pop("dispersion:zeta"))
        carried.clear()

    def _fluctuation(self, loc) -> np.ndarray:
        """u' [m/s] (n, 3) each grain sees this step (fesed.closures.dispersion); zero outside the fluid."""
        disp, n = self.config.dispersion, self.dem.n
        rank = 0 if self.comm is None else self.comm.Get_rank()
        if self._zeta is None or len(self._zeta) != n:
            self._zeta = noise(disp.seed, rank, self.steps, n, stream=1)
        k, epsilon = self.fluid.turbulence_at_particles(loc)  # zero outside the fluid
        T_L = lagrangian_time_scale(k, epsilon, disp.time_scale)
        return advance_fluctuation(self._zeta, k, T_L, self.fluid.dt, noise(disp.seed, rank, self.steps, n))

    def _sum_over_ranks(self, value):
        return value if self.comm is None else self.comm.allreduce(value, op=_mpi().SUM)

    # ---- the user's hooks and force ----------------------------------------------------------------
    def add_hook(self, when: str, hook: Callable) -> Callable:
        """Run ``hook(sim)`` at ``when`` of every step: "after_fluid" (after the fluid step, before the
        fields are evaluated at the grains) or "before_dem" (after the grain forces, before the DEM
        sub-steps: it may change ``forces`` or ``user_force``); hooks run in the order added. Returns hook."""
        if when not in HOOK_POINTS:
            raise ValueError(f"add_hook: when = {when!r}: one of {HOOK_POINTS}")
        if not callable(hook):
            raise ValueError(f"add_hook: {hook!r} is not callable")
        self.hooks[when].append(hook)
        return hook

    def remove_hook(self, when: str, hook: Callable) -> None:
        """Remove a hook added by :meth:`add_hook` (ValueError if it is not there)."""
        self.hooks[when].remove(hook)

    def _run_hooks(self, when: str) -> None:
        for hook in self.hooks[when]:
            hook(self)

    def set_user_force(self, force) -> None:
        """The user's external force on the grains [N]: (N, 3), (3,) (the same on every grain), or None
        (none). Added to the fluid forces in the DEM's f_ext from the next DEM sub-steps on (module
        docstring); it follows the grains through MPI migrations, removals and checkpoints."""
        if force is None:
            self.user_force = None
            return
        f = np.asarray(force, dtype=np.float64)
        if f.shape == (3,):
            f = np.tile(f, (self.dem.n, 1))
        if f.shape != (self.dem.n, 3) or not np.all(np.isfinite(f)):
            raise ValueError(f"set_user_force: a finite (N, 3) or (3,) array [N], N = {self.dem.n}; got shape "
                             f"{f.shape}")
        self.user_force = np.ascontiguousarray(f)

    def grain_force(self) -> np.ndarray:
        """The external force the grains get over the DEM sub-steps of this step [N] (N, 3): the sum of
        ``forces`` plus ``user_force``."""
        total = total_force(self.forces)
        if self.user_force is not None:
            total += self.user_force
        return total

    def run(self, until: float | None = None, *, steps: int | None = None, callback=None) -> int:
        """Step until the fluid time reaches ``until`` [s] (within dt_f / 1000) or for ``steps`` steps;
        callback(self) after each step. Returns the steps taken."""
        if (until is None) == (steps is None):
            raise ValueError("run: give exactly one of until and steps")
        n = steps if steps is not None else max(0, math.ceil((until - self.fluid.t) / self.fluid.dt - 1e-3))
        for _ in range(n):
            self.step()
            if callback is not None:
                callback(self)
        return n

    # ---- the phases' details -------------------------------------------------------------------------
    def feedback_force(self) -> np.ndarray:
        """Sum of the feedback forces of the last step [N] (N, 3) (zeros before the first); with implicit
        drag without the drag's implicit components (exchanged within the step, module docstring)."""
        out = np.zeros((self.dem.n, 3))
        for name in self.feedback:
            if name in self.forces:
                if name == "drag" and self.implicit_axes:
                    out += explicit_part(self.forces[name], self.implicit_axes)
                else:
                    out += self.forces[name]
        return out

    def _drag_coefficients(self, loc) -> np.ndarray:
        """K_p [kg/s] for the implicit drag: the last step's, or before the first the drag law's at the
        current fluid state (zero for grains outside the fluid)."""
        K = self.forces.get("drag_coefficient")
        if K is None or len(K) != self.dem.n:
            at = self.fluid.at_particles(loc, vorticity=self.config.forces.needs("vorticity"))
            K = self._fluid_forces(at, outside=loc.cells < 0)["drag_coefficient"]
            self.forces = {}  # not the forces of a step
        K = np.array(K, dtype=float)
        K[loc.cells < 0] = 0.0
        return K

    def _fluid_forces(self, at: dict, outside: np.ndarray) -> dict[str, np.ndarray]:
        dem, fc = self.dem, self.config.forces
        extra = {}
        if fc.added_mass:
            extra = self._accelerations(at["U_f"])
        if fc.lubrication or fc.needs("x"):
            extra.update(x=dem.x, walls=dem.walls)
        forces = fluid_forces(fc, d=self.diameter, U_s=dem.v, rho_f=self.fluid.rho, mu_f=self.fluid.mu,
                              rho_s=self.rho_s, drag_coefficient=fc.drag is not None, out=self.forces,
                              **at, **extra)
        if outside.any():  # grains outside the fluid (e.g. above a column's top) feel no fluid force
            for arr in forces.values():
                arr[outside] = 0.0
        return forces

    def _accelerations(self, U_f: np.ndarray) -> dict[str, np.ndarray]:
        """DU_f/Dt along the grain paths and the grains' acceleration over the last coupling step."""
        v = self.dem.v.copy()
        if self._history is None:
            self._history = (U_f.copy(), v)
        (U_old, v_old), dt = self._history, self.fluid.dt
        self._history = (U_f.copy(), v)
        return {"DU_f_Dt": (U_f - U_old) / dt, "a_s": (v - v_old) / dt}

    def _count(self, loc) -> None:
        self.steps += 1
        self.n_outside = int(self._sum_over_ranks(int(np.count_nonzero(loc.cells < 0))))
        if self.fields.n_capped:
            if not self.n_capped_steps:
                from fesed.runs.stability import eps_s_cap

                report = eps_s_cap(self.averager, self.fields).at(self.steps, self.fluid.t)
                first, message = report.to_dict(), report.message
                if self.slabs:  # the report of the rank with the largest eps_s (collective)
                    peak = self.averager.eps_s_peak
                    cand = self.comm.allgather((-math.inf if peak is None else peak[0], first, message))
                    _, first, message = max(cand, key=lambda c: c[0])
                self.first_capped = first
                warnings.warn(f"coupling step {self.steps}: eps_s capped at {self.averager.params.cap} on "
                              f"{self.fields.n_capped} dofs (counted in summary()); {message}",
                              stacklevel=3)
            self.n_capped_steps += 1
            self.capped_volume += self.fields.capped_volume

    @contextmanager
    def _timer(self, phase: str):
        t0 = time.perf_counter()
        yield
        self.timings[phase] += time.perf_counter() - t0

    # ---- checkpoint ----------------------------------------------------------------------------------
    def get_state(self) -> dict:
        """The coupling's own state between steps (the last step's forces and drag coefficients, the added
        mass's history, counters, timers) with the fluid's (``fluid.get_state()``) and the DEM's.

        With a distributed DEM (collective): the per-grain part (forces, history, diameters, densities: in
        each rank's row order) of every rank as the list "ranks" and the DEM's gathered state, on rank 0
        (the fluid, counters and timers are rank 0's: the column is the same on every rank)."""
        grains = {"forces": {k: v.copy() for k, v in self.forces.items()},
                  "history": None if self._history is None else tuple(a.copy() for a in self._history),
                  "dispersion_zeta": None if self._zeta is None else self._zeta.copy()}
        if self.user_force is not None:  # absent otherwise: the checkpoints of runs without one unchanged
            grains["user_force"] = self.user_force.copy()
        if self.comm is not None:
            grains.update(diameter=self.diameter.copy(), rho_s=self.rho_s.copy())
            grains = {"ranks": self.comm.gather(grains, root=0)}
        return {
            **grains,
            "implicit_drag_exchange": self.implicit_drag_exchange.copy(),
            "counters": {"steps": self.steps, "n_capped_steps": self.n_capped_steps,
                         "n_outside": self.n_outside, "capped_volume": self.capped_volume},
            "outside": self.outside.get_state(),
            "timings": dict(self.timings),
            "averager": {"iterations": self.averager.iterations, "timings": dict(self.averager.timings)},
            "fluid": self.fluid.get_state(),
            "dem": self.dem.get_state(),
        }

    def set_state(self, state: dict) -> None:
        """Continue from ``get_state()`` of a simulation built from the same scene; ``fields`` stays None
        until the next step averages again."""
        self.dem.set_state(state["dem"])
        self.fluid.set_state(state["fluid"])
        grains = state
        if self.comm is not None:  # this rank's part (the DEM has checked the rank count)
            grains = state["ranks"][self.comm.Get_rank()]
            self.diameter, self.rho_s = np.array(grains["diameter"]), np.array(grains["rho_s"])
        elif len(self.diameter) != self.dem.n:  # grains were removed (fesed.runs.outside): as in __init__
            self.diameter = 2.0 * np.ascontiguousarray(self.dem.radius)
            self.rho_s = self.dem.mass / (np.pi / 6.0 * self.diameter**3)
        self.forces = {k: np.array(v) for k, v in grains["forces"].items()}
        hist = grains["history"]
        self._history = None if hist is None else tuple(np.array(a) for a in hist)
        zeta = grains.get("dispersion_zeta")
        self._zeta = None if zeta is None else np.array(zeta, dtype=float)
        user = grains.get("user_force")
        self.user_force = None if user is None else np.array(user, dtype=float)
        self.implicit_drag_exchange = np.array(state["implicit_drag_exchange"])
        c = state["counters"]
        self.steps, self.n_capped_steps, self.n_outside = c["steps"], c["n_capped_steps"], c["n_outside"]
        self.capped_volume = float(c["capped_volume"])
        self.outside.set_state(state.get("outside"))
        self.timings.update(state["timings"])
        self.averager.iterations = state["averager"]["iterations"]
        self.averager.timings.update(state["averager"]["timings"])
        self.fields = None

    # ---- diagnostics ---------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Fluid time [s]."""
        return self.fluid.t

    @property
    def momentum_in_transit(self) -> np.ndarray:
        """dt_f sum of the last feedback forces [kg m/s] (3,): given to the grains, owed to the fluid."""
        return self.fluid.dt * self._sum_over_ranks(self.feedback_force().sum(axis=0))

    def particle_momentum(self) -> np.ndarray:
        """sum m v of the mobile grains [kg m/s] (3,)."""
        return self.dem.momentum()

    def particle_forces(self) -> dict[str, np.ndarray]:
        """Copies of the per-particle force components of the last step [N] (for output)."""
        return {k: v.copy() for k, v in self.forces.items()}

    def timing_table(self) -> dict[str, float]:
        """Wall seconds per phase and their share of the total."""
        total = sum(self.timings.values())
        out = dict(self.timings)
        out["total"] = total
        out.update({f"{p}_share": (self.timings[p] / total if total else 0.0) for p in COUPLING_TIMERS})
        return out

    def summary(self) -> str:
        """Start-up physics checks and the counters, as text."""
        dem, fl, p = self.dem, self.fluid, self.averager.params
        d = float(self.diameter.max())
        tau_p = float(np.min(self.rho_s)) * d**2 / (18.0 * fl.mu)
        lines = [f"CFD-DEM coupling: {type(fl).__name__}, {dem.n} grains, fluid dt = {fl.dt:.3g} s, "
                 f"{self.substeps} DEM sub-steps of {dem.dt:.3g} s (t_c/{dem.contact_time() / dem.dt:.3g})",
                 f"  Stokes response time tau_p = {tau_p:.3g} s = {tau_p / fl.dt:.3g} fluid steps; bandwidth "
                 f"b = {p.bandwidth:.3g} m = {p.bandwidth / d:.3g} d = {p.bandwidth / fl.cell_size:.3g} h",
                 f"  forces {', '.join(self.config.forces.enabled)}; fed back to the fluid (model "
                 f"{fl.pressure_model}): {', '.join(self.feedback) or 'none'}",
                 f"  steps {self.steps}; eps_s capped in {self.n_capped_steps} steps "
                 f"({self.capped_volume:.3g} m^3 removed); grains outside the fluid: {self.n_outside}; "
                 f"policy {self.outside.policy}, {self.outside.count} handled"]
        return "\n".join(lines)
