"""Bad coupled scenes (settling-grain + overrides): each error names its dotted key, exit status 2, and no
output folder is created, for both `fesed check` and `fesed run`."""

import pytest

from fesed.cli import main
from fesed_cli_checks import check_bad_override

SG, FB = "settling-grain", "fluidized-bed"

CASES = {
    "implicit drag without a drag law": (
        SG,
        ["coupling.implicit_drag=true", "coupling.drag=none"],
        ["coupling.implicit_drag = true needs a drag law"],
    ),
    "unknown drag law, nearest suggested": (
        SG,
        ["coupling.drag=syamlal-obrein"],
        ["coupling.drag = 'syamlal-obrein' is not a drag law", "did you mean 'syamlal-obrien'"],
    ),
    "fluid dt not a multiple of dem.dt": (
        SG,
        ["dem.dt=3e-6"],
        ["fluid.column.dt = 0.0002 s must be an integer multiple of dem.dt = 3e-06 s"],
    ),
    "particle above the fluid column": (
        SG,
        ["particles.list[0].position=[0.005, 0.03, 0.005]"],
        ["particles.list[0]"],
    ),
    "box taller than the column": (
        SG,
        ["domain.hi=[0.01, 0.03, 0.01]"],
        ["domain y range", "fluid.column.H"],
    ),
    "buoyancy counted twice": (
        SG,
        ["body.buoyancy_density=1000"],
        ["body.buoyancy_density", "coupling.buoyancy"],
    ),
    "column not periodic horizontally": (
        FB,
        ["domain.periodic=[false, false, true]"],
        ["domain.periodic", "[true, false, true]"],
    ),
    "eps_s cap out of range": (SG, ["coupling.eps_s_cap=1.5"], ["coupling.eps_s_cap = 1.5", "(0, 1]"]),
    "negative bandwidth": (SG, ["coupling.bandwidth=-1e-3"], ["coupling.bandwidth = -0.001", "units: m"]),
    "unknown coupling key": (
        SG,
        ["coupling.lfit=true"],
        ["unknown key 'coupling.lfit'", "did you mean 'coupling.lift'"],
    ),
    "zero averaging steps": (SG, ["coupling.averaging_steps=0"], ["coupling.averaging_steps = 0"]),
    "dispersion without a drag law": (
        SG,
        ["coupling.dispersion=true", "coupling.drag=none"],
        ["coupling.dispersion = true needs a drag law"],
    ),
    "dispersion time scale zero": (
        SG,
        ["coupling.dispersion=true", "coupling.dispersion_time_scale=0"],
        ["coupling.dispersion_time_scale = 0", "(0, inf)"],
    ),
    "dispersion with the LES channel": (
        "sheetflow-case2",
        ["coupling.dispersion=true"],
        ["coupling.dispersion = true: allowed only with fluid.mode = \"column\""],
    ),
    "spalart-allmaras over a bed of grains": (
        "sheetflow-case2-small",
        ['fluid.column.closure="spalart-allmaras"', "fluid.column.bed_length_limit=false"],
        ['fluid.column.closure = "spalart-allmaras": its wall distance is the height above y = 0'],
    ),
    "free-stream control without the wave": (
        SG,
        ['fluid.column.forcing_control="free-stream"'],
        ["fluid.column.forcing_control", "none without the wave forcing"],
    ),
    "output more often than the fluid steps": (
        SG,
        ["run.output_every=1e-4"],
        ["run.output_every = 0.0001", "fluid.column.dt"],
    ),
    "channel mode with the column table": (
        SG,
        ["fluid.mode=channel"],
        ["[fluid.column] is given but fluid.mode"],
    ),
}


@pytest.mark.parametrize("scene, overrides, expected", CASES.values(), ids=CASES.keys())
@pytest.mark.parametrize("command", ["check", "run"])
def test_bad_coupled_input_names_the_key_and_writes_nothing(command, scene, overrides, expected, tmp_path,
                                                            capsys):
    check_bad_override(command, scene, overrides, expected, tmp_path, capsys)


def test_coupling_table_without_a_fluid_is_rejected(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["run", "two-sphere-collision", "--set", "coupling.drag=stokes", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "[coupling] couples particles to a fluid, but the scene has no [fluid]" in err
    assert not out.exists()
