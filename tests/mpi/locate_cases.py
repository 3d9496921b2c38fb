"""Particle location on a distributed mesh, run as a program (``mpirun -n P python locate_cases.py OUT``):
a periodic 3D box of hexahedra and one of tetrahedra, partitioned by DOLFINx's graph partitioner (cells of
each rank scattered, not slabs), 3000 points drawn with one seed on every rank (some above the box, some
outside the periodic x and z ranges, some on the inner lattice faces). Each rank locates them with the
structured locator and with the bounding-box tree (``make_locator(..., distributed=True)``). Rank 0 writes
OUT (.json): per rank and locator the points found in a local cell, found in an owned cell, outside the
domain and not local; the points the two locators put in different cells and the largest difference of
the reference coordinates of the others; the largest distance between a found point and x0 + J X of its
cell's map, and how far X lies outside the reference cell."""
from __future__ import annotations

import json
import sys

import numpy as np
from mpi4py import MPI

from fesed import dolfinx_compat as compat
from fesed.coupling.locate import NotStructuredError, make_locator

COMM = MPI.COMM_WORLD
LO, HI, N = np.zeros(3), np.array([4e-3, 2e-3, 3e-3]), (8, 4, 6)


def points(rng: np.random.Generator, n: int) -> np.ndarray:
    x = rng.uniform(-0.5, 1.5, size=(n, 3)) * HI  # x, z beyond the box: periodic images
    x[:, 1] = rng.uniform(-0.1, 1.2, size=n) * HI[1]  # 10 % below, 20 % above: outside
    k = n // 10  # points on the inner lattice faces (ties between cells, ranks)
    x[:k, 0] = rng.integers(1, N[0], size=k) * HI[0] / N[0]
    return x


def summary(loc, n_owned: int) -> dict:
    found = loc.cells >= 0
    mine = found & (loc.cells < n_owned)
    return {"found": int(found.sum()), "owned": int(mine.sum()), "outside": int(loc.n_outside),
            "not_local": int(loc.n_not_local), "owned_mask": mine.astype(int).tolist()}


def case(cell: str, rng) -> dict:
    """The tree always; the structured locator where the rank's cells fill whole lattice cells (hexahedra;
    the partitioner may split a cube's six tetrahedra between ranks: then only the tree applies)."""
    msh = compat.create_box_mesh(COMM, LO, HI, N, cell)
    n_owned = msh.topology.index_map(msh.topology.dim).size_local
    x = points(rng, 3000)
    tree = make_locator(msh, periodic="xz", structured=False, distributed=True).locate(x)
    out = {"tree": summary(tree, n_owned)}
    try:
        structured = make_locator(msh, periodic="xz", structured=True, distributed=True).locate(x)
    except NotStructuredError:
        structured = None
    out["structured_on_every_rank"] = all(COMM.allgather(structured is not None))
    if out["structured_on_every_rank"]:
        out["structured"] = summary(structured, n_owned)
        both = (structured.cells >= 0) & (tree.cells >= 0)
        same = structured.cells == tree.cells
        out["other_cell"] = np.flatnonzero(~same).tolist()  # (ties on faces may go either way)
        out["X_diff"] = float(np.abs(structured.X[both & same] - tree.X[both & same]).max(initial=0.0))
    # the map of each found point's cell takes X back to the (wrapped) point, X in the reference cell
    md, hit = tree.mesh_data, tree.cells >= 0
    xw = x.copy()
    for ax in (0, 2):
        xw[:, ax] = LO[ax] + np.mod(x[:, ax] - LO[ax], HI[ax] - LO[ax])
    c, X = tree.cells[hit], tree.X[hit]
    back = md.x0[c] + np.einsum("pij,pj->pi", np.linalg.inv(md.K[c]), X)
    out["map_err"] = float(np.abs(back - xw[hit]).max(initial=0.0))
    outside_ref = -X.min(initial=0.0) if cell == "hexahedron" else max(-X.min(initial=0.0), X.sum(axis=1).max(initial=0.0) - 1)
    out["X_outside_ref"] = float(max(outside_ref, X.max(initial=0.0) - 1))
    return out


def main(path: str) -> None:
    res = {}
    for cell in ("hexahedron", "tetrahedron"):
        res[cell] = case(cell, np.random.default_rng(7))
    parts = COMM.gather(res, root=0)
    if COMM.rank == 0:
        with open(path, "w") as f:
            json.dump({"size": COMM.size, "ranks": parts}, f)


if __name__ == "__main__":
    main(sys.argv[1])
