"""Start-up (issue 21): what a short run imports and which caches and MPI settings it starts with."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from fesed import parallel


def _python(code: str, **env) -> str:
    base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "OMPI_MCA_pml")}
    return subprocess.run([sys.executable, "-c", code], env={**base, **env}, check=True, capture_output=True,
                          text=True).stdout.strip()


def test_fluid_scene_imports_no_numba_nor_meshio():
    """Loading and checking a fluid-only scene (what `fesed run stokes-layer` does before its solver)
    imports neither Numba (the DEM kernels) nor meshio (particle snapshots)."""
    out = _python("import sys, fesed.cli; from fesed.scene.tables import load_scene; "
                  "from fesed.scene.fluid_derived import derive_fluid; derive_fluid(load_scene('stokes-layer')); "
                  "print(sorted(m for m in ('numba', 'meshio', 'fesed.dem.engine') if m in sys.modules))")
    assert out == "[]"


def test_dem_names_still_load_on_use():
    out = _python("import fesed.dem as d; from fesed.dem import DEM, lattice_positions; "
                  "print(DEM.__module__, lattice_positions.__module__, 'slab_mean' in dir(d))")
    assert out == "fesed.dem.engine fesed.dem.build True"
    with pytest.raises(subprocess.CalledProcessError):
        _python("import fesed.dem as d; d.no_such_name")


def test_numba_cache_in_the_venv_by_default():
    out = _python("import os, sys, fesed; print(os.environ.get('NUMBA_CACHE_DIR'), sys.prefix)")
    cache, prefix = out.split()
    if prefix == sys.base_prefix:
        pytest.skip("not run from a virtual environment")
    assert cache == os.path.join(prefix, "numba-cache")
    assert _python("import os, fesed; print(os.environ['NUMBA_CACHE_DIR'])", NUMBA_CACHE_DIR="/x") == "/x"


@pytest.mark.parametrize("env, inside", [({}, "ob1"), ({"OMPI_MCA_pml": "ucx"}, "ucx"),
                                         ({"OMPI_COMM_WORLD_SIZE": "2"}, None)])
def test_serial_mpi_defaults(monkeypatch, env, inside):
    """ob1 for a process no launcher started, unless OMPI_MCA_pml is set; removed after the block."""
    for var in ("OMPI_MCA_pml", *parallel._LAUNCHER_VARS):
        monkeypatch.delenv(var, raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    monkeypatch.delitem(sys.modules, "mpi4py.MPI", raising=False)  # as before MPI_Init
    with parallel.serial_mpi_defaults():
        assert os.environ.get("OMPI_MCA_pml") == inside
    assert os.environ.get("OMPI_MCA_pml") == env.get("OMPI_MCA_pml")
