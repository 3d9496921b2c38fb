"""CLI conventions of `fesed run` (issue 19 item 6): thermo rows and thermo.csv, -q and -v, PETSc options
passed through to PETSc's options database (on the command line and in PETSC_OPTIONS), the headline.

Thermo values are checked against physics the rows do not compute themselves: the two-sphere collision's
kinetic energy before contact is 2 x m v^2 / 2 of the scene's grains, after it e^2 times that (equal
spheres head-on, e the restitution the collision probe measured); contacts and overlap are non-zero exactly
while the probe says the spheres touch; a cubic lattice with spacing s < d has 3 n^2 (n - 1) touching
pairs, each overlapping (d - s) / d, as dem.contacts() lists them."""

import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from fesed.cli import main, parse_args
from fesed.runs import command, dispatch
from fesed.runs.petsc_options import split_petsc_args
from fesed.runs.thermo import COLUMNS, grain_values, read_thermo

TWO = "two-sphere-collision"
D, RHO, V0 = 2.7e-4, 2650.0, 0.1  # the scene's grains [m], [kg/m^3], approach speed of each [m/s]


@pytest.fixture(scope="module")
def collision(tmp_path_factory):
    out = tmp_path_factory.mktemp("thermo") / "two"
    assert main(["run", TWO, "--out", str(out), "--no-progress", "--thermo", "25"]) == 0
    return out, json.loads((out / "summary.json").read_text()), read_thermo(out)


def test_thermo_csv_has_the_columns_and_a_row_every_n_steps(collision):
    out, s, th = collision
    header = (out / "thermo.csv").read_text().splitlines()[0].split(",")
    assert header == list(COLUMNS)
    assert th["step"].tolist() == list(range(0, 501, 25))
    np.testing.assert_allclose(th["t_s"], th["step"] * 8e-7, rtol=1e-9)
    assert s["thermo"]["every_steps"] == 25 and s["thermo"]["rows"] == 21
    assert s["thermo"]["last"]["step"] == 500


def test_thermo_kinetic_energy_before_and_after_the_collision(collision):
    _, s, th = collision
    m = RHO * math.pi / 6.0 * D**3
    ke0 = 2 * 0.5 * m * V0**2
    assert th["kinetic_energy_J"][0] == pytest.approx(ke0, rel=1e-12)
    e = s["measurements"]["collision"]["restitution"]
    # head-on, equal spheres, no rotation: the centre of mass is at rest, KE after = e^2 KE before
    assert th["kinetic_energy_J"][-1] == pytest.approx(e**2 * ke0, rel=1e-6)


def test_thermo_contacts_and_overlap_while_the_spheres_touch(collision):
    _, s, th = collision
    c = s["measurements"]["collision"]
    t0 = c["contact_time_analytic_s"]  # (the probe's contact start and end are not in the summary)
    touching = th["contacts"] > 0
    assert touching.any() and set(th["contacts"].tolist()) <= {0.0, 1.0}
    assert np.all(th["max_overlap_d"][touching] > 0) and np.all(th["max_overlap_d"][~touching] == 0)
    # the rows in contact span at most the contact time (plus one row interval on each side)
    t_touch = th["t_s"][touching]
    assert t_touch.max() - t_touch.min() <= t0 + 2 * 25 * 8e-7
    # the largest overlap: the spring-dashpot's, below v0 sqrt(m_eff / kn) (the undamped bound)
    m_eff = RHO * math.pi / 6.0 * D**3 / 2
    assert th["max_overlap_d"].max() < 2 * V0 * math.sqrt(m_eff / 20.0) / D


def test_grain_values_of_an_overlapping_lattice_match_dem_contacts():
    from fesed.runs.dem_only import build_dem
    from fesed.scene.tables import load_scene

    n, s = 4, 0.95 * 2.7e-4  # spacing below d = 2.7e-4 m: nearest neighbours overlap 5 % of d
    scene = load_scene("bed-settle", [f"particles.lattice.counts=[{n},{n},{n}]", f"particles.lattice.spacing={s}",
                                      "particles.lattice.jitter=0.0", "particles.lattice.origin=[2e-4,2e-4,2e-4]",
                                      "particles.allow_overlap=true",
                                      "run.t_end=1e-4"])
    dem = build_dem(scene)
    ke, ratio, pairs = grain_values(dem)
    contacts = dem.contacts()
    assert pairs == len(contacts.i) == 3 * n * n * (n - 1)
    assert ratio == pytest.approx((2.7e-4 - s) / 2.7e-4, rel=1e-9)
    assert ke == 0.0


