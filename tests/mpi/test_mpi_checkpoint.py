"""Checkpoints written by `mpirun -n 2 fesed run ... --checkpoint-every T` restart with 2 ranks and continue
bit for bit (fesed.runs.checkpoint, DistributedDEM.get_state / set_state).

A checkpoint of a 2-rank run holds each rank's DEM state (rows, ghosts, Verlet list, contact history,
masses, cuts, the per-step exchange's rows, migration counters) and each rank's coupling state (fluid
forces, drag coefficients, diameters, densities in that rank's row order) as lists by rank, written by
rank 0, and the replicated parts (column, run records, the sheet-flow recorder) once. Restarted on 2 ranks,
each rank takes its part back, so the lists are rebuilt at the same steps and every sum is taken in the
same order: the final checkpoints of the interrupted-and-restarted run and of the uninterrupted 2-rank run
are compared array by array with np.array_equal (as tests/checkpoint does for serial runs), and so are the
last snapshot, the measurements and the sheet-flow files. Interrupting: once the first checkpoint is on disk, a
SIGUSR1 to mpirun, which forwards it to both ranks (the DEM bed), or a SIGINT to both ranks (the others; a
Ctrl-C to mpirun would kill the ranks 1 s after its SIGTERM); the ranks agree on the chunk to
stop at (fesed.parallel.any_rank), write the final checkpoint and exit 130. Another rank count is refused
before anything is written.
"""
from __future__ import annotations

import json
from pathlib import Path

import meshio
import numpy as np
import pytest

from fesed.runs.checkpoint import latest_checkpoint, read_checkpoint
from state_tree import checkpoint_differences

SMALL_BED = ["bed-settle", "--set", "particles.lattice.counts=[10,8,5]", "--set", "run.output_every=0.004",
             "--set", "run.t_end=0.012", "--checkpoint-every", "0.002"]
FLUIDIZED = ["fluidized-bed", "--set", "run.t_end=0.03", "--set", "run.output_every=0.006",
             "--checkpoint-every", "0.004"]
SMALL_AREA = "domain.hi=[0.004780460228890102, 0.075, 0.00276]"  # sheetflow-mini on a quarter: 720 grains


def summary(run_dir: Path) -> dict:
    return json.loads((run_dir / "summary.json").read_text())


def last_snapshot(run_dir: Path) -> meshio.Mesh:
    n = len(list(run_dir.glob("particles_*.vtu")))
    return meshio.read(run_dir / f"particles_{n - 1:06d}.vtu")


def fesed_args(fesed_exe, *args, out=None):
    return [fesed_exe, "run", *args, "--no-progress"] + (["--out", str(out)] if out else [])


def interrupt_and_restart(mpirun, mpirun_interrupted, fesed_exe, argv, cut: Path, t_end: float,
                          via_mpirun: bool = False):
    proc = mpirun_interrupted(2, fesed_args(fesed_exe, *argv, out=cut),
                              ready=lambda: latest_checkpoint(cut) is not None, via_mpirun=via_mpirun)
    assert proc.returncode != 0, "the run was not interrupted"
    s = summary(cut)
    assert s["status"] == "interrupted" and 0 < s["time_reached"] < t_end, (s["status"], s["time_reached"])
    meta = read_checkpoint(latest_checkpoint(cut)).meta
    assert meta["time"] == s["time_reached"] and meta["mpi_ranks"] == 2  # written where it stopped
    mpirun(2, fesed_args(fesed_exe, "--restart", str(cut)))
    done = summary(cut)
    assert done["status"] == "ok" and done["checkpoints"]["restarts"][0]["time"] == meta["time"]
    return meta


