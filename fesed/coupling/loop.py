r"""The CFD-DEM coupling loop (paper section 3): one fluid step per n DEM sub-steps.

One coupling step t -> t + dt_f, :meth:`CoupledSimulation.step`::

    particles x, v  --locate-->  cells, reference coordinates          (fesed.coupling.locate)
                    --average--> eps_s, eps_s U_s, force density       (fesed.coupling.averaging, eq. 10-11)
                    --fluid-->   U_f, p at t + dt_f                    (fesed.column or fesed.fluid)
                    --evaluate-> U_f, eps_f, grad p (, vorticity) at the particles  (fesed.coupling.interpolate)
                    --forces-->  drag, lift, pressure, ... per particle (fesed.closures)
                    --dem-->     n = dt_f / dt_dem sub-steps with the fluid force frozen in dem.f_ext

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

Fluids. :class:`ColumnFluid` wraps the 1DV :class:`~fesed.column.ColumnSolver` (horizontally homogeneous:
particles located by height, horizontal average then vertical filter; the vertical fluid velocity from
the mixture continuity eps_f v_f + eps_s v_s = q and the vertical pressure gradient from the quasi-static
vertical momentum balance eps_f dp/dy = F_fp,y; the x exchange goes to the solved momentum, the y one to
that pressure and on to the bed, the z one nowhere: the column has no mean z momentum);
:class:`ChannelFluid` the 2D/3D :class:`~fesed.fluid.VANSSolver` (in 2D the z exchange is dropped too).
Both present the same small surface to the loop, which is all a new fluid needs: ``dt``, ``t`` [s],
``rho``, ``mu``, ``pressure_model``, ``cell_size`` [m], ``locator``, ``make_averager(params)``,
``set_particle_fields(fields)``, ``step()``, ``at_particles(location, vorticity)`` (the keyword inputs of
:func:`fesed.closures.fluid_forces`) and ``momentum()``.

Semi-implicit drag (``CouplingConfig(implicit_drag=True)``; the 1DV column, along x, built with
``ColumnSolver(..., implicit_drag=True)``; the VANS channel, along its dim axes, built with
``VANSSolver(..., drag_coefficient=True)``; the column case is the tested one). Explicit drag
feedback is unstable once dt_f exceeds about twice the fluid's drag relaxation time rho_f eps_f / beta, which
at dense packing (eps_s ~ 0.5) is a fraction of a millisecond. With the option, step k (t_k -> t_k+1):

1. K_p [kg/s]: the drag coefficients of the previous step (``forces["drag_coefficient"]``; before the first
   step the drag law at the current fluid state), U_s,p = dem.v at t_k;
2. deposited and filtered like the other fields: beta = sum K_p w_p / V [kg/(m^3 s)] and beta U_s, where
   A int beta dy = sum K_p and A int beta U_s dy = sum K_p U_s,p to round-off;
3. the fluid solves with the implicit term + (beta/rho_f)(u - U_s) (forms.column, forms.vans): its momentum
   receives dt_f A int (beta U_s - beta u_new) dx in this step along the implicit axes (the column: x; the
   channel: its dim axes); those drag components are left out of the explicit feedback
   (``feedback_force``), so no drag momentum is in transit;
4. the grains receive, over the n DEM sub-steps that follow, the drag K_p (u_new(x_p) - U_s,p) along those
   axes, u_new the velocity just solved, at their positions of step 1 (the other components and forces as
   usual: in the column the y drag is still explicit, to the vertical pressure).

Bookkeeping: the U_s parts cancel exactly (to round-off): A int beta U_s dy = sum K_p U_s,p. The u_new parts,
A int beta u_new dy against sum K_p u_new(x_p), agree only to interpolation accuracy: they differ by the
filter (bandwidth b) and the P1-deposit/P2-velocity mismatch, O((b^2 + h^2) d^2u/dy^2) relative; they are
equal where u_new is uniform over the filter width. ``implicit_drag_exchange`` holds both, rows (fluid,
grains), (2, 3) [N], of the last step (zero along the axes not implicit).

Turbulent dispersion (``CouplingConfig(dispersion=TurbulentDispersion())``; RANS fluids, which give
``turbulence_at_particles(location)``: the 1DV column). After ``at_particles`` each grain's U_f gains the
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

MPI, the 2D/3D channel: the mesh partitioned in the DEM's x slabs (``fesed.fluid.mesh.x_slab_partition``:
rank r owns the cell columns of its slab and holds the columns within the DEM skin beyond each face,
periodically across the x faces, as ghost cells; the DEM built with the same fixed cuts,
``DistributedDEM(cuts=...)``, as :func:`fesed.runs.coupled.build_simulation` does). A grain moves less than
half the skin out of its slab between two migrations, so every rank's grains lie in its local cells: they are
located on the rank's part of the global lattice (``fesed.coupling.locate``, -1 elsewhere; a grain in no local cell
stops the run with an error), deposited into the local dofs of owned and ghost cells and the ghost rows
summed into their owners (``Averager.distributed_particles``), the fields evaluated there (their ghost
values updated after each solve); sums over grains are allreduced as for the column, integrals over the
fluid (momentum, implicit drag) assembled over the owned cells and allreduced. A checkpoint adds each rank's
fluid arrays with a key of its part of the mesh (``VANSSolver.get_state``): it restarts on as many ranks.
"""
from __future__ import annotations

