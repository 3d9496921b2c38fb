"""Fluid domains: the graded periodic channel, meshes read with meshio, and their boundary markers.

A :class:`FluidDomain` is a DOLFINx mesh with facet tags, a name -> marker map and the periodic pairs:

* ``bed`` (y = y_min) and ``wall`` (any other solid boundary): no-slip, u = 0;
* ``top`` (y = y_max): free slip, u_y = 0 and no shear;
* ``x_min``/``x_max`` (and ``z_min``/``z_max`` in 3D): periodic pairs, the ``*_max`` side slave to ``*_min``.

Geometric tests use a tolerance of 1e-9 times the domain size.

MPI slabs along x (:func:`x_slab_partition`, for the coupled channel with the slab-decomposed DEM): inside
that context :func:`build_channel` on several ranks cuts the nx columns of cells into P slabs of whole
columns, slab r (columns round(r nx / P) .. round((r + 1) nx / P) - 1) owned by rank r, and gives every rank
the columns within ``ghost_width`` (at least one column) beyond each face of its slab as ghost cells, across
the periodic x faces too (the last rank holds the first columns as ghosts, the first rank the last ones);
``FluidDomain.x_cuts`` holds the slab bounds [m]. So a grain of rank r's DEM slab that has moved less than
ghost_width out of it since the last migration lies in a local cell of rank r.
"""

from __future__ import annotations

import contextvars
import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from mpi4py import MPI

import numpy as np

from fesed import dolfinx_compat as compat
from fesed.fluid.config import ChannelConfig

MARKERS = {"bed": 1, "top": 2, "x_min": 3, "x_max": 4, "z_min": 5, "z_max": 6, "wall": 7}
AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class PeriodicPair:
    """Points on ``slave`` equal points on ``master`` shifted by -``shift`` [m] (along one axis)."""

    axis: str
    slave: str
    master: str
    shift: float


@dataclass
class FluidDomain:
    """A fluid mesh with its boundaries.

    Attributes
    ----------
    mesh: the DOLFINx mesh (coordinates in m).
    facet_tags: MeshTags of the exterior facets, values from ``markers``.
    markers: boundary name -> tag value (see the module docstring for the names).
    periodic: the periodic pairs.
    lo, hi: corners of the global bounding box [m].
    layer_edges: heights of the horizontal layer interfaces [m] (graded channel), or None.
    x_cuts: the x slab bounds [m] (P + 1,) of a slab-partitioned mesh (rank r owns the cells with
        x_cuts[r] <= midpoint x < x_cuts[r + 1]), or None (DOLFINx's partition).
    """

    mesh: object
    facet_tags: object
    markers: dict[str, int]
    periodic: tuple[PeriodicPair, ...] = ()
    lo: np.ndarray = field(default_factory=lambda: np.zeros(3))
    hi: np.ndarray = field(default_factory=lambda: np.ones(3))
    layer_edges: np.ndarray | None = None
    x_cuts: np.ndarray | None = None

    @property
    def comm(self) -> MPI.Comm:
        return self.mesh.comm

    @property
    def dim(self) -> int:
        return self.mesh.geometry.dim

    @property
    def height(self) -> float:
        return float(self.hi[1] - self.lo[1])

    @property
    def tol(self) -> float:
        return 1e-9 * float(np.max(self.hi - self.lo))

    def facets(self, name: str) -> np.ndarray:
        """Local indices of the facets of boundary ``name``."""
        return self.facet_tags.indices[self.facet_tags.values == self.markers[name]]


def graded_coordinates(s: np.ndarray, ny: int, grading: float) -> np.ndarray:
    """Map s in [0, 1] (uniform layers at s = j / ny) to graded heights in [0, 1].

    Layer j has height h0 r^j with r = grading**(1 / (ny - 1)): the top layer is ``grading`` times the bed
    layer (OpenFOAM's expansion ratio); grading = 1 is the identity.
    """
    if ny == 1 or abs(grading - 1.0) < 1e-14:
        return np.array(s, dtype=float)
    r = grading ** (1.0 / (ny - 1))
    return (r ** (ny * np.asarray(s, dtype=float)) - 1.0) / (r**ny - 1.0)


