"""The failure detectors of fesed.runs.stability on hand-made states: each names the check, the quantity, its
value and limit, the location and (once stamped) the step and time; reports are JSON without NaN."""
import json
import math

import numpy as np
import pytest

from fesed.runs import stability as st


def strict_json(obj) -> str:
    return json.dumps(obj, allow_nan=False)  # raises on NaN / Inf


def test_non_finite_particle_is_reported_with_id_and_position():
    x = np.zeros((5, 3))
    v = np.zeros((5, 3))
    v[3, 1] = math.nan
    v[4, 0] = math.inf
    f = st.particle_nonfinite(np.arange(10, 15), x, v).at(42, 1.5e-3)
    assert f.check == "non-finite" and f.quantity == "particle velocity" and f.value is None
    assert f.location["particle_id"] == 13 and f.n_bad == 2
    assert "step 42" in f.message and "particle id 13" in f.message
    d = f.to_dict()
    assert d["step"] == 42 and d["time"] == 1.5e-3 and d["location"]["velocity"][1] is None
    strict_json(d)
    strict_json(f.blow_up_dict() | {"position": [0, 0, 0]})
    assert st.particle_nonfinite(np.arange(5), x, np.zeros((5, 3))) is None


def test_speed_above_the_bound_names_the_fastest_particle():
    v = np.zeros((4, 3))
    v[2] = (0.0, -3.0, 4.0)
    f = st.particle_speed(np.arange(4), np.ones((4, 3)), v, bound=2.0)
    assert f.check == "speed" and f.value == pytest.approx(5.0) and f.limit == 2.0
    assert f.location["particle_id"] == 2 and "dem.max_speed" in f.detail
    assert st.particle_speed(np.arange(4), np.ones((4, 3)), v, bound=6.0) is None


def _pair(overlap_fraction, walls=()):
    from fesed.dem import DEM, ContactParams

    d = 2.7e-4
    c = 0.5 * d * (1.0 - overlap_fraction)
    x = np.array([[-c, 0.0, 0.0], [c, 0.0, 0.0]])
    return DEM(x, 0.5 * d, 2650.0, (-2e-3,) * 3, (2e-3,) * 3, contact=ContactParams(20.0, 0.5, 0.0),
               dt=1e-6, skin=5e-5, walls=walls)


def test_pair_overlap_above_ten_percent_of_d():
    f = st.pair_overlap(_pair(0.25))
    assert f.check == "overlap" and f.quantity == "pair overlap / d"
    assert f.value == pytest.approx(0.25, rel=1e-9) and f.limit == st.OVERLAP_LIMIT
    assert sorted(f.location["particle_ids"]) == [0, 1]
    assert f.location["point"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)  # midway between the two
    assert st.pair_overlap(_pair(0.05)) is None


def test_wall_overlap_above_ten_percent_of_d():
    from fesed.dem import PlaneWall

    wall = PlaneWall((0.0, -0.95e-4, 0.0), (0.0, 1.0, 0.0))  # grains of radius 1.35e-4 at y = 0
    f = st.wall_overlap(_pair(0.0, walls=(wall,)))
    assert f.check == "wall-overlap" and f.value == pytest.approx(4e-5 / 2.7e-4, rel=1e-9)
    assert f.location["wall"] == 0 and f.n_bad == 2
    dem = _pair(0.0, walls=(PlaneWall((0.0, -1.34e-4, 0.0), (0.0, 1.0, 0.0)),))
    assert st.wall_overlap(dem) is None and st.dem_failure(dem, max_speed=1.0) is None


def test_dem_failure_order_non_finite_first():
    dem = _pair(0.25)
    dem.v[0, 0] = math.nan
    assert st.dem_failure(dem, max_speed=1.0).check == "non-finite"


def test_solver_exceptions_become_reports():
    from fesed.coupling.averaging import AveragingSolveError
    from fesed.column import ColumnSolverError
    from fesed.fluid.linear import FluidSolveError

    col = st.solver_failure(ColumnSolverError(7, 0.25, "u", "KSP diverged (reason -3)"))
    assert (col.check, col.quantity, col.value) == ("solver", "KSP converged reason", -3)
    assert (col.step, col.time) == (7, 0.25)
    assert col.location == {"field": "u", "subsolve": "column"} and "diverged" in col.message
    vans = st.solver_failure(FluidSolveError("pressure", 3, 0.3, "KSP diverged (DIVERGED_ITS, reason -3)"))
    assert vans.location["subsolve"] == "pressure" and vans.step == 3 and vans.value == -3
    avg = st.solver_failure(AveragingSolveError("averaging KSP 'fesed_averaging_' failed: reason -9, 0 "
                                                "iterations"), step=5, time=1e-3)
    assert avg.value == -9 and avg.step == 5 and avg.location["subsolve"] == "fesed_averaging_"
    nan = st.solver_failure(ColumnSolverError(2, 0.0, "k", "non-finite values after the solve"))
    assert nan.quantity.startswith("solution") and nan.value is None
    for f in (col, vans, avg, nan):
        strict_json(f.to_dict())
    assert st.is_solver_error(ColumnSolverError(1, 0.0, "u", "x")) and not st.is_solver_error(ValueError())


def test_guarded_run_statuses():
    calls = []
    res = st.guarded_run(lambda: calls.append(1), 10, lambda k: None, every=3)
    assert res.status == "ok" and res.steps == 10

    def check(k):
        return st.Failure("speed", "speed", 2.0, 1.0, {"particle_id": 0}) if k == 4 else None

    res = st.guarded_run(lambda: None, 10, check)
    assert res.status == "caught" and res.steps == 4 and res.failure.quantity == "speed"

    def boom():
        raise ZeroDivisionError("bug")

    res = st.guarded_run(boom, 3, lambda k: None)
    assert res.status == "error" and "ZeroDivisionError" in res.error