import math
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field

import numba
import numpy as np
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.coupling.averaging import Averager, AveragedFields, AveragingParams, constraint_for_domain, transfer
from fesed.closures import FluidForceConfig, fluid_forces, total_force
from fesed.closures.dispersion import TurbulentDispersion, advance_fluctuation, lagrangian_time_scale, noise
from fesed.coupling.interpolate import FieldEvaluator, gradient_to_particle_frame, vector_to_particle_frame
from fesed.coupling.interpolate import vorticity as curl
from fesed.coupling.locate import locator_for_domain, make_locator
from fesed.runs.outside import POLICIES as OUTSIDE_POLICIES
from fesed.runs.outside import OutsidePolicy

#: the timed sections of a coupling step (CoupledSimulation.timings)
COUPLING_TIMERS = ("locate", "average", "fluid", "evaluate", "forces", "dem")


@dataclass(frozen=True)
class CouplingConfig:
    """What the coupling computes; SI units.

    forces: the fluid forces on the grains (drag law, lift, pressure, buoyancy, ...).
    averaging: the diffusion averaging (None: bandwidth 6 d_max, SediFoam's choice).
    feedback: names of the forces returned to the fluid (None: by the fluid's pressure model, see the
        module docstring); must be active in ``forces``.
    threads: Numba threads of the locate / evaluate kernels, set at every step (None: leave Numba's
        setting); 1 is fastest below a few thousand grains, where waking a thread pool costs more than
        the work (milliseconds on a loaded machine).
    """

    forces: FluidForceConfig = field(default_factory=FluidForceConfig)
    averaging: AveragingParams | None = None
    feedback: tuple[str, ...] | None = None
    threads: int | None = None
    implicit_drag: bool = False
    #: stochastic turbulent dispersion of the grains by a RANS fluid (fesed.closures.dispersion); None: off
    dispersion: TurbulentDispersion | None = None
    #: what happens to a mobile grain found outside the fluid mesh (fesed.runs.outside): "error" (the step
    #: raises fesed.runs.outside.GrainsOutside), "reflect", "freeze" or "remove"
    outside: str = "error"

    def __post_init__(self):
        if not isinstance(self.forces, FluidForceConfig):
            raise ValueError(f"CouplingConfig.forces = {self.forces!r}: expected a FluidForceConfig")
        if self.averaging is not None and not isinstance(self.averaging, AveragingParams):
            raise ValueError(f"CouplingConfig.averaging = {self.averaging!r}: expected AveragingParams or None")
        if self.threads is not None and (not isinstance(self.threads, int) or self.threads < 1):
            raise ValueError(f"CouplingConfig.threads = {self.threads!r}: an integer >= 1 or None")
        if self.feedback is not None:
            object.__setattr__(self, "feedback", tuple(self.feedback))
        if self.outside not in OUTSIDE_POLICIES:
            raise ValueError(f"CouplingConfig.outside = {self.outside!r}: one of {OUTSIDE_POLICIES}")
        if self.implicit_drag and self.forces.drag is None:
            raise ValueError("CouplingConfig.implicit_drag needs a drag law in forces")
        if self.dispersion is not None:
            if not isinstance(self.dispersion, TurbulentDispersion):
                raise ValueError(f"CouplingConfig.dispersion = {self.dispersion!r}: expected a "
                                 f"TurbulentDispersion or None")
            if self.forces.drag is None:
                raise ValueError("CouplingConfig.dispersion needs a drag law in forces (u' acts through the "
                                 "drag)")


    def feedback_for(self, pressure_model: str) -> tuple[str, ...]:
        """The forces returned to a fluid with pressure model "A" (eps_f grad p) or "B" (grad p)."""
        on = self.forces.enabled
        if self.feedback is not None:
            missing = [f for f in self.feedback if f not in on]
            if missing:
                raise ValueError(f"CouplingConfig.feedback = {self.feedback!r}: {missing} not active in "
                                 f"forces (active: {on})")
            return tuple(self.feedback)
        held = {"A": ("pressure", "buoyancy"), "B": ("buoyancy",)}[pressure_model]
        return tuple(f for f in on if f not in held)


