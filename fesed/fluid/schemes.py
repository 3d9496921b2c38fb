"""Pressure-velocity coupling schemes of :class:`~fesed.fluid.solver.VANSSolver`, one class per scheme,
one method per sub-step of the algorithm (the forms are in ``fesed.forms.vans``)."""

from __future__ import annotations

from petsc4py import PETSc

import numpy as np
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.fluid.linear import LinearSubSolve
from fesed.fluid.periodic import periodic_constraint
from fesed.forms import vans


def _momentum_deps(solver) -> set[str]:
    """What the momentum matrix depends on: the BDF weight a0, eps_f^{n+1} and, through the advecting
    velocity or the eddy viscosity, the solution of the last steps (and, through a user term, anything)."""
    deps = {"bdf", "eps"}
    if (solver.config.scheme.convection in ("newton", "implicit") or solver.nu_sgs is not None
            or solver.coefficients.extra_terms):
        deps.add("always")
    return deps


class IPCSScheme:
    """Incremental pressure correction, standard or rotational (Guermond, Minev & Shen 2006), BDF2.

    Sub-steps per time step: :meth:`tentative_velocity` (momentum with p^n), :meth:`pressure_correction`
    (Poisson problem for phi), :meth:`velocity_correction` (L2(eps_f) projection), :meth:`pressure_update`.
    """

    @staticmethod
    def spaces(msh, degree: int):
        return (compat.lagrange_space(msh, degree, "vector"), compat.lagrange_space(msh, degree - 1), None)

    def __init__(self, solver):
        s = self.solver = solver
        opts = s.config.scheme.petsc_options
        c = s.coefficients
        mode = s.config.scheme.convection
        self.rotational = s.config.scheme.rotational
        u, v = ufl.TrialFunction(s.V), ufl.TestFunction(s.V)
        p, q = ufl.TrialFunction(s.Q), ufl.TestFunction(s.Q)
        a, L = vans.tentative_velocity(u, v, p_n=s.p, u_n=s.u_n, u_nm1=s.u_nm1, u_adv=s.u_adv, c=c,
                                       convection_mode=mode, convection_form=s.config.scheme.convection_form)
        self.momentum = LinearSubSolve("momentum", a, L, s.mpc_u, s.bcs_u, options=opts.get("momentum"),
                                       comm=s.comm)
        a, L = vans.pressure_correction(p, q, u_tilde=s.u_tilde, c=c)
        self.pressure = LinearSubSolve("pressure", a, L, s.mpc_p, [], options=opts.get("pressure"),
                                       nullspace=True, comm=s.comm)
        a, L = vans.velocity_correction(u, v, u_tilde=s.u_tilde, phi=s.phi, c=c)
        self.correction = LinearSubSolve("correction", a, L, s.mpc_u, s.bcs_u,
                                         options=opts.get("correction"), comm=s.comm)
        self.update = None
        if self.rotational:
            a, L = vans.pressure_update(p, q, p_n=s.p_n, phi=s.phi, u_tilde=s.u_tilde, c=c, rotational=True)
            self.update = LinearSubSolve("pressure_update", a, L, s.mpc_p, [],
                                         options=opts.get("pressure_update"), comm=s.comm)
        model_a = s.config.scheme.pressure_model == "A"
        self.deps = {"momentum": _momentum_deps(s), "pressure": {"eps"} if model_a else set(),
                     "correction": {"eps"}, "pressure_update": set()}
        self._weak_mass = None

    def _solve(self, sub: LinearSubSolve, deps_key: str, x, n: int, t: float) -> None:
        if not sub.assembled or self.solver.needs_assembly(self.deps[deps_key]):
            sub.assemble_matrix()
        sub.solve(x, step=n, t=t)

    def tentative_velocity(self, n: int, t: float) -> None:
        """u_tilde from the momentum equation (2b) with the pressure of the last step."""
        self._solve(self.momentum, "momentum", self.solver.u_tilde, n, t)

    def pressure_correction(self, n: int, t: float) -> None:
        """phi: int e_p grad phi . grad q = (a0 rho / dt) int (eps_f u_tilde + eps_s U_s) . grad q."""
        self._solve(self.pressure, "pressure", self.solver.phi, n, t)

    def velocity_correction(self, n: int, t: float) -> None:
        """u: the L2(eps_f) projection of u_tilde - dt e_p grad phi / (a0 rho eps_f) onto V."""
        self._solve(self.correction, "correction", self.solver.u, n, t)

    def pressure_update(self, n: int, t: float) -> None:
        """p = p_n + phi (standard), minus rho nu_eff div(eps_f u_tilde + eps_s U_s) / eps_f (rotational)."""
        s = self.solver
        s.p_n.x.array[:] = s.p.x.array
        if self.update is None:
            s.p.x.array[:] += s.phi.x.array
        else:
            self._solve(self.update, "pressure_update", s.p, n, t)

    def step(self, n: int, t: float) -> None:
        s = self.solver
        for name in ("tentative_velocity", "pressure_correction", "velocity_correction", "pressure_update"):
            with s.timer(name):
                getattr(self, name)(n, t)

    def weak_mass_residual(self) -> float:
        """max_i |int (eps_f w + eps_s U_s) . grad q_i| for the projected velocity
        w = u_tilde - dt e_p grad phi / (a0 rho eps_f): zero to the pressure solver's tolerance;
        collective."""
        s = self.solver
        if self._weak_mass is None:
            q = ufl.TestFunction(s.Q)
            c = s.coefficients
            form = vans.weak_mass_residual(s.u_tilde, q, c)
            e_p = vans.pressure_weight(c)
            grad_phi = ufl.grad(s.phi) if e_p is None else e_p * ufl.grad(s.phi)
            form -= (c.dt / (c.bdf[0] * c.rho)) * ufl.inner(grad_phi, ufl.grad(q)) * c.dx
            self._weak_mass = (fem.form(form), compat.mpc_create_vector(s.mpc_p))
        b = compat.mpc_assemble_vector(self._weak_mass[1], self._weak_mass[0], s.mpc_p)
        return b.norm(PETSc.NormType.NORM_INFINITY)


