"""The CoupledSimulation of a coupled run, built from its parts (fesed.runs.plan): the DEM, the fluid (1DV
column or VANS channel) and the coupling's forces and averaging; and the fluid forces as snapshot data."""

from __future__ import annotations

import warnings

import numpy as np

from fesed.runs.dem_build import make_dem
from fesed.runs.plan import CouplingPart, RunPlan, plan_run
from fesed.scene.coupling_config import coupling_config_of
from fesed.scene.tables import Scene

FORCE_OUTPUT = ("drag", "lift", "pressure", "buoyancy", "added_mass")


def fluid_force_point_data(n: int, forces: dict) -> dict:
    """The fluid force components of the last coupling step per particle [N] (zero when off) and their sum
    ``fluid_force``, as extra snapshot point data."""
    data = {name: np.asarray(forces.get(name, np.zeros((n, 3))), dtype=np.float64) for name in FORCE_OUTPUT}
    data["fluid_force"] = sum(data.values())
    return data


def coupling_config(part: CouplingPart):
    """The ``fesed.coupling.loop.CouplingConfig`` of a coupled run's coupling part (one rule for every
    scene key: fesed.scene.coupling_config.coupling_config_of)."""
    return coupling_config_of(part.table, part.gravity)


def build_simulation(scene: Scene, particles: dict | None = None, comm=None):
    """:func:`make_simulation` of a coupled scene's parts (fesed.runs.plan): for drivers and tests."""
    return make_simulation(plan_run(scene), particles, comm)


def make_simulation(plan: RunPlan, particles: dict | None = None, comm=None):
    """The ``CoupledSimulation`` of a coupled run's DEM, fluid and coupling parts: 1DV column
    (``ColumnFluid``) or VANS channel (``ChannelFluid``, as :func:`fesed.coupling.build.channel_simulation`
    builds it). ``particles``: the initial particle arrays (as :func:`fesed.runs.dem_build.initial_particles`;
    None: the DEM part's). ``comm``: an mpi4py communicator of several ranks for a slab-decomposed DEM (fesed.coupling.loop): with the channel, its
    mesh is partitioned in x slabs of whole cell columns (ghost columns as wide as the DEM skin,
    ``fesed.fluid.mesh.x_slab_partition``) and the DEM gets the same cuts, fixed."""
    from fesed.coupling.loop import ChannelFluid, ColumnFluid, CoupledSimulation

    cfg, dom, coupling = plan.fluid.config, plan.dem.domain, plan.coupling.table
    cuts = None
    if plan.fluid.mode != "column":
        from fesed.fluid import VANSChannel
        from fesed.fluid.mesh import x_slab_partition

        with x_slab_partition(ghost_width=plan.dem.settings.skin):
            channel = VANSChannel(cfg, comm=comm if comm is not None else _world(), eps_f=True,
                                  particle_flux=True, force=True)
        if channel.domain.x_cuts is not None:  # (several ranks) the DEM's slabs are the mesh's
            cuts = channel.domain.x_cuts[1:-1]
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="DEM time step")
        dem = make_dem(plan.dem, particles=particles, comm=comm, cuts=cuts)
    if plan.fluid.mode == "column":
        from fesed.column import ColumnSolver

        area = (dom.hi[0] - dom.lo[0]) * (dom.hi[2] - dom.lo[2])
        fluid = ColumnFluid(ColumnSolver(cfg, implicit_drag=coupling.implicit_drag), area,
                            q=coupling.inflow)
    else:
        depth = None if cfg.depth is not None else dom.hi[2] - dom.lo[2]
        fluid = ChannelFluid(channel.solver, body_force=channel.body_force,
                             depth=depth)
    return CoupledSimulation(fluid, dem, coupling_config(plan.coupling))


def _world():
    from mpi4py import MPI

    return MPI.COMM_WORLD


__all__ = ["FORCE_OUTPUT", "build_simulation", "coupling_config", "fluid_force_point_data", "make_simulation"]
