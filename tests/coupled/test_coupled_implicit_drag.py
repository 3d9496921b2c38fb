"""Semi-implicit drag in the coupled 1DV column (``CouplingConfig(implicit_drag=True)``).

1. Stability at dense packing: a bed of frozen 1 mm grains at eps_s ~ 0.52 fills a 10 mm column driven by
   dp/dx. The fluid's drag relaxation time rho_f eps_f / beta is ~5 ms; with dt_f = 50 ms the explicit
   (lagged) drag feedback amplifies each step by ~ |1 - dt beta/(rho eps)| ~ 9 and blows up, the implicit
   term does not, and reaches the steady state of a dt_f = 1 ms explicit run. The two steady states agree
   to interpolation accuracy only: the explicit force depends on u at the grain heights alone (10 layers,
   filter width 2 mm), the implicit one on filter(K) u everywhere; measured, the fluid momentum within 0.3%
   and the velocity in the bed within ~3%.
2. Momentum bookkeeping with mobile grains (the set-up of test_coupled_momentum): per step
   A int beta dy = sum K_p and A int beta U_s dy = sum K_p U_s,p to round-off; the implicit drag on the
   fluid, A int (beta U_s - beta u_new) dy, equals minus the grains' drag x component
   sum K_p (u_new(x_p) - U_s,p) to interpolation accuracy only: within sum K_p times the spread of u_new
   over the filter's reach. Here the grains, thrown at 5 cm/s, drag the fluid along in a layer about the
   filter's width, so the mismatch grows from 0.2% of the exchange in the first step to ~10% after 30
   (6 ms). The grains' momentum changes by exactly their impulse.
"""
from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem

from fesed.coupling.averaging import AveragingParams
from fesed.closures import FluidForceConfig
from fesed.column import ColumnConfig, ColumnSolver, ColumnSolverError
from fesed.coupling.build import BedConfig
from fesed.coupling.loop import ColumnFluid, CoupledSimulation, CouplingConfig
from fesed.dem import DEM, ContactParams, PlaneWall, lattice_positions

D, H, W = 1.0e-3, 0.01, 5.0e-3


