"""The fast LES scheme of the VANS channel (``SchemeConfig.scheme = "fractional-step"``): P1-P1 incremental
pressure correction with explicit Adams-Bashforth-2 convection and Crank-Nicolson molecular viscosity, so
that every matrix is constant (the forms and their derivation: ``fesed.forms.fractional_step``).

Per step: vector assemblies of compiled forms (the momentum right-hand side for all components in one
vector form, the pressure right-hand side, the projection's pressure gradient, k_sgs's right-hand side),
three scalar CG solves (one matrix for x and z, one for y, which also carries u_y = 0 on a free-slip top),
one CG + BoomerAMG pressure solve, the velocity update by the lumped mass (no solve) and, with kEqn, one CG
solve for k_sgs whose matrix is the velocity's plus a lumped diagonal. No PETSc object is created per step.
The matrices depend on eps_f only: when the coupling changes eps_f they are refreshed every
``SchemeConfig.matrix_refresh_every`` steps, the difference being carried on the right-hand side
(second order; fesed.forms.fractional_step).

Why a solver class of its own rather than a scheme inside :class:`~fesed.fluid.solver.VANSSolver`: that
solver builds Taylor-Hood or vector spaces, one implicit momentum system per step, the SGS model through a
registry whose k equation is implicit in convection (its matrix changes every step), and BDF2 levels. This
scheme has scalar component spaces, Crank-Nicolson half-step pressures, lumped projections and its own
k_sgs update; sharing would have meant bypassing most of VANSSolver. The public surface is the same:
``u, p, eps_f, particle_flux, force, k_sgs, t, step_count, timings, step(), advance(), initialize(),
get_state(), set_state(), fields(), num_dofs, courant_number(), friction_velocity(), mass_residual()``.

The pressure ``p`` lives at the half step t - dt/2 (Crank-Nicolson; the other fields at t).
Stability: explicit convection bounds the cell Courant number (:meth:`FractionalStepSolver.courant_number`).
The explicit terms enter through their lumped projection (fesed.forms.fractional_step); so the Re_tau = 180
channel with kEqn ran 400 steps (hexahedra) and 300 (tetrahedra) at 0.31-0.33 without growth, where the
consistent-mass form blew up within 75 steps; keep it near 0.3.
Lagging the eps_f matrices (``matrix_refresh_every``), measured on the Taylor-Green box with eps_f moving by
up to 2 % per step (tests/fluid/test_fractional_step.py, L2 velocity 8.0, time error 1.4e-2 at dt = 0.1):
model A, refreshed every 10 steps at dt = 0.1, 3.1e-4; every 2, 1.1e-4; every 20 at dt = 0.05 (the same
period), 1.2e-4; model B 2.1e-4 and 1.1e-4 (every 10 at 0.1, every 20 at 0.05): the lag error falls with
dt.
Viscosity: nu implicit (Crank-Nicolson, a constant coefficient, so the matrix is constant); nu_sgs
explicit at the Adams-Bashforth velocity. The explicit diffusion number dt nu_sgs sum_i 1/h_i^2
(:meth:`FractionalStepSolver.diffusion_number`) then limits dt besides the Courant number: on the LES grids
of benchmarks/fluid_channel_les.py (32 x 24 x 24 and 16 x 12 x 12 hexahedra at Courant 0.3) it stays small
and the runs are stable; on 4 x 6 x 3 hexahedra (wall cells 34 times longer than thick, so Delta, and with it
nu_sgs, is large against h_y) kEqn runs blow up at Courant 0.2-2, which the same grid without SGS passes
at 0.2-0.5 (benchmarks/results/stability_map_les.json).
"""
from __future__ import annotations

import time
from collections.abc import Callable

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.fluid.solver_common import SolverCommon
from fesed.fluid.config import FluidConfig
from fesed.fluid.linear import FluidSolveError, merged_options, options_in_database
from fesed.fluid.mesh import FluidDomain
from fesed.fluid.periodic import check_markers, check_periodic, periodic_constraint
from fesed.forms import fractional_step as fs
from fesed.forms import sgs as sgs_forms

__all__ = ["FractionalStepSolver"]

_REASONS = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int)}


class _KSP:
    """One KSP with its options prefix, set up once; ``solve`` raises FluidSolveError on failure."""

    def __init__(self, name: str, A: PETSc.Mat, options, comm):
        self.name, self.prefix = name, f"fesed_{name}_"
        self.options = merged_options(name, options)
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setOptionsPrefix(self.prefix)
        with options_in_database(self.prefix, self.options):
            self.ksp.setFromOptions()
        self.ksp.setOperators(A)
        self.ksp.setInitialGuessNonzero(True)
        self.iterations = 0

    def solve(self, b: PETSc.Vec, x: PETSc.Vec, step: int, t: float, field: str = "u") -> None:
        try:
            self.ksp.solve(b, x)
        except PETSc.Error as e:
            raise FluidSolveError(self.name, step, t, f"PETSc error {e}", field) from e
        reason = self.ksp.getConvergedReason()
        self.iterations = self.ksp.getIterationNumber()
        if reason < 0:
            raise FluidSolveError(self.name, step, t, f"KSP diverged ({_REASONS.get(reason, '?')}, reason "
                                  f"{reason}) after {self.iterations} iterations", field)

    def refresh(self, A: PETSc.Mat) -> None:
        """The operator changed: the preconditioner is rebuilt (with this KSP's options) now."""
        with options_in_database(self.prefix, self.options):
            self.ksp.setOperators(A)
            self.ksp.setUp()


