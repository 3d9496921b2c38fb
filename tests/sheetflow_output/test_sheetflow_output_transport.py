"""The transport-rate arithmetic of fesed.sheetflow.analysis against closed forms (no solver, milliseconds).

- y_s (the top of the sheet-flow layer, eps_s = 0.08) of a piecewise linear profile is its exact crossing,
  found from the dense bed upward (a dip near the bottom wall is not taken), with the documented ends;
- int a u dy (eq. 14) of a P1 a and a quadratic u is the polynomial's exact integral, also through a
  partial cell and with a y_top between nodes of a graded grid;
- net rate of q(t) = q0 + a sin(w t) + b cos(2 w t) (the shape of eq. 12) over whole periods after
  spin-up is q0 to round-off for samples on T/100, and within O(dt^2) for samples that straddle the period
  ends; None until a whole period after spin-up is there; the spread of per-period rates that differ;
- the phase of the peak and the trough of a sampled q;
- the phase picker: exactly one capture per phase and period, at the step nearest (k + phase) T (checked
  against a brute-force search over every step), also when the target lies halfway between two steps.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from fesed.sheetflow.analysis import integrate_product, net_transport, peak_and_trough, period_rates, sheet_flow_height
from fesed.sheetflow.sampling import PhasePicker

T = 5.0


def test_sheet_flow_height_is_the_exact_crossing_above_the_dense_bed():
    y = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) * 1e-3
    eps = np.array([0.05, 0.6, 0.62, 0.5, 0.2, 0.04, 0.0])    # a dip at the wall (0.05 < 0.08) is skipped
    # crossing between y = 4 mm (0.2) and 5 mm (0.04): 4 mm + (0.2 - 0.08) / 0.16 mm
    assert sheet_flow_height(y, eps) == pytest.approx(4e-3 + 0.12 / 0.16 * 1e-3, rel=1e-14)
    assert sheet_flow_height(y, np.full(7, 0.01)) == 0.0            # no bed: y_s at the bottom
    assert sheet_flow_height(y, np.full(7, 0.3)) == pytest.approx(6e-3)   # never drops: the top
    # the lowest crossing above the bed, not a later one (a second dense cloud above)
    eps2 = np.array([0.6, 0.6, 0.0, 0.0, 0.1, 0.0, 0.0])
    assert sheet_flow_height(y, eps2) == pytest.approx(1e-3 + 0.52 / 0.6 * 1e-3, rel=1e-14)


@pytest.mark.parametrize("y_top", [0.0123, 0.02, 0.031])
def test_integral_of_p1_times_quadratic_is_exact(y_top):
    rng = np.random.default_rng(4)
    y = np.sort(np.concatenate([[0.0, 0.04], rng.uniform(0.0, 0.04, 17)]))      # graded, irregular nodes
    a = rng.uniform(0.0, 0.6, y.size)
    u_coef = [0.1, -3.0, 250.0]                                                 # u = 0.1 - 3 y + 250 y^2
    u = lambda s: P.polyval(s, u_coef)  # noqa: E731
    exact = 0.0
    for k in range(y.size - 1):           # cell by cell: a linear, times u, integrated exactly
        lo, hi = y[k], min(y[k + 1], y_top)
        if hi <= lo:
            break
        slope = (a[k + 1] - a[k]) / (y[k + 1] - y[k])
        lin = [a[k] - slope * y[k], slope]
        anti = P.polyint(P.polymul(lin, u_coef))
        exact += P.polyval(hi, anti) - P.polyval(lo, anti)
    assert integrate_product(y, a, y_top, u) == pytest.approx(exact, rel=1e-13)
    # u = 1: the area under the piecewise-linear a (the trapezoid rule is exact for it)
    yy = np.append(y[y < y_top], y_top)
    assert integrate_product(y, a, y_top) == pytest.approx(np.trapz(np.interp(yy, y, a), yy), rel=1e-13)


def _wave_q(t, q0=53e-6, a=4e-4, b=1e-4):
    w = 2 * math.pi / T
    return q0 + a * np.sin(w * t) + b * np.cos(2 * w * t)


def test_net_rate_of_a_harmonic_signal_is_its_mean_over_whole_periods_after_spin_up():
    t = np.arange(0, 301) * T / 100                      # 3 periods, samples on T/100
    res = net_transport(t, _wave_q(t), T, spin_up_periods=1)
    assert res["periods_averaged"] == 2
    assert [p["period"] for p in res["per_period"]] == [1, 2]
    assert res["net_rate"] == pytest.approx(53e-6, rel=1e-10)
    assert res["spread"] == pytest.approx(0.0, abs=1e-15)
    # no whole period after the spin-up yet: None
    early = net_transport(t[t <= 1.6 * T], _wave_q(t[t <= 1.6 * T]), T, spin_up_periods=1)
    assert early["net_rate"] is None and early["periods_averaged"] == 0 and early["spread"] is None
    # samples that straddle the period ends (offset by 0.3 dt): the ends interpolated, error O(dt^2)
    ts = (np.arange(0, 301) + 0.3) * T / 100
    off = net_transport(ts, _wave_q(ts), T, spin_up_periods=1)
    assert off["periods_averaged"] == 2
    assert off["net_rate"] == pytest.approx(53e-6, rel=2e-2)


def test_spread_of_different_periods_and_the_rates_each_period():
    t = np.arange(0, 401) * T / 100
    q = _wave_q(t) + 1e-5 * np.floor(t / T - 1e-12)      # the mean grows by 10 mm^2/s per period
    rates = period_rates(t, q, T, first=1)
    assert [k for k, _ in rates] == [1, 2, 3]
    for k, r in rates:
        # the sample at the period's start still has the previous level: weight 1/200, 1e-5 lower
        assert r == pytest.approx(53e-6 + 1e-5 * k - 0.5e-7, rel=1e-9)
    res = net_transport(t, q, T, spin_up_periods=1)
    assert res["spread"] == pytest.approx(1e-5, rel=1e-6)            # sample std of three equally spaced


def test_peak_and_trough_phases():
    t = np.arange(0, 301) * T / 100
    ph = np.mod(t / T, 1)
    q = 1e-4 * np.exp(-((ph - 0.21) / 0.05) ** 2) - 5e-5 * np.exp(-((ph - 0.71) / 0.05) ** 2)
    pt = peak_and_trough(t, q, T, spin_up_periods=1)
    assert pt["peak_phase"] == pytest.approx(0.21) and pt["trough_phase"] == pytest.approx(0.71)
    assert pt["trough_q"] == pytest.approx(-5e-5, rel=1e-6) and not pt["spin_up_only"]
    assert peak_and_trough(t[:80], q[:80], T, 1)["spin_up_only"]


@pytest.mark.parametrize("steps_per_period", [200, 40, 100, 37])
def test_phase_picker_takes_the_nearest_step_once_per_period(steps_per_period):
    dt = T / steps_per_period
    phases = (0.0, 0.21, 0.5, 0.71, 0.995)
    picker = PhasePicker(phases, T, dt)
    times = np.arange(1, 3 * steps_per_period + 1) * dt       # the steps' end times over 3 periods
    got = {}
    for s, t in enumerate(times):
        for p, k in picker.due(float(t)):
            assert (p, k) not in got
            got[(p, k)] = s
    for p in phases:
        for k in range(3):
            target = (k + p) * T
            dist = np.abs(times - target)
            if dist.min() > 0.5 * dt * (1 + 1e-9):       # (phase 0, period 0): t = 0 is not a step
                assert (p, k) not in got
                continue
            best = np.flatnonzero(dist <= dist.min() * (1 + 1e-9) + 1e-12 * T)    # ties: the first
            assert got[(p, k)] == best[0], (p, k)
    # 37 steps per period: 0.5 x 37 = 18.5, a tie, resolved to the earlier step
    with pytest.raises(ValueError):
        PhasePicker((1.0,), T, dt)


def test_phase_picker_with_the_target_halfway_between_steps():
    dt = T / 50                                   # 0.21 x 50 = 10.5 steps: halfway between 10 and 11
    picker = PhasePicker((0.21,), T, dt)
    picks = [s for s in range(1, 101) if picker.due(s * dt)]
    assert picks == [10, 60]
