"""UFL forms of the 1DV (horizontally averaged) VANS momentum equation of the sediment column.

Pure UFL (no PETSc, no assembly). Strong form on 0 < y < H, for the horizontal velocity u = u_x(y, t)::

    d(eps u)/dt = -eps (1/rho) dp/dx(t) + d/dy(eps (nu + nu_t) du/dy) + F_fp,x / rho

eps = eps_f(y, t) the fluid volume fraction, F_fp,x the fluid-particle force per unit volume [N/m^3] (both
coefficients, set by the coupling), nu_t the eddy viscosity of the closure. No-slip u = 0 at the bed
(Dirichlet, imposed by the solver), free slip du/dy = 0 at y = H (natural).

Weak form, for all v in V_0 (v = 0 at the bed)::

    int( D_t(eps u) v + eps (nu + nu_t) u' v' + eps G v - F_fp v / rho ) dy = 0,   G = (1/rho) dp/dx

Time: D_t is the BDF operator of fesed.forms.time, (a0 x + a1 x_n + a2 x_nm1) / dt, with (a0, a1, a2) =
(1, -1, 0) (BDF1, for a start without history) or (3/2, -2, 1/2) (BDF2). The coefficients are UFL constants,
so one compiled form serves both.

Semi-implicit drag (optional, ``drag=(beta, beta_U_s)``): the drag part of F_fp is taken out of the explicit
force and put in the operator as ``+ (beta u - beta_U_s) v / rho``, beta = sum K_p w_p / V the averaged drag
coefficient [kg/(m^3 s)] and beta_U_s its K-weighted particle velocity [kg/(m^2 s^2)]: the fluid feels
beta (U_s - u) at the new level. Absent from the form when ``drag`` is None.
"""
from __future__ import annotations

import ufl

from fesed.forms.time import bdf_derivative



def momentum_residual(u, v, hist, eps, nu, nu_t, dpdx_over_rho, f_fp, rho, dt, coeffs, drag=None):
    """Residual form of the 1DV momentum equation (see the module docstring).

    Args:
        u, v: velocity at the new time level [m/s] and its test function.
        hist: (u_n, u_nm1), the velocity at the two previous levels [m/s].
        eps: (eps_f, eps_f_n, eps_f_nm1), fluid fraction at the new and previous levels [-].
        nu: kinematic viscosity [m^2/s]; nu_t: eddy viscosity (UFL expression, may depend on u) [m^2/s].
        dpdx_over_rho: G = (1/rho) dp/dx at the new level [m/s^2].
        f_fp: fluid-particle force density, x component [N/m^3]; rho: fluid density [kg/m^3].
        dt: time step [s]; coeffs: BDF coefficients (a0, a1, a2) (fesed.forms.time).
        drag: None, or (beta [kg/(m^3 s)], beta U_s [kg/(m^2 s^2)]) for the implicit drag term.
    """
    u_n, u_nm1 = hist
    e, e_n, e_nm1 = eps
    r = (bdf_derivative(coeffs, e * u, e_n * u_n, e_nm1 * u_nm1, dt) * v
         + e * (nu + nu_t) * u.dx(0) * v.dx(0)
         + e * dpdx_over_rho * v
         - f_fp / rho * v)
    if drag is not None:
        beta, beta_us = drag
        r = r + (beta * u - beta_us) / rho * v
    return r * ufl.dx


def wall_shear_rate(u, ds_bed):
    """du/dy at the bed as a functional (in 1D a facet integral is a point value) [1/s]."""
    return u.dx(0) * ds_bed


def point_value(f, ds_point):
    """f at a boundary point as a functional."""
    return f * ds_point
