"""The coupled VANS channel under `mpirun -n 2` against the serial run (tests/mpi/channel_cases.py): the
channel mesh partitioned in the DEM's x slabs (whole cell columns, ghost columns across the rank boundary
and the periodic x faces), the DEM with the same fixed cuts (fesed.coupling.loop, module docstring).

54 grains in a 4 mm periodic channel, thrown along x at -0.2 to 0.6 m/s so that they cross the rank
boundary (x = 2 mm) and the periodic face (x = 4 mm = 0) in both directions within 20 coupling steps of 100
DEM sub-steps, and give x momentum to the fluid through the drag.

Tolerances. The fluid's sub-solves are iterative (GMRES with block-Jacobi ILU, CG with BoomerAMG: their
preconditioners depend on the partition) and stop at ksp_rtol 1e-8, so at the default tolerances serial
and 2 ranks differ by the solver error itself: measured u 2e-7 of its largest value, p 2e-8, grain
velocities 1e-9; the serial run with every sub-solve at ksp_rtol 1e-13 differs from the default serial
run by as much (u 2.7e-7, p 1e-7). With all sub-solves (fluid and averaging) at ksp_rtol 1e-13 the two
partitions agree to round-off: measured 2D u 3.4e-12 of its largest value, p 1.3e-12, grain x 5e-15 of the
box, v 1.2e-13; 3D u 1.9e-12, p 3e-13, v 1e-14. So the tight-tolerance cases are checked at 1e-10
(fields) and 1e-11 (grains) relative, and the default-tolerance case against ten times the serial run's own
solver error. The momentum exchange balances globally at every step (rho_f A_t int F_fp dx = -sum over all
grains of the feedback force: residual ~1e-19 N of 2e-4 N, checked at 1e-12 of it), eps_s integrates to
the grain volume, the grain count stays 54 and every grain is owned once.
"""
from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest
from state_tree import checkpoint_differences

HERE = Path(__file__).resolve().parent
D, L, CUT = 2.7e-4, 4e-3, 2e-3
N = 54


@pytest.fixture(scope="module")
def case(mpirun, python, tmp_path_factory):
    """case(name, nranks, tight) -> (arrays, info), each run once per module."""
    tmp = tmp_path_factory.mktemp("channel")

    @functools.lru_cache(maxsize=None)
    def run(name: str, nranks: int, tight: bool):
        out = tmp / f"{name}-{nranks}{'-tight' if tight else ''}.npz"
        args = [python, str(HERE / "channel_cases.py"), name, str(out)] + (["tight"] if tight else [])
        mpirun(nranks, args, timeout=240.0)
        data = np.load(out)
        return {k: data[k] for k in data.files if k != "info"}, json.loads(str(data["info"]))

    return run


def h5_datasets(path: Path) -> dict:
    import h5py

    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def rel_diff(a, b, key):
    return float(np.abs(a[key] - b[key]).max() / np.abs(a[key]).max())


def crossings(history: np.ndarray) -> dict:
    """Grain crossings of the periodic face (either way) and of the rank boundary, from the x of every
    grain before every step (wrapped: the DEM wraps at list rebuilds only)."""
    w = np.mod(history[:, :, 0], L)
    dw = np.diff(w, axis=0)
    periodic = np.abs(dw) > 0.5 * L
    boundary = (np.sign(w[1:] - CUT) != np.sign(w[:-1] - CUT)) & ~periodic
    return {"periodic +x": int(np.sum(periodic & (dw < 0))), "periodic -x": int(np.sum(periodic & (dw > 0))),
            "boundary": int(boundary.sum())}


def check_conservation(one, two, steps):
    """Grain count, ownership, the global momentum exchange and the solid volume."""
    assert two["ranks"] == 2 and one["ranks"] == 1
    assert two["x_cuts"] == [0.0, CUT, L] and two["dem_cuts"] == two["x_cuts"]
    assert sum(two["owned"]) == N and min(two["owned"]) > 0
    assert set(two["counts"]) == {N} and len(two["counts"]) == two["steps"] == steps
    assert two["n_outside"] == 0
    for info in (one, two):
        assert info["max_residual_N"] <= 1e-12 * info["max_exchange_N"] and info["max_exchange_N"] > 1e-6
        assert info["eps_s_integral"] == pytest.approx(N * np.pi / 6 * D**3, rel=1e-12)


