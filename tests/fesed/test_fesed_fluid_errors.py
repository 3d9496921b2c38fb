"""Bad fluid scenes and overrides: each error names its dotted key (and range / units or the allowed values),
and no output folder is created."""

import pytest

from fesed.cli import main
from fesed_cli_checks import check_bad_file, check_bad_override

ONE_D, TWO_D, LES = "stokes-layer-1dv", "stokes-layer", "channel-les"

# (scene, --set overrides, substrings the error must contain)
OVERRIDE_CASES = {
    "unknown key, nearest suggested": (
        ONE_D,
        ["fluid.column.n_cels=50"],
        ["unknown key 'fluid.column.n_cels'", "did you mean 'fluid.column.n_cells'"],
    ),
    "key in the wrong fluid table": (
        ONE_D,
        ["fluid.forcing.n_cells=50"],
        ["'fluid.forcing.n_cells'", "did you mean 'fluid.column.n_cells'"],
    ),
    "negative viscosity (column)": (
        ONE_D,
        ["fluid.column.nu=-1e-6"],
        ["fluid.column.nu = -1e-06", "(0, inf)", "units: m^2/s"],
    ),
    "negative viscosity (channel)": (
        TWO_D,
        ["fluid.channel.nu=-1e-6"],
        ["fluid.channel.nu = -1e-06", "(0, inf)", "units: m^2/s"],
    ),
    "zero cells": (
        ONE_D,
        ["fluid.column.n_cells=0"],
        ["fluid.column.n_cells = 0", "[1, inf)", "dimensionless"],
    ),
    "zero channel layers": (TWO_D, ["fluid.channel.ny=0"], ["fluid.channel.ny = 0", "[1, inf)"]),
    "unknown closure": (
        ONE_D,
        ["fluid.column.closure=k-omga"],
        [
            'fluid.column.closure = "k-omga"',
            'did you mean "k-omega"',
            '"laminar", "k-omega", "spalart-allmaras", "mixing-length"',
        ],
    ),
    "unknown mode": (
        ONE_D,
        ["fluid.mode=chanel"],
        ['fluid.mode = "chanel"', 'did you mean "channel"', '"column"'],
    ),
    "unknown SGS model": (
        TWO_D,
        ["fluid.channel.sgs.model=kEqn"],
        ["fluid.channel.sgs.model", 'did you mean "keqn"'],
    ),
    "dt zero": (ONE_D, ["fluid.column.dt=0"], ["fluid.column.dt = 0", "(0, inf)", "units: s"]),
    "dt negative (channel)": (
        TWO_D,
        ["fluid.channel.dt=-0.01"],
        ["fluid.channel.dt = -0.01", "(0, inf)", "units: s"],
    ),
    "zero period": (ONE_D, ["fluid.forcing.period=0"], ["fluid.forcing.period = 0", "(0, inf)", "units: s"]),
    "negative wave amplitude": (ONE_D, ["fluid.forcing.u1=-1"], ["fluid.forcing.u1 = -1", "[0, inf)", "m/s"]),
    "grading out of range": (ONE_D, ["fluid.column.grading=11"], ["fluid.column.grading = 11", "[0, 10]"]),
    "degree below Taylor-Hood": (TWO_D, ["fluid.channel.degree=1"], ["fluid.channel.degree = 1", "[2, 4]"]),
    "3D cell in a 2D channel (solver's ValueError, reworded)": (
        TWO_D,
        ["fluid.channel.cell=hexahedron"],
        ["fluid.channel.cell = 'hexahedron'", "triangle, quadrilateral", "2D"],
    ),
    "wall-law start with the wave (solver's ValueError)": (
        ONE_D,
        ["fluid.column.start=wall-law"],
        ["fluid.column.start = 'wall-law'", "laminar-periodic"],
    ),
    "table of the other mode": (
        ONE_D,
        ["fluid.channel.ny=8"],
        ['[fluid.channel] is given but fluid.mode = "column"'],
    ),
    "dpdx with the wave": (
        LES,
        ["fluid.forcing.kind=wave", "fluid.forcing.dpdx=-1"],
        ['fluid.forcing.dpdx is used only with fluid.forcing.kind = "pressure-gradient"'],
    ),
    "unknown PETSc sub-solve": (
        TWO_D,
        ["fluid.channel.scheme.petsc_options.presure.pc_type=gamg"],
        ["fluid.channel.scheme.petsc_options.presure", "did you mean 'pressure'"],
    ),
    "PETSc option the closure ignores": (
        LES,
        ["fluid.column.petsc_options.snes_max_it=5"],
        ["fluid.column.petsc_options.snes_max_it", "fesed_column_komega_"],
    ),
    "t_end shorter than a fluid step": (
        ONE_D,
        ["run.t_end=0.01"],
        ["run.t_end = 0.01", "[0.025, inf)", "units: s", "fluid.column.dt"],
    ),
    "DEM table without particles": (
        ONE_D,
        ["contact.kn=20", "contact.restitution=0.5", "contact.friction=0.4"],
        ["[contact] is a DEM table, but the scene has no [particles]"],
    ),
    "wrong type in a fluid table": (
        ONE_D,
        ['fluid.column.n_cells="many"'],
        ["fluid.column.n_cells", "expected an integer"],
    ),
}

GOOD = """
name = "fluid-file"
[run]
t_end = 0.05
output_every = 0.025
[fluid]
mode = "column"
[fluid.column]
n_cells = 20
"""
FILE_CASES = {
    "file: neither particles nor fluid": (
        GOOD.split("[fluid]")[0],
        ["missing required table [particles]", "neither [particles] nor [fluid]"],
    ),
    "file: fluid without mode": (
        GOOD.replace('mode = "column"\n', ""),
        ["missing required key 'fluid.mode'"],
    ),
    "file: pressure gradient without dpdx or dt": (
        GOOD + '[fluid.forcing]\nkind = "pressure-gradient"\n',
        ["missing required key 'fluid.forcing.dpdx'", "Pa/m", "missing required key 'fluid.column.dt'"],
    ),
    "file: walls without particles": (
        GOOD + "[[walls]]\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\n",
        ["[[walls]] are DEM walls, but the scene has no [particles]"],
    ),
    "file: domain without particles": (
        GOOD + "[domain]\nlo = [0.0, 0.0, 0.0]\nhi = [1.0, 1.0, 1.0]\n",
        ["[domain] is a DEM table, but the scene has no [particles]"],
    ),
    "file: particles without a contact law": (
        GOOD + "[[particles.list]]\nposition = [0.0, 0.0, 0.0]\ndiameter = 1e-3\ndensity = 2650.0\n",
        ["missing required table [contact]", "needed with [particles]", "missing required table [domain]"],
    ),
}


@pytest.mark.parametrize("scene, overrides, expected", OVERRIDE_CASES.values(), ids=OVERRIDE_CASES.keys())
@pytest.mark.parametrize("command", ["check", "run"])
def test_bad_fluid_override_is_reported_and_nothing_written(
    command, scene, overrides, expected, tmp_path, capsys
):
    check_bad_override(command, scene, overrides, expected, tmp_path, capsys)


@pytest.mark.parametrize("text, expected", FILE_CASES.values(), ids=FILE_CASES.keys())
def test_bad_fluid_scene_file_is_reported_and_nothing_written(text, expected, tmp_path, capsys):
    check_bad_file(text, expected, tmp_path, capsys)


def test_the_good_fluid_file_is_valid(tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text(GOOD)
    assert main(["check", str(path)]) == 0, capsys.readouterr().err
