"""The fluids of the coupling: the 1DV column and the 2D/3D VANS channel as :class:`CouplingFluid` adapters.

:class:`ColumnFluid` wraps the 1DV :class:`~fesed.column.ColumnSolver` (horizontally homogeneous: particles
located by height, horizontal average then vertical filter; the vertical fluid velocity from the mixture
continuity eps_f v_f + eps_s v_s = q and the vertical pressure gradient from the quasi-static vertical
momentum balance eps_f dp/dy = F_fp,y; the x exchange goes to the solved momentum, the y one to that
pressure and on to the bed, the z one nowhere: the column has no mean z momentum); :class:`ChannelFluid`
the 2D/3D :class:`~fesed.fluid.VANSSolver` (in 2D the z exchange is dropped too). Both implement
:class:`fesed.coupling.protocol.CouplingFluid` and declare their optional parts in ``capabilities``.
"""
from __future__ import annotations

import math

import numpy as np
import ufl
from ufl.algorithms import extract_coefficients
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.coupling.averaging import Averager, AveragedFields, AveragingParams, constraint_for_domain, transfer
from fesed.coupling.interpolate import FieldEvaluator, gradient_to_particle_frame, vector_to_particle_frame
from fesed.coupling.interpolate import vorticity as curl
from fesed.coupling.locate import locator_for_domain, make_locator
from fesed.coupling.protocol import IMPLICIT_DRAG, REPLICATED_MESH, TURBULENCE, X_SLABS


def particle_source(force, particle_force=None) -> fem.Function:
    """The Function of a VANSSolver's ``force`` that receives the particles' F_fp / rho_f: ``force`` itself
    if it is a Function (and ``particle_force`` None or it), else ``particle_force``, which must appear in
    the UFL expression ``force``; ValueError otherwise."""
    if force is None:
        raise ValueError("ChannelFluid: build the VANSSolver with eps_f=True, particle_flux=True, force=True "
                         "(or force= a UFL expression holding the particle_force Function)")
    if isinstance(force, fem.Function):
        if particle_force is not None and particle_force is not force:
            raise ValueError("ChannelFluid: particle_force is not the solver's force Function")
        return force
    if not isinstance(particle_force, fem.Function):
        raise ValueError("ChannelFluid: the solver's force is a UFL expression; give particle_force=, the "
                         "vector Function in it that receives the particles' F_fp / rho_f")
    if particle_force not in extract_coefficients(force):
        raise ValueError(f"ChannelFluid: particle_force {particle_force.name!r} does not appear in the "
                         f"solver's force expression")
    return particle_force


class ColumnFluid:
    """The 1DV column (:class:`fesed.column.ColumnSolver`) as the coupling's fluid.

    area: horizontal area A of the column [m^2] (that of the DEM box); q: superficial mixture velocity
    eps_f v_f + eps_s v_s, upward [m/s] (0: closed bottom; > 0: a fluidized bed's inflow).
    Capabilities (fesed.coupling.protocol): TURBULENCE; IMPLICIT_DRAG with ``ColumnSolver(...,
    implicit_drag=True)``; REPLICATED_MESH on COMM_SELF. The solver's own physics is the x momentum (``u``); ``v_f`` [m/s] and the dynamic vertical pressure
    gradient ``dpdy`` [Pa/m] (hydrostatics excluded: buoyancy is a force of its own) are P1 Functions set
    after each step from the averaged fields, as the module docstring describes. Model A.
    With ``ColumnConfig.grain_velocity = "filtered"`` the grains see the x velocity smoothed by the
    coupling's own filter (its adjoint: the grains' implicit drag then balances the fluid's, see there).
    """

    pressure_model = "A"
    implicit_axes = (0,)   # the implicit drag acts on the solved x momentum

    def __init__(self, solver, area: float, q: float = 0.0):
        self.solver, self.area, self.q = solver, float(area), float(q)
        caps = {TURBULENCE}
        if solver.implicit_drag:
            caps.add(IMPLICIT_DRAG)
            self._implicit_form = fem.form((solver.beta_U_s - solver.beta * solver.u) * ufl.dx)
        cfg = solver.config
        self.rho, self.mu, self.dt = cfg.rho, cfg.rho * cfg.nu, solver.dt
        self.mesh = solver.mesh
        if self.mesh.comm.Get_size() == 1:  # every rank its own copy (COMM_SELF): a distributed DEM may join
            caps.add(REPLICATED_MESH)
        self.capabilities = frozenset(caps)
        self.locator = make_locator(self.mesh)  # axes (1,): located by height
        self.cell_size = float(np.min(self.locator.mesh_data.volume))
        Q = solver.Q
        self.v_f, self.dpdy = fem.Function(Q, name="v_f"), fem.Function(Q, name="dpdy")
        md = self.locator.mesh_data
        self._eval = {k: FieldEvaluator(f, md) for k, f in
                      (("u", solver.u), ("v", self.v_f), ("eps", solver.eps_f), ("dpdy", self.dpdy))}
        self._momentum_form = fem.form(solver.eps_f * solver.u * ufl.dx)
        self._averager = None  # set by make_averager; filters u for grain_velocity = "filtered"
        if cfg.grain_velocity == "filtered":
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

    The solver must have been built with ``eps_f=True, particle_flux=True`` and a ``force`` that holds the
    particles' momentum source F_fp / rho_f [m/s^2], a Function the coupling writes every step:
    ``force=True`` (the solver's own Function), or a UFL expression (e.g. F_p + a body force of the
    user's, varying in space) in which the Function ``particle_force`` appears. body_force: the driving
    body force f(t) [m/s^2] (along x, or a vector) given to the solver (the grains feel rho_f V_p f as a
    mean pressure gradient). depth: spanwise depth of a 2D mesh [m] (required in 2D).

    Capabilities (fesed.coupling.protocol): X_SLABS (``x_cuts`` from the mesh's partition, checked against
    a distributed DEM's); IMPLICIT_DRAG with ``VANSSolver(..., drag_coefficient=True)``.
    """

    def __init__(self, solver, body_force=None, depth: float | None = None, particle_force=None):
        if not (isinstance(solver.eps_f, fem.Function) and isinstance(solver.particle_flux, fem.Function)):
            raise ValueError("ChannelFluid: build the VANSSolver with eps_f=True, particle_flux=True, "
                             "force=True")
        self.particle_force = particle_source(solver.force, particle_force)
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
        self.x_cuts, self.comm = self.domain.x_cuts, self.domain.mesh.comm
        caps = {X_SLABS}
        if solver.drag_coefficient is not None:
            caps.add(IMPLICIT_DRAG)
        self.capabilities = frozenset(caps)
        if IMPLICIT_DRAG in caps:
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
        transfer(self._source, self.particle_force)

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
