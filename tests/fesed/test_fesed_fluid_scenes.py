"""Fluid scenes: the [fluid] table, its validation, the built-in fluid scenes and the resolved round trip.

Loading a scene builds the solvers' configuration objects (no mesh, no DOLFINx solve), so these are fast.
"""

import dataclasses
import tomllib

import pytest

from fesed.cli import main
from fesed.scene.toml_writer import toml_document
from fesed.column import ColumnConfig
from fesed.fluid import ChannelConfig, FluidConfig, OscillatoryForcing, SchemeConfig, SGSConfig, SteadyForcing
from fesed.scene.fluid_tables import ChannelTable, ColumnTable, Forcing, SchemeTable, SGSTable
from fesed.scene.tables import Scene, load_scene
from fesed.scene.fluid_derived import derive_fluid
from fesed.scene.fluid_config import fluid_config
from fesed.scene.sources import read_raw

FLUID_BUILTINS = ["channel-les", "stokes-layer", "stokes-layer-1dv"]
ONE_D = "stokes-layer-1dv"
TWO_D = "stokes-layer"


@pytest.mark.parametrize("name", FLUID_BUILTINS)
def test_check_fluid_builtin_prints_models_and_writes_nothing(name, capsys, in_tmp):
    assert main(["check", name]) == 0
    out = capsys.readouterr().out
    assert f"scene {name}: OK" in out and "closure" in out and "time step" in out and "outputs" in out
    assert not list(in_tmp.iterdir())


@pytest.mark.parametrize("name", FLUID_BUILTINS)
def test_resolved_fluid_scene_round_trips(name):
    for overrides in ([], ["fluid.column.n_cells=50"] if name != TWO_D else ["fluid.channel.ny=16"]):
        scene = load_scene(name, overrides)
        assert scene.kind == "fluid" and scene.particles is None and scene.contact is None
        assert Scene.from_dict(scene.to_dict()) == scene
        assert Scene.from_dict(tomllib.loads(scene.to_toml())) == scene


def test_scenes_lists_the_fluid_builtins_with_descriptions(capsys):
    assert main(["scenes"]) == 0
    lines = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()}
    for name in FLUID_BUILTINS:
        assert len(lines[name].split()) > 5
    assert "k-omega" in lines["channel-les"] and "1DV" in lines["channel-les"]  # says what it really is


def test_set_reaches_the_nested_fluid_tables():
    s = load_scene(ONE_D, ["fluid.column.n_cells=50", "fluid.forcing.u1=0.2"])
    assert s.fluid.column.n_cells == 50 and s.fluid.forcing.u1 == 0.2
    cfg = fluid_config(s.fluid)
    assert isinstance(cfg, ColumnConfig) and cfg.n_cells == 50 and cfg.u1 == 0.2 and cfg.period == 5.0
    s = load_scene(
        TWO_D,
        ["fluid.channel.sgs.model=smagorinsky", "fluid.channel.scheme.petsc_options.pressure.pc_type=gamg"],
    )
    cfg = fluid_config(s.fluid)
    assert cfg.fluid.sgs.model == "smagorinsky"
    assert cfg.fluid.scheme.petsc_options == {"pressure": {"pc_type": "gamg"}}
    assert Scene.from_dict(tomllib.loads(s.to_toml())) == s


def test_stokes_layer_is_the_configuration_the_fluid_tests_use():
    """Table 1's nu and T, H = 75 mm, a tenth of u1 and u2, 32 layers graded 30:1, T/200, Newton."""
    cfg = fluid_config(load_scene(TWO_D).fluid)
    expected = ChannelConfig(
        length=0.01,
        height=0.075,
        depth=None,
        nx=2,
        ny=32,
        grading=30.0,
        cell="quadrilateral",
        forcing=OscillatoryForcing(u1=0.106, u2=0.022, period=5.0),
        start="stokes",
        fluid=FluidConfig(dt=5.0 / 200, scheme=SchemeConfig(convection="newton")),
    )
    assert cfg == expected
    d = derive_fluid(load_scene(TWO_D))
    assert d.stokes_reference and d.nsteps == 400 and d.n_outputs == 81 and not d.warnings
    assert 100 < d.facts["re_delta"] < 160 and d.facts["bed_cell_over_delta"] < 0.25
    assert d.active["periodic_axes"] == ["x"] and d.active["sgs_model"] == "none"


