r"""The semi-implicit drag of the coupling (``CouplingConfig(implicit_drag=True)``; the 1DV column, along x, built with
``ColumnSolver(..., implicit_drag=True)``; the VANS channel, along its dim axes, built with
``VANSSolver(..., drag_coefficient=True)``; the column case is the tested one). Explicit drag
feedback is unstable once dt_f exceeds about twice the fluid's drag relaxation time rho_f eps_f / beta, which
at dense packing (eps_s ~ 0.5) is a fraction of a millisecond. With the option, step k (t_k -> t_k+1):

1. K_p [kg/s]: the drag coefficients of the previous step (``forces["drag_coefficient"]``; before the first
   step the drag law at the current fluid state), U_s,p = dem.v at t_k;
2. deposited and filtered like the other fields: beta = sum K_p w_p / V [kg/(m^3 s)] and beta U_s, where
   A int beta dy = sum K_p and A int beta U_s dy = sum K_p U_s,p to round-off;
3. the fluid solves with the implicit term + (beta/rho_f)(u - U_s) (forms.column, forms.vans): its momentum
   receives dt_f A int (beta U_s - beta u_new) dx in this step along the implicit axes (the column: x; the
   channel: its dim axes); those drag components are left out of the explicit feedback
   (``feedback_force``), so no drag momentum is in transit;
4. the grains receive, over the n DEM sub-steps that follow, the drag K_p (u_new(x_p) - U_s,p) along those
   axes, u_new the velocity just solved, at their positions of step 1 (the other components and forces as
   usual: in the column the y drag is still explicit, to the vertical pressure).

Bookkeeping: the U_s parts cancel exactly (to round-off): A int beta U_s dy = sum K_p U_s,p. The u_new parts,
A int beta u_new dy against sum K_p u_new(x_p), agree only to interpolation accuracy: they differ by the
filter (bandwidth b) and the P1-deposit/P2-velocity mismatch, O((b^2 + h^2) d^2u/dy^2) relative; they are
equal where u_new is uniform over the filter width. ``implicit_drag_exchange`` holds both, rows (fluid,
grains), (2, 3) [N], of the last step (zero along the axes not implicit).

The fluid side is the fluid's (:class:`fesed.coupling.protocol.ImplicitDragFluid`), the averaging of K and
K U_s the Averager's (:meth:`fesed.coupling.averaging.Averager.drag_fields`); this module holds the grain
side.
"""
from __future__ import annotations

import numpy as np


def implicit_grain_drag(drag: np.ndarray, K: np.ndarray, U_f: np.ndarray, U_s: np.ndarray,
                        axes: tuple[int, ...]) -> np.ndarray:
    """Step 4: drag (N, 3) [N] set in place, along ``axes``, to K (U_f - U_s), with K (N,) [kg/s] and U_s
    [m/s] of step 1 and U_f [m/s] the velocity just solved at the grains; returns the sum over this rank's
    grains (3,) [N] (zero along the other axes)."""
    ax = list(axes)
    drag[:, ax] = K[:, None] * (U_f[:, ax] - U_s[:, ax])
    total = np.zeros(3)
    total[ax] = drag[:, ax].sum(axis=0)
    return total


def explicit_part(force: np.ndarray, axes: tuple[int, ...]) -> np.ndarray:
    """A copy of the drag (N, 3) [N] without its implicit components (``axes``: exchanged within the
    step, so not fed back explicitly)."""
    f = force.copy()
    f[:, list(axes)] = 0.0
    return f
