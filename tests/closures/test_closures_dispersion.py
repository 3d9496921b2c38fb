"""Stochastic turbulent dispersion (fesed.closures.dispersion) against the exact statistics of the
Ornstein-Uhlenbeck process and Tchen's result for a grain with linear drag in it."""
import math

import numpy as np
import pytest

from fesed.closures.dispersion import (C_MU, TurbulentDispersion, advance_fluctuation,
                                       lagrangian_time_scale, local_equilibrium_turbulence, noise)

N = 20000  # samples: the standard error of a variance estimate is sqrt(2/N) = 1 %


def run_process(k, T_L, dt, steps, seed=3):
    zeta = noise(seed, 0, 0, N, stream=1)
    out = []
    for n in range(steps):
        out.append(advance_fluctuation(zeta, np.full(N, k), np.full(N, T_L), dt, noise(seed, 0, n, N)).copy())
    return np.array(out)  # (steps, N, 3)


def test_stationary_variance_is_two_thirds_k_for_any_step():
    k = 0.015  # m^2/s^2
    for dt in (1e-4, 5e-3, 1.0):  # dt much smaller, comparable to and much larger than T_L
        u = run_process(k, 5e-3, dt, 20)
        var = u[-1].var(axis=0)
        assert np.allclose(var, 2 * k / 3, rtol=0.05)  # 5 sigma of the estimate
        assert abs(u[-1].mean()) < 5 * math.sqrt(2 * k / 3 / (3 * N))


def test_autocorrelation_is_exp_minus_lag_over_T_L():
    k, T_L, dt = 0.01, 4e-3, 1e-3
    u = run_process(k, T_L, dt, 13)
    for lag in (1, 4, 12):
        rho = np.mean(u[lag] * u[0]) / np.mean(u[0] * u[0])
        assert rho == pytest.approx(math.exp(-lag * dt / T_L), abs=0.03)


def test_tchen_grain_velocity_variance():
    # a grain with linear drag dv/dt = (u' - v) / tau_p in stationary OU turbulence (time scale T_L)
    # has <v^2> = <u'^2> T_L / (T_L + tau_p) (Tchen 1947; Hinze 1975, ch. 5): the fraction of the
    # fluctuation a sand grain of the sheet flow (tau_p ~ T_L) actually feels
    k, T_L, tau_p, dt = 0.02, 6e-3, 1.2e-2, 1e-4
    zeta = noise(5, 0, 0, N, stream=1)
    rng = np.random.default_rng(1)
    v = rng.standard_normal((N, 3)) * math.sqrt(2 * k / 3 * T_L / (T_L + tau_p))  # stationary start
    kk, TL = np.full(N, k), np.full(N, T_L)
    a = math.exp(-dt / tau_p)
    for n in range(1000):  # 0.1 s = 8 tau_p
        u = advance_fluctuation(zeta, kk, TL, dt, noise(5, 0, n, N))
        v = a * v + (1 - a) * u  # the drag integrated exactly over dt with u' held
    expected = 2 * k / 3 * T_L / (T_L + tau_p)
    # the held u' adds an O(dt / T_L) bias (1.7 %); the estimate's own scatter is 1 %
    assert np.allclose(v.var(axis=0), expected, rtol=0.06)


def test_no_turbulence_no_fluctuation_and_infinite_time_scale():
    T_L = lagrangian_time_scale(np.zeros(4), np.zeros(4), 0.15)
    assert np.all(np.isinf(T_L))
    zeta = np.ones((4, 3))
    u = advance_fluctuation(zeta, np.zeros(4), T_L, 1e-3, np.full((4, 3), 7.0))
    assert np.all(u == 0.0) and np.all(zeta == 1.0)


def test_local_equilibrium_of_the_log_layer():
    # mixing length kappa y in the log layer: nu_t = kappa y u*, S = u*/(kappa y): k = u*^2/sqrt(C_mu)
    # (3.33 u*^2, Townsend's k/u*^2), epsilon = u*^3/(kappa y)
    u_star, kappa, y = 0.05, 0.41, np.array([1e-3, 5e-3, 2e-2])
    k, eps = local_equilibrium_turbulence(kappa * y * u_star, u_star / (kappa * y))
    assert np.allclose(k, u_star**2 / math.sqrt(C_MU), rtol=1e-14)
    assert np.allclose(eps, u_star**3 / (kappa * y), rtol=1e-14)
    # and T_L = C_T k / epsilon = C_T kappa y / (sqrt(C_mu) u*)
    assert np.allclose(lagrangian_time_scale(k, eps, 0.15), 0.15 * kappa * y / (0.3 * u_star), rtol=1e-14)


def test_noise_is_reproducible_and_independent_per_step_and_rank():
    a, b = noise(1, 0, 10, 5), noise(1, 0, 10, 5)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, noise(1, 0, 11, 5))
    assert not np.array_equal(a, noise(1, 1, 10, 5))
    assert not np.array_equal(a, noise(2, 0, 10, 5))


@pytest.mark.parametrize("kwargs, name", [(dict(time_scale=0.0), "time_scale"),
                                          (dict(time_scale=math.inf), "time_scale"),
                                          (dict(seed=-1), "seed"), (dict(seed=1.5), "seed")])
def test_bad_parameters_name_the_field(kwargs, name):
    with pytest.raises(ValueError, match=rf"TurbulentDispersion\.{name} = "):
        TurbulentDispersion(**kwargs)
