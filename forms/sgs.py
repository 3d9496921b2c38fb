r"""Sub-grid-scale (SGS) eddy viscosity for the large-eddy simulation of eq. (2).

Filter width :math:`\Delta = |K|^{1/d}`, the cube root of the cell volume (square root of the area in 2D),
strain rate :math:`S = \tfrac12(\nabla u + \nabla u^T)`, :math:`|S| = \sqrt{2 S:S}`.

* Smagorinsky: :math:`\nu_{sgs} = (C_s\Delta)^2 |S|`.
* One-equation model (Yoshizawa & Horiuti 1985; OpenFOAM ``kEqn``, :math:`C_k = 0.094`,
  :math:`C_e = 1.048`): :math:`\nu_{sgs} = C_k\sqrt{k}\,\Delta` with the SGS kinetic energy :math:`k` from

  .. math::

      \partial_t(\varepsilon_f k) + \nabla\cdot(\varepsilon_f u k)
          - \nabla\cdot(\varepsilon_f(\nu + \nu_{sgs})\nabla k)
          = \varepsilon_f G - \varepsilon_f C_e \frac{k^{3/2}}{\Delta},
      \qquad G = \nu_{sgs}\,\nabla u : \operatorname{dev}(\nabla u + \nabla u^T),

  OpenFOAM's form, phase-weighted by :math:`\varepsilon_f`. In the weak form the diffusion is integrated by
  parts (natural condition: no flux of k through free-slip walls), the dissipation is linearised as
  :math:`C_e\sqrt{k^n}\,k/\Delta` and :math:`\nu_{sgs}` lags one step. Setting production equal to
  dissipation recovers Smagorinsky with :math:`C_s^2 = C_k\sqrt{C_k/C_e}`.

Pure UFL: builders take UFL objects and return UFL expressions or forms.
"""

from __future__ import annotations

from typing import Any

import ufl
from ufl import Identity, grad, inner, max_value, sqrt, sym, tr

from fesed.forms.time import bdf_derivative

Expr = Any


def _times(eps: Expr | None, w: Expr) -> Expr:
    """eps * w, or w where eps_f = 1 (the factor is then absent)."""
    return w if eps is None else eps * w


def filter_width(cell_volume: Expr, dim: int) -> Expr:
    """Delta = |K|^(1/d) [m] from the cell volume |K| (a DG0 field or ufl.CellVolume)."""
    return cell_volume ** (1.0 / dim)


def strain_rate(u: Expr) -> Expr:
    """S(u) = (grad u + grad u^T) / 2 [1/s]."""
    return sym(grad(u))


def strain_magnitude(u: Expr) -> Expr:
    """|S| = sqrt(2 S:S) [1/s]."""
    S = strain_rate(u)
    return sqrt(2 * inner(S, S))


def nu_smagorinsky(u: Expr, delta: Expr, Cs: Expr) -> Expr:
    """Smagorinsky eddy viscosity (Cs Delta)^2 |S| [m^2/s]."""
    return (Cs * delta) ** 2 * strain_magnitude(u)


def nu_keqn(k: Expr, delta: Expr, Ck: Expr) -> Expr:
    """One-equation eddy viscosity Ck sqrt(k) Delta [m^2/s] (k clipped at 0)."""
    return Ck * sqrt(max_value(k, 0.0)) * delta


def production(u: Expr, nu_sgs: Expr) -> Expr:
    """G = nu_sgs grad u : dev(grad u + grad u^T) [m^2/s^3], OpenFOAM's dev (trace / 3)."""
    L = grad(u)
    twoS = 2 * sym(L)
    dev_twoS = twoS - (tr(twoS) / 3.0) * Identity(len(u))
    return nu_sgs * inner(L, dev_twoS)


def k_equation(k: Expr, w: Expr, *, k_n: Expr, k_nm1: Expr, u: Expr, u_prod: Expr, nu: Expr,
               nu_sgs: Expr, delta: Expr, Ce: Expr, bdf: tuple[Expr, Expr, Expr], dt: Expr,
               eps: tuple[Expr, Expr, Expr] | None = None, dx: Any = ufl.dx) -> tuple[ufl.Form, ufl.Form]:
    """(a, L) of the BDF-discretised k_sgs equation.

    ``u`` advects k (the new velocity), ``u_prod`` enters the production, ``nu_sgs`` and the dissipation
    rate sqrt(k_n) / Delta are lagged; ``eps`` = (eps_f^{n+1}, eps_f^n, eps_f^{n-1}) or None (eps_f = 1).
    """
    e0, e1, e2 = eps if eps is not None else (None, None, None)
    F = bdf_derivative(bdf, _times(e0, k), _times(e1, k_n), _times(e2, k_nm1), dt) * w * dx
    F += ufl.div(_times(e0, u) * k) * w * dx
    F += _times(e0, nu + nu_sgs) * inner(grad(k), grad(w)) * dx
    F += _times(e0, Ce * sqrt(max_value(k_n, 0.0)) / delta) * k * w * dx
    F -= _times(e0, production(u_prod, nu_sgs)) * w * dx
    return ufl.system(F)


__all__ = ["filter_width", "k_equation", "nu_keqn", "nu_smagorinsky", "production", "strain_magnitude",
           "strain_rate"]