def test_dem_bed_interrupted_on_two_ranks_restarts_bit_for_bit(mpirun, mpirun_interrupted, fesed_exe,
                                                                tmp_path):
    full, cut = tmp_path / "full", tmp_path / "cut"
    mpirun(2, fesed_args(fesed_exe, *SMALL_BED, out=full))
    # `kill -USR1 <mpirun pid>`, the way to stop an MPI run with a final checkpoint
    interrupt_and_restart(mpirun, mpirun_interrupted, fesed_exe, SMALL_BED, cut, 0.012, via_mpirun=True)
    diff, arrays = checkpoint_differences(full, cut)
    assert diff == [] and arrays >= 2 * 20  # every array of both ranks' engines
    state = read_checkpoint(latest_checkpoint(cut)).state["engine"]
    assert len(state["ranks"]) == 2 and sum(r["n"] for r in state["ranks"]) == 400
    assert sum(r["migrated"] for r in state["ranks"]) > 0 or state["ranks"][0]["rebuilds"] > 5
    a, b = last_snapshot(full), last_snapshot(cut)
    assert np.array_equal(a.points, b.points) and a.points.shape == (400, 3)
    for name in ("velocity", "omega", "force", "contacts", "id"):
        assert np.array_equal(a.point_data[name], b.point_data[name]), name
    assert summary(full)["measurements"] == summary(cut)["measurements"]


def test_fluidized_bed_interrupted_on_two_ranks_restarts_bit_for_bit(mpirun, mpirun_interrupted, fesed_exe,
                                                                      tmp_path):
    """The coupled column: DEM, column DOFs and BDF levels, per-rank coupling forces, profiles, samples and
    history all equal; the snapshot (with the fluid forces) and the bed measurement too."""
    full, cut = tmp_path / "full", tmp_path / "cut"
    mpirun(2, fesed_args(fesed_exe, *FLUIDIZED, out=full))
    interrupt_and_restart(mpirun, mpirun_interrupted, fesed_exe, FLUIDIZED, cut, 0.03)
    diff, arrays = checkpoint_differences(full, cut)
    assert diff == [] and arrays > 50
    sim = read_checkpoint(latest_checkpoint(cut)).state["sim"]
    assert len(sim["ranks"]) == len(sim["dem"]["ranks"]) == 2 and "drag" in sim["ranks"][1]["forces"]
    assert sum(len(r["diameter"]) for r in sim["ranks"]) == 320
    s_full, s_cut = summary(full), summary(cut)
    assert s_full["measurements"] == s_cut["measurements"] and s_full["profiles"] == s_cut["profiles"]
    a, b = last_snapshot(full), last_snapshot(cut)
    for name in ("velocity", "fluid_force", "drag"):
        assert np.array_equal(a.point_data[name], b.point_data[name]), name


def test_sheetflow_mini_extended_by_a_restart_on_two_ranks(mpirun, fesed_exe, tmp_path):
    """sheetflow-mini (quarter area, with dispersion and free-stream control) to t = 0.0125 s, then
    restarted to 0.025 s, against the run to 0.025 s, both on 2 ranks: the recorder's state (samples; phase captures, the micromechanics only on rank 0)
    carries over, so transport.csv, profiles.npz and the micromechanics files are the same bytes of
    numbers. (The run records sampled per chunk, "samples" and "history", follow t_end's chunking and
    are left out of the state comparison, as for serial extended runs.)"""
    cache = tmp_path / "beds"
    sets = ["--set", SMALL_AREA, "--set", f'particles.bed.cache="{cache}"', "--set", "fluid.column.dt=0.000625",
            "--set", "run.output_every=0.00625", "--set", "sheetflow.phases=[0.0, 0.004]",
            "--set", "sheetflow.sample_every=0.00125", "--checkpoint-every", "0.00625",
            # the small scenes' extra state: each grain's dispersion (it travels between ranks) and the
            # free-stream control's correction
            "--set", "coupling.dispersion=true", "--set", 'fluid.column.forcing_control="free-stream"']
    full, cut = tmp_path / "full", tmp_path / "cut"
    mpirun(2, fesed_args(fesed_exe, "sheetflow-mini", *sets, "--set", "run.t_end=0.025", out=full))
    mpirun(2, fesed_args(fesed_exe, "sheetflow-mini", *sets, "--set", "run.t_end=0.0125", out=cut))
    mpirun(2, fesed_args(fesed_exe, "--restart", str(cut), "--set", "run.t_end=0.025"))
    diff, arrays = checkpoint_differences(full, cut, skip=("samples", "history"))
    assert diff == [] and arrays > 50
    rec = read_checkpoint(latest_checkpoint(cut)).state["sheetflow"]["recorder"]
    assert rec["micro_first"][0] is not None and rec["micro_first"][1] is not None  # t/T = 0 and 0.004
    assert (tmp_path / "full" / "transport.csv").read_text() == (cut / "transport.csv").read_text()
    assert len((cut / "transport.csv").read_text().splitlines()) == 1 + 21
    for name in ("profiles.npz", "micro_0.00.npz", "micro_0.004.npz"):
        a, b = np.load(full / name), np.load(cut / name)
        assert a.files == b.files
        for k in a.files:
            assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), (name, k)
    t_full, t_cut = summary(full)["transport"], summary(cut)["transport"]
    assert t_full["q"] == t_cut["q"] and t_full["t"] == t_cut["t"]
    assert summary(full)["sheetflow"]["micro"] == summary(cut)["sheetflow"]["micro"]
    assert not any("resumed" in w for w in summary(cut)["warnings"])


