"""The VANS fluid solver: eq. (2) on a :class:`~fesed.fluid.mesh.FluidDomain`, BDF2 in time, Taylor-Hood in
space, pressure-velocity coupling by incremental pressure correction or monolithically.

Forms are built once (``fesed.forms.vans``, ``fesed.forms.sgs``) and compiled once; a matrix is
reassembled only when a coefficient it depends on changed (the BDF weights after the first step, eps_f when
the caller changed it, the advecting velocity and eddy viscosity every step); KSPs and preconditioners are
reused. Every method that touches fields is collective. :meth:`VANSSolver.get_state` and
:meth:`~VANSSolver.set_state` save and restore everything a step reads (a checkpoint, serial runs), so that
a restored solver steps on bit for bit as the one that was saved.

Typical use (the coupling writes eps_f, eps_s U_s and F_fp before each step)::

    domain = build_channel(cfg, comm)
    fluid = VANSSolver(domain, cfg.fluid, body_force=cfg.f_x, eps_f=True, particle_flux=True, force=True)
    fluid.initialize(u0)
    fluid.eps_f.x.array[:] = ...          # at the end of the coming step
    fluid.step()
"""

from __future__ import annotations

from collections.abc import Callable

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.fluid.solver_common import SolverCommon
from fesed.fluid.config import FluidConfig
from fesed.fluid.linear import FluidSolveError, LinearSubSolve
from fesed.fluid.mesh import FluidDomain
from fesed.fluid.periodic import check_markers, check_periodic, periodic_constraint
from fesed.fluid.schemes import CoupledScheme, IPCSScheme
from fesed.fluid import sgs_builtin  # noqa: F401  (registers the built-in SGS models)
from fesed.fluid.sgs_models import SGSInputs, get_model
from fesed.forms import vans
from fesed.forms.terms import check_terms
from fesed.forms.time import bdf_coefficients

__all__ = ["FluidSolveError", "VANSSolver"]


