"""fesed.scene.plan.resolve: for every built-in scene, each part of the ScenePlan equals what the run code
derives from the whole Scene today (the DEM that fesed.runs.dem_only.build_dem builds, the fluid
configuration of fesed.runs.fluid_only / coupled, the coupling configuration, the bed spec, the outputs)."""

import dataclasses

import numpy as np
import pytest

from fesed.runs.dem_only import build_dem
from fesed.scene.dem_derived import derive
from fesed.scene.fluid_derived import derive_fluid
from fesed.scene.plan import ScenePlan, resolve
from fesed.scene.sources import builtin_scenes
from fesed.scene.tables import load_scene

SCENES = list(builtin_scenes())


def test_every_builtin_scene_is_listed():
    assert len(SCENES) >= 12
    assert {"bed-settle", "fluidized-bed", "sheetflow-case1", "stokes-layer"} <= set(SCENES)


def _one_grain(scene) -> dict:
    """One grain of the scene's first density in the middle of the box: build_dem's arrays without the
    lattice or the settled bed (which takes minutes to pour)."""
    p = scene.particles
    rho = p.bed.density if p.bed else p.lattice.density if p.lattice else p.list[0].density
    d = p.bed.diameter if p.bed else p.lattice.diameter if p.lattice else p.list[0].diameter
    mid = (np.asarray(scene.domain.lo) + np.asarray(scene.domain.hi)) / 2
    return {"x": mid[None, :], "radius": np.array([d / 2]), "density": np.array([rho]), "v": None,
            "omega": None, "frozen": None}


@pytest.mark.parametrize("name", SCENES)
def test_dem_part_equals_what_build_dem_builds(name, fake_engine):
    scene = load_scene(name)
    plan = resolve(scene)
    assert isinstance(plan, ScenePlan) and plan.kind == scene.kind and plan.name == scene.name
    if scene.particles is None:
        assert plan.dem is None and plan.derived is None
        return
    listed = scene.particles.bed is None and scene.particles.lattice is None  # a few grains, as given
    dem = build_dem(scene, engine=fake_engine, particles=None if listed else _one_grain(scene))
    part = plan.dem
    assert dataclasses.asdict(part.contact) == dataclasses.asdict(dem.contact)
    assert [(w.point, w.normal) for w in part.walls] == [
        (tuple(float(c) for c in w.point), tuple(float(c) for c in w.normal)) for w in dem.walls]
    assert np.array_equal(part.gravity, dem.gravity)
    assert (part.dt, part.threads) == (dem.dt, dem.threads)
    assert np.array_equal(part.lo, dem.lo) and np.array_equal(part.hi, dem.hi)
    assert np.array_equal(part.periodic, dem.periodic)
    volume = 4.0 / 3.0 * np.pi * dem.radius**3
    buoyancy = -part.buoyancy_density * volume[:, None] * np.asarray(scene.body.gravity)
    assert np.array_equal(buoyancy, dem.f_ext)
    assert (part.skin, part.max_speed, part.predict_velocity, part.reproducible, part.outside) == (
        scene.dem.skin, scene.dem.max_speed, scene.dem.predict_velocity, scene.dem.reproducible,
        scene.dem.outside)
    assert part.particles == scene.particles and part.seed == scene.run.seed
    assert plan.derived == derive(scene)


@pytest.mark.parametrize("name", SCENES)
def test_fluid_output_and_sheetflow_parts(name):
    scene = load_scene(name)
    plan = resolve(scene)
    if scene.fluid is None:
        assert plan.fluid is None and plan.fluid_derived is None
    else:
        assert plan.fluid == derive_fluid(scene).config  # what fesed.runs.fluid_only runs
        assert plan.fluid_derived == derive_fluid(scene)
    out = plan.output
    assert (out.every, out.particles, out.fields, out.plots, out.measure) == (
        scene.run.output_every, scene.output.particles, scene.output.fields, scene.output.plots,
        scene.measure)
    assert plan.run == scene.run
    if scene.particles is None or scene.particles.bed is None:
        assert plan.sheetflow is None
        return
    from fesed.sheetflow.bed import spec_from_scene

    sf, f = plan.sheetflow, scene.fluid.forcing
    assert sf.bed == spec_from_scene(scene) and sf.cache == scene.particles.bed.cache
    assert sf.recorder == scene.sheetflow
    assert (sf.wave.u1, sf.wave.u2, sf.wave.period) == (f.u1, f.u2, f.period)


@pytest.mark.parametrize("name", [n for n in SCENES if load_scene(n).kind == "coupled"])
def test_coupling_part_equals_the_run_code_before_the_plan(name):
    pytest.importorskip("dolfinx")
    from fesed.closures import FluidForceConfig
    from fesed.closures.dispersion import TurbulentDispersion
    from fesed.coupling.averaging import AveragingParams
    from fesed.coupling.loop import CouplingConfig
    from fesed.scene.threads import resolve_threads

    scene = load_scene(name)
    c = scene.coupling
    # the CouplingConfig as fesed.runs.coupled.coupling_config built it before fesed.scene.plan
    before = CouplingConfig(
        forces=FluidForceConfig(drag=None if c.drag == "none" else c.drag, lift=c.lift,
                                pressure_gradient=c.pressure_gradient, buoyancy=c.buoyancy,
                                added_mass=c.added_mass, gravity=tuple(scene.body.gravity)),
        averaging=AveragingParams(bandwidth=c.bandwidth, steps=c.averaging_steps, cap=c.eps_s_cap),
        threads=resolve_threads(c.threads), implicit_drag=c.implicit_drag,
        dispersion=(TurbulentDispersion(time_scale=c.dispersion_time_scale, seed=c.dispersion_seed)
                    if c.dispersion else None),
        outside=c.outside)
    plan = resolve(scene).coupling
    assert plan.config == before
    assert plan.inflow == c.inflow
    assert plan.substeps * scene.dem.dt == pytest.approx(derive_fluid(scene).dt, rel=1e-9)


def test_buoyancy_of_grains_of_several_densities_is_an_external_force(fake_engine):
    # the one path no built-in scene takes: listed grains of two densities in a fluid of density rho_f
    scene = load_scene("two-sphere-collision").replace(
        {"particles.list[1].density": 3000.0, "body.buoyancy_density": 1000.0,
         "body.gravity": (0.0, -9.81, 0.0)})
    part, dem = resolve(scene).dem, build_dem(scene, engine=fake_engine)
    assert part.buoyancy_density == 1000.0 and part.gravity == (0.0, -9.81, 0.0)
    assert np.array_equal(part.gravity, dem.gravity)
    volume = 4.0 / 3.0 * np.pi * dem.radius**3
    assert np.array_equal(-part.buoyancy_density * volume[:, None] * np.asarray(part.gravity), dem.f_ext)
    assert np.all(dem.f_ext[:, 1] > 0)
