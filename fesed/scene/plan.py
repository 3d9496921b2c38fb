"""A scene resolved once, at the top: :func:`resolve` derives the typed configuration of each part of a run,
so that the code below receives its own part only, never the whole :class:`fesed.scene.tables.Scene`.

``plan = resolve(scene)`` gives a :class:`ScenePlan`:

- ``plan.dem``: :class:`DemPlan` (scenes with particles): what ``fesed.dem.DEM`` is built from (box,
  contact law, walls, engine gravity, buoyancy force, step, skin, threads, options) and the initial
  particles' table, with the blow-up speed and the outside-grain policy;
- ``plan.fluid``: the solver configuration (fluid and coupled scenes): ``fesed.fluid.ChannelConfig`` or
  ``fesed.column.ColumnConfig`` (:func:`fesed.scene.fluid_config.fluid_config`);
- ``plan.coupling``: :class:`CouplingPlan` (coupled scenes): ``fesed.coupling.loop.CouplingConfig`` with
  its ``fesed.closures.FluidForceConfig`` (:func:`coupling_config`), the column's inflow and the DEM
  sub-steps per fluid step;
- ``plan.sheetflow``: :class:`SheetFlowPlan` (scenes with ``[particles.bed]``): the bed's
  ``fesed.sheetflow.bed.BedSpec`` and cache, the recorder's table and the wave;
- ``plan.output``: :class:`OutputPlan`: what a run writes and measures, and how often;
- ``plan.run``: the ``[run]`` table (end time, seed, progress, limits); ``plan.derived`` /
  ``plan.fluid_derived``: step counts and warnings (:func:`fesed.scene.dem_derived.derive`,
  :func:`fesed.scene.fluid_derived.derive_fluid`); ``plan.active``: the active terms and models
  (:func:`fesed.scene.active_terms.active_terms`); ``plan.scene``: the scene itself, for ``scene.toml``
  and ``summary.json``.

Thread counts ("auto") are resolved here, for this process (:func:`fesed.scene.threads.resolve_threads`):
under mpirun every rank resolves its own plan. Building the coupling part imports ``fesed.coupling``
(DOLFINx); the other parts import no solver.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fesed.dem.params import ContactParams, PlaneWall
from fesed.column.config import ColumnConfig
from fesed.fluid.config import ChannelConfig, OscillatoryForcing
from fesed.scene.active_terms import active_terms
from fesed.scene.dem_derived import Derived, derive, effective_gravity
from fesed.scene.dem_tables import Particles, Vec3
from fesed.scene.fluid_config import fluid_config, fluid_dt
from fesed.scene.fluid_derived import FluidDerived, derive_fluid
from fesed.scene.run_tables import Measure, Run
from fesed.scene.sheetflow_tables import SheetFlow
from fesed.scene.tables import Scene
from fesed.scene.threads import resolve_threads

__all__ = ["CouplingPlan", "DemPlan", "OutputPlan", "ScenePlan", "SheetFlowPlan", "coupling_config",
           "dem_plan", "resolve"]


@dataclass(frozen=True)
class DemPlan:
    """The DEM part of a run: everything ``fesed.dem.DEM`` (or ``DistributedDEM``) is built from.

    particles: the initial particles' table (a lattice, an explicit list or a sheet-flow bed), placed by
        ``fesed.runs.dem_only.initial_particles`` with ``seed`` (the lattice jitter's, ``run.seed``); a
        bed's grains come from ``fesed.sheetflow.bed.build_bed`` with :class:`SheetFlowPlan`'s spec and cache;
    lo, hi [m], periodic: the box; contact: the engine's contact law (kt and wall_friction resolved);
    walls: plane walls (normals normalised); gravity [m/s^2]: the engine's gravity, reduced by buoyancy
    to g (1 - rho_f/rho_s) when every grain has the same density, else g itself with buoyancy as the
    external force -buoyancy_density V g (``buoyancy_density`` [kg/m^3]; 0: none);
    dt [s], skin [m], threads (resolved for this process), predict_velocity, reproducible: the engine's
    options; max_speed [m/s]: the blow-up bound; outside: the policy for grains beyond an open face
    (``dem.outside``; a coupled run uses ``CouplingConfig.outside``).
    """

    particles: Particles
    seed: int
    lo: Vec3
    hi: Vec3
    periodic: tuple[bool, bool, bool]
    contact: ContactParams
    walls: tuple[PlaneWall, ...]
    gravity: Vec3
    buoyancy_density: float
    dt: float
    skin: float
    threads: int
    predict_velocity: bool
    reproducible: bool
    max_speed: float
    outside: str


@dataclass(frozen=True)
class CouplingPlan:
    """The coupling part of a coupled run.

    config: ``fesed.coupling.loop.CouplingConfig`` (forces: ``fesed.closures.FluidForceConfig`` with the
    drag law, its constants and the closure coefficients; averaging; threads; implicit drag; dispersion;
    outside policy); inflow [m/s]: the superficial upward velocity q through the 1DV column's bed (0:
    closed); substeps: DEM steps per fluid step (fluid dt / dem.dt).
    """

    config: Any
    inflow: float
    substeps: int


@dataclass(frozen=True)
class SheetFlowPlan:
    """The sheet-flow part of a run with ``[particles.bed]``.

    bed: ``fesed.sheetflow.bed.BedSpec`` (everything the settled bed depends on); cache: where the bed is
    kept (``particles.bed.cache``: a folder, "run" or "off"); recorder: the ``[sheetflow]`` table
    (phases, spin-up periods, sampling interval [s]) or None (no transport and profile records: a scene
    without the wave); wave: the forcing of eq. 12 (u1, u2 [m/s], period [s]) or None (a pressure
    gradient).
    """

    bed: Any
    cache: str
    recorder: SheetFlow | None
    wave: OscillatoryForcing | None


@dataclass(frozen=True)
class OutputPlan:
    """What a run writes and measures: every [s] (``run.output_every``) the particle snapshots
    (``particles``), the fluid fields (``fields``, channel) and, at the end, plots (``plots``); the
    measurements of the summary (``measure``: slab solid fraction, collision)."""

    every: float
    particles: bool
    fields: bool
    plots: bool
    measure: Measure


@dataclass(frozen=True)
class ScenePlan:
    """A scene resolved into the typed configuration of each part (module docstring); a part a scene
    does not have is None."""

    scene: Scene
    name: str
    kind: str
    run: Run
    output: OutputPlan
    active: dict
    dem: DemPlan | None = None
    derived: Derived | None = None
    fluid: ChannelConfig | ColumnConfig | None = None
    fluid_derived: FluidDerived | None = None
    coupling: CouplingPlan | None = None
    sheetflow: SheetFlowPlan | None = None


def _first_density(p: Particles) -> float:
    if p.bed is not None:
        return p.bed.density
    return p.lattice.density if p.lattice is not None else p.list[0].density


def buoyancy_as_force(scene: Scene) -> bool:
    """Whether buoyancy is an external force (a fluid density and listed grains of several densities)
    rather than the engine's reduced gravity."""
    p = scene.particles
    return scene.body.buoyancy_density > 0 and p.lattice is None and p.bed is None and len(
        {s.density for s in p.list}) > 1


