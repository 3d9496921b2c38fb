"""The channel LES from a stored turbulent state (fesed.fluid.nodal_state): the state file, turbulence
sustained, restart bit for bit, and the SGS filter-width factor.

The fixture ``data/les_channel_16x12x12_keqn.npz`` is the velocity and k_sgs of the Re_tau = 180 half
channel (pi x 1 x pi/2 delta, 16 x 12 x 12 hexahedra, P1-P1 fractional step, kEqn, Courant 0.3) after
20 delta / u_tau from the benchmark's perturbed start; it was written by

    benchmarks/fluid_les_relaminarisation.py --rows fs-keqn   (its row's --save-nodal file)

and its meta records the full command. Units: delta = 1 m, u_tau = 1 m/s, nu = 1 / 178.12 m^2/s."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fesed.fluid import ChannelConfig, FluidConfig, SchemeConfig, SGSConfig, SteadyForcing
from fesed.fluid.channel import VANSChannel
from fesed.fluid.nodal_state import (_tensor_grid, read_nodal_state, start_from_nodal_state,
                                     write_nodal_state)

FIXTURE = Path(__file__).parent / "data" / "les_channel_16x12x12_keqn.npz"


def channel(nx, ny, nz, *, dt=1e-3, sgs="keqn", scheme="fractional-step", grading=20.0, delta_coeff=1.0,
            box=(math.pi, 1.0, math.pi / 2), cell="hexahedron") -> VANSChannel:
    degree = 1 if scheme == "fractional-step" else 2
    fluid = FluidConfig(nu=1.0 / 178.12, rho=1.0, dt=dt, degree=degree,
                        scheme=SchemeConfig(scheme=scheme, petsc_options={  # as the benchmark's runs
                            k: {"ksp_rtol": 1e-6} for k in ("momentum", "correction", "pressure_update", "sgs")}),
                        sgs=SGSConfig(model=sgs, k_init=1e-2, delta_coeff=delta_coeff))
    cfg = ChannelConfig(length=box[0], height=box[1], depth=box[2], nx=nx, ny=ny, nz=nz, grading=grading,
                        cell=cell, fluid=fluid, forcing=SteadyForcing(1.0), start="rest")
    return VANSChannel(cfg)


def plane_k_max(solver) -> tuple[float, float]:
    """max over the y node planes of 0.5 <u_i'u_i'> and of <v'v'> (plain nodal averages over each plane,
    one periodic copy of each node: an estimate independent of the benchmark's exact layer integrals)."""
    V = solver.u.function_space
    n = V.dofmap.index_map.size_local
    x = V.tabulate_dof_coordinates()[:n]
    u = solver.u.x.array[: 3 * n].reshape(n, 3)
    keep = (x[:, 0] < x[:, 0].max() - 1e-9) & (x[:, 2] < x[:, 2].max() - 1e-9)
    x, u = x[keep], u[keep]
    ks, vs = [], []
    for y in np.unique(np.round(x[:, 1], 10)):
        sel = np.abs(x[:, 1] - y) < 1e-9
        var = u[sel].var(axis=0)
        ks.append(0.5 * var.sum())
        vs.append(var[1])
    return float(max(ks)), float(max(vs))


# ----------------------------------------------------------------------------------------- state file
def trilinear(x):
    """A field linear in each coordinate: trilinear interpolation reproduces it exactly on any grid."""
    return np.vstack([1.0 + x[0] + 2.0 * x[1] * x[2], -0.5 * x[1] + x[0] * x[1] * x[2], 3.0 - x[2] * x[0]])


def test_nodal_state_onto_another_grid_exact_for_trilinear_fields(tmp_path):
    a = channel(4, 6, 3, grading=5.0)
    a.solver.initialize(trilinear)
    a.solver.k_sgs.interpolate(lambda x: 0.1 + x[0] * x[1])
    path = tmp_path / "state.npz"
    write_nodal_state(a.solver, path, meta={"note": "test"})
    state = read_nodal_state(path)
    assert state.u.shape == (5, 7, 4, 3) and state.meta["note"] == "test"
    b = channel(7, 5, 6, grading=2.0)   # other node positions in every direction
    start_from_nodal_state(b.solver, state, t0=0.0)
    V = b.solver.u.function_space
    x = V.tabulate_dof_coordinates().T
    got = b.solver.u.x.array.reshape(-1, 3).T
    assert np.max(np.abs(got - trilinear(x))) < 1e-12
    K = b.solver.k_sgs.function_space
    xk = K.tabulate_dof_coordinates().T
    for level in (b.solver.k_sgs, b.solver.k_n, b.solver.k_nm1):
        assert np.max(np.abs(level.x.array - (0.1 + xk[0] * xk[1]))) < 1e-12


def test_nodal_state_refuses_points_that_are_no_tensor_grid():
    rng = np.random.default_rng(0)
    x = rng.random((20, 3))
    with pytest.raises(ValueError, match="tensor grid"):
        _tensor_grid(x, np.ones((20, 1)))


@pytest.mark.parametrize("scheme", ["fractional-step", "ipcs"])
def test_filter_width_coefficient(scheme):
    """Delta = delta_coeff (cell volume)^(1/3): on hexahedra of sides hx, hy, hz exactly that."""
    deltas = {}
    for c in (1.0, 0.5):
        s = channel(4, 3, 2, grading=1.0, scheme=scheme, delta_coeff=c, box=(2.0, 1.5, 1.0)).solver
        deltas[c] = s.delta.x.array.copy()
    h = (2.0 / 4 * 1.5 / 3 * 1.0 / 2) ** (1 / 3)
    assert np.allclose(deltas[1.0], h, rtol=1e-12)
    assert np.allclose(deltas[0.5], 0.5 * h, rtol=1e-12)


# ----------------------------------------------------------------------------------------- turbulence
def fixture_channel():
    state = read_nodal_state(FIXTURE)
    m = state.meta
    ch = channel(*m["grid"], dt=m["dt"], sgs=m["sgs"], grading=m["grading"], box=m["box"])
    start_from_nodal_state(ch.solver, state, t0=0.0)
    return ch, state


def test_fixture_is_small_and_turbulent():
    assert FIXTURE.stat().st_size < 2_000_000
    ch, _ = fixture_channel()
    k, vv = plane_k_max(ch.solver)
    # MKM at Re_tau = 180: k+ peaks at 4.1; a laminar flow (streaks included) has v'v' ~ 0 (stored: k 2.51,
    # v'v' 0.42 by this nodal estimate)
    assert k > 1.0 and vv > 0.1


def test_turbulence_sustained_over_5_delta_over_u_tau():
    """From the stored turbulent state, resolved k stays within a factor 2 of its start for 5 delta/u_tau
    (an LES that relaminarises loses k and v'v' within a few delta / u_tau: the IPCS runs did, see
    benchmarks/results/fluid_les_relaminarisation.json)."""
    ch, _ = fixture_channel()
    s = ch.solver
    k0, _ = plane_k_max(s)
    n = int(math.ceil(5.0 / s.config.dt))
    ks, vvs = [], []
    for i in range(n):
        s.step()
        if (i + 1) % 100 == 0 or i == n - 1:
            k, vv = plane_k_max(s)
            ks.append(k)
            vvs.append(vv)
    assert s.t >= 5.0 - 1e-9
    assert all(np.isfinite(ks))
    assert 0.5 * k0 <= min(ks) and max(ks) <= 2.0 * k0, (k0, min(ks), max(ks))
    # <v'v'> of the relaminarised runs ends at 0.00-0.02 (fluid_les_relaminarisation.json); this run's
    # lowest is 0.13 (k 0.63-1.36 k0), the bound leaves room for round-off-seeded chaos on another machine
    assert min(vvs) > 0.05, min(vvs)


def test_turbulent_state_restarts_bit_for_bit():
    a, _ = fixture_channel()
    for _ in range(4):
        a.solver.step()
    state = a.solver.get_state()
    for _ in range(4):
        a.solver.step()
    b, _ = fixture_channel()
    b.solver.set_state(state)
    for _ in range(4):
        b.solver.step()
    assert b.solver.t == a.solver.t
    assert np.array_equal(a.solver.u.x.array, b.solver.u.x.array)
    assert np.array_equal(a.solver.p.x.array, b.solver.p.x.array)
    assert np.array_equal(a.solver.k_sgs.x.array, b.solver.k_sgs.x.array)