def dense_bed(dt: float, implicit: bool) -> CoupledSimulation:
    x = lattice_positions((5, 10, 5), spacing=D, origin=(D / 2, D / 2, D / 2))
    dem = DEM(x, 0.5 * D, 2650.0, (0.0, 0.0, 0.0), (W, H, W), (True, False, True),
              contact=ContactParams(kn=20.0, restitution=0.01, friction=0.4), dt=5e-5, skin=0.2 * D,
              walls=(PlaneWall((0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),), gravity=(0.0, 0.0, 0.0),
              frozen=np.ones(len(x), dtype=bool))
    cfg = ColumnConfig(H=H, n_cells=40, grading=0.0, period=None, dpdx=-10.0, dt=dt, closure="laminar")
    fluid = ColumnFluid(ColumnSolver(cfg, implicit_drag=implicit), W * W)
    coupling = CouplingConfig(forces=FluidForceConfig(drag="syamlal-obrien", gravity=(0.0, 0.0, 0.0)),
                              averaging=AveragingParams(bandwidth=2 * D), threads=1, implicit_drag=implicit)
    return CoupledSimulation(fluid, dem, coupling)


Y_BED = np.array([2e-3, 5e-3, 8e-3])


@pytest.fixture(scope="module")
def reference():
    sim = dense_bed(1e-3, implicit=False)
    sim.run(until=1.0)
    return sim


@pytest.mark.filterwarnings("ignore:DEM time step")
def test_explicit_drag_with_a_large_step_blows_up():
    sim = dense_bed(0.05, implicit=False)
    u_max = []
    with pytest.raises((AssertionError, ColumnSolverError)):
        for _ in range(12):
            sim.step()
            u_max.append(np.abs(sim.fluid.solver.u.x.array).max())
            assert np.isfinite(u_max[-1]) and u_max[-1] < 1e-2      # steady state: ~5e-5 m/s
    assert sim.fields.eps_s.x.array.max() > 0.5                     # dense: eps_s ~ 0.52


@pytest.mark.filterwarnings("ignore:DEM time step")
def test_implicit_drag_with_a_large_step_is_stable_and_reaches_the_explicit_steady_state(reference):
    sim = dense_bed(0.05, implicit=True)
    sim.run(until=1.0)
    u = sim.fluid.solver.u.x.array
    assert np.all(np.isfinite(u))
    before = sim.fluid.solver.sample(Y_BED)
    sim.run(steps=4)
    after = sim.fluid.solver.sample(Y_BED)
    assert np.abs(after - before).max() <= 1e-6 * np.abs(after).max()  # steady
    ref = reference.fluid.solver.sample(Y_BED)
    assert after == pytest.approx(ref, rel=0.04)
    m, m_ref = sim.fluid.momentum()[0], reference.fluid.momentum()[0]
    assert m == pytest.approx(m_ref, rel=0.01)
    assert sim.fluid.solver.operator_assemblies < sim.steps + 2      # refactorised only when beta changes


@pytest.fixture(scope="module")
def mobile():
    Dm, Hm, Wm = 0.27e-3, 0.04, 4.0e-3
    x = lattice_positions((10, 3, 10), spacing=Wm / 10, origin=(Wm / 20, 0.025, Wm / 20), jitter=0.1 * Dm,
                          seed=4)
    rng = np.random.default_rng(7)
    v = np.column_stack([0.05 + 0.01 * rng.standard_normal(len(x)), 0.01 * rng.standard_normal((len(x), 2))])
    bed = BedConfig(x=x, v=v, lo=(0.0, 0.0, 0.0), hi=(Wm, Hm, Wm), radius=0.5 * Dm)
    cfg = ColumnConfig(H=Hm, n_cells=80, grading=0.0, period=None, dpdx=-20.0, dt=2e-4, closure="laminar")
    coupling = CouplingConfig(forces=FluidForceConfig(drag="syamlal-obrien", lift=True), threads=1,
                              implicit_drag=True)
    fluid = ColumnFluid(ColumnSolver(cfg, implicit_drag=True), bed.area)
    sim = CoupledSimulation(fluid, bed.build(), coupling)
    col = sim.fluid.solver
    forms = [fem.form(col.beta * ufl.dx), fem.form(col.beta_U_s * ufl.dx)]
    g, m = sim.dem.gravity, sim.dem.mass
    rec = {k: [] for k in ("K", "KU", "beta", "betaU", "fluid", "grains", "dp", "impulse", "bound")}
    b = sim.averager.params.bandwidth
    y_range = np.linspace(sim.dem.x[:, 1].min() - 3 * b, sim.dem.x[:, 1].max() + 3 * b, 400)
    for _ in range(30):
        K = sim._drag_coefficients(sim.fluid.locator.locate(sim.dem.x))
        U_s = sim.dem.v.copy()
        p_before = sim.particle_momentum()
        sim.step()
        rec["K"].append(K.sum())
        rec["KU"].append((K * U_s[:, 0]).sum())
        rec["beta"].append(sim.fluid.area * fem.assemble_scalar(forms[0]))
        rec["betaU"].append(sim.fluid.area * fem.assemble_scalar(forms[1]))
        u = col.sample(y_range)
        rec["bound"].append(K.sum() * (u.max() - u.min()))
        rec["fluid"].append(sim.implicit_drag_exchange[0, 0])
        rec["grains"].append(sim.forces["drag"][:, 0].sum())
        rec["dp"].append(sim.particle_momentum() - p_before)
        rec["impulse"].append(sim.fluid.dt * (sum(f for k, f in sim.forces.items() if f.ndim == 2).sum(axis=0)
                                              + (m[:, None] * g).sum(axis=0)))
    return sim, {k: np.array(v) for k, v in rec.items()}


def test_implicit_drag_fields_conserve_the_deposited_integrals(mobile):
    sim, r = mobile
    assert sim.n_outside == 0 and sim.n_capped_steps == 0 and r["K"].min() > 0
    assert np.abs(r["beta"] - r["K"]).max() <= 1e-12 * r["K"].max()
    assert np.abs(r["betaU"] - r["KU"]).max() <= 1e-12 * np.abs(r["KU"]).max()
    assert sim.feedback_force()[:, 0].any() and "drag" in sim.feedback   # lift still explicit along x


def test_implicit_drag_exchange_balances_to_interpolation_accuracy(mobile):
    sim, r = mobile
    assert np.abs(r["grains"]).min() > 0
    mismatch = np.abs(r["fluid"] + r["grains"])
    # both sides are sum K times a K-weighted mean of u_new (the fluid's over beta, the grains' at x_p): they
    # differ by at most sum K times the spread of u_new over the filter's reach
    assert np.all(mismatch <= r["bound"] + 1e-3 * np.abs(r["grains"]))
    assert mismatch[0] <= 1e-2 * np.abs(r["grains"][0])   # before the grains have stirred up their own flow
    assert mismatch.max() > 1e-8 * np.abs(r["grains"]).max()  # not exact: interpolation accuracy
    assert np.allclose(sim.implicit_drag_exchange[1], [sim.forces["drag"][:, 0].sum(), 0, 0], rtol=1e-14)
    assert np.all(sim.implicit_drag_exchange[0, 1:] == 0.0)
    assert np.abs(r["dp"] - r["impulse"]).max() <= 1e-12 * np.abs(r["impulse"]).max()


@pytest.mark.parametrize("scheme", ["ipcs", "coupled"])
def test_vans_implicit_drag_gives_brinkman_flow(scheme):
    # 0 = f + nu u'' - c (u - U_s), u(0) = 0, u'(H) = 0: u = (f/c + U_s)(1 - cosh(k (H - y)) / cosh(k H)),
    # k = sqrt(c / nu); c = beta / rho_f. Without the term (drag_coefficient=None) it is half-Poiseuille.
    from fesed.fluid import ChannelConfig, FluidConfig, SchemeConfig, SteadyForcing
    from fesed.fluid.mesh import build_channel
    from fesed.fluid.solver import VANSSolver

    f, nu, H, c, U_s = 2.0, 0.5, 1.0, 8.0, 0.3
    tight = {n: {"ksp_rtol": 1e-13, "ksp_atol": 1e-15}
             for n in ("momentum", "pressure", "correction", "pressure_update")}
    cfg = ChannelConfig(length=1.5, height=H, depth=None, nx=3, ny=16, grading=2.0, cell="quadrilateral",
                        forcing=SteadyForcing(f), start="rest",
                        fluid=FluidConfig(nu=nu, dt=50.0,
                                          scheme=SchemeConfig(scheme=scheme, petsc_options=tight)))
    solver = VANSSolver(build_channel(cfg), cfg.fluid, body_force=cfg.f_x, drag_coefficient=True)
    solver.drag_coefficient.x.array[:] = c
    solver.drag_source.x.array.reshape(-1, solver.dim)[:, 0] = c * U_s
    solver.initialize(None)
    for _ in range(30):
        solver.step()
    n = solver.V.dofmap.index_map.size_local
    X = solver.V.tabulate_dof_coordinates()[:n]
    u = solver.u.x.array[: n * solver.dim].reshape(-1, solver.dim)
    k = np.sqrt(c / nu)
    exact = (f / c + U_s) * (1.0 - np.cosh(k * (H - X[:, 1])) / np.cosh(k * H))
    assert np.max(np.abs(u[:, 0] - exact)) <= 1e-3 * (f / c + U_s)
    assert np.max(np.abs(u[:, 1])) <= 1e-8 * (f / c + U_s)


def test_channel_implicit_drag_smoke():
    # the 2D VANS channel of test_coupled_channel with implicit drag: runs, beta integrates to sum K, the
    # grains settle, and the implicit exchange balances to interpolation accuracy
    from fesed.coupling.loop import ChannelFluid
    from fesed.fluid import ChannelConfig, FluidConfig
    from fesed.fluid.mesh import build_channel
    from fesed.fluid.solver import VANSSolver

    L, Hc, depth, d = 4e-3, 8e-3, 2e-3, 0.27e-3
    ch = ChannelConfig(length=L, height=Hc, depth=None, nx=8, ny=16, cell="quadrilateral", forcing=None,
                       start="rest", fluid=FluidConfig(dt=2e-4))
    x = lattice_positions((6, 3, 3), spacing=0.6e-3, origin=(0.3e-3, 4e-3, 0.3e-3), jitter=2e-5, seed=1)
    bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(L, Hc, depth), radius=0.5 * d)
    solver = VANSSolver(build_channel(ch), ch.fluid, eps_f=True, particle_flux=True, force=True,
                        drag_coefficient=True)
    sim = CoupledSimulation(ChannelFluid(solver, depth=depth), bed.build(),
                            CouplingConfig(forces=FluidForceConfig(lift=True), threads=1, implicit_drag=True))
    assert sim.implicit_axes == (0, 1)
    beta = fem.form(sim.beta * ufl.dx)
    for _ in range(15):
        K = sim._drag_coefficients(sim.fluid.locator.locate(sim.dem.x)).sum()
        sim.step()
        assert depth * fem.assemble_scalar(beta) == pytest.approx(K, rel=1e-12)
    fluid, grains = sim.implicit_drag_exchange
    assert abs(grains[1]) > 100 * abs(grains[0]) and grains[2] == 0.0       # settling: along y
    np.testing.assert_allclose(grains[:2], sim.forces["drag"][:, :2].sum(axis=0), rtol=1e-14)
    assert np.abs(fluid + grains).max() <= 0.02 * abs(grains[1])                 # measured 0.5%
    assert np.all(sim.dem.v[:, 1] < 0) and np.all(np.isfinite(solver.u.x.array))
    assert np.abs(sim.feedback_force()[:, :2]).max() > 0                   # lift, pressure still explicit
