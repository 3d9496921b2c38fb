"""Particle location in the cells of the fluid mesh: the cell of each particle centre and its reference
coordinates X in that cell (what :mod:`fesed.coupling.interpolate` needs to evaluate fields there).

Two paths, one result (:class:`Location`):

* :class:`StructuredLocator` -- the fast path for structured box meshes (``dolfinx.mesh.create_box``,
  ``create_rectangle`` with any diagonal, ``create_interval``; hexahedra, quadrilaterals, tetrahedra,
  triangles, intervals), with any per-axis grading x_a -> g_a(x_a) given by (or inferred as) the 1D
  array of lattice edges, e.g. the layer heights of a channel graded toward the bed. The lattice cell
  (ix, iy, iz) is computed arithmetically (uniform axes) or by bisection of the edges (graded axes), in
  one Numba loop over the particles: O(N) per step, no per-particle Python. DOLFINx numbers its cells
  in its own order, so the map lattice cell -> DOLFINx cell(s) is built once from the cell midpoints
  and the lattice structure verified (vertices on the lattice, volumes tiling each lattice cell).
  Simplex meshes put k cells in each lattice cell (create_box: 6 tetrahedra, create_rectangle: 2
  triangles, 4 for 'crossed'); the one containing the point is the candidate with the largest smallest
  barycentric coordinate, so the split pattern need not be known.
* :class:`TreeLocator` -- the general path for any mesh: DOLFINx's bounding-box tree
  (``compute_collisions`` + ``compute_colliding_cells``), then the pull-back to X in Numba (affine
  cells exactly, non-affine quadrilaterals/hexahedra by Newton's method).

:func:`make_locator` takes the fast path where the mesh is structured, otherwise the tree.

Axes. Particle positions are (N, 3) arrays (x, y, z) with y vertical. ``axes`` maps the mesh's
coordinates to particle components: (0, 1, 2) for 3D meshes, (0, 1) for 2D (z is ignored), and (1,)
for the 1D vertical (1DV) interval mesh, whose only coordinate x[0] is the height: there particles are
located by y alone and x, z play no part.

Periodic axes (given as particle axes, e.g. ``periodic="xz"`` or (True, False, True)): positions outside
[lo, hi) are wrapped into it for the look-up (the particle array is not modified). Along the other
mesh axes a position outside [lo - tol, hi + tol] gets cell -1 (counted in ``Location.n_outside``);
one within tol of the domain is clamped onto its boundary.

MPI. Construction uses the rank's local cells (owned and ghost). By default a :class:`StructuredLocator`
requires the whole lattice on the rank (it raises otherwise) and makes no collective calls. With ``comm``
(a communicator of the mesh's ranks; :func:`locator_for_domain` passes it on a distributed mesh) it is
collective: the lattice edges are the union of every rank's (the global lattice), lattice cells without
local cells map to -1, so a point in no local cell gets cell -1 like one outside the domain but is not
counted in ``Location.n_outside`` (``Location.n_not_local`` counts it). A :class:`TreeLocator` likewise
returns -1 for points in no local cell; on a distributed mesh :func:`make_locator` gives it the global
bounds lo, hi (the local ones are not global).
"""
from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numba import prange

from fesed import dolfinx_compat as compat
from fesed.coupling.mesh_data import MeshData

NB = dict(cache=True, nogil=True)
AXIS_NAMES = {"x": 0, "y": 1, "z": 2}


class NotStructuredError(ValueError):
    """The mesh is not a (graded) structured box mesh: use :class:`TreeLocator`."""


@dataclass
class Location:
    """Where the particles are: cell index (int32, -1 outside) and reference coordinates X (N, tdim).

    ``mesh_data`` is the :class:`fesed.coupling.mesh_data.MeshData` the cells refer to.
    """

    cells: np.ndarray
    X: np.ndarray
    n_outside: int
    mesh_data: MeshData

    @property
    def n_not_local(self) -> int:
        """Points inside the domain but in no local cell (on a distributed mesh: another rank's)."""
        return int(np.count_nonzero(self.cells < 0)) - self.n_outside

    def outside(self) -> np.ndarray:
        """Indices of the particles outside the (non-periodic) domain."""
        return np.flatnonzero(self.cells < 0)

    def __len__(self) -> int:
        return len(self.cells)


