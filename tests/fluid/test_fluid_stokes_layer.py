"""Stokes' second problem: the laminar oscillatory boundary layer of eq. (12)-(13) over a no-slip bed with
a free-slip top, against the analytic solution (fesed.fluid.analytic.stokes_layer).

The amplitudes are a tenth of Table 1's (Re_delta = u1 delta / nu ~ 110, laminar; Table 1's Re_delta ~
1300 is turbulent, which is why the paper needs LES); nu and T are Table 1's. The solution is 1D in y, so
the 2D channel has two cells along x.
"""

from mpi4py import MPI

import numpy as np
import pytest
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.fluid import ChannelConfig, FluidConfig, OscillatoryForcing, SchemeConfig
from fesed.fluid.analytic import stokes_layer, stokes_thickness
from fesed.fluid.channel import VANSChannel

T = 5.0
LAMINAR = OscillatoryForcing(u1=0.106, u2=0.022, period=T)


def channel(ny, steps_per_period, *, height=0.02, grading=8.0, cell="quadrilateral", start="stokes",
            convection="none", scheme="ipcs"):
    cfg = ChannelConfig(length=0.01, height=height, depth=None, nx=2, ny=ny, grading=grading, cell=cell,
                        forcing=LAMINAR, start=start,
                        fluid=FluidConfig(dt=T / steps_per_period,
                                          scheme=SchemeConfig(scheme=scheme, convection=convection)))
    return VANSChannel(cfg)


def nodal_error(ch) -> float:
    """max over velocity dofs of |u_x - u_exact| / max |u_inf|; collective."""
    s, cfg = ch.solver, ch.config
    n = s.V.dofmap.index_map.size_local
    y = s.V.tabulate_dof_coordinates()[:n, 1]
    ux = s.u.x.array[: 2 * n].reshape(-1, 2)[:, 0]
    err = np.max(np.abs(ux - stokes_layer(y, s.t, cfg.forcing, cfg.fluid.nu, cfg.height)), initial=0.0)
    return s.comm.allreduce(float(err), op=MPI.MAX) / cfg.forcing.amplitude


def l2_error(ch) -> float:
    """||u - u_exact||_L2 / (|Omega|^(1/2) max |u_inf|), the exact field interpolated in P4; collective."""
    s, cfg, msh = ch.solver, ch.config, ch.domain.mesh
    ue = fem.Function(compat.lagrange_space(msh, 4, "vector"))
    ue.interpolate(lambda x: np.stack([stokes_layer(x[1], s.t, cfg.forcing, cfg.fluid.nu, cfg.height),
                                       np.zeros(x.shape[1])]))
    e2 = compat.assemble_scalar(fem.form(ufl.inner(s.u - ue, s.u - ue) * ufl.dx), msh.comm)
    return np.sqrt(e2 / (cfg.length * cfg.height)) / cfg.forcing.amplitude


def orders(errors):
    return [float(np.log2(a / b)) for a, b in zip(errors[:-1], errors[1:])]


@pytest.mark.parametrize("cell", ["quadrilateral", "triangle"])
def test_default_resolution_error_below_half_percent(cell):
    """Table 1's height (75 mm), 32 layers graded 30:1 toward the bed (bed layer ~ delta / 5), T / 200,
    Newton-linearised convection: the error stays below 0.5 % of the free-stream amplitude over a whole
    period."""
    ch = channel(32, 200, height=0.075, grading=30.0, cell=cell, convection="newton")
    assert ch.domain.layer_edges[1] < 0.25 * stokes_thickness(LAMINAR, 1e-6)
    worst = []
    ch.solver.advance(T, lambda s: worst.append(nodal_error(ch)))
    assert len(worst) == 200
    assert max(worst) < 5e-3, f"max error {max(worst):.2e} of the amplitude"
    assert ch.solver.courant_number() < 0.5


def test_convergence_in_h():
    """P2 in space: ny = 4, 8, 16 (grading 4) at T / 2000 over half a period; L2 order >= 1.8 (about 3)."""
    errors = []
    for ny in (4, 8, 16):
        ch = channel(ny, 2000, height=0.01, grading=4.0)
        ch.solver.advance(T / 2)
        errors.append(l2_error(ch))
    assert min(orders(errors)) >= 1.8, f"errors {errors}, orders {orders(errors)}"
    assert errors[-1] < 1e-3


def test_convergence_in_dt():
    """BDF2 in time: T / 25, T / 50, T / 100 on 16 graded layers over half a period; order >= 1.8."""
    errors = []
    for steps in (25, 50, 100):
        ch = channel(16, steps, height=0.02)
        ch.solver.advance(T / 2)
        errors.append(l2_error(ch))
    assert min(orders(errors)) >= 1.8, f"errors {errors}, orders {orders(errors)}"


def test_no_spurious_mean_current():
    """Started from the laminar periodic solution the cycle-mean of the core velocity is ~ 0; started from
    rest the same run carries a mean current ~ u2 (the test would catch a bad start)."""
    means = {}
    for start in ("stokes", "rest"):
        ch = channel(16, 100, start=start)
        ch.advance(T, sample_every=T / 100)
        prof = ch.profiles
        assert prof["ux"].shape == (101, 16) and prof["t"].shape == (101,)
        np.testing.assert_allclose(prof["y"], 0.5 * (ch.domain.layer_edges[1:] + ch.domain.layer_edges[:-1]))
        core = prof["y"] > 0.5 * ch.config.height
        means[start] = float(np.mean(prof["ux"][1:, core]))  # one period of samples, t = dt ... T
    assert abs(means["stokes"]) < 1e-3 * LAMINAR.amplitude, means
    assert means["rest"] > 0.5 * LAMINAR.u2, means
