r"""User terms of the VANS momentum equation (3D channel, eq. 2b) and of the 1DV column: the extension point.

A term is a callable ``term(c: MomentumTermInputs) -> ufl.Form`` that returns a *source* of the momentum
equation per unit mass of fluid, tested with ``c.v``: the equation becomes

.. math::

    \partial_t(\varepsilon_f u) + \dots = \dots + s, \qquad \text{weak form: } F(u; v) - \int s\cdot v = 0,

so ``lambda c: ufl.inner(f, c.v) * c.dx`` adds a body force f [m/s^2] (for eps_f-weighted forces write
``c.eps_f * f``). Terms linear in ``c.u`` (a linear damping ``-k c.u``) are implicit (they enter the matrix,
``ufl.system`` splits the form), anything else goes to the right-hand side; a term nonlinear in ``c.u`` is
Newton-linearised in the column and refused by the 3D channel's linear sub-solves (UFL raises).

Pass the terms to the solver, e.g. ``VANSSolver(..., extra_terms=[term])``,
``VANSChannel(cfg, extra_terms=[term])`` or ``ColumnSolver(cfg, extra_terms=[term])``. Pure UFL.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import ufl

Expr = Any


@dataclass(frozen=True)
class MomentumTermInputs:
    """What a user term receives (UFL objects, SI units).

    Attributes
    ----------
    u: velocity at t^{n+1} [m/s]: the trial function (3D channel; a vector) or the unknown itself (1DV
        column, the scalar horizontal velocity u_x(y), a Function or a component of the mixed unknown).
    v: the test function of the momentum equation (a vector in 3D, a scalar in the column).
    u_n, u_nm1: velocity at t^n and t^{n-1} [m/s].
    u_adv: the advecting velocity of the step (3D: the BDF extrapolation of u_n, u_nm1; column: u_n) [m/s].
    eps_f: fluid fraction at t^{n+1} [1] (a Function, or the number 1.0 where the solver has none).
    nu: kinematic viscosity [m^2/s]; rho: fluid density [kg/m^3]; dt: time step [s].
    t: time t^{n+1} of the step being solved [s] (a Constant, updated before each step).
    x: spatial coordinate [m] (3D: x streamwise, x[1] the height above y = lo_y; column: x[0] = y, the
        height above the bed).
    dx: the solver's cell measure (carries its quadrature degree): integrate with it.
    mesh: the UFL domain (for ufl.CellDiameter, FacetNormal, ...).
    """

    u: Expr
    v: Expr
    u_n: Expr
    u_nm1: Expr
    u_adv: Expr
    eps_f: Expr
    nu: Expr
    rho: Expr
    dt: Expr
    t: Expr
    x: Expr
    dx: Any
    mesh: Any


MomentumTerm = Callable[[MomentumTermInputs], ufl.Form]


def check_terms(terms: Sequence[MomentumTerm] | None) -> tuple[MomentumTerm, ...]:
    """The terms as a tuple; TypeError naming the first that is not callable."""
    terms = tuple(terms or ())
    for i, term in enumerate(terms):
        if not callable(term):
            raise TypeError(f"extra_terms[{i}] = {term!r}: expected a callable "
                            "(MomentumTermInputs) -> ufl.Form")
    return terms


def extra_sources(terms: Sequence[MomentumTerm], inputs: MomentumTermInputs) -> ufl.Form | None:
    """The sum of the user terms' forms (None without terms); TypeError naming a term that returns no
    UFL form."""
    total = None
    for i, term in enumerate(terms):
        form = term(inputs)
        if not isinstance(form, ufl.Form):
            name = getattr(term, "__name__", repr(term))
            raise TypeError(f"extra_terms[{i}] ({name}) returned {type(form).__name__}: expected a ufl.Form "
                            "(an integral tested with inputs.v, e.g. ufl.inner(f, inputs.v) * inputs.dx)")
        total = form if total is None else total + form
    return total


__all__ = ["MomentumTerm", "MomentumTermInputs", "check_terms", "extra_sources"]
