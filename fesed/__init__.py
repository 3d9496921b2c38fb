"""fesed: CFD-DEM for sediment transport (FEniCSx VANS fluid coupled to a Numba DEM).

``import fesed`` stays light; the scene layer (and with it the DEM engine ``fesed.dem``) loads on first
use of ``fesed.Scene``, ``fesed.SceneError`` or ``fesed.load_scene``, e.g.
``fesed.Scene.from_toml("bed-settle", overrides=["run.t_end=0.01"])``; the Python API (fesed.api,
fesed.results) on first use of its names:

    res = fesed.run("bed-settle", out="runs/bed", overrides=["run.t_end=0.01"])   # a RunResult
    res = fesed.read_run("runs/bed")                                                # the same, later
"""

import os as _os
import sys as _sys
from importlib import metadata as _metadata

# As ./run and ./test do: Numba's on-disk cache in the venv (the `fesed` entry point and `python -m fesed.cli`
# would otherwise cache beside the sources, where a cache written while dem/ was imported as a top-level
# `dem` cannot be loaded as fesed.dem). Numba reads it when first imported, which fesed does only later.
if _sys.prefix != _sys.base_prefix and "numba" not in _sys.modules:
    _os.environ.setdefault("NUMBA_CACHE_DIR", _os.path.join(_sys.prefix, "numba-cache"))

# Numba's OpenMP threads otherwise spin at every barrier (GNU libgomp's default): with threads = "auto" on
# a machine where other jobs hold a core, the spinning thread keeps its partner off the CPU and a 2-thread
# DEM step ran 7-10 x slower than one thread (bed-settle, 2 cores, load 5: 37-54 s against 5.0-5.7 s;
# passive: 5.4 s). A value set by the user wins. Read by libgomp when Numba first starts its threads.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:
    __version__ = _metadata.version("fesed")
except _metadata.PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0.1.0"

__all__ = ["RunFolderError", "RunResult", "Scene", "SceneError", "__version__", "load_plugin", "load_scene",
           "read_run", "run"]

_TABLES, _RESULTS = "fesed.scene.tables", "fesed.results"
_LAZY = {"Scene": _TABLES, "SceneError": _TABLES, "load_scene": _TABLES, "run": "fesed.api",
         "read_run": _RESULTS, "RunResult": _RESULTS, "RunFolderError": _RESULTS,
         "load_plugin": "fesed.plugins"}


def __getattr__(name: str):
    if name in _LAZY:
        from importlib import import_module

        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'fesed' has no attribute {name!r}")