def _mpi():
    from mpi4py import MPI

    return MPI


def _wrapped_positions(dem) -> np.ndarray:
    """dem.x [m] with the periodic axes wrapped into the box. The DEM wraps only at neighbour-list rebuilds,
    so between them a grain that crossed a periodic face sits outside the box; a locator that is not
    periodic along that axis (the 1DV column along y) would miss it and drop it from the deposit."""
    x, lo, hi = dem.x, dem.lo, dem.hi
    axes = [a for a in range(3) if dem.periodic[a] and (np.any(x[:, a] < lo[a]) or np.any(x[:, a] >= hi[a]))]
    if not axes:
        return x
    x = x.copy()
    for a in axes:
        x[:, a] = lo[a] + np.mod(x[:, a] - lo[a], hi[a] - lo[a])
    return x


def _located_box(locator) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) [m] (3,) of the fluid mesh along the particle axes it bounds (its non-periodic located
    axes; -inf / +inf along the others): the faces a reflected grain is mirrored across."""
    lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
    for a, ax in enumerate(locator.axes):
        if not locator.periodic[a]:
            lo[ax], hi[ax] = locator.lo[a], locator.hi[a]
    return lo, hi


def _check_slabs(fluid, dem) -> None:
    """ValueError (on every rank) unless the channel's mesh is partitioned in the DEM's x slabs over the
    same ranks (fesed.fluid.mesh.x_slab_partition, DistributedDEM(cuts=...))."""
    cuts = getattr(fluid.domain, "x_cuts", None)
    comm = dem.comm
    if cuts is None or fluid.domain.mesh.comm.Get_size() != comm.Get_size():
        raise ValueError("a distributed DEM with the channel needs the channel mesh partitioned in x slabs "
                         "over the DEM's ranks (build it within fesed.fluid.mesh.x_slab_partition, as "
                         "fesed.runs.coupled.build_simulation does)")
    mine = np.asarray(dem.cuts[1:-1], dtype=float)
    tol = 1e-12 * float(cuts[-1] - cuts[0])
    if not np.allclose(mine, np.asarray(cuts[1:-1], dtype=float), rtol=0.0, atol=tol):
        raise ValueError(f"the DEM's slab cuts {mine.tolist()} differ from the channel mesh's "
                         f"{np.asarray(cuts[1:-1]).tolist()} (give the DEM the mesh's cuts: "
                         f"DistributedDEM(cuts=...))")


def _check_local(loc, dem, comm) -> None:
    """RuntimeError on every rank if a rank's grain inside the channel lies in none of its local cells (it
    moved farther out of its slab than the ghost columns reach)."""
    missing = int(comm.allreduce(loc.n_not_local, op=_mpi().SUM))
    if missing:
        raise RuntimeError(f"coupled channel under MPI: {missing} grain(s) in no local cell of their rank's "
                           f"mesh (farther from their slab than the ghost cell columns; x slab cuts "
                           f"{np.asarray(dem.cuts).tolist()})")


def set_external_force(dem, f: np.ndarray) -> None:
    """dem.f_ext = f, effective from the first half kick of the next ``dem.run`` (module docstring)."""
    dem.set_external_force(f)


class CoupledSimulation:
    """A fluid (:class:`ColumnFluid` or :class:`ChannelFluid`) coupled two-way to a ``fesed.dem.DEM``.

    The fluid time step must be an integer multiple n of the DEM's (``substeps``). State after each
    :meth:`step`: ``forces`` (per-particle fluid forces [N] by name, (N, 3) each, and
    ``drag_coefficient`` K [kg/s], (N,)), ``fields`` (the averaged fields of the step), ``timings``
    (wall seconds per phase, summed), ``steps``, ``n_capped_steps``, ``capped_volume`` [m^3],
    ``n_outside`` (grains outside the fluid domain in the last step: no fluid force).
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
        # the channel's mesh partitioned in the DEM's slabs (module docstring)
        self.slabs = self.comm is not None and isinstance(fluid, ChannelFluid)
        if self.comm is not None:
            d_max = self.comm.allreduce(d_max, op=_mpi().MAX)
            if self.slabs:
                _check_slabs(fluid, dem)
            elif not isinstance(fluid, ColumnFluid) or fluid.mesh.comm.Get_size() != 1:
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
        self._fluid_box = _located_box(fluid.locator)
        self._zeta = None  # turbulent dispersion: each grain's normalised fluctuation (n, 3)
        if config.dispersion is not None and not hasattr(fluid, "turbulence_at_particles"):
            raise ValueError(f"CouplingConfig.dispersion: {type(fluid).__name__} gives no turbulence at the "
                             f"grains (a RANS fluid does: the 1DV column; an LES resolves its eddies)")
        if config.implicit_drag:
            if not getattr(fluid, "supports_implicit_drag", False):
                raise ValueError(f"CouplingConfig.implicit_drag: {type(fluid).__name__} has no implicit drag "
                                 f"term (ColumnSolver(..., implicit_drag=True) or VANSSolver(..., "
                                 f"drag_coefficient=True) has)")
            self.implicit_axes = tuple(fluid.implicit_axes)
            self.beta = fem.Function(self.averager.V, name="beta")                 # [kg/(m^3 s)]
            self.beta_U_s = fem.Function(self.averager.V_vector, name="beta_U_s")  # [kg/(m^2 s^2)]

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
            if implicit:  # beta and beta U_s (module docstring)
                avg = self.averager
                phi = avg._average(loc, np.column_stack([K, K[:, None] * avg._components(U_s)]))
                avg._store(self.beta, phi[:, :1])
                avg._store(self.beta_U_s, phi[:, 1:])
        with self._timer("fluid"):
            fluid.set_particle_fields(self.fields)
            if implicit:
                fluid.set_drag_fields(self.beta, self.beta_U_s)
            fluid.step()
        with self._timer("evaluate"):
            at_grains = fluid.at_particles(loc, vorticity=self.config.forces.lift)
            if self.config.dispersion is not None:
                at_grains["U_f"] = at_grains["U_f"] + self._fluctuation(loc)
        with self._timer("forces"):
            self.forces = self._fluid_forces(at_grains, outside=loc.cells < 0)
            if implicit:
                ax = list(self.implicit_axes)
                drag = self.forces["drag"]
                drag[:, ax] = K[:, None] * (at_grains["U_f"][:, ax] - U_s[:, ax])
                grains = np.zeros(3)
                grains[ax] = self._sum_over_ranks(drag[:, ax].sum(axis=0))
                self.implicit_drag_exchange = np.array([fluid.implicit_drag_force(), grains])
        with self._timer("dem"):
            set_external_force(dem, total_force(self.forces))
            self._run_dem()
        self._count(loc)

    def _locate_applying_policy(self):
        """The grains' Location, after the outside policy (fesed.runs.outside) has acted on the mobile grains in
        no cell: at the start of a step they left during the previous one (collective)."""
        loc = self.fluid.locator.locate(_wrapped_positions(self.dem))
        if self.slabs:
            _check_local(loc, self.dem, self.comm)
        if self.outside.handle(self.dem, loc.cells < 0, self.steps, self.fluid.t, *self._fluid_box,
                               step_name="coupling step"):
            if self.outside.kept is not None:
                self._cut_grains(self.outside.kept)
            loc = self.fluid.locator.locate(_wrapped_positions(self.dem))
        return loc

    def check_outside(self) -> None:
        """The outside policy at the grains' current positions (a run's end; the next step would do the
        same at its start); collective."""
        self._locate_applying_policy()

    def _cut_grains(self, keep: np.ndarray) -> None:
        """The coupling's per-grain state cut to the grains the DEM kept (``remove``)."""
        self.diameter, self.rho_s = self.diameter[keep], self.rho_s[keep]
        self.forces = {k: np.ascontiguousarray(v[keep]) for k, v in self.forces.items()}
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
        if self._history is not None:
            carried["history:U_f"], carried["history:v"] = self._history
        if self._zeta is not None:
            carried["dispersion:zeta"] = self._zeta
        dem.run(self.substeps)
        self.diameter, self.rho_s = carried.pop("diameter"), carried.pop("rho_s")
        self.forces = {k[6:]: carried.pop(k) for k in sorted(carried) if k.startswith("force:")}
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
                    f = self.forces[name].copy()
                    f[:, list(self.implicit_axes)] = 0.0
                    out += f
                else:
                    out += self.forces[name]
        return out

    def _drag_coefficients(self, loc) -> np.ndarray:
        """K_p [kg/s] for the implicit drag: the last step's, or before the first the drag law's at the
        current fluid state (zero for grains outside the fluid)."""
        K = self.forces.get("drag_coefficient")
        if K is None or len(K) != self.dem.n:
            at = self.fluid.at_particles(loc, vorticity=self.config.forces.lift)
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
        if fc.lubrication:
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