class CoupledScheme:
    """Monolithic BDF2 Taylor-Hood: (2a) and (2b) in one linear system per step (direct solver by default,
    options prefix ``fesed_coupled_``). The pressure is pinned to 0 at one corner of the top (x = x_min)."""

    @staticmethod
    def spaces(msh, degree: int):
        W = compat.taylor_hood_space(msh, degree)
        return W.sub(0).collapse()[0], W.sub(1).collapse()[0], W

    def __init__(self, solver):
        s = self.solver = solver
        W = s.W
        bcs = s.velocity_bcs(None, sub=W.sub(0)) + [self._pressure_pin(W)]
        # dolfinx_mpc 0.5 mis-constrains a blocked (vector) sub-space of a mixed space: one per component
        subs = [W.sub(0).sub(i) for i in range(s.dim)] + [W.sub(1)]
        self.mpc = periodic_constraint(W, s.domain, bcs, subspaces=subs)
        self.w = fem.Function(self.mpc.function_space, name="w")
        self.u_map = np.asarray(W.sub(0).collapse()[1])
        self.p_map = np.asarray(W.sub(1).collapse()[1])
        (u, p), (v, q) = ufl.TrialFunctions(W), ufl.TestFunctions(W)
        a, L = vans.coupled(u, p, v, q, u_n=s.u_n, u_nm1=s.u_nm1, u_adv=s.u_adv, c=s.coefficients,
                            convection_mode=s.config.scheme.convection,
                            convection_form=s.config.scheme.convection_form)
        self.system = LinearSubSolve("coupled", a, L, self.mpc, bcs, comm=s.comm,
                                     options=s.config.scheme.petsc_options.get("coupled"))
        self.deps = _momentum_deps(s)

    def _pressure_pin(self, W):
        d = self.solver.domain
        Qc = W.sub(1).collapse()[0]
        corner = d.lo.copy()
        corner[1] = d.hi[1]

        def at_corner(x):
            return np.all(np.abs(x[: d.dim] - corner[: d.dim, None]) < 1e3 * d.tol, axis=0)

        dofs = fem.locate_dofs_geometrical((W.sub(1), Qc), at_corner)
        return fem.dirichletbc(fem.Function(Qc), dofs, W.sub(1))

    def step(self, n: int, t: float) -> None:
        s = self.solver
        with s.timer("coupled"):
            if not self.system.assembled or s.needs_assembly(self.deps):
                self.system.assemble_matrix()
            self.system.solve(self.w, step=n, t=t)
            s.u.x.array[: len(self.u_map)] = self.w.x.array[self.u_map]
            s.p.x.array[: len(self.p_map)] = self.w.x.array[self.p_map]
            s.u.x.scatter_forward()
            s.p.x.scatter_forward()
