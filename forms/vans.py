r"""Locally averaged incompressible Navier-Stokes equations (VANS), eq. (2) of the paper.

Strong form, with constant fluid density :math:`\rho_f`, pressure :math:`p` in Pa and every other term per
unit mass of fluid:

.. math::

    \nabla\cdot(\varepsilon_f u + \varepsilon_s U_s) = 0                                     \quad (2a)

    \partial_t(\varepsilon_f u) + \nabla\cdot(\varepsilon_f u u)
        = -\frac{e_p}{\rho_f}\nabla p + \varepsilon_f \nabla\cdot R + \varepsilon_f g + e_p f + F_{fp}
                                                                                              \quad (2b)

where :math:`R = \nu \nabla u + 2\nu_{sgs} S(u)` is the paper's stress tensor divided by :math:`\rho_f`
(the isotropic part :math:`-\tfrac23 k I` of the SGS stress is absorbed in :math:`p`, as in OpenFOAM),
:math:`F_{fp}` the fluid-particle force per unit volume divided by :math:`\rho_f`, :math:`f` the driving
body force (a pressure gradient per unit mass, eq. 13) and :math:`e_p = 1` ("model B", eq. 2b as printed)
or :math:`e_p = \varepsilon_f` ("model A", SediFoam's code). With :math:`\varepsilon_f = 1` and no particles
this is the single-phase Navier-Stokes equation.

Weak form: multiply (2b) by a test function :math:`v` and integrate the stress by parts,

.. math::

    -\int \varepsilon_f (\nabla\cdot R)\cdot v
        = \int R : \nabla(\varepsilon_f v) - \oint \varepsilon_f (Rn)\cdot v,

the boundary term vanishing on no-slip walls (:math:`v = 0`), periodic pairs and free-slip walls
(:math:`v\cdot n = 0` and no shear). Time: BDF of order 1 or 2,
:math:`\partial_t(\varepsilon_f u) \approx (a_0\varepsilon^{n+1}u + a_1\varepsilon^n u^n +
a_2\varepsilon^{n-1}u^{n-1})/\Delta t`; convection is linearised about the BDF extrapolation :math:`u^*`.

Pressure-velocity coupling by incremental pressure correction (IPCS, Guermond, Minev & Shen 2006) in four
sub-steps, or monolithically (:func:`coupled`):

1. tentative velocity :math:`\tilde u` from (2b) with the old pressure (:func:`tentative_velocity`);
2. pressure increment :math:`\phi`: :math:`a_0\varepsilon_f(u - \tilde u)/\Delta t = -(e_p/\rho_f)\nabla\phi`
   with (2a) in weak form (:func:`pressure_correction`);
3. end-of-step velocity (:func:`velocity_correction`);
4. pressure :math:`p = p^n + \phi - \chi\rho_f\nu\,\nabla\cdot(\varepsilon_f\tilde u+\varepsilon_sU_s)/
   \varepsilon_f` with :math:`\chi = 1` in the rotational form (:func:`pressure_update`).

Every builder takes UFL objects and returns UFL forms; a term whose coefficient is ``None`` is left out of
the form, not multiplied by zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import ufl
from ufl import div, grad, inner, outer, sym

from fesed.forms.terms import MomentumTermInputs, extra_sources
from fesed.forms.time import bdf_derivative

Expr = Any  # a UFL expression (Function, Constant, SpatialCoordinate algebra, ...)


@dataclass(frozen=True)
class VANSCoefficients:
    """The coefficients of eq. (2) and of its time discretisation (all UFL objects).

    Attributes
    ----------
    nu: kinematic viscosity [m^2/s].
    rho: fluid density rho_f [kg/m^3].
    dt: time step [s].
    bdf: (a0, a1, a2), d(phi)/dt ~ (a0 phi^{n+1} + a1 phi^n + a2 phi^{n-1}) / dt [1]
        (fesed.forms.time.bdf_coefficients).
    eps: (eps_f^{n+1}, eps_f^n, eps_f^{n-1}) fluid fraction [1], or None (eps_f = 1, terms absent).
    particle_flux: eps_s U_s at t^{n+1} [m/s], or None.
    force: F_fp / rho_f, fluid-particle force per unit volume over rho_f [m/s^2], or None.
    body_force: driving body force f per unit mass [m/s^2] (vector), or None.
    gravity: g [m/s^2] (vector), or None.
    nu_sgs: sub-grid eddy viscosity [m^2/s], or None.
    drag_coefficient: (beta / rho_f [1/s], beta U_s / rho_f [m/s^2]) of the semi-implicit drag, beta the
        averaged drag coefficient sum K_p w_p / V [kg/(m^3 s)]: the momentum residual gains
        + (beta/rho_f) u - beta U_s/rho_f (implicit in u, in the tentative-velocity and coupled systems); or
        None (absent).
    pressure_model: "A" (eps_f grad p) or "B" (grad p).
    dx: the cell measure (carries the quadrature degree).
    extra_terms: the user's momentum sources (fesed.forms.terms), each (MomentumTermInputs) -> ufl.Form.
    time: t^{n+1} [s] (a Constant) for the user terms, or None (they then see t = 0).
    """

    nu: Expr
    rho: Expr
    dt: Expr
    bdf: tuple[Expr, Expr, Expr]
    eps: tuple[Expr, Expr, Expr] | None = None
    particle_flux: Expr | None = None
    force: Expr | None = None
    body_force: Expr | None = None
    gravity: Expr | None = None
    nu_sgs: Expr | None = None
    drag_coefficient: tuple[Expr, Expr] | None = None
    pressure_model: str = "B"
    dx: Any = ufl.dx
    extra_terms: tuple = ()
    time: Expr | None = None

    def __post_init__(self):
        if self.pressure_model not in ("A", "B"):
            raise ValueError(f"pressure_model = {self.pressure_model!r}: allowed 'A' or 'B'")


def _times_eps(eps: Expr | None, w: Expr) -> Expr:
    """eps * w, or w itself where eps_f = 1 (the factor is then absent)."""
    return w if eps is None else eps * w


def fluid_fraction(c: VANSCoefficients, level: int = 0) -> Expr | None:
    """eps_f at t^{n+1-level}, or None when eps_f = 1."""
    return None if c.eps is None else c.eps[level]


def pressure_weight(c: VANSCoefficients) -> Expr | None:
    """e_p of eq. (2b): eps_f^{n+1} in model A, None (= 1) in model B."""
    return fluid_fraction(c) if c.pressure_model == "A" else None


def total_flux(u: Expr, c: VANSCoefficients) -> Expr:
    """eps_f u + eps_s U_s, the mixture flux whose divergence vanishes by (2a) [m/s]."""
    flux = _times_eps(fluid_fraction(c), u)
    return flux if c.particle_flux is None else flux + c.particle_flux


def stress(u: Expr, c: VANSCoefficients) -> Expr:
    """R / rho_f = nu grad u + 2 nu_sgs S(u) [m^2/s^2]."""
    R = c.nu * grad(u)
    if c.nu_sgs is not None:
        R = R + 2 * c.nu_sgs * sym(grad(u))
    return R


def time_derivative(u: Expr, v: Expr, u_n: Expr, u_nm1: Expr, c: VANSCoefficients) -> ufl.Form:
    """BDF approximation of int d(eps_f u)/dt . v."""
    eps = c.eps if c.eps is not None else (None, None, None)
    ddt = bdf_derivative(c.bdf, _times_eps(eps[0], u), _times_eps(eps[1], u_n), _times_eps(eps[2], u_nm1),
                         c.dt)
    return inner(ddt, v) * c.dx


def convection(u: Expr, v: Expr, u_adv: Expr, c: VANSCoefficients, form: str = "skew") -> ufl.Form:
    """The convective term div(eps_f u u) tested with v, linearised with the advecting velocity u_adv.

    "conservative": int div(eps_f u (x) u_adv) . v, eq. (2b) as printed;
    "skew": int [eps_f (u_adv . grad) u + div(eps_f u_adv) u / 2 - div(eps_s U_s) u / 2] . v, equal to it
    wherever (2a) holds (div(eps_f u) = -div(eps_s U_s)), and whose part in u carries no kinetic energy
    (Temam's form for eps_f = 1), which keeps the discrete scheme stable when div(eps_f u_h) != 0.
    """
    eps = fluid_fraction(c)
    if form == "conservative":
        return inner(div(outer(u, _times_eps(eps, u_adv))), v) * c.dx
    if form != "skew":
        raise ValueError(f"convection form = {form!r}: allowed 'skew' or 'conservative'")
    C = _times_eps(eps, grad(u) * u_adv) + 0.5 * div(_times_eps(eps, u_adv)) * u
    if c.particle_flux is not None:
        C = C - 0.5 * div(c.particle_flux) * u
    return inner(C, v) * c.dx


def viscous(u: Expr, v: Expr, c: VANSCoefficients) -> ufl.Form:
    """-int eps_f div(R) . v = int R : grad(eps_f v) (natural condition: no shear on free-slip walls)."""
    return inner(stress(u, c), grad(_times_eps(fluid_fraction(c), v))) * c.dx


def pressure_gradient(p: Expr, v: Expr, c: VANSCoefficients) -> ufl.Form:
    """int (e_p / rho_f) grad p . v."""
    return inner(_times_eps(pressure_weight(c), grad(p)) / c.rho, v) * c.dx


def sources(v: Expr, c: VANSCoefficients) -> ufl.Form | None:
    """int (eps_f g + e_p f + F_fp) . v, built from the sources present (None if there are none)."""
    terms = []
    if c.gravity is not None:
        terms.append(_times_eps(fluid_fraction(c), c.gravity))
    if c.body_force is not None:
        terms.append(_times_eps(pressure_weight(c), c.body_force))
    if c.force is not None:
        terms.append(c.force)
    if not terms:
        return None
    return inner(sum(terms[1:], terms[0]), v) * c.dx


def momentum(u: Expr, v: Expr, p: Expr, *, u_n: Expr, u_nm1: Expr, u_adv: Expr | None,
             c: VANSCoefficients, convection_mode: str = "implicit", convection_form: str = "skew"
             ) -> ufl.Form:
    """Residual F(u, p; v) of the BDF-discretised momentum equation (2b); F = 0 at the solution.

    ``convection_mode``: "newton" linearises div(eps u u) about ``u_adv`` to first order in u - u_adv
    (C(u_adv; u) + C(u; u_adv) - C(u_adv; u_adv), an O(dt^4) error with the BDF2 extrapolation, and the
    shear production u . grad(u_adv) implicit); "implicit" advects the unknown u with ``u_adv``; "explicit"
    evaluates it at ``u_adv`` (moved to the right-hand side), "none" leaves it out (Stokes flow);
    ``convection_form`` is "skew" or "conservative" (see :func:`convection`).
    """
    F = time_derivative(u, v, u_n, u_nm1, c) + viscous(u, v, c) + pressure_gradient(p, v, c)
    if convection_mode == "implicit":
        F += convection(u, v, u_adv, c, convection_form)
    elif convection_mode == "newton":
        F += (convection(u, v, u_adv, c, convection_form) + convection(u_adv, v, u, c, convection_form)
              - convection(u_adv, v, u_adv, c, convection_form))
    elif convection_mode == "explicit":
        F += convection(u_adv, v, u_adv, c, convection_form)
    elif convection_mode != "none":
        raise ValueError(f"convection_mode = {convection_mode!r}: allowed 'newton', 'implicit', 'explicit', "
                         "'none'")
    if c.drag_coefficient is not None:
        beta, beta_us = c.drag_coefficient
        F += inner(beta * u - beta_us, v) * c.dx
    f = sources(v, c)
    F = F if f is None else F - f
    if c.extra_terms:
        F -= extra_sources(c.extra_terms, term_inputs(u, v, u_n, u_nm1, u_adv, c))
    return F


def term_inputs(u: Expr, v: Expr, u_n: Expr, u_nm1: Expr, u_adv: Expr | None,
                c: VANSCoefficients) -> MomentumTermInputs:
    """What a user momentum term receives (fesed.forms.terms) in the 3D equation."""
    mesh = c.dx.ufl_domain() or ufl.domain.extract_unique_domain(u)
    eps = fluid_fraction(c)
    return MomentumTermInputs(u=u, v=v, u_n=u_n, u_nm1=u_nm1, u_adv=u_n if u_adv is None else u_adv,
                              eps_f=1.0 if eps is None else eps, nu=c.nu, rho=c.rho, dt=c.dt,
                              t=0.0 if c.time is None else c.time, x=ufl.SpatialCoordinate(mesh), dx=c.dx,
                              mesh=mesh)


def continuity(u: Expr, q: Expr, c: VANSCoefficients) -> ufl.Form:
    """int div(eps_f u + eps_s U_s) q, eq. (2a) tested with q."""
    return inner(div(total_flux(u, c)), q) * c.dx


def tentative_velocity(u: Expr, v: Expr, *, p_n: Expr, u_n: Expr, u_nm1: Expr, u_adv: Expr | None,
                       c: VANSCoefficients, convection_mode: str = "implicit", convection_form: str = "skew"
                       ) -> tuple[ufl.Form, ufl.Form]:
    """IPCS step 1: (a, L) for the tentative velocity, momentum (2b) with the pressure of the last step."""
    F = momentum(u, v, p_n, u_n=u_n, u_nm1=u_nm1, u_adv=u_adv, c=c, convection_mode=convection_mode,
                 convection_form=convection_form)
    return ufl.system(F)


def pressure_correction(phi: Expr, q: Expr, *, u_tilde: Expr,
                        c: VANSCoefficients) -> tuple[ufl.Form, ufl.Form]:
    """IPCS step 2: (a, L) for the pressure increment phi [Pa].

    With a0 eps_f (u - u_tilde) / dt = -(e_p / rho_f) grad phi and (2a) in the weak form
    int (eps_f u + eps_s U_s) . grad q = 0 (no normal flux through walls):
    int e_p grad phi . grad q = (a0 rho_f / dt) int (eps_f u_tilde + eps_s U_s) . grad q.
    """
    a0 = c.bdf[0]
    a = inner(_times_eps(pressure_weight(c), grad(phi)), grad(q)) * c.dx
    L = (a0 * c.rho / c.dt) * inner(total_flux(u_tilde, c), grad(q)) * c.dx
    return a, L


def velocity_correction(u: Expr, v: Expr, *, u_tilde: Expr, phi: Expr,
                        c: VANSCoefficients) -> tuple[ufl.Form, ufl.Form]:
    """IPCS step 3: (a, L) for the end-of-step velocity, the L2(eps_f) projection of
    u_tilde - dt e_p grad(phi) / (a0 rho_f eps_f)."""
    a0 = c.bdf[0]
    eps = fluid_fraction(c)
    a = inner(_times_eps(eps, u), v) * c.dx
    L = inner(_times_eps(eps, u_tilde), v) * c.dx
    L -= (c.dt / (a0 * c.rho)) * inner(_times_eps(pressure_weight(c), grad(phi)), v) * c.dx
    return a, L


def pressure_update(p: Expr, q: Expr, *, p_n: Expr, phi: Expr, u_tilde: Expr, c: VANSCoefficients,
                    rotational: bool = True) -> tuple[ufl.Form, ufl.Form]:
    """IPCS step 4: (a, L) for p = p_n + phi - chi rho_f nu_eff div(eps_f u_tilde + eps_s U_s) / eps_f.

    The rotational correction (chi = 1) removes the spurious Neumann condition of the standard form; its
    divergence is the one the correction removes, so the term vanishes with the splitting error (for
    eps_f = 1 it is the classical rho nu div u_tilde).
    """
    a = inner(p, q) * c.dx
    L = inner(p_n + phi, q) * c.dx
    if rotational:
        nu_eff = c.nu if c.nu_sgs is None else c.nu + c.nu_sgs
        r = div(total_flux(u_tilde, c))
        eps = fluid_fraction(c)
        L -= inner(c.rho * nu_eff * (r if eps is None else r / eps), q) * c.dx
    return a, L


def coupled(u: Expr, p: Expr, v: Expr, q: Expr, *, u_n: Expr, u_nm1: Expr, u_adv: Expr | None,
            c: VANSCoefficients, convection_mode: str = "implicit", convection_form: str = "skew"
            ) -> tuple[ufl.Form, ufl.Form]:
    """Monolithic (a, L) for (u, p): momentum (2b) and continuity (2a) in one linear system per step."""
    F = momentum(u, v, p, u_n=u_n, u_nm1=u_nm1, u_adv=u_adv, c=c, convection_mode=convection_mode,
                 convection_form=convection_form)
    F -= continuity(u, q, c)
    return ufl.system(F)


def mass_residual(u: Expr, q: Expr, c: VANSCoefficients) -> ufl.Form:
    """int div(eps_f u + eps_s U_s) q: the discrete divergence of the mixture flux, tested with q."""
    return continuity(u, q, c)


def weak_mass_residual(u: Expr, q: Expr, c: VANSCoefficients) -> ufl.Form:
    """int (eps_f u + eps_s U_s) . grad q: (2a) in the weak form the IPCS projection satisfies."""
    return inner(total_flux(u, c), grad(q)) * c.dx


__all__ = [
    "VANSCoefficients", "continuity", "convection", "coupled", "fluid_fraction", "mass_residual", "momentum",
    "pressure_correction", "pressure_gradient", "pressure_update", "pressure_weight", "sources", "stress",
    "tentative_velocity", "term_inputs", "time_derivative", "total_flux", "velocity_correction", "viscous",
    "weak_mass_residual",
]