def layer_edges(height: float, ny: int, grading: float) -> np.ndarray:
    """Heights of the ny + 1 layer interfaces of a graded channel [m]."""
    return height * graded_coordinates(np.arange(ny + 1) / ny, ny, grading)


_X_SLABS: contextvars.ContextVar = contextvars.ContextVar("fesed_x_slabs", default=None)


@contextmanager
def x_slab_partition(ghost_width: float = 0.0):
    """Within this context :func:`build_channel` on several ranks partitions the mesh in x slabs with
    ghost columns at least ``ghost_width`` [m] (and one column) wide (module docstring)."""
    token = _X_SLABS.set(float(ghost_width))
    try:
        yield
    finally:
        _X_SLABS.reset(token)


def slab_columns(nx: int, nranks: int) -> np.ndarray:
    """(P + 1,) first column of each slab (and nx): round(r nx / P)."""
    return np.array([round(r * nx / nranks) for r in range(nranks + 1)], dtype=np.int64)


def _slab_destinations(vertex_x: np.ndarray, lo: float, h: float, nx: int, columns: np.ndarray,
                       ghost_columns: int, periodic: bool):
    """The destinations(cell_vertices) of fesed.dolfinx_compat.cell_partitioner for x slabs of whole
    columns of a mesh of nx uniform columns of width h from x = lo (vertex_x: x of every input vertex):
    owner by the column of the cell's midpoint, ghosts on every other rank whose slab lies within
    ghost_columns columns (periodically along x where ``periodic``)."""
    nranks = len(columns) - 1

    def destinations(cell_vertices: np.ndarray):
        nc = cell_vertices.shape[0]
        if nc == 0:
            return np.zeros(0, np.int32), np.zeros(1, np.int32)
        xc = vertex_x[cell_vertices].mean(axis=1)
        col = np.clip(np.floor((xc - lo) / h).astype(np.int64), 0, nx - 1)
        owner = np.searchsorted(columns, col, side="right") - 1
        ghost = np.zeros((nc, nranks), dtype=bool)
        for s in range(nranks):
            a, b = columns[s], columns[s + 1]
            before, after = a - 1 - col, col - b   # columns before the slab's first, after its last
            if periodic:
                before, after = np.mod(before, nx), np.mod(after, nx)
            near = ((before >= 0) & (before < ghost_columns)) | ((after >= 0) & (after < ghost_columns))
            ghost[:, s] = near
        ghost[np.arange(nc), owner] = False
        counts = 1 + ghost.sum(axis=1)
        offsets = np.concatenate([[0], np.cumsum(counts)])
        dest = np.empty(offsets[-1], dtype=np.int64)
        dest[offsets[:-1]] = owner
        rows, ranks = np.nonzero(ghost)  # row-major: each cell's ghost ranks in rank order
        pos = offsets[rows] + 1 + (np.arange(len(rows)) - np.searchsorted(rows, rows))
        dest[pos] = ranks
        return dest, offsets

    return destinations


