"""DEM stress cases (fesed.runs.stress_cases): the time step toward t_c/5 and beyond, overlapping starts and
grains shot at a bed. Each case is stable or caught by a named detector at a named step; no NaN reaches
a row or a summary as a number."""
import json
import math

import pytest

from fesed.runs import stress_cases as sc


def caught(row, check, quantity=None):
    assert row["status"] == "caught", row
    f = row["failure"]
    assert f["check"] == check and f["step"] >= 1 and f["time"] > 0 and f["quantity"]
    if quantity:
        assert f["quantity"] == quantity
    assert not sc.any_nan(row)
    return f


def test_the_engine_refuses_dt_above_tc_over_20_so_the_stress_cases_bypass_it_explicitly():
    import numpy as np

    from fesed.dem import DEM, ContactParams, TimeStepError

    x = np.array([[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0]])
    with pytest.raises(TimeStepError, match="t_c/20"):
        DEM(x, 1.35e-4, 2650.0, (-2e-3,) * 3, (2e-3,) * 3, contact=ContactParams(20.0, 0.5, 0.0), dt=2e-5,
            skin=5e-5)
    row = sc.dem_collision(5.0)
    assert row["metrics"]["dt_s"] == pytest.approx(row["metrics"]["t_c_s"] / 5.0)


@pytest.mark.parametrize("k", [50, 20, 10, 5])
def test_collision_toward_tc_over_5_is_stable_without_energy_gain(k):
    row = sc.dem_collision(k)
    assert row["status"] == "stable" and not sc.any_nan(row)
    m = row["metrics"]
    assert m["max_overlap_over_d"] < 0.1
    # the error in e grows with dt: 0.16 % at t_c/50, 13 % at t_c/5 (measured), but never a gain over E_in
    assert abs(m["restitution_rel_error"]) < {50: 0.005, 20: 0.02, 10: 0.06, 5: 0.2}[k]
    assert m["restitution_measured"] < 1.0


def test_collision_at_tc_over_2_gains_energy_and_is_caught():
    f = caught(sc.dem_collision(2.0), "energy", "energy gain / reference")
    assert f["value"] > f["limit"]


def test_bed_at_tc_over_50_is_stable_and_at_tc_over_5_caught():
    ok = sc.dem_bed(50.0)
    assert ok["status"] == "stable" and ok["metrics"]["max_overlap_over_d"] < 0.01
    # the default dashpot velocity (predicted end-of-step) lets a settling bed of e = 0.01 grains gain
    # energy at t_c/10 already; LAMMPS's half-step velocity holds at t_c/10 and fails at t_c/5
    caught(sc.dem_bed(5.0), "energy")
    caught(sc.dem_bed(10.0), "energy")
    assert sc.dem_bed(10.0, predict_velocity=False)["status"] == "stable"


def test_overlapping_start():
    assert sc.dem_overlap_start(0.05)["status"] == "stable"
    f = caught(sc.dem_overlap_start(0.5), "overlap", "pair overlap / d")
    assert f["step"] == 1 and sorted(f["location"]["particle_ids"]) == [0, 1]
    assert f["value"] == pytest.approx(0.5, rel=0.01)


def test_grain_shot_at_a_bed():
    slow = sc.dem_shot(0.1)
    assert slow["status"] == "stable" and slow["metrics"]["max_overlap_over_d"] < 0.02
    f = caught(sc.dem_shot(2.0), "overlap")
    assert 72 in f["location"]["particle_ids"]  # the shot grain (ids 0..71: the frozen bed)
    f = caught(sc.dem_shot(5.0), "speed", "speed")  # moves 0.1 r per step: no contact can be resolved
    assert f["location"]["particle_id"] == 72 and f["value"] == pytest.approx(5.0, rel=0.01)


def test_scene_run_stops_at_an_unresolved_collision(tmp_path, capsys):
    """two-sphere-collision at 3 m/s each: the overlap passes 10 % of d during the contact; the run stops
    with the report (check, quantity, step, the pair) in summary.json and exit 3."""
    from fesed.cli import main

    out = tmp_path / "fast"
    argv = ["run", "two-sphere-collision", "--out", str(out), "--set", "run.progress=false", "--set",
            "particles.list[0].velocity=[3.0, 0.0, 0.0]", "--set",
            "particles.list[1].velocity=[-3.0, 0.0, 0.0]",
            "--set", "particles.list[0].position=[-0.0003, 0.0, 0.0]", "--set",
            "particles.list[1].position=[0.0003, 0.0, 0.0]"]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 3 and "pair overlap" in err, err
    text = (out / "summary.json").read_text()
    summary = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in summary.json"))
    b = summary["blow_up"]
    assert summary["status"] == "blow-up" and b["check"] == "overlap" and b["quantity"] == "pair overlap / d"
    assert b["value"] > 0.1 and b["step"] > 0 and sorted(b["location"]["particle_ids"]) == [0, 1]
    assert math.isfinite(b["time"]) and "particles 0 and 1" in b["message"]
