"""The coupled channel with ``force=`` a UFL expression: F_p + a body force of the user's, the coupling writing
the particles' F_fp / rho_f into the Function F_p (``ChannelFluid(..., particle_force=F_p)``).

Peer check: in pressure model B the driving body force f enters the momentum equation unweighted (e_p = 1,
forms.vans.sources), exactly as the force term, so a run with force = F_p + (a, 0) and one with
force=True and body_force = a must give the same fluid and grains (to the solver tolerance: the two forms
sum the same terms in another order). The grains are told of neither (no mean pressure gradient), so they
see the same fluid. A run without the extra force differs by far more than that tolerance.
"""
from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.closures import FluidForceConfig
from fesed.coupling.build import BedConfig
from fesed.coupling.fluids import ChannelFluid
from fesed.coupling.loop import CoupledSimulation, CouplingConfig
from fesed.dem import lattice_positions
from fesed.fluid import ChannelConfig, FluidConfig
from fesed.fluid.mesh import build_channel
from fesed.fluid.solver import VANSSolver

L, H, DEPTH, D = 4e-3, 8e-3, 2e-3, 0.27e-3
A = 0.05  # the user's body force [m/s^2] along x
CH = ChannelConfig(length=L, height=H, depth=None, nx=8, ny=16, cell="quadrilateral", forcing=None,
                   start="rest", fluid=FluidConfig(dt=2e-4))


def simulation(kind: str) -> CoupledSimulation:
    domain = build_channel(CH)
    if kind == "expression":
        F_p = fem.Function(compat.lagrange_space(domain.mesh, CH.fluid.eps_degree, "vector"), name="F_p")
        solver = VANSSolver(domain, CH.fluid, eps_f=True, particle_flux=True,
                            force=F_p + ufl.as_vector((A, 0.0)))
        fluid = ChannelFluid(solver, depth=DEPTH, particle_force=F_p)
    else:
        solver = VANSSolver(domain, CH.fluid, body_force=(lambda t: A) if kind == "body_force" else None,
                            eps_f=True, particle_flux=True, force=True)
        fluid = ChannelFluid(solver, depth=DEPTH)
    x = lattice_positions((6, 3, 3), spacing=0.6e-3, origin=(0.3e-3, 4e-3, 0.3e-3), jitter=2e-5, seed=1)
    bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(L, H, DEPTH), radius=0.5 * D)
    return CoupledSimulation(fluid, bed.build(), CouplingConfig(forces=FluidForceConfig(lift=False), threads=1))


def test_a_ufl_expression_force_in_the_coupled_channel_equals_the_same_body_force():
    runs = {k: simulation(k) for k in ("expression", "body_force", "none")}
    assert runs["expression"].fluid.pressure_model == "B"
    for sim in runs.values():
        sim.run(steps=10)
    u = {k: s.fluid.solver.u.x.array for k, s in runs.items()}
    scale = np.abs(u["body_force"]).max()
    assert np.abs(u["expression"] - u["body_force"]).max() <= 1e-12 * scale
    assert np.abs(u["expression"] - u["none"]).max() >= 0.1 * scale     # the user's force acts
    v = {k: s.dem.v for k, s in runs.items()}
    assert np.abs(v["expression"] - v["body_force"]).max() <= 1e-12 * np.abs(v["body_force"]).max()
    # the particles' momentum source went into F_p: it integrates to minus the feedback forces
    sim = runs["expression"]
    fb = sim.feedback_force().sum(axis=0)
    sim.step()
    assert sim.averager.integral(sim.fields.force)[:2] == pytest.approx(fb[:2], rel=1e-12)
    F = [fem.assemble_scalar(fem.form(sim.fluid.particle_force[i] * ufl.dx)) for i in range(2)]
    np.testing.assert_allclose(np.array(F) * sim.fluid.rho * DEPTH, -fb[:2], rtol=1e-10)


def test_a_ufl_expression_force_needs_its_particle_function():
    domain = build_channel(CH)
    F_p = fem.Function(compat.lagrange_space(domain.mesh, 1, "vector"))
    solver = VANSSolver(domain, CH.fluid, eps_f=True, particle_flux=True, force=F_p + ufl.as_vector((A, 0.0)))
    with pytest.raises(ValueError, match="give particle_force="):
        ChannelFluid(solver, depth=DEPTH)
    other = fem.Function(F_p.function_space, name="other")
    with pytest.raises(ValueError, match="does not appear"):
        ChannelFluid(solver, depth=DEPTH, particle_force=other)
