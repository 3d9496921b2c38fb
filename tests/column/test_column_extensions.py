"""The column's extension points from outside the package: a user's momentum term and a user's closure.

Both checked on the laminar half-channel (no slip at y = 0, free slip at y = H), whose steady flow under a
uniform force f per unit mass is u = f y (2H - y) / (2 nu_eff), a quadratic that P2 reproduces exactly: the
discrete steady state must match it to solver tolerance.

- the term defined here adds f (the config's own dpdx is 0), nu_eff = nu;
- the closure registered here is a constant eddy viscosity nu_t, a coefficient set through
  ColumnConfig.closure_coefficients, with the config's dpdx: f = -dpdx / rho, nu_eff = nu + nu_t.
"""
import numpy as np
import pytest

from fesed.column import ColumnConfig, ColumnSolver
from fesed.column.closures import (ClosureCoefficient, ClosureForms, closure_names, register_closure,
                                   unregister_closure)

NU, H, RHO = 0.5, 1.0, 1000.0


def half_poiseuille(y, f, nu_eff):
    return f * y * (2.0 * H - y) / (2.0 * nu_eff)


def steady_error(solver, f, nu_eff):
    for _ in range(40):
        solver.step()
    y = np.linspace(0.0, H, 33)
    err = float(np.max(np.abs(solver.sample(y) - half_poiseuille(y, f, nu_eff))))
    return err / half_poiseuille(H, f, nu_eff)


def config(**kw):
    base = dict(H=H, nu=NU, rho=RHO, period=None, dt=20.0, n_cells=6, grading=1.0, degree=2)
    base.update(kw)
    return ColumnConfig(**base)


F_USER = 3.0  # [m/s^2]


def user_force(c):
    """The user's term: + f, tested with the column's scalar test function."""
    return F_USER * c.v * c.dx


def test_user_term_drives_half_poiseuille():
    err = steady_error(ColumnSolver(config(dpdx=0.0), extra_terms=[user_force]), F_USER, NU)
    assert err < 1e-10, f"relative error {err:.2e}"


def test_user_term_adds_to_the_pressure_gradient():
    dpdx = -1500.0  # [Pa/m]: f = 1.5 m/s^2
    err = steady_error(ColumnSolver(config(dpdx=dpdx), extra_terms=[user_force]), F_USER - dpdx / RHO, NU)
    assert err < 1e-10, f"relative error {err:.2e}"


def test_user_term_sees_time_and_height():
    """f(y, t) = a y t: the term's inputs t (the step's t + dt) and x[0] = y are those of the step: after one
    BDF1 step from rest, u solves u/dt - nu u'' = a y t1 (u(0) = 0, u'(H) = 0), whose exact solution
    is not a polynomial; check instead the step's momentum balance int u dy / dt + nu u'(0) = int f dy
    (to the P2 error of the point value u'(0) on 24 cells, 3e-7 relative; with t = 0 or f taken at t^n = 0
    the balance would be off by the whole forcing)."""
    a, dt = 2.0, 0.05

    def growing(c):
        return a * c.x[0] * c.t * c.v * c.dx

    solver = ColumnSolver(config(dpdx=0.0, dt=dt, n_cells=24), extra_terms=[growing])
    solver.step()
    forcing = a * dt * H**2 / 2.0
    balance = solver.flow_rate() / dt - forcing + NU * solver.wall_shear_rate()
    assert abs(balance) < 1e-5 * forcing, f"momentum balance off by {balance:.3e} of {forcing:.3e}"


@pytest.fixture
def constant_closure():
    def constant_nu_t(c):
        return ClosureForms(nu_t=c.coefficients["nu_t"], nu_t_state=c.coefficients["nu_t"])

    names = []
    for name, linear in (("test-constant-linear", True), ("test-constant-newton", False)):
        register_closure(name, constant_nu_t, linear=linear, coefficients=[
            ClosureCoefficient("nu_t", "m^2/s", (0.0, None), "eddy viscosity", default=0.0, open_low=False)])
        names.append(name)
    yield names
    for name in names:
        unregister_closure(name)


@pytest.mark.parametrize("which", [0, 1], ids=["linear", "newton"])
def test_user_closure_constant_eddy_viscosity(constant_closure, which):
    nu_t, dpdx = 1.5, -2000.0
    name = constant_closure[which]
    assert name in closure_names()
    solver = ColumnSolver(config(dpdx=dpdx, closure=name, closure_coefficients={"nu_t": nu_t}))
    err = steady_error(solver, -dpdx / RHO, NU + nu_t)
    assert err < 1e-8, f"relative error {err:.2e}"
    y, nut = solver.profile("nu_t")
    assert np.allclose(nut, nu_t)
    # the default of the coefficient (0): the laminar profile with nu alone
    err0 = steady_error(ColumnSolver(config(dpdx=dpdx, closure=name)), -dpdx / RHO, NU)
    assert err0 < 1e-8


def test_closure_coefficients_are_checked(constant_closure):
    with pytest.raises(ValueError, match=r"closure_coefficients\['nu_t'\] = -1.0 is out of range.*m\^2/s"):
        config(dpdx=0.0, closure=constant_closure[0], closure_coefficients={"nu_t": -1.0})
    with pytest.raises(ValueError, match=r"'Cmu'.*not a coefficient of closure 'k-omega'.*beta_star"):
        config(dpdx=-1.0, closure="k-omega", closure_coefficients={"Cmu": 0.09})
    with pytest.raises(ValueError, match="closure = 'no-such'.*laminar"):
        config(dpdx=0.0, closure="no-such")
    with pytest.raises(ValueError, match="registered already"):
        register_closure("laminar", lambda c: ClosureForms(nu_t=0))


def test_builtin_coefficient_reaches_the_solve():
    """k-omega's beta_star through closure_coefficients changes the flow (the eddy viscosity ~ k / omega)."""
    def u_after(coeffs):
        s = ColumnSolver(ColumnConfig(closure="k-omega", n_cells=30, closure_coefficients=coeffs))
        for _ in range(5):
            s.step()
        return s.u.x.array.copy()

    base, same, other = u_after({}), u_after({"beta_star": 0.09}), u_after({"beta_star": 0.12})
    assert np.array_equal(base, same)
    assert np.max(np.abs(other - base)) > 1e-6 * np.max(np.abs(base))
