"""The P1-P1 fractional-step scheme (fesed.fluid.fractional_step) on the Taylor-Green vortex in a box
periodic in x, y and z (tests/fluid/fractional_step_cases.py: the 2D-in-3D decaying vortex, an exact
Navier-Stokes solution in 3D): velocity and kinetic-energy errors of second order in h and in dt; total
momentum conserved by the convection to round-off; a restart bit for bit (kEqn, eps_f changing every step
with lagged matrices); the error of lagging the eps_f matrices, against the scheme's own time error."""
from __future__ import annotations

import math

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from fractional_step_cases import periodic_box, tgv_energy, tgv_solver, tgv_velocity
from fesed.fluid.config import FluidConfig, SchemeConfig, SGSConfig
from fesed.fluid.fractional_step import FractionalStepSolver

NU = 0.1  # Re = U L / nu = 10 with U = 1, L = 1 (the box is 2 pi L)
TIGHT = {k: {"ksp_rtol": 1e-13} for k in ("fs_velocity", "fs_pressure", "fs_sgs")}


def l2(f) -> float:
    return math.sqrt(MPI.COMM_WORLD.allreduce(fem.assemble_scalar(fem.form(ufl.inner(f, f) * ufl.dx)),
                                              op=MPI.SUM))


def velocity_error(s) -> float:
    exact = fem.Function(s.u.function_space)
    exact.interpolate(tgv_velocity(s.t, NU))
    exact.x.array[:] -= s.u.x.array
    return l2(exact)


def test_taylor_green_second_order_in_h():
    """n = 8 -> 16 cells per 2 pi at dt = 0.025 (the time error, ~1e-4 by the dt test, is below 1 % of
    the spatial one): P1 is second order in the L2 velocity error and in the energy. Measured at T = 0.5:
    energy errors 21 % and 5.7 % (order 1.9), the velocity's order 1.9; the bound on the n = 16 energy error
    (7 %) is the measured value with a margin."""
    T, dt = 0.5, 0.025
    err, energy = {}, {}
    for n in (8, 16):
        s = tgv_solver(n, dt, NU)
        s.advance(T)
        assert s.step_count == round(T / dt)
        err[n] = velocity_error(s)
        energy[n] = abs(s.kinetic_energy() - tgv_energy(s.t, NU)) / tgv_energy(s.t, NU)
    order_u = math.log2(err[8] / err[16])
    order_e = math.log2(energy[8] / energy[16])
    assert order_u > 1.8, (err, order_u)
    assert order_e > 1.7, (energy, order_e)
    assert energy[16] < 0.07, energy


def test_taylor_green_second_order_in_dt():
    """n = 8, dt = 0.2, 0.1, 0.05 against dt = 0.0125 on the same mesh (the spatial error cancels): the
    Crank-Nicolson / Adams-Bashforth-2 / incremental-projection scheme is second order in dt in velocity
    and energy (measured orders 2.0 and 2.1 at T = 1). With the solvers at 1e-13."""
    T = 1.0
    runs = {dt: tgv_solver(8, dt, NU, options=TIGHT) for dt in (0.2, 0.1, 0.05, 0.0125)}
    for s in runs.values():
        s.advance(T)
        assert abs(s.t - T) < 1e-12
    ref = runs[0.0125]
    diff = {}
    for dt in (0.2, 0.1, 0.05):
        d = fem.Function(ref.u.function_space)
        d.x.array[:] = runs[dt].u.x.array - ref.u.x.array
        diff[dt] = (l2(d), abs(runs[dt].kinetic_energy() - ref.kinetic_energy()))
    for coarse, fine in ((0.2, 0.1), (0.1, 0.05)):
        assert math.log2(diff[coarse][0] / diff[fine][0]) > 1.8, diff
        assert math.log2(diff[coarse][1] / diff[fine][1]) > 1.8, diff


def random_field(seed: int):
    """A smooth periodic velocity with a nonzero mean (a few random Fourier modes), not divergence-free."""
    rng = np.random.default_rng(seed)
    modes = [(rng.integers(0, 3, 3), rng.normal(size=3), rng.uniform(0, 2 * np.pi)) for _ in range(6)]

    def u(x):
        out = np.tile(np.array([0.7, -0.3, 0.2])[:, None], (1, x.shape[1]))
        for k, a, phase in modes:
            out += a[:, None] * np.sin(k @ x[:3] + phase)[None, :]
        return out
    return u


