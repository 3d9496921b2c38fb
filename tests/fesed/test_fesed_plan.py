"""The run plan (fesed.runs.plan): a scene split once, at the top of a run, into the parts its modules get.

Each built-in scene's plan has the parts of its kind and none other, with the values the scene's TOML
gives (time steps, the bed's spec), and the DEM built from the DEM part holds the particles the scene
describes."""

import dataclasses

import numpy as np
import pytest

from fesed.runs.dem_build import initial_particles, make_dem
from fesed.runs.plan import plan_run, run_step
from fesed.scene.sources import builtin_scenes
from fesed.scene.tables import load_scene
from fesed.sheetflow.bed import spec_from_scene


@pytest.mark.parametrize("name", builtin_scenes())
def test_each_builtin_scene_has_the_parts_of_its_kind(name):
    scene = load_scene(name)
    plan = plan_run(scene)
    assert plan.name == scene.name and plan.kind == scene.kind
    assert (plan.dem is not None) == (scene.particles is not None)
    assert (plan.fluid is not None) == (scene.fluid is not None)
    assert (plan.coupling is not None) == (scene.kind == "coupled")
    bed = scene.particles is not None and scene.particles.bed is not None
    assert (plan.sheetflow is not None) == (bed and scene.fluid is not None)
    if plan.fluid is not None:  # the step of the table of the scene's mode
        assert plan.fluid.dt == getattr(scene.fluid, scene.fluid.mode).dt
        assert run_step(plan) == plan.fluid.dt
    else:
        assert run_step(plan) == scene.dem.dt
    if bed:
        assert plan.dem.bed.spec == spec_from_scene(scene) and plan.dem.bed.cache == scene.particles.bed.cache
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.output = None


def test_sheetflow_mini_plan_values():
    plan = plan_run(load_scene("sheetflow-mini"))
    assert plan.fluid.dt == 2.5e-3 and plan.fluid.mode == "column"
    assert plan.sheetflow.forcing.period == 5.0 and plan.sheetflow.table.spin_up_periods == 0
    assert plan.dem.settings.dt == 6.25e-6 and plan.dem.gravity == (0.0, -9.81, 0.0)
    assert plan.dem.bed.spec.count == 2400


def test_the_dem_part_builds_the_scenes_particles():
    scene = load_scene("two-sphere-collision")
    part = plan_run(scene).dem
    parts = initial_particles(part)
    np.testing.assert_array_equal(parts["x"], [[-1.485e-4, 0, 0], [1.485e-4, 0, 0]])
    np.testing.assert_array_equal(parts["v"], [[0.1, 0, 0], [-0.1, 0, 0]])
    dem = make_dem(part)
    assert dem.n == 2 and dem.dt == 8e-7
    np.testing.assert_allclose(dem.radius, 1.35e-4, rtol=0, atol=0)
