"""MPI for the scene runners: the communicator of a run, root-only I/O and global views of the particles.

``mpirun -n P fesed run SCENE`` starts P copies of the command; :func:`world` gives them MPI.COMM_WORLD
(None for a plain serial run, which then never imports mpi4py: a DEM-only run stays free of MPI). A DEM
with more than one rank is a :class:`fesed.dem.decomposition.DistributedDEM`; the helpers below take either
engine, so the runners have one code path:

* :func:`gather_particles` - per-particle arrays sorted by id on rank 0 (serial: the engine's own, sorted),
  with the ownership check (every particle owned once) of the distributed engine;
* :func:`on_root` - run a function (writing a file, making a folder) on rank 0 only and give every rank its
  result or re-raise its exception everywhere, so no rank is left waiting in a collective;
* :func:`allgather` / :func:`is_root` / :func:`bcast`.

Collective rule: every rank calls these in the same order; only the bodies given to :func:`on_root` branch.
"""
from __future__ import annotations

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
        raise error
    return result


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
