"""A channel flow stored as nodal values on its box's rectilinear node grid, and read back onto any grid.

A checkpoint (``get_state``) restarts the very same run: same mesh, elements, scheme and partition. This
file format is for a *field*: e.g. a developed turbulent state that starts an LES on another grid, scheme
or rank count (as OpenFOAM's ``mapFields``), or a test fixture of a few hundred kB.

Format (npz): ``x``, ``y``, ``z`` the sorted node coordinates per direction [m], ``u`` (nx, ny, nz, 3)
velocity [m/s], optionally ``k`` (its own axes ``kx``, ``ky``, ``kz``) SGS kinetic energy [m^2/s^2], and
``meta`` (a JSON string: grid, time, nu, how it was made). The velocity dofs of a structured channel mesh
(P1 or P2, hexahedra or their tetrahedra) lie on such a tensor grid; reading interpolates trilinearly,
which is exact at the stored nodes and for fields linear in each direction.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import RegularGridInterpolator

_DIGITS = 10  # coordinates are grouped after rounding to this many decimals (mesh round-off apart)


def _gather_nodal(f, comm) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
    """(coordinates (n, 3), values (n, bs)) of a Lagrange Function's owned dofs, on rank 0."""
    V = f.function_space
    bs = V.dofmap.index_map_bs
    n_owned = V.dofmap.index_map.size_local
    x = V.tabulate_dof_coordinates()[:n_owned]
    vals = f.x.array[: n_owned * bs].reshape(n_owned, bs)
    xs, vs = comm.gather(x, root=0), comm.gather(vals, root=0)
    if comm.rank != 0:
        return None, None
    return np.concatenate(xs), np.concatenate(vs)


def _tensor_grid(x: np.ndarray, vals: np.ndarray):
    """Sorted unique coordinates per direction and the values on that tensor grid (ValueError if the
    points are not one)."""
    xr = np.round(x, _DIGITS)
    axes, index = [], []
    for d in range(3):
        _, inv = np.unique(xr[:, d], return_inverse=True)
        axes.append(x[:, d][np.unique(inv, return_index=True)[1]])
        index.append(inv)
    shape = tuple(len(a) for a in axes)
    grid = np.full(shape + (vals.shape[1],), np.nan)
    grid[index[0], index[1], index[2]] = vals
    if len(x) != np.prod(shape) or np.isnan(grid).any():
        raise ValueError(f"the dofs ({len(x)} points, axes {shape}) do not fill a tensor grid once each: "
                         "only structured box meshes (e.g. P1, or Q2 on hexahedra) can be stored as nodal "
                         "states")
    return axes, grid


def write_nodal_state(solver, path: str | Path, meta: dict | None = None) -> None:
    """Store the solver's velocity (and k_sgs, if it has one) at time solver.t [s] (collective; rank 0
    writes). The velocity and k spaces must be Lagrange spaces of a structured box mesh."""
    comm = solver.comm
    xu, u = _gather_nodal(solver.u, comm)
    xk, k = _gather_nodal(solver.k_sgs, comm) if getattr(solver, "k_sgs", None) is not None else (None, None)
    if comm.rank != 0:
        return
    axes, ug = _tensor_grid(xu, u)
    out = {"x": axes[0], "y": axes[1], "z": axes[2], "u": ug}
    if k is not None:
        kaxes, kg = _tensor_grid(xk, k)
        out.update(kx=kaxes[0], ky=kaxes[1], kz=kaxes[2], k=kg[..., 0])
    info = {"t": float(solver.t), "nodes": list(ug.shape[:3]), "ranks_written_from": comm.size,
            **(meta or {})}
    np.savez_compressed(path, meta=json.dumps(info), **out)


@dataclass
class NodalState:
    """A stored field: trilinear interpolants of u and (if stored) k. No periodic wrap-around is needed:
    the stored grid includes both periodic faces."""

    axes: tuple[np.ndarray, np.ndarray, np.ndarray]
    u: np.ndarray
    k_axes: tuple | None = None
    k: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def _points(self, x: np.ndarray, axes) -> np.ndarray:
        """Points (3, n) -> (n, 3), clipped into the stored box (round-off at its faces)."""
        p = np.array(x[:3].T, dtype=float)
        for d in range(3):
            p[:, d] = np.clip(p[:, d], axes[d][0], axes[d][-1])
        return p

    def velocity(self, x: np.ndarray) -> np.ndarray:
        """u [m/s] at points x (3, n) -> (3, n) (a callable for Function.interpolate)."""
        ip = RegularGridInterpolator(self.axes, self.u, method="linear")
        return ip(self._points(x, self.axes)).T

    def k_sgs(self, x: np.ndarray) -> np.ndarray:
        """k [m^2/s^2] at points x (3, n) -> (n,) (KeyError if the state has none)."""
        if self.k is None:
            raise KeyError("this nodal state has no k_sgs")
        ip = RegularGridInterpolator(self.k_axes, self.k, method="linear")
        return ip(self._points(x, self.k_axes))


def read_nodal_state(path: str | Path) -> NodalState:
    with np.load(path) as z:
        k_axes = (z["kx"], z["ky"], z["kz"]) if "k" in z.files else None
        return NodalState(axes=(z["x"], z["y"], z["z"]), u=np.array(z["u"]), k_axes=k_axes,
                          k=np.array(z["k"]) if "k" in z.files else None, meta=json.loads(str(z["meta"])))


def start_from_nodal_state(solver, state: NodalState, t0: float | None = None) -> None:
    """Initialize the solver from a stored field: u interpolated onto its velocity space, k_sgs onto each
    k level when both have it (else the solver's k_init), t0 (default the stored time) [s]. The first step
    then starts as from any initial field (BDF1 / Adams-Bashforth 1)."""
    solver.initialize(state.velocity, t0=float(state.meta.get("t", 0.0) if t0 is None else t0))
    if state.k is not None and getattr(solver, "k_sgs", None) is not None:
        for level in (solver.k_sgs, solver.k_n, solver.k_nm1):
            level.interpolate(state.k_sgs)
            level.x.array[:] = np.maximum(level.x.array, 0.0)
            level.x.scatter_forward()


__all__ = ["NodalState", "read_nodal_state", "start_from_nodal_state", "write_nodal_state"]