def default_axes(gdim: int) -> tuple[int, ...]:
    """Particle components of the mesh coordinates: (0,1,2), (0,1), or (1,) for the 1DV interval."""
    return {1: (1,), 2: (0, 1), 3: (0, 1, 2)}[gdim]


def periodic_mask(periodic) -> np.ndarray:
    """(3,) bool over particle axes from 'xz', ('x', 'z'), (True, False, True) or None."""
    mask = np.zeros(3, dtype=np.bool_)
    if periodic is None:
        return mask
    if isinstance(periodic, str):
        periodic = tuple(periodic)
    periodic = tuple(periodic)
    if periodic and all(isinstance(p, (bool, np.bool_)) for p in periodic):
        mask[: len(periodic)] = periodic
        return mask
    for p in periodic:
        mask[AXIS_NAMES[p] if isinstance(p, str) else int(p)] = True
    return mask


class _LocatorBase:
    def _setup_axes(self, md: MeshData, periodic, axes, lo, hi, tol):
        self.mesh_data = md
        self.axes = np.asarray(default_axes(md.gdim) if axes is None else axes, dtype=np.int64)
        if len(self.axes) != md.gdim:
            raise ValueError(f"axes {tuple(self.axes)} do not match the mesh dimension {md.gdim}")
        self.periodic3 = periodic_mask(periodic)
        self.periodic = np.ascontiguousarray(self.periodic3[self.axes])
        self.lo = np.asarray(md.lo if lo is None else lo, dtype=np.float64).copy()
        self.hi = np.asarray(md.hi if hi is None else hi, dtype=np.float64).copy()
        if self.lo.shape != (md.gdim,) or self.hi.shape != (md.gdim,):
            raise ValueError("lo, hi must have one entry per mesh coordinate")
        ext = float(np.max(self.hi - self.lo))
        self.tol = 1e-12 * ext if tol is None else float(tol)

    def mesh_coordinates(self, x: np.ndarray):
        """(xm (N, gdim) wrapped/clamped mesh coordinates, ok (N,) bool) of particle positions x (N, 3)."""
        x = _as_positions(x)
        n = len(x)
        xm = np.empty((n, len(self.axes)))
        ok = np.empty(n, dtype=np.bool_)
        _gather_mesh_coords(x, self.axes, self.lo, self.hi, self.periodic, self.tol, xm, ok)
        return xm, ok


def _as_positions(x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"particle positions must be (N, 3), got {x.shape}")
    return np.ascontiguousarray(x)


class StructuredLocator(_LocatorBase):
    """Arithmetic location in a structured (graded) box mesh; see the module docstring.

    Parameters
    ----------
    msh: the DOLFINx mesh (or a MeshData of it).
    periodic: periodic particle axes ('xz', ('x',), (True, False, True), ...).
    axes: particle components of the mesh coordinates (default: :func:`default_axes`).
    edges: lattice edges per mesh coordinate: a sequence (one 1D array or None per mesh axis) or a dict
        {mesh axis: array}; e.g. ``{1: y_layer_edges}`` for a channel graded in y. Axes not given are
        inferred from the vertex coordinates.
    tol: positions within tol of a non-periodic boundary are clamped onto it (default 1e-12 x extent).

    Raises NotStructuredError where the cells do not tile the lattice (or the lattice is incomplete
    on this rank).
    """

    def __init__(self, msh, periodic=None, axes=None, edges=None, tol=None, comm=None):
        md = msh if isinstance(msh, MeshData) else MeshData.from_mesh(msh)
        partial = comm is not None and comm.Get_size() > 1
        # (collective with comm: every rank takes the same branches, the errors are agreed on)
        affine = bool(np.all(md.affine))
        if partial:
            from mpi4py import MPI

            affine = comm.allreduce(affine, op=MPI.LAND)
        if not affine:
            raise NotStructuredError("non-affine cells")
        given = _edges_dict(edges, md.gdim)
        last_err = None
        for coarsen in (False, True):
            err = None
            try:
                e = [np.asarray(given[a], dtype=np.float64) if a in given
                     else _infer_edges(md, a, coarsen, comm if partial else None) for a in range(md.gdim)]
                lattice = _build_lattice(md, e, partial=partial)
            except NotStructuredError as exc:
                err = exc
            if partial:
                errs = [m for m in comm.allgather(None if err is None else str(err)) if m is not None]
                err = NotStructuredError(errs[0]) if errs else None
            if err is None:
                break
            last_err = err
        else:
            raise last_err
        self.edges = e
        self.lattice = lattice
        self.shape = tuple(len(ea) - 1 for ea in e)
        self._setup_axes(md, periodic, axes, [ea[0] for ea in e], [ea[-1] for ea in e], tol)
        nmax = max(len(ea) for ea in e)
        self._edges = np.zeros((md.gdim, nmax))
        self._nedge = np.array([len(ea) for ea in e], dtype=np.int64)
        self._uniform = np.zeros(md.gdim, dtype=np.bool_)
        self._inv_h = np.zeros(md.gdim)
        for a, ea in enumerate(e):
            self._edges[a, : len(ea)] = ea
            self._edges[a, len(ea):] = ea[-1]
            n = len(ea) - 1
            uni = np.linspace(ea[0], ea[-1], n + 1)
            self._uniform[a] = np.abs(ea - uni).max() <= 1e-13 * (ea[-1] - ea[0])
            self._inv_h[a] = n / (ea[-1] - ea[0])

    @property
    def cells_per_lattice_cell(self) -> int:
        return self.lattice.shape[1]

    def locate(self, x) -> Location:
        """Cells and reference coordinates of the positions x (N, 3); O(N), one Numba loop."""
        md = self.mesh_data
        xm, ok = self.mesh_coordinates(x)
        n = len(xm)
        cells = np.empty(n, dtype=np.int32)
        X = np.empty((n, md.tdim))
        # below PARALLEL_MIN points, waking Numba's thread pool costs more than the work itself
        args = (xm, ok, self._edges, self._nedge, self._uniform, self._inv_h, self.lattice, md.x0, md.K,
                md.simplex, cells, X)
        if n < PARALLEL_MIN:
            _locate_structured_block(0, n, *args)
        else:
            _locate_structured(*args)
        return Location(cells, X, int(n - np.count_nonzero(ok)), md)


