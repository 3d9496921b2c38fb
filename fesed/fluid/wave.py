"""The free stream of the seed paper's oscillatory sheet flow (eq. 12), the one definition every part uses.

u_inf(t) = u1 sin(w t) - u2 cos(2 w t), w = 2 pi / T: a first harmonic of amplitude u1 [m/s] and a second
of amplitude u2 [m/s] that makes the wave asymmetric (onshore crest stronger than the offshore trough).
Light (math and numpy only): the scene layer, the 1DV column, the channel and the plots import it.
"""
from __future__ import annotations

import math

import numpy as np


def free_stream(t, u1: float, u2: float, period: float):
    """u_inf(t) = u1 sin(w t) - u2 cos(2 w t) [m/s] (eq. 12), w = 2 pi / period, t [s].

    A Python or numpy scalar t gives a float (math.sin / math.cos); an array-like t an array of the same
    shape (numpy's sin / cos, elementwise)."""
    w = 2.0 * math.pi / period
    if isinstance(t, (int, float)):       # np.float64 is a float
        return u1 * math.sin(w * t) - u2 * math.cos(2.0 * w * t)
    t = np.asarray(t)
    return u1 * np.sin(w * t) - u2 * np.cos(2.0 * w * t)


def free_stream_harmonics(u1: float, u2: float) -> list[tuple[int, complex]]:
    """u_inf(t) = Re sum_m A_m exp(i m w t) of eq. 12: the pairs (m, A_m) [m/s], m = 1, 2."""
    return [(1, -1j * u1), (2, complex(-u2))]


__all__ = ["free_stream", "free_stream_harmonics"]
