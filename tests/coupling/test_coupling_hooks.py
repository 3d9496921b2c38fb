"""The user's parts of a coupling step: hooks (after the fluid step, before the DEM sub-steps) and the user's
external force, which adds to the fluid forces instead of being overwritten by them.

Twenty-seven grains 2 mm apart (no contacts) thrown along x through still water in a 1DV column, without
gravity, so that between coupling steps the grains feel only the frozen fluid force plus whatever the user
adds: over a coupling interval the grains' momentum changes by exactly dt_f times the summed force
(n DEM sub-steps of dt_dem = dt_f / n each), to round-off.
"""
from __future__ import annotations

import numpy as np
import pytest

from fesed.closures import FluidForceConfig, total_force
from fesed.column import ColumnConfig
from fesed.coupling.build import BedConfig, column_simulation
from fesed.coupling.loop import CouplingConfig
from fesed.dem import lattice_positions

D, H, W = 0.27e-3, 0.02, 6.0e-3
ZERO_G = (0.0, 0.0, 0.0)


def grains_in_still_water():
    x = lattice_positions((3, 3, 3), spacing=2e-3, origin=(1e-3, 8e-3, 1e-3), jitter=1e-4, seed=2)
    v = np.tile([0.02, 0.0, 0.0], (len(x), 1))
    bed = BedConfig(x=x, v=v, lo=(0.0, 0.0, 0.0), hi=(W, H, W), radius=0.5 * D, gravity=ZERO_G)
    column = ColumnConfig(H=H, n_cells=40, grading=0.0, period=None, dpdx=0.0, dt=2e-4, closure="laminar")
    forces = FluidForceConfig(drag="syamlal-obrien", lift=False, gravity=ZERO_G)
    return column_simulation(column, bed, CouplingConfig(forces=forces, threads=1))


def test_hooks_run_in_order_and_record_a_quantity_that_obeys_newtons_second_law():
    sim = grains_in_still_water()
    order, fluid_momentum, impulse, p_before = [], [], [], []

    def after_fluid(s):
        order.append(("after_fluid", s.steps))
        fluid_momentum.append(s.fluid.momentum().copy())

    def before_dem(s):
        order.append(("before_dem", s.steps))
        impulse.append(s.fluid.dt * s.grain_force().sum(axis=0))   # what the DEM is about to receive
        p_before.append(s.particle_momentum())

    assert sim.add_hook("after_fluid", after_fluid) is after_fluid
    sim.add_hook("before_dem", before_dem)
    sim.run(steps=6)
    assert order == [(w, k) for k in range(6) for w in ("after_fluid", "before_dem")]
    # the fluid is not touched after its step: the recorded momentum is the step's final one
    assert np.array_equal(fluid_momentum[-1], sim.fluid.momentum())
    # Newton: the grains' momentum over the DEM sub-steps of step k changed by the recorded impulse
    p_after = p_before[1:] + [sim.particle_momentum()]
    dp = np.array(p_after) - np.array(p_before)
    scale = np.abs(impulse).max()
    assert scale > 0
    np.testing.assert_allclose(dp, np.array(impulse), rtol=0, atol=1e-12 * scale)
    # the drag slows the grains and drags the fluid along, one step late (the staggered exchange: the
    # first fluid step sees no grain force yet)
    assert np.all(np.array(impulse)[:, 0] < 0)
    assert fluid_momentum[0][0] == 0.0 and fluid_momentum[-1][0] > fluid_momentum[1][0] > 0


