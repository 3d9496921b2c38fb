"""A run whose rank 1 raises mid-run (a bug, a full disk, a failing library call), as a program:
``mpirun -n 2 python failing_rank.py OUT``. The other rank waits in the step's collectives; the run must
end anyway, with the failing rank's traceback (tests/mpi/test_mpi_failures.py)."""
from __future__ import annotations

import sys

from mpi4py import MPI

import fesed.runs.dem_only
from fesed.cli import main


def fail_on_rank_1():
    original, calls = fesed.runs.dem_only.find_blow_up, {"n": 0}

    def check(dem, max_speed):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("injected failure on rank 1")
        return original(dem, max_speed)

    fesed.runs.dem_only.find_blow_up = check


if __name__ == "__main__":
    if MPI.COMM_WORLD.Get_rank() == 1:
        fail_on_rank_1()
    sys.exit(main(["run", "bed-settle", "--set", "particles.lattice.counts=[10,8,5]", "--set", "run.t_end=0.02",
                   "--no-progress", "--out", sys.argv[1]]))