class VANSSolver(SolverCommon):
    """Locally averaged Navier-Stokes (eq. 2) on ``domain`` with the numerics of ``fluid``.

    Parameters
    ----------
    domain: the mesh and its boundaries (bed/wall no-slip, top free-slip, periodic pairs).
    fluid: physical properties and numerics.
    body_force: t [s] -> driving body force per unit mass [m/s^2], a float (along x) or a vector;
        None: absent. An object with ``bind``, ``reset``, ``before_step``, ``after_step`` (and
        ``get_state`` / ``set_state``) is told of each step: fesed.fluid.control.FreeStreamControl.
    eps_f: fluid fraction [1]: None (eps_f = 1, terms absent), True (a P_eps_degree Function, initially 1)
        or a Function. The caller sets it to its end-of-step value before each :meth:`step`.
    particle_flux: eps_s U_s [m/s]: None, True (a vector Function, initially 0), a Function or a UFL
        expression, at the end of the step.
    force: F_fp / rho_f [m/s^2], the fluid-particle force per unit volume over rho_f: None, True, a
        Function or a UFL expression.
    extra_terms: the user's momentum sources, callables (fesed.forms.terms.MomentumTermInputs) -> ufl.Form
        added to eq. (2b) as + s (see fesed.forms.terms); with any, the momentum matrix is reassembled
        every step (a term may depend on t or on the fields).
    drag_coefficient: semi-implicit drag: None (absent from the forms) or True, which makes
        ``drag_coefficient`` (beta / rho_f [1/s], scalar) and ``drag_source`` (beta U_s / rho_f [m/s^2],
        vector)
        Functions, initially 0, for the term + (beta/rho_f)(u - U_s) (forms.vans); the caller sets them to
        their end-of-step values; the momentum matrices are reassembled when beta changes (as for eps_f).

    Attributes
    ----------
    t: time of ``u`` and ``p`` [s].  step_count: steps taken.
    u: velocity [m/s].  p: pressure [Pa] (up to a constant).  k_sgs: SGS kinetic energy [m^2/s^2] or None.
    nu_sgs: UFL expression of the eddy viscosity [m^2/s] or None.
    timings: wall seconds spent per sub-step (summed over steps).
    """

    t: float
    step_count: int

    def __init__(self, domain: FluidDomain, fluid: FluidConfig, *,
                 body_force: Callable[[float], float | np.ndarray] | None = None,
                 eps_f=None, particle_flux=None, force=None, drag_coefficient=None, extra_terms=None):
        if not isinstance(fluid, FluidConfig):
            raise ValueError(f"fluid = {fluid!r}: expected a FluidConfig")
        check_markers(domain, required=("bed",))  # a free-slip top is optional (a duct has none)
        check_periodic(domain)
        self.domain, self.config, self.comm = domain, fluid, domain.comm
        msh, self.dim = domain.mesh, domain.dim
        self.t, self.step_count = 0.0, 0
        self.timings: dict[str, float] = {}
        scheme_cls = CoupledScheme if fluid.scheme.scheme == "coupled" else IPCSScheme
        self.V, self.Q, self.W = scheme_cls.spaces(msh, fluid.degree)
        self.bcs_u = self.velocity_bcs(self.V)
        self.mpc_u = periodic_constraint(self.V, domain, self.bcs_u)
        self.mpc_p = periodic_constraint(self.Q, domain, [])
        Vm, Qm = self.mpc_u.function_space, self.mpc_p.function_space
        self.u, self.u_n, self.u_nm1, self.u_tilde = (fem.Function(Vm, name=n)
                                                      for n in ("u", "u_n", "u_nm1", "u_tilde"))
        self.p, self.p_n, self.phi = (fem.Function(Qm, name=n) for n in ("p", "p_n", "phi"))
        self._make_coefficients(eps_f, particle_flux, force, body_force)
        if drag_coefficient not in (None, False, True):
            raise ValueError("drag_coefficient must be None or True")
        self.drag_coefficient = self._field(drag_coefficient, "scalar", 0.0, "beta_over_rho")
        self.drag_source = self._field(drag_coefficient, "vector", 0.0, "beta_U_s_over_rho")
        self._beta_at_assembly = None
        self._make_sgs()
        self.coefficients = vans.VANSCoefficients(
            nu=self._nu, rho=self._rho, dt=self._dt, bdf=self._bdf, eps=self._eps_levels,
            particle_flux=self.particle_flux, force=self.force, body_force=self._f, gravity=self._g,
            nu_sgs=self.nu_sgs, pressure_model=fluid.scheme.pressure_model, dx=self.dx,
            extra_terms=check_terms(extra_terms), time=self._t_new,
            drag_coefficient=(None if self.drag_coefficient is None
                              else (self.drag_coefficient, self.drag_source)))
        self.scheme = scheme_cls(self)
        self._mass_form = None
        self._order_next = 1
        self._changed = {"bdf": True, "eps": True, "always": True}
        self._eps_at_assembly = None
        if hasattr(body_force, "bind"):  # a controlled forcing reads the solver's top velocity
            body_force.bind(self)
        self.initialize(None)  # at rest at t = 0 until the caller says otherwise

    # --- set-up ------------------------------------------------------------------------------------------
    def velocity_bcs(self, V, sub=None) -> list:
        """No-slip on ``bed`` (and ``wall``), u_y = 0 on ``top``; on V or on the velocity block ``sub`` of a
        mixed space."""
        d = self.domain
        fdim = d.mesh.topology.dim - 1
        noslip = np.concatenate([d.facets(n) for n in ("bed", "wall") if n in d.markers])
        top = d.facets("top") if "top" in d.markers else np.empty(0, dtype=np.int32)
        target = V if sub is None else sub
        Vc = target.collapse()[0] if sub is not None else None
        dofs = fem.locate_dofs_topological((target, Vc) if Vc else target, fdim, noslip)
        bc0 = (fem.dirichletbc(fem.Function(Vc), dofs, target) if Vc
               else fem.dirichletbc(np.zeros(self.dim, dtype=PETSc.ScalarType), dofs, target))
        Vy = target.sub(1)
        Vyc = Vy.collapse()[0] if sub is not None else None
        dofs = fem.locate_dofs_topological((Vy, Vyc) if Vyc else Vy, fdim, top)
        bc1 = (fem.dirichletbc(fem.Function(Vyc), dofs, Vy) if Vyc
               else fem.dirichletbc(PETSc.ScalarType(0), dofs, Vy))
        return [bc0, bc1]


    def _make_coefficients(self, eps_f, particle_flux, force, body_force) -> None:
        msh, cfg = self.domain.mesh, self.config
        self.eps_f = self._field(eps_f, "scalar", 1.0, "eps_f")
        if self.eps_f is not None and not isinstance(self.eps_f, fem.Function):
            raise ValueError("eps_f must be None, True or a dolfinx Function (its history is kept)")
        self.particle_flux = self._field(particle_flux, "vector", 0.0, "eps_s_U_s")
        self.force = self._field(force, "vector", 0.0, "F_fp")
        if self.eps_f is not None:
            E = self.eps_f.function_space
            self.eps_n, self.eps_nm1 = fem.Function(E, name="eps_n"), fem.Function(E, name="eps_nm1")
            self._eps_levels = (self.eps_f, self.eps_n, self.eps_nm1)
        else:
            self._eps_levels = None
        self._nu = fem.Constant(msh, PETSc.ScalarType(cfg.nu))
        self._rho = fem.Constant(msh, PETSc.ScalarType(cfg.rho))
        self._dt = fem.Constant(msh, PETSc.ScalarType(cfg.dt))
        self._bdf = tuple(fem.Constant(msh, PETSc.ScalarType(c)) for c in bdf_coefficients(1))
        self._ext = fem.Constant(msh, PETSc.ScalarType(0.0))
        self._t_new = fem.Constant(msh, PETSc.ScalarType(0.0))  # t^{n+1} [s], for the user terms
        self.u_adv = self.u_n + self._ext * (self.u_n - self.u_nm1)
        self._body_force = body_force
        self._f = fem.Constant(msh, np.zeros(self.dim)) if body_force is not None else None
        self._g = None
        if cfg.gravity is not None:
            if len(cfg.gravity) != self.dim:
                raise ValueError(f"FluidConfig.gravity = {cfg.gravity!r}: needs {self.dim} components")
            self._g = fem.Constant(msh, np.asarray(cfg.gravity, dtype=float))
        q = cfg.scheme.quadrature_degree
        if q is None and cfg.sgs.model != "none":
            q = 2 * cfg.degree + 2  # UFL's estimate for sqrt(...) in nu_sgs is far too high
        self.dx = ufl.dx(domain=msh, metadata={"quadrature_degree": q}) if q else ufl.dx(domain=msh)

    def _make_sgs(self) -> None:
        cfg, msh = self.config.sgs, self.domain.mesh
        self.k_sgs = self.nu_sgs = self.delta = None
        model = get_model(cfg.model)  # the SGS registry (fesed.fluid.sgs_models)
        if model.builder is None:
            return
        self.delta = self._cell_filter_width()
        if cfg.wall_damping == "van-driest":
            self._setup_wall_damping()
        parts = model.builder(SGSInputs(
            u=self.u, u_adv=self.u_adv, delta=self.delta, nu=self._nu, dt=self._dt, bdf=self._bdf,
            eps=self._eps_levels, dx=self.dx, config=cfg, solver=self,
            coefficients=model.coefficient_values(cfg.coefficients)))
        self.nu_sgs = parts.nu_sgs
        if parts.k is not None:  # a transported model: its levels, constraint and sub-solve
            self.k_sgs, self.k_n, self.k_nm1 = parts.k
            self.mpc_k, self.sgs_solve = parts.constraint, parts.solve

    # --- state -------------------------------------------------------------------------------------------
    def initialize(self, u0=None, *, u_prev=None, p0=None, eps_f_prev=None, t0: float = 0.0) -> None:
        """Set the state at t0 [s]: u0 (callable x -> (dim, n) values, Function, or None for rest), p0
        (callable or Function), and optionally the previous level u_prev = u(t0 - dt) and eps_f(t0 - dt),
        with which the first step is BDF2 already (otherwise BDF1). eps_f(t0) is eps_f's current value."""
        self._set_initial_velocity(u0, p0, u_prev)
        self._order_next = 2 if u_prev is not None else 1
        if self.eps_f is not None:
            self.eps_n.x.array[:] = self.eps_f.x.array
            if eps_f_prev is None:
                self.eps_nm1.x.array[:] = self.eps_f.x.array
            else:
                self.eps_nm1.interpolate(eps_f_prev)
                self.eps_nm1.x.scatter_forward()
        self.t, self.step_count = float(t0), 0
        self._t0, self._n0 = float(t0), 0
        if hasattr(self._body_force, "reset"):
            self._body_force.reset()

    # Functions whose values a step reads (levels, unknowns that are the KSPs' initial guesses, the caller's
    # coefficients); get_state stores those present. From the configuration instead: Delta (the cell sizes)
    # and the diagnostics' scratch (_u_cell).
    _STATE_FUNCTIONS = ("u", "u_n", "u_nm1", "u_tilde", "p", "p_n", "phi", "eps_f", "eps_n", "eps_nm1",
                        "particle_flux", "force", "drag_coefficient", "drag_source", "k_sgs", "k_n", "k_nm1")

    def _state_functions(self) -> dict[str, fem.Function]:
        out = {name: getattr(self, name, None) for name in self._STATE_FUNCTIONS}
        out.update({f"scheme.{k}": v for k, v in vars(self.scheme).items() if isinstance(v, fem.Function)})
        return {k: f for k, f in out.items() if isinstance(f, fem.Function)}


    def get_state(self) -> dict:
        """Copies of everything the next step reads, for :meth:`set_state` (a checkpoint, fesed.runs.checkpoint):
        the local values (owned and ghost, ``x.array``) of the velocity and pressure levels, u_tilde and
        phi (the KSPs' nonzero initial guesses), eps_f and its levels, the coupling's fields, k_sgs and its
        levels, the coupled scheme's w; the time, step counters, BDF order and weights; timings.

        Under MPI (collective): every rank's arrays, with the key of its part of the mesh, as the list
        "ranks" on rank 0 (None on the others); the scalars are rank 0's (the same on every rank)."""
        functions = {k: f.x.array.copy() for k, f in self._state_functions().items()}
        common = {"t": self.t, "step_count": self.step_count, "t0": self._t0, "n0": self._n0,
                  "order_next": self._order_next, "dt": float(self.config.dt),
                  "bdf": [float(c.value) for c in self._bdf], "ext": float(self._ext.value),
                  "timings": dict(self.timings)}
        if hasattr(self._body_force, "get_state"):
            common["body_force"] = self._body_force.get_state()
        return self._pack_state(functions, common)


    def set_state(self, state: dict) -> None:
        """Continue from :meth:`get_state` of a solver built from the same configuration (the time step
        may differ: the next step then starts BDF2 again at order 1 from the state at t). Every matrix is
        assembled again at the next step from the restored coefficients (the same values, so the same
        matrices and preconditioners as in the run that wrote the state: matrices are reassembled only
        when a coefficient they depend on changes). Under MPI each rank takes its own part, on as many ranks
        and the same partition of the mesh as the saving run (ValueError otherwise)."""
        self._restore_functions(state)
        self.t, self.step_count = float(state["t"]), int(state["step_count"])
        self._t0, self._n0 = float(state["t0"]), int(state["n0"])
        self._order_next = int(state["order_next"])
        for c, v in zip(self._bdf, state["bdf"]):
            c.value = v
        self._ext.value = state["ext"]
        self.timings.update(state.get("timings", {}))
        if state.get("body_force") is not None and hasattr(self._body_force, "set_state"):
            self._body_force.set_state(state["body_force"])
        # every matrix is assembled at the next step (assembled = False); so the change flags start afresh
        self._eps_at_assembly = self._beta_at_assembly = None
        self._changed = {"bdf": True, "eps": True, "always": True}
        for sub in self._subsolves():
            sub.assembled = False
        if float(state["dt"]) != float(self.config.dt):  # a new step: BDF1 from the state at t
            self._t0, self._n0, self._order_next = self.t, self.step_count, 1
            self.u_nm1.x.array[:] = self.u_n.x.array
            if self.eps_f is not None:
                self.eps_nm1.x.array[:] = self.eps_n.x.array
            if self.k_sgs is not None:
                self.k_nm1.x.array[:] = self.k_n.x.array

    def _subsolves(self) -> list[LinearSubSolve]:
        subs = [v for v in vars(self.scheme).values() if isinstance(v, LinearSubSolve)]
        return subs + ([self.sgs_solve] if self.k_sgs is not None else [])

    def _prepare(self, t_new: float) -> None:
        """BDF weights of this step, body force at t_new, which matrix coefficients changed."""
        order = self._order_next
        coeffs = bdf_coefficients(order)
        self._changed["bdf"] = any(abs(c.value - v) > 0 for c, v in zip(self._bdf, coeffs))
        for c, v in zip(self._bdf, coeffs):
            c.value = v
        self._ext.value = 1.0 if order == 2 else 0.0
        self._t_new.value = t_new
        if hasattr(self._body_force, "before_step"):  # a controlled forcing (fesed.fluid.control)
            self._body_force.before_step(self, coeffs)
        if self._f is not None:
            f = np.atleast_1d(np.asarray(self._body_force(t_new), dtype=float))
            vec = np.zeros(self.dim)
            vec[: len(f)] = f
            self._f.value = vec
        if self.eps_f is not None:
            arr = self.eps_f.x.array
            local = self._eps_at_assembly is None or not np.array_equal(arr, self._eps_at_assembly)
            self._changed["eps"] = bool(self.comm.allreduce(local, op=MPI.LOR))
            if self._changed["eps"]:
                self._eps_at_assembly = arr.copy()
        else:
            self._changed["eps"] = False
        if self.drag_coefficient is not None:  # beta sits in the momentum matrix, as eps_f does ("eps")
            arr = self.drag_coefficient.x.array
            local = self._beta_at_assembly is None or not np.array_equal(arr, self._beta_at_assembly)
            if self.comm.allreduce(local, op=MPI.LOR):
                self._changed["eps"] = True
                self._beta_at_assembly = arr.copy()

        if self.delta is not None and self.config.sgs.wall_damping == "van-driest":
            self._damp_filter_width()

    def needs_assembly(self, deps: set[str]) -> bool:
        """True when a coefficient in ``deps`` ('bdf', 'eps', 'always') changed for this step."""
        return any(self._changed[d] for d in deps)

    def step(self) -> None:
        """Advance one time step dt; raises FluidSolveError (naming the sub-solve) on failure."""
        n = self.step_count + 1
        t_new = self._t0 + (n - self._n0) * self.config.dt
        self._prepare(t_new)
        self.scheme.step(n, t_new)
        if self.k_sgs is not None:
            with self.timer("sgs"):
                if self.needs_assembly({"always"}):
                    self.sgs_solve.assemble_matrix()
                self.sgs_solve.solve(self.k_sgs, step=n, t=t_new)
                np.maximum(self.k_sgs.x.array, 0.0, out=self.k_sgs.x.array)
        self._finish(n, t_new)
        if hasattr(self._body_force, "after_step"):
            self._body_force.after_step(self)

    def _finish(self, n: int, t_new: float) -> None:
        self.u_nm1.x.array[:] = self.u_n.x.array
        self.u_n.x.array[:] = self.u.x.array
        if self.eps_f is not None:
            self.eps_nm1.x.array[:] = self.eps_n.x.array
            self.eps_n.x.array[:] = self.eps_f.x.array
        if self.k_sgs is not None:
            self.k_nm1.x.array[:] = self.k_n.x.array
            self.k_n.x.array[:] = self.k_sgs.x.array
        self.t, self.step_count, self._order_next = t_new, n, 2


    # --- diagnostics -------------------------------------------------------------------------------------
    def mass_residual(self) -> float:
        """max_i |int div(eps_f u + eps_s U_s) q_i| over the (periodic) pressure basis [m^3/s]; collective.

        Zero to solver tolerance for the coupled scheme; for IPCS this is the divergence of the projected
        velocity that the L2 projection onto V leaves (it decreases with dt)."""
        if self._mass_form is None:
            q = ufl.TestFunction(self.Q)
            self._mass_form = fem.form(vans.mass_residual(self.u, q, self.coefficients))
            self._mass_vec = compat.mpc_create_vector(self.mpc_p)
        b = compat.mpc_assemble_vector(self._mass_vec, self._mass_form, self.mpc_p)
        return b.norm(PETSc.NormType.NORM_INFINITY)
