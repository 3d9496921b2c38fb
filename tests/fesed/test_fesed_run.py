"""Runs through the scene layer with the stand-in engine: snapshots, series, summary, blow-up, folders."""

import dataclasses
import json
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest
from fesed_test_scenes import TINY_BED

from fesed.cli import main
from fesed.runs.dem_only import run_dem_scene
from fesed.scene.tables import Scene, SceneError, load_scene

POINT_DATA = {
    "radius": (),
    "velocity": (3,),
    "omega": (3,),
    "force": (3,),
    "contacts": (),
    "id": (),
    "frozen": (),
}


def _sets(overrides):
    return [a for o in overrides for a in ("--set", o)]


def _series(folder):
    """(time, file) entries of particles.pvd."""
    root = ET.parse(folder / "particles.pvd").getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def test_tiny_bed_writes_readable_snapshots_and_summary(in_tmp, fake_engine, capsys):
    assert main(["run", "bed-settle", "--out", "out"] + _sets(TINY_BED)) == 0
    out = in_tmp / "out"
    series = _series(out)
    times = [t for t, _ in series]
    assert times[0] == 0.0 and times[-1] == pytest.approx(2e-5) and len(series) == 6  # every 2 of 10 steps
    assert np.all(np.diff(times) > 0)
    for _, name in series:
        mesh = meshio.read(out / name)
        assert mesh.points.shape == (27, 3) and mesh.cells[0].type == "vertex"
        assert set(mesh.point_data) == set(POINT_DATA)
        for key, shape in POINT_DATA.items():
            assert mesh.point_data[key].shape == (27, *shape), key
    last = meshio.read(out / series[-1][1])
    assert np.all(last.point_data["radius"] == 1.35e-4) and np.all(last.point_data["velocity"][:, 1] < 0)

    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["nsteps"] == 10 and summary["n_particles"] == 27
    assert Scene.from_dict(summary["scene"]) == load_scene("bed-settle", TINY_BED)
    assert {"setup", "stepping", "output", "checks", "measure", "dem.force"} <= set(summary["timers_s"])
    assert summary["particle_steps_per_second"] > 0 and summary["dt_over_tc"] == pytest.approx(
        2e-6 / 1.4567e-4, 1e-3
    )
    assert set(summary["measurements"]["slab"]) >= {"solid_fraction", "mean_contacts", "n_particles"}
    assert Scene.from_toml(out / "scene.toml") == load_scene("bed-settle", TINY_BED)
    printed = capsys.readouterr().out
    assert "bed-settle: ok after 10 of 10 steps" in printed and "solid fraction" in printed


def test_slab_measurement_counts_centres_in_the_slab(in_tmp, fake_engine):
    # Grains at y = a, 2a, 3a (a = 2.97e-4 m); a slab from 1.5a to 3.5a holds the upper two layers.
    summary = run_dem_scene(
        load_scene("bed-settle", TINY_BED + ["measure.slab=[4.455e-4, 1.0395e-3]"]),
        in_tmp / "out",
        progress=False,
        engine=fake_engine,
    )
    slab = summary["measurements"]["slab"]
    assert slab["n_particles"] == 18
    volume = 18 * np.pi / 6 * 2.7e-4**3
    assert slab["solid_fraction"] == pytest.approx(volume / (8.91e-4**2 * 2 * 2.97e-4))
    assert slab["mean_contacts"] == 0.0  # the lattice gaps stay open in 10 steps


def test_two_sphere_collision_measures_restitution_and_contact_time(in_tmp, fake_engine):
    summary = run_dem_scene(
        load_scene("two-sphere-collision"), in_tmp / "out", progress=False, engine=fake_engine
    )
    col = summary["measurements"]["collision"]
    assert col["restitution"] == pytest.approx(0.5, rel=0.02)
    assert col["contact_time_s"] == pytest.approx(col["contact_time_analytic_s"], rel=0.02)
    assert col["contact_time_analytic_s"] == pytest.approx(8.406e-5, rel=1e-3)
    assert col["approach_speed"] == pytest.approx(0.2)


def test_blow_up_is_reported_and_last_good_snapshot_kept(in_tmp, fake_engine, capsys):
    fake_engine.DEM.poison_at = 5  # velocities turn NaN after step 5; snapshots were taken at 0, 2, 4
    rc = main(["run", "bed-settle", "--out", "out"] + _sets(TINY_BED))
    err = capsys.readouterr().err
    assert rc == 3
    assert "numerical blow-up at step 5" in err and "particle id 26" in err and "particles_000002.vtu" in err
    out = in_tmp / "out"
    assert [f for _, f in _series(out)] == [f"particles_00000{i}.vtu" for i in range(3)]
    assert meshio.read(out / "particles_000002.vtu").points.shape == (27, 3)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "blow-up" and summary["blow_up"]["step"] == 5
    assert summary["blow_up"]["particle_id"] == 26 and "slab" not in summary["measurements"]


