"""fesed's DEM against LAMMPS on a small settling bed (the scene of ../shared/peers/lammps/bed.in).

10 x 31 x 10 = 3,100 grains settle for 40,000 steps and run 5,000 more packed; the bed top ends near
y = 23.5 d, so the measurement slab 5 d < y < 20 d is inside the settled bed. The solid fraction and mean
pair contacts in the slab must agree with LAMMPS's within 3 %. LAMMPS runs alongside (run-bed.sh) where
`lmp` is on PATH; elsewhere the figures committed in lammps_reference.json are used (see
lammps_reference.md for how they were made).
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import lammps_runs as runs

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
NX, NY, NZ = 10, 30, 10
NSETTLE, NPACKED = 40000, 5000
TOL = 0.03


def _bench():
    spec = importlib.util.spec_from_file_location("dem_bed", REPO / "benchmarks" / "dem_bed.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_settled_bed_matches_lammps():
    bench = _bench()
    # LAMMPS (one core) runs in a subprocess while fesed runs here.
    proc = bench.start_lammps(NX, NY, NZ, NSETTLE, NPACKED)
    ours = runs.run_beside(proc, lambda: bench.run_fesed(NX, NY, NZ, NSETTLE, NPACKED, threads=1))
    if proc is not None:
        ref, source = bench.finish_lammps(proc), "lmp via run-bed.sh"
    else:
        ref = json.loads((HERE / "lammps_reference.json").read_text())
        assert ref["scene"] == {"nx": NX, "ny": NY, "nz": NZ, "nsettle": NSETTLE, "npacked": NPACKED}
        source = "tests/dem/lammps_reference.json"

    assert ours["particles"] == ref["particles"] == NX * (NY + 1) * NZ
    top = ours["scene"]["bed_top_over_d"]
    assert top > 22.0, f"settled bed top at {top:.1f} d: slab 5 d < y < 20 d is not inside the bed"
    runs.assert_bed_agrees(ours, ref, source, TOL)