def check_agreement(s, p, field_rel, grain_rel):
    np.testing.assert_array_equal(s["ids"], p["ids"])
    np.testing.assert_array_equal(p["ids"], np.arange(N))
    np.testing.assert_allclose(s["u_xyz"], p["u_xyz"], rtol=0, atol=1e-15)  # the same dofs
    report = {k: rel_diff(s, p, k) for k in ("u", "p", "ux", "eps_s", "v", "omega", "drag")}
    report["x"] = float(np.abs(s["x"] - p["x"]).max() / L)
    report["history"] = float(np.abs(s["history"] - p["history"]).max() / L)
    print("2 ranks vs serial (relative):", report)
    for k in ("u", "p", "ux", "eps_s"):
        assert report[k] <= field_rel, (k, report)
    for k in ("v", "omega", "drag", "x", "history"):
        assert report[k] <= grain_rel, (k, report)
    return report


def test_mpi_channel_2d_matches_serial_to_round_off(case):
    (s, one), (p, two) = case("2d", 1, True), case("2d", 2, True)
    check_conservation(one, two, 20)
    cross = crossings(p["history"])
    print("crossings:", cross, "migrated:", two["migrated"], "wall s (1, 2 ranks):", one["wall_s"],
          two["wall_s"])
    assert cross["periodic +x"] > 0 and cross["periodic -x"] > 0 and cross["boundary"] > 0, cross
    assert two["migrated"] > 0
    assert crossings(s["history"]) == cross  # the same grains crossed in the serial run
    check_agreement(s, p, field_rel=1e-10, grain_rel=1e-11)
    assert np.abs(s["u"]).max() > 1e-3  # the thrown grains drove the fluid
    np.testing.assert_allclose(two["particle_momentum"], one["particle_momentum"], rtol=1e-11, atol=1e-20)
    np.testing.assert_allclose(two["fluid_momentum"], one["fluid_momentum"], rtol=1e-10, atol=1e-20)
    np.testing.assert_allclose(two["momentum_in_transit"], one["momentum_in_transit"], rtol=1e-10, atol=1e-20)


def test_mpi_channel_2d_default_tolerances_within_the_solver_error(case):
    """At the default ksp_rtol 1e-8 the 2-rank run differs from serial by no more than the serial run's own
    solver error (its difference to the serial run at ksp_rtol 1e-13), ten times over."""
    (s, one), (p, two), (st, _) = case("2d", 1, False), case("2d", 2, False), case("2d", 1, True)
    check_conservation(one, two, 20)
    for k in ("u", "p", "ux", "v", "omega"):
        own = rel_diff(st, s, k)
        diff = rel_diff(s, p, k)
        print(f"{k}: 2 ranks vs serial {diff:.2e}, serial vs serial at rtol 1e-13 {own:.2e}")
        assert diff <= 10.0 * own + 1e-12, (k, diff, own)


def test_mpi_channel_3d_matches_serial_to_round_off(case):
    """Hexahedra 8 x 8 x 2, z periodic too (10 coupling steps)."""
    (s, one), (p, two) = case("3d", 1, True), case("3d", 2, True)
    check_conservation(one, two, 10)
    assert two["migrated"] > 0
    check_agreement(s, p, field_rel=1e-10, grain_rel=1e-11)


def test_mpi_channel_triangles_match_serial_to_round_off(case):
    """Triangles (two per lattice square: several candidate cells per lattice cell; 10 coupling steps)."""
    (s, one), (p, two) = case("2d-triangle", 1, True), case("2d-triangle", 2, True)
    check_conservation(one, two, 10)
    assert two["migrated"] > 0
    check_agreement(s, p, field_rel=1e-10, grain_rel=1e-11)


