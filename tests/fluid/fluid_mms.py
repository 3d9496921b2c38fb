"""Manufactured VANS solution for the fluid tests: a periodic channel [0, 1] x [0, 1] with prescribed,
space- and time-varying eps_f and eps_s U_s.

u, p, eps_f and the stream function psi of the mixture flux are chosen; eps_s U_s = curl(psi) - eps_f u
makes (2a) hold exactly, and the momentum source F_fp is eq. (2b) applied to the exact fields (UFL's
symbolic derivatives). The fields meet the channel's conditions: u = 0 on the bed, u_y = 0 and
du_x/dy = 0 on the free-slip top, periodic in x; eps_s U_s . n = 0 on both walls.
"""

from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.fluid import ChannelConfig, FluidConfig, SchemeConfig
from fesed.fluid.mesh import build_channel
from fesed.fluid.solver import VANSSolver


def exact_fields(msh, t, pressure_model: str):
    """UFL expressions (u, p, eps_f, eps_s U_s, F_fp) at the time ``t`` (a dolfinx Constant); nu = NU."""
    x = ufl.SpatialCoordinate(msh)
    tv = ufl.variable(t)
    pi = ufl.pi
    ux = ufl.sin(pi * x[1] / 2) * (1 + 0.3 * ufl.sin(2 * pi * x[0])) * ufl.cos(tv)
    uy = 0.4 * ufl.sin(pi * x[1]) * ufl.cos(2 * pi * x[0]) * ufl.sin(tv + 0.3)
    u = ufl.as_vector((ux, uy))
    eps = 0.7 + 0.2 * ufl.sin(2 * pi * x[0]) * ufl.cos(pi * x[1]) * ufl.cos(tv)
    p = ufl.cos(2 * pi * x[0]) * ufl.sin(pi * x[1]) * ufl.sin(tv)
    psi = 0.2 * ufl.sin(2 * pi * x[0]) * ufl.sin(pi * x[1]) * ufl.cos(tv)
    J = ufl.as_vector((psi.dx(1), -psi.dx(0)))
    flux = J - eps * u
    e_p = eps if pressure_model == "A" else 1.0
    F = (ufl.diff(eps * u, tv) + ufl.div(ufl.outer(u, eps * u)) + e_p * ufl.grad(p) / RHO
         - eps * ufl.div(NU * ufl.grad(u)))
    return u, p, eps, flux, F


NU, RHO = 0.05, 1.0


class MMSRun:
    """A VANSSolver on the manufactured problem; ``run(t_end)`` returns the L2 errors (u, p) at t_end.

    ``domain``: reuse the mesh of another run (same partition, so the coefficients compare one to one)."""

    def __init__(self, n: int, dt: float, *, cell="triangle", scheme="ipcs", pressure_model="B",
                 rotational=True, convection="newton", comm=None, petsc_options=None, quad=6, domain=None):
        from mpi4py import MPI

        cfg = ChannelConfig(length=1.0, height=1.0, depth=None, nx=n, ny=n, cell=cell, forcing=None,
                            start="rest")
        self.domain = domain if domain is not None else build_channel(cfg, comm or MPI.COMM_WORLD)
        msh = self.domain.mesh
        self.t = fem.Constant(msh, 0.0)
        self.fluid = FluidConfig(nu=NU, rho=RHO, dt=dt, degree=2, eps_degree=2, scheme=SchemeConfig(
            scheme=scheme, pressure_model=pressure_model, rotational=rotational, convection=convection,
            quadrature_degree=quad, petsc_options=petsc_options or {}))
        u, p, eps, flux, F = exact_fields(msh, self.t, pressure_model)
        self.exact = {"u": u, "p": p, "eps": eps}
        self.solver = VANSSolver(self.domain, self.fluid, eps_f=True, particle_flux=flux, force=F)
        s = self.solver
        self._eps_expr = compat.expression(eps, s.eps_f.function_space)
        self._u_expr = compat.expression(u, s.u.function_space)
        self._p_expr = compat.expression(p, s.p.function_space)
        self._set_time(-dt)
        u_prev = fem.Function(s.u.function_space)
        u_prev.interpolate(self._u_expr)
        eps_prev = fem.Function(s.eps_f.function_space)
        eps_prev.interpolate(self._eps_expr)
        self._set_time(0.0)
        s.eps_f.interpolate(self._eps_expr)
        s.initialize(self._u_expr, u_prev=u_prev, p0=self._p_expr, eps_f_prev=eps_prev, t0=0.0)

    def _set_time(self, t: float) -> None:
        self.t.value = t

    def step(self) -> None:
        s = self.solver
        self._set_time(s.t + self.fluid.dt)
        s.eps_f.interpolate(self._eps_expr)
        s.step()

    def run(self, t_end: float) -> tuple[float, float]:
        s = self.solver
        while s.t < t_end - 1e-9:
            self.step()
        return self.errors()

    def errors(self) -> tuple[float, float]:
        """L2 errors of u and of p (both means removed for p) at the solver's time; collective."""
        s, msh, comm = self.solver, self.domain.mesh, self.domain.comm
        self._set_time(s.t)
        dx = ufl.dx(metadata={"quadrature_degree": 8})
        du = s.u - self.exact["u"]
        eu = compat.assemble_scalar(fem.form(ufl.inner(du, du) * dx), comm)
        area = compat.assemble_scalar(fem.form(1.0 * dx(domain=msh)), comm)
        dp = s.p - self.exact["p"]
        mean = compat.assemble_scalar(fem.form(dp * dx), comm) / area
        ep = compat.assemble_scalar(fem.form((dp - mean) ** 2 * dx), comm)
        return float(np.sqrt(eu)), float(np.sqrt(ep))


def orders(errors: list[float]) -> list[float]:
    """Observed orders log2(e_i / e_(i+1)) for a ladder refined by 2."""
    return [float(np.log2(a / b)) for a, b in zip(errors[:-1], errors[1:])]
