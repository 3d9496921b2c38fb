"""The sheet-flow scenes: Table 1 of the seed paper in the full cases, the bed depth of the small ones
derived from it, the mini scene's shortcuts, and the checks at the edge ([particles.bed], [sheetflow]):
one clear message naming key, value and allowed range, nothing written."""

import dataclasses
import math
import tomllib

import pytest

from fesed.cli import main
from fesed.scene.dem_tables import Bed
from fesed.scene.tables import Scene, load_scene
from fesed.scene.sheetflow_tables import SheetFlow
from fesed.scene.sources import builtin_scenes, read_raw
from fesed.scene.dem_derived import population, scene_contact_time
from fesed.sheetflow.bed import ROW, hex_grid, total_count

SCENES = ["sheetflow-case1", "sheetflow-case2", "sheetflow-case1-small", "sheetflow-case2-small",
          "sheetflow-mini"]
# Table 1: d, Lx / d, Lz / d, Nx, Ny, Nz, total grains
TABLE1 = {"sheetflow-case1": (0.27e-3, 139, 80, 80, 180, 40, 256_000),
          "sheetflow-case2": (0.46e-3, 104, 60, 60, 180, 30, 108_000)}


@pytest.mark.parametrize("name", SCENES)
def test_sheetflow_scene_checks_and_round_trips(name, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["check", name]) == 0
    out = capsys.readouterr().out
    assert f"scene {name}: OK" in out
    assert not list(tmp_path.iterdir())  # a check builds no bed and writes nothing
    scene = load_scene(name)
    assert scene.kind == "coupled" and scene.particles.bed is not None
    assert Scene.from_dict(scene.to_dict()) == scene
    assert Scene.from_dict(tomllib.loads(scene.to_toml())) == scene
    assert isinstance(scene.sheetflow, SheetFlow) and scene.sheetflow.sample_every == pytest.approx(0.05)
    text = builtin_scenes()[name].read_text()
    head = text.split("\nname = ")[0]
    assert text.startswith(f"# {name}: ") and "Wall time" in head and "Table 1" in head
    assert len(head.splitlines()) >= 6


@pytest.mark.parametrize("name", sorted(TABLE1))
def test_full_cases_have_every_table1_parameter(name):
    s = load_scene(name)
    d, lx_d, lz_d, nx, ny, nz, count = TABLE1[name]
    b, ch, f = s.particles.bed, s.fluid.channel, s.fluid.forcing
    assert (b.diameter, b.density, b.frozen_layers) == (d, 2650.0, 3)
    assert population(s.particles, s.domain).n == count and b.count == count
    lx, ly, lz = (s.domain.hi[a] - s.domain.lo[a] for a in range(3))
    assert lx / d == pytest.approx(lx_d, rel=0.005) and lz / d == pytest.approx(lz_d, rel=1e-12)
    assert ly == 0.075 and (ch.length, ch.height, ch.depth) == (lx, ly, lz)
    assert (ch.nx, ch.ny, ch.nz) == (nx, ny, nz) and s.fluid.mode == "channel" and ch.sgs.model == "keqn"
    assert (s.contact.kn, s.contact.restitution, s.contact.friction) == (20.0, 0.01, 0.4)
    assert (ch.rho, ch.nu) == (1000.0, 1e-6)
    assert (f.kind, f.u1, f.u2, f.period) == ("wave", 1.06, 0.22, 5.0)
    assert s.dem.dt == 2e-6 and s.dem.dt <= scene_contact_time(s) / 50.0
    grid = hex_grid(lx, lz, d)
    assert (grid.x_error, grid.z_error) == (pytest.approx(0.0, abs=1e-12), pytest.approx(0.0, abs=1e-12))
    assert grid.n_rows == 2 * nx and grid.n_per_row == 2 * nz  # the paper's cells: sqrt(3) d x 2 d