def test_mpi_channel_cli_run_checkpoint_and_restart(mpirun, fesed_exe, tmp_path):
    """`mpirun -n 2 fesed run` of the coupled channel: status ok, one particle series from rank 0 with every
    grain once, the profiles of the serial run (to the solver tolerance: u_x is ~2e-7 m/s here, settling
    grains only, the horizontal means of fesed.fluid.profiles.dof_height_mean that the sheet-flow recorder
    uses too). A 2-rank run checkpointed at half time and restarted on 2 ranks ends bit for bit where the
    uninterrupted 2-rank run ends (grains, profiles, every rank's fluid and DEM state, fluid.xdmf); a restart on 1 rank is refused with the
    command that works, before anything is written."""
    import meshio

    import channel_cases

    scene = tmp_path / "channel.toml"
    scene.write_text(channel_cases.CHANNEL_2D)
    runs = {}
    for n in (1, 2):
        out = tmp_path / f"ch{n}"
        mpirun(n, [fesed_exe, "run", str(scene), "--out", str(out), "--no-progress", "--checkpoint-every",
                   "0.002"], timeout=180.0)
        runs[n] = (json.loads((out / "summary.json").read_text()), out)
    (a, out1), (b, out2) = runs[1], runs[2]
    assert b["status"] == "ok" and b["n_particles"] == N and b["coupling_steps"] == 20
    assert b["mpi"]["ranks"] == 2 and b["mpi"]["cuts_m"] == [0.0, CUT, L]
    last = meshio.read(out2 / "particles_000002.vtu")
    np.testing.assert_array_equal(last.point_data["id"], np.arange(N))
    ref = meshio.read(out1 / "particles_000002.vtu")
    assert np.abs(last.points - ref.points).max() <= 1e-7 * D  # (default solver tolerances)
    for k in ("ux", "eps_s"):
        A, B = np.array(a["profiles"][k]), np.array(b["profiles"][k])
        assert A.shape == B.shape and np.abs(A).max() > 0
        assert np.abs(A - B).max() <= 1e-4 * np.abs(A).max(), k
    cut = tmp_path / "cut"
    mpirun(2, [fesed_exe, "run", str(scene), "--out", str(cut), "--no-progress", "--checkpoint-every", "0.002",
               "--set", "run.t_end=0.002"], timeout=180.0)
    from fesed.runs.checkpoint import latest_checkpoint, read_checkpoint

    assert read_checkpoint(latest_checkpoint(cut)).meta["mpi_ranks"] == 2
    before = sorted(p.name for p in cut.iterdir())
    proc = mpirun(1, [fesed_exe, "run", "--restart", str(cut), "--set", "run.t_end=0.004"], check=False)
    assert proc.returncode == 2 and "written by 2 MPI rank(s), this run has 1" in proc.stderr, proc.stderr
    assert "mpirun -n 2 fesed run --restart" in proc.stderr
    assert sorted(p.name for p in cut.iterdir()) == before
    mpirun(2, [fesed_exe, "run", "--restart", str(cut), "--set", "run.t_end=0.004", "--no-progress"],
           timeout=180.0)
    c = json.loads((cut / "summary.json").read_text())
    assert c["status"] == "ok" and c["coupling_steps"] == 20 and c["checkpoints"]["restarts"]
    resumed = meshio.read(cut / "particles_000002.vtu")
    np.testing.assert_array_equal(resumed.points, last.points)
    for name in last.point_data:
        np.testing.assert_array_equal(resumed.point_data[name], last.point_data[name], err_msg=name)
    for k in ("ux", "eps_s"):
        np.testing.assert_array_equal(np.array(c["profiles"][k]), np.array(b["profiles"][k]), err_msg=k)
    diff, arrays = checkpoint_differences(out2, cut)  # every rank's fluid arrays, DEM rows, histories
    assert diff == [] and arrays > 50, (diff, arrays)
    assert c["fields"] == {"xdmf": "fluid.xdmf", "count": 3} == b["fields"]  # (written by every rank)
    assert (cut / "fluid.xdmf").read_text() == (out2 / "fluid.xdmf").read_text()
    saved = [h5_datasets(d / "fluid.h5") for d in (cut, out2)]  # (the parallel append lays them out anew)
    assert sorted(saved[0]) == sorted(saved[1]) and len(saved[0]) >= 9  # mesh, 3 outputs of u, p, eps_f
    for name, values in saved[0].items():
        np.testing.assert_array_equal(values, saved[1][name], err_msg=name)