def test_restart_on_another_rank_count_is_refused(mpirun, fesed_exe, tmp_path, capsys):
    """A 2-rank checkpoint restarted without mpirun, and a serial one under mpirun -n 2: exit 2, the rank
    counts and the command to use named, nothing written."""
    from fesed.cli import main

    two, one = tmp_path / "two", tmp_path / "one"
    short = ["two-sphere-collision", "--set", "run.t_end=1e-4", "--checkpoint-every", "5e-5"]
    mpirun(2, fesed_args(fesed_exe, *short, out=two))
    assert read_checkpoint(latest_checkpoint(two)).meta["mpi_ranks"] == 2
    before = sorted(p.name for p in two.iterdir())
    assert main(["run", "--restart", str(two), "--set", "run.t_end=2e-4", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "written by 2 MPI rank(s), this run has 1" in err
    assert f"mpirun -n 2 fesed run --restart {two}" in err
    assert sorted(p.name for p in two.iterdir()) == before
    mpirun(1, fesed_args(fesed_exe, *short, out=one))
    proc = mpirun(2, fesed_args(fesed_exe, "--restart", str(one)), check=False)
    assert proc.returncode == 2, proc.stderr
    assert "written by 1 MPI rank(s), this run has 2" in proc.stderr and "(without mpirun)" in proc.stderr


@pytest.mark.parametrize("case", ["state"])
def test_distributed_engine_state_lists_every_array(mpirun, python, tmp_path, case):
    """A new array in DistributedDEM must be saved per rank or rebuilt: fails when one is in neither list
    (tests/mpi/dem_cases.py "state", under 2 ranks)."""
    out = tmp_path / "state.npz"
    mpirun(2, [python, str(Path(__file__).with_name("dem_cases.py")), case, str(out)])
    info = json.loads(str(np.load(out)["info"]))
    assert info["unlisted"] == [], info["unlisted"]
    assert info["restored_equal"], "set_state(get_state()) then 200 steps differs from 200 steps"


def test_a_corrupt_newest_checkpoint_falls_back_on_two_ranks_bit_for_bit(mpirun, fesed_exe, tmp_path):
    """Every rank verifies the checksums and takes the same intact checkpoint: the newest of a 2-rank run
    bit-flipped, the 2-rank restart goes on from the one before (one warning line, from rank 0) and ends
    where the uninterrupted 2-rank run ends."""
    base = ["two-sphere-collision", "--checkpoint-every", "1e-4"]
    full, cut = tmp_path / "full", tmp_path / "cut"
    mpirun(2, fesed_args(fesed_exe, *base, out=full))
    mpirun(2, fesed_args(fesed_exe, *base, "--set", "run.t_end=3e-4", out=cut))
    newest = latest_checkpoint(cut)
    assert newest.name == "ckpt-000003"
    data = bytearray((newest / "state.npz").read_bytes())
    data[len(data) // 2] ^= 0x01
    (newest / "state.npz").write_bytes(bytes(data))
    proc = mpirun(2, fesed_args(fesed_exe, "--restart", str(cut), "--set", "run.t_end=4e-4"))
    warnings = [line for line in proc.stderr.splitlines() if "skipped corrupt checkpoint" in line]
    assert len(warnings) == 1 and f"{newest / 'state.npz'}: checksum mismatch" in warnings[0]
    assert summary(cut)["checkpoints"]["restarts"][0]["from"] == str(cut / "checkpoints" / "ckpt-000002")
    diff, arrays = checkpoint_differences(full, cut)
    assert diff == [] and arrays >= 2 * 20