def build_channel(cfg: ChannelConfig, comm: MPI.Comm = MPI.COMM_WORLD) -> FluidDomain:
    """The periodic channel of ``cfg``: box mesh, vertical grading toward the bed, boundary tags;
    collective. Within :func:`x_slab_partition` on several ranks: partitioned in x slabs (module
    docstring). ``cfg.mesh`` set: the domain read from that file instead (:func:`read_meshio`, periodic
    in x; fesed.fluid.mesh_file)."""
    if cfg.mesh is not None:
        from fesed.fluid.mesh_file import resolve_mesh_path

        domain = read_meshio(resolve_mesh_path(cfg.mesh), comm, periodic=("x",))
        domain.layer_edges = vertex_layers(domain)
        return domain
    H = cfg.height
    if cfg.dim == 2:
        lo, hi, n = [0.0, 0.0], [cfg.length, H], [cfg.nx, cfg.ny]
    else:
        lo, hi, n = [0.0, 0.0, 0.0], [cfg.length, H, cfg.depth], [cfg.nx, cfg.ny, cfg.nz]
    ghost_width, partitioner, cuts = _X_SLABS.get(), None, None
    if ghost_width is not None and comm.size > 1:
        columns = slab_columns(cfg.nx, comm.size)
        h = cfg.length / cfg.nx
        k = max(1, math.ceil(ghost_width / h - 1e-9))
        if np.any(np.diff(columns) < k):
            raise ValueError(f"x slabs of the channel: {comm.size} ranks get fewer than {k} cell column(s) "
                             f"each (nx = {cfg.nx}, ghost width {ghost_width:.3g} m, cell {h:.3g} m); use at "
                             f"most {cfg.nx // k} ranks")
        # the input vertex numbers' x from a default-partitioned copy (fesed.dolfinx_compat)
        vertex_x = compat.input_vertex_coordinate(compat.create_box_mesh(comm, lo, hi, n, cfg.cell))
        partitioner = compat.cell_partitioner(_slab_destinations(vertex_x, lo[0], h, cfg.nx, columns, k,
                                                                 periodic=True))
        cuts = lo[0] + columns * h
        cuts[-1] = hi[0]
    msh = compat.create_box_mesh(comm, lo, hi, n, cfg.cell, partitioner)
    if cuts is not None:
        _check_slabs(msh, cuts, comm)
    x = msh.geometry.x
    x[:, 1] = H * graded_coordinates(np.clip(x[:, 1] / H, 0.0, 1.0), cfg.ny, cfg.grading)
    lo3, hi3 = np.zeros(3), np.zeros(3)
    lo3[: cfg.dim], hi3[: cfg.dim] = lo, hi
    axes = ("x",) if cfg.dim == 2 else ("x", "z")
    domain = tag_box_boundaries(msh, lo3, hi3, periodic=axes)
    domain.layer_edges = layer_edges(H, cfg.ny, cfg.grading)
    domain.x_cuts = cuts
    return domain


def _check_slabs(msh, cuts: np.ndarray, comm: MPI.Comm) -> None:
    """RuntimeError (on every rank) unless each rank owns exactly the cells of its slab."""
    tdim = msh.topology.dim
    owned = compat.num_owned_cells(msh)
    mid = compat.compute_midpoints(msh, tdim, np.arange(owned, dtype=np.int32))[:, 0]
    r = comm.rank
    bad = int(np.count_nonzero((mid < cuts[r]) | (mid >= cuts[r + 1])))
    bad = comm.allreduce(bad, op=MPI.SUM)
    if bad:
        raise RuntimeError(f"x slab partition of the channel mesh: {bad} cells owned outside their slab")


def tag_box_boundaries(msh, lo: np.ndarray, hi: np.ndarray, periodic=("x",)) -> FluidDomain:
    """Tag the exterior facets of a mesh inside the box [lo, hi] by position; collective.

    Facets on y = lo_y -> ``bed``, y = hi_y -> ``top`` (no ``top`` marker if none lies there), on the
    faces of the periodic axes -> ``x_min`` ... ``z_max``; any other exterior facet -> ``wall``.
    """
    tdim = msh.topology.dim
    tol = 1e-9 * float(np.max(hi - lo))
    ext = compat.exterior_facets(msh)
    mid = compat.compute_midpoints(msh, tdim - 1, ext)
    values = np.full(len(ext), MARKERS["wall"], dtype=np.int32)
    names = {"bed": (1, lo[1]), "top": (1, hi[1])}
    for ax in periodic:
        names[f"{ax}_min"] = (AXES[ax], lo[AXES[ax]])
        names[f"{ax}_max"] = (AXES[ax], hi[AXES[ax]])
    for name, (axis, value) in names.items():
        on = np.abs(mid[:, axis] - value) < tol
        values[on & (values == MARKERS["wall"])] = MARKERS[name]
    markers = {name: MARKERS[name] for name in names}
    if not msh.comm.allreduce(int(np.any(values == MARKERS["top"])), op=MPI.MAX):
        del markers["top"]  # a mesh without a flat top (e.g. a duct whose section ends in a corner)
    has_wall = msh.comm.allreduce(int(np.any(values == MARKERS["wall"])), op=MPI.MAX)
    if has_wall:
        markers["wall"] = MARKERS["wall"]
    pairs = tuple(PeriodicPair(ax, f"{ax}_max", f"{ax}_min", float(hi[AXES[ax]] - lo[AXES[ax]]))
                  for ax in periodic)
    return FluidDomain(msh, compat.facet_tags(msh, ext, values), markers, pairs, lo.copy(), hi.copy())