@pytest.mark.parametrize("case", ["1", "2"])
def test_small_cases_have_the_table1_grains_and_bed_depth(case):
    full, small = load_scene(f"sheetflow-case{case}"), load_scene(f"sheetflow-case{case}-small")
    bf, bs = full.particles.bed, small.particles.bed
    assert (bs.diameter, bs.density, bs.frozen_layers) == (bf.diameter, bf.density, bf.frozen_layers)
    dom = full.domain
    per_layer = hex_grid(dom.hi[0], dom.hi[2], bf.diameter).per_layer
    depth = bf.count / per_layer  # Table 1 count per area, in close-packed layers = bed depth in d
    assert depth == {"1": 20.0, "2": 15.0}[case] and bs.depth == depth and bs.count is None
    lx, lz = small.domain.hi[0], small.domain.hi[2]
    assert lx >= 20 * bs.diameter and lz >= 10 * bs.diameter and small.domain.hi[1] == 0.075
    n = total_count(hex_grid(lx, lz, bs.diameter), None, depth)
    assert population(small.particles, small.domain).n == n
    for key in ("kn", "restitution", "friction"):
        assert getattr(small.contact, key) == getattr(full.contact, key)
    assert small.dem.dt == full.dem.dt == 2e-6
    assert small.fluid.forcing == full.fluid.forcing
    col = small.fluid.column  # k-omega without the drag sink, as the paper's SGS model has none
    assert small.fluid.mode == "column" and col.closure == "k-omega" and not col.drag_damping
    assert col.bed_length_limit      # no eddies inside the packed bed (fourth screening)
    assert col.forcing_control == "free-stream" and not small.coupling.dispersion
    assert small.coupling.implicit_drag and small.fluid.column.H == 0.075


def test_mini_covers_the_onshore_peak_at_a_resolved_dem_step():
    s = load_scene("sheetflow-mini")
    assert s.run.t_end >= 0.5 * s.fluid.forcing.period and 0.21 in s.sheetflow.phases
    assert s.dem.dt <= scene_contact_time(s) / 50.0
    assert s.particles.bed.diameter == 4.6e-4 and s.sheetflow.spin_up_periods == 0
    assert population(s.particles, s.domain).n == 2400 and s.particles.bed.depth == 10.0
    fluid_dt = s.fluid.column.dt
    assert abs(s.run.t_end / fluid_dt - round(s.run.t_end / fluid_dt)) < 1e-9
    assert abs(fluid_dt / s.dem.dt - round(fluid_dt / s.dem.dt)) < 1e-9


def test_the_run_script_defaults_to_the_mini_scene(repo_root):
    from fesed import cli

    # ./run is `fesed run "$@"`, whose default scene is the mini one; the parser's default must load
    assert 'exec .venv/bin/fesed run "$@"' in (repo_root / "run").read_text()
    assert cli.DEFAULT_SCENE == "sheetflow-mini"
    args = cli.build_parser().parse_args(["run", "--out", "x"])
    assert args.scene is None and "sheetflow-mini" in cli.builtin_scenes()


def test_bed_and_sheetflow_tables_document_every_key(capsys):
    for cls in (Bed, SheetFlow):
        for f in dataclasses.fields(cls):
            assert f.metadata["doc"] and "units" in f.metadata and "range" in f.metadata
        assert "Attributes" in cls.__doc__
    assert main(["schema"]) == 0
    out = capsys.readouterr().out
    assert "sheetflow.phases [1]: an array of numbers in [0, 1), default [0.0, 0.1, 0.21," in out
    assert "particles.bed.diameter [m]: a number in (0, inf), required" in out


