"""Turbulent dispersion of the grains by a RANS fluid: the velocity fluctuation each grain sees.

A RANS column (the 1DV mode) carries only the mean flow; the paper's LES resolves the eddies that lift
grains out of the bed and spread the sheet layer. This closure gives every grain a fluid velocity
fluctuation u' added to the mean U_f in its drag, a Langevin (Ornstein-Uhlenbeck) process in time along
the grain's path (the standard stochastic dispersion of RANS-Lagrangian models; Gosman & Ioannides 1983,
Minier & Peirano 2001):

    u'_i = sigma zeta_i,   sigma = sqrt(2 k / 3)  (isotropic),
    zeta^{n+1} = a zeta^n + sqrt(1 - a^2) xi,   a = exp(-dt / T_L),   xi ~ N(0, 1) per component,
    T_L = C_T k / epsilon   (C_T = 0.15, the discrete random walk's constant for k-epsilon data).

zeta, the fluctuation over the local sigma, is what each grain carries, so a grain moving into calmer
fluid sees a smaller u' at once (the normalised form; it keeps zeta stationary at unit variance and
avoids most of the spurious drift of an unnormalised process in inhomogeneous turbulence). The update
is exact for a constant T_L over the step, so any dt is allowed. Crossing-trajectory and inertia effects
are left to the drag itself: the grain filters u' through its own response time.

The noise is reproducible: the draws of coupling step n come from a generator seeded by (seed, rank, n),
so a restart continues the same sequence; zeta is part of the coupling's checkpoint state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: C_mu of the local-equilibrium relation k = nu_t |S| / sqrt(C_mu) (k-epsilon's 0.09)
C_MU = 0.09


@dataclass(frozen=True)
class TurbulentDispersion:
    """Stochastic turbulent dispersion of the grains (module docstring).

    time_scale: C_T in T_L = C_T k / epsilon [-]; seed: of the reproducible noise [-].
    """

    time_scale: float = 0.15
    seed: int = 0

    def __post_init__(self):
        ct = self.time_scale
        if isinstance(ct, bool) or not isinstance(ct, (int, float)) or not math.isfinite(ct) or ct <= 0.0:
            raise ValueError(f"TurbulentDispersion.time_scale = {ct!r} is invalid; allowed: a number > 0")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"TurbulentDispersion.seed = {self.seed!r} is invalid; allowed: an integer >= 0")


def local_equilibrium_turbulence(nu_t: np.ndarray, shear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """k [m^2/s^2] and epsilon [m^2/s^3] of an eddy-viscosity closure in local equilibrium (production =
    dissipation): epsilon = nu_t S^2, k = nu_t S / sqrt(C_mu); nu_t [m^2/s], S = |du/dy| [1/s]."""
    nu_t, shear = np.asarray(nu_t, dtype=float), np.abs(np.asarray(shear, dtype=float))
    return nu_t * shear / math.sqrt(C_MU), nu_t * shear**2


def lagrangian_time_scale(k: np.ndarray, epsilon: np.ndarray, time_scale: float) -> np.ndarray:
    """T_L = C_T k / epsilon [s]; infinite where epsilon = 0 (there k = 0 too: no fluctuation)."""
    k, epsilon = np.asarray(k, dtype=float), np.asarray(epsilon, dtype=float)
    out = np.full(k.shape, np.inf)
    np.divide(time_scale * k, epsilon, out=out, where=epsilon > 0.0)
    return out


def noise(seed: int, rank: int, step: int, n: int, stream: int = 0) -> np.ndarray:
    """The (n, 3) standard normal draws of coupling step ``step`` on ``rank`` (reproducible); stream 1
    gives the stationary start of zeta, stream 0 the step's increments."""
    return np.random.default_rng([int(seed), int(rank), int(step), int(stream)]).standard_normal((n, 3))


def advance_fluctuation(zeta: np.ndarray, k: np.ndarray, T_L: np.ndarray, dt: float,
                        xi: np.ndarray) -> np.ndarray:
    """Advance the normalised fluctuations zeta (n, 3) in place over dt [s] with the draws xi (n, 3);
    returns u' = sqrt(2 k / 3) zeta [m/s], (n, 3). k [m^2/s^2] and T_L [s] per grain, (n,)."""
    a = np.exp(-dt / np.asarray(T_L, dtype=float))[:, None]
    zeta *= a
    zeta += np.sqrt(1.0 - a * a) * xi
    return np.sqrt(2.0 * np.maximum(np.asarray(k, dtype=float), 0.0) / 3.0)[:, None] * zeta
