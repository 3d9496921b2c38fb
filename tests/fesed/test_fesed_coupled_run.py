"""Coupled CFD-DEM scenes through the CLI: `fesed check` of the built-ins, and a short settling-grain run
that writes summary.json (profiles, timings, the settling measurement) and particles.pvd with the fluid
force components as point data."""

import json

import meshio
import numpy as np
import pytest

from fesed.cli import main
from fesed.scene.coupling_tables import Coupling
from fesed.scene.tables import load_scene
from coupled_channel_scene import CHANNEL_2D


# sub-steps per fluid step of the defaults (benchmarks/speed_accuracy.py): t_c/20.4 at 2e-4 s and 4e-4 s
@pytest.mark.parametrize(("name", "substeps"), [("settling-grain", 28), ("fluidized-bed", 80)])
def test_builtin_coupled_scene_checks(name, substeps, capsys):
    assert main(["check", name]) == 0
    out = capsys.readouterr().out
    assert "coupling: drag syamlal-obrien" in out and f"{substeps} DEM sub-steps per fluid step" in out
    scene = load_scene(name)
    assert scene.kind == "coupled" and isinstance(scene.coupling, Coupling)
    assert scene.coupling.bandwidth > 0
    assert type(scene).from_dict(scene.to_dict()) == scene


def test_short_settling_grain_run(tmp_path, capsys):
    out = tmp_path / "sg"
    rc = main(["run", "settling-grain", "--out", str(out), "--set", "run.t_end=0.02", "--set",
               "run.output_every=0.01", "--set", "run.progress=false"])
    text = capsys.readouterr()
    assert rc == 0, text.err
    assert "terminal velocity" in text.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["kind"] == "coupled"
    assert summary["coupling_steps"] == 100 and summary["coupling"]["substeps"] == 28
    assert summary["dem_steps"] == 2_800
    for phase in ("locate", "average", "fluid", "evaluate", "forces", "dem"):
        assert summary["timers_s"][f"coupling.{phase}"] >= 0.0
    prof = summary["profiles"]
    assert prof["t"] == pytest.approx([0.0, 0.01, 0.02])
    assert len(prof["eps_s"]) == 3 and len(prof["eps_s"][0]) == len(prof["y"]) == len(prof["ux"][0])
    assert max(prof["eps_s"][-1]) > 0.0
    s = summary["measurements"]["settling"]
    assert 0.0 < s["terminal_velocity_m_s"] < s["drag_law_terminal_velocity_m_s"]  # still accelerating
    assert (out / "particles.pvd").is_file() and summary["snapshots"]["count"] == 3
    mesh = meshio.read(out / "particles_000002.vtu")
    for name in ("drag", "lift", "pressure", "buoyancy", "fluid_force", "velocity"):
        assert mesh.point_data[name].shape == (1, 3)
    assert mesh.point_data["drag"][0, 1] > 0.0 and mesh.point_data["buoyancy"][0, 1] > 0.0
    assert np.all(mesh.point_data["lift"] == 0.0)
    assert (out / "scene.toml").is_file()
    assert main(["check", str(out / "scene.toml")]) == 0


def test_coupled_blow_up_stops_the_run_with_exit_3(tmp_path, capsys):
    out = tmp_path / "sg"
    rc = main(["run", "settling-grain", "--out", str(out), "--set", "run.t_end=0.02", "--set",
               "dem.max_speed=0.01", "--set", "run.progress=false"])
    err = capsys.readouterr().err
    assert rc == 3 and "numerical blow-up at coupling step" in err and "dem.max_speed" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "blow-up" and summary["blow_up"]["particle_id"] == 0
    assert summary["time_reached"] < 0.02


def test_default_output_folder_is_not_overwritten(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    args = ["run", "settling-grain", "--set", "run.t_end=0.002", "--set", "run.output_every=0.002",
            "--set", "run.progress=false"]
    assert main(args) == 0 and main(args) == 0
    assert (tmp_path / "runs/settling-grain/summary.json").is_file()
    assert (tmp_path / "runs/settling-grain-2/summary.json").is_file()




def test_short_coupled_channel_run(tmp_path, capsys):
    path = tmp_path / "ch.toml"
    path.write_text(CHANNEL_2D)
    out = tmp_path / "ch"
    assert main(["check", str(path)]) == 0
    rc = main(["run", str(path), "--out", str(out), "--set", "run.progress=false"])
    assert rc == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["coupling_steps"] == 20
    assert summary["coupling"]["pressure_model"] == "B" and "lift" in summary["coupling"]["feedback"]
    assert len(summary["profiles"]["t"]) == 3 and max(summary["profiles"]["eps_s"][-1]) > 0
    mesh = meshio.read(out / "particles_000002.vtu")
    assert np.abs(mesh.point_data["lift"]).max() > 0 and np.all(mesh.point_data["velocity"][:, 1] < 0)


@pytest.mark.parametrize("overrides, expected", [
    (["domain.hi=[0.005, 0.008, 0.002]", "particles.lattice.counts=[6, 3, 3]"],
     ["domain x range", "fluid.channel.length = 0.004"]),
    (["coupling.inflow=0.01"], ["coupling.inflow = 0.01 m/s", "1DV column"]),
    (["fluid.channel.dt=3.1e-5"], ["fluid.channel.dt = 3.1e-05 s must be an integer multiple of dem.dt"]),
])
def test_bad_coupled_channel_input(overrides, expected, tmp_path, capsys):
    path = tmp_path / "ch.toml"
    path.write_text(CHANNEL_2D)
    out = tmp_path / "out"
    rc = main(["run", str(path), "--out", str(out)] + [a for o in overrides for a in ("--set", o)])
    err = capsys.readouterr().err
    assert rc == 2 and all(e in err for e in expected), err
    assert not out.exists()


def test_fluidized_bed_with_implicit_drag_matches_explicit(tmp_path, capsys):
    """The [coupling] implicit_drag switch reaches the solver: a short fluidized-bed run with the implicit
    drag term carries the same bed weight (pressure drop / buoyant weight) as the explicit run."""
    ratios = {}
    for implicit in ("false", "true"):
        out = tmp_path / f"fb-{implicit}"
        rc = main(["run", "fluidized-bed", "--out", str(out), "--set", "run.t_end=0.04", "--set",
                   "run.output_every=0.02", "--set", "run.progress=false", "--set",
                   f"coupling.implicit_drag={implicit}", "--set", "output.plots=false"])
        assert rc == 0, capsys.readouterr().err
        summary = json.loads((out / "summary.json").read_text())
        assert summary["scene"]["coupling"]["implicit_drag"] is (implicit == "true")
        bed = summary["measurements"]["bed"]
        ratios[implicit] = (bed["pressure_drop_over_weight"], bed["mean_eps_f_core"])
    assert ratios["true"][0] == pytest.approx(ratios["false"][0], rel=0.02)
    assert ratios["true"][1] == pytest.approx(ratios["false"][1], abs=0.01)
