"""Smoke test and consistency checks: a liquid-fluidized bed of 320 sand grains in a 1DV column periodic
in x and z. The references below derive from the drag law's own terminal velocity w_t, so they check the
coupling against its law, not the law (independent references: test_coupled_settling_validation.py).

Grains (d = 0.27 mm, rho_s = 2650 kg/m^3, Syamlal-O'Brien drag) on a permeable distributor at y = 0, water
entering at the superficial velocity q = 6 mm/s (about 1/6 of the grains' terminal velocity). They start
on a lattice at the fluid fraction the drag law predicts for q and must stay suspended and stable for
0.1 s (500 coupling steps, 50,000 DEM steps). Checks, averaged over the second half:

- the pressure drop across the bed equals its buoyant weight per unit area within 2% (the bed is carried
  by the fluid, not by the distributor);
- the mean fluid fraction of the bed core (the averaged eps_f field between 1/4 and 3/4 of the bed
  height) is within 0.05 of Richardson & Zaki's (1954) q / w_t = eps_f^n, n = 4.4 Re_t^-0.1
  (Re_t = w_t d / nu = 9.4, n = 3.52: eps_f = 0.607), w_t the drag law's terminal velocity. The tolerance
  covers the gap between Syamlal-O'Brien's own hindered settling and Richardson-Zaki (its eps_f for
  q is 0.644: the law takes Garside & Al-Dibouni's velocity ratio V_r as the slip ratio, while the
  correlation gives the superficial velocity) and the bed's finite height (20 layers; 3 d bandwidth);
  and within 0.025 of the drag law's own value.
"""
from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem
from scipy.optimize import brentq

from fesed.closures import settling_velocity
from fesed.coupling.build import fluidized_bed

D, RHO_S, RHO_F, MU, Q = 0.27e-3, 2650.0, 1000.0, 1.0e-3, 0.006


def drag_law_eps(q):
    return brentq(lambda e: e * settling_velocity("syamlal-obrien", D, RHO_S, rho_f=RHO_F, mu_f=MU,
                                                  eps_f=e) - q, 0.4, 0.99)


@pytest.fixture(scope="module")
def bed():
    eps0 = drag_law_eps(Q)
    spacing = (np.pi / 6 / (1.0 - eps0)) ** (1.0 / 3.0)            # lattice at eps_f = eps0
    sim = fluidized_bed(Q, d=D, rho_s=RHO_S, layers=(4, 20, 4), spacing=spacing)
    fluid = sim.fluid
    dp_form = fem.form(fluid.dpdy * ufl.dx)
    y = fluid.solver.mesh.geometry.x[:, 0]
    rec = {"dp": [], "eps": [], "vmax": []}

    def sample(s):
        if s.t <= 0.05:
            return
        top = s.dem.x[:, 1].max()
        core = (y > 0.25 * top) & (y < 0.75 * top)
        rec["dp"].append(-fem.assemble_scalar(dp_form))
        rec["eps"].append(s.fields.eps_f.x.array[core].mean())
        rec["vmax"].append(np.abs(s.dem.v).max())

    sim.run(until=0.1, callback=sample)
    return sim, eps0, {k: np.array(v) for k, v in rec.items()}


def test_coupled_fluidized_bed_stays_suspended_and_stable(bed):
    sim, eps0, rec = bed
    assert np.all(np.isfinite(sim.dem.x)) and np.all(np.isfinite(sim.dem.v))
    assert sim.n_outside == 0 and sim.n_capped_steps == 0
    assert rec["vmax"].max() < Q                                   # no grain thrown out (w_t = 6 q)
    assert abs(sim.dem.v[:, 1].mean()) < 0.05 * Q                  # the bed neither rises nor falls
    buoyant_weight = sim.dem.n * (RHO_S - RHO_F) * np.pi / 6 * D**3 * 9.81 / sim.fluid.area
    assert rec["dp"].mean() == pytest.approx(buoyant_weight, rel=0.02)


def test_consistency_coupled_fluidized_bed_fraction_near_richardson_zaki(bed):
    _, eps0, rec = bed
    w_t = settling_velocity("syamlal-obrien", D, RHO_S, rho_f=RHO_F, mu_f=MU)
    n = 4.4 * (w_t * D * RHO_F / MU) ** -0.1
    eps_rz = (Q / w_t) ** (1.0 / n)
    eps = rec["eps"].mean()
    assert abs(eps - eps_rz) < 0.05, f"bed eps_f {eps:.3f}, Richardson-Zaki {eps_rz:.3f}"
    assert abs(eps - eps0) < 0.025, f"bed eps_f {eps:.3f}, drag law {eps0:.3f}"
