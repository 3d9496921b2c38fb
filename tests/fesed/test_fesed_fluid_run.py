"""Fluid-only runs through `fesed run`: summary.json with profiles and the Stokes-layer error, the plot,
the XDMF fields (channel), a solver failure (exit 3, last good output kept) and an interrupted run."""

import json

import numpy as np
import pytest

from fesed.cli import main
from fesed.scene.tables import Scene, load_scene

ONE_D, TWO_D = "stokes-layer-1dv", "stokes-layer"
SHORT = ["run.t_end=1.25", "run.progress=false"]  # a quarter period: 50 steps, 11 outputs


def _sets(overrides):
    return [a for o in overrides for a in ("--set", o)]


def _summary(folder):
    return json.loads((folder / "summary.json").read_text())


def test_short_1dv_stokes_layer_run_writes_profiles_and_the_error(in_tmp, capsys):
    overrides = SHORT + ["fluid.column.n_cells=50"]
    assert main(["run", ONE_D, "--out", "out"] + _sets(overrides)) == 0
    printed = capsys.readouterr().out
    assert "fluid column (1DV, 50 cells" in printed and "closure laminar" in printed  # active models
    out = in_tmp / "out"
    s = _summary(out)
    assert s["status"] == "ok" and s["nsteps"] == 50 and s["time_reached"] == pytest.approx(1.25)
    prof = s["profiles"]
    y, t, ux, ua = (np.asarray(prof[k]) for k in ("y", "t", "ux", "ux_analytic"))
    assert y.shape == (50,) and t.shape == (11,) and ux.shape == (11, 50) and ua.shape == (11, 50)
    assert np.all(np.diff(y) > 0) and 0 < y[0] < y[-1] < 0.075
    np.testing.assert_allclose(t, np.arange(11) * 0.125, atol=1e-12)
    st = s["measurements"]["stokes_layer"]
    assert st["max_error"] < 5e-3 and st["amplitude"] == pytest.approx(0.128, rel=1e-3)
    assert np.max(np.abs(ux - ua)) / st["amplitude"] == pytest.approx(st["max_error"])
    assert s["active"]["fluid_mode"] == "column" and s["active"]["closure"] == "laminar"
    assert s["active"]["periodic_axes"] == ["x", "z"]
    resolved = load_scene(ONE_D, overrides)
    assert Scene.from_dict(s["scene"]) == resolved and Scene.from_toml(out / "scene.toml") == resolved
    assert (out / "profiles.png").stat().st_size > 10_000 and s["outputs"]["plot"] == "profiles.png"


def test_spalart_allmaras_channel_run_meets_the_mkm_bound(in_tmp, capsys):
    overrides = ["fluid.column.closure=spalart-allmaras", "run.progress=false"]
    assert main(["run", "channel-les", "--out", "out"] + _sets(overrides)) == 0
    assert "closure spalart-allmaras" in capsys.readouterr().out
    s = _summary(in_tmp / "out")
    ch = s["measurements"]["channel"]
    assert s["status"] == "ok" and ch["steady_change"] < 1e-8
    assert ch["wall_shear_over_u_tau2"] == pytest.approx(1.0, rel=1e-6)
    assert ch["mkm_max_rel_error_y_plus_gt_30"] <= 0.05   # measured 1.5 %
    nt, nu_t = (np.asarray(s["profiles"][k]) for k in ("nu_tilde", "nu_t"))
    assert nt.shape == nu_t.shape == np.shape(s["profiles"]["ux"]) and nt.min() >= 0.0
    assert np.all(nu_t <= nt + 1e-15)   # nu_t = nu tilde fv1, fv1 < 1