def test_speed_above_the_bound_is_a_blow_up(in_tmp, fake_engine):
    # the spheres start at 0.1 m/s: load_scene refuses max_speed = 0.05 (issue 20, defect 9), so the detector
    # is tested on a scene changed after validation
    with pytest.raises(SceneError, match=r"particles.list\[0\].velocity.*dem.max_speed = 0.05"):
        load_scene("two-sphere-collision", ["dem.max_speed=0.05"])
    scene = load_scene("two-sphere-collision")
    scene = dataclasses.replace(scene, dem=dataclasses.replace(scene.dem, max_speed=0.05))
    summary = run_dem_scene(scene, in_tmp / "out", progress=False, engine=fake_engine)
    assert summary["status"] == "blow-up" and "dem.max_speed" in summary["blow_up"]["reason"]


def test_interrupted_run_leaves_a_valid_series_and_summary(in_tmp, fake_engine):
    fake_engine.DEM.interrupt_at = 7
    summary = run_dem_scene(
        load_scene("bed-settle", TINY_BED), in_tmp / "out", progress=False, engine=fake_engine
    )
    assert summary["status"] == "interrupted" and summary["nsteps"] == 7
    assert len(_series(in_tmp / "out")) == 4  # t = 0 and steps 2, 4, 6
    assert json.loads((in_tmp / "out" / "summary.json").read_text())["status"] == "interrupted"


def test_default_out_folder_is_numbered_when_taken(in_tmp, fake_engine):
    for _ in range(2):
        assert main(["run", "bed-settle"] + _sets(TINY_BED)) == 0
    (in_tmp / "runs" / "bed-settle-3").mkdir()  # empty: reused
    assert main(["run", "bed-settle"] + _sets(TINY_BED)) == 0
    assert sorted(p.name for p in (in_tmp / "runs").iterdir()) == [
        "bed-settle",
        "bed-settle-2",
        "bed-settle-3",
    ]
    assert all(
        (in_tmp / "runs" / n / "summary.json").exists()
        for n in ("bed-settle", "bed-settle-2", "bed-settle-3")
    )


def test_overwrite_writes_into_a_non_empty_folder_without_deleting(in_tmp, fake_engine):
    out = in_tmp / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["run", "two-sphere-collision", "--out", str(out), "--overwrite", "--no-progress"]) == 0
    assert (out / "notes.txt").read_text() == "mine" and (out / "summary.json").exists()


def test_output_particles_false_writes_no_snapshots(in_tmp, fake_engine):
    run_dem_scene(
        load_scene("bed-settle", TINY_BED + ["output.particles=false"]),
        in_tmp / "out",
        progress=False,
        engine=fake_engine,
    )
    assert sorted(p.name for p in (in_tmp / "out").iterdir()) == ["scene.toml", "summary.json"]


def test_buoyancy_of_mixed_densities_is_an_external_force(in_tmp, fake_engine):
    scene = load_scene(
        "two-sphere-collision",
        [
            "body.gravity=[0, -9.81, 0]",
            "body.buoyancy_density=1000",
            "particles.list[1].density=5000",
            "run.t_end=1.6e-6",
        ],
    )
    run_dem_scene(scene, in_tmp / "out", progress=False, engine=fake_engine)
    dem = fake_engine.DEM.instances[-1]
    volume = 4 / 3 * np.pi * 1.35e-4**3
    assert np.allclose(dem.f_ext[:, 1], 1000 * volume * 9.81) and tuple(dem.gravity) == (0, -9.81, 0)


def test_uniform_density_uses_reduced_gravity(in_tmp, fake_engine):
    run_dem_scene(load_scene("bed-settle", TINY_BED), in_tmp / "out", progress=False, engine=fake_engine)
    dem = fake_engine.DEM.instances[-1]
    assert dem.gravity[1] == pytest.approx(-9.81 * (1 - 1000 / 2650)) and not dem.f_ext.any()


def test_dt_warning_is_printed_and_recorded(in_tmp, fake_engine, capsys):
    assert main(["run", "two-sphere-collision", "--out", "out", "--set", "dem.dt=3e-6", "--no-progress"]) == 0
    assert "warning: dem.dt = 3e-06 s is t_c/28" in capsys.readouterr().err
    summary = json.loads((in_tmp / "out" / "summary.json").read_text())
    assert any("t_c/50" in w for w in summary["warnings"])
