"""dem.outside / coupling.outside under `mpirun -n 2` (fesed.runs.outside): "error" stops every rank with the
serial run's report (the count allreduced, the grains gathered); the other policies are refused before any
work. On the code before the policy existed both runs end "ok" with exit status 0."""
from __future__ import annotations

import json

# 96 grains falling out of a wall-less box 8 lattice columns wide (two slabs of 4): the y = 0 face is open
OPEN_FLOOR = ["walls=[]", "particles.lattice.counts=[8,3,4]", "domain.hi=[0.002376,0.002,0.001188]",
              "measure.slab=[0.0,0.001]", "output.particles=false", "run.t_end=0.01"]


def _run(mpirun, fesed_exe, out, nranks, *sets):
    args = [fesed_exe, "run", "bed-settle", "--out", str(out), "--no-progress"]
    for s in (*OPEN_FLOOR, *sets):
        args += ["--set", s]
    return mpirun(nranks, args, timeout=180.0, check=False)


def test_mpi_error_stops_every_rank_with_the_serial_report(mpirun, fesed_exe, tmp_path):
    one = _run(mpirun, fesed_exe, tmp_path / "one", 1)
    two = _run(mpirun, fesed_exe, tmp_path / "two", 2)
    assert one.returncode == two.returncode == 3, two.stderr[-2000:]
    s1, s2 = (json.loads((tmp_path / r / "summary.json").read_text()) for r in ("one", "two"))
    assert s1["status"] == s2["status"] == "grains-outside" and s2["mpi"]["ranks"] == 2
    o1, o2 = s1["outside"], s2["outside"]
    assert o2["step"] == o1["step"] and o2["ids"] == o1["ids"] and o2["count"] == o1["count"] > 0
    assert all(p[1] < 0.0 for p in o2["positions"])
    assert two.stderr.count("left the box at step") == 1  # rank 0 reports


def test_mpi_refuses_the_other_policies_before_any_work(mpirun, fesed_exe, tmp_path):
    out = tmp_path / "remove"
    proc = _run(mpirun, fesed_exe, out, 2, "dem.outside=remove")
    assert proc.returncode == 2
    assert 'dem.outside = "remove" is not supported under mpirun' in proc.stderr
    assert not out.exists()