def test_a_before_dem_hook_that_adds_a_force_changes_the_run_by_its_impulse():
    push = np.array([3e-9, -1e-9, 2e-9])  # [N] per grain

    def add_push(s):
        if s.steps == 2:  # only in the third step
            s.forces["push"] = np.tile(push, (s.dem.n, 1))

    ref, sim = grains_in_still_water(), grains_in_still_water()
    sim.add_hook("before_dem", add_push)
    for k in range(3):
        ref.step(), sim.step()
        if k < 2:
            assert np.array_equal(sim.dem.v, ref.dem.v)
    n = sim.dem.n
    extra = sim.particle_momentum() - ref.particle_momentum()
    np.testing.assert_allclose(extra, n * sim.substeps * sim.dem.dt * push, rtol=1e-9)
    assert "push" not in sim.feedback  # a hook's force acts on the grains only
    sim.remove_hook("before_dem", add_push)
    with pytest.raises(ValueError, match="when = 'after_dem'"):
        sim.add_hook("after_dem", add_push)


def test_a_user_force_adds_to_the_fluid_force_and_gives_n_dt_f_over_a_coupling_interval():
    f = np.array([2e-9, 1e-9, -4e-9])  # [N] on every grain
    ref, sim = grains_in_still_water(), grains_in_still_water()
    sim.set_user_force(f)
    ref.step(), sim.step()
    # the DEM's external force is the fluid's plus the user's (it used to be overwritten by the fluid's)
    np.testing.assert_array_equal(sim.dem.f_ext, total_force(sim.forces) + f)
    n = sim.dem.n
    extra = sim.particle_momentum() - ref.particle_momentum()
    np.testing.assert_allclose(extra, n * sim.substeps * sim.dem.dt * f, rtol=1e-9)
    assert sim.substeps * sim.dem.dt == pytest.approx(sim.fluid.dt, rel=1e-12)
    for _ in range(3):  # it stays: every step's f_ext is the step's fluid force plus the user's
        sim.step()
        np.testing.assert_allclose(sim.dem.f_ext - total_force(sim.forces), np.tile(f, (n, 1)), rtol=0,
                                   atol=1e-15 * np.abs(sim.dem.f_ext).max())
    # and it is part of the checkpoint
    again = grains_in_still_water()
    again.set_state(sim.get_state())
    assert np.array_equal(again.user_force, sim.user_force)
    with pytest.raises(ValueError, match="set_user_force"):
        sim.set_user_force(np.zeros((n + 1, 3)))
    sim.set_user_force(None)
    sim.step()
    assert np.array_equal(sim.dem.f_ext, total_force(sim.forces))


def test_a_registered_grain_force_acts_on_the_grains_and_is_fed_back_to_the_fluid():
    from fesed.closures import GrainForce, register_grain_force, unregister_grain_force

    def constant(grains, c, out):
        out[:] = c[:3]

    f = np.array([4e-9, 0.0, 0.0])
    register_grain_force(GrainForce("test-coupled-push", constant, (("f_x", f[0]), ("f_y", 0.0), ("f_z", 0.0))))
    try:
        ref, sim = grains_in_still_water(), grains_in_still_water()
        forces = FluidForceConfig(drag="syamlal-obrien", lift=False, gravity=ZERO_G,
                                  grain_forces=("test-coupled-push",))
        sim = column_simulation(sim.fluid.solver.config, BedConfig(
            x=ref.dem.x.copy(), v=ref.dem.v.copy(), lo=(0.0, 0.0, 0.0), hi=(W, H, W), radius=0.5 * D,
            gravity=ZERO_G), CouplingConfig(forces=forces, threads=1))
        assert "test-coupled-push" in sim.feedback  # model A feeds back every force but pressure, buoyancy
        ref.step(), sim.step()
        n = sim.dem.n
        np.testing.assert_allclose(sim.particle_momentum() - ref.particle_momentum(),
                                   n * sim.fluid.dt * f, rtol=1e-9)
        # the next step deposits minus it into the fluid: A int F_fp dy = -sum of the feedback forces, x
        fb = sim.feedback_force().sum(axis=0)
        np.testing.assert_allclose(fb - ref.feedback_force().sum(axis=0), n * f, rtol=1e-9)
        sim.step()
        assert sim.averager.integral(sim.fields.force)[0] == pytest.approx(fb[0], rel=1e-12)
    finally:
        unregister_grain_force("test-coupled-push")
