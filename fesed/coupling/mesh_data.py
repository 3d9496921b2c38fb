"""DOLFINx mesh, dofmap and coefficient data packed into flat NumPy arrays for the Numba coupling kernels.

:class:`MeshData` holds, per local cell, the vertex coordinates of the (degree-1) geometry, the affine
map x = x0 + J X with K = J^-1 (exact for simplices and for parallelepiped quadrilaterals/hexahedra,
flagged per cell), and the reference vertex coordinates of the cell. :class:`SpaceData` holds a
Lagrange space's cell dofs and its reference basis functions as polynomial coefficients, fitted to the
very Basix element DOLFINx uses (``V.element.basix_element``) and verified against its tabulation, so
the Numba kernels use DOLFINx's own DOF layout and ordering.

Everything here is a snapshot taken at construction: rebuild a :class:`MeshData` if the mesh moves,
a :class:`SpaceData` if the function space changes (coefficients are read from the Function at every
evaluation, so changing values need nothing).

MPI: construction makes no collective calls and packs the cells local to the rank (owned and ghost);
the distributed coupling (fesed.coupling.locate, tests/mpi) works on these local cells.

The DOLFINx calls of ``fesed.coupling.locate``, ``fesed.coupling.interpolate`` and this module go through
``fesed.dolfinx_compat`` (the one module to edit when porting).
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import basix
import numpy as np

from fesed import dolfinx_compat as compat

SIMPLICES = ("interval", "triangle", "tetrahedron")
TENSOR_CELLS = ("interval", "quadrilateral", "hexahedron")


def basix_cell(name: str):
    return getattr(basix.CellType, name)


@dataclass
class MeshData:
    """Per-cell geometry of a mesh of degree-1 (affine simplex or multilinear tensor-product) cells.

    Attributes
    ----------
    cell_name, tdim, gdim: cell type, topological and geometric dimension (equal: no manifolds).
    simplex: True for intervals, triangles, tetrahedra (exactly affine cells).
    num_cells, num_owned: local cells (owned + ghost) and owned cells.
    cell_x: (num_cells, nv, gdim) vertex coordinates, in DOLFINx's geometry node order.
    ref_vertices: (nv, tdim) reference coordinates of the vertices (Basix).
    x0: (num_cells, gdim) node 0; K: (num_cells, tdim, gdim) inverse of J = [x_{e_a} - x_0]; for
        simplices and affine tensor cells X = K (x - x0) exactly.
    affine: (num_cells,) uint8, 1 where the cell map is affine (always for simplices).
    volume: (num_cells,) cell measures.
    lo, hi: (gdim,) bounds of the local vertices.
    """

    cell_name: str
    tdim: int
    gdim: int
    simplex: bool
    num_cells: int
    num_owned: int
    cell_x: np.ndarray
    ref_vertices: np.ndarray
    x0: np.ndarray
    K: np.ndarray
    affine: np.ndarray
    volume: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def from_mesh(cls, msh) -> "MeshData":
        name = compat.cell_name(msh)
        x, nodes = msh.geometry.x, compat.geometry_cell_nodes(msh)
        gdim, degree = int(msh.geometry.dim), compat.geometry_degree(msh)
        if degree != 1:
            raise NotImplementedError(f"coordinate element of degree {degree}: only degree-1 geometry")
        tdim = {"interval": 1, "triangle": 2, "quadrilateral": 2, "tetrahedron": 3, "hexahedron": 3}[name]
        if gdim != tdim:
            raise NotImplementedError(f"manifold meshes (gdim {gdim} != tdim {tdim}) are not supported")
        simplex = name in SIMPLICES
        cell_x = np.ascontiguousarray(x[nodes][:, :, :gdim], dtype=np.float64)
        ref = np.asarray(basix.geometry(basix_cell(name)), dtype=np.float64)
        # columns of J: node of reference vertex e_a minus node 0 (simplex: nodes 1..tdim)
        ea = [int(np.argmin(np.abs(ref - np.eye(tdim)[a]).sum(axis=1))) for a in range(tdim)]
        x0 = cell_x[:, 0, :].copy()
        J = np.stack([cell_x[:, e, :] - x0 for e in ea], axis=2)  # (nc, gdim, tdim)
        detJ = np.linalg.det(J)
        if np.any(detJ == 0.0):
            raise ValueError("degenerate cells")
        K = np.ascontiguousarray(np.linalg.inv(J))
        if simplex:
            affine = np.ones(len(cell_x), dtype=np.uint8)
            volume = np.abs(detJ) / math.factorial(tdim)
        else:
            pred = x0[:, None, :] + np.einsum("cda,va->cvd", J, ref)
            size = np.abs(J).max(axis=(1, 2))
            err = np.abs(pred - cell_x).max(axis=(1, 2))
            affine = (err <= 1e-13 * size).astype(np.uint8)
            volume = np.abs(detJ)  # exact for affine cells; quadrature for the others
            if not np.all(affine):
                volume = _tensor_cell_volumes(cell_x, ref)
        lo = cell_x.reshape(-1, gdim).min(axis=0) if len(cell_x) else np.zeros(gdim)
        hi = cell_x.reshape(-1, gdim).max(axis=0) if len(cell_x) else np.zeros(gdim)
        return cls(name, tdim, gdim, simplex, len(cell_x), compat.num_owned_cells(msh), cell_x, ref,
                   x0, K, affine, volume, lo, hi)

    def midpoints(self) -> np.ndarray:
        """(num_cells, gdim) vertex averages."""
        return self.cell_x.mean(axis=1)


def _tensor_cell_volumes(cell_x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Measures of multilinear cells: 3-point Gauss rule per direction (det J of a multilinear map has
    degree <= 2 per direction, so this is exact for valid cells)."""
    tdim = ref.shape[1]
    g, w = np.polynomial.legendre.leggauss(3)
    g, w = 0.5 * (g + 1.0), 0.5 * w
    vol = np.zeros(len(cell_x))
    for idx in itertools.product(range(3), repeat=tdim):
        X = np.array([g[i] for i in idx])
        wt = np.prod([w[i] for i in idx])
        dphi = q1_gradients(ref, X)  # (nv, tdim)
        J = np.einsum("cvd,va->cda", cell_x, dphi)
        vol += wt * np.abs(np.linalg.det(J))
    return vol


