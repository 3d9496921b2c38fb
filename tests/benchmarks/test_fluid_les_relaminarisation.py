"""The verdicts of benchmarks/fluid_les_relaminarisation.py on hand-made time series: turbulent,
relaminarised, intermittent, failed, cut short (each flips when the series does)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("les_relam", REPO / "benchmarks" / "fluid_les_relaminarisation.py")
relam = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(relam)


def record(k, vv, ww, *, t_end=20.0, failure=None, stop="t_end reached"):
    t = np.linspace(0.0, t_end, len(k))
    ts = {"t": t.tolist(), "k_res_max": list(k), "vv_max": list(vv), "ww_max": list(ww),
          "u_bulk": [15.0] * len(k)}
    return {"run": {"t_reached": float(t[-1]), "failure": failure, "stop_reason": stop}, "timeseries": ts}


N = 201  # samples every 0.1 delta/u_tau: the last 2 are the last 21 samples


@pytest.mark.parametrize("k_end, vv_end, expect", [(3.0, 0.5, "turbulent"), (0.5, 0.5, "relaminarised"),
                                                    (3.0, 0.01, "relaminarised")])
def test_verdict_over_the_last_two_time_units(k_end, vv_end, expect):
    k = np.r_[np.full(N - 21, 3.0), np.full(21, k_end)]
    vv = np.r_[np.full(N - 21, 0.5), np.full(21, vv_end)]
    v = relam.verdict(record(k, vv, np.full(N, 0.8)), 20.0)
    assert v["verdict"] == expect
    assert v["k_res_max_end"] == pytest.approx(k_end)
    assert v["window"][0] == pytest.approx(18.0)


def test_intermittent_failed_and_cut_short():
    k = np.full(N, 3.0)
    k[-5:] = 0.5
    assert relam.verdict(record(k, np.full(N, 0.5), np.full(N, 0.8)), 20.0)["verdict"] == "intermittent"
    bad = record(np.full(N, 3.0), np.full(N, 0.5), np.full(N, 0.8), failure={"message": "KSP diverged"})
    assert relam.verdict(bad, 20.0)["verdict"] == "failed"
    short = record(np.full(N, 3.0), np.full(N, 0.5), np.full(N, 0.8), t_end=12.0, stop="wall budget 10 s reached")
    assert relam.verdict(short, 20.0)["verdict"] == "turbulent (cut short)"
    assert relam.verdict({"run": {"failure": {"m": 1}}, "timeseries": {}}, 20.0)["verdict"] == "failed"


def test_rows_change_one_thing_against_their_reference():
    for name, (ref, what, cli) in relam.ROWS.items():
        if ref is None:
            continue
        base = relam.ROWS[ref][2]
        assert cli != base and what, name
        assert len(set(cli) ^ set(base)) <= 6, name   # a few flags differ, not the whole set-up
