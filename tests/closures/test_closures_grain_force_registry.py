"""The grain-force registry (fesed.closures.grain_forces), used from outside the package: a force registered
by the user is computed by fluid_forces and changes the total force on the grains by exactly its value;
the built-ins are records of the same registry."""
from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from fesed.closures import (GRAIN_FORCES, FluidForceConfig, GrainForce, fluid_forces, register_grain_force,
                            total_force, unregister_grain_force)
from fesed.closures.forces import lift_kernel

RHO_F, MU_F = 1000.0, 1.0e-3


def inputs(n=40, seed=1):
    rng = np.random.default_rng(seed)
    return dict(d=rng.uniform(2e-4, 5e-4, n), U_s=rng.normal(0, 0.05, (n, 3)), U_f=rng.normal(0, 0.05, (n, 3)),
                eps_f=rng.uniform(0.4, 1.0, n), grad_p=rng.normal(0, 100.0, (n, 3)),
                vorticity=rng.normal(0, 10.0, (n, 3)), rho_f=RHO_F, mu_f=MU_F)


def push(grains, c, out):
    """A constant force c [N] on every grain (NumPy)."""
    out[:] = c[:3]


@numba.njit(cache=True)
def _extra_stokes_kernel(factor, d, U_s, U_f, mu_f, out):
    for i in range(d.shape[0]):
        k = factor * 3.0 * math.pi * mu_f * d[i]
        for a in range(3):
            out[i, a] = k * (U_f[i, a] - U_s[i, a])


def extra_stokes(grains, c, out):
    """c[0] times the Stokes drag, by a Numba kernel over the per-grain arrays."""
    _extra_stokes_kernel(c[0], grains["d"], grains["U_s"], grains["U_f"], grains["mu_f"], out)


@pytest.fixture
def registered():
    forces = [GrainForce("test-push", push, (("f_x", 1e-9), ("f_y", 0.0), ("f_z", 0.0))),
              GrainForce("test-extra-stokes", extra_stokes, (("factor", 1.0),), ("d", "U_s", "U_f"))]
    for f in forces:
        register_grain_force(f)
    yield forces
    for f in forces:
        unregister_grain_force(f.name)


def test_a_registered_force_adds_exactly_its_value_to_the_total(registered):
    inp = inputs()
    base = FluidForceConfig()
    cfg = FluidForceConfig(grain_forces=("test-push", "test-extra-stokes"),
                           grain_force_params={"test-push": {"f_x": 2e-9, "f_z": -1e-9},
                                               "test-extra-stokes": {"factor": 0.5}})
    assert cfg.enabled == ("drag", "lift", "pressure", "buoyancy", "test-push", "test-extra-stokes")
    without, with_ = fluid_forces(base, **inp), fluid_forces(cfg, **inp)
    for k in without:  # the built-ins are unchanged
        assert np.array_equal(with_[k], without[k])
    np.testing.assert_array_equal(with_["test-push"], np.tile([2e-9, 0.0, -1e-9], (40, 1)))
    stokes = 0.5 * 3 * np.pi * MU_F * inp["d"][:, None] * (inp["U_f"] - inp["U_s"])
    np.testing.assert_allclose(with_["test-extra-stokes"], stokes, rtol=1e-14)
    extra = total_force(with_) - total_force(without)
    np.testing.assert_allclose(extra, stokes + [2e-9, 0.0, -1e-9], rtol=1e-12, atol=1e-24)
    # a record given directly, without registering it, works the same
    direct = FluidForceConfig(grain_forces=(registered[0],))
    np.testing.assert_array_equal(fluid_forces(direct, **inp)["test-push"], np.tile([1e-9, 0, 0], (40, 1)))


def test_the_builtin_forces_are_registry_records():
    assert set(GRAIN_FORCES) >= {"lift", "pressure", "buoyancy", "added_mass", "lubrication"}
    inp = inputs()
    cfg = FluidForceConfig(lift_coefficient=2.0)
    lift = GRAIN_FORCES["lift"]
    assert lift.param_names == ("lift_coefficient",) and "vorticity" in lift.needs
    np.testing.assert_array_equal(cfg.grain_force_constants(lift), [2.0])
    expected = np.empty((40, 3))
    lift_kernel(2.0, inp["d"], inp["U_s"], inp["U_f"], inp["vorticity"], RHO_F, MU_F, expected)
    assert np.array_equal(fluid_forces(cfg, **inp)["lift"], expected)
    assert cfg.needs("vorticity") and not FluidForceConfig(lift=False).needs("vorticity")
    np.testing.assert_array_equal(FluidForceConfig(gravity=(0, 0, -9.8)).grain_force_constants(
        GRAIN_FORCES["buoyancy"]), [0.0, 0.0, -9.8])


def test_registry_errors(registered):
    with pytest.raises(ValueError, match="unknown grain force 'nope'"):
        FluidForceConfig(grain_forces=("nope",))
    with pytest.raises(ValueError, match="built in"):
        register_grain_force(GrainForce("lift", push))
    with pytest.raises(ValueError, match="already registered"):
        register_grain_force(GrainForce("test-push", push))
    with pytest.raises(ValueError, match="FluidForceConfig.grain_forces"):
        FluidForceConfig(grain_forces=("test-push", "test-push"))
    with pytest.raises(ValueError, match="has no constant 'f_w'"):
        FluidForceConfig(grain_forces=("test-push",), grain_force_params={"test-push": {"f_w": 1.0}})
    with pytest.raises(ValueError, match="grain_force_params"):
        FluidForceConfig(grain_force_params={"test-push": {"f_x": 1.0}})  # not among grain_forces
    with pytest.raises(ValueError, match="needs"):
        GrainForce("bad", push, needs=("pressure_field",))
    with pytest.raises(ValueError, match="U_f is required"):  # an input the force needs, missing
        fluid_forces(FluidForceConfig(drag=None, lift=False, pressure_gradient=False,
                                      grain_forces=("test-extra-stokes",)),
                     d=3e-4, U_s=np.zeros((4, 3)), rho_f=RHO_F, mu_f=MU_F)
