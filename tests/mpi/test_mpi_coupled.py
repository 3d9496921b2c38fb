"""The coupled 1DV column with the slab-decomposed DEM under `mpirun -n 2` against the serial run
(tests/mpi/coupled_cases.py): every rank holds the whole column and its own grains, the deposits are
summed over the ranks (fesed.coupling.loop, module docstring).

fluidized-bed (320 grains, 100 coupling steps of 100 DEM sub-steps, thrown along x at 0.2 m/s so that they
cross the rank boundary and the periodic faces ~1,200 times and give their momentum to the column through
the drag): grains and fluid agree with serial to round-off (the deposits of the two ranks are added in
another order than serial's single loop, and the pair forces as test_mpi_dem explains: measured |dx| 7e-16
m, |dv| 4e-13 m/s, u 2e-15 m/s of 0.13 m/s, eps_s 1e-15), the column is identical on both ranks, the
momentum exchange balances globally at every step (A int F_fp dy = -sum over all grains of the feedback
force: residual 9e-19 N of 1.5e-3 N, tolerance 1e-12 of it) and the grain count stays 320. settling-grain
(one grain: one rank owns nothing, the grain migrates when the cuts are rebalanced) is the serial run bit
for bit.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
D = 2.7e-4


def run_case(mpirun, python, tmp_path, case, nranks, filter="shared", *sets):
    out = tmp_path / f"{case}-{nranks}-{filter}.npz"
    mpirun(nranks, [python, str(HERE / "coupled_cases.py"), case, str(out), filter, *sets], timeout=180.0)
    data = np.load(out)
    return {k: data[k] for k in data.files if k != "info"}, json.loads(str(data["info"]))


def test_mpi_fluidized_bed_matches_serial(mpirun, python, tmp_path):
    s, one = run_case(mpirun, python, tmp_path, "fluidized-bed", 1)
    p, two = run_case(mpirun, python, tmp_path, "fluidized-bed", 2)
    assert two["ranks"] == 2 and two["migrated"] > 500, two["migrated"]
    assert set(two["counts"]) == {320} and len(two["counts"]) == two["steps"] == 100
    assert two["column_same_on_ranks"]
    assert two["max_residual_N"] <= 1e-12 * two["max_exchange_N"] and two["max_exchange_N"] > 1e-4
    np.testing.assert_array_equal(s["ids"], p["ids"])
    report = {k: float(np.abs(s[k] - p[k]).max()) for k in ("x", "v", "omega", "u", "eps_s")}
    print("2 ranks vs serial:", report)
    assert report["x"] <= 1e-9 * D
    assert report["v"] <= 1e-8 * np.abs(s["v"]).max()
    assert report["omega"] <= 1e-8 * np.abs(s["omega"]).max()
    assert report["u"] <= 1e-9 * np.abs(s["u"]).max() and np.abs(s["u"]).max() > 0.05  # the column moved
    assert report["eps_s"] <= 1e-10
    np.testing.assert_allclose(two["particle_momentum"], one["particle_momentum"], rtol=1e-9, atol=1e-18)


def test_mpi_settling_grain_is_the_serial_run(mpirun, python, tmp_path):
    s, _ = run_case(mpirun, python, tmp_path, "settling-grain", 1)
    p, two = run_case(mpirun, python, tmp_path, "settling-grain", 2)
    assert set(two["counts"]) == {1} and two["column_same_on_ranks"]
    for k in ("x", "v", "u", "eps_s", "drag"):
        np.testing.assert_array_equal(s[k], p[k], err_msg=k)
    assert np.abs(s["v"]).max() > 0.01  # it is settling


def test_mpi_shared_filter_is_the_replicated_one(mpirun, python, tmp_path):
    """The averaging filter's columns shared out among the ranks (each filtered on one rank, broadcast;
    fesed.coupling.averaging, Averager._column_owners) give what every rank filtering every column gave, bit for bit:
    each rank's column mesh is its own, the solve the same. Grains, column and KSP iteration count."""
    sets = ("run.t_end=0.004",)  # 20 coupling steps: 60 filter calls, turns rotating
    a, ia = run_case(mpirun, python, tmp_path, "fluidized-bed", 2, "shared", *sets)
    b, ib = run_case(mpirun, python, tmp_path, "fluidized-bed", 2, "replicated", *sets)
    assert ia["column_same_on_ranks"] and ib["column_same_on_ranks"] and ia["steps"] == 20
    for k in ("ids", "x", "v", "omega", "u", "eps_s", "drag"):
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert ia["filter_iterations"] == ib["filter_iterations"] > 0
    assert np.abs(a["eps_s"]).max() > 0.1  # the bed is there
