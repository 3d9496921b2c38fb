"""Hertz-Mindlin contact of elastic spheres with viscoelastic damping, as LAMMPS pair gran/hertz/history
(and fix wall/gran hertz/history), and the analytic properties of its binary collision.

LAMMPS gran/hertz/history (doc page pair_gran, "Description") multiplies the Hookean law by
a = sqrt(R* delta):

    F_n = a (k_n delta - m_eff gamma_n v_n) n
    F_t = -a (k_t xi + m_eff gamma_t v_t),   |F_t| <= mu |F_n|       (xi: tangential displacement history)

with k_n, k_t in pressure units. With k_n = 4/3 E* and k_t = 8 G* this is Hertz's normal force
(4/3) E* sqrt(R*) delta^(3/2) and Mindlin's no-slip tangential stiffness 8 G* sqrt(R* delta)
(Johnson 1985, Contact Mechanics, ch. 4 and ch. 7), for identical materials of Young's modulus E
and Poisson ratio nu:

    E* = E / (2 (1 - nu^2)),   G* = G / (2 (2 - nu)),   G = E / (2 (1 + nu))
    R* = r_i r_j / (r_i + r_j)   (a flat wall: R* = r_i),   m_eff = m_i m_j / (m_i + m_j)   (wall: m_i)

(LAMMPS doc page pair_gran; Kuwabara & Kono 1987, Jpn. J. Appl. Phys. 26, 1230; Brilliantov et al. 1996,
Phys. Rev. E 53, 5382)

The dashpot a m_eff gamma_n v_n is the viscoelastic sphere of Kuwabara & Kono (1987), whose restitution
falls with the impact speed. fesed fixes gamma_n pair by pair so that a head-on collision at the
reference impact speed v_ref rebounds with the restitution e; in units of the undamped peak overlap
delta_0 = (15 m_eff v^2 / (16 E* sqrt(R*)))^(2/5) and of delta_0 / v the collision is

    X'' = -5/4 X^(3/2) - beta X^(1/2) X',   X(0) = 0, X'(0) = 1,   beta = sqrt(R*) gamma_n delta_0^(3/2) / v

so e depends on beta alone (e = -X' when X returns to 0), and m_eff gamma_n = c_h (m_eff^2 / R*)^(1/5) with
c_h = beta(e) v_ref^(-1/5) (16 E* / 15)^(3/5). The contact time is t_c = T_c(beta) delta_0 / v; undamped
(beta = 0) T_c = 2 int_0^1 (1 - x^(5/2))^(-1/2) dx = (4/5) B(2/5, 1/2) = 2.9432, so
t_c = 2.868 (m_eff^2 / (R* E*^2 v))^(1/5) (Johnson 1985, ch. 11).
"""
from __future__ import annotations

import math
from functools import lru_cache


def effective_modulus(youngs_modulus: float, poisson_ratio: float) -> float:
    """E* [Pa] of two spheres of the same material."""
    return youngs_modulus / (2.0 * (1.0 - poisson_ratio**2))


def effective_shear_modulus(youngs_modulus: float, poisson_ratio: float) -> float:
    """G* [Pa] of two spheres of the same material (Mindlin)."""
    g = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    return g / (2.0 * (2.0 - poisson_ratio))


def peak_overlap(e_star: float, r_eff: float, m_eff: float, v: float) -> float:
    """Largest overlap delta_0 [m] of an undamped head-on collision at normal speed v [m/s]."""
    return (15.0 * m_eff * v * v / (16.0 * e_star * math.sqrt(r_eff))) ** 0.4


#: T_c(0) = (4/5) B(2/5, 1/2): the undamped collision's duration in units of delta_0 / v
UNDAMPED_DURATION = 0.8 * math.gamma(0.4) * math.gamma(0.5) / math.gamma(0.9)


def _collision(beta: float) -> tuple[float, float]:
    """(e, T_c) of the dimensionless collision X'' = -5/4 X^1.5 - beta X^0.5 X' (module docstring)."""
    if beta == 0.0:
        return 1.0, UNDAMPED_DURATION
    import numpy as np
    from scipy.integrate import solve_ivp

    def rhs(_t, y):
        s = math.sqrt(max(y[0], 0.0))
        return (y[1], -1.25 * y[0] * s - beta * s * y[1])

    def separated(_t, y):
        return y[0]

    separated.terminal, separated.direction = True, -1
    # the collision ends well before T = 4 T_c(0) unless the damping is huge; extend until it ends
    t_max = 4.0 * UNDAMPED_DURATION
    while True:
        sol = solve_ivp(rhs, (0.0, t_max), np.array([0.0, 1.0]), method="DOP853", rtol=1e-10, atol=1e-13,
                        events=separated, first_step=1e-6)
        if sol.t_events[0].size:
            return float(-sol.y_events[0][0][1]), float(sol.t_events[0][0])
        t_max *= 4.0
        if t_max > 1e6:
            raise ValueError(f"Hertz collision with damping beta = {beta!r} does not end")


@lru_cache(maxsize=64)
def damping_beta(e: float) -> float:
    """The dimensionless viscoelastic damping beta [-] whose head-on collision rebounds with e, 0 < e <= 1."""
    if not 0.0 < e <= 1.0:
        raise ValueError(f"restitution = {e!r}: allowed range (0, 1]")
    if e == 1.0:
        return 0.0
    from scipy.optimize import brentq

    hi = 0.1
    while _collision(hi)[0] > e:
        hi *= 2.0
        if hi > 1e6:
            raise ValueError(f"restitution = {e!r}: too small for the viscoelastic Hertz dashpot")
    return brentq(lambda b: _collision(b)[0] - e, 0.0 if hi == 0.1 else hi / 2.0, hi, xtol=1e-12, rtol=1e-10)


def damping_prefactor(e: float, e_star: float, impact_speed: float) -> float:
    """c_h [kg^(3/5) m^(-4/5) s^-1], such that m_eff gamma_n = c_h (m_eff^2 / R*)^(1/5) [kg/(m s)] gives the
    restitution e [-] at impact_speed [m/s]; e_star: E* [Pa]."""
    return damping_beta(e) * impact_speed**-0.2 * (16.0 * e_star / 15.0) ** 0.6


def pair_damping(c_h: float, m_eff: float, r_eff: float) -> float:
    """m_eff gamma_n [kg/(m s)] of a pair (the factor of a v_n in the normal dashpot)."""
    return c_h * (m_eff * m_eff / r_eff) ** 0.2


def head_on(e_star: float, r_eff: float, m_eff: float, e: float, impact_speed: float, v: float):
    """(restitution [-], contact time [s]) of a head-on collision at normal speed v [m/s] with the dashpot
    set for e at impact_speed: beta grows as v^(1/5) (beta ~ delta_0^(3/2) / v)."""
    beta = damping_beta(e) * (v / impact_speed) ** 0.2
    e_v, duration = _collision(beta)
    return e_v, duration * peak_overlap(e_star, r_eff, m_eff, v) / v


def contact_time(e_star: float, r_eff: float, m_eff: float, e: float, impact_speed: float) -> float:
    """Duration t_c [s] (touch to zero overlap) of a head-on collision at impact_speed [m/s], damped so
    that it rebounds with e."""
    beta = damping_beta(e)
    duration = _collision(beta)[1]
    return duration * peak_overlap(e_star, r_eff, m_eff, impact_speed) / impact_speed
