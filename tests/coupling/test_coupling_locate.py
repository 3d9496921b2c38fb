"""Particle location (fesed.coupling.locate): the structured fast path equals DOLFINx's bounding-box-tree path on
graded box meshes (hexahedra, tetrahedra, quadrilaterals, triangles; 2D and 3D; 1DV interval), periodic
wrapping, out-of-domain flagging, fallback for unstructured meshes."""
from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

import dolfinx.mesh as dmesh

from fesed.coupling.locate import (NotStructuredError, StructuredLocator, TreeLocator, make_locator, periodic_mask,
                          pull_back)
from fesed.coupling.mesh_data import MeshData

LO = np.array([-0.3, 0.1, 0.2])
SIZE = np.array([1.2, 0.5, 0.7])


def geometric_edges(lo: float, height: float, n: int, ratio: float) -> np.ndarray:
    """n + 1 layer edges with top layer / bottom layer = ratio."""
    r = ratio ** (1.0 / (n - 1))
    s = np.arange(n + 1) / n
    return lo + height * (r ** (n * s) - 1.0) / (r**n - 1.0)


def graded_mesh(cell: str, n=(5, 6, 4), ratio: float = 8.0, diagonal: str = "right"):
    """Box (3D) or rectangle (2D) LO..LO+SIZE, y graded geometrically toward y = LO[1]; (mesh, y edges)."""
    ct = getattr(dmesh.CellType, cell)
    if cell in ("hexahedron", "tetrahedron"):
        msh = dmesh.create_box(MPI.COMM_SELF, [LO, LO + SIZE], list(n), ct)
    else:
        msh = dmesh.create_rectangle(MPI.COMM_SELF, [LO[:2], (LO + SIZE)[:2]], list(n[:2]), ct,
                                     diagonal=getattr(dmesh.DiagonalType, diagonal))
    ny = n[1]
    edges = geometric_edges(LO[1], SIZE[1], ny, ratio)
    x = msh.geometry.x
    s = np.clip((x[:, 1] - LO[1]) / SIZE[1], 0.0, 1.0)
    # the map s -> y of the uniform lattice s = j / ny onto the graded edges (exact at the nodes)
    x[:, 1] = np.interp(s, np.arange(ny + 1) / ny, edges)
    return msh, edges


def random_points(rng, n, dim, margin=0.0):
    x = rng.random((n, 3)) * (SIZE * (1 + 2 * margin)) + LO - margin * SIZE
    if dim == 2:
        x[:, 2] = rng.standard_normal(n) * 10.0  # ignored by 2D meshes
    return x


CASES = [("hexahedron", "right"), ("tetrahedron", "right"), ("quadrilateral", "right"),
         ("triangle", "right"), ("triangle", "left"), ("triangle", "crossed")]


@pytest.mark.parametrize("cell,diagonal", CASES)
def test_coupling_fast_path_equals_tree(cell, diagonal):
    msh, edges = graded_mesh(cell, diagonal=diagonal)
    dim = msh.geometry.dim
    periodic = "xz" if dim == 3 else "x"
    fast = StructuredLocator(msh, periodic=periodic)
    assert np.allclose(fast.edges[1], edges, rtol=0, atol=1e-14)
    assert fast.cells_per_lattice_cell == {"hexahedron": 1, "quadrilateral": 1, "tetrahedron": 6,
                                           "triangle": 4 if diagonal == "crossed" else 2}[cell]
    assert not fast._uniform[1] and fast._uniform[0]
    tree = TreeLocator(msh, periodic=periodic, mesh_data=fast.mesh_data)
    rng = np.random.default_rng(7)
    x = random_points(rng, 4000, dim)
    a, b = fast.locate(x), tree.locate(x)
    assert a.n_outside == b.n_outside == 0
    np.testing.assert_array_equal(a.cells, b.cells)
    np.testing.assert_allclose(a.X, b.X, rtol=0, atol=1e-12)
    # the reference coordinates are inside the reference cell and map back to the point
    md = fast.mesh_data
    tol = 1e-12
    assert np.all(a.X > -tol) and np.all(a.X < 1 + tol)
    if md.simplex:
        assert np.all(a.X.sum(axis=1) < 1 + tol)
    xm = md.x0[a.cells] + np.einsum("nda,na->nd", np.linalg.inv(md.K[a.cells]), a.X)
    np.testing.assert_allclose(xm, x[:, :dim], rtol=0, atol=1e-14)
    # explicit layer edges give the same answer
    given = StructuredLocator(msh, periodic=periodic, edges={1: edges})
    np.testing.assert_array_equal(given.locate(x).cells, a.cells)


