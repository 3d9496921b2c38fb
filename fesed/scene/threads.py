"""Thread counts: how many Numba threads this process may start, what ``dem.threads`` /
``coupling.threads`` = "auto" means here, and the check of a scene's counts against the machine."""

from __future__ import annotations

import os

from fesed.scene.schema import AUTO, Interval, out_of_range


def available_threads() -> tuple[int, str]:
    """How many Numba threads this process may start, and where that number comes from: NUMBA_NUM_THREADS
    when set (Numba's pool size, which it refuses to exceed), else the cores this process may run on
    (os.sched_getaffinity: a batch system's or taskset's share, not the machine's total)."""
    env = os.environ.get("NUMBA_NUM_THREADS", "").strip()
    if env.isdigit() and int(env) >= 1:
        return int(env), f"NUMBA_NUM_THREADS = {env}"
    return _affinity(), f"{_affinity()} core(s) available to this process"


def _affinity() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no sched_getaffinity (macOS)
        return os.cpu_count() or 1


def _node_ranks() -> int:
    """MPI ranks started on this node, as the launcher announces them (1 without one)."""
    for var in ("OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS", "MV2_COMM_WORLD_LOCAL_SIZE"):
        if os.environ.get(var, "").isdigit():
            return int(os.environ[var])
    from fesed.parallel import launched_size

    return launched_size()


def resolve_threads(value: int | str) -> int:
    """The thread count a ``dem.threads`` / ``coupling.threads`` value means in this process.

    An integer is itself. "auto" is :func:`available_threads`, and under mpirun that divided among the
    ranks started on this node (at least 1): 2 ranks on 2 cores run one thread each instead of four threads
    fighting for two cores. (A rank that mpirun binds to one core sees one core already; the division then
    errs on the side of fewer threads, never more.)"""
    if value != AUTO:
        return int(value)
    return max(1, available_threads()[0] // _node_ranks())


def check_threads(scene) -> list[str]:
    """dem.threads and coupling.threads within [1, available threads]: more would make Numba fail mid-run.
    The one place where thread counts meet the machine: "auto" is resolved by :func:`resolve_threads`."""
    n, source = available_threads()
    keys = []
    if scene.dem is not None:
        keys.append(("dem.threads", scene.dem.threads))
    if scene.coupling is not None:
        keys.append(("coupling.threads", scene.coupling.threads))
    return [out_of_range(key, value, Interval(1, n), None, f"{source}; Numba cannot start more threads")
            for key, value in keys if value != AUTO and value > n]

