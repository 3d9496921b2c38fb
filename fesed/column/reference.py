"""Reference solutions of the 1DV column: the periodic laminar Stokes layer, wall laws, the MKM DNS."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fesed.fluid.wave import free_stream, free_stream_harmonics  # noqa: F401 - free_stream: fesed.column's


def stokes_layer(y, t, *, nu: float, H: float, u1: float, u2: float, period: float):
    """Periodic laminar velocity u(y, t) [m/s] of a column driven by (1/rho) dp/dx = -du_inf/dt.

    Exact for the finite column: no slip at y = 0, free slip at y = H. Each harmonic u_inf = Re(U e^{i n w t})
    gives u = Re(U (1 - cosh(l (H - y)) / cosh(l H)) e^{i n w t}), l = sqrt(i n w / nu) (written with decaying
    exponentials only, so it does not overflow for H >> delta = sqrt(2 nu / w)).
    y [m] and t [s] broadcast against each other.
    """
    y = np.asarray(y, dtype=float)
    t = np.asarray(t, dtype=float)
    w = 2.0 * math.pi / period
    u = np.zeros(np.broadcast(y, t).shape)
    for n, amp in free_stream_harmonics(u1, u2):
        if amp == 0:
            continue
        lam = np.sqrt(1j * n * w / nu)
        shape = 1.0 - (np.exp(-lam * y) + np.exp(-lam * (2.0 * H - y))) / (1.0 + np.exp(-2.0 * lam * H))
        u = u + np.real(amp * shape * np.exp(1j * n * w * t))
    return u


def reichardt_u_plus(y_plus, kappa: float = 0.41):
    """Reichardt's (1951) wall law U+(y+), smooth from the viscous sublayer to the log layer."""
    yp = np.asarray(y_plus, dtype=float)
    return (np.log1p(kappa * yp) / kappa
            + 7.8 * (1.0 - np.exp(-yp / 11.0) - yp / 11.0 * np.exp(-yp / 3.0)))


def read_mkm_channel(path) -> dict[str, np.ndarray]:
    """The Moser, Kim & Mansour (1999) Re_tau = 178 channel profile in wall units.

    The file (SedFoam's DNS_channel_Retau_180.d) is whitespace-separated with a '##' header and the
    columns y+, dissipation+, production+, turbulent diffusion+, U+, <u'v'>+, k+ from the wall to the
    centreline. Returns a dict with keys y_plus, U_plus, uv_plus, k_plus, dissipation_plus, production_plus.
    """
    data = np.loadtxt(Path(path), comments="#")
    if data.ndim != 2 or data.shape[1] != 7:
        raise ValueError(f"{path}: expected 7 columns (y+, eps+, P+, T+, U+, uv+, k+), got {data.shape}")
    return {"y_plus": data[:, 0], "dissipation_plus": data[:, 1], "production_plus": data[:, 2],
            "U_plus": data[:, 4], "uv_plus": data[:, 5], "k_plus": data[:, 6]}
