"""Sub-cycling: n = dt_fluid / dt_DEM DEM steps per coupling step, the fluid force frozen in dem.f_ext."""
from __future__ import annotations

import numpy as np
import pytest

from fesed.column import ColumnConfig, ColumnSolver
from fesed.coupling.build import settling_grain
from fesed.coupling.loop import ColumnFluid, CoupledSimulation, set_external_force
from fesed.dem import DEM, ContactParams


@pytest.mark.parametrize("fluid_dt,n", [(2e-4, 100), (2e-5, 10)])
def test_coupled_step_runs_n_dem_substeps_with_the_force_frozen(fluid_dt, n):
    sim = settling_grain(fluid_dt=fluid_dt, dem_dt=fluid_dt / n)
    assert sim.substeps == n
    for k in range(1, 6):
        v0 = sim.dem.v[0].copy()
        sim.step()
        f = sum(a for a in sim.forces.values() if a.ndim == 2)[0]   # the step's fluid force, all components
        assert sim.dem.nsteps == k * n
        assert sim.dem.time == pytest.approx(sim.fluid.t, rel=1e-12)
        assert np.array_equal(sim.dem.f_ext[0], f)
        # one frozen force over all n sub-steps (an isolated grain: no contacts)
        expected = v0 + n * sim.dem.dt * (f / sim.dem.mass[0] + sim.dem.gravity)
        np.testing.assert_allclose(sim.dem.v[0], expected, rtol=1e-12, atol=1e-15)
    assert sim.timings["dem"] > 0 and set(sim.timings) == {"locate", "average", "fluid", "evaluate", "forces",
                                                            "dem"}


def test_coupled_fluid_step_must_be_a_multiple_of_the_dem_step():
    solver = ColumnSolver(ColumnConfig(H=0.01, n_cells=8, period=None, dpdx=0.0, dt=2e-4))
    dem = DEM(np.array([[1e-3, 5e-3, 1e-3]]), 1.35e-4, 2650.0, (0, 0, 0), (4e-3, 0.01, 4e-3),
              (True, False, True), contact=ContactParams(kn=20.0, restitution=0.01, friction=0.4),
              dt=2.1e-6, skin=5e-5)
    with pytest.raises(ValueError, match="integer multiple"):
        CoupledSimulation(ColumnFluid(solver, 1.6e-5), dem)


def test_coupled_new_external_force_acts_from_the_first_half_kick():
    # without the correction DEM.run's first half kick would use the previous force
    dem = DEM(np.array([[1e-3, 5e-3, 1e-3]]), 1.35e-4, 2650.0, (0, 0, 0), (4e-3, 0.01, 4e-3),
              (True, False, True), contact=ContactParams(kn=20.0, restitution=0.01, friction=0.4),
              dt=2e-6, skin=5e-5)
    m = dem.mass[0]
    for f in (1e-7, -3e-7, 2e-7):
        v0 = dem.v[0, 0]
        set_external_force(dem, np.array([[f, 0.0, 0.0]]))
        dem.run(10)
        assert dem.v[0, 0] - v0 == pytest.approx(10 * dem.dt * f / m, rel=1e-12)