class FractionalStepSolver(SolverCommon):
    """Eq. (2) on ``domain`` by the P1-P1 fractional-step scheme (module docstring); collective.

    Parameters as :class:`fesed.fluid.solver.VANSSolver` (``body_force``, ``eps_f``, ``particle_flux``,
    ``force``); ``drag_coefficient`` and ``extra_terms`` are not supported (ValueError). ``fluid.degree``
    must be 1 and ``fluid.sgs.model`` one of "none", "smagorinsky", "keqn" (k_degree 1; the van Driest filter width recomputed every step).

    Attributes
    ----------
    t [s], step_count; u (vector P1) [m/s] at t; p [Pa] at t - dt/2; eps_f [1] (None, or the Function the
    caller sets to its end-of-step value); k_sgs [m^2/s^2] or None; nu_sgs (UFL) or None; delta: the filter
    width, the cube root of the cell volume [m] (DG0); timings: wall seconds per sub-step, summed;
    iterations: KSP iterations of the last step per sub-solve; refreshes: matrix refreshes so far.
    """

    _SGS = ("none", "smagorinsky", "keqn")

    def __init__(self, domain: FluidDomain, fluid: FluidConfig, *,
                 body_force: Callable[[float], float | np.ndarray] | None = None,
                 eps_f=None, particle_flux=None, force=None, drag_coefficient=None, extra_terms=None):
        if not isinstance(fluid, FluidConfig):
            raise ValueError(f"fluid = {fluid!r}: expected a FluidConfig")
        if fluid.degree != 1:
            raise ValueError(f"FluidConfig.degree = {fluid.degree!r}: the fractional-step scheme is P1-P1 "
                             "(degree = 1)")
        if drag_coefficient not in (None, False):
            raise ValueError("drag_coefficient: the fractional-step scheme has no semi-implicit drag; pass "
                             "the drag in force (explicit)")
        if extra_terms:
            raise ValueError("extra_terms: the fractional-step scheme takes no user momentum terms (its "
                             "matrices are constant); use scheme = 'ipcs'")
        sgs = fluid.sgs
        if sgs.model not in self._SGS:
            raise ValueError(f"SGSConfig.model = {sgs.model!r}: the fractional-step scheme supports "
                             f"{', '.join(self._SGS)}")
        if sgs.model == "keqn" and sgs.k_degree != 1:
            raise ValueError(f"SGSConfig.k_degree = {sgs.k_degree!r}: the fractional-step scheme has P1 "
                             "k_sgs (k_degree = 1)")
        check_markers(domain, required=())
        check_periodic(domain)
        self.domain, self.config, self.comm = domain, fluid, domain.comm
        msh, self.dim = domain.mesh, domain.dim
        self.t, self.step_count = 0.0, 0
        self.timings: dict[str, float] = {}
        self.iterations: dict[str, int] = {}
        self.refreshes = 0
        self._make_spaces()
        self._make_coefficients(eps_f, particle_flux, force, body_force)
        self._make_sgs()
        self._make_forms()
        self._make_systems()
        self._body_force = body_force
        if hasattr(body_force, "bind"):
            body_force.bind(self)
        self.initialize(None)

    # --- set-up ------------------------------------------------------------------------------------------
    def _make_spaces(self) -> None:
        d, msh = self.domain, self.domain.mesh
        self.S = compat.lagrange_space(msh, 1)
        self.V = compat.lagrange_space(msh, 1, "vector")
        self.Q = self.S
        # the component <-> vector copies rely on one node numbering for both spaces
        if not np.array_equal(self.S.tabulate_dof_coordinates(), self.V.tabulate_dof_coordinates()):
            raise RuntimeError("FractionalStepSolver: the scalar and vector P1 spaces number their nodes "
                               "differently")
        fdim = msh.topology.dim - 1
        noslip = np.concatenate([d.facets(n) for n in ("bed", "wall") if n in d.markers] +
                                [np.empty(0, np.int32)]).astype(np.int32)
        top = d.facets("top") if "top" in d.markers else np.empty(0, dtype=np.int32)
        self.has_top = bool(self.comm.allreduce(int("top" in d.markers), op=MPI.MAX))
        zero = PETSc.ScalarType(0)
        wall_dofs = fem.locate_dofs_topological(self.S, fdim, noslip)
        top_dofs = fem.locate_dofs_topological(self.S, fdim, top)
        bc_wall = fem.dirichletbc(zero, wall_dofs, self.S)
        bc_top = fem.dirichletbc(zero, top_dofs, self.S)
        self.bcs_wall, self.bcs_y = [bc_wall], [bc_wall, bc_top]
        self.n_owned = self.S.dofmap.index_map.size_local
        self.mpc_wall = periodic_constraint(self.S, d, self.bcs_wall)
        self.mpc_y = periodic_constraint(self.S, d, self.bcs_y) if self.has_top else self.mpc_wall
        self.mpc_p = periodic_constraint(self.S, d, [])
        vbcs = [fem.dirichletbc(np.zeros(self.dim, dtype=PETSc.ScalarType),
                                fem.locate_dofs_topological(self.V, fdim, noslip), self.V),
                fem.dirichletbc(zero, fem.locate_dofs_topological(self.V.sub(1), fdim, top), self.V.sub(1))]
        self.mpc_u = periodic_constraint(self.V, d, vbcs)
        # per component: constraint, Dirichlet (owned) rows, slave (owned) rows
        n = self.n_owned
        wall_owned = np.asarray(wall_dofs, dtype=np.int64)
        wall_owned = wall_owned[wall_owned < n]
        y_owned = np.unique(np.concatenate([wall_owned, np.asarray(top_dofs, np.int64)]))
        y_owned = y_owned[y_owned < n]
        self.mpcs = [self.mpc_y if (i == 1 and self.has_top) else self.mpc_wall for i in range(self.dim)]
        self._fixed = [y_owned if (i == 1 and self.has_top) else wall_owned for i in range(self.dim)]
        Vm, Qm = self.mpc_u.function_space, self.mpc_p.function_space
        self.u, self.u_n, self.u_nm1, self.u_tilde = (fem.Function(Vm, name=nm)
                                                      for nm in ("u", "u_n", "u_nm1", "u_tilde"))
        self.p, self.phi = fem.Function(Qm, name="p"), fem.Function(Qm, name="phi")
        self.u_tilde_c = [fem.Function(self.mpcs[i].function_space, name=f"u_tilde_{i}")
                          for i in range(self.dim)]


    def _make_coefficients(self, eps_f, particle_flux, force, body_force) -> None:
        msh, cfg = self.domain.mesh, self.config
        self.eps_f = self._field(eps_f, "scalar", 1.0, "eps_f")
        if self.eps_f is not None and not isinstance(self.eps_f, fem.Function):
            raise ValueError("eps_f must be None, True or a dolfinx Function (its history is kept)")
        self.particle_flux = self._field(particle_flux, "vector", 0.0, "eps_s_U_s")
        self.force = self._field(force, "vector", 0.0, "F_fp")
        self.drag_coefficient = None
        eps = None
        if self.eps_f is not None:
            E = self.eps_f.function_space
            self.eps_n, self.eps_m = fem.Function(E, name="eps_n"), fem.Function(E, name="eps_m")
            self.eps_m.x.array[:] = self.eps_f.x.array
            eps = (self.eps_f, self.eps_n, self.eps_m)
        self._eps = eps
        self._nu = fem.Constant(msh, PETSc.ScalarType(cfg.nu))
        self._rho = fem.Constant(msh, PETSc.ScalarType(cfg.rho))
        self._dt = fem.Constant(msh, PETSc.ScalarType(cfg.dt))
        self._f = fem.Constant(msh, np.zeros(self.dim)) if body_force is not None else None
        self._g = None
        if cfg.gravity is not None:
            if len(cfg.gravity) != self.dim:
                raise ValueError(f"FluidConfig.gravity = {cfg.gravity!r}: needs {self.dim} components")
            self._g = fem.Constant(msh, np.asarray(cfg.gravity, dtype=float))
        # P1: u u grad v is of degree 2 (3 with a P1 eps_f); the SGS terms are not polynomial
        q = cfg.scheme.quadrature_degree or (2 if eps is None else 3)
        self.dx = ufl.dx(domain=msh, metadata={"quadrature_degree": q})
        self.u_ab = 1.5 * self.u_n - 0.5 * self.u_nm1     # AB2 velocity at t^{n+1/2}
        self.u_star = 2.0 * self.u_n - self.u_nm1         # extrapolation to t^{n+1}

    def _make_sgs(self) -> None:
        cfg, msh = self.config.sgs, self.domain.mesh
        self.k_sgs = self.nu_sgs = self.delta = None
        self._van_driest = cfg.model != "none" and cfg.wall_damping == "van-driest"
        self._k_cn = self.config.scheme.k_dissipation == "crank-nicolson"
        if cfg.model == "none":
            return
        # Delta = |K|^(1/3), the cube root of the cell volume (fesed.forms.sgs.filter_width); for P1 the
        # cell is the element, so Delta is the element size (a tetrahedron's, not its parent hexahedron's)
        self.delta = self._cell_filter_width()
        if self._van_driest:
            self._setup_wall_damping()
        if cfg.model == "smagorinsky":
            self.nu_sgs = sgs_forms.nu_smagorinsky(self.u_ab, self.delta, cfg.Cs)
            return
        Km = self.mpc_wall.function_space
        self.k_sgs, self.k_n, self.k_nm1 = (fem.Function(Km, name=n) for n in ("k_sgs", "k_n", "k_nm1"))
        self.k_ab = 1.5 * self.k_n - 0.5 * self.k_nm1
        self.k_star = 2.0 * self.k_n - self.k_nm1
        self.nu_sgs = sgs_forms.nu_keqn(self.k_ab, self.delta, cfg.Ck)

    def _make_forms(self) -> None:
        c = self.coeffs = fs.FSCoefficients(
            nu=self._nu, rho=self._rho, dt=self._dt, eps=self._eps, particle_flux=self.particle_flux,
            force=self.force, body_force=self._f, gravity=self._g, nu_sgs=self.nu_sgs,
            pressure_model=self.config.scheme.pressure_model, dx=self.dx)
        u, w = ufl.TrialFunction(self.S), ufl.TestFunction(self.S)
        v = ufl.TestFunction(self.V)
        self.a_implicit = fem.form(fs.implicit_matrix(u, w, c))
        self.a_explicit = fem.form(fs.explicit_matrix(u, w, c))
        self.a_mass = fem.form(fs.mass_matrix(u, w, c))
        self.a_poisson = fem.form(fs.pressure_poisson(u, w, c))
        self.L_lumped = fem.form(fs.lumped_mass(w, c))
        self.L_momentum = fem.form(fs.explicit_momentum(v, u_ab=self.u_ab, u_n=self.u_n, u_star=self.u_star,
                                                        p=self.p, c=c))
        lag = fs.lag_correction(v, self.u_n, self.u_star, c, p=self.p)  # None without eps_f
        self.L_lag = None if lag is None else fem.form(lag)
        self.a_gradient = [fem.form(fs.pressure_gradient(u, w, i, c)) for i in range(self.dim)]
        # eps_f = 1 and no particle flux: the pressure right-hand side is (rho/dt) sum_i G_i^T u_tilde_i
        self._pressure_by_matrix = self._eps is None and self.particle_flux is None
        self.L_pressure = (None if self._pressure_by_matrix
                           else fem.form(fs.pressure_rhs(w, self.u_tilde, c, phi_old=self.phi)))
        # with eps_f the projection uses eps^{n+1} itself (two vector assemblies, no lag)
        self.L_correction = self.L_mass_now = None
        if self._eps is not None:
            self.L_correction = fem.form(fs.velocity_correction(v, self.phi, c))
            self.L_mass_now = fem.form(fs.lumped_mass_now(w, c))
        if self.k_sgs is not None:
            self.L_k = fem.form(fs.k_explicit(w, u_mid=0.5 * (self.u + self.u_n), k_ab=self.k_ab,
                                              nu_sgs=self.nu_sgs, c=c))
            lag = fs.lag_correction(w, self.k_n, self.k_star, c, gradient=False)
            self.L_k_lag = None if lag is None else fem.form(lag)
            self.L_dissipation = fem.form(fs.dissipation_weight(w, self.delta, c))

    def _make_systems(self) -> None:
        """Matrices, vectors and KSPs, created once (the matrices are filled by :meth:`_assemble`)."""
        mk = compat.mpc_create_matrix
        opts = self.config.scheme.petsc_options
        self._mpc_list = [self.mpc_wall] + ([self.mpc_y] if self.has_top else [])
        self.A = [mk(self.a_implicit, m) for m in self._mpc_list]
        self.B = [mk(self.a_explicit, m) for m in self._mpc_list]
        self.M = [mk(self.a_mass, m) for m in self._mpc_list]
        self.P = mk(self.a_poisson, self.mpc_p)
        # G under the pressure's constraint on both sides: dolfinx_mpc 0.5 folds a rectangular matrix
        # wrongly when the two slave sets differ (measured); the pressure's slaves are the velocity's plus
        # the no-slip dofs on the slave faces, whose masters are no-slip dofs too, so the rows that matter
        # are folded as under the velocity's constraint
        self.G = [mk(self.a_gradient[i], self.mpc_p) for i in range(self.dim)]
        self._g = [G.createVecLeft() for G in self.G]
        self._b_lumped = [compat.mpc_create_vector(m) for m in self._mpc_list]
        self._b_u = compat.mpc_create_vector(self.mpc_u)
        self._b_lag = compat.mpc_create_vector(self.mpc_u) if self.L_lag is not None else None
        if self.L_correction is not None:
            self._b_c = compat.mpc_create_vector(self.mpc_u)
            self._b_ml = compat.mpc_create_vector(self.mpc_wall)
        self._b_p = compat.mpc_create_vector(self.mpc_p)
        self._x = [A.createVecRight() for A in self.A]
        self._r = [A.createVecLeft() for A in self.A]
        self._inv_mass = [np.zeros(self.n_owned) for _ in self._mpc_list]
        self._nullspace = self._constant_nullspace()
        # the lumped projection of the explicit terms: M and M_L without eps_f, assembled once; without
        # the Dirichlet conditions (the rows next to a wall need the wall's columns: M M_L^{-1} E = E for
        # a uniform force exactly; the prescribed rows are set afterwards)
        self._inv_mass1 = []
        one = fem.form(fs.lumped_mass(ufl.TestFunction(self.S), fs.FSCoefficients(
            nu=self._nu, rho=self._rho, dt=self._dt, dx=self.dx)))
        for j, m in enumerate(self._mpc_list):
            compat.mpc_assemble_matrix(self.M[j], self.a_mass, m, [], diagval=0.0)
            ml = compat.mpc_assemble_vector(self._b_lumped[j], one, m).array
            inv = np.zeros_like(ml)
            inv[ml > 0] = 1.0 / ml[ml > 0]
            self._inv_mass1.append(inv)
        self._assemble_matrices()
        self.ksp_u = [_KSP("fs_velocity", A, opts.get("fs_velocity"), self.comm) for A in self.A]
        self.ksp_p = _KSP("fs_pressure", self.P, opts.get("fs_pressure"), self.comm)
        if self.k_sgs is not None:
            self._b_k = compat.mpc_create_vector(self.mpc_wall)
            self._b_k_lag = compat.mpc_create_vector(self.mpc_wall) if self.L_k_lag is not None else None
            self._b_m = compat.mpc_create_vector(self.mpc_wall)
            self.A_k = self.A[0].duplicate(copy=True)
            self._diag0 = self.A[0].getDiagonal()
            self._diag = self._diag0.duplicate()
            self._assemble_dissipation_weight()
            self.ksp_k = _KSP("fs_sgs", self.A_k, opts.get("fs_sgs"), self.comm)

    def _constant_nullspace(self) -> PETSc.NullSpace:
        vec = self.P.createVecRight()
        arr = np.ones(vec.getLocalSize())
        arr[compat.mpc_is_slave(self.mpc_p)[: len(arr)]] = 0.0
        vec.array[:] = arr
        vec.normalize()
        return PETSc.NullSpace().create(vectors=[vec], comm=self.P.getComm())

    def _component(self, i: int) -> int:
        """Index into the per-constraint lists (0: x, z and k; 1: y with a free-slip top)."""
        return 1 if (i == 1 and self.has_top) else 0

    def _assemble_matrices(self) -> None:
        """Fill A, B, the lumped masses and the Poisson matrix from eps_m (at set-up and at a refresh)."""
        bcs = [self.bcs_wall, self.bcs_y]
        for j, m in enumerate(self._mpc_list):
            self.A[j].zeroEntries()
            compat.mpc_assemble_matrix(self.A[j], self.a_implicit, m, bcs[j], diagval=1.0)
            self.B[j].zeroEntries()
            compat.mpc_assemble_matrix(self.B[j], self.a_explicit, m, bcs[j], diagval=0.0)
            b = compat.mpc_assemble_vector(self._b_lumped[j], self.L_lumped, m)
            ml = b.array
            inv = np.zeros_like(ml)
            ok = ml > 0  # 0 at the slaves (folded onto their masters)
            inv[ok] = 1.0 / ml[ok]
            inv[self._fixed[0] if j == 0 else self._fixed[1]] = 0.0  # no correction where u is prescribed
            self._inv_mass[j] = inv
        self.P.zeroEntries()
        compat.mpc_assemble_matrix(self.P, self.a_poisson, self.mpc_p, [], diagval=1.0)
        for i, G in enumerate(self.G):
            G.zeroEntries()
            compat.mpc_assemble_matrix(G, self.a_gradient[i], self.mpc_p, [], diagval=0.0)
        self.P.setNullSpace(self._nullspace)

    def _assemble_dissipation_weight(self) -> None:
        self._m_diss = compat.mpc_assemble_vector(self._b_m, self.L_dissipation, self.mpc_wall).array.copy()
        self._m_diss[self._fixed[0]] = 0.0
        # Crank-Nicolson: half the dissipation on k^{n+1} (the other half on k^n); implicit: all on k^{n+1}
        self._m_diss *= (0.5 if self._k_cn else 1.0) * self.config.sgs.Ce

    def _refresh(self) -> None:
        """eps_m <- eps_f^{n+1}; the matrices, lumped masses and preconditioners again."""
        self.eps_m.x.array[:] = self.eps_f.x.array
        self._assemble_matrices()
        for ksp, A in zip(self.ksp_u, self.A):
            ksp.refresh(A)
        if self.config.scheme.pressure_model == "A":
            self.ksp_p.refresh(self.P)
        if self.k_sgs is not None:
            self._diag0 = self.A[0].getDiagonal(self._diag0)
            self._assemble_dissipation_weight()
        self._since_refresh = 0
        self.refreshes += 1

    # --- state -------------------------------------------------------------------------------------------
    def initialize(self, u0=None, *, u_prev=None, p0=None, eps_f_prev=None, t0: float = 0.0) -> None:
        """The state at t0 [s]: u0 (callable x -> (dim, n) values, Function or None: rest), p0 the pressure
        at t0 - dt/2 (callable, Function or None: 0), u_prev = u(t0 - dt) (else u(t0): the first step's
        Adams-Bashforth velocity is then u(t0)), eps_f(t0 - dt) is not used (Crank-Nicolson needs eps_f at
        t0, eps_f's current value)."""
        self._set_initial_velocity(u0, p0, u_prev)
        self.u_tilde.x.array[:] = self.u.x.array
        for i, f in enumerate(self.u_tilde_c):
            f.x.array[: self.n_owned] = self._owned_component(self.u, i)
            f.x.scatter_forward()
        self.phi.x.array[:] = 0.0
        if self.eps_f is not None:
            self.eps_n.x.array[:] = self.eps_f.x.array
            self._refresh()
        if self.k_sgs is not None:
            for k in (self.k_sgs, self.k_n, self.k_nm1):
                k.x.array[:] = self.config.sgs.k_init
        self._since_refresh = 0
        self.t, self.step_count = float(t0), 0
        self._t0, self._n0 = float(t0), 0
        if hasattr(self._body_force, "reset"):
            self._body_force.reset()

    def _owned_component(self, f: fem.Function, i: int) -> np.ndarray:
        return f.x.array[: self.n_owned * self.dim].reshape(-1, self.dim)[:, i]

    _STATE_FUNCTIONS = ("u", "u_n", "u_nm1", "u_tilde", "p", "phi", "eps_f", "eps_n", "eps_m",
                        "particle_flux", "force", "k_sgs", "k_n", "k_nm1")

    def _state_functions(self) -> dict[str, fem.Function]:
        out = {name: getattr(self, name, None) for name in self._STATE_FUNCTIONS}
        out.update({f.name: f for f in self.u_tilde_c})
        return {k: f for k, f in out.items() if isinstance(f, fem.Function)}


    def get_state(self) -> dict:
        """Copies of everything the next step reads (the layout of VANSSolver.get_state; collective): the
        local arrays of the levels, the KSPs' initial guesses (u_tilde_i, phi, k_sgs), eps_f, its level
        and matrix value eps_m, the coupling's fields; time, counters, steps since the last refresh."""
        functions = {k: f.x.array.copy() for k, f in self._state_functions().items()}
        common = {"scheme": "fractional-step", "t": self.t, "step_count": self.step_count, "t0": self._t0,
                  "n0": self._n0, "dt": float(self.config.dt), "since_refresh": self._since_refresh,
                  "refreshes": self.refreshes, "timings": dict(self.timings)}
        if hasattr(self._body_force, "get_state"):
            common["body_force"] = self._body_force.get_state()
        return self._pack_state(functions, common)


    def set_state(self, state: dict) -> None:
        """Continue from :meth:`get_state` of a solver built from the same configuration and time step:
        the matrices are assembled again from the saved eps_m (the same values, the same matrices), so
        the run goes on bit for bit."""
        if state.get("scheme") != "fractional-step":
            raise ValueError("FractionalStepSolver.set_state: the state was not saved by the fractional-step "
                             "scheme")
        if float(state["dt"]) != float(self.config.dt):
            raise ValueError(f"FractionalStepSolver.set_state: saved with dt = {state['dt']}, this solver "
                             "has "
                             f"dt = {self.config.dt} (Crank-Nicolson half-step pressure: keep dt)")
        self._restore_functions(state)
        self.t, self.step_count = float(state["t"]), int(state["step_count"])
        self._t0, self._n0 = float(state["t0"]), int(state["n0"])
        self.timings.update(state.get("timings", {}))
        if state.get("body_force") is not None and hasattr(self._body_force, "set_state"):
            self._body_force.set_state(state["body_force"])
        if self.eps_f is not None:
            eps_now = self.eps_f.x.array.copy()
            self.eps_f.x.array[:] = self.eps_m.x.array
            self._refresh()
            self.eps_f.x.array[:] = eps_now
        self._since_refresh = int(state["since_refresh"])
        self.refreshes = int(state["refreshes"])

    # --- stepping ----------------------------------------------------------------------------------------

    def _prepare(self, t_new: float) -> None:
        if hasattr(self._body_force, "before_step"):
            self._body_force.before_step(self, (1.0, -1.0, 0.0))
        if self._f is not None:  # at t^{n+1/2} (Crank-Nicolson)
            f = np.atleast_1d(np.asarray(self._body_force(t_new - 0.5 * self.config.dt), dtype=float))
            vec = np.zeros(self.dim)
            vec[: len(f)] = f
            self._f.value = vec
        if self.eps_f is not None:
            self._since_refresh += 1
            if self._since_refresh >= self.config.scheme.matrix_refresh_every:
                local = not np.array_equal(self.eps_f.x.array, self.eps_m.x.array)
                if self.comm.allreduce(local, op=MPI.LOR):
                    with self.timer("matrix_refresh"):
                        self._refresh()

    def step(self) -> None:
        """Advance one time step dt; raises FluidSolveError (naming the sub-solve) on failure."""
        n = self.step_count + 1
        t_new = self._t0 + (n - self._n0) * self.config.dt
        t_start = time.perf_counter()
        self._prepare(t_new)
        if self._van_driest:
            with self.timer("sgs_other"):
                self._damp_filter_width()  # Delta from u_n's friction velocity, for the whole step
                if self.k_sgs is not None:
                    self._assemble_dissipation_weight()
        self._tentative_velocity(n, t_new)
        self._pressure(n, t_new)
        self._correction()
        if self.k_sgs is not None:
            self._k_equation(n, t_new)
        self._finish(n, t_new)
        if hasattr(self._body_force, "after_step"):
            self._body_force.after_step(self)
        self.timings["step"] = self.timings.get("step", 0.0) + time.perf_counter() - t_start

    def _tentative_velocity(self, n: int, t: float) -> None:
        with self.timer("momentum_assembly"):
            b = compat.mpc_assemble_vector(self._b_u, self.L_momentum, self.mpc_u)
            rhs = b.array.reshape(-1, self.dim)
            lag = None
            if self.L_lag is not None:
                lag = compat.mpc_assemble_vector(self._b_lag, self.L_lag, self.mpc_u).array
                lag = lag.reshape(-1, self.dim)
        its = 0
        for i in range(self.dim):
            j = self._component(i)
            with self.timer("velocity_other"):
                x, r = self._x[j], self._r[j]
                x.array[:] = self._owned_component(self.u_n, i)
                self.B[j].mult(x, r)
                self.G[i].mult(compat.petsc_vector(self.p), self._g[i])
                r.array[:] -= self._g[i].array / self.config.rho
                # the explicit terms as M M_L^{-1} E: their lumped projection (fesed.forms.fractional_step)
                x.array[:] = rhs[:, i] * self._inv_mass1[j]
                self.M[j].multAdd(x, r, r)
                if lag is not None:
                    r.array[:] += lag[:, i]
                r.array[self._fixed[j]] = 0.0
            with self.timer("velocity_ksp"):
                target = self.u_tilde_c[i]
                self.ksp_u[j].solve(r, compat.petsc_vector(target), n, t, "u")
                its += self.ksp_u[j].iterations
            with self.timer("velocity_other"):
                compat.mpc_backsubstitution(self.mpcs[i], target)
                self._owned_component(self.u_tilde, i)[:] = target.x.array[: self.n_owned]
        self.iterations["velocity"] = its
        with self.timer("velocity_other"):
            self.u_tilde.x.scatter_forward()

    def _pressure(self, n: int, t: float) -> None:
        with self.timer("pressure_assembly"):
            if self._pressure_by_matrix:
                b = self._b_p
                b.zeroEntries()
                for i, G in enumerate(self.G):
                    G.multTransposeAdd(compat.petsc_vector(self.u_tilde_c[i]), b, b)
                b.scale(self.config.rho / self.config.dt)
            else:
                b = compat.mpc_assemble_vector(self._b_p, self.L_pressure, self.mpc_p)
            self._nullspace.remove(b)
        with self.timer("pressure_ksp"):
            self.ksp_p.solve(b, compat.petsc_vector(self.phi), n, t, "p")
            self.iterations["pressure"] = self.ksp_p.iterations
        with self.timer("pressure_other"):
            compat.mpc_backsubstitution(self.mpc_p, self.phi)
            self.p.x.array[:] += self.phi.x.array  # p^{n+1/2} = p^{n-1/2} + phi

    def _correction(self) -> None:
        with self.timer("correction"):
            dt = self.config.dt
            if self.L_correction is not None:  # eps_f: the exact weights of this step
                # (the slaves of the wall constraint hold for y too where u_y is free: the dofs where the
                # two differ are the top's, prescribed for u_y)
                grad_phi = compat.mpc_assemble_vector(self._b_c, self.L_correction,
                                                      self.mpc_u).array.reshape(-1, self.dim)
                ml = compat.mpc_assemble_vector(self._b_ml, self.L_mass_now, self.mpc_wall).array
                inv_now = np.zeros_like(ml)
                inv_now[ml > 0] = 1.0 / ml[ml > 0]
            for i in range(self.dim):
                j = self._component(i)
                if self.L_correction is not None:
                    inv = inv_now * (self._inv_mass[j] > 0)  # 0 where u_i is prescribed
                    corr = dt * inv * grad_phi[:, i]
                else:
                    self.G[i].mult(compat.petsc_vector(self.phi), self._g[i])
                    corr = (dt / self.config.rho) * self._inv_mass[j] * self._g[i].array
                self._owned_component(self.u, i)[:] = self._owned_component(self.u_tilde, i) - corr
            compat.mpc_backsubstitution(self.mpc_u, self.u)
            if not self.comm.allreduce(bool(np.isfinite(self.u.x.array).all()), op=MPI.LAND):
                raise FluidSolveError("correction", self.step_count + 1, self.t + self.config.dt,
                                      "the velocity holds NaN or Inf", "u")

    def _k_equation(self, n: int, t: float) -> None:
        with self.timer("sgs_assembly"):
            b = compat.mpc_assemble_vector(self._b_k, self.L_k, self.mpc_wall)
            lag = (None if self.L_k_lag is None
                   else compat.mpc_assemble_vector(self._b_k_lag, self.L_k_lag, self.mpc_wall))
        with self.timer("sgs_other"):
            no = self.n_owned
            kn, knm1 = self.k_n.x.array[:no], self.k_nm1.x.array[:no]
            d = self._m_diss * np.sqrt(np.maximum(1.5 * kn - 0.5 * knm1, 0.0))
            x, r = self._x[0], self._r[0]
            x.array[:] = kn
            self.B[0].mult(x, r)
            if self._k_cn:
                r.array[:] -= d * kn
            x.array[:] = b.array * self._inv_mass1[0]  # the lumped projection, as for the momentum
            self.M[0].multAdd(x, r, r)
            if lag is not None:
                r.array[:] += lag.array
            r.array[self._fixed[0]] = 0.0
            self.A[0].copy(self.A_k, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            self._diag.array[:] = self._diag0.array + d
            self.A_k.setDiagonal(self._diag)
        with self.timer("sgs_ksp"):
            self.ksp_k.solve(r, compat.petsc_vector(self.k_sgs), n, t, "k_sgs")
            self.iterations["sgs"] = self.ksp_k.iterations
        with self.timer("sgs_other"):
            compat.mpc_backsubstitution(self.mpc_wall, self.k_sgs)
            np.maximum(self.k_sgs.x.array, 0.0, out=self.k_sgs.x.array)

    def _finish(self, n: int, t_new: float) -> None:
        self.u_nm1.x.array[:] = self.u_n.x.array
        self.u_n.x.array[:] = self.u.x.array
        if self.eps_f is not None:
            self.eps_n.x.array[:] = self.eps_f.x.array
        if self.k_sgs is not None:
            self.k_nm1.x.array[:] = self.k_n.x.array
            self.k_n.x.array[:] = self.k_sgs.x.array
        self.t, self.step_count = t_new, n


    # --- diagnostics -------------------------------------------------------------------------------------
    def momentum(self) -> np.ndarray:
        """int u dx [m^4/s] (dim,) (times rho_f: the fluid momentum without eps_f); collective."""
        if not hasattr(self, "_momentum_forms"):
            self._momentum_forms = [fem.form(self.u[i] * ufl.dx) for i in range(self.dim)]
        return np.array([self.comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM)
                         for f in self._momentum_forms])

    def kinetic_energy(self) -> float:
        """int |u|^2 / 2 dx [m^5/s^2]; collective."""
        if not hasattr(self, "_energy_form"):
            self._energy_form = fem.form(0.5 * ufl.inner(self.u, self.u) * ufl.dx)
        return self.comm.allreduce(fem.assemble_scalar(self._energy_form), op=MPI.SUM)

    def mass_residual(self) -> float:
        """max_i |int div(eps_f u + eps_s U_s) q_i| over the periodic pressure basis [m^3/s]; collective."""
        if not hasattr(self, "_mass_form"):
            flux = self.u if self.eps_f is None else self.eps_f * self.u
            if self.particle_flux is not None:
                flux = flux + self.particle_flux
            self._mass_form = fem.form(ufl.div(flux) * ufl.TestFunction(self.Q) * ufl.dx)
            self._mass_vec = compat.mpc_create_vector(self.mpc_p)
        b = compat.mpc_assemble_vector(self._mass_vec, self._mass_form, self.mpc_p)
        return b.norm(PETSc.NormType.NORM_INFINITY)


    def diffusion_number(self) -> float:
        """max over cells of dt nu_sgs sum_i 1 / h_i^2, h_i the cell's extent along axis i (nu_sgs at the k or
        u of the last step; 0 without SGS): the explicit SGS diffusion's stability number. Forward-Euler-like
        explicit diffusion is stable below about 0.5; on wall-stretched cells the thin h_y sets it, while
        nu_sgs grows with Delta = the cube root of the cell volume (benchmarks/results/
        stability_map_les.json); collective."""
        if self.nu_sgs is None:
            return 0.0
        if not hasattr(self, "_nu_cell"):
            D = compat.dg0_space(self.domain.mesh)
            self._nu_cell = fem.Function(D)
            self._nu_expr = compat.expression(self.nu_sgs, D)
        self._nu_cell.interpolate(self._nu_expr)
        inv_h, cell_dofs = self._cell_extents()
        nu = self._nu_cell.x.array[cell_dofs]
        local = float(np.max(nu * np.sum(inv_h**2, axis=1), initial=0.0)) * self.config.dt
        return self.comm.allreduce(local, op=MPI.MAX)
