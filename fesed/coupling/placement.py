"""Where the grains are relative to the fluid mesh: positions wrapped into the periodic box, the faces a
reflected grain is mirrored across, and the checks that a slab-decomposed DEM and a slab-partitioned fluid
mesh agree.

MPI, the 2D/3D channel: the mesh partitioned in the DEM's x slabs (``fesed.fluid.mesh.x_slab_partition``:
rank r owns the cell columns of its slab and holds the columns within the DEM skin beyond each face,
periodically across the x faces, as ghost cells; the DEM built with the same fixed cuts,
``DistributedDEM(cuts=...)``, as :func:`fesed.runs.coupled.build_simulation` does). A grain moves less than
half the skin out of its slab between two migrations, so every rank's grains lie in its local cells: they are
located on the rank's part of the global lattice (``fesed.coupling.locate``, -1 elsewhere; a grain in no local cell
stops the run with an error), deposited into the local dofs of owned and ghost cells and the ghost rows
summed into their owners (``Averager.distributed_particles``), the fields evaluated there (their ghost
values updated after each solve); sums over grains are allreduced as for the column, integrals over the
fluid (momentum, implicit drag) assembled over the owned cells and allreduced. A checkpoint adds each rank's
fluid arrays with a key of its part of the mesh (``VANSSolver.get_state``): it restarts on as many ranks.
"""
from __future__ import annotations

import numpy as np


def wrapped_positions(dem) -> np.ndarray:
    """dem.x [m] with the periodic axes wrapped into the box. The DEM wraps only at neighbour-list rebuilds,
    so between them a grain that crossed a periodic face sits outside the box; a locator that is not
    periodic along that axis (the 1DV column along y) would miss it and drop it from the deposit."""
    x, lo, hi = dem.x, dem.lo, dem.hi
    axes = [a for a in range(3) if dem.periodic[a] and (np.any(x[:, a] < lo[a]) or np.any(x[:, a] >= hi[a]))]
    if not axes:
        return x
    x = x.copy()
    for a in axes:
        x[:, a] = lo[a] + np.mod(x[:, a] - lo[a], hi[a] - lo[a])
    return x


def located_box(locator) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) [m] (3,) of the fluid mesh along the particle axes it bounds (its non-periodic located
    axes; -inf / +inf along the others): the faces a reflected grain is mirrored across."""
    lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
    for a, ax in enumerate(locator.axes):
        if not locator.periodic[a]:
            lo[ax], hi[ax] = locator.lo[a], locator.hi[a]
    return lo, hi


def check_slabs(fluid, dem) -> None:
    """ValueError (on every rank) unless the fluid's mesh (a :class:`~fesed.coupling.protocol.SlabFluid`)
    is partitioned in the DEM's x slabs over the same ranks (fesed.fluid.mesh.x_slab_partition,
    DistributedDEM(cuts=...))."""
    cuts = fluid.x_cuts
    comm = dem.comm
    if cuts is None or fluid.comm.Get_size() != comm.Get_size():
        raise ValueError("a distributed DEM with the channel needs the channel mesh partitioned in x slabs "
                         "over the DEM's ranks (build it within fesed.fluid.mesh.x_slab_partition, as "
                         "fesed.runs.coupled.build_simulation does)")
    mine = np.asarray(dem.cuts[1:-1], dtype=float)
    tol = 1e-12 * float(cuts[-1] - cuts[0])
    if not np.allclose(mine, np.asarray(cuts[1:-1], dtype=float), rtol=0.0, atol=tol):
        raise ValueError(f"the DEM's slab cuts {mine.tolist()} differ from the channel mesh's "
                         f"{np.asarray(cuts[1:-1]).tolist()} (give the DEM the mesh's cuts: "
                         f"DistributedDEM(cuts=...))")


def check_local(loc, dem, comm) -> None:
    """RuntimeError on every rank if a rank's grain inside the channel lies in none of its local cells (it
    moved farther out of its slab than the ghost columns reach)."""
    from mpi4py import MPI

    missing = int(comm.allreduce(loc.n_not_local, op=MPI.SUM))
    if missing:
        raise RuntimeError(f"coupled channel under MPI: {missing} grain(s) in no local cell of their rank's "
                           f"mesh (farther from their slab than the ghost cell columns; x slab cuts "
                           f"{np.asarray(dem.cuts).tolist()})")
