"""SGS models: the one-equation (kEqn) forms reach the production = dissipation equilibrium in homogeneous
shear, where they reduce to Smagorinsky with Cs^2 = Ck sqrt(Ck / Ce) (Yoshizawa & Horiuti 1985); both
models run inside the channel solver."""

from petsc4py import PETSc

import numpy as np
import pytest
import ufl
from dolfinx import fem

import fesed.dolfinx_compat as compat
from fesed.fluid import ChannelConfig, FluidConfig, SGSConfig, SteadyForcing
from fesed.fluid.channel import VANSChannel
from fesed.fluid.linear import LinearSubSolve
from fesed.fluid.mesh import build_channel
from fesed.fluid.periodic import periodic_constraint
from fesed.forms import sgs


def test_keqn_equilibrium_in_homogeneous_shear():
    """u = (gamma y, 0) in a box periodic in x (so that no boundary lets k in): uniform k is convected and
    diffused by nothing, and production = dissipation gives k = Ck Delta^2 gamma^2 / Ce."""
    domain = build_channel(ChannelConfig(length=1.0, height=1.0, depth=None, nx=4, ny=4, cell="triangle",
                                         forcing=None, start="rest"))
    msh = domain.mesh
    gamma, Ck, Ce, Delta, nu = 3.0, 0.094, 1.048, 0.05, 1e-6
    u = fem.Function(compat.lagrange_space(msh, 2, "vector"))
    u.interpolate(lambda x: np.stack([gamma * x[1], 0 * x[1]]))
    K = compat.lagrange_space(msh, 1)
    k_n, k_nm1 = fem.Function(K), fem.Function(K)
    k_n.x.array[:] = 1e-6
    delta = fem.Constant(msh, PETSc.ScalarType(Delta))
    nu_sgs = sgs.nu_keqn(k_n, delta, Ck)
    bdf = tuple(fem.Constant(msh, PETSc.ScalarType(c)) for c in (1.0, -1.0, 0.0))
    a, L = sgs.k_equation(ufl.TrialFunction(K), ufl.TestFunction(K), k_n=k_n, k_nm1=k_nm1, u=u, u_prod=u,
                          nu=nu, nu_sgs=nu_sgs, delta=delta, Ce=Ce, bdf=bdf,
                          dt=fem.Constant(msh, PETSc.ScalarType(1.0)))
    mpc = periodic_constraint(K, domain, [])
    k_new = fem.Function(mpc.function_space)
    problem = LinearSubSolve("sgs", a, L, mpc, [], options={"ksp_type": "preonly", "pc_type": "lu"})
    for step in range(60):
        problem.assemble_matrix()
        problem.solve(k_new, step=step, t=0.0)
        k_n.x.array[:] = k_new.x.array[: len(k_n.x.array)]
    k_eq = Ck * Delta**2 * gamma**2 / Ce
    assert np.allclose(k_new.x.array, k_eq, rtol=1e-8), (k_new.x.array.min(), k_new.x.array.max(), k_eq)
    # the eddy viscosity is then Smagorinsky's with Cs^2 = Ck sqrt(Ck / Ce), |S| = gamma
    nu_t = Ck * np.sqrt(k_eq) * Delta
    assert np.isclose(nu_t, Ck * np.sqrt(Ck / Ce) * Delta**2 * gamma, rtol=1e-12)
    expr = compat.expression(sgs.nu_smagorinsky(u, delta, np.sqrt(Ck * np.sqrt(Ck / Ce))), K)
    smag = fem.Function(K)
    smag.interpolate(expr)
    assert np.allclose(smag.x.array, nu_t, rtol=1e-10)


@pytest.mark.parametrize("model", ["keqn", "smagorinsky"])
def test_sgs_models_run_in_the_channel(model):
    cfg = ChannelConfig(length=0.02, height=0.01, depth=0.01, nx=2, ny=3, nz=2, grading=2.0,
                        forcing=SteadyForcing(5.0), start="rest",
                        fluid=FluidConfig(dt=2e-3, sgs=SGSConfig(model=model, k_init=1e-5)))
    ch = VANSChannel(cfg)
    s = ch.solver
    for _ in range(4):
        s.step()
    vol = compat.assemble_scalar(fem.form(1.0 * ufl.dx(domain=ch.domain.mesh)), s.comm)
    mean_nu_sgs = compat.assemble_scalar(fem.form(s.nu_sgs * ufl.dx), s.comm) / vol
    assert np.isfinite(mean_nu_sgs) and mean_nu_sgs > 0
    if model == "keqn":
        assert s.k_sgs.x.array.min() >= 0.0 and np.isfinite(s.k_sgs.x.array).all()
        assert "k_sgs" in s.fields()
        assert np.allclose(ch.averager.average(s.k_sgs)[0] >= 0, True)


@pytest.mark.parametrize("cell", ["tetrahedron", "triangle"])
def test_van_driest_filter_width_follows_the_bed_shear(cell):
    """u = (gamma y, 0, 0): bed shear nu gamma, u_tau = sqrt(nu gamma); Delta = min(Delta_cell,
    kappa/C_delta y (1 - exp(-y u_tau / (nu A+)))) at every cell midpoint, Delta_cell far from the bed."""
    three_d = cell == "tetrahedron"
    nu, gamma, height = 1e-6, 400.0, 0.01   # u_tau = 0.02 m/s, y+ = 200 at the top
    extent = dict(depth=0.01, nz=2) if three_d else dict(depth=None)
    cfg = ChannelConfig(length=0.02, height=height, nx=2, ny=8, grading=3.0, cell=cell,
                        forcing=SteadyForcing(5.0), start="rest", **extent,
                        fluid=FluidConfig(nu=nu, dt=2e-3, sgs=SGSConfig(
                            model="keqn", wall_damping="van-driest", A_plus=26.0, C_delta=0.158)))
    s = VANSChannel(cfg).solver
    dim = 3 if three_d else 2
    u_tau = np.sqrt(nu * gamma)
    s.u_n.interpolate(lambda x: np.stack([gamma * x[1]] + [0 * x[1]] * (dim - 1)))
    assert s.friction_velocity() == pytest.approx(u_tau, rel=1e-10)
    s._prepare(s.t + s.config.dt)
    D = s.delta.function_space
    vol = fem.assemble_vector(fem.form(ufl.TestFunction(D) * ufl.dx)).array
    n = len(vol)
    y = D.tabulate_dof_coordinates()[:n, 1]
    cell_width = vol ** (1.0 / dim)
    damped = 0.41 / 0.158 * y * (1.0 - np.exp(-y * u_tau / (nu * 26.0)))
    delta = s.delta.x.array[:n]
    np.testing.assert_allclose(delta, np.minimum(cell_width, damped), rtol=1e-12)
    y_plus = y * u_tau / nu
    assert np.all(delta[y_plus < 5.0] < 0.5 * cell_width[y_plus < 5.0])                  # damped at the bed
    np.testing.assert_allclose(delta[y_plus > 80.0], cell_width[y_plus > 80.0], rtol=1e-12)   # not above
    assert np.any(y_plus < 5.0) and np.any(y_plus > 80.0)


def test_van_driest_damping_keys_are_validated():
    with pytest.raises(ValueError, match=r"SGSConfig\.wall_damping = 'driest'"):
        SGSConfig(model="keqn", wall_damping="driest")
    with pytest.raises(ValueError, match=r"SGSConfig\.A_plus = -1"):
        SGSConfig(model="keqn", A_plus=-1.0)