def test_short_2d_channel_run_writes_xdmf_and_layer_averaged_profiles(in_tmp, capsys):
    overrides = ["run.t_end=0.25", "run.progress=false", "fluid.channel.ny=16", "fluid.channel.grading=8.0"]
    assert main(["run", TWO_D, "--out", "out"] + _sets(overrides)) == 0
    assert "periodic x" in capsys.readouterr().out
    out = in_tmp / "out"
    s = _summary(out)
    assert s["status"] == "ok" and s["nsteps"] == 10 and s["mode"] == "channel"
    assert np.shape(s["profiles"]["ux"]) == (3, 16) and np.shape(s["profiles"]["ux_analytic"]) == (3, 16)
    assert s["measurements"]["stokes_layer"]["averaging"] == "layer means"
    assert s["measurements"]["stokes_layer"]["max_error"] < 5e-3
    assert s["active"]["sgs_model"] == "none" and s["active"]["scheme"].startswith("ipcs")
    assert (out / "fluid.xdmf").is_file() and (out / "fluid.h5").stat().st_size > 0
    assert "<Grid" in (out / "fluid.xdmf").read_text()
    assert Scene.from_dict(s["scene"]) == load_scene(TWO_D, overrides)


def test_column_solver_failure_exits_3_and_keeps_the_last_good_output(in_tmp, capsys, monkeypatch):
    from fesed.column import solver as column_solver

    real_step = column_solver.ColumnSolver.step

    def failing_step(self):
        if self.step_count == 12:  # the 13th step fails; outputs were taken at steps 0, 5, 10
            raise column_solver.ColumnSolverError(self.step_count + 1, self.t, "u", "non-finite values")
        real_step(self)

    monkeypatch.setattr(column_solver.ColumnSolver, "step", failing_step)
    rc = main(["run", ONE_D, "--out", "out"] + _sets(SHORT))
    err = capsys.readouterr().err
    assert rc == 3
    assert "fluid solver failure at step 13" in err and "t = 0.3 s" in err and "sub-solve 'momentum'" in err
    assert "last good output: t = 0.25 s" in err and "Traceback" not in err
    s = _summary(in_tmp / "out")
    assert s["status"] == "solver-failure" and s["nsteps"] == 12
    assert (
        s["failure"]["step"] == 13 and s["failure"]["subsolve"] == "momentum" and s["failure"]["field"] == "u"
    )
    assert s["failure"]["last_good_output"] == pytest.approx(0.25)
    assert np.shape(s["profiles"]["ux"]) == (3, 100) and s["profiles"]["t"][-1] == pytest.approx(0.25)


def test_interrupted_fluid_run_leaves_a_summary(in_tmp, monkeypatch):
    from fesed.column import solver as column_solver

    real_step = column_solver.ColumnSolver.step

    def interrupted_step(self):
        if self.step_count == 7:
            raise KeyboardInterrupt
        real_step(self)

    monkeypatch.setattr(column_solver.ColumnSolver, "step", interrupted_step)
    assert main(["run", ONE_D, "--out", "out"] + _sets(SHORT)) == 130
    s = _summary(in_tmp / "out")
    assert s["status"] == "interrupted" and s["nsteps"] == 7 and len(s["profiles"]["t"]) == 2


def test_fluid_run_refuses_a_non_empty_out(in_tmp, capsys):
    (in_tmp / "out").mkdir()
    (in_tmp / "out" / "notes.txt").write_text("mine")
    assert main(["run", ONE_D, "--out", "out"] + _sets(SHORT)) == 2
    assert "not empty" in capsys.readouterr().err
    assert [p.name for p in (in_tmp / "out").iterdir()] == ["notes.txt"]


def test_default_output_folder_is_runs_scene_name(in_tmp):
    assert main(["run", ONE_D] + _sets(SHORT + ["output.plots=false"])) == 0
    assert (in_tmp / "runs" / ONE_D / "summary.json").is_file()
    assert not (in_tmp / "runs" / ONE_D / "profiles.png").exists()
    assert main(["run", ONE_D] + _sets(SHORT + ["output.plots=false"])) == 0
    assert (in_tmp / "runs" / f"{ONE_D}-2" / "summary.json").is_file()
