"""The Numba kernels of the averaging (``fesed.coupling.averaging``): particle weights deposited onto the DOFs of a
P1/Q1 space, and the periodic constraint applied to DOF arrays.

* :func:`deposit_basis`: b_i += w_p phi_i(x_p), the basis functions at the particle centre (renormalised
  to sum 1), and :func:`deposit_cell`: eq. (10)'s cell average spread over the cell's DOFs by
  int_c phi_i / |c| (:func:`cell_basis_weights`). Both are partitions of unity: sum_i b_i = sum_p w_p.
  Only particles in owned cells (0 <= cell < n_owned_cells) are deposited.
* :func:`fold` (b <- P^T b: slave rows onto their masters) and :func:`expand` (u <- P u: slaves from their
  masters), with the constraint arrays of ``fesed.dolfinx_compat.constraint_arrays``.

The basis is that of a ``fesed.coupling.mesh_data.SpaceData`` (tensor: products of 1D polynomials; simplices:
monomials). Serial loops (scattered adds), ~10 ns per particle and component; no DOLFINx here.
"""
from __future__ import annotations

import numba
import numpy as np

from fesed.coupling.mesh_data import SpaceData, q1_gradients

NB = dict(cache=True, nogil=True)


def cell_basis_weights(md, sd: SpaceData) -> np.ndarray:
    """(num_cells, nbasis) int_c phi_i dx / |c|: 1/nv on affine cells, a 3-point Gauss rule on the others."""
    w = np.full((md.num_cells, sd.nbasis), 1.0 / sd.nbasis)
    bad = np.flatnonzero(md.affine == 0)
    if len(bad):
        g, gw = np.polynomial.legendre.leggauss(3)
        g, gw = 0.5 * (g + 1.0), 0.5 * gw
        pts = np.stack([c.ravel() for c in np.meshgrid(*([g] * md.tdim), indexing="ij")], axis=1)
        wts = np.prod(np.meshgrid(*([gw] * md.tdim), indexing="ij"), axis=0).ravel()
        tab = sd.tabulate(pts)[0]                  # (npts, nbasis), the space's DOF order
        acc = np.zeros((len(bad), sd.nbasis))
        for q, X in enumerate(pts):
            J = np.einsum("cvd,va->cda", md.cell_x[bad], q1_gradients(md.ref_vertices, X))
            acc += wts[q] * np.abs(np.linalg.det(J))[:, None] * tab[q][None, :]
        w[bad] = acc / acc.sum(axis=1, keepdims=True)
    return np.ascontiguousarray(w)


# ---- Numba kernels (serial loops: scattered adds; ~10 ns per particle and component) ----------------
@numba.njit(**NB)
def basis_at(X, tensor, F, P1d, E, C, L, phi):
    """phi[i] = phi_i(X), the SpaceData basis (tensor: products of 1D polynomials; else monomials)."""
    tdim = X.shape[0]
    if tensor:
        nd1 = P1d.shape[1]
        for a in range(tdim):
            for j in range(P1d.shape[0]):
                v = P1d[j, nd1 - 1]
                for m in range(nd1 - 2, -1, -1):
                    v = v * X[a] + P1d[j, m]
                L[a, j] = v
        for i in range(phi.shape[0]):
            f = 1.0
            for a in range(tdim):
                f *= L[a, F[i, a]]
            phi[i] = f
    else:
        for i in range(phi.shape[0]):
            s = 0.0
            for m in range(E.shape[0]):
                mono = 1.0
                for a in range(tdim):
                    for _ in range(E[m, a]):
                        mono *= X[a]
                s += C[i, m] * mono
            phi[i] = s


@numba.njit(**NB)
def deposit_basis(cells, X, w, n_owned_cells, tensor, F, P1d, E, C, dofs, b):
    """b[dofs[c, i], k] += w[p, k] phi_i(X_p) for the particles in owned cells (phi renormalised to sum 1
    to round-off)."""
    nb = dofs.shape[1]
    phi = np.empty(nb)
    L = np.empty((X.shape[1], P1d.shape[0]))
    for p in range(cells.shape[0]):
        c = cells[p]
        if c < 0 or c >= n_owned_cells:
            continue
        basis_at(X[p], tensor, F, P1d, E, C, L, phi)
        s = 0.0
        for i in range(nb):
            s += phi[i]
        for i in range(nb):
            d = dofs[c, i]
            for k in range(w.shape[1]):
                b[d, k] += w[p, k] * (phi[i] / s)


@numba.njit(**NB)
def deposit_cell(cells, w, n_owned_cells, cw, dofs, b):
    """b[dofs[c, i], k] += w[p, k] cw[c, i]: eq. (10)'s cell average spread by int_c phi_i / |c|."""
    for p in range(cells.shape[0]):
        c = cells[p]
        if c < 0 or c >= n_owned_cells:
            continue
        for i in range(dofs.shape[1]):
            for k in range(w.shape[1]):
                b[dofs[c, i], k] += w[p, k] * cw[c, i]


@numba.njit(**NB)
def fold(b, slaves, offsets, masters, coeffs):
    """b <- P^T b: slave rows added to their masters (times the coefficients), then zeroed."""
    for s in slaves:
        for j in range(offsets[s], offsets[s + 1]):
            for k in range(b.shape[1]):
                b[masters[j], k] += coeffs[j] * b[s, k]
        for k in range(b.shape[1]):
            b[s, k] = 0.0


@numba.njit(**NB)
def expand(u, slaves, offsets, masters, coeffs):
    """u <- P u: slave rows from their masters."""
    for s in slaves:
        for k in range(u.shape[1]):
            v = 0.0
            for j in range(offsets[s], offsets[s + 1]):
                v += coeffs[j] * u[masters[j], k]
            u[s, k] = v
