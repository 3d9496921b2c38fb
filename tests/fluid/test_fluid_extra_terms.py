"""The momentum extension point from outside the package: a user's UFL term changes the channel flow by
the analytic amount.

The term defined here is a constant body force f along x (per unit mass). Between the no-slip bed (y = 0)
and the free-slip top (y = H) the steady flow is then half-Poiseuille, u_x = f y (2H - y) / (2 nu)
(fesed.fluid.analytic.half_poiseuille), a quadratic that Q2 / P2 reproduce exactly: the discrete steady
state must match it to solver tolerance. With the solver's own forcing as well, the two add.
"""
from mpi4py import MPI

import numpy as np
import pytest
import ufl

from fesed.fluid import ChannelConfig, FluidConfig, SchemeConfig, SteadyForcing
from fesed.fluid.analytic import half_poiseuille
from fesed.fluid.channel import VANSChannel

TIGHT = {name: {"ksp_rtol": 1e-13, "ksp_atol": 1e-15}
         for name in ("momentum", "pressure", "correction", "pressure_update")}
F_USER, NU, H = 2.0, 0.5, 1.0


def body_force(c):
    """The user's term: + f e_x, f = F_USER m/s^2 (eps_f = 1 here)."""
    f = ufl.as_vector([F_USER] + [0.0] * (len(c.v) - 1))
    return ufl.inner(f, c.v) * c.dx


def steady_ux(cfg, terms):
    channel = VANSChannel(cfg, extra_terms=terms)
    solver = channel.solver
    for _ in range(30):
        solver.step()
    n = solver.V.dofmap.index_map.size_local
    X = solver.V.tabulate_dof_coordinates()[:n]
    u = solver.u.x.array[: n * solver.dim].reshape(-1, solver.dim)
    return solver, X[:, 1], u


@pytest.mark.parametrize("depth,cell,scheme,forcing", [
    (0.5, "hexahedron", "ipcs", None),
    (0.5, "tetrahedron", "coupled", None),
    (None, "quadrilateral", "ipcs", 1.0),     # the solver's own forcing f_x = 1 and the user's add
])
def test_user_body_force_gives_half_poiseuille(depth, cell, scheme, forcing):
    cfg = ChannelConfig(length=1.5, height=H, depth=depth, nx=2, ny=4, nz=2, grading=3.0, cell=cell,
                        forcing=None if forcing is None else SteadyForcing(forcing), start="rest",
                        fluid=FluidConfig(nu=NU, dt=50.0, scheme=SchemeConfig(scheme=scheme,
                                                                              petsc_options=TIGHT)))
    solver, y, u = steady_ux(cfg, [body_force])
    f_total = F_USER + (forcing or 0.0)
    exact = half_poiseuille(y, f_total, NU, H)
    scale = half_poiseuille(H, f_total, NU, H)
    err = solver.comm.allreduce(float(np.max(np.abs(u[:, 0] - exact), initial=0.0)), op=MPI.MAX)
    cross = solver.comm.allreduce(float(np.max(np.abs(u[:, 1:]), initial=0.0)), op=MPI.MAX)
    assert err < 1e-9 * scale, f"max |u_x - exact| = {err:.3e} (scale {scale})"
    assert cross < 1e-9 * scale


def test_a_linear_damping_term_is_implicit():
    """A term linear in u, -k u (a Darcy-like drag), moves to the matrix: the steady uniform flow under the
    forcing f is u = f / k away from the bed layer; here checked on the whole profile against the exact
    1D solution of nu u'' - k u + f = 0, u(0) = 0, u'(H) = 0 to the Q2 discretisation error."""
    k, f = 4.0, 1.0

    def damping(c):
        return -k * ufl.inner(c.u, c.v) * c.dx

    cfg = ChannelConfig(length=1.0, height=H, depth=None, nx=2, ny=16, cell="quadrilateral",
                        forcing=SteadyForcing(f), start="rest",
                        fluid=FluidConfig(nu=NU, dt=50.0, scheme=SchemeConfig(petsc_options=TIGHT)))
    solver, y, u = steady_ux(cfg, [damping])
    m = np.sqrt(k / NU)
    exact = f / k * (1.0 - np.cosh(m * (H - y)) / np.cosh(m * H))
    err = float(np.max(np.abs(u[:, 0] - exact)))
    assert err < 1e-4 * f / k, f"max |u_x - exact| = {err:.3e}"


def test_a_term_must_return_a_form():
    cfg = ChannelConfig(length=1.0, height=H, depth=None, nx=1, ny=2, cell="quadrilateral",
                        forcing=None, start="rest", fluid=FluidConfig(nu=NU, dt=1.0))
    with pytest.raises(TypeError, match="extra_terms\\[0\\].*expected a ufl.Form"):
        VANSChannel(cfg, extra_terms=[lambda c: F_USER])