class TreeLocator(_LocatorBase):
    """Location through DOLFINx's bounding-box tree, for any mesh; see the module docstring.

    lo, hi: the domain box (mesh coordinates) for periodic wrapping and the outside test; default: the
    bounds of the local vertices (in parallel pass the global ones). distributed: the mesh is one rank's
    part, so a point in the box but in no local cell is another rank's (``Location.n_not_local``), not
    outside; serial: any point in no cell is outside.
    """

    def __init__(self, msh, periodic=None, axes=None, lo=None, hi=None, tol=None, mesh_data=None,
                 distributed: bool = False):
        md = MeshData.from_mesh(msh) if mesh_data is None else mesh_data
        self._setup_axes(md, periodic, axes, lo, hi, tol)
        self.mesh = msh
        self.tree = compat.bbox_tree(msh)
        self.distributed = distributed

    def locate(self, x) -> Location:
        md = self.mesh_data
        xm, ok = self.mesh_coordinates(x)
        n = len(xm)
        p3 = np.zeros((n, 3))
        p3[:, : md.gdim] = xm
        cells = np.full(n, -1, dtype=np.int32)
        idx = np.flatnonzero(ok)
        if len(idx):
            cells[idx] = compat.first_colliding_cell(self.mesh, self.tree, np.ascontiguousarray(p3[idx]))
        X = np.empty((n, md.tdim))
        pull_back(md, cells, xm, X)
        # outside: off the domain box; a point in the box but in no local cell is another rank's (n_not_local)
        n_out = int(np.count_nonzero(~ok)) if self.distributed else int(np.count_nonzero(cells < 0))
        return Location(cells, X, n_out, md)


def make_locator(msh, periodic=None, axes=None, edges=None, tol=None, structured: bool | None = None,
                 distributed: bool = False):
    """A :class:`StructuredLocator` where the mesh is a structured box mesh, else a :class:`TreeLocator`.

    structured=True forces the fast path (raising NotStructuredError), False the tree. distributed: the
    mesh is distributed over its communicator (several ranks): the structured locator on the global lattice
    (-1 outside the local cells), the tree with the global bounds; collective (module docstring).
    """
    md = MeshData.from_mesh(msh)
    comm = msh.comm if distributed and msh.comm.Get_size() > 1 else None
    if structured is not False:
        try:
            return StructuredLocator(md, periodic=periodic, axes=axes, edges=edges, tol=tol, comm=comm)
        except NotStructuredError:
            if structured:
                raise
    lo = hi = None
    if comm is not None:
        from mpi4py import MPI

        lo, hi = np.array(md.lo, dtype=float), np.array(md.hi, dtype=float)
        comm.Allreduce(MPI.IN_PLACE, lo, op=MPI.MIN)
        comm.Allreduce(MPI.IN_PLACE, hi, op=MPI.MAX)
    return TreeLocator(msh, periodic=periodic, axes=axes, lo=lo, hi=hi, tol=tol, mesh_data=md,
                       distributed=comm is not None)


