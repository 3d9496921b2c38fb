"""The closure coefficients as [coupling] keys: defaults equal to FluidForceConfig's (bit for bit), each key
reaching the FluidForceConfig the scene builds, bad values refused with the key named, and `fesed schema`
listing them with units and range."""

import contextlib
import io

import pytest

pytest.importorskip("dolfinx")  # coupling_config builds fesed.coupling.loop.CouplingConfig

from fesed.closures import FluidForceConfig  # noqa: E402
from fesed.scene.coupling_tables import Coupling  # noqa: E402
from fesed.scene.coupling_config import coupling_config  # noqa: E402
from fesed.scene.sources import builtin_scenes  # noqa: E402
from fesed.scene.tables import SceneError, load_scene  # noqa: E402

COEFFICIENTS = ("lift_coefficient", "added_mass_coefficient", "lubrication_gap_min", "lubrication_gap_max")


def test_defaults_are_the_closures_own():
    table, forces = Coupling(), FluidForceConfig()
    for key in COEFFICIENTS + ("lubrication",):
        assert getattr(table, key) == getattr(forces, key), key
    assert dict(table.drag_params) == dict(forces.drag_params) == {}


def test_builtin_scenes_build_the_forces_they_built_before_the_keys():
    # FluidForceConfig as fesed.runs.coupled built it before these keys (the coefficients left to its
    # defaults): every coupled built-in scene gives the same config
    for name in builtin_scenes():
        scene = load_scene(name)
        if scene.kind != "coupled":
            continue
        c = scene.coupling
        before = FluidForceConfig(drag=None if c.drag == "none" else c.drag, lift=c.lift,
                                  pressure_gradient=c.pressure_gradient, buoyancy=c.buoyancy,
                                  added_mass=c.added_mass, gravity=tuple(scene.body.gravity))
        assert coupling_config(scene).forces == before, name


@pytest.mark.parametrize("key, value, attribute", [
    ("lift_coefficient", 2.5, "lift_coefficient"),
    ("added_mass_coefficient", 0.25, "added_mass_coefficient"),
    ("lubrication", True, "lubrication"),
    ("lubrication_gap_min", 1e-3, "lubrication_gap_min"),
    ("lubrication_gap_max", 0.05, "lubrication_gap_max"),
])
def test_each_key_reaches_the_force_config(key, value, attribute):
    scene = load_scene("fluidized-bed")
    default = getattr(coupling_config(scene).forces, attribute)
    assert default != value
    forces = coupling_config(scene.replace(f"coupling.{key}", value)).forces
    assert getattr(forces, attribute) == value
    assert forces == FluidForceConfig(**{**_fields(coupling_config(scene).forces), attribute: value})


def test_drag_params_change_the_drag_constants():
    scene = load_scene("fluidized-bed")
    assert scene.coupling.drag == "syamlal-obrien"
    assert list(coupling_config(scene).forces.drag_constants()) == [0.8, 2.65]
    tuned = load_scene("fluidized-bed", ["coupling.drag_params.c1=0.7", "coupling.drag_params.d1=2.45"])
    assert tuned == scene.replace("coupling.drag_params", {"c1": 0.7, "d1": 2.45})
    assert list(coupling_config(tuned).forces.drag_constants()) == [0.7, 2.45]
    assert "[coupling.drag_params]\nc1 = 0.7\nd1 = 2.45" in tuned.to_toml()


@pytest.mark.parametrize("override, message", [
    ("coupling.lift_coefficient=-0.1",
     "coupling.lift_coefficient = -0.1 is outside the allowed range [0, inf) (dimensionless)"),
    ("coupling.added_mass_coefficient=-1.0",
     "coupling.added_mass_coefficient = -1 is outside the allowed range [0, inf) (dimensionless)"),
    ("coupling.lubrication_gap_min=0.0",
     "coupling.lubrication_gap_min = 0 is outside the allowed range (0, inf) (dimensionless)"),
    ("coupling.lubrication_gap_max=1e-5",
     "coupling.lubrication_gap_max = 1e-05 is outside the allowed range (0.0001, inf) (dimensionless): the "
     "lubrication force acts between coupling.lubrication_gap_min = 0.0001 and this gap (over d)"),
    ("coupling.drag_params.c9=1.0",
     "unknown constant 'coupling.drag_params.c9'; did you mean 'c1'? (constants of the syamlal-obrien drag "
     "law: c1, d1)"),
    ("coupling.drag_params.c1=true", "coupling.drag_params.c1: expected a number, got boolean true"),
])
def test_bad_values_are_refused_with_the_key(override, message):
    with pytest.raises(SceneError) as e:
        load_scene("fluidized-bed", [override])
    assert e.value.errors == [message]


def test_drag_params_without_a_drag_law_are_refused():
    with pytest.raises(SceneError) as e:
        load_scene("fluidized-bed", ["coupling.drag=none", "coupling.drag_params.c1=0.7"])
    expected = "coupling.drag_params = {'c1': 0.7}: constants of a drag law, but coupling.drag is \"none\""
    assert any(err.startswith(expected) for err in e.value.errors)


def test_schema_lists_the_keys_with_units_and_range():
    from fesed.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["schema"]) == 0
    lines = {line.split(":")[0].strip(): line for line in out.getvalue().splitlines()}
    assert lines["coupling.lift_coefficient [1]"].startswith(
        "  coupling.lift_coefficient [1]: a number in [0, inf), default 1.6;")
    assert lines["coupling.added_mass_coefficient [1]"].startswith(
        "  coupling.added_mass_coefficient [1]: a number in [0, inf), default 0.5;")
    assert "in (0, inf), default 0.0001;" in lines["coupling.lubrication_gap_min [1]"]
    assert "in (0, inf), default 0.1;" in lines["coupling.lubrication_gap_max [1]"]
    assert "a boolean (true or false), default false;" in lines["coupling.lubrication"]
    assert "a table of numbers, default {};" in lines["coupling.drag_params [1]"]


def _fields(config) -> dict:
    return {name: getattr(config, name) for name in config.__dataclass_fields__}