@pytest.mark.parametrize("cell", ["hexahedron", "tetrahedron", "quadrilateral", "triangle"])
def test_coupling_periodic_wrap(cell):
    msh, _ = graded_mesh(cell, n=(4, 5, 3))
    dim = msh.geometry.dim
    periodic = (True, False, True) if dim == 3 else (True, False, False)
    loc = make_locator(msh, periodic=periodic)
    assert isinstance(loc, StructuredLocator)
    tree = TreeLocator(msh, periodic=periodic, mesh_data=loc.mesh_data)
    rng = np.random.default_rng(3)
    x = random_points(rng, 1000, dim)
    ref = loc.locate(x)
    shifted = x.copy()
    k = rng.integers(-3, 4, size=(len(x), 3))
    for a in range(dim):
        if periodic[a]:
            shifted[:, a] += k[:, a] * SIZE[a]
    assert np.count_nonzero(k[:, 0]) > 500
    for locator in (loc, tree):
        got = locator.locate(shifted)
        assert got.n_outside == 0
        np.testing.assert_array_equal(got.cells, ref.cells)
        np.testing.assert_allclose(got.X, ref.X, rtol=0, atol=1e-10)
    # the upper periodic face belongs to the lower one; positions are not modified
    edge = np.array([LO + np.r_[SIZE[0], 0.3 * SIZE[1], 0.4 * SIZE[2]]])
    low = edge.copy()
    low[0, 0] = LO[0]
    np.testing.assert_array_equal(loc.locate(edge).cells, loc.locate(low).cells)
    assert edge[0, 0] == LO[0] + SIZE[0]


@pytest.mark.parametrize("cell", ["hexahedron", "tetrahedron", "quadrilateral", "triangle"])
def test_coupling_out_of_domain_flagged(cell):
    msh, _ = graded_mesh(cell, n=(4, 5, 3))
    dim = msh.geometry.dim
    periodic = "z" if dim == 3 else ""  # x and y are walls here
    fast = StructuredLocator(msh, periodic=periodic)
    tree = TreeLocator(msh, periodic=periodic, mesh_data=fast.mesh_data)
    rng = np.random.default_rng(11)
    x = random_points(rng, 3000, dim, margin=0.2)
    outside = np.zeros(len(x), dtype=bool)
    for a in range(2):
        outside |= (x[:, a] < LO[a]) | (x[:, a] > LO[a] + SIZE[a])
    x[:5] = np.nan  # a lost particle with a NaN position is flagged too
    outside[:5] = True
    assert 500 < outside.sum() < 2500
    for locator in (fast, tree):
        got = locator.locate(x)
        np.testing.assert_array_equal(got.cells < 0, outside)
        assert got.n_outside == outside.sum()
        np.testing.assert_array_equal(got.outside(), np.flatnonzero(outside))
    np.testing.assert_array_equal(fast.locate(x).cells, tree.locate(x).cells)
    # on the walls (within tol) is inside; beyond tol is outside
    hi = LO + SIZE
    wall = np.array([[LO[0], 0.5 * hi[1], LO[2] + 0.1], [hi[0], hi[1], LO[2] + 0.1],
                     [hi[0] + 1e-15, LO[1] - 1e-15, LO[2] + 0.1], [hi[0] + 1e-6, 0.5 * hi[1], LO[2] + 0.1]])
    got = fast.locate(wall)
    assert np.all(got.cells[:3] >= 0) and got.cells[3] == -1