def dem_plan(scene: Scene) -> DemPlan:
    """The :class:`DemPlan` of a scene with particles."""
    c, dom, body, dem = scene.contact, scene.domain, scene.body, scene.dem
    as_force = buoyancy_as_force(scene)
    gravity = body.gravity if as_force else tuple(effective_gravity(scene, _first_density(scene.particles)))
    return DemPlan(
        particles=scene.particles, seed=scene.run.seed, lo=dom.lo, hi=dom.hi, periodic=dom.periodic,
        contact=ContactParams(kn=c.kn, restitution=c.restitution, friction=c.friction, kt=c.kt,
                              tangential_damping_ratio=c.tangential_damping_ratio,
                              wall_friction=c.wall_friction),
        walls=tuple(PlaneWall(point=w.point, normal=w.normal) for w in scene.walls),
        gravity=tuple(float(g) for g in gravity), buoyancy_density=body.buoyancy_density if as_force else 0.0,
        dt=dem.dt, skin=dem.skin, threads=resolve_threads(dem.threads), predict_velocity=dem.predict_velocity,
        reproducible=dem.reproducible, max_speed=dem.max_speed, outside=dem.outside)


def coupling_config(scene: Scene):
    """The ``fesed.coupling.loop.CouplingConfig`` of a coupled scene (:func:`coupling_config_of` its
    ``[coupling]`` table and ``body.gravity``)."""
    return coupling_config_of(scene.coupling, scene.body.gravity)


