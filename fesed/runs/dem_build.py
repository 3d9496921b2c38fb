"""The DEM engine of a run, built from its DEM part (fesed.runs.plan.DemPart): particles (a list, a
lattice or a sheet-flow bed), contact law, walls and body forces."""

from __future__ import annotations

import importlib
import math
import warnings
from types import ModuleType

import numpy as np

from fesed.runs.plan import DemPart, plan_run
from fesed.scene.threads import resolve_threads
from fesed.scene.tables import Scene


def engine_module(engine: ModuleType | None) -> ModuleType:
    """``engine`` (a stand-in of tests), or the ``fesed.dem`` module."""
    return engine if engine is not None else importlib.import_module("fesed.dem")


def initial_particles(part: DemPart, engine: ModuleType | None = None) -> dict[str, np.ndarray | None]:
    """Arrays x (m), radius (m), density (kg/m3), v (m/s), omega (rad/s), frozen of the part's particles.

    A sheet-flow bed (``[particles.bed]``) is built or loaded from its cache (:mod:`fesed.sheetflow.bed`;
    ``cache = "run"`` has no output folder here, so the bed is built without a cache).
    """
    p = part.particles
    if p.bed is not None:
        from fesed.sheetflow.bed import bed_of

        return bed_of(part.bed).particles()
    if p.lattice is not None:
        lat = p.lattice
        # Sites pushed across a periodic face by the jitter are wrapped by the engine, as in LAMMPS.
        x = engine_module(engine).lattice_positions(
            counts=lat.counts, spacing=lat.spacing, origin=lat.origin, jitter=lat.jitter, seed=part.seed
        )
        n = len(x)
        return {
            "x": x,
            "radius": np.full(n, lat.diameter / 2.0),
            "density": np.full(n, lat.density),
            "v": None,
            "omega": None,
            "frozen": None,
        }
    return {
        "x": np.array([s.position for s in p.list], dtype=np.float64),
        "radius": np.array([s.diameter / 2.0 for s in p.list]),
        "density": np.array([s.density for s in p.list]),
        "v": np.array([s.velocity for s in p.list], dtype=np.float64),
        "omega": np.array([s.omega for s in p.list], dtype=np.float64),
        "frozen": np.array([s.frozen for s in p.list], dtype=bool),
    }


def apply_buoyancy(dem, part: DemPart) -> None:
    """Buoyancy -rho_f V g (N) as an external force, for scenes whose particles differ in density.

    With one density the engine's gravity is simply reduced by (1 - rho_f/rho_s) instead (see build_dem).
    The engine adds ``f_ext`` every step and keeps its particle order, so setting it once is enough.
    """
    volume = 4.0 / 3.0 * math.pi * np.asarray(dem.radius) ** 3
    dem.f_ext[:] = -part.buoyancy_density * volume[:, None] * np.asarray(part.gravity)


def needs_buoyancy_force(part: DemPart) -> bool:
    """Whether buoyancy must be an external force: a fluid density and particles of several densities."""
    p = part.particles
    return part.buoyancy_density > 0 and p.lattice is None and len({s.density for s in p.list}) > 1


def build_dem(scene: Scene, engine: ModuleType | None = None, particles: dict | None = None, comm=None,
              cuts=None):
    """:func:`make_dem` of a scene's DEM part (fesed.runs.plan): for drivers and tests that hold a scene."""
    return make_dem(plan_run(scene).dem, engine, particles=particles, comm=comm, cuts=cuts)


def make_dem(part: DemPart, engine: ModuleType | None = None, particles: dict | None = None, comm=None,
             cuts=None):
    """A ``fesed.dem.DEM`` holding the part's initial particles (or ``particles``, arrays as
    :func:`initial_particles` returns them), walls, contact law and body forces; with ``comm`` (an mpi4py
    communicator of several ranks) the ``fesed.dem.decomposition.DistributedDEM`` of this rank's slab
    (every rank passes the same global particles), its inner slab cuts fixed at ``cuts`` [m] if given
    (no rebalancing: the coupled channel's mesh slabs)."""
    eng = engine_module(engine)
    make = eng.DEM
    if comm is not None:
        from functools import partial

        fixed = {} if cuts is None else {"cuts": np.asarray(cuts, dtype=float)}
        make = partial(importlib.import_module("fesed.dem.decomposition").DistributedDEM, comm=comm, **fixed)
    parts = initial_particles(part, eng) if particles is None else particles
    c, dom, density, s = part.contact, part.domain, parts["density"], part.settings
    contact = eng.ContactParams(
        kn=c.kn,
        restitution=c.restitution,
        friction=c.friction,
        kt=c.kt,
        tangential_damping_ratio=c.tangential_damping_ratio,
        wall_friction=c.wall_friction,
        law=c.law,
        youngs_modulus=c.youngs_modulus,
        poisson_ratio=c.poisson_ratio,
        impact_speed=c.impact_speed,
    )
    walls = [eng.PlaneWall(point=w.point, normal=w.normal) for w in part.walls]  # PlaneWall normalises
    if needs_buoyancy_force(part):
        gravity = part.gravity
    else:  # g (1 - rho_f / rho_s), as fesed.scene.checks.effective_gravity
        gravity = tuple(np.asarray(part.gravity) * (1.0 - part.buoyancy_density / float(density[0])))
    with warnings.catch_warnings():
        # the scene layer has already reported dt > t_c/50 (derive().warnings); don't say it twice
        warnings.filterwarnings("ignore", message="DEM time step")
        dem = make(
            parts["x"],
            parts["radius"],
            density,
            dom.lo,
            dom.hi,
            periodic=dom.periodic,
            contact=contact,
            dt=s.dt,
            skin=s.skin,
            walls=walls,
            gravity=gravity,
            v=parts["v"],
            omega=parts["omega"],
            frozen=parts["frozen"],
            threads=resolve_threads(s.threads),
            predict_velocity=s.predict_velocity,
            reproducible=s.reproducible,
        )
    if needs_buoyancy_force(part):
        apply_buoyancy(dem, part)
    return dem


__all__ = ["apply_buoyancy", "build_dem", "engine_module", "initial_particles", "make_dem",
           "needs_buoyancy_force"]