# ---- validation at the edge -----------------------------------------------------------------------------
MINI_HI = load_scene("sheetflow-mini").domain.hi
BAD = [
    (["domain.hi=[0.0048, 0.075, 0.00276]"], ["domain x length", "0.0048", "even number of row spacings",
                                              "set domain.hi[0] = 0.00478046"]),
    ([f"domain.hi=[{MINI_HI[0]}, 0.075, 0.0028]"], ["domain z length", "0.0028", "whole number",
                                                     "set domain.hi[2] = 0.00276"]),
    (["particles.bed.depth=2.5"], ["particles.bed.depth = 2.5 is outside the allowed range [3.00417, inf)",
                                   "(720 grains, 24 rows x 10 along z)"]),
    (["particles.bed.count=100"], ["give exactly one of particles.bed.count", "particles.bed.depth"]),
    (["particles.bed.spacing=1.1", "particles.bed.jitter=0.2"],
     ["particles.bed.spacing = 1.1 is outside the allowed range [1.4, inf)"]),
    (["particles.bed.jitter=0.6"], ["particles.bed.jitter = 0.6 is outside the allowed range [0, 0.5)"]),
    (["particles.bed.depth=400"], ["reaches y =", "above domain.hi[1] = 0.075"]),
    (["particles.bed.diameter=-1"], ["particles.bed.diameter = -1 is outside the allowed range (0, inf)"]),
    (["particles.bed.cache=\"\""], ['particles.bed.cache = ""']),
    (["sheetflow.phases=[0.21, 1.0]"], ["sheetflow.phases[1] = 1 is outside the allowed range [0, 1)"]),
    (["sheetflow.phases=[0.21, 0.21]"], ["sheetflow.phases = [0.21, 0.21]: each phase once"]),
    (["sheetflow.sample_every=1e-4"], ["sheetflow.sample_every = 0.0001 is outside the allowed range"]),
    (["coupling.implicit_drag=false", "fluid.column.dt=0.003125", "dem.dt=6.25e-6"],
     ["fluid.column.dt = 0.003125 is outside the allowed range (0, 0.000896501]", "implicit_drag = true"]),
    (["domain.periodic=[true, true, true]"], ["domain.periodic = [True, True, True]", "[true, false, true]"]),
]


@pytest.mark.parametrize("command", ["check", "run"])
@pytest.mark.parametrize("overrides,expected", BAD)
def test_bad_bed_input_is_one_clear_error_and_nothing_is_written(command, overrides, expected, tmp_path,
                                                                 capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = [command, "sheetflow-mini"] + [a for o in overrides for a in ("--set", o)]
    if command == "run":
        args += ["--out", str(tmp_path / "out")]
    assert main(args) == 2
    err = capsys.readouterr().err
    for text in expected:
        assert text in err, err
    assert not list(tmp_path.iterdir())  # no output folder, no bed cache


def test_sheetflow_table_needs_a_bed_and_the_wave(tmp_path, capsys):
    raw, _ = read_raw("settling-grain")  # a coupled scene without a bed
    text = builtin_scenes()["settling-grain"].read_text() + "\n[sheetflow]\nspin_up_periods = 1\n"
    path = tmp_path / "s.toml"
    path.write_text(text)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "[sheetflow] records the sheet flow" in err and "[particles.bed]" in err and "wave" in err
    assert raw["name"] == "settling-grain"


def test_sheetflow_outputs_default_on_with_a_bed_and_the_wave_only(tmp_path):
    text = builtin_scenes()["sheetflow-mini"].read_text().split("\n[sheetflow]")[0]
    path = tmp_path / "s.toml"
    path.write_text(text)
    assert load_scene(path).sheetflow == SheetFlow(sample_every=0.05)  # the defaults: the paper's phases
    wave = text.split("[fluid.forcing]")[1].split("[fluid.column]")[0]
    text = text.replace(wave, '\nkind = "pressure-gradient"\ndpdx = 0.0\n\n')
    path.write_text(text.replace('start = "laminar-periodic"', 'start = "rest"'))
    assert load_scene(path).sheetflow is None


def test_explicit_drag_limit_is_the_relaxation_time():
    from fesed.closures import drag_law
    from fesed.scene.coupling_checks import explicit_drag_limit

    d, eps_s = 4.6e-4, 0.6
    K = drag_law("syamlal-obrien")(d, 1e-6, 1 - eps_s, 1000.0, 1e-3)
    beta = eps_s * K / (math.pi / 6 * d**3)
    assert explicit_drag_limit("syamlal-obrien", d, 2650.0, 1000.0, 1e-3) == pytest.approx(2e3 * 0.4 / beta)
    assert 5e-4 < explicit_drag_limit("syamlal-obrien", d, 2650.0, 1000.0, 1e-3) < 2e-3
    assert ROW == pytest.approx(math.sqrt(3) / 2)
