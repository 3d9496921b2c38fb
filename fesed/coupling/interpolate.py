"""Evaluation of finite-element fields at particle centres, in Numba, from the FE basis functions.

``Function.eval`` costs a pull-back and a Basix tabulation per point; this module evaluates the same
sums sum_i u_i phi_i(X) (and their gradients K^T grad_X phi_i) directly from flat arrays: cell dofs and
reference basis polynomials fitted to the Basix element DOLFINx uses (:class:`fesed.coupling.mesh_data.SpaceData`,
so the DOF layout is DOLFINx's), and the reference coordinates X that :mod:`fesed.coupling.locate` computes.
Agreement with ``Function.eval`` (values) and the compiled UFL gradient (``fem.Expression``) is to
round-off (tested at 1e-12 relative) for Lagrange P1/P2 on intervals, triangles, tetrahedra and Q1/Q2 on
quadrilaterals and hexahedra, graded, and non-affine (Newton pull-back); DG0-2 and P3 work too (DOLFINx
applies their DOF permutations to the dofmap); elements needing DOF transformations are refused.

Cost: about 0.2 us per point for a P1/Q1 value, 1-3 us for a Q2/P2 vector value with its gradient
(random particle order on a 50k-cell mesh; particles sorted by cell are about twice as fast, since the
cell data stay in cache): see :func:`benchmark`.

Usage, per coupling step (build the locator and evaluators once)::

    loc = locator.locate(x)                  # fesed.coupling.locate: cells + reference coordinates
    U, gradU = U_eval.values_and_gradients(loc)   # (N, ncomp), (N, ncomp, gdim)
    eps = eps_eval.values(loc)[:, 0]
    gradp = p_eval.gradients(loc)[:, 0, :]

Values and gradients are in mesh coordinates and components; :func:`vector_to_particle_frame`,
:func:`gradient_to_particle_frame` and :func:`vorticity` map them to the particles' (x, y, z) frame
(for the 1DV column: the scalar u(y) is the x component, d/dy the only derivative).

Fields may be collapsed (``VectorFunctionSpace``) or sub-functions of a mixed space (``w.sub(0)``); the
coefficients are read from the Function at every call (``u.x.array``, owned + ghost entries, which
must be up to date: scatter forward after a solve). Points with cell -1 get ``fill`` (NaN by default).

MPI: serial only for now; evaluation itself is local (no collective calls), but particles in cells of
other ranks are not found by the locators yet.
"""
from __future__ import annotations

import time

import numba
import numpy as np
from numba import prange

from fesed.coupling.locate import PARALLEL_MIN, Location, invert_matrix, q1_map
from fesed import dolfinx_compat as compat
from fesed.coupling.mesh_data import MeshData, SpaceData

NB = dict(cache=True, nogil=True)
BLOCK = 256


