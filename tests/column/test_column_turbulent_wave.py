"""The turbulent oscillatory boundary layer of the paper's case 1 wave (u1 = 1.06 m/s, T = 5 s, u2 = 0) over a
smooth wall: Spalart-Allmaras against k-omega (Wilcox 2006).

Both closures are calibrated to the same log law and run here on the same mesh and steps, so their wall
shear stress should agree to a few per cent; a wrong coefficient or a wrong sign in either moves the peak
by far more. The laminar Stokes layer's peak is rho u1 sqrt(nu w) = 1.19 Pa. Measured, period 5, 100 cells: peak wall stress
2.63 Pa (k-omega), 2.67 Pa (SA), 1.5 % apart, both at a phase lead of 12.6 degrees on the free stream
(laminar: 45 degrees), within the 10-15 degrees of measured smooth turbulent oscillatory boundary layers.
"""
import math

import numpy as np
import pytest

from fesed.column import ColumnConfig, ColumnSolver

PERIOD = 5.0


def periodic_wall_stress(closure):
    cfg = ColumnConfig(closure=closure, n_cells=100, grading=3.0, u1=1.06, u2=0.0, period=PERIOD,
                       dt=PERIOD / 200)
    solver = ColumnSolver(cfg)
    t, tau = [], []

    def record(s):
        t.append(s.t)
        tau.append(s.config.rho * s.config.nu * s.wall_shear_rate())

    solver.advance(5 * PERIOD, record)
    return np.asarray(t), np.asarray(tau)


@pytest.fixture(scope="module")
def wall_stress():
    return {c: periodic_wall_stress(c) for c in ("k-omega", "spalart-allmaras")}


def peak(t, tau, period_index):
    sel = (t > period_index * PERIOD + 1e-9) & (t <= (period_index + 1) * PERIOD + 1e-9)
    i = int(np.argmax(tau[sel]))
    return tau[sel][i], t[sel][i]


def test_spalart_allmaras_wave_is_periodic_and_turbulent(wall_stress):
    t, tau = wall_stress["spalart-allmaras"]
    assert np.all(np.isfinite(tau))
    p3, p4 = peak(t, tau, 3)[0], peak(t, tau, 4)[0]
    assert abs(p4 - p3) <= 0.01 * p4, f"peak wall stress {p3:.4f}, {p4:.4f} Pa in periods 4 and 5"
    laminar_peak = 1000.0 * 1.06 * math.sqrt(1.0e-6 * 2.0 * math.pi / PERIOD)   # rho u1 sqrt(nu w)
    assert p4 > 1.5 * laminar_peak   # measured 2.25 times: the turbulent layer


def test_spalart_allmaras_wall_stress_matches_k_omega(wall_stress):
    (sa, t_sa), (ko, t_ko) = (peak(*wall_stress[c], 4) for c in ("spalart-allmaras", "k-omega"))
    assert sa == pytest.approx(ko, rel=0.05)
    for t_peak in (t_sa, t_ko):
        lead = 90.0 - (t_peak % PERIOD) / PERIOD * 360.0   # the free stream peaks at 90 degrees
        assert 5.0 <= lead <= 20.0, f"phase lead {lead:.1f} degrees"