def locator_for_domain(domain, structured: bool | None = None, distributed: bool = False):
    """A locator for a ``fesed.fluid.mesh.FluidDomain`` (mesh, periodic pairs, layer_edges); distributed:
    as :func:`make_locator` (collective)."""
    periodic = tuple(p.axis for p in getattr(domain, "periodic", ()))
    edges = None
    le = getattr(domain, "layer_edges", None)
    if le is not None and domain.mesh.geometry.dim >= 2:
        le = np.asarray(le, dtype=float)
        edges = {1: le + (float(domain.lo[1]) - le[0])}
    return make_locator(domain.mesh, periodic=periodic, edges=edges, structured=structured,
                        distributed=distributed)


def pull_back(md: MeshData, cells: np.ndarray, xm: np.ndarray, X: np.ndarray) -> int:
    """Reference coordinates X (N, tdim) of mesh points xm (N, gdim) in cells (N,) (-1 skipped).

    Affine cells exactly (X = K (x - x0)); non-affine by Newton's method from the affine guess
    (|dX| < 1e-14, at most 30 iterations). Returns the number of points where Newton did not converge.
    """
    return int(_pull_back(np.ascontiguousarray(xm), np.ascontiguousarray(cells, dtype=np.int32), md.cell_x,
                          md.ref_vertices, md.x0, md.K, md.affine, X))


# ---- construction helpers (NumPy, once) ----------------------------------------------------------
def _edges_dict(edges, gdim):
    if edges is None:
        return {}
    if isinstance(edges, dict):
        return {int(k): v for k, v in edges.items() if v is not None}
    return {a: v for a, v in enumerate(edges) if v is not None}


def _infer_edges(md: MeshData, a: int, coarsen: bool, comm=None) -> np.ndarray:
    c = np.sort(md.cell_x[:, :, a].ravel())
    if comm is not None:  # the global lattice: every rank's vertex coordinates (deduplicated first)
        ext = c[-1] - c[0] if c.size else 0.0
        local = c[np.r_[True, np.diff(c) > 1e-9 * ext]] if c.size else c
        c = np.sort(np.concatenate(comm.allgather(local)))
    ext = c[-1] - c[0]
    e = c[np.r_[True, np.diff(c) > 1e-9 * ext]]
    if coarsen:
        if (len(e) - 1) % 2:
            raise NotStructuredError("cannot coarsen an odd number of layers")
        e = e[::2]
    return e


def _build_lattice(md: MeshData, edges, partial: bool = False) -> np.ndarray:
    """(n_lattice, k) DOLFINx cells per lattice cell (flat index ((ix ny) + iy) nz + iz), verified; partial:
    lattice cells may hold no local cell (their rows -1)."""
    gdim = md.gdim
    shape = [len(e) - 1 for e in edges]
    if min(shape) < 1 or any(np.any(np.diff(e) <= 0) for e in edges):
        raise NotStructuredError("lattice edges must increase")
    mid = md.midpoints()
    j = np.empty((md.num_cells, gdim), dtype=np.int64)
    for a in range(gdim):
        j[:, a] = np.clip(np.searchsorted(edges[a], mid[:, a]) - 1, 0, shape[a] - 1)
        ext = edges[a][-1] - edges[a][0]
        tol = 1e-9 * ext
        lo_e = edges[a][j[:, a]][:, None]
        hi_e = edges[a][j[:, a] + 1][:, None]
        xa = md.cell_x[:, :, a]
        if np.any(xa < lo_e - tol) or np.any(xa > hi_e + tol):
            raise NotStructuredError(f"cells cross lattice lines of axis {a}")
    flat = np.ravel_multi_index(tuple(j.T), shape)
    nlat = int(np.prod(shape))
    counts = np.bincount(flat, minlength=nlat)
    if partial:
        k = int(counts.max(initial=0))
        filled = counts > 0
        if k < 1 or np.any(counts[filled] != k):
            raise NotStructuredError(f"{md.num_cells} local cells do not fill their lattice cells evenly")
    else:
        k = md.num_cells // nlat
        filled = np.ones(nlat, dtype=bool)
        if k < 1 or k * nlat != md.num_cells or np.any(counts != k):
            raise NotStructuredError(f"{md.num_cells} cells do not fill {nlat} lattice cells evenly")
    vol = np.bincount(flat, weights=md.volume, minlength=nlat)
    box = np.ones(nlat)
    widths = np.meshgrid(*[np.diff(e) for e in edges], indexing="ij")
    for w in widths:
        box *= w.ravel()
    if np.any(np.abs(vol - box)[filled] > 1e-9 * box[filled]):
        raise NotStructuredError("cells do not tile the lattice cells")
    order = np.argsort(flat, kind="stable")
    if not partial:
        return np.ascontiguousarray(order.reshape(nlat, k).astype(np.int32))
    lattice = np.full((nlat, k), -1, dtype=np.int32)
    lattice[filled] = order.reshape(-1, k)
    return lattice