class FieldEvaluator:
    """Evaluates one Function (scalar or vector Lagrange) at located points.

    u: the dolfinx Function; mesh_data: the MeshData the Locations refer to (pass the locator's
    ``mesh_data`` to share it; default: built from the Function's mesh).
    """

    def __init__(self, u, mesh_data: MeshData | None = None):
        self.u = u
        V = compat.function_space(u)
        self.space = SpaceData.from_space(V)
        self.mesh_data = MeshData.from_mesh(V.mesh) if mesh_data is None else mesh_data
        md, sd = self.mesh_data, self.space
        if sd.dofs.shape[0] != md.num_cells:
            raise ValueError("the mesh data and the function space have different cell counts")
        if sd.cell_name != md.cell_name:
            raise ValueError(f"element on {sd.cell_name}, mesh of {md.cell_name}")
        self._dummy_v = np.zeros((1, 1))
        self._dummy_g = np.zeros((1, 1, 1))

    @property
    def ncomp(self) -> int:
        return self.space.ncomp

    def _run(self, loc: Location, want_val: bool, want_grad: bool, fill: float, out_v, out_g):
        md, sd = self.mesh_data, self.space
        if loc.mesh_data is not md and loc.mesh_data.num_cells != md.num_cells:
            raise ValueError("location from another mesh")
        n = len(loc.cells)
        if want_val:
            out_v = np.empty((n, sd.ncomp)) if out_v is None else out_v
        if want_grad:
            out_g = np.empty((n, sd.ncomp, md.gdim)) if out_g is None else out_g
        coeffs = np.asarray(compat.coefficients(self.u))
        if coeffs.dtype != np.float64:
            raise TypeError("real (float64) coefficients only")
        cells = np.ascontiguousarray(loc.cells, dtype=np.int32)
        args = (cells, np.ascontiguousarray(loc.X), want_val, want_grad, md.affine, md.K, md.cell_x,
                md.ref_vertices, sd.tensor, sd.F, sd.P1d, sd.E, sd.C, sd.dofs, sd.bs_dof, sd.ncomp, coeffs,
                float(fill), out_v if want_val else self._dummy_v, out_g if want_grad else self._dummy_g)
        if len(cells) < PARALLEL_MIN:  # the thread pool's wake-up would cost more than the work
            _evaluate_block(0, len(cells), *args)
        else:
            _evaluate(*args)
        return out_v, out_g

    def values(self, loc: Location, fill: float = np.nan, out=None) -> np.ndarray:
        """(N, ncomp) values at the located points."""
        return self._run(loc, True, False, fill, out, None)[0]

    def gradients(self, loc: Location, fill: float = np.nan, out=None) -> np.ndarray:
        """(N, ncomp, gdim) gradients d u_k / d x_d (mesh coordinates)."""
        return self._run(loc, False, True, fill, None, out)[1]

    def values_and_gradients(self, loc: Location, fill: float = np.nan):
        return self._run(loc, True, True, fill, None, None)


def evaluate(u, loc: Location, gradient: bool = False):
    """One-off evaluation (builds a FieldEvaluator: keep one instead inside a time loop)."""
    ev = FieldEvaluator(u, loc.mesh_data)
    return ev.values_and_gradients(loc) if gradient else ev.values(loc)


# ---- frames ----------------------------------------------------------------------------------------
def vector_to_particle_frame(values: np.ndarray, comp_axes) -> np.ndarray:
    """(N, 3) from (N, ncomp): component k goes to particle axis comp_axes[k] (the others are 0).

    comp_axes: (0, 1, 2) for 3D, (0, 1) for 2D, (0,) for the 1DV streamwise velocity u(y), and
    default_axes(gdim) for a gradient of a scalar."""
    out = np.zeros((values.shape[0], 3))
    for k, a in enumerate(comp_axes):
        out[:, a] = values[:, k]
    return out


def gradient_to_particle_frame(grads: np.ndarray, comp_axes, mesh_axes) -> np.ndarray:
    """(N, 3, 3) G[:, i, j] = d U_i / d x_j from (N, ncomp, gdim) (missing entries 0)."""
    out = np.zeros((grads.shape[0], 3, 3))
    for k, a in enumerate(comp_axes):
        for d, b in enumerate(mesh_axes):
            out[:, a, b] = grads[:, k, d]
    return out


def vorticity(G: np.ndarray) -> np.ndarray:
    """(N, 3) curl U from the (N, 3, 3) particle-frame gradient G[i, j] = dU_i/dx_j."""
    w = np.empty((G.shape[0], 3))
    w[:, 0] = G[:, 2, 1] - G[:, 1, 2]
    w[:, 1] = G[:, 0, 2] - G[:, 2, 0]
    w[:, 2] = G[:, 1, 0] - G[:, 0, 1]
    return w


