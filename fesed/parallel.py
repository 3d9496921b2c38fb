"""MPI for the scene runners: the communicator of a run, root-only I/O and global views of the particles.

``mpirun -n P fesed run SCENE`` starts P copies of the command; :func:`world` gives them MPI.COMM_WORLD
(None for a plain serial run, which then never imports mpi4py: a DEM-only run stays free of MPI). A DEM
with more than one rank is a :class:`fesed.dem.decomposition.DistributedDEM`; the helpers below take either
engine, so the runners have one code path:

* :func:`gather_particles` - per-particle arrays sorted by id on rank 0 (serial: the engine's own, sorted),
  with the ownership check (every particle owned once) of the distributed engine;
* :func:`on_root` - run a function (writing a file, making a folder) on rank 0 only and give every rank its
  result or re-raise its exception everywhere, so no rank is left waiting in a collective;
* :func:`allgather` / :func:`is_root` / :func:`bcast`;
* :func:`any_rank` - a flag (a stop request) or-ed over the ranks;
* :func:`reduce` - a number or array summed (or max / min) over the ranks, unchanged in serial;
* :func:`particle_values` - the arrays of one particle, by id, on every rank (e.g. grain 0's velocity);
* :func:`gather_contacts` - every touching pair once, by particle id, on rank 0.

Serial runs (comm None) make no MPI call through these helpers.

Collective rule: every rank calls these in the same order; only the bodies given to :func:`on_root` branch.
"""
from __future__ import annotations

import contextlib
import os
import sys

import numpy as np

_LAUNCHER_VARS = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS", "MV2_COMM_WORLD_SIZE")


def launched_size() -> int:
    """The process count an MPI launcher announced in the environment (1 without one)."""
    for var in _LAUNCHER_VARS:
        if os.environ.get(var, "").isdigit():
            return int(os.environ[var])
    return 1


@contextlib.contextmanager
def serial_mpi_defaults():
    """For the block: in a process no MPI launcher started, Open MPI's point-to-point layer "ob1" (no
    inter-process traffic to set up) instead of its probe of UCX, which costs ~0.2 s of MPI_Init
    (``from mpi4py import MPI``: 0.44 -> 0.21 s, best of 5 on this machine). Only where MPI is not yet
    initialised and OMPI_MCA_pml is not set; the variable is removed again after the block."""
    mine = (launched_size() <= 1 and "mpi4py.MPI" not in sys.modules and "OMPI_MCA_pml" not in os.environ)
    if mine:
        os.environ["OMPI_MCA_pml"] = "ob1"
    try:
        yield
    finally:
        if mine:
            os.environ.pop("OMPI_MCA_pml", None)


def world():
    """MPI.COMM_WORLD when this process is one of several MPI ranks, else None."""
    if launched_size() <= 1 and "mpi4py" not in sys.modules:
        return None
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    return comm if comm.Get_size() > 1 else None


def is_root(comm) -> bool:
    return comm is None or comm.Get_rank() == 0


def bcast(comm, value):
    return value if comm is None else comm.bcast(value, root=0)


def allgather(comm, value) -> list:
    return [value] if comm is None else comm.allgather(value)


def on_root(comm, func, *args, **kwargs):
    """func(*args, **kwargs) on rank 0; every rank returns its result, or raises its exception (same type,
    same message) if it raised one."""
    result, error = None, None
    if is_root(comm):
        try:
            result = func(*args, **kwargs)
        except Exception as e:  # noqa: BLE001 - re-raised below on every rank
            error = e
    if comm is not None:
        result, error = comm.bcast((result, error), root=0)
    if error is not None:
        with contextlib.suppress(AttributeError):
            error.on_every_rank = True  # (fesed.runs.control: every rank handles it at the same point)
        raise error
    return result


