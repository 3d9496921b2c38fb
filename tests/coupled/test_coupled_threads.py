"""Threads against one thread in coupled runs (`fesed run`, NUMBA_NUM_THREADS = 2): the coupled column
(fluidized-bed) and the sheet-flow mini (sheetflow-mini on its quarter area).

What is reproducible (README, Threads). The coupling kernels do not depend on the thread count: locate and
evaluate (fesed.coupling.locate, fesed.coupling.interpolate) work on fixed blocks of 256 points, each point on its own (the
only sum is an integer count); the deposit (fesed.coupling.deposit) is a serial loop in particle order; the drag and
force laws (fesed.closures) are per grain; the filter is PETSc's on the process's own mesh. So
coupling.threads = 2 gives the one-thread run bit for bit; that is tested here, on every output. The DEM's
pair forces are summed per thread chunk (dem/contact.py), so dem.threads = 2 changes the summation order:
the same physics within round-off, which the dense bed amplifies about tenfold every 800 DEM steps
(tests/mpi/test_mpi_coupled_cli.py), hence the short runs. Tolerances as there: 1e-9 relative for
integrals (transport rates, profiles), 1e-7 for single grains, far below what a lost force or a wrong
deposit gives in one step (1e-3 and more); the 2-thread run must differ from the 1-thread run somewhere
(else the comparison tests nothing about the threads).
"""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
FESED = str(Path(sys.executable).with_name("fesed"))
SMALL_AREA = "domain.hi=[0.004780460228890102, 0.075, 0.00276]"  # sheetflow-mini on a quarter: 720 grains
REL, GRAIN_REL = 1e-9, 1e-7


def run(out: Path, scene: str, *sets: str) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMI", "MPI_LOCAL"))}
    env.update(NUMBA_NUM_THREADS="2", NUMBA_CACHE_DIR=str(REPO / ".venv" / "numba-cache"))
    args = [FESED, "run", scene, "--out", str(out), "--no-progress"]
    for s in sets:
        args += ["--set", s]
    p = subprocess.run(args, env=env, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads((out / "summary.json").read_text())


def last_snapshot(out: Path):
    n = len(list(out.glob("particles_*.vtu")))
    return meshio.read(out / f"particles_{n - 1:06d}.vtu")


def rel_diff(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.nanmax(np.abs(a))
    return float(np.nanmax(np.abs(a - b)) / scale) if scale > 0 else float(np.nanmax(np.abs(b)))


def same_snapshots(a: Path, b: Path) -> None:
    for k in range(len(list(a.glob("particles_*.vtu")))):
        sa, sb = meshio.read(a / f"particles_{k:06d}.vtu"), meshio.read(b / f"particles_{k:06d}.vtu")
        np.testing.assert_array_equal(sa.points, sb.points)
        for name in sa.point_data:
            np.testing.assert_array_equal(sa.point_data[name], sb.point_data[name], err_msg=name)


@pytest.fixture(scope="module")
def fluidized(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fluidized")
    sets = ("run.t_end=0.02", "run.output_every=0.01")
    runs = {name: (tmp / name, run(tmp / name, "fluidized-bed", *sets, *extra)) for name, extra in {
        "one": ("dem.threads=1", "coupling.threads=1"),
        "coupling2": ("dem.threads=1", "coupling.threads=2"),
        "auto": (),
    }.items()}
    return runs


def test_coupled_column_coupling_threads_bit_for_bit(fluidized):
    (one, s1), (two, s2) = fluidized["one"], fluidized["coupling2"]
    assert s2["threads"]["coupling"] == 2 and s1["threads"]["coupling"] == 1
    same_snapshots(one, two)
    assert s1["measurements"] == s2["measurements"] and s1["profiles"] == s2["profiles"]


def test_coupled_column_threads_within_round_off(fluidized):
    (one, s1), (auto, sa) = fluidized["one"], fluidized["auto"]
    assert sa["threads"]["dem"] == sa["threads"]["coupling"] == 2
    assert sa["threads"]["scene"] == {"dem": "auto", "coupling": "auto"}
    a, b = last_snapshot(one), last_snapshot(auto)
    np.testing.assert_array_equal(a.point_data["id"], b.point_data["id"])
    d = 2.0 * float(np.max(a.point_data["radius"]))
    dx = float(np.abs(a.points - b.points).max())
    dv = rel_diff(a.point_data["velocity"], b.point_data["velocity"])
    print(f"fluidized-bed, 2 threads vs 1: |dx| {dx:.3g} m, velocity {dv:.3g} relative")
    assert dx <= GRAIN_REL * d and dv <= GRAIN_REL
    assert dx > 0 or dv > 0  # the DEM's summation order did change
    for key, value in s1["profiles"].items():
        if isinstance(value, list) and value and isinstance(value[0], float):
            assert rel_diff(value, sa["profiles"][key]) <= REL, key


def read_csv(path):
    rows = list(csv.reader(path.open()))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.fixture(scope="module")
def sheetflow(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sheetflow")
    sets = (SMALL_AREA, f'particles.bed.cache="{tmp / "beds"}"', "fluid.column.dt=0.000625",
            "run.t_end=0.025", "run.output_every=0.0125", "sheetflow.phases=[0.0, 0.004]", "sheetflow.sample_every=0.00125")
    return {name: (tmp / name, run(tmp / name, "sheetflow-mini", *sets, *extra)) for name, extra in {
        "one": ("dem.threads=1", "coupling.threads=1"),
        "coupling2": ("dem.threads=1", "coupling.threads=2"),
        "auto": (),
    }.items()}


def test_sheetflow_mini_coupling_threads_bit_for_bit(sheetflow):
    (one, s1), (two, s2) = sheetflow["one"], sheetflow["coupling2"]
    assert s2["bed"]["from_cache"] and s2["threads"]["coupling"] == 2
    assert (one / "transport.csv").read_text() == (two / "transport.csv").read_text()
    p1, p2 = np.load(one / "profiles.npz"), np.load(two / "profiles.npz")
    for key in p1.files:
        np.testing.assert_array_equal(p1[key], p2[key], err_msg=key)
    same_snapshots(one, two)


def test_sheetflow_mini_threads_within_round_off(sheetflow):
    (one, s1), (auto, sa) = sheetflow["one"], sheetflow["auto"]
    assert sa["threads"]["dem"] == 2 and sa["bed"]["from_cache"]  # "auto" reuses the one-thread bed
    h1, q1 = read_csv(one / "transport.csv")
    h2, q2 = read_csv(auto / "transport.csv")
    assert h1 == h2 and q1.shape == q2.shape
    worst = {c: rel_diff(q1[:, k], q2[:, k]) for k, c in enumerate(h1)}
    print("sheetflow-mini transport.csv, 2 threads vs 1, relative:", worst)
    assert max(worst.values()) <= REL, worst
    assert np.abs(q1[:, h1.index("q_grains_m2_s")]).max() > 1e-5  # grains move: the sum is not trivial
    p1, p2 = np.load(one / "profiles.npz"), np.load(auto / "profiles.npz")
    for key in ("U_f_x", "eps_s", "phi_fluid", "phi_particle"):
        assert rel_diff(p1[key], p2[key]) <= REL, key
    a, b = last_snapshot(one), last_snapshot(auto)
    dv = rel_diff(a.point_data["velocity"], b.point_data["velocity"])
    print(f"sheetflow-mini grains, 2 threads vs 1: velocity {dv:.3g} relative")
    assert 0 < dv <= GRAIN_REL
