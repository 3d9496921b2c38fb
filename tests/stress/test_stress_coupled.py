"""Coupled and fluid stress cases (fesed.runs.stress_cases): light and heavy grains, a high particle Reynolds
number, a packed bed at eps_f 0.36 with explicit and semi-implicit drag, the 2D VANS channel up to a cell
Courant number of 10, KSP divergence and eps_s above the cap. Each is stable or caught by a named check
at a named step; a coupled scene whose solve diverges ends with status solver-failure and a summary
without NaN numbers."""
import json

import pytest

from fesed.runs import stress_cases as sc

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def caught(row, check, quantity=None):
    assert row["status"] == "caught", row
    f = row["failure"]
    assert f["check"] == check and f["step"] >= 1 and f["quantity"] and f["time"] is not None
    if quantity:
        assert f["quantity"] == quantity
    assert not sc.any_nan(row)
    return f


@pytest.mark.parametrize("ratio", [0.1, 20.0])
def test_light_and_heavy_grains_are_stable_at_the_default_fluid_step(ratio):
    row = sc.coupled_density(ratio, t_end=0.03)
    assert row["status"] == "stable" and not sc.any_nan(row)
    m = row["metrics"]
    assert (m["settling_velocity_m_s"] > 0) == (ratio > 1)          # sinks or rises
    if ratio < 1:                                                   # tau_p = 0.4 ms: terminal by 30 ms
        assert abs(m["rel_error_at_t_end"]) < 1e-3


def test_light_grain_with_a_fluid_step_beyond_twice_tau_p_is_caught():
    f = caught(sc.coupled_density(0.1, fluid_dt=1e-3, t_end=0.03), "speed", "speed")
    assert f["location"]["particle_id"] == 0


def test_high_particle_reynolds_number_is_stable():
    row = sc.coupled_high_re(3e-3, t_end=0.05)
    assert row["status"] == "stable" and row["metrics"]["reynolds_p"] > 500


def test_packed_bed_explicit_drag_is_caught_and_implicit_stable():
    explicit = sc.coupled_dense(0.36, 5e-2, implicit=False)
    f = caught(explicit, "fluid", "fluid speed |u|")
    assert 0.0 < f["location"]["height"] < 0.012                    # in the column
    implicit = sc.coupled_dense(0.36, 5e-2, implicit=True)
    assert implicit["status"] == "stable"
    assert implicit["metrics"]["min_eps_f_averaged"] < 0.40          # dense: eps_f ~ 0.37 in the bed core


def test_packed_bed_explicit_drag_at_its_limit_oscillates_and_is_caught():
    """dt_f = 20 ms at eps_f 0.36: the lagged drag's amplification is ~ -1, the in-bed velocity flips sign
    every step at a bounded amplitude (30 x the implicit solution): no bound sees it, the oscillation check
    does."""
    f = caught(sc.coupled_dense(0.36, 2e-2, implicit=False), "fluid")
    assert "oscillation" in f["quantity"] and f["value"] > f["limit"] and f["step"] == 10
    assert 0.0 < f["location"]["height"] < 0.006                    # in the bed
    assert sc.coupled_dense(0.36, 2e-2, implicit=True)["status"] == "stable"


@pytest.mark.parametrize("where", ["averaging", "column"])
def test_ksp_divergence_is_caught_with_the_converged_reason(where):
    f = caught(sc.forced_ksp_divergence(where), "solver", "KSP converged reason")
    assert f["value"] == -3 and f["step"] == 1                       # KSP_DIVERGED_ITS
    assert f["location"]["subsolve"] == ("fesed_averaging_" if where == "averaging" else "column")


def test_eps_s_above_the_cap_is_reported_with_its_height():
    row = sc.eps_s_over_cap(0.4)
    assert row["status"] == "stable"                                 # the cap clips: an event, not a stop
    (event,) = row["events"]
    assert event["check"] == "eps_s-cap" and event["quantity"] == "eps_s" and event["limit"] == 0.4
    assert 0.55 < event["value"] < 0.7 and event["step"] == 1 and event["n_bad"] > 0
    assert 0.0 < event["location"]["height"] < 0.006                # inside the bed


def test_vans_channel_courant_numbers():
    assert sc.fluid_cfl(1.0, "newton")["status"] == "stable"
    f = caught(sc.fluid_cfl(1.0, "explicit"), "fluid", "fluid speed |u|")
    assert f["location"]["point"] is not None
    f = caught(sc.fluid_cfl(10.0, "newton"), "solver", "KSP converged reason")
    assert f["location"]["subsolve"] == "momentum" and f["value"] < 0


def test_coupled_scene_with_a_diverging_averaging_solve_stops_with_a_report(tmp_path, monkeypatch, capsys):
    """The averaging's CG limited to one iteration (PETSc options as the command line would give them):
    status solver-failure, exit 3, the report in summary.json, and no NaN anywhere in it."""
    from petsc4py import PETSc

    import fesed.coupling.averaging as averaging
    from fesed.cli import main

    opts = {"fesed_averaging_ksp_max_it": "1", "fesed_averaging_ksp_rtol": "1e-30"}
    monkeypatch.setattr(averaging, "_USER_OPTIONS", dict(averaging._USER_OPTIONS, **opts))
    try:
        out = tmp_path / "sg"
        rc = main(["run", "fluidized-bed", "--out", str(out), "--set", "run.t_end=0.002", "--set",
                   "run.progress=false"])
    finally:
        db = PETSc.Options()
        for k in opts:
            if db.hasName(k):
                db.delValue(k)
    err = capsys.readouterr().err
    assert rc == 3 and "KSP" in err, err
    summary = json.loads((out / "summary.json").read_text(),
                         parse_constant=lambda c: pytest.fail(f"{c} in summary.json"))
    b = summary["blow_up"]
    assert summary["status"] == "solver-failure" and summary["measurements"] == {}
    assert b["check"] == "solver" and b["quantity"] == "KSP converged reason" and b["value"] == -3
    assert b["step"] == 1 and b["location"]["subsolve"] == "fesed_averaging_"
