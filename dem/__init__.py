"""fesed.dem: soft-sphere DEM engine in Numba (linear spring-dashpot with tangential history, Coulomb
friction, rotation, plane walls, periodic ghosts, Verlet lists). Knows nothing of DOLFINx."""
if __name__ != "fesed.dem":
    # Numba's on-disk cache records the module name; kernels cached under another name break fesed.dem.
    raise ImportError(f"import the DEM engine as fesed.dem, not as {__name__!r}")
from .build import hexagonal_layer, lattice_positions
from .engine import DEM, Contacts, TimeStepError
from .measure import slab_mean, slab_solid_fraction
from .params import ContactParams, PlaneWall, contact_time, damping_ratio, max_steps_fraction, normal_damping

__all__ = ["DEM", "Contacts", "TimeStepError", "ContactParams", "PlaneWall", "contact_time", "damping_ratio",
           "max_steps_fraction", "normal_damping", "lattice_positions", "hexagonal_layer", "slab_solid_fraction", "slab_mean"]