@pytest.mark.parametrize("sgs", ["none", "keqn"])
def test_mean_momentum_conserved(sgs):
    """No forcing in a periodic box: int u dx stays constant. The weak conservative convection
    -int eps u_ab (x) u_ab : grad v, the viscous and SGS terms and the pressure gradient all vanish for
    v = 1, and the lumped update has the row sums of the mass matrix; so the momentum changes only by the
    solvers' residuals (1e-13 here) and round-off. An advective (u . grad) u would change it by O(1e-3)."""
    cfg = FluidConfig(nu=0.02, rho=1.0, dt=0.05, degree=1, sgs=SGSConfig(model=sgs, k_init=1e-3),
                      scheme=SchemeConfig(scheme="fractional-step", petsc_options=TIGHT))
    s = FractionalStepSolver(periodic_box(8), cfg)
    s.initialize(random_field(1))
    m0 = s.momentum()
    e0 = s.kinetic_energy()
    s.advance(1.0)
    assert s.step_count == 20
    assert s.kinetic_energy() < e0  # the flow did something (viscous decay of a non-trivial field)
    scale = np.abs(m0).max()
    assert np.abs(s.momentum() - m0).max() < 1e-11 * scale, (m0, s.momentum() - m0)


def _set_eps(s, step: int) -> None:
    """A fluid fraction that moves and breathes: 1 - 0.1 (1 + sin(x + 0.4 t) cos z) / 2 ... at t^{step}."""
    t = step * s.config.dt
    x = s.eps_f.function_space.tabulate_dof_coordinates()
    s.eps_f.x.array[:] = 1.0 - 0.05 * (1.0 + np.sin(x[:, 0] + 0.4 * t) * np.cos(x[:, 2]))
    s.eps_f.x.scatter_forward()


def _eps_run(dt: float, refresh: int, t_end: float, sgs="none") -> FractionalStepSolver:
    cfg = FluidConfig(nu=NU, rho=1.0, dt=dt, degree=1, sgs=SGSConfig(model=sgs, k_init=1e-3),
                      scheme=SchemeConfig(scheme="fractional-step", matrix_refresh_every=refresh,
                                          petsc_options=TIGHT, pressure_model="A"))
    s = FractionalStepSolver(periodic_box(8), cfg, eps_f=True)
    _set_eps(s, 0)
    s.initialize(tgv_velocity(0.0, NU), u_prev=tgv_velocity(-dt, NU))
    while s.t < t_end - 1e-9:
        _set_eps(s, s.step_count + 1)  # eps_f at the end of the coming step, as the coupling sets it
        s.step()
    return s


def test_lagged_eps_matrices_error_below_time_error():
    """eps_f changes every step (by up to 2 % of its range per step); the matrices are refreshed every
    1 or every 10 steps, the lag carried on the right-hand side. The velocity difference that the lag
    makes stays below the scheme's own time error at that dt (the difference between dt and dt / 2, both
    refreshed every step). Model A (the pressure weight lags too). Measured at dt = 0.1, T = 1: lag 3.1e-4
    against a time error 1.4e-2 (L2 of u; |u| = 8.0), refreshed every 2 steps 1.1e-4; at dt = 0.05
    refreshed every 20 (the same period in time) 1.2e-4: the lag error falls with dt. Bound: 10 % of the
    time error."""
    T, dt = 1.0, 0.1
    exact = _eps_run(dt, 1, T)
    lagged = _eps_run(dt, 10, T)
    half = _eps_run(dt / 2, 1, T)
    assert lagged.refreshes < exact.refreshes / 3  # (two of each at the set-up)
    d = fem.Function(exact.u.function_space)
    d.x.array[:] = lagged.u.x.array - exact.u.x.array
    lag = l2(d)
    d.x.array[:] = half.u.x.array - exact.u.x.array
    time_error = l2(d)
    assert 0 < lag < 0.1 * time_error, (lag, time_error)


def test_restart_bit_for_bit():
    """kEqn, model A, eps_f changing every step, matrices refreshed every 3 steps: saved after 7 steps
    (mid refresh cycle), restored into a new solver and run 5 more, it ends on the same bits as the
    uninterrupted 12-step run (every state array)."""
    full = _eps_run(0.05, 3, 12 * 0.05, sgs="keqn")
    cut = _eps_run(0.05, 3, 7 * 0.05, sgs="keqn")
    state = cut.get_state()
    again = _eps_run(0.05, 3, 0.0, sgs="keqn")  # a fresh solver of the same configuration
    again.set_state(state)
    assert again.step_count == 7
    while again.step_count < 12:
        _set_eps(again, again.step_count + 1)
        again.step()
    a, b = full.get_state(), again.get_state()
    assert set(a["functions"]) == set(b["functions"]) and "k_sgs" in a["functions"]
    for name in a["functions"]:
        np.testing.assert_array_equal(a["functions"][name], b["functions"][name], err_msg=name)
    assert a["refreshes"] == b["refreshes"] and a["since_refresh"] == b["since_refresh"]
    assert np.abs(full.k_sgs.x.array - 1e-3).max() > 1e-6  # k moved


