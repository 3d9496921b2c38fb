"""Discrete momentum exchange of the coupled 1DV column, to round-off.

Three hundred grains 25 mm above the bed of a 4 cm column (the exponential tails of the implicit averaging
filter, about a factor 10 per mm here, and the fluid's response to the force reach the bed only below
round-off; at 9 mm the bed would take 4e-10 of the exchanged momentum), thrown along x at 5 cm/s in a
fluid driven by dp/dx, under gravity, with drag, lift, pressure-gradient force and buoyancy. Checked at
every step:

1. the averaging: A int F_fp dy (the column's coefficient) = -sum f_feedback,x and A int (particle force
   density) = sum f_feedback in all three components, f_feedback the forces the grains felt in the last
   step and the fluid receives in this one;
2. the grains: Delta sum m v = dt_f sum (f_fluid + m g) exactly (contacts cancel in pairs; sub-cycling
   with the fluid force frozen);
3. total x momentum. A particle-free column run in lockstep carries the same bed friction and the drive
   -A H dp/dx; the coupled fluid gets -A int eps_f dp/dx and the grains -sum V_p dp/dx, which together
   are the same because A int eps_s dy = sum V_p. So (coupled fluid - clear fluid) + grains + momentum in
   transit changes by nothing. Fluid momentum in the BDF sense: m^k = rho A int eps_f u dy changes by
   the impulse in the BDF1 start, and M^k = 3/2 m^k - 1/2 m^(k-1) in the BDF2 steps.
"""
from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem

from fesed.closures import FluidForceConfig
from fesed.column import ColumnConfig, ColumnSolver
from fesed.coupling.build import BedConfig, column_simulation
from fesed.coupling.loop import ColumnFluid, CouplingConfig
from fesed.dem import lattice_positions

D, H, W = 0.27e-3, 0.04, 4.0e-3
DPDX = -20.0  # [Pa/m]


def column_config():
    return ColumnConfig(H=H, n_cells=80, grading=0.0, period=None, dpdx=DPDX, dt=2e-4, closure="laminar")


@pytest.fixture(scope="module")
def run():
    x = lattice_positions((10, 3, 10), spacing=W / 10, origin=(W / 20, 0.025, W / 20), jitter=0.1 * D, seed=4)
    rng = np.random.default_rng(7)
    v = np.column_stack([0.05 + 0.01 * rng.standard_normal(len(x)), 0.01 * rng.standard_normal((len(x), 2))])
    bed = BedConfig(x=x, v=v, lo=(0.0, 0.0, 0.0), hi=(W, H, W), radius=0.5 * D)
    coupling = CouplingConfig(forces=FluidForceConfig(drag="syamlal-obrien", lift=True), threads=1)
    sim = column_simulation(column_config(), bed, coupling)
    clear = ColumnFluid(ColumnSolver(column_config()), sim.fluid.area)
    col = sim.fluid.solver
    fp_integral = fem.form(col.F_fp * ufl.dx)
    g, m = sim.dem.gravity, sim.dem.mass
    rec = {k: [] for k in ("fp", "dens", "fb", "dp", "impulse", "m", "m_clear", "p", "transit")}
    rec["m"].append(0.0), rec["m_clear"].append(0.0), rec["p"].append(sim.particle_momentum())
    rec["transit"].append(np.zeros(3))
    for _ in range(40):
        fb = sim.feedback_force().sum(axis=0)
        p_before = sim.particle_momentum()
        sim.step()
        clear.step()
        rec["fb"].append(fb)
        rec["fp"].append(sim.fluid.area * fem.assemble_scalar(fp_integral))
        rec["dens"].append(sim.averager.integral(sim.fields.force))
        rec["dp"].append(sim.particle_momentum() - p_before)
        rec["impulse"].append(sim.fluid.dt * (sum(f for k, f in sim.forces.items() if f.ndim == 2).sum(axis=0)
                                              + (m[:, None] * g).sum(axis=0)))
        rec["m"].append(sim.fluid.momentum()[0])
        rec["m_clear"].append(clear.momentum()[0])
        rec["p"].append(sim.particle_momentum())
        rec["transit"].append(sim.momentum_in_transit)
    return sim, {k: np.array(v) for k, v in rec.items()}


def test_coupled_force_density_integrates_to_minus_the_particle_forces(run):
    sim, r = run
    scale = np.abs(r["fb"]).max()
    assert scale > 0 and sim.n_outside == 0 and sim.n_capped_steps == 0
    assert np.abs(r["fp"] + r["fb"][:, 0]).max() <= 1e-12 * scale
    assert np.abs(r["dens"] - r["fb"]).max() <= 1e-12 * scale
    assert set(sim.feedback) == {"drag", "lift"}                  # model A: pressure and buoyancy stay out
    assert np.abs(sim.forces["lift"]).max() > 0


def test_coupled_particles_receive_exactly_the_frozen_force_impulse(run):
    _, r = run
    assert np.abs(r["dp"] - r["impulse"]).max() <= 1e-12 * np.abs(r["impulse"]).max()


def test_coupled_total_momentum_changes_only_by_the_external_forces(run):
    sim, r = run
    fluid = r["m"] - r["m_clear"]              # the clear column carries the bed friction and the drive
    bdf = 1.5 * fluid[1:] - 0.5 * fluid[:-1]   # M^k, k >= 1
    particles, transit = r["p"][:, 0], r["transit"][:, 0]
    total_bdf1 = fluid[1] - fluid[0] + particles[1] - particles[0] - (transit[1] - transit[0])
    total = np.diff(bdf) + np.diff(particles[1:]) - np.diff(transit[1:])
    scale = np.abs(particles).max()
    drive = sim.fluid.dt * DPDX * sim.dem.n * np.pi / 6 * D**3   # what the grains get from dp/dx per step
    tol = 1e-12 * scale
    assert abs(drive) > 1e4 * tol and np.abs(np.diff(particles)).max() > 1e-3 * scale   # the test can fail
    assert abs(total_bdf1) <= tol
    assert np.abs(total).max() <= tol, f"{np.abs(total).max() / scale:.2e}"