def test_column_dt_defaults_to_a_two_hundredth_of_the_period():
    raw, _ = read_raw(ONE_D)
    del raw["fluid"]["column"]["dt"]
    raw["fluid"]["forcing"]["period"] = 4.0
    s = Scene.from_dict(raw)
    assert s.fluid.column.dt == pytest.approx(0.02) and fluid_config(s.fluid).time_step == pytest.approx(0.02)


def test_channel_les_is_a_pressure_driven_k_omega_column_at_re_tau_180():
    s = load_scene("channel-les")
    d = derive_fluid(s)
    cfg = d.config
    assert isinstance(cfg, ColumnConfig) and cfg.closure == "k-omega" and cfg.period is None
    assert cfg.dpdx == s.fluid.forcing.dpdx < 0
    assert d.facts["re_tau"] == pytest.approx(180.0, rel=1e-6) and d.facts["bed_cell_y_plus"] < 1.0
    assert not d.stokes_reference and "Wilcox" in d.active["closure"]


def test_pressure_gradient_drives_the_channel_with_minus_dpdx_over_rho():
    s = load_scene(
        TWO_D, ['fluid.forcing={kind = "pressure-gradient", dpdx = -0.5}', "fluid.channel.start=rest"]
    )
    cfg = fluid_config(s.fluid)
    assert isinstance(cfg.forcing, SteadyForcing) and cfg.f_x(0.0) == pytest.approx(0.5 / 1000.0)


def test_fluid_tables_mirror_the_solver_metadata():
    """Every key of the fluid tables has a doc; ranges, units and defaults are the solvers' own."""
    for cls in (Forcing, ChannelTable, SchemeTable, SGSTable, ColumnTable):
        for f in dataclasses.fields(cls):
            assert f.metadata["doc"], f"{cls.__name__}.{f.name} has no doc"
        assert "Attributes" in cls.__doc__
    mirrored = {**ChannelTable.__mirror__, **ColumnTable.__mirror__}
    assert {f.name for f in dataclasses.fields(ColumnConfig)} - {"u1", "u2", "period", "dpdx"} <= set(
        ColumnTable.__mirror__
    )
    for cfg_cls in (ChannelConfig, FluidConfig, SchemeConfig, SGSConfig):
        for f in dataclasses.fields(cfg_cls):
            if f.name in ("fluid", "forcing", "gravity", "scheme", "sgs"):
                continue
            table = {SchemeConfig: SchemeTable, SGSConfig: SGSTable}.get(cfg_cls, ChannelTable)
            mine = next(g for g in dataclasses.fields(table) if g.name == f.name)
            assert mine.metadata["units"] == f.metadata["units"], f.name
            if f.name not in ("cell", "start", "depth"):
                assert mine.default == f.default or mine.default_factory() == f.default_factory(), f.name
    assert mirrored["nx"] == (ChannelConfig, "nx") and mirrored["nu"] in (
        (FluidConfig, "nu"),
        (ColumnConfig, "nu"),
    )


def test_schema_lists_the_fluid_keys(capsys):
    assert main(["schema"]) == 0
    out = capsys.readouterr().out
    assert 'fluid.mode: a string, one of "channel", "column", required' in out
    assert "fluid.column.n_cells [1]: an integer in [1, inf), default 100" in out
    assert "fluid.channel.nu [m^2/s]: a number in (0, inf)" in out and "[fluid.channel.scheme]" in out
    assert "[particles]  initial particles (required without [fluid])" in out


def test_a_coupled_scene_is_checked_against_the_coupling_rules(tmp_path, capsys):
    """Coupled scenes run now (tests/fesed/test_fesed_coupled_*.py); one whose DEM box is not the column
    is rejected at the edge, naming the keys, and writes nothing."""
    raw, _ = read_raw("two-sphere-collision")
    raw["fluid"] = {"mode": "column", "column": {"n_cells": 20, "dt": 1e-4}}
    path = tmp_path / "coupled.toml"
    path.write_text(toml_document(raw))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "domain.periodic" in err and "fluid.column.H" in err
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "domain y range" in capsys.readouterr().err and not (tmp_path / "out").exists()