def reduce(comm, value, op: str = "sum"):
    """``value`` (a number or an array) summed, or its max / min (``op``), over the ranks of ``comm``, on
    every rank (collective); ``value`` itself for comm None. Sums over ranks add the ranks' partial sums:
    the result differs from a serial sum over the same items by round-off only."""
    if comm is None:
        return value
    from mpi4py import MPI

    mpi_op = {"sum": MPI.SUM, "max": MPI.MAX, "min": MPI.MIN}[op]
    if np.ndim(value) == 0:
        return comm.allreduce(value, op=mpi_op)
    arr = np.array(value, dtype=np.float64)
    comm.Allreduce(MPI.IN_PLACE, arr, op=mpi_op)
    return arr


def any_rank(comm, flag) -> bool:
    """Whether ``flag`` is true on any rank (collective; ``bool(flag)`` for comm None): e.g. a Ctrl-C
    that reached only some ranks stops all of them at the same chunk."""
    if comm is None:
        return bool(flag)
    from mpi4py import MPI

    return bool(comm.allreduce(bool(flag), op=MPI.LOR))


def comm_of(dem):
    """The communicator of a distributed engine, None for a serial one."""
    return getattr(dem, "comm", None)


def n_global(dem) -> int:
    return int(getattr(dem, "n_global", dem.n))


def gather_particles(dem, arrays: dict, root_only: bool = True) -> dict | None:
    """``arrays`` (name -> per-particle (n, ...) of the owned rows) plus "ids" of all particles: for a
    distributed engine gathered and sorted by id, on rank 0 (on every rank with root_only=False; None on the
    others), collective, with the check that every particle is owned exactly once (OwnershipError on every
    rank otherwise); for a serial engine the arrays as they are (its rows never change order; a scene's ids
    are its row numbers)."""
    if hasattr(dem, "gather"):
        return dem.gather(arrays, root=0 if root_only else None)
    return {"ids": np.asarray(dem.ids), **{k: np.asarray(v) for k, v in arrays.items()}}


def particle_values(dem, pid: int, arrays: dict) -> dict | None:
    """Row ``pid`` (a particle id) of each per-particle array (name -> (n, ...) of the owned rows), on
    every rank: from the rank that owns it (collective for a distributed engine); None if no rank has it.
    Serial: the row whose id is ``pid`` (a scene's ids are its row numbers)."""
    ids = np.asarray(dem.ids)
    here = np.flatnonzero(ids == pid)
    mine = {k: np.array(np.asarray(v)[here[0]]) for k, v in arrays.items()} if here.size else None
    comm = comm_of(dem)
    if comm is None:
        return mine
    found = [m for m in comm.allgather(mine) if m is not None]
    return found[0] if found else None


def gather_contacts(dem):
    """Every touching pair once (``dem.contacts()``: ids i, j, normal force on i [N], overlap [m]), on
    rank 0 (None on the others; collective for a distributed engine, whose ranks list each pair that
    crosses a rank boundary once, from the side of the smaller id). Distributed: the pairs oriented with
    the smaller id as i (the force negated where flipped) and sorted by (i, j), so that the list does not
    depend on the rank count. Serial: ``dem.contacts()`` as it is."""
    comm = comm_of(dem)
    if comm is None:
        return dem.contacts()
    dem.refresh_ghosts()  # the neighbours' rows at the owners' current velocities (collective)
    c = dem.contacts()
    parts = comm.gather((np.asarray(c.i, np.int64), np.asarray(c.j, np.int64), np.asarray(c.normal_force),
                         np.asarray(c.overlap)), root=0)
    if parts is None:
        return None
    i, j, fn, ov = (np.concatenate([p[k] for p in parts]) for k in range(4))
    fn = fn.reshape(-1, 3)
    flip = j < i
    i, j = np.where(flip, j, i), np.where(flip, i, j)
    fn = np.where(flip[:, None], -fn, fn)
    order = np.lexsort((j, i))
    return type(c)(i[order], j[order], fn[order], ov[order])
