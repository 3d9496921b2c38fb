"""Consistency checks: a single sand grain settling from rest in still water through the coupled 1DV
column, against its own drag law's prediction (independent references:
test_coupled_settling_validation.py).

The grain (d = 0.27 mm, rho_s = 2650 kg/m^3) is released at 3/4 of a 2 cm column that is 1 cm x 1 cm wide
(its own eps_s stays below 1e-4, so the drag laws see eps_f ~ 1), far from the bed. References:
``fesed.closures.settling_velocity`` of the same drag law (terminal velocity, 1%); for Stokes drag the
analytic relaxation w(t) = w_t (1 - exp(-t / tau)), tau = rho_s d^2 / (18 mu) (a few %: the coupling
freezes the drag for a fluid step, which lags it by about dt_f / (2 tau) = 0.9%, 0.3% of w_t at most);
Ferguson & Church (2004) for natural sand (C1 = 18, C2 = 1), 10%.
"""
from __future__ import annotations

import numpy as np
import pytest

from fesed.closures import settling_velocity
from fesed.coupling.build import settling_grain

D, RHO_S, RHO_F, MU = 0.27e-3, 2650.0, 1000.0, 1.0e-3


def settle(drag: str, t_end: float):
    sim = settling_grain(D, RHO_S, drag=drag)
    w = []
    sim.run(until=t_end, callback=lambda s: w.append(-s.dem.v[0, 1]))
    return sim, np.array(w)


def ferguson_church(d, R=(RHO_S - RHO_F) / RHO_F, nu=MU / RHO_F, g=9.81, c1=18.0, c2=1.0):
    return R * g * d**2 / (c1 * nu + np.sqrt(0.75 * c2 * R * g * d**3))


def test_consistency_coupled_grain_reaches_the_terminal_velocity_of_its_drag_law():
    sim, w = settle("syamlal-obrien", 0.06)
    w_t = settling_velocity("syamlal-obrien", D, RHO_S, rho_f=RHO_F, mu_f=MU)
    assert abs(w[-1] - w[-11]) < 1e-4 * w_t, "not yet terminal"
    assert w[-1] == pytest.approx(w_t, rel=0.01)
    assert w[-1] == pytest.approx(ferguson_church(D), rel=0.10)
    assert sim.dem.x[0, 1] > 0.5 * sim.fluid.solver.config.H       # still far above the bed
    assert set(sim.forces) >= {"drag", "pressure", "buoyancy"}      # components kept apart
    assert sim.forces["buoyancy"][0, 1] == pytest.approx(RHO_F * np.pi / 6 * D**3 * 9.81, rel=1e-12)


def test_consistency_coupled_stokes_grain_follows_the_analytic_relaxation():
    sim, w = settle("stokes", 0.03)
    w_t = settling_velocity("stokes", D, RHO_S, rho_f=RHO_F, mu_f=MU)
    tau = RHO_S * D**2 / (18.0 * MU)
    t = sim.fluid.dt * np.arange(1, len(w) + 1)
    err = np.abs(w - w_t * (1.0 - np.exp(-t / tau))) / w_t
    assert err.max() < 0.02, f"max deviation {err.max():.4f} w_t"
    # the deviation is the frozen-force lag: forward Euler in dt_f, w_k = w_t (1 - (1 - dt_f/tau)^k)
    euler = w_t * (1.0 - (1.0 - sim.fluid.dt / tau) ** np.arange(1, len(w) + 1))
    assert np.abs(w - euler).max() < 2e-3 * w_t