class ColumnFluid:
    """The 1DV column (:class:`fesed.column.ColumnSolver`) as the coupling's fluid.

    area: horizontal area A of the column [m^2] (that of the DEM box); q: superficial mixture velocity
    eps_f v_f + eps_s v_s, upward [m/s] (0: closed bottom; > 0: a fluidized bed's inflow).
    The solver's own physics is the x momentum (``u``); ``v_f`` [m/s] and the dynamic vertical pressure
    gradient ``dpdy`` [Pa/m] (hydrostatics excluded: buoyancy is a force of its own) are P1 Functions set
    after each step from the averaged fields, as the module docstring describes. Model A.
    With ``ColumnConfig.grain_velocity = "filtered"`` the grains see the x velocity smoothed by the
    coupling's own filter (its adjoint: the grains' implicit drag then balances the fluid's, see there).
    """

    pressure_model = "A"
    implicit_axes = (0,)   # the implicit drag acts on the solved x momentum

    def __init__(self, solver, area: float, q: float = 0.0):
        self.solver, self.area, self.q = solver, float(area), float(q)
        self.supports_implicit_drag = bool(getattr(solver, "implicit_drag", False))
        if self.supports_implicit_drag:
            self._implicit_form = fem.form((solver.beta_U_s - solver.beta * solver.u) * ufl.dx)
        cfg = solver.config
        self.rho, self.mu, self.dt = cfg.rho, cfg.rho * cfg.nu, solver.dt
        self.mesh = solver.mesh
        self.locator = make_locator(self.mesh)  # axes (1,): located by height
        self.cell_size = float(np.min(self.locator.mesh_data.volume))
        Q = solver.Q
        self.v_f, self.dpdy = fem.Function(Q, name="v_f"), fem.Function(Q, name="dpdy")
        md = self.locator.mesh_data
        self._eval = {k: FieldEvaluator(f, md) for k, f in
                      (("u", solver.u), ("v", self.v_f), ("eps", solver.eps_f), ("dpdy", self.dpdy))}
        self._momentum_form = fem.form(solver.eps_f * solver.u * ufl.dx)
        self._averager = None  # set by make_averager; filters u for grain_velocity = "filtered"
        if getattr(cfg, "grain_velocity", "point") == "filtered":
            self._u_filtered = fem.Function(Q, name="u_filtered")
            self._eval["u_filtered"] = FieldEvaluator(self._u_filtered, md)
        self._fy, self._flux_y = np.zeros(len(self.v_f.x.array)), np.zeros(len(self.v_f.x.array))

    @property
    def t(self) -> float:
        return self.solver.t

    def make_averager(self, params: AveragingParams) -> Averager:
        """The Averager on the column's P1 space (horizontal average, then the vertical filter)."""
        self._averager = Averager(self.solver.Q, self.locator, params, transverse_measure=self.area,
                                  vector_axes=(0, 1, 2))
        return self._averager

    def set_particle_fields(self, f: AveragedFields) -> None:
        """eps_f and F_fp,x into the solver; flux and force y components kept for the vertical closure."""
        s = self.solver
        s.eps_f.x.array[:] = f.eps_f.x.array
        force = f.force.x.array.reshape(-1, 3)
        s.F_fp.x.array[:] = -force[:, 0]
        self._fy = -force[:, 1]
        self._flux_y = f.flux.x.array.reshape(-1, 3)[:, 1].copy()

    def set_drag_fields(self, beta: fem.Function, beta_U_s: fem.Function) -> None:
        """beta [kg/(m^3 s)] and beta U_s (vector, on the Averager's spaces; x used) for the implicit drag."""
        self.solver.beta.x.array[:] = beta.x.array
        self.solver.beta_U_s.x.array[:] = beta_U_s.x.array.reshape(len(beta.x.array), -1)[:, 0]

    def implicit_drag_force(self) -> np.ndarray:
        """A int (beta U_s - beta u) dy the implicit drag on the fluid [N], (x, 0, 0)."""
        return np.array([self.area * fem.assemble_scalar(self._implicit_form), 0.0, 0.0])

    def step(self) -> None:
        """The column's step, then v_f = (q - eps_s v_s) / eps_f and dp/dy = F_fp,y / eps_f."""
        self.solver.step()
        eps = self.solver.eps_f.x.array
        self.v_f.x.array[:] = (self.q - self._flux_y) / eps
        self.dpdy.x.array[:] = self._fy / eps

    def dpdx(self, t: float) -> float:
        """Driving pressure gradient dp/dx [Pa/m] at t: the config's, or for the wave -rho du_inf/dt (the
        analytic derivative; the column's own BDF derivative of u_inf differs by O(dt^2)) plus rho times
        the free-stream control's correction of the last step (ColumnConfig.forcing_control)."""
        cfg = self.solver.config
        if cfg.period is None:
            return float(cfg.dpdx(t) if callable(cfg.dpdx) else cfg.dpdx)
        w = cfg.omega
        wave = -cfg.rho * (cfg.u1 * w * math.cos(w * t) + 2.0 * cfg.u2 * w * math.sin(2.0 * w * t))
        return wave + cfg.rho * self.solver.forcing_correction

    def at_particles(self, loc, vorticity: bool = False) -> dict:
        """U_f, eps_f, grad_p (dynamic), grad_p_mean (the drive) and, if asked, the vorticity at the
        grains (fill values outside the column; the loop zeroes their forces)."""
        ev, n = self._eval, len(loc)
        U, gp = np.zeros((n, 3)), np.zeros((n, 3))
        out = {"U_f": U, "grad_p": gp, "grad_p_mean": np.array([self.dpdx(self.t), 0.0, 0.0])}
        if vorticity:
            u, du = ev["u"].values_and_gradients(loc, fill=0.0)
            om = np.zeros((n, 3))
            om[:, 2] = -du[:, 0, 0]               # curl (u(y), 0, 0) = (0, 0, -du/dy)
            out["vorticity"] = om
        else:
            u = ev["u"].values(loc, fill=0.0)
        U[:, 0] = u[:, 0] if "u_filtered" not in ev else self._filtered_u(loc)
        U[:, 1] = ev["v"].values(loc, fill=0.0)[:, 0]
        gp[:, 1] = ev["dpdy"].values(loc, fill=0.0)[:, 0]
        out["eps_f"] = np.ascontiguousarray(ev["eps"].values(loc, fill=1.0)[:, 0])
        return out

    def turbulence_at_particles(self, loc) -> tuple[np.ndarray, np.ndarray]:
        """k [m^2/s^2] and epsilon [m^2/s^3] of the column's closure at the grains (the value of the cell
        each grain is in; zero outside the column), for the turbulent dispersion."""
        k_c, eps_c = self.solver.turbulence_by_cell()
        cells = np.asarray(loc.cells)
        inside = cells >= 0
        k, eps = np.zeros(len(cells)), np.zeros(len(cells))
        k[inside], eps[inside] = k_c[cells[inside]], eps_c[cells[inside]]
        return k, eps

    def _filtered_u(self, loc) -> np.ndarray:
        """u (its P1 interpolant) smoothed by the Averager's filter, at the grains (grain_velocity =
        "filtered")."""
        f, avg = self._u_filtered, self._averager
        f.interpolate(self.solver.u)
        if avg is not None and avg.params.bandwidth > 0:
            phi = f.x.array[: avg.n_owned, None].copy()
            f.x.array[: avg.n_owned] = avg.smooth(phi)[:, 0]
        return self._eval["u_filtered"].values(loc, fill=0.0)[:, 0]

    def get_state(self) -> dict:
        """The column solver's state and the vertical closure's fields (for a checkpoint)."""
        return {"solver": self.solver.get_state(), "v_f": self.v_f.x.array.copy(),
                "dpdy": self.dpdy.x.array.copy(), "fy": self._fy.copy(), "flux_y": self._flux_y.copy()}

    def set_state(self, state: dict) -> None:
        self.solver.set_state(state["solver"])
        self.v_f.x.array[:] = state["v_f"]
        self.dpdy.x.array[:] = state["dpdy"]
        self._fy, self._flux_y = np.array(state["fy"]), np.array(state["flux_y"])

    def momentum(self) -> np.ndarray:
        """Fluid momentum rho A int eps_f u dy along x [kg m/s], as (3,) (y, z: 0; the vertical momentum is
        quasi-static, carried by the pressure to the bed)."""
        return np.array([self.rho * self.area * fem.assemble_scalar(self._momentum_form), 0.0, 0.0])


