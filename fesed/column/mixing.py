"""The mixing length over a mobile bed inside the column (NumPy; no DOLFINx).

Drake & Calantoni (2001, J. Geophys. Res. 106(C9):19859, the 1DV discrete-particle sheet-flow model) let the
mixing length grow only through the fluid part of the column::

    l(y) = kappa int_0^y g(y') dy',   g = clip(1 - eps_s / eps_s,max, 0, 1)

so l = 0 in the packed bed (eps_s >= eps_s,max), l = kappa (y - y_0) in clear water above it (y_0 the
bed's "displacement height", about its top), and l = kappa y over a column without grains. The eddy
viscosity is then nu_t = l^2 |du/dy| with no van Driest damping (a rough, mobile bed).

eps_s comes from the coupling's averaged P1 field, linear between the nodes, so g is piecewise linear and
clipped; the integral below is exact for it (the antiderivative of the clip, per segment).
"""
from __future__ import annotations

import numpy as np


def _clip_antiderivative(x: np.ndarray) -> np.ndarray:
    """C(x) = int_0^x clip(s, 0, 1) ds (0 below 0, x^2/2 on [0, 1], x - 1/2 above)."""
    xc = np.clip(x, 0.0, 1.0)
    return 0.5 * xc**2 + np.maximum(x - 1.0, 0.0)


def _mean_clipped_linear(g0: np.ndarray, g1: np.ndarray) -> np.ndarray:
    """int_0^1 clip(g0 + (g1 - g0) s, 0, 1) ds, exact (elementwise)."""
    dg = g1 - g0
    flat = np.abs(dg) < 1e-14
    safe = np.where(flat, 1.0, dg)
    exact = (_clip_antiderivative(g1) - _clip_antiderivative(g0)) / safe
    return np.where(flat, np.clip(0.5 * (g0 + g1), 0.0, 1.0), exact)


def bed_integral_mixing_length(y_nodes, eps_s_nodes, y_eval, kappa: float = 0.41,
                               eps_s_max: float | None = 0.6) -> np.ndarray:
    """l(y_eval) = kappa int_0^y (1 - eps_s/eps_s_max) dy' [m], the integrand clipped to [0, 1].

    Args:
        y_nodes: heights of the nodes of eps_s [m] (any order; the profile is linear between them and the
            integral starts at the lowest node, the column bottom).
        eps_s_nodes: solid fraction at those nodes [-].
        y_eval: heights where l is wanted [m] (within the nodes' range).
        kappa: von Karman constant [-].
        eps_s_max: packed-bed solid fraction [-]; None: the largest of eps_s_nodes (clear water, max <= 0:
            g = 1 everywhere).
    """
    y = np.asarray(y_nodes, dtype=float)
    order = np.argsort(y)
    y, eps = y[order], np.asarray(eps_s_nodes, dtype=float)[order]
    e_max = float(eps.max(initial=0.0)) if eps_s_max is None else float(eps_s_max)
    g = np.ones_like(eps) if e_max <= 0.0 else 1.0 - eps / e_max
    h = np.diff(y)
    cum = np.concatenate([[0.0], np.cumsum(h * _mean_clipped_linear(g[:-1], g[1:]))])
    ye = np.asarray(y_eval, dtype=float)
    i = np.clip(np.searchsorted(y, ye, side="right") - 1, 0, max(len(y) - 2, 0))
    if len(y) < 2:
        return np.zeros_like(ye)
    part = ye - y[i]
    g_at = g[i] + (g[i + 1] - g[i]) * part / h[i]
    return kappa * (cum[i] + part * _mean_clipped_linear(g[i], g_at))


__all__ = ["bed_integral_mixing_length"]
