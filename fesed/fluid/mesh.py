"""Fluid domains: the graded periodic channel, meshes read with meshio, and their boundary markers.

A :class:`FluidDomain` is a DOLFINx mesh with facet tags, a name -> marker map and the periodic pairs:

* ``bed`` (y = y_min) and ``wall`` (any other solid boundary): no-slip, u = 0;
* ``top`` (y = y_max): free slip, u_y = 0 and no shear;
* ``x_min``/``x_max`` (and ``z_min``/``z_max`` in 3D): periodic pairs, the ``*_max`` side slave to ``*_min``.

Geometric tests use a tolerance of 1e-9 times the domain size.
"""

from __future__ import annotations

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
    """

    mesh: object
    facet_tags: object
    markers: dict[str, int]
    periodic: tuple[PeriodicPair, ...] = ()
    lo: np.ndarray = field(default_factory=lambda: np.zeros(3))
    hi: np.ndarray = field(default_factory=lambda: np.ones(3))
    layer_edges: np.ndarray | None = None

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


def build_channel(cfg: ChannelConfig, comm: MPI.Comm = MPI.COMM_WORLD) -> FluidDomain:
    """The periodic channel of ``cfg``: box mesh, vertical grading toward the bed, boundary tags;
    collective."""
    H = cfg.height
    if cfg.dim == 2:
        lo, hi, n = [0.0, 0.0], [cfg.length, H], [cfg.nx, cfg.ny]
    else:
        lo, hi, n = [0.0, 0.0, 0.0], [cfg.length, H, cfg.depth], [cfg.nx, cfg.ny, cfg.nz]
    msh = compat.create_box_mesh(comm, lo, hi, n, cfg.cell)
    x = msh.geometry.x
    x[:, 1] = H * graded_coordinates(np.clip(x[:, 1] / H, 0.0, 1.0), cfg.ny, cfg.grading)
    lo3, hi3 = np.zeros(3), np.zeros(3)
    lo3[: cfg.dim], hi3[: cfg.dim] = lo, hi
    axes = ("x",) if cfg.dim == 2 else ("x", "z")
    domain = tag_box_boundaries(msh, lo3, hi3, periodic=axes)
    domain.layer_edges = layer_edges(H, cfg.ny, cfg.grading)
    return domain


def tag_box_boundaries(msh, lo: np.ndarray, hi: np.ndarray, periodic=("x",)) -> FluidDomain:
    """Tag the exterior facets of a mesh inside the box [lo, hi] by position; collective.

    Facets on y = lo_y -> ``bed``, y = hi_y -> ``top``, on the faces of the periodic axes -> ``x_min`` ...
    ``z_max``; any other exterior facet -> ``wall``.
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
    has_wall = msh.comm.allreduce(int(np.any(values == MARKERS["wall"])), op=MPI.MAX)
    if has_wall:
        markers["wall"] = MARKERS["wall"]
    pairs = tuple(PeriodicPair(ax, f"{ax}_max", f"{ax}_min", float(hi[AXES[ax]] - lo[AXES[ax]]))
                  for ax in periodic)
    return FluidDomain(msh, compat.facet_tags(msh, ext, values), markers, pairs, lo.copy(), hi.copy())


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
