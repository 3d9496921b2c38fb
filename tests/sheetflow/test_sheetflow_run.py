"""The sheet-flow run wiring end to end (`fesed run sheetflow-mini`, shortened): the bed built once and
cached, the wave-forced 1DV column with implicit drag, the recorder's outputs in summary.json; physics
checks at the onshore peak (the mobile grains at the bed top move onshore, the frozen ones never move),
the column's top velocity against eq. 12, and particle count and volume conserved."""

import json
import math

import meshio
import numpy as np
import pytest

from fesed.cli import main

SCENE = "sheetflow-mini"
U1, U2, T = 1.06, 0.22, 5.0


# the mini scene on a quarter of its area (12 rows x 6 grains = 10.4 d x 6 d: 720 grains), for seconds
SMALL_AREA = "domain.hi=[0.004780460228890102, 0.075, 0.00276]"


def run(out, cache, *overrides):
    args = ["run", SCENE, "--out", str(out), "--set", "run.progress=false", "--set", SMALL_AREA,
            "--set", f'particles.bed.cache="{cache}"']
    for o in overrides:
        args += ["--set", o]
    return main(args)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("beds")


@pytest.fixture(scope="module")
def start(tmp_path_factory, cache):
    """The first 0.05 s from t = 0 (the bed is built here and cached)."""
    out = tmp_path_factory.mktemp("sf") / "start"
    assert run(out, cache, "run.t_end=0.05", "run.output_every=0.025") == 0
    return out, json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def crest(tmp_path_factory, cache, start):
    """t/T = 0.2 ... 0.24 around the onshore peak: the column starts at t0 = 1 s (eq. 12 at its phase, the
    laminar periodic profile), the bed from the cache."""
    out = tmp_path_factory.mktemp("sf") / "crest"
    assert run(out, cache, "fluid.column.t0=1.0", "run.t_end=1.2", "run.output_every=0.1") == 0
    return out, json.loads((out / "summary.json").read_text())


def test_short_mini_run_writes_summary_snapshots_and_sheetflow_outputs(start, cache):
    out, s = start
    assert s["status"] == "ok" and s["kind"] == "coupled" and s["n_particles"] == 720
    assert s["coupling_steps"] == 20 and s["coupling"]["substeps"] == 400 and s["dem_steps"] == 8000
    bed = s["bed"]
    assert (bed["n_particles"], bed["n_frozen"], bed["n_mobile"]) == (720, 216, 504) and not bed["from_cache"]
    assert bed["cache_file"].startswith(str(cache)) and 9.0 < bed["y_bed_over_d"] < 11.0  # depth = 10
    assert s["scene"]["coupling"]["implicit_drag"] is True
    tr = s["transport"]
    assert tr["t"][0] == 0.0 and len(tr["t"]) == len(tr["q"]) >= 2 and tr["net_rate"] is None
    assert tr["units"]["q"] == "m^2/s"
    assert s["sheetflow"]["y_bed_m"] == bed["y_bed_m"] and s["sheetflow"]["phases"][:3] == [0.0, 0.1, 0.21]
    for name in ("summary.json", "scene.toml", "particles.pvd", "transport.csv", "sheetflow.json",
                 "profiles.npz"):
        assert (out / name).is_file(), name
    assert s["snapshots"]["count"] == 3
    mesh = meshio.read(out / "particles_000002.vtu")
    assert mesh.points.shape == (720, 3) and mesh.point_data["frozen"].sum() == 216
    assert np.all(mesh.point_data["velocity"][mesh.point_data["frozen"] == 1] == 0.0)
    assert "bed" not in s["measurements"]  # the fluidized-bed pressure balance does not apply
    assert s["plot"] is None and isinstance(s["plots"], list)


def test_second_run_loads_the_cached_bed(start, crest):
    a, b = start[1]["bed"], crest[1]["bed"]
    assert b["from_cache"] and b["key"] == a["key"] and b["cache_file"] == a["cache_file"]
    assert b["y_bed_m"] == a["y_bed_m"]
    assert crest[1]["timers_s"]["bed"] < 0.2 * start[1]["timers_s"]["bed"]


def test_grains_conserved_and_frozen_grains_fixed(start, crest):
    for _, s in (start, crest):
        g = s["grains"]
        assert g["n_particles"] == g["n_particles_bed"] == 720
        assert g["grain_volume_m3"] == g["grain_volume_bed_m3"]
        assert g["frozen_max_displacement_m"] == 0.0 and g["frozen_max_speed_m_s"] == 0.0
        assert g["min_height_m"] > 0.0 and g["max_height_m"] < 0.075
        assert not s.get("blow_up") and s["coupling"]["n_outside"] == 0


def test_bed_top_moves_onshore_at_the_onshore_peak(crest):
    s = crest[1]
    h = s["sheetflow_history"]
    t, vx = np.array(h["t"]), np.array(h["top_vx"])
    assert t[0] == pytest.approx(1.0) and t[-1] == pytest.approx(1.2)
    late = t > 1.15  # t/T > 0.23: the onshore crest, after the start-up transient
    assert np.all(vx[late] > 0.0) and vx[-1] > 5e-3  # [m/s]
    g = s["grains"]
    assert g["top_layer_mean_vx_m_s"] > g["below_top_mean_vx_m_s"] > -1e-3  # faster at the top
    assert g["frozen_max_speed_m_s"] == 0.0
    q = np.array(s["transport"]["q"])
    assert q[-1] > 0.0  # onshore transport rate (eq. 14)


def test_column_top_follows_eq12(crest):
    h = crest[1]["sheetflow_history"]
    for t, u_top, u12 in zip(h["t"], h["u_top"], h["u_eq12"]):
        w = 2.0 * math.pi / T
        assert u12 == pytest.approx(U1 * math.sin(w * t) - U2 * math.cos(2 * w * t), abs=1e-12)
        assert abs(u_top - u12) < 0.01 * (U1 + U2)