# ---- the kernel ------------------------------------------------------------------------------------
@numba.njit(parallel=True, **NB)
def _evaluate(cells, X, want_val, want_grad, affine, K, cell_x, ref, tensor, F, P1d, E, C, dofs, bs_dof,
              ncomp, coeffs, fill, val, grad):
    """Blocks of BLOCK points in parallel; the work is in _evaluate_block (a small parfor body keeps the
    compile time short)."""
    n = cells.shape[0]
    nblk = (n + BLOCK - 1) // BLOCK
    for blk in prange(nblk):
        _evaluate_block(blk * BLOCK, min(n, blk * BLOCK + BLOCK), cells, X, want_val, want_grad, affine, K,
                        cell_x, ref, tensor, F, P1d, E, C, dofs, bs_dof, ncomp, coeffs, fill, val, grad)


@numba.njit(**NB)
def _evaluate_block(start, stop, cells, X, want_val, want_grad, affine, K, cell_x, ref, tensor, F, P1d, E, C,
                    dofs, bs_dof, ncomp, coeffs, fill, val, grad):
    """Points start..stop-1. Per point: 1D factors (tensor cells) or monomials (simplices) at X; per basis
    function i, w = (phi_i, d phi_i / d X_0, ...) and acc[k, r] += u_{i,k} w[r]; grad = acc[:, 1:] K.
    (The tensor products are written out per dimension: generic loops there cost a factor 2.)"""
    tdim = X.shape[1]
    nb = F.shape[0] if tensor else C.shape[0]
    nf = P1d.shape[0]
    nd1 = P1d.shape[1]
    nm = E.shape[0]
    deg = 0
    if not tensor:
        for m in range(nm):
            for a in range(tdim):
                deg = max(deg, E[m, a])
    stride = tdim + 1
    nr = stride if want_grad else 1
    L = np.empty((tdim, nf))
    dL = np.empty((tdim, nf))
    pw = np.empty((tdim, deg + 1))
    M = np.empty((nm, stride))
    w = np.empty(stride)
    acc = np.empty(ncomp * stride)
    xo = np.empty(tdim)
    J = np.empty((tdim, tdim))
    Kp = np.empty((tdim, tdim))
    for p in range(start, stop):
        c = cells[p]
        if c < 0:
            if want_val:
                for k in range(ncomp):
                    val[p, k] = fill
            if want_grad:
                for k in range(ncomp):
                    for d in range(tdim):
                        grad[p, k, d] = fill
            continue
        if tensor:
            for a in range(tdim):
                t = X[p, a]
                for j in range(nf):
                    v = P1d[j, nd1 - 1]
                    dv = 0.0
                    for m in range(nd1 - 2, -1, -1):
                        dv = dv * t + v
                        v = v * t + P1d[j, m]
                    L[a, j] = v
                    dL[a, j] = dv
        else:
            for a in range(tdim):
                pw[a, 0] = 1.0
                for e in range(1, deg + 1):
                    pw[a, e] = pw[a, e - 1] * X[p, a]
            for m in range(nm):
                f = 1.0
                for a in range(tdim):
                    f *= pw[a, E[m, a]]
                M[m, 0] = f
                if want_grad:
                    for b in range(tdim):
                        eb = E[m, b]
                        if eb == 0:
                            M[m, 1 + b] = 0.0
                        else:
                            g = eb * pw[b, eb - 1]
                            for a in range(tdim):
                                if a != b:
                                    g *= pw[a, E[m, a]]
                            M[m, 1 + b] = g
        for q in range(ncomp * stride):
            acc[q] = 0.0
        for i in range(nb):
            if tensor:
                if tdim == 3:
                    f0 = L[0, F[i, 0]]
                    f1 = L[1, F[i, 1]]
                    f2 = L[2, F[i, 2]]
                    w[0] = f0 * f1 * f2
                    if want_grad:
                        w[1] = dL[0, F[i, 0]] * f1 * f2
                        w[2] = f0 * dL[1, F[i, 1]] * f2
                        w[3] = f0 * f1 * dL[2, F[i, 2]]
                elif tdim == 2:
                    f0 = L[0, F[i, 0]]
                    f1 = L[1, F[i, 1]]
                    w[0] = f0 * f1
                    if want_grad:
                        w[1] = dL[0, F[i, 0]] * f1
                        w[2] = f0 * dL[1, F[i, 1]]
                else:
                    w[0] = L[0, F[i, 0]]
                    if want_grad:
                        w[1] = dL[0, F[i, 0]]
            else:
                for r in range(nr):
                    w[r] = 0.0
                for m in range(nm):
                    cm = C[i, m]
                    for r in range(nr):
                        w[r] += cm * M[m, r]
            # coefficient of (basis i, component k): DOLFINx's blocked layout
            if bs_dof == ncomp:
                base = bs_dof * dofs[c, i]
                for k in range(ncomp):
                    u = coeffs[base + k]
                    for r in range(nr):
                        acc[k * stride + r] += u * w[r]
            else:
                for k in range(ncomp):
                    q = ncomp * i + k
                    u = coeffs[bs_dof * dofs[c, q // bs_dof] + q % bs_dof]
                    for r in range(nr):
                        acc[k * stride + r] += u * w[r]
        if want_val:
            for k in range(ncomp):
                val[p, k] = acc[k * stride]
        if want_grad:
            if affine[c]:
                for a in range(tdim):
                    for d in range(tdim):
                        Kp[a, d] = K[c, a, d]
            else:
                q1_map(cell_x[c], ref, X[p], xo, J)
                invert_matrix(J, Kp)
            for k in range(ncomp):
                for d in range(tdim):
                    s = 0.0
                    for b in range(tdim):
                        s += acc[k * stride + 1 + b] * Kp[b, d]
                    grad[p, k, d] = s


# ---- timing ----------------------------------------------------------------------------------------
def benchmark(n_particles: int = 100_000, n: int = 37, cell: str = "hexahedron", degree: int = 2,
              repeat: int = 3, seed: int = 0) -> dict:
    """Seconds per particle of locate / evaluate vs ``Function.eval`` on an n^3-lattice unit box
    (graded in y), for a random vector field of the given degree; serial. Returns a dict."""
    from mpi4py import MPI

    from dolfinx import fem

    from fesed.coupling.locate import StructuredLocator, TreeLocator

    msh = compat.create_box_mesh(MPI.COMM_SELF, np.zeros(3), np.ones(3), [n, n, n], cell)
    msh.geometry.x[:, 1] = msh.geometry.x[:, 1] ** 1.5
    V = compat.lagrange_space(msh, degree, "vector")
    u = fem.Function(V)
    rng = np.random.default_rng(seed)
    u.x.array[:] = rng.standard_normal(u.x.array.shape)
    x = rng.random((n_particles, 3))
    fast = StructuredLocator(msh)
    tree = TreeLocator(msh, mesh_data=fast.mesh_data)
    ev = FieldEvaluator(u, fast.mesh_data)

    def best(f):
        f()
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            r = f()
            ts.append(time.perf_counter() - t0)
        return min(ts) / n_particles, r

    t_fast, loc = best(lambda: fast.locate(x))
    t_tree, _ = best(lambda: tree.locate(x))
    t_val, vals = best(lambda: ev.values(loc))
    t_vg, _ = best(lambda: ev.values_and_gradients(loc))
    t_feval, ref = best(lambda: compat.eval_function(u, x, loc.cells))
    err = float(np.abs(vals - ref).max() / np.abs(ref).max())
    return {"cells": fast.mesh_data.num_cells, "particles": n_particles, "cell": cell, "degree": degree,
            "threads": numba.get_num_threads(),
            "locate_structured_s_per_particle": t_fast, "locate_tree_s_per_particle": t_tree,
            "values_s_per_particle": t_val, "values_and_gradients_s_per_particle": t_vg,
            "function_eval_s_per_particle": t_feval, "max_rel_diff_vs_function_eval": err}
