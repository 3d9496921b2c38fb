"""Helpers of the MPI tests: each test starts `mpirun -n P` in a subprocess with a timeout."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent


def mpi_env() -> dict:
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", str(REPO / ".venv" / "numba-cache"))
    if hasattr(os, "geteuid") and os.geteuid() == 0:  # containers run as root; Open MPI refuses by default
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    # ranks that wait give the core away (the test machine is shared and has few cores)
    env.setdefault("OMPI_MCA_mpi_yield_when_idle", "1")
    return env


@pytest.fixture(scope="session")
def mpirun():
    """run(nranks, args, timeout) -> CompletedProcess of `mpirun -n nranks --oversubscribe args` (or of
    `python args` directly for one rank); skips where mpirun is missing."""
    exe = shutil.which("mpirun")
    if exe is None:
        pytest.skip("mpirun not found (openmpi-bin)")

    def run(nranks: int, args: list[str], timeout: float = 120.0, env: dict | None = None):
        cmd = [exe, "-n", str(nranks), "--oversubscribe", *args] if nranks > 1 else list(args)
        out = subprocess.run(cmd, cwd=REPO, env={**mpi_env(), **(env or {})}, capture_output=True, text=True,
                             timeout=timeout)
        assert out.returncode == 0, (f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stdout[-3000:]}\n"
                                     f"{out.stderr[-3000:]}")
        return out

    return run


@pytest.fixture(scope="session")
def python() -> str:
    return sys.executable


@pytest.fixture(scope="session")
def fesed_exe() -> str:
    exe = Path(sys.executable).with_name("fesed")
    if not exe.exists():
        pytest.skip(f"{exe} not installed")
    return str(exe)