# ---- Numba kernels --------------------------------------------------------------------------------
@numba.njit(**NB)
def _gather_mesh_coords(x, axes, lo, hi, periodic, tol, xm, ok):
    """xm[i, a] = x[i, axes[a]] wrapped (periodic) or clamped (within tol); ok[i] False if outside."""
    n = x.shape[0]
    gdim = axes.shape[0]
    for i in range(n):
        inside = True
        for a in range(gdim):
            c = x[i, axes[a]]
            lo_a = lo[a]
            hi_a = hi[a]
            if periodic[a]:
                length = hi_a - lo_a
                c = c - length * np.floor((c - lo_a) / length)
                if c >= hi_a:
                    c -= length
                if c < lo_a:
                    c = lo_a
            else:
                if c < lo_a:
                    if c < lo_a - tol:
                        inside = False
                    c = lo_a
                elif c > hi_a:
                    if c > hi_a + tol:
                        inside = False
                    c = hi_a
            if not np.isfinite(c):
                inside = False
            xm[i, a] = c
        ok[i] = inside


@numba.njit(**NB)
def _bisect(edges, n_edges, c):
    """Index j in [0, n_edges - 2] with edges[j] <= c < edges[j + 1] (clamped)."""
    lo = 0
    hi = n_edges - 1
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if c >= edges[mid]:
            lo = mid
        else:
            hi = mid
    return lo


PARALLEL_MIN = 4096  # points; smaller batches run serially (thread-pool wake-up is milliseconds)


@numba.njit(parallel=True, **NB)
def _locate_structured(xm, ok, edges, nedge, uniform, inv_h, lattice, x0, K, simplex, cells, X):
    n = xm.shape[0]
    nblk = (n + 255) // 256
    for blk in prange(nblk):
        _locate_structured_block(blk * 256, min(n, blk * 256 + 256), xm, ok, edges, nedge, uniform, inv_h,
                                 lattice, x0, K, simplex, cells, X)


@numba.njit(**NB)
def _locate_structured_block(start, stop, xm, ok, edges, nedge, uniform, inv_h, lattice, x0, K, simplex, cells,
                             X):
    gdim = xm.shape[1]
    k = lattice.shape[1]
    for i in range(start, stop):
        if not ok[i]:
            cells[i] = -1
            for a in range(gdim):
                X[i, a] = np.nan
            continue
        flat = 0
        for a in range(gdim):
            c = xm[i, a]
            nc = nedge[a] - 1
            if uniform[a]:
                j = int((c - edges[a, 0]) * inv_h[a])
                if j < 0:
                    j = 0
                elif j > nc - 1:
                    j = nc - 1
            else:
                j = _bisect(edges[a], nedge[a], c)
            flat = flat * nc + j
        best = lattice[flat, 0]
        if best < 0:  # a lattice cell of another rank (partial lattice)
            cells[i] = -1
            for a in range(gdim):
                X[i, a] = np.nan
            continue
        if k > 1:
            best_m = -np.inf
            for q in range(k):
                cc = lattice[flat, q]
                s = 0.0
                m = np.inf
                for a in range(gdim):
                    v = 0.0
                    for b in range(gdim):
                        v += K[cc, a, b] * (xm[i, b] - x0[cc, b])
                    s += v
                    m = min(m, v)
                if simplex:
                    m = min(m, 1.0 - s)
                if m > best_m:
                    best_m = m
                    best = cc
        cells[i] = best
        for a in range(gdim):
            v = 0.0
            for b in range(gdim):
                v += K[best, a, b] * (xm[i, b] - x0[best, b])
            X[i, a] = v