class ChannelFluid:
    """A 2D/3D :class:`fesed.fluid.VANSSolver` as the coupling's fluid.

    The solver must have been built with ``eps_f=True, particle_flux=True, force=True``. body_force: the
    driving body force f(t) [m/s^2] (along x, or a vector) given to the solver (the grains feel
    rho_f V_p f as a mean pressure gradient). depth: spanwise depth of a 2D mesh [m] (required in 2D).
    """

    def __init__(self, solver, body_force=None, depth: float | None = None):
        if not all(isinstance(getattr(solver, k), fem.Function) for k in ("eps_f", "particle_flux", "force")):
            raise ValueError("ChannelFluid: build the VANSSolver with eps_f=True, particle_flux=True, "
                             "force=True")
        self.solver, self.body_force = solver, body_force
        self.domain, cfg, self.dim = solver.domain, solver.config, solver.dim
        if self.dim == 2 and depth is None:
            raise ValueError("ChannelFluid: a 2D channel needs the spanwise depth [m] (the DEM box's z "
                             "extent)")
        self.depth = None if self.dim == 3 else float(depth)
        self.rho, self.mu, self.dt = cfg.rho, cfg.rho * cfg.nu, cfg.dt
        self.pressure_model = cfg.scheme.pressure_model
        self.axes = (0, 1) if self.dim == 2 else (0, 1, 2)
        distributed = self.domain.mesh.comm.Get_size() > 1
        self.locator = locator_for_domain(self.domain, distributed=distributed)  # (collective)
        md = self.locator.mesh_data
        vmin = float(np.min(md.volume, initial=np.inf))
        if distributed:
            from mpi4py import MPI

            vmin = self.domain.mesh.comm.allreduce(vmin, op=MPI.MIN)
        self.cell_size = vmin ** (1.0 / self.dim)
        self._eval = {k: FieldEvaluator(f, md) for k, f in
                      (("u", solver.u), ("eps", solver.eps_f), ("p", solver.p))}
        self._momentum_forms = [fem.form(solver.eps_f * solver.u[i] * ufl.dx) for i in range(self.dim)]
        self._source = None
        self.implicit_axes = self.axes
        self.supports_implicit_drag = getattr(solver, "drag_coefficient", None) is not None
        if self.supports_implicit_drag:
            s = solver
            self._implicit_form = [fem.form((s.drag_source[i] - s.drag_coefficient * s.u[i]) * ufl.dx)
                                   for i in range(self.dim)]

    @property
    def t(self) -> float:
        return self.solver.t

    def get_state(self) -> dict:
        """The VANS solver's state (``VANSSolver.get_state``); this object's own source fields are rewritten
        by every step before the solver reads them, so they are not part of it."""
        return {"solver": self.solver.get_state()}

    def set_state(self, state: dict) -> None:
        self.solver.set_state(state["solver"])

    def make_averager(self, params: AveragingParams) -> Averager:
        """The Averager on P1 of the channel mesh, periodic as the fluid."""
        V = compat.lagrange_space(self.domain.mesh, 1)
        mpc = constraint_for_domain(V, self.domain) if self.domain.periodic else None
        avg = Averager(V, self.locator, params, constraint=mpc, transverse_measure=self.depth,
                       vector_axes=self.axes)
        self._source = fem.Function(avg.V_vector, name="F_fp_over_rho")
        self._beta = fem.Function(avg.V, name="beta_over_rho")
        self._beta_U_s = fem.Function(avg.V_vector, name="beta_U_s_over_rho")
        return avg

    def set_drag_fields(self, beta: fem.Function, beta_U_s: fem.Function) -> None:
        """beta / rho_f and beta U_s / rho_f into the solver's implicit drag (drag_coefficient=True)."""
        self._beta.x.array[:] = beta.x.array / self.rho
        self._beta_U_s.x.array[:] = beta_U_s.x.array / self.rho
        transfer(self._beta, self.solver.drag_coefficient)
        transfer(self._beta_U_s, self.solver.drag_source)

    def implicit_drag_force(self) -> np.ndarray:
        """rho_f A_t int (beta U_s - beta u) / rho_f dx: the implicit drag on the fluid [N], (3,)."""
        from mpi4py import MPI

        out = np.zeros(3)
        for i, form in enumerate(self._implicit_form):
            out[i] = self.domain.mesh.comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)
        return self.rho * (self.depth or 1.0) * out

    def set_particle_fields(self, f: AveragedFields) -> None:
        """eps_f, eps_s U_s and F_fp / rho_f = -(force density) / rho_f into the solver."""
        s = self.solver
        transfer(f.eps_f, s.eps_f)
        transfer(f.flux, s.particle_flux)
        self._source.x.array[:] = f.force.x.array * (-1.0 / self.rho)
        transfer(self._source, s.force)

    def step(self) -> None:
        self.solver.step()
        if self.domain.mesh.comm.Get_size() > 1:  # the grains are evaluated in ghost cells too
            for f in (self.solver.u, self.solver.p):
                f.x.scatter_forward()

    def at_particles(self, loc, vorticity: bool = False) -> dict:
        ev, ax = self._eval, self.axes
        out = {}
        if vorticity:
            u, du = ev["u"].values_and_gradients(loc, fill=0.0)
            out["vorticity"] = curl(gradient_to_particle_frame(du, ax, ax))
        else:
            u = ev["u"].values(loc, fill=0.0)
        out["U_f"] = vector_to_particle_frame(u, ax)
        out["eps_f"] = np.ascontiguousarray(ev["eps"].values(loc, fill=1.0)[:, 0])
        out["grad_p"] = vector_to_particle_frame(ev["p"].gradients(loc, fill=0.0)[:, 0, :], ax)
        f = 0.0 if self.body_force is None else self.body_force(self.t)
        mean = np.zeros(3)
        fv = np.atleast_1d(np.asarray(f, dtype=float))
        mean[: fv.size] = -self.rho * fv
        out["grad_p_mean"] = mean
        return out

    def momentum(self) -> np.ndarray:
        """rho_f A_t int eps_f u dx [kg m/s] (3,) (A_t = depth in 2D, 1 in 3D)."""
        from mpi4py import MPI

        comm = self.domain.mesh.comm
        out = np.zeros(3)
        for i, form in enumerate(self._momentum_forms):
            out[i] = comm.allreduce(fem.assemble_scalar(form), op=MPI.SUM)
        return self.rho * (self.depth or 1.0) * out