def vertex_layers(domain: FluidDomain) -> np.ndarray:
    """Layer edges [m] for the horizontal averages of a mesh read from a file: its distinct vertex
    heights, merged upward where a layer would hold no cell midpoint. A mesh built in layers (e.g. an
    extruded or stacked section) gets its own layers; collective."""
    msh, comm = domain.mesh, domain.comm
    tdim = msh.topology.dim
    ys = np.round(msh.geometry.x[:, 1], 12)
    edges = np.unique(np.concatenate(comm.allgather(np.unique(ys))))
    n_owned = compat.num_owned_cells(msh)
    mid = compat.compute_midpoints(msh, tdim, np.arange(n_owned, dtype=np.int32))[:, 1]
    counts = np.zeros(len(edges) - 1)
    comm.Allreduce(np.histogram(mid, bins=edges)[0].astype(float), counts, op=MPI.SUM)
    keep = np.concatenate([[True], counts > 0])      # drop the top edge of each empty layer ...
    keep[-1] = True                                  # ... but keep the domain's top
    return edges[keep]


_MESHIO_CELLS = {"tetra": "tetrahedron", "hexahedron": "hexahedron", "triangle": "triangle",
                 "quad": "quadrilateral"}


def read_meshio(path: str | Path, comm: MPI.Comm = MPI.COMM_WORLD, *, periodic=("x",)) -> FluidDomain:
    """A domain from a mesh file in any format meshio reads (e.g. ``meshes/*.msh``, ``.vtu``, ``.xdmf``).

    Rank 0 reads the file; the cells of the highest dimension (tetra, hexahedron, triangle or quad) make
    the mesh, the boundaries are tagged by position (:func:`tag_box_boundaries`: bed at the lowest y, top
    at the highest, the periodic faces on the bounding box, the rest no-slip walls); collective.
    """
    import meshio

    info = None
    cells = x = None
    if comm.rank == 0:
        m = meshio.read(str(path))
        blocks = [b for b in m.cells if b.type in _MESHIO_CELLS]
        if not blocks:
            info = ("error", f"{path}: no tetra, hexahedron, triangle or quad cells")
        else:
            top = max(blocks, key=lambda b: 3 if b.type in ("tetra", "hexahedron") else 2)
            cell = _MESHIO_CELLS[top.type]
            gdim = 3 if cell in ("tetrahedron", "hexahedron") else 2
            cells = np.concatenate([b.data for b in blocks if b.type == top.type]).astype(np.int64)
            x = np.asarray(m.points[:, :gdim], dtype=np.float64)
            info = ("ok", cell, gdim)
    info = comm.bcast(info, root=0)
    if info[0] == "error":
        raise ValueError(info[1])
    _, cell, gdim = info
    if comm.rank != 0:
        x = np.empty((0, gdim))
        cells = np.empty((0, 1), dtype=np.int64)
    msh = compat.create_mesh_from_arrays(comm, cells, x, cell)
    xg = msh.geometry.x[:, :gdim]
    lo = np.zeros(3)
    hi = np.zeros(3)
    big = np.full(gdim, np.inf)
    comm.Allreduce(xg.min(axis=0) if len(xg) else big, lo[:gdim], op=MPI.MIN)
    comm.Allreduce(xg.max(axis=0) if len(xg) else -big, hi[:gdim], op=MPI.MAX)
    axes = tuple(a for a in periodic if AXES[a] < gdim)
    return tag_box_boundaries(msh, lo, hi, periodic=axes)