def test_coupling_interval_1dv_located_by_height():
    H, n = 0.4, 40
    msh = dmesh.create_interval(MPI.COMM_SELF, n, [0.0, H])
    xg = msh.geometry.x
    xg[:, 0] = H * (1.0 - np.tanh(2.0 * (1.0 - xg[:, 0] / H)) / np.tanh(2.0))  # the column's grading
    fast = make_locator(msh)
    assert isinstance(fast, StructuredLocator) and tuple(fast.axes) == (1,)
    assert not fast._uniform[0]
    tree = TreeLocator(msh, mesh_data=fast.mesh_data)
    rng = np.random.default_rng(5)
    x = rng.standard_normal((5000, 3)) * 100.0  # x, z anything: horizontally homogeneous
    x[:, 1] = rng.random(5000) * 1.2 * H - 0.1 * H
    a, b = fast.locate(x), tree.locate(x)
    np.testing.assert_array_equal(a.cells, b.cells)
    outside = (x[:, 1] < 0) | (x[:, 1] > H)
    np.testing.assert_array_equal(a.cells < 0, outside)
    ok = ~outside
    np.testing.assert_allclose(a.X[ok], b.X[ok], rtol=0, atol=1e-12)
    cx = fast.mesh_data.cell_x[a.cells[ok], :, 0]
    assert np.all(cx.min(axis=1) <= x[ok, 1]) and np.all(x[ok, 1] <= cx.max(axis=1))


def test_coupling_unstructured_mesh_uses_tree():
    msh, _ = graded_mesh("hexahedron", n=(4, 4, 4))
    x = msh.geometry.x
    interior = np.all((x > LO + 1e-9) & (x < LO + SIZE - 1e-9), axis=1)
    rng = np.random.default_rng(2)
    x[interior] += 0.02 * (rng.random((interior.sum(), 3)) - 0.5)
    with pytest.raises(NotStructuredError):
        StructuredLocator(msh)
    loc = make_locator(msh, periodic="x")
    assert isinstance(loc, TreeLocator)
    md = loc.mesh_data
    assert not np.all(md.affine)
    pts = random_points(rng, 2000, 3)
    got = loc.locate(pts)
    assert got.n_outside == 0
    # Newton pull-back: the reference point maps back onto the particle
    from fesed.coupling.locate import q1_map

    for i in range(0, 2000, 97):
        c = got.cells[i]
        xo, J = np.empty(3), np.empty((3, 3))
        q1_map(md.cell_x[c], md.ref_vertices, got.X[i], xo, J)
        np.testing.assert_allclose(xo, pts[i], rtol=0, atol=1e-14)
    assert pull_back(md, got.cells, pts, np.empty((2000, 3))) == 0


def test_coupling_periodic_mask_forms():
    assert list(periodic_mask("xz")) == [True, False, True]
    assert list(periodic_mask(("y",))) == [False, True, False]
    assert list(periodic_mask((True, False))) == [True, False, False]
    assert not periodic_mask(None).any()


def test_coupling_mesh_data_volumes():
    for cell in ("hexahedron", "tetrahedron", "quadrilateral", "triangle"):
        msh, _ = graded_mesh(cell, n=(3, 4, 2))
        md = MeshData.from_mesh(msh)
        dim = md.gdim
        assert md.volume.sum() == pytest.approx(np.prod(SIZE[:dim]), rel=1e-13)
        assert np.all(md.affine)


def test_coupling_locator_for_domain():
    """The fluid's domain object (mesh, periodic pairs, layer_edges from y = 0): fast path, same cells."""
    from types import SimpleNamespace

    from fesed.coupling.locate import locator_for_domain

    msh, edges = graded_mesh("hexahedron", n=(3, 5, 2))
    pairs = (SimpleNamespace(axis="x"), SimpleNamespace(axis="z"))
    dom = SimpleNamespace(mesh=msh, periodic=pairs, layer_edges=edges - LO[1], lo=LO.copy())
    loc = locator_for_domain(dom)
    assert isinstance(loc, StructuredLocator)
    np.testing.assert_allclose(loc.edges[1], edges, rtol=0, atol=1e-15)
    assert list(loc.periodic) == [True, False, True]
    x = random_points(np.random.default_rng(1), 500, 3)
    x[:, 0] += 5 * SIZE[0]
    np.testing.assert_array_equal(loc.locate(x).cells, TreeLocator(msh, periodic="xz").locate(x).cells)
