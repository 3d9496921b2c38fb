"""The scene layer on the real engine (fesed.dem): the two-sphere scene against the analytic collision,
and a tiny bed whose snapshots carry the engine's arrays."""

import meshio
import numpy as np
import pytest
from fesed_test_scenes import TINY_BED

from fesed.runs.dem_only import build_dem, run_dem_scene
from fesed.scene.dem_derived import derive
from fesed.scene.tables import load_scene

engine = pytest.importorskip("fesed.dem")


def test_two_sphere_collision_matches_the_analytic_spring_dashpot(tmp_path):
    summary = run_dem_scene(
        load_scene("two-sphere-collision"), tmp_path / "out", progress=False, engine=engine
    )
    col = summary["measurements"]["collision"]
    assert summary["status"] == "ok"
    assert col["restitution"] == pytest.approx(0.5, rel=0.01)
    assert col["contact_time_s"] == pytest.approx(col["contact_time_analytic_s"], rel=0.01)


def test_scene_and_engine_agree_on_the_contact_time():
    for name in ("two-sphere-collision", "bed-settle"):
        scene = load_scene(name, TINY_BED if name == "bed-settle" else [])
        assert build_dem(scene, engine).contact_time() == pytest.approx(derive(scene).contact_time, rel=1e-12)


def test_tiny_bed_snapshots_hold_the_engine_state(tmp_path):
    summary = run_dem_scene(
        load_scene("bed-settle", TINY_BED), tmp_path / "out", progress=False, engine=engine
    )
    assert summary["status"] == "ok" and summary["nsteps"] == 10
    assert {"dem.force", "dem.neighbor", "setup", "output"} <= set(summary["timers_s"])
    mesh = meshio.read(tmp_path / "out" / "particles_000005.vtu")
    assert mesh.points.shape == (27, 3) and np.all(mesh.point_data["velocity"][:, 1] < 0)  # falling
    assert np.all((mesh.points[:, [0, 2]] >= 0) & (mesh.points[:, [0, 2]] < 8.91e-4))  # wrapped into the box
