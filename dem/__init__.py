"""fesed.dem: soft-sphere DEM engine in Numba (linear spring-dashpot or Hertz-Mindlin with tangential
history, Coulomb friction, rotation, plane walls, periodic ghosts, Verlet lists). Knows nothing of DOLFINx."""
if __name__ != "fesed.dem":
    # Numba's on-disk cache records the module name; kernels cached under another name break fesed.dem.
    raise ImportError(f"import the DEM engine as fesed.dem, not as {__name__!r}")
# The names below load on first use (PEP 562), so that importing fesed.dem.params (the scene checks do)
# does not import Numba and the kernels: a fluid-only run never needs them.
_WHERE = {"hexagonal_layer": "build", "lattice_positions": "build", "DEM": "engine", "Contacts": "engine",
          "TimeStepError": "engine", "slab_mean": "measure", "slab_solid_fraction": "measure",
          "ContactParams": "params", "PlaneWall": "params", "contact_time": "params",
          "damping_ratio": "params",
          "max_steps_fraction": "params", "normal_damping": "params"}


def __getattr__(name: str):
    if name in _WHERE:
        import importlib

        value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


__all__ = ["DEM", "Contacts", "TimeStepError", "ContactParams", "PlaneWall", "contact_time", "damping_ratio",
           "max_steps_fraction", "normal_damping", "lattice_positions", "hexagonal_layer", "slab_solid_fraction", "slab_mean"]
