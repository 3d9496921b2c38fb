"""Evaluation at particle centres (fesed.coupling.interpolate): values equal Function.eval and gradients equal the
compiled UFL gradient (fem.Expression) to round-off, for P1/P2 on triangles/tetrahedra/intervals and
Q1/Q2 on quadrilaterals/hexahedra, graded and non-affine meshes; basis and DOF order equal Basix's."""
from __future__ import annotations

from mpi4py import MPI

import basix
import numpy as np
import pytest
import ufl

import dolfinx.mesh as dmesh
from dolfinx import fem

from fesed.coupling.interpolate import (FieldEvaluator, evaluate, gradient_to_particle_frame, vector_to_particle_frame,
                               vorticity)
from fesed.coupling.locate import Location, StructuredLocator, TreeLocator, make_locator
from fesed.coupling.mesh_data import MeshData, SpaceData
from test_coupling_locate import LO, SIZE, graded_mesh, random_points

RTOL = 1e-12
CELLS = ["quadrilateral", "triangle", "hexahedron", "tetrahedron"]
XREF = {  # reference points strictly inside the cells, for the gradient comparison
    "interval": [[0.13], [0.71]],
    "triangle": [[0.2, 0.3], [0.6, 0.1]],
    "quadrilateral": [[0.2, 0.7], [0.9, 0.35]],
    "tetrahedron": [[0.1, 0.2, 0.3], [0.5, 0.15, 0.2]],
    "hexahedron": [[0.2, 0.7, 0.4], [0.85, 0.1, 0.6]],
}


def random_function(V, seed=0):
    u = fem.Function(V)
    u.x.array[:] = np.random.default_rng(seed).standard_normal(u.x.array.shape)
    return u


def gradient_reference(u, msh, cell_name):
    """(points (nc*np, gdim), cells, grad (nc*np, ncomp, gdim)) from a compiled UFL expression."""
    Xr = np.array(XREF[cell_name], dtype=float)
    gdim = msh.geometry.dim
    x = ufl.SpatialCoordinate(msh)
    g = ufl.grad(u)
    ncomp = 1 if len(u.ufl_shape) == 0 else u.ufl_shape[0]
    flat = [x[d] for d in range(gdim)]
    if ncomp == 1:
        flat += [g[d] for d in range(gdim)]
    else:
        flat += [g[k, d] for k in range(ncomp) for d in range(gdim)]
    expr = fem.Expression(ufl.as_vector(flat), Xr)
    md = MeshData.from_mesh(msh)
    cells = np.arange(md.num_cells, dtype=np.int32)
    vals = expr.eval(cells).reshape(len(cells), len(Xr), -1)
    pts = vals[:, :, :gdim].reshape(-1, gdim)
    grads = vals[:, :, gdim:].reshape(-1, ncomp, gdim)
    return pts, np.repeat(cells, len(Xr)), grads, np.tile(Xr, (len(cells), 1))


def particles(pts_mesh):
    x = np.zeros((len(pts_mesh), 3))
    x[:, : pts_mesh.shape[1]] = pts_mesh
    return x


