"""The 1DV mode: averaging on the column's vertical interval mesh is the horizontal average of the 3D
averaging (same code path, A_t = horizontal area), and a uniform bed layer smooths into its analytic
profile with the bed reflecting the kernel."""
from __future__ import annotations

from math import erf

from mpi4py import MPI

import numpy as np
import pytest

import dolfinx.mesh as dmesh
from dolfinx import fem

from fesed.coupling.averaging import Averager, AveragingParams, constraint_for_domain, transfer
from fesed.column.mesh import graded_interval
from fesed.fluid.mesh import tag_box_boundaries
from fesed.coupling.locate import make_locator

H, LX, LZ = 0.05, 0.03, 0.02      # column height, horizontal extent [m]
D = 1e-3                            # grain diameter [m]
PARAMS = AveragingParams(bandwidth=6 * D, steps=6)


def column(n_cells=30, grading=2.0):
    """(1DV averager, node heights) on the column's own graded interval mesh."""
    msh, _ = graded_interval(MPI.COMM_SELF, H, n_cells, grading)
    V = fem.FunctionSpace(msh, ("Lagrange", 1))
    avg = Averager(V, make_locator(msh), PARAMS, transverse_measure=LX * LZ,
                   petsc_options={"ksp_rtol": 1e-13})
    return avg, np.sort(msh.geometry.x[:, 0])


def bed_layer(rng, n, top):
    """n grain centres uniform in x, z; stratified in 0 < y < top (almost no sampling noise)."""
    x = rng.random((n, 3)) * [LX, 1.0, LZ]
    x[:, 1] = (np.arange(n) + rng.random(n)) / n * top
    return x


def test_averaging_column_equals_the_horizontal_average_of_the_box():
    # Q1 on a structured box periodic in x, z: the horizontal sums of the 3D deposit and of the 3D filter
    # are the 1D deposit and the 1D filter (tensor-product lumped mass and stiffness), so the horizontal
    # average of the 3D eps_s equals the 1DV eps_s up to the solver tolerance
    avg1, levels = column()
    msh = dmesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.array([LX, H, LZ])], [3, len(levels) - 1, 2],
                           dmesh.CellType.hexahedron)
    msh.geometry.x[:, 1] = np.interp(msh.geometry.x[:, 1], np.linspace(0.0, H, len(levels)), levels)
    V = fem.FunctionSpace(msh, ("Lagrange", 1))
    lo, hi = np.zeros(3), np.array([LX, H, LZ])
    mpc = constraint_for_domain(V, tag_box_boundaries(msh, lo, hi, periodic=("x", "z")))
    avg3 = Averager(V, make_locator(msh, periodic="xz"), PARAMS, constraint=mpc,
                    petsc_options={"ksp_rtol": 1e-13})
    rng = np.random.default_rng(23)
    x = rng.random((3000, 3)) * [LX, 0.4 * H, LZ]
    r = D / 2 * (0.8 + 0.4 * rng.random(len(x)))
    e1 = avg1.solid_fraction(x, r).x.array
    e3 = avg3.solid_fraction(x, r).x.array[: avg3.n_owned]
    y3 = V.tabulate_dof_coordinates()[: avg3.n_owned, 1]
    w3 = avg3.dof_weights
    y1 = avg1.V.tabulate_dof_coordinates()[:, 0]
    assert 0.1 < e1.max() < PARAMS.cap
    for j, y in enumerate(levels):
        on = np.abs(y3 - y) < 1e-12 * H
        mean3 = np.sum(w3[on] * e3[on]) / np.sum(w3[on])
        assert mean3 == pytest.approx(e1[np.argmin(np.abs(y1 - y))], rel=1e-8, abs=1e-12), f"level {j}"
    vol = np.sum(4 / 3 * np.pi * r**3)
    assert avg1.integral(avg1.eps_s)[0] == pytest.approx(vol, rel=1e-12)
    assert avg3.integral(avg3.eps_s)[0] == pytest.approx(vol, rel=1e-12)


def test_averaging_column_bed_layer_profile_and_momentum_source():
    # a layer 0 < y < y1 of solid fraction phi0 smooths into phi0/2 [erf((y1 - y)/b) + erf((y1 + y)/b)]:
    # the Gaussian of eq. (A.2) in 1D plus its mirror image in the bed (no flux through it)
    avg, levels = column(n_cells=40)
    y1, phi0, r = 0.015, 0.3, D / 2
    n = int(round(phi0 * LX * LZ * y1 / (4 / 3 * np.pi * r**3)))
    x = bed_layer(np.random.default_rng(29), n, y1)
    eps = avg.solid_fraction(x, r).x.array
    y = avg.V.tabulate_dof_coordinates()[:, 0]
    b = PARAMS.bandwidth
    exact = np.array([0.5 * phi0 * (erf((y1 - s) / b) + erf((y1 + s) / b)) for s in y])
    assert np.max(np.abs(eps - exact)) < 0.01 * phi0
    bed = np.argmin(y)
    assert eps[bed] == pytest.approx(exact[bed], rel=0.01)    # reflected: ~phi0 at the bed, not phi0 / 2
    # the column's F_fp [N/m^3] is a scalar P1 Function: the x component of the source is copied into it
    f = np.random.default_rng(31).standard_normal((n, 3)) * 1e-6
    F_fp = transfer(avg.momentum_source(x, f), fem.Function(avg.V))
    assert np.sum(f[:, 0]) + avg.integral(F_fp)[0] == pytest.approx(0.0, abs=1e-13 * np.abs(f[:, 0]).sum())
