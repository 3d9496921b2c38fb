"""Helpers of the MPI tests: each test starts `mpirun -n P` in a subprocess with a timeout."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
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
    """run(nranks, args, timeout, env, check) -> CompletedProcess of `mpirun -n nranks --oversubscribe args`
    (or of `args` directly for one rank), failing unless it exits 0 (check=False: any status); skips where
    mpirun is missing."""
    exe = shutil.which("mpirun")
    if exe is None:
        pytest.skip("mpirun not found (openmpi-bin)")

    def run(nranks: int, args: list[str], timeout: float = 120.0, env: dict | None = None,
            check: bool = True):
        cmd = [exe, "-n", str(nranks), "--oversubscribe", *args] if nranks > 1 else list(args)
        out = subprocess.run(cmd, cwd=REPO, env={**mpi_env(), **(env or {})}, capture_output=True, text=True,
                             timeout=timeout)
        assert out.returncode == 0 or not check, (f"{' '.join(cmd)} failed ({out.returncode}):\n"
                                                  f"{out.stdout[-3000:]}\n{out.stderr[-3000:]}")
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


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc/*/stat)."""
    out = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            stat = (p / "stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(p.name))
    return out


@pytest.fixture(scope="session")
def mpirun_interrupted():
    """run(nranks, args, ready, timeout, via_mpirun) -> CompletedProcess: `mpirun -n nranks --oversubscribe
    args`, and once ``ready()`` is true (e.g. the run has written a checkpoint) a SIGINT to every rank, or
    with ``via_mpirun`` a SIGUSR1 to mpirun, which forwards it to every rank (a Ctrl-C to mpirun would kill
    the ranks 1 s after its SIGTERM); the ranks stop at the same chunk (fesed.parallel.any_rank). Fails if
    the command ends before that."""
    exe = shutil.which("mpirun")
    if exe is None:
        pytest.skip("mpirun not found (openmpi-bin)")

    def run(nranks: int, args: list[str], ready, timeout: float = 180.0, via_mpirun: bool = False):
        cmd = [exe, "-n", str(nranks), "--oversubscribe", *args]
        proc = subprocess.Popen(cmd, cwd=REPO, env=mpi_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        t0 = time.monotonic()
        try:
            while not ready():
                assert proc.poll() is None, f"{' '.join(cmd)} ended before it was interrupted"
                assert time.monotonic() - t0 < timeout, f"not ready to interrupt after {timeout} s"
                time.sleep(0.02)
            ranks = _children(proc.pid)
            assert len(ranks) == nranks, ranks
            if via_mpirun:
                os.kill(proc.pid, signal.SIGUSR1)
            else:
                for pid in ranks:
                    os.kill(pid, signal.SIGINT)
            out, err = proc.communicate(timeout=timeout)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        return subprocess.CompletedProcess(cmd, proc.returncode, out, err)

    return run