@pytest.mark.parametrize("cell", CELLS + ["interval"])
@pytest.mark.parametrize("degree", [1, 2])
def test_coupling_basis_matches_basix(cell, degree):
    be = basix.create_element(basix.ElementFamily.P, getattr(basix.CellType, cell), degree,
                              basix.LagrangeVariant.gll_warped)
    sd = SpaceData.from_basix(be, 1, np.zeros((1, be.dim), dtype=np.int32), 1)
    assert sd.tensor == (cell in ("quadrilateral", "hexahedron", "interval"))
    # DOF order: basis i is 1 at the element's point i and 0 at the others
    np.testing.assert_allclose(sd.tabulate(be.points)[0], np.eye(be.dim), rtol=0, atol=1e-13)
    X = np.random.default_rng(1).random((30, be.points.shape[1])) * 0.5
    np.testing.assert_allclose(sd.tabulate(X), be.tabulate(1, X)[:, :, :, 0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("cell", CELLS)
@pytest.mark.parametrize("degree", [1, 2])
def test_coupling_values_and_gradients_match_dolfinx(cell, degree):
    msh, _ = graded_mesh(cell, n=(4, 5, 3))
    dim = msh.geometry.dim
    loc = StructuredLocator(msh, periodic="x")
    md = loc.mesh_data
    # a vector field (velocity) and a scalar (eps_f / pressure)
    V = fem.VectorFunctionSpace(msh, ("Lagrange", degree))
    Q = fem.FunctionSpace(msh, ("Lagrange", degree))
    for u in (random_function(V, 1), random_function(Q, 2)):
        ev = FieldEvaluator(u, md)
        x = random_points(np.random.default_rng(4), 3000, dim)
        at = loc.locate(x)
        vals = ev.values(at)
        ref = u.eval(x, at.cells).reshape(len(x), -1)
        scale = np.abs(u.x.array).max()
        assert np.abs(vals - ref).max() <= RTOL * scale
        # gradients at points inside each cell, against the compiled UFL gradient
        pts, cells, gref, _ = gradient_reference(u, msh, cell)
        at = loc.locate(particles(pts))
        np.testing.assert_array_equal(at.cells, cells)
        v2, g = ev.values_and_gradients(at)
        gscale = np.abs(gref).max()
        assert np.abs(g - gref).max() <= RTOL * gscale
        assert np.abs(ev.gradients(at) - g).max() == 0.0
        assert np.abs(v2 - ev.values(at)).max() == 0.0


@pytest.mark.parametrize("cell,family,degree", [("hexahedron", "DG", 0), ("triangle", "Lagrange", 3)])
def test_coupling_other_lagrange_spaces(cell, family, degree):
    """DG (e.g. a cell-wise eps_f) and P3 (edge DOFs: DOLFINx permutes its dofmap, no transformations)."""
    msh, _ = graded_mesh(cell, n=(3, 4, 2))
    loc = make_locator(msh)
    u = random_function(fem.FunctionSpace(msh, (family, degree)), 4)
    x = random_points(np.random.default_rng(2), 1000, msh.geometry.dim)
    at = loc.locate(x)
    ref = u.eval(x, at.cells)
    assert np.abs(FieldEvaluator(u, loc.mesh_data).values(at) - ref).max() <= RTOL * np.abs(u.x.array).max()


@pytest.mark.parametrize("cell", ["hexahedron", "quadrilateral"])
def test_coupling_non_affine_cells(cell):
    """Distorted Q2 cells: Newton pull-back in the tree path, the Jacobian at X in the gradient."""
    msh, _ = graded_mesh(cell, n=(3, 3, 3))
    dim = msh.geometry.dim
    x = msh.geometry.x
    interior = np.all((x[:, :dim] > LO[:dim] + 1e-9) & (x[:, :dim] < LO[:dim] + SIZE[:dim] - 1e-9), axis=1)
    x[interior, :dim] += 0.04 * (np.random.default_rng(9).random((interior.sum(), dim)) - 0.5)
    loc = make_locator(msh)
    assert isinstance(loc, TreeLocator) and not np.all(loc.mesh_data.affine)
    u = random_function(fem.VectorFunctionSpace(msh, ("Lagrange", 2)), 3)
    ev = FieldEvaluator(u, loc.mesh_data)
    xp = random_points(np.random.default_rng(6), 2000, dim)
    at = loc.locate(xp)
    ref = u.eval(xp, at.cells)
    assert np.abs(ev.values(at) - ref).max() <= RTOL * np.abs(u.x.array).max()
    pts, cells, gref, Xr = gradient_reference(u, msh, cell)
    at = loc.locate(particles(pts))
    np.testing.assert_array_equal(at.cells, cells)
    np.testing.assert_allclose(at.X, Xr, rtol=0, atol=1e-12)
    assert np.abs(ev.gradients(at) - gref).max() <= RTOL * np.abs(gref).max()


@pytest.mark.parametrize("degree", [1, 2])
def test_coupling_interval_1dv(degree):
    H = 0.3
    msh = dmesh.create_interval(MPI.COMM_SELF, 25, [0.0, H])
    msh.geometry.x[:, 0] = H * (msh.geometry.x[:, 0] / H) ** 2
    loc = make_locator(msh)
    assert isinstance(loc, StructuredLocator)
    u = random_function(fem.FunctionSpace(msh, ("Lagrange", degree)), 5)
    ev = FieldEvaluator(u, loc.mesh_data)
    rng = np.random.default_rng(8)
    x = rng.standard_normal((2000, 3))
    x[:, 1] = rng.random(2000) * H
    at = loc.locate(x)
    xm = np.zeros_like(x)
    xm[:, 0] = x[:, 1]  # DOLFINx's interval coordinate is x[0]
    assert np.abs(ev.values(at) - u.eval(xm, at.cells)).max() <= RTOL * np.abs(u.x.array).max()
    pts, cells, gref, _ = gradient_reference(u, msh, "interval")
    xp = np.zeros((len(pts), 3))
    xp[:, 1] = pts[:, 0]
    at = loc.locate(xp)
    np.testing.assert_array_equal(at.cells, cells)
    assert np.abs(ev.gradients(at) - gref).max() <= RTOL * np.abs(gref).max()


def test_coupling_sub_function_of_mixed_space():
    """Taylor-Hood (u, p) in one mixed space: w.sub(0), w.sub(1) evaluate like their collapsed copies."""
    msh, _ = graded_mesh("hexahedron", n=(3, 3, 2))
    c = msh.ufl_cell()
    W = fem.FunctionSpace(msh, ufl.MixedElement([ufl.VectorElement("Lagrange", c, 2),
                                                 ufl.FiniteElement("Lagrange", c, 1)]))
    w = random_function(W, 7)
    loc = StructuredLocator(msh)
    x = random_points(np.random.default_rng(1), 1000, 3)
    at = loc.locate(x)
    for i in (0, 1):
        sub = w.sub(i)
        ev = FieldEvaluator(sub, loc.mesh_data)
        assert ev.space.bs_dof == 1
        vals, g = ev.values_and_gradients(at)
        col = sub.collapse()
        ref = col.eval(x, at.cells).reshape(len(x), -1)
        assert np.abs(vals - ref).max() <= RTOL * np.abs(w.x.array).max()
        vc, gc = FieldEvaluator(col, loc.mesh_data).values_and_gradients(at)
        assert np.abs(g - gc).max() <= RTOL * np.abs(gc).max()


def test_coupling_outside_points_filled_and_frames():
    """Lost particles get the fill value; linear fields give exact gradients and vorticity in the particle
    frame, for 3D, 2D and 1DV meshes."""
    a = 2.5
    msh, _ = graded_mesh("hexahedron", n=(3, 4, 2))
    V = fem.VectorFunctionSpace(msh, ("Lagrange", 1))
    u = fem.Function(V)
    u.interpolate(lambda x: np.stack([a * x[1], -0.5 * x[2], 0.25 * x[0]]))  # curl = (0.5, -0.25, -a)
    loc = StructuredLocator(msh, periodic="xz")
    x = random_points(np.random.default_rng(0), 50, 3)
    x[0, 1] = -5.0
    at = loc.locate(x)
    assert at.n_outside == 1 and at.cells[0] == -1
    vals, g = FieldEvaluator(u, loc.mesh_data).values_and_gradients(at)
    assert np.all(np.isnan(vals[0])) and np.all(np.isnan(g[0]))
    assert np.all(FieldEvaluator(u, loc.mesh_data).values(at, fill=0.0)[0] == 0.0)
    G = gradient_to_particle_frame(g[1:], (0, 1, 2), tuple(loc.axes))
    np.testing.assert_allclose(vorticity(G), np.tile([0.5, -0.25, -a], (49, 1)), rtol=0, atol=1e-12)
    U3 = vector_to_particle_frame(vals[1:], (0, 1, 2))
    np.testing.assert_allclose(U3[:, 0], a * x[1:, 1], rtol=1e-12)
    # 2D (x, y): omega_z = dv/dx - du/dy
    m2, _ = graded_mesh("triangle", n=(3, 4, 1))
    u2 = fem.Function(fem.VectorFunctionSpace(m2, ("Lagrange", 1)))
    u2.interpolate(lambda x: np.stack([a * x[1], 3.0 * x[0]]))
    l2 = make_locator(m2)
    _, g2 = FieldEvaluator(u2, l2.mesh_data).values_and_gradients(l2.locate(x[1:]))
    w2 = vorticity(gradient_to_particle_frame(g2, (0, 1), tuple(l2.axes)))
    np.testing.assert_allclose(w2, np.tile([0.0, 0.0, 3.0 - a], (49, 1)), rtol=0, atol=1e-12)
    # 1DV: the scalar streamwise u(y) is the x component; the only derivative is d/dy
    m1 = dmesh.create_interval(MPI.COMM_SELF, 10, [0.0, 1.0])
    u1 = fem.Function(fem.FunctionSpace(m1, ("Lagrange", 2)))
    u1.interpolate(lambda x: a * x[0])
    l1 = make_locator(m1)
    x1 = np.random.default_rng(3).random((20, 3))
    v1, g1 = evaluate(u1, l1.locate(x1), gradient=True)
    np.testing.assert_allclose(vector_to_particle_frame(v1, (0,))[:, 0], a * x1[:, 1], rtol=1e-12)
    w1 = vorticity(gradient_to_particle_frame(g1, (0,), tuple(l1.axes)))
    np.testing.assert_allclose(w1, np.tile([0.0, 0.0, -a], (20, 1)), rtol=0, atol=1e-12)


def test_coupling_location_checks():
    msh, _ = graded_mesh("quadrilateral", n=(2, 2, 1))
    other, _ = graded_mesh("quadrilateral", n=(3, 3, 1))
    u = fem.Function(fem.FunctionSpace(msh, ("Lagrange", 1)))
    loc = make_locator(other)
    at = loc.locate(np.zeros((1, 3)) + LO)
    with pytest.raises(ValueError):
        FieldEvaluator(u).values(at)
    assert isinstance(at, Location) and len(at) == 1
    with pytest.raises(ValueError):
        loc.locate(np.zeros((4, 2)))


@pytest.mark.parametrize("cell", ["hexahedron", "tetrahedron"])
def test_coupling_parallel_and_serial_paths_agree(cell, monkeypatch):
    """Batches above PARALLEL_MIN take the threaded kernels; below, the serial ones: same cells, values."""
    import fesed.coupling.interpolate as fi
    import fesed.coupling.locate as fl

    msh, _ = graded_mesh(cell, n=(4, 5, 3))
    loc = StructuredLocator(msh, periodic="x")
    u = random_function(fem.VectorFunctionSpace(msh, ("Lagrange", 2)), 3)
    ev = FieldEvaluator(u, loc.mesh_data)
    x = random_points(np.random.default_rng(9), 3 * fl.PARALLEL_MIN, 3)
    at_par = loc.locate(x)
    v_par, g_par = ev.values_and_gradients(at_par)
    monkeypatch.setattr(fl, "PARALLEL_MIN", 10**9)
    monkeypatch.setattr(fi, "PARALLEL_MIN", 10**9)
    at_ser = loc.locate(x)
    v_ser, g_ser = ev.values_and_gradients(at_ser)
    np.testing.assert_array_equal(at_par.cells, at_ser.cells)
    np.testing.assert_array_equal(at_par.X, at_ser.X)
    np.testing.assert_array_equal(v_par, v_ser)
    np.testing.assert_array_equal(g_par, g_ser)
