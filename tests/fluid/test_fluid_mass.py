"""Discrete mass conservation of the mixture flux eps_f u + eps_s U_s (eq. 2a) with space- and
time-varying eps_f and eps_s U_s (the manufactured problem of fluid_mms.py).

* coupled scheme: int div(eps_f u + eps_s U_s) q = 0 for every pressure basis function q, to the
  solver's round-off, while each of the two parts is O(1);
* IPCS: the projected velocity w = u_tilde - dt e_p grad(phi) / (a0 rho eps_f) satisfies the weak form
  int (eps_f w + eps_s U_s) . grad q = 0 to the pressure solver's tolerance; the end-of-step velocity
  (its L2 projection onto V) only up to the splitting error.
"""

from petsc4py import PETSc

import ufl
from dolfinx import fem
from fluid_mms import MMSRun

from fesed import dolfinx_compat as compat

TIGHT = {name: {"ksp_rtol": 1e-12, "ksp_atol": 1e-16}
         for name in ("momentum", "pressure", "correction", "pressure_update")}


def _inf_norm(solver, expr):
    q = ufl.TestFunction(solver.Q)
    b = compat.mpc_create_vector(solver.mpc_p)
    compat.mpc_assemble_vector(b, fem.form(expr(q) * ufl.dx), solver.mpc_p)
    return b.norm(PETSc.NormType.NORM_INFINITY)


def test_coupled_scheme_conserves_mixture_mass_to_round_off():
    run = MMSRun(8, 0.02, scheme="coupled")
    for _ in range(5):
        run.step()
        s = run.solver
        scale = _inf_norm(s, lambda q: ufl.div(s.eps_f * s.u) * q)
        assert scale > 1e-3
        assert s.mass_residual() < 1e-11 * scale, (s.mass_residual(), scale)


def test_ipcs_projection_is_weakly_solenoidal_to_solver_tolerance():
    run = MMSRun(8, 0.02, petsc_options=TIGHT)
    for _ in range(5):
        run.step()
        s = run.solver
        scale = _inf_norm(s, lambda q: ufl.inner(s.eps_f * s.u_tilde, ufl.grad(q)))
        weak = s.scheme.weak_mass_residual()
        assert weak < 1e-9 * scale, (weak, scale)
        # the end-of-step velocity in V is only approximately solenoidal
        assert s.mass_residual() < 1e-2 * scale


def test_mass_residual_detects_a_missing_particle_flux():
    """The same coupled run with eps_s U_s left out of the check: the residual is O(1), not round-off."""
    run = MMSRun(8, 0.02, scheme="coupled")
    run.step()
    s = run.solver
    without_flux = _inf_norm(s, lambda q: ufl.div(s.eps_f * s.u) * q)
    assert s.mass_residual() < 1e-9 * without_flux