def q1_gradients(ref: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Reference gradients (nv, tdim) of the multilinear vertex basis at X (vertices ``ref``)."""
    nv, tdim = ref.shape
    out = np.ones((nv, tdim))
    for v in range(nv):
        for a in range(tdim):
            for b in range(tdim):
                if a == b:
                    out[v, a] *= 1.0 if ref[v, b] > 0.5 else -1.0
                else:
                    out[v, a] *= X[b] if ref[v, b] > 0.5 else 1.0 - X[b]
    return out


@dataclass
class SpaceData:
    """A Lagrange space packed for the Numba evaluation kernels.

    Reference basis of one component, in Basix/DOLFINx DOF order, in one of two forms:

    * tensor (quadrilaterals, hexahedra, intervals): phi_i(X) = prod_a p_{F[i, a]}(X_a) with 1D
      polynomials p_j(t) = sum_m P1d[j, m] t^m;
    * monomial (simplices): phi_i(X) = sum_m C[i, m] prod_a X_a^E[m, a].

    The unused form holds 1-element dummies so the kernels have one signature.

    Coefficients: component k of basis function i of cell c is ``coeffs[bs_dof * dofs[c, q // bs_dof]
    + q % bs_dof]`` with q = ncomp * i + k (DOLFINx's blocked layout; a sub-space of a mixed space has
    bs_dof = 1 and dofs into the parent's array).
    """

    cell_name: str
    degree: int
    ncomp: int
    nbasis: int
    tensor: bool
    F: np.ndarray
    P1d: np.ndarray
    E: np.ndarray
    C: np.ndarray
    dofs: np.ndarray
    bs_dof: int
    fit_error: float

    @classmethod
    def from_space(cls, V) -> "SpaceData":
        be, ncomp, dofs, bs_dof, needs_T, _ = compat.space_layout(V)
        if needs_T:
            raise NotImplementedError("elements needing DOF transformations (Lagrange degree > 2 on some "
                                      "cells) are not supported")
        if be.family != basix.ElementFamily.P or be.value_size != 1:
            raise NotImplementedError(f"only (blocked) scalar Lagrange elements, got {be.family}")
        return cls.from_basix(be, ncomp, dofs, bs_dof)

    @classmethod
    def from_basix(cls, be, ncomp: int, dofs: np.ndarray, bs_dof: int) -> "SpaceData":
        name = be.cell_type.name
        degree = int(be.degree)
        tdim = {"interval": 1, "triangle": 2, "quadrilateral": 2, "tetrahedron": 3, "hexahedron": 3}[name]
        rng = np.random.default_rng(12345)
        test_pts = _random_reference_points(name, tdim, 40, rng)
        dummy_i = np.zeros((1, 1), dtype=np.int64)
        dummy_f = np.zeros((1, 1), dtype=np.float64)
        rep = None
        if name in TENSOR_CELLS:
            rep = _fit_tensor(be, tdim, degree)
        if rep is not None:
            F, P1d = rep
            E, C = dummy_i, dummy_f
            tensor = True
        else:
            E, C = _fit_monomial(be, name, tdim, degree, rng)
            F, P1d = dummy_i, dummy_f
            tensor = False
        sd = cls(name, degree, ncomp, int(be.dim), tensor, F, P1d, E, C,
                 np.ascontiguousarray(dofs, dtype=np.int32), bs_dof, 0.0)
        ref = be.tabulate(1, test_pts)[:, :, :, 0]  # (1 + tdim, npts, nb)
        mine = sd.tabulate(test_pts)
        sd.fit_error = float(np.abs(ref - mine).max())
        if sd.fit_error > 1e-11:
            raise RuntimeError(f"basis fit of {name} P{degree} failed (error {sd.fit_error:.2e})")
        return sd

    def tabulate(self, X: np.ndarray) -> np.ndarray:
        """(1 + tdim, npts, nbasis) values and reference derivatives at X (npts, tdim), NumPy."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        npts, tdim = X.shape
        out = np.zeros((1 + tdim, npts, self.nbasis))
        if self.tensor:
            deg = self.P1d.shape[1] - 1
            pv = np.stack([np.polynomial.polynomial.polyval(X, self.P1d[j]) for j in range(len(self.P1d))])
            dc = [np.polynomial.polynomial.polyder(self.P1d[j]) if deg > 0 else np.zeros(1)
                  for j in range(len(self.P1d))]
            pd = np.stack([np.polynomial.polynomial.polyval(X, dc[j]) for j in range(len(self.P1d))])
            for i in range(self.nbasis):
                f = [pv[self.F[i, a], :, a] for a in range(tdim)]
                out[0, :, i] = np.prod(f, axis=0)
                for b in range(tdim):
                    g = [pd[self.F[i, a], :, a] if a == b else f[a] for a in range(tdim)]
                    out[1 + b, :, i] = np.prod(g, axis=0)
        else:
            mono = np.prod(X[:, None, :] ** self.E[None, :, :], axis=2)
            out[0] = mono @ self.C.T
            for b in range(tdim):
                e = self.E.copy()
                fac = e[:, b].astype(float)
                e[:, b] = np.maximum(e[:, b] - 1, 0)
                dm = fac[None, :] * np.prod(X[:, None, :] ** e[None, :, :], axis=2)
                out[1 + b] = dm @ self.C.T
        return out


def _random_reference_points(name: str, tdim: int, n: int, rng) -> np.ndarray:
    X = rng.random((4 * n, tdim))
    if name in ("triangle", "tetrahedron"):
        X = X[X.sum(axis=1) <= 1.0]
    return np.ascontiguousarray(X[:n])


def _fit_tensor(be, tdim: int, degree: int):
    """(F, P1d) with phi_i = prod_a p_{F[i,a]}(X_a), from the 1D element of the same variant, or None."""
    try:
        e1 = basix.create_element(basix.ElementFamily.P, basix.CellType.interval, degree, be.lagrange_variant)
    except Exception:  # pragma: no cover - variant not available for intervals
        return None
    q = np.asarray(e1.points)[:, 0]
    pts = np.asarray(be.points)
    if pts.shape != (be.dim, tdim):
        return None
    F = np.zeros((be.dim, tdim), dtype=np.int64)
    for i in range(be.dim):
        for a in range(tdim):
            j = np.flatnonzero(np.abs(q - pts[i, a]) < 1e-12)
            if len(j) != 1:
                return None
            F[i, a] = j[0]
    # monomial coefficients of the 1D basis: exact fit at degree + 1 points (Chebyshev-spaced)
    t = 0.5 - 0.5 * np.cos(np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1))
    tab = e1.tabulate(0, t[:, None])[0, :, :, 0]  # (npts, nbasis)
    Vm = t[:, None] ** np.arange(degree + 1)[None, :]
    P1d = np.ascontiguousarray(np.linalg.solve(Vm, tab).T)  # (nbasis, degree + 1)
    return F, P1d


def _fit_monomial(be, name: str, tdim: int, degree: int, rng):
    """(E, C): exponents of the complete polynomial space of the element and the basis coefficients."""
    if name in ("triangle", "tetrahedron"):
        E = [e for e in itertools.product(range(degree + 1), repeat=tdim) if sum(e) <= degree]
    else:
        E = list(itertools.product(range(degree + 1), repeat=tdim))
    E = np.array(sorted(E, key=lambda e: (sum(e), e[::-1])), dtype=np.int64)
    if len(E) != be.dim:
        raise NotImplementedError(f"{name} degree {degree}: {be.dim} dofs, {len(E)} monomials")
    X = _random_reference_points(name, tdim, 4 * len(E), rng)
    Vm = np.prod(X[:, None, :] ** E[None, :, :], axis=2)
    tab = be.tabulate(0, X)[0, :, :, 0]
    C, *_ = np.linalg.lstsq(Vm, tab, rcond=None)
    return E, np.ascontiguousarray(C.T)