def test_configuration_errors():
    with pytest.raises(ValueError, match="degree"):
        FluidConfig(degree=2, scheme=SchemeConfig(scheme="fractional-step"))
    with pytest.raises(ValueError, match="matrix_refresh_every"):
        SchemeConfig(scheme="fractional-step", matrix_refresh_every=0)
    cfg = FluidConfig(degree=1, scheme=SchemeConfig(scheme="fractional-step"),
                      sgs=SGSConfig(model="keqn", wall_damping="van-driest"))
    with pytest.raises(ValueError, match="wall_damping = 'van-driest' needs a 'bed'"):  # heights from what?
        FractionalStepSolver(periodic_box(2), cfg)


def test_van_driest_filter_width_in_the_step():
    """u = (gamma y, 0, 0) at the start of a step: u_tau = sqrt(nu gamma), and the step's Delta is
    min(Delta_cell, kappa/C_delta y (1 - exp(-y u_tau / (nu A+)))) at every cell midpoint (hexahedra, so
    Delta_cell = (hx hy hz)^(1/3)); k's dissipation weight follows it (int w / Delta, lumped)."""
    from fesed.fluid import ChannelConfig, SteadyForcing
    from fesed.fluid.channel import VANSChannel

    nu, gamma = 1e-6, 400.0                       # u_tau = 0.02 m/s, y+ = 200 at the top (0.01 m)
    cfg = ChannelConfig(length=0.02, height=0.01, depth=0.01, nx=2, ny=8, nz=2, grading=3.0,
                        cell="hexahedron", forcing=SteadyForcing(5.0), start="rest",
                        fluid=FluidConfig(nu=nu, dt=1e-4, degree=1, scheme=SchemeConfig(scheme="fractional-step"),
                                          sgs=SGSConfig(model="keqn", wall_damping="van-driest")))
    s = VANSChannel(cfg).solver
    s.initialize(lambda x: np.stack([gamma * x[1], 0 * x[1], 0 * x[1]]))
    u_tau = math.sqrt(nu * gamma)
    assert s.friction_velocity() == pytest.approx(u_tau, rel=1e-10)
    geometric = s.delta.x.array.copy()
    diss0 = s._m_diss.copy()
    s.step()
    D = s.delta.function_space
    n = D.dofmap.index_map.size_local
    y = D.tabulate_dof_coordinates()[:n, 1]
    damped = 0.41 / 0.158 * y * (1.0 - np.exp(-y * u_tau / (nu * 26.0)))
    np.testing.assert_allclose(s.delta.x.array[:n], np.minimum(geometric[:n], damped), rtol=1e-12)
    y_plus = y * u_tau / nu
    assert np.all(s.delta.x.array[:n][y_plus < 10.0] < 0.5 * geometric[:n][y_plus < 10.0])
    assert np.any(y_plus < 10.0) and np.any(y_plus > 80.0)
    # a smaller Delta near the bed: a larger dissipation weight there, the same far above
    assert np.all(s._m_diss >= diss0 - 1e-15 * np.abs(diss0).max()) and np.any(s._m_diss > 1.5 * diss0)