def coupling_config_of(c, gravity):
    """The ``fesed.coupling.loop.CouplingConfig`` of a ``[coupling]`` table ``c``: its ``FluidForceConfig``
    (drag law and ``drag_params``, lift and ``lift_coefficient``, pressure gradient, buoyancy, added mass
    and ``added_mass_coefficient``, lubrication and its gaps, the registered grain forces) with
    ``gravity`` [m/s^2]; the averaging filter; the threads; implicit drag; the turbulent dispersion; the
    outside policy."""
    from fesed.closures import FluidForceConfig
    from fesed.closures.dispersion import TurbulentDispersion
    from fesed.coupling.averaging import AveragingParams
    from fesed.coupling.loop import CouplingConfig

    forces = FluidForceConfig(
        drag=None if c.drag == "none" else c.drag,
        drag_params=dict(c.drag_params),
        lift=c.lift,
        lift_coefficient=c.lift_coefficient,
        pressure_gradient=c.pressure_gradient,
        buoyancy=c.buoyancy,
        gravity=tuple(gravity),
        added_mass=c.added_mass,
        added_mass_coefficient=c.added_mass_coefficient,
        lubrication=c.lubrication,
        lubrication_gap_min=c.lubrication_gap_min,
        lubrication_gap_max=c.lubrication_gap_max,
        grain_forces=tuple(c.grain_forces),
        grain_force_params={k: dict(v) for k, v in c.grain_force_params.items()},
    )
    avg = AveragingParams(bandwidth=c.bandwidth, steps=c.averaging_steps, cap=c.eps_s_cap)
    dispersion = (TurbulentDispersion(time_scale=c.dispersion_time_scale, seed=c.dispersion_seed)
                  if c.dispersion else None)
    return CouplingConfig(forces=forces, averaging=avg, threads=resolve_threads(c.threads),
                          implicit_drag=c.implicit_drag, dispersion=dispersion, outside=c.outside)


def _sheetflow_plan(scene: Scene) -> SheetFlowPlan:
    from fesed.sheetflow.bed import spec_from_scene

    f = scene.fluid.forcing if scene.fluid is not None else None
    wave = None
    if f is not None and f.kind == "wave":
        wave = OscillatoryForcing(u1=f.u1, u2=f.u2, period=f.period)
    return SheetFlowPlan(bed=spec_from_scene(scene), cache=scene.particles.bed.cache,
                         recorder=scene.sheetflow, wave=wave)


def resolve(scene: Scene) -> ScenePlan:
    """The :class:`ScenePlan` of a loaded (validated) scene: each part's typed configuration, derived once."""
    out = scene.output
    plan = {
        "output": OutputPlan(every=scene.run.output_every, particles=out.particles, fields=out.fields,
                             plots=out.plots, measure=scene.measure),
        "active": active_terms(scene),
    }
    if scene.particles is not None:
        plan.update(dem=dem_plan(scene), derived=derive(scene))
        if scene.particles.bed is not None:
            plan["sheetflow"] = _sheetflow_plan(scene)
    if scene.fluid is not None:
        plan.update(fluid=fluid_config(scene.fluid), fluid_derived=derive_fluid(scene))
    if scene.kind == "coupled":
        plan["coupling"] = CouplingPlan(config=coupling_config(scene), inflow=scene.coupling.inflow,
                                        substeps=round(fluid_dt(plan["fluid"]) / scene.dem.dt))
    return ScenePlan(scene=scene, name=scene.name, kind=scene.kind, run=scene.run, **plan)
