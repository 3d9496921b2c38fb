"""Periodicity: the steady body-force-driven flow between a no-slip bed and a free-slip top is
half-Poiseuille, u_x = f y (2H - y) / (2 nu), a quadratic that P2 / Q2 reproduce exactly, so the discrete
steady state must match it to solver tolerance, through the periodic constraint (x, and z in 3D).

Run under ``mpirun -n 2`` as well: every check is collective.
"""

from mpi4py import MPI

import numpy as np
import pytest

from fesed.fluid import ChannelConfig, FluidConfig, SchemeConfig, SteadyForcing
from fesed.fluid.analytic import half_poiseuille
from fesed.fluid.mesh import build_channel
from fesed.fluid.solver import VANSSolver

TIGHT = {name: {"ksp_rtol": 1e-13, "ksp_atol": 1e-15}
         for name in ("momentum", "pressure", "correction", "pressure_update")}


@pytest.mark.parametrize("depth,cell,scheme,nx", [
    (None, "triangle", "ipcs", 3),
    (None, "quadrilateral", "ipcs", 3),
    (None, "quadrilateral", "coupled", 3),
    (0.5, "hexahedron", "ipcs", 2),
    (0.5, "tetrahedron", "coupled", 2),
])
def test_half_poiseuille_exact(depth, cell, scheme, nx):
    f, nu, H = 2.0, 0.5, 1.0
    cfg = ChannelConfig(length=1.5, height=H, depth=depth, nx=nx, ny=4, nz=2, grading=3.0, cell=cell,
                        forcing=SteadyForcing(f), start="rest",
                        fluid=FluidConfig(nu=nu, dt=50.0,
                                          scheme=SchemeConfig(scheme=scheme, petsc_options=TIGHT)))
    domain = build_channel(cfg)
    solver = VANSSolver(domain, cfg.fluid, body_force=cfg.f_x)
    solver.initialize(None)
    for _ in range(30):
        solver.step()
    V = solver.V
    n = V.dofmap.index_map.size_local
    X = V.tabulate_dof_coordinates()[:n]
    u = solver.u.x.array[: n * solver.dim].reshape(-1, solver.dim)
    exact = half_poiseuille(X[:, 1], f, nu, H)
    err = solver.comm.allreduce(float(np.max(np.abs(u[:, 0] - exact), initial=0.0)), op=MPI.MAX)
    cross = solver.comm.allreduce(float(np.max(np.abs(u[:, 1:]), initial=0.0)), op=MPI.MAX)
    scale = half_poiseuille(H, f, nu, H)
    assert err < 1e-9 * scale, f"max |u_x - exact| = {err:.3e} (scale {scale})"
    assert cross < 1e-9 * scale, f"max |u_y|, |u_z| = {cross:.3e}"
    # the periodic pair carries the same values (slaves were set from their masters)
    at_l = np.isclose(X[:, 0], cfg.length)
    assert np.allclose(u[at_l, 0], half_poiseuille(X[at_l, 1], f, nu, H), atol=1e-9 * scale)


@pytest.mark.parametrize("depth,cell", [(None, "quadrilateral"), (0.5, "hexahedron"), (0.5, "tetrahedron")])
def test_constraint_ties_slave_faces_to_masters(depth, cell):
    """Back-substitution gives every dof on x = L (z = W) the value of its partner on x = 0 (z = 0): a
    field equal to x + 10 z everywhere ends up with 0 + 0 on the slave faces, edges and corners."""
    from fesed import dolfinx_compat as compat

    cfg = ChannelConfig(length=1.5, height=1.0, depth=depth, nx=3, ny=2, nz=2, cell=cell, forcing=None,
                        start="rest")
    solver = VANSSolver(build_channel(cfg), cfg.fluid)
    u = solver.u
    u.interpolate(lambda x: np.stack([x[0] + 10 * x[2]] * solver.dim))
    compat.mpc_backsubstitution(solver.mpc_u, u)
    n = solver.V.dofmap.index_map.size_local
    X = solver.V.tabulate_dof_coordinates()[:n]
    vals = u.x.array[: n * solver.dim].reshape(-1, solver.dim)[:, 0]
    on_bed = np.isclose(X[:, 1], 0.0)  # Dirichlet dofs are not slaves
    expected = np.where(np.isclose(X[:, 0], 1.5), 0.0, X[:, 0])
    expected += 10 * np.where(np.isclose(X[:, 2], 0.5), 0.0, X[:, 2])
    assert np.allclose(vals[~on_bed], expected[~on_bed])
    slaves = solver.comm.allreduce(solver.mpc_u.num_local_slaves, op=MPI.SUM)
    assert slaves > 0
