"""Turbulent dispersion in the coupling loop: u' of fesed.closures.dispersion enters each grain's drag with
the column closure's k at the grain, does nothing where the closure has no turbulence, and restarts bit
for bit."""
import numpy as np
import pytest

from fesed.closures import FluidForceConfig
from fesed.closures.dispersion import TurbulentDispersion
from fesed.column import ColumnConfig
from fesed.coupling.build import BedConfig, column_simulation
from fesed.coupling.loop import CouplingConfig
from fesed.dem import lattice_positions

H, D = 0.02, 2.0e-4


def suspension(closure: str, dispersion: bool) -> "CoupledSimulation":
    """64 neutrally buoyant grains (rho_s = rho_f) spread through a column driven by a constant pressure
    gradient (u* = 0.02 m/s), started on the wall law."""
    column = ColumnConfig(H=H, n_cells=40, grading=1.5, period=None, dpdx=-20.0, dt=1e-4, closure=closure,
                          start="wall-law" if closure != "laminar" else "rest", lm_max=None)
    x = lattice_positions((4, 4, 4), spacing=3e-3, origin=(1.5e-3, 5e-3, 1.5e-3))
    bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(0.012, H, 0.012), radius=0.5 * D, density=1000.0, dt=2.5e-6)
    coupling = CouplingConfig(forces=FluidForceConfig(drag="syamlal-obrien", lift=False), threads=1,
                              dispersion=TurbulentDispersion(seed=4) if dispersion else None)
    return column_simulation(column, bed, coupling)


def test_drag_sees_the_mean_flow_plus_the_fluctuation_of_the_local_k():
    sim = suspension("mixing-length", True)
    sim.run(steps=20)
    x0, v0 = sim.dem.x.copy(), sim.dem.v.copy()
    sim.step()
    loc = sim.fluid.locator.locate(x0)
    k, eps = sim.fluid.turbulence_at_particles(loc)
    assert np.all(k > 0) and np.all(eps > 0)
    u_prime = np.sqrt(2 * k / 3)[:, None] * sim._zeta
    U = sim.fluid.at_particles(loc)["U_f"]
    K = sim.forces["drag_coefficient"]
    expected = K[:, None] * (U + u_prime - v0)
    assert np.allclose(sim.forces["drag"], expected, rtol=1e-12, atol=1e-14 * np.abs(expected).max())
    # the fluctuation is of the size the closure says: |u'| ~ sqrt(2k/3), not a round-off
    ratio = np.sqrt(np.mean(u_prime**2, axis=0)) / np.sqrt(np.mean(2 * k / 3))
    assert np.all((ratio > 0.6) & (ratio < 1.4))  # 64 grains: a 9 % standard error per component


def test_laminar_column_has_no_fluctuation():
    # the closure has no turbulence: the grains must move exactly as without the dispersion
    runs = [suspension("laminar", on) for on in (False, True)]
    for sim in runs:
        sim.run(steps=10)
    assert np.array_equal(runs[0].dem.x, runs[1].dem.x)
    assert np.array_equal(runs[0].forces["drag"], runs[1].forces["drag"])


def test_dispersion_restarts_bit_for_bit():
    whole = suspension("mixing-length", True)
    whole.run(steps=16)
    first = suspension("mixing-length", True)
    first.run(steps=8)
    state = first.get_state()
    assert state["dispersion_zeta"] is not None
    second = suspension("mixing-length", True)
    second.set_state(state)
    second.run(steps=8)
    assert np.array_equal(whole.dem.x, second.dem.x)
    assert np.array_equal(whole.dem.v, second.dem.v)
    # and the fluctuations moved the grains: an undispersed run ends elsewhere
    plain = suspension("mixing-length", False)
    plain.run(steps=16)
    assert np.max(np.abs(plain.dem.v - whole.dem.v)) > 1e-3


def test_a_fluid_without_turbulence_is_refused():
    from fesed.coupling.loop import CoupledSimulation

    from fesed.coupling.protocol import TURBULENCE

    class WithoutTurbulence:  # the column, not declaring its turbulence (as the LES channel)
        def __init__(self, fluid):
            self._fluid = fluid
            self.capabilities = fluid.capabilities - {TURBULENCE}

        def __getattr__(self, name):
            return getattr(self._fluid, name)

    sim = suspension("laminar", False)
    with pytest.raises(ValueError, match="gives no turbulence at the grains"):
        CoupledSimulation(WithoutTurbulence(sim.fluid), sim.dem, CouplingConfig(dispersion=TurbulentDispersion()))