def test_channel_half_poiseuille_nodal_exact():
    """The channel through VANSChannel (fluid mode 'channel'): no-slip bed, free-slip top, periodic x and
    z, steady body force f, from rest to the steady state. The steady discrete problem is 1D P1 (Q1 on
    a tensor mesh, uniform in x and z): nu K u = f M 1, whose nodal values are exact for the quadratic
    u_x = f y (2 H - y) / (2 nu) on any grading; the transient has decayed to exp(-pi^2 nu T / (4 H^2))
    ~ 1e-8 by T, and Crank-Nicolson's stiffest mode (factor (1 - a) / (1 + a), a = nu dt lambda_max / 2 ~ 50
    at dt = 0.02) to ~1e-7. Measured: u_x within 3e-8 of its maximum at the nodes but in the first layer
    above the bed, 1.1e-6 there (not traced; the lumped projection of the explicit terms, M M_L^{-1} E,
    is exact for this uniform force); bound 1e-5. u_y and u_z vanish (1e-6)."""
    from fesed.fluid.channel import VANSChannel
    from fesed.fluid.config import ChannelConfig, SteadyForcing

    nu, H, f = 1.0, 1.0, 2.0
    cfg = ChannelConfig(length=1.0, height=H, depth=0.5, nx=3, ny=8, nz=2, grading=4.0, cell="hexahedron",
                        fluid=FluidConfig(nu=nu, rho=1.0, dt=0.02, degree=1,
                                          scheme=SchemeConfig(scheme="fractional-step", petsc_options=TIGHT)),
                        forcing=SteadyForcing(f), start="rest")
    channel = VANSChannel(cfg)
    s = channel.solver
    assert isinstance(s, FractionalStepSolver)
    s.advance(8.0)
    y = s.u.function_space.tabulate_dof_coordinates()[:, 1]
    u = s.u.x.array.reshape(-1, 3)
    exact = f * y * (2 * H - y) / (2 * nu)
    umax = f * H**2 / (2 * nu)
    assert np.abs(u[:, 0] - exact).max() < 1e-5 * umax
    assert np.abs(u[:, 1:]).max() < 1e-6 * umax
    # the bed shear nu du/dy of the P1 field is the slope over the first layer, f (2 H - y1) / 2 (f H in
    # the limit y1 -> 0)
    y1 = np.unique(np.round(y, 12))[1]
    tau = f * (2 * H - y1) / 2
    assert abs(s.friction_velocity() - math.sqrt(tau)) < 1e-6 * math.sqrt(tau)


def test_petsc_options_reach_the_sub_solves():
    """The three prefixes (fesed.fluid.linear.SUBSOLVE_PREFIXES): the scene's options (SchemeConfig.
    petsc_options) and PETSc's database, which wins, reach the KSPs; the defaults are CG + Jacobi for the
    velocity and k, CG + BoomerAMG for the pressure; the database is left as it was."""
    from petsc4py import PETSc

    from fesed.fluid.linear import SUBSOLVE_PREFIXES

    for key in ("fesed_fs_velocity_", "fesed_fs_pressure_", "fesed_fs_sgs_"):
        assert key in SUBSOLVE_PREFIXES
    db = PETSc.Options()
    db["fesed_fs_pressure_ksp_type"] = "gmres"
    try:
        cfg = FluidConfig(degree=1, sgs=SGSConfig(model="keqn"), scheme=SchemeConfig(
            scheme="fractional-step", petsc_options={"fs_velocity": {"pc_type": "sor"}}))
        s = FractionalStepSolver(periodic_box(2), cfg)
    finally:
        db.delValue("fesed_fs_pressure_ksp_type")
    assert s.ksp_p.ksp.getType() == "gmres" and s.ksp_p.ksp.getPC().getType() == "hypre"
    assert s.ksp_u[0].ksp.getType() == "cg" and s.ksp_u[0].ksp.getPC().getType() == "sor"
    assert s.ksp_k.ksp.getType() == "cg" and s.ksp_k.ksp.getPC().getType() == "jacobi"
    assert not any(k.startswith("fesed_fs_") for k in db.getAll())


@pytest.mark.parametrize("mode, order", [("crank-nicolson", 2.0), ("implicit", 1.0)])
def test_k_dissipation_decay_at_its_order(mode, order):
    """Fluid at rest, k uniform: the kEqn reduces to dk/dt = -Ce k^(3/2) / Delta (no production, no
    gradient), whose solution is k0 / (1 + Ce sqrt(k0) t / (2 Delta))^2. Crank-Nicolson converges at
    order 2 in dt, the implicit (positive) form at order 1."""
    k0, t_end, ce = 1.0, 0.5, 1.048
    errors = []
    for dt in (0.05, 0.025):
        cfg = FluidConfig(nu=0.1, rho=1.0, dt=dt, degree=1,
                          scheme=SchemeConfig(scheme="fractional-step", k_dissipation=mode),
                          sgs=SGSConfig(model="keqn", k_init=k0))
        s = FractionalStepSolver(periodic_box(2, cell="hexahedron", length=1.0), cfg)
        s.initialize(None)
        delta = float(s.delta.x.array[0])
        for _ in range(int(round(t_end / dt))):
            s.step()
        exact = k0 / (1.0 + ce * math.sqrt(k0) * t_end / (2.0 * delta)) ** 2
        assert np.ptp(s.k_sgs.x.array) < 1e-12 * exact          # stays uniform
        errors.append(abs(s.k_sgs.x.array[0] - exact) / exact)
    assert errors[1] < 0.1
    assert math.log2(errors[0] / errors[1]) == pytest.approx(order, abs=0.3), errors
