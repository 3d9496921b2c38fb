"""Horizontal (layer) averages of fluid fields in a layered channel.

The mean of f over layer j, y_j < y < y_(j+1), is int_layer f dx / |layer|: each owned cell's integral
(a DG0 vector) is added to the layer holding the cell's midpoint, summed over ranks. For the graded box
channel the layers are exactly the mesh's cell layers, and ``y`` holds their centre heights.
"""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.fluid.mesh import FluidDomain


class HorizontalAverager:
    """Layer averages over a :class:`FluidDomain` with ``layer_edges``; every method is collective.

    Attributes
    ----------
    y: cell-centre heights of the layers [m].
    volume: volume (area in 2D) of each layer [m^3].
    """

    def __init__(self, domain: FluidDomain, edges: np.ndarray | None = None):
        edges = domain.layer_edges if edges is None else np.asarray(edges, dtype=float)
        if edges is None or len(edges) < 2:
            raise ValueError("HorizontalAverager needs the layer edges of the domain (a layered channel)")
        msh = domain.mesh
        self.comm = domain.comm
        self.edges = edges
        self.y = 0.5 * (edges[1:] + edges[:-1])
        tdim = msh.topology.dim
        n_owned = compat.num_owned_cells(msh)
        mid = compat.compute_midpoints(msh, tdim, np.arange(n_owned, dtype=np.int32))
        self._layer = np.clip(np.searchsorted(edges, mid[:, 1]) - 1, 0, len(self.y) - 1)
        self._D = compat.dg0_space(msh)
        self._dofs = np.asarray(self._D.dofmap.list.array, dtype=np.int64).reshape(-1)[:n_owned]
        self._w = ufl.TestFunction(self._D)
        self._forms: dict[int, tuple[object, fem.Form]] = {}
        self.volume = self._layer_sums(self._compiled(1.0 + 0.0 * ufl.SpatialCoordinate(msh)[0]))

    def _compiled(self, expr):
        key = id(expr)
        if key not in self._forms:
            self._forms[key] = (expr, fem.form(expr * self._w * ufl.dx))
        return self._forms[key][1]

    def _layer_sums(self, form) -> np.ndarray:
        cell_integrals = compat.assemble_local_vector(form)[self._dofs]
        local = np.bincount(self._layer, weights=cell_integrals, minlength=len(self.y))
        total = np.zeros_like(local)
        self.comm.Allreduce(local, total, op=MPI.SUM)
        return total

    def average(self, expr) -> np.ndarray:
        """Layer means of a scalar UFL expression (e.g. ``u[0]``); its form is compiled on first use."""
        return self._layer_sums(self._compiled(expr)) / self.volume


class ProfileRecorder:
    """Collects layer-averaged profiles over time: ``profiles`` = {"y": (ny,), "t": (nt,), name: (nt, ny)}."""

    def __init__(self, averager: HorizontalAverager, fields: dict[str, object]):
        self.averager = averager
        self.fields = dict(fields)
        self.t: list[float] = []
        self.rows: dict[str, list[np.ndarray]] = {name: [] for name in self.fields}

    def sample(self, t: float) -> None:
        """Append the layer averages at time t [s]; collective."""
        self.t.append(float(t))
        for name, expr in self.fields.items():
            self.rows[name].append(self.averager.average(expr))

    @property
    def profiles(self) -> dict[str, np.ndarray]:
        out = {"y": self.averager.y.copy(), "t": np.asarray(self.t)}
        n = len(self.averager.y)
        for name, rows in self.rows.items():
            out[name] = np.asarray(rows).reshape(len(rows), n)
        return out


def dof_height_mean(func) -> tuple[np.ndarray, np.ndarray]:
    """(y, values) of a scalar field, or of the x component of a vector one, averaged over the dofs at
    each height (1DV: one dof per height; channel: the horizontal average over the dofs at a height). On a
    distributed mesh over every rank's owned dofs (collective; the same on every rank)."""
    V = func.function_space
    comm = V.mesh.comm
    coords = V.tabulate_dof_coordinates()
    bs = V.dofmap.index_map_bs
    values = np.asarray(func.x.array).reshape(-1, bs)[:, 0]
    y = np.round(coords[:, 1] if coords[:, 1].any() else coords[:, 0], 12)
    if comm.Get_size() == 1:
        heights, inverse = np.unique(y, return_inverse=True)
        return heights, np.bincount(inverse, weights=values) / np.bincount(inverse)
    owned = V.dofmap.index_map.size_local
    y, values = y[:owned], values[:owned]
    is_2d = comm.allreduce(bool(coords[:, 1].any()), op=MPI.LOR)
    if not is_2d:  # (a rank whose dofs all lie at y = 0 took the x coordinates)
        y = np.round(coords[:owned, 0], 12)
    heights = np.unique(np.concatenate(comm.allgather(np.unique(y))))
    inverse = np.searchsorted(heights, y)
    sums = np.bincount(inverse, weights=values, minlength=len(heights))
    counts = np.bincount(inverse, minlength=len(heights)).astype(float)
    sums, counts = comm.allreduce(sums, op=MPI.SUM), comm.allreduce(counts, op=MPI.SUM)
    return heights, sums / counts
