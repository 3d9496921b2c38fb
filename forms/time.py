"""The BDF time derivative shared by every form in fesed.forms (one sign convention for all).

    d(phi)/dt at t^{n+1}  ~  (a0 phi^{n+1} + a1 phi^n + a2 phi^{n-1}) / dt

with the signed weights of :func:`bdf_coefficients`: order 1 (backward Euler) (1, -1, 0), order 2 (BDF2,
constant step) (3/2, -2, 1/2). The weights sum to zero (a constant has no derivative) and a0 - a2 = 1
(exact for a linear phi). Pure Python / UFL; the weights may be floats or UFL Constants (one compiled form
then serves both orders).
"""
from __future__ import annotations

from typing import Any

BDF1 = (1.0, -1.0, 0.0)
BDF2 = (1.5, -2.0, 0.5)


def bdf_coefficients(order: int) -> tuple[float, float, float]:
    """(a0, a1, a2) of the BDF formula of ``order`` (1 or 2), in the signed convention above [1]."""
    if order == 1:
        return BDF1
    if order == 2:
        return BDF2
    raise ValueError(f"bdf_coefficients: order = {order!r}; allowed 1 or 2")


def bdf_derivative(coeffs, x: Any, x_n: Any, x_nm1: Any, dt: Any) -> Any:
    """(a0 x + a1 x_n + a2 x_nm1) / dt: the BDF derivative of x [x units / s] from the weights ``coeffs``
    (floats, numbers or UFL objects) and the step dt [s]."""
    a0, a1, a2 = coeffs
    return (a0 * x + a1 * x_n + a2 * x_nm1) / dt


__all__ = ["BDF1", "BDF2", "bdf_coefficients", "bdf_derivative"]