def test_quiet_prints_the_headline_only_and_verbose_the_phases(tmp_path, capsys):
    assert main(["run", TWO, "--out", str(tmp_path / "q"), "-q"]) == 0
    out = capsys.readouterr()
    assert "active terms" not in out.out and "KinEng" not in out.out and out.err == ""
    assert "collision: e = " in out.out and "kinetic energy" in out.out
    assert main(["run", TWO, "--out", str(tmp_path / "v"), "-v", "--no-progress", "--thermo", "0"]) == 0
    out = capsys.readouterr().out
    assert "phases: setup" in out and "KinEng" not in out and not (tmp_path / "v" / "thermo.csv").exists()
    assert main(["run", TWO, "--out", str(tmp_path / "n"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "active terms" in out and out.count("KinEng") == 1 and "phases:" not in out


def test_bad_thermo_interval_is_an_error_before_anything_is_written(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", TWO, "--out", str(tmp_path / "x"), "--thermo", "-3"])
    assert info.value.code == 2 and "--thermo = -3 is outside the allowed range" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_petsc_options_are_split_from_the_command_line():
    rest, opts = split_petsc_args(["sc", "-fesed_pressure_ksp_type", "cg", "-ksp_monitor", "-q", "--out", "o",
                                   "-fesed_x_ksp_rtol", "-1e-3", "-v", "--set", "a=1"])
    assert rest == ["sc", "-q", "--out", "o", "-v", "--set", "a=1"]
    assert opts == {"fesed_pressure_ksp_type": "cg", "ksp_monitor": None, "fesed_x_ksp_rtol": "-1e-3"}
    args = parse_args(["run", "sc", "-fesed_pressure_ksp_type", "cg", "-v"])
    assert args.scene == "sc" and args.petsc == {"fesed_pressure_ksp_type": "cg"} and args.verbosity == 1
    with pytest.raises(SystemExit):  # a stray non-option token is still an error
        parse_args(["run", "sc", "extra"])


def test_petsc_options_are_in_the_database_during_the_run_and_gone_after(tmp_path, monkeypatch, capsys):
    from petsc4py import PETSc

    seen = {}
    real = dispatch.run_dem_scene

    def spy(*args, **kwargs):
        seen.update(PETSc.Options().getAll())
        return real(*args, **kwargs)

    monkeypatch.setattr(dispatch, "run_dem_scene", spy)
    assert main(["run", TWO, "--out", str(tmp_path / "o"), "--no-progress", "-fesed_pressure_ksp_type", "cg",
                 "-fesed_test_flag"]) == 0
    assert seen["fesed_pressure_ksp_type"] == "cg" and "fesed_test_flag" in seen
    left = PETSc.Options().getAll()
    assert "fesed_pressure_ksp_type" not in left and "fesed_test_flag" not in left


def _run_column(tmp_path, args, env_extra):
    """`fesed run stokes-layer-1dv` for 3 steps in a subprocess: stdout, stderr."""
    env = dict(os.environ, **env_extra)
    cmd = [sys.executable, "-c", "import sys; from fesed.cli import main; sys.exit(main())", "run",
           "stokes-layer-1dv", "--out", str(tmp_path), "--no-progress", "--set", "run.t_end=0.06",
           "--set", "run.output_every=0.06", "--set", "output.plots=false", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    return p.stdout


@pytest.mark.parametrize("how", ["command line", "PETSC_OPTIONS"])
def test_petsc_options_reach_the_column_solvers_ksp(how, tmp_path):
    opts = ["-fesed_column_momentum_ksp_type", "gmres", "-fesed_column_momentum_ksp_view"]
    if how == "command line":
        out = _run_column(tmp_path, opts, {})
    else:
        out = _run_column(tmp_path, [], {"PETSC_OPTIONS": " ".join(opts)})
    # -ksp_view prints the KSP as PETSc set it up: the prefix and the type given (the default is preonly)
    assert "KSP Object: (fesed_column_momentum_)" in out
    views = out.split("KSP Object: (fesed_column_momentum_)")[1:]
    assert views and all("type: gmres" in v.split("PC Object")[0] for v in views)


def test_a_restarted_run_continues_its_thermo_csv_bit_for_bit(collision, tmp_path, capsys):
    """Cut at t = 2e-4 s (step 250, a checkpoint) and extended to 4e-4 s by a restart: thermo.csv ends as
    the uninterrupted run's, byte for byte (the rows from the restart's step on are written again)."""
    full, _, _ = collision
    cut = tmp_path / "cut"
    assert main(["run", TWO, "--out", str(cut), "--no-progress", "--thermo", "25", "--set", "run.t_end=2e-4",
                 "--checkpoint-every", "1e-4"]) == 0
    assert read_thermo(cut)["step"].tolist()[-1] == 250
    assert main(["run", "--restart", str(cut), "--set", "run.t_end=4e-4", "--no-progress", "--thermo", "25"]) == 0
    assert (cut / "thermo.csv").read_text() == (full / "thermo.csv").read_text()


def test_a_fluid_run_ends_with_its_top_velocity_on_eq_12(tmp_path, capsys):
    """The 1DV Stokes layer (u1/10 of case 2): far above the layer (delta = sqrt(2 nu / omega) = 1.3 mm,
    the top at 74 mm) the headline's U top is the free stream of eq. 12 at the end time."""
    from fesed.sheetflow.run import free_stream

    assert main(["run", "stokes-layer-1dv", "--out", str(tmp_path), "--no-progress", "-q",
                 "--set", "run.t_end=0.5", "--set", "output.plots=false"]) == 0
    m = re.search(r"U top (\S+) m/s \(y = (\S+) m\) at t = (\S+) s", capsys.readouterr().out)
    assert m and float(m.group(3)) == 0.5
    assert float(m.group(1)) == pytest.approx(free_stream(0.5, 0.106, 0.022, 5.0), rel=1e-3)
