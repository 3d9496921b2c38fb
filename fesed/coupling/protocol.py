"""What a fluid offers the coupling: the typed protocol :class:`CouplingFluid` and its optional capabilities.

:class:`fesed.coupling.loop.CoupledSimulation` talks to its fluid only through this surface. A new fluid
implements :class:`CouplingFluid` (the 1DV column and the VANS channel adapters of
:mod:`fesed.coupling.fluids` do) and declares in ``capabilities`` which optional parts it has; the coupling
reads that set, it never probes for methods:

=====================  ======================================================================================
capability             the fluid also implements
=====================  ======================================================================================
``IMPLICIT_DRAG``      :class:`ImplicitDragFluid`: ``implicit_axes``, ``set_drag_fields``,
                       ``implicit_drag_force`` (``CouplingConfig(implicit_drag=True)``)
``TURBULENCE``         :class:`TurbulentFluid`: ``turbulence_at_particles`` (k, epsilon of a RANS closure at
                       the grains; ``CouplingConfig(dispersion=...)``)
``REPLICATED_MESH``    the whole mesh on every rank (on COMM_SELF): couples to a slab-decomposed DEM, the
                       deposits summed over the ranks (the 1DV column)
``X_SLABS``            :class:`SlabFluid`: a mesh partitioned in the DEM's x slabs (``x_cuts``, ``comm``):
                       couples to a slab-decomposed DEM with the same cuts (the channel)
=====================  ======================================================================================

All quantities SI. Fields and state that the protocol leaves to the fluid (its own solver, its checkpoint
layout) stay behind ``get_state`` / ``set_state``.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

IMPLICIT_DRAG = "implicit_drag"
TURBULENCE = "turbulence"
REPLICATED_MESH = "replicated_mesh"
X_SLABS = "x_slabs"
#: every capability a fluid may declare
CAPABILITIES = frozenset({IMPLICIT_DRAG, TURBULENCE, REPLICATED_MESH, X_SLABS})


class CouplingFluid(Protocol):
    """The fluid side of a coupling step (:mod:`fesed.coupling.loop`), SI units.

    Attributes: ``capabilities`` (a frozenset of :data:`CAPABILITIES`), ``dt`` (fluid time step [s]),
    ``t`` (time of the fluid fields [s]), ``rho`` [kg/m^3], ``mu`` [Pa s], ``pressure_model`` ("A": the
    fluid's equation has -eps_f grad p; "B": -grad p; decides which forces are fed back), ``cell_size``
    (smallest cell's length [m], for the start-up report), ``locator`` (a :mod:`fesed.coupling.locate`
    locator of the fluid mesh).
    """

    capabilities: frozenset[str]
    dt: float
    rho: float
    mu: float
    pressure_model: str
    cell_size: float
    locator: object

    @property
    def t(self) -> float: ...

    def make_averager(self, params):
        """The :class:`fesed.coupling.averaging.Averager` on the fluid's mesh (called once)."""

    def set_particle_fields(self, fields) -> None:
        """eps_f, eps_s U_s and the force density of an ``AveragedFields`` into the fluid's sources."""

    def step(self) -> None: ...

    def at_particles(self, loc, vorticity: bool = False) -> dict[str, np.ndarray]:
        """U_f, eps_f, grad_p, grad_p_mean (and with ``vorticity`` the vorticity) at the grains of a
        ``Location``: the keyword inputs of :func:`fesed.closures.fluid_forces`."""

    def momentum(self) -> np.ndarray:
        """The fluid's momentum [kg m/s] (3,) (zero along axes it does not carry)."""

    def get_state(self) -> dict: ...

    def set_state(self, state: dict) -> None: ...


class ImplicitDragFluid(CouplingFluid, Protocol):
    """A fluid with the semi-implicit drag term + (beta/rho_f)(u - U_s) (capability ``IMPLICIT_DRAG``)."""

    implicit_axes: tuple[int, ...]

    def set_drag_fields(self, beta, beta_U_s) -> None:
        """beta [kg/(m^3 s)] and beta U_s (the Averager's Functions) into the implicit term."""

    def implicit_drag_force(self) -> np.ndarray:
        """A_t int (beta U_s - beta u) dx, the implicit drag on the fluid in the last step [N] (3,)."""


class TurbulentFluid(CouplingFluid, Protocol):
    """A RANS fluid (capability ``TURBULENCE``)."""

    def turbulence_at_particles(self, loc) -> tuple[np.ndarray, np.ndarray]:
        """k [m^2/s^2] and epsilon [m^2/s^3] at the grains (zero outside the fluid)."""


class SlabFluid(CouplingFluid, Protocol):
    """A fluid whose mesh may be partitioned in the DEM's x slabs (capability ``X_SLABS``)."""

    x_cuts: np.ndarray | None  # the slab bounds [m] (P + 1,) of the partition, None if not partitioned so
    comm: object               # the mesh's communicator


def check_capabilities(fluid) -> frozenset[str]:
    """fluid.capabilities, checked: a frozenset of known names (ValueError naming the fluid otherwise)."""
    caps = fluid.capabilities
    if not isinstance(caps, frozenset) or not caps <= CAPABILITIES:
        raise ValueError(f"{type(fluid).__name__}.capabilities = {caps!r}: a frozenset of "
                         f"{sorted(CAPABILITIES)}")
    return caps