@numba.njit(**NB)
def q1_map(cx, ref, Xp, xo, J):
    """x(X) and J(X) = dx/dX of a multilinear cell with vertex coordinates cx (nv, gdim)."""
    nv = cx.shape[0]
    tdim = ref.shape[1]
    gdim = cx.shape[1]
    for d in range(gdim):
        xo[d] = 0.0
        for a in range(tdim):
            J[d, a] = 0.0
    for v in range(nv):
        phi = 1.0
        for a in range(tdim):
            phi *= Xp[a] if ref[v, a] > 0.5 else 1.0 - Xp[a]
        for d in range(gdim):
            xo[d] += phi * cx[v, d]
        for a in range(tdim):
            dphi = 1.0
            for b in range(tdim):
                if b == a:
                    dphi *= 1.0 if ref[v, b] > 0.5 else -1.0
                else:
                    dphi *= Xp[b] if ref[v, b] > 0.5 else 1.0 - Xp[b]
            for d in range(gdim):
                J[d, a] += dphi * cx[v, d]


@numba.njit(**NB)
def invert_matrix(J, K):
    """K = J^-1 for 1x1, 2x2, 3x3; returns det J."""
    n = J.shape[0]
    if n == 1:
        det = J[0, 0]
        K[0, 0] = 1.0 / det
    elif n == 2:
        det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
        K[0, 0] = J[1, 1] / det
        K[0, 1] = -J[0, 1] / det
        K[1, 0] = -J[1, 0] / det
        K[1, 1] = J[0, 0] / det
    else:
        c00 = J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1]
        c01 = J[1, 2] * J[2, 0] - J[1, 0] * J[2, 2]
        c02 = J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0]
        det = J[0, 0] * c00 + J[0, 1] * c01 + J[0, 2] * c02
        K[0, 0] = c00 / det
        K[1, 0] = c01 / det
        K[2, 0] = c02 / det
        K[0, 1] = (J[0, 2] * J[2, 1] - J[0, 1] * J[2, 2]) / det
        K[1, 1] = (J[0, 0] * J[2, 2] - J[0, 2] * J[2, 0]) / det
        K[2, 1] = (J[0, 1] * J[2, 0] - J[0, 0] * J[2, 1]) / det
        K[0, 2] = (J[0, 1] * J[1, 2] - J[0, 2] * J[1, 1]) / det
        K[1, 2] = (J[0, 2] * J[1, 0] - J[0, 0] * J[1, 2]) / det
        K[2, 2] = (J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]) / det
    return det


@numba.njit(parallel=True, **NB)
def _pull_back(xm, cells, cell_x, ref, x0, K, affine, X):
    n = xm.shape[0]
    nblk = (n + 255) // 256
    failed = 0
    for blk in prange(nblk):
        failed += _pull_back_block(blk * 256, min(n, blk * 256 + 256), xm, cells, cell_x, ref, x0, K, affine,
                                   X)
    return failed


@numba.njit(**NB)
def _pull_back_block(start, stop, xm, cells, cell_x, ref, x0, K, affine, X):
    gdim = xm.shape[1]
    xo = np.empty(gdim)
    J = np.empty((gdim, gdim))
    Kp = np.empty((gdim, gdim))
    Xp = np.empty(gdim)
    nfail = 0
    for i in range(start, stop):
        c = cells[i]
        if c < 0:
            for a in range(gdim):
                X[i, a] = np.nan
            continue
        for a in range(gdim):
            v = 0.0
            for b in range(gdim):
                v += K[c, a, b] * (xm[i, b] - x0[c, b])
            Xp[a] = v
        if not affine[c]:
            conv = False
            for it in range(30):
                q1_map(cell_x[c], ref, Xp, xo, J)
                invert_matrix(J, Kp)
                dn = 0.0
                for a in range(gdim):
                    d = 0.0
                    for b in range(gdim):
                        d += Kp[a, b] * (xm[i, b] - xo[b])
                    Xp[a] += d
                    dn = max(dn, abs(d))
                if dn < 1e-14:
                    conv = True
                    break
            if not conv:
                nfail += 1
        for a in range(gdim):
            X[i, a] = Xp[a]
    return nfail
