"""Smoke test of the coupling with the 2D VANS channel (pressure model B, periodic in x): 54 grains settling
in a closed channel. The momentum exchange is exact (the fluid's F_fp integrates to minus the feedback
forces, which in model B include the pressure-gradient force), eps_s integrates to the grain volume."""
from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem

from fesed.closures import FluidForceConfig
from fesed.coupling.build import BedConfig, channel_simulation
from fesed.coupling.loop import CouplingConfig
from fesed.dem import lattice_positions
from fesed.fluid import ChannelConfig, FluidConfig

L, H, DEPTH, D = 4e-3, 8e-3, 2e-3, 0.27e-3


def test_coupled_channel_exchanges_momentum_exactly():
    ch = ChannelConfig(length=L, height=H, depth=None, nx=8, ny=16, cell="quadrilateral", forcing=None,
                       start="rest", fluid=FluidConfig(dt=2e-4))
    x = lattice_positions((6, 3, 3), spacing=0.6e-3, origin=(0.3e-3, 4e-3, 0.3e-3), jitter=2e-5, seed=1)
    bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(L, H, DEPTH), radius=0.5 * D)
    sim = channel_simulation(ch, bed, CouplingConfig(forces=FluidForceConfig(lift=True), threads=1))
    assert sim.fluid.pressure_model == "B" and set(sim.feedback) == {"drag", "lift", "pressure"}
    s = sim.fluid.solver
    forms = [fem.form(s.force[i] * ufl.dx) for i in range(2)]
    volume = sim.dem.n * np.pi / 6 * D**3
    for _ in range(15):
        fb = sim.feedback_force().sum(axis=0)
        sim.step()
        F = np.array([fem.assemble_scalar(f) for f in forms]) * s.config.rho * DEPTH
        np.testing.assert_allclose(F, -fb[:2], rtol=1e-12, atol=1e-12 * np.abs(fb).max())
        assert sim.averager.integral(sim.fields.eps_s)[0] == pytest.approx(volume, rel=1e-12)
    assert np.abs(fb).max() > 0 and sim.n_outside == 0
    assert np.all(sim.dem.v[:, 1] < 0) and np.all(np.isfinite(s.u.x.array))
    assert np.abs(sim.forces["lift"]).max() > 0
