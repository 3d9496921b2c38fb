"""Checkpoint and restart (fesed.runs.checkpoint, ``fesed run --checkpoint-every T`` / ``--restart DIR``).

The central property: a serial run interrupted and restarted ends bit for bit where the uninterrupted run
ends. Each case runs the scene uninterrupted and interrupted (Ctrl-C, delivered as a real SIGINT at a
chosen chunk, or a shorter run.t_end extended by the restart), then compares every array of the final
checkpoints with np.array_equal (DEM rows, pending forces, Verlet list and contact history; fluid DOFs
and BDF levels; coupling forces and history; profiles and samples) and the last particle snapshot.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
from pathlib import Path

import meshio
import numpy as np
import pytest

from fesed.runs import progress
from fesed.runs.checkpoint import (CHECKPOINT_DIR, complete_checkpoints, latest_checkpoint, read_checkpoint,
                              write_checkpoint)
from fesed.cli import main
from state_tree import checkpoint_differences, flat

SMALL_BED = ["bed-settle", "--set", "particles.lattice.counts=[10,8,5]", "--set", "run.output_every=0.005",
             "--set", "run.t_end=0.02"]
BED_CKPT = ["--checkpoint-every", "0.004"]
FLUIDIZED = ["fluidized-bed", "--set", "run.t_end=0.01", "--set", "run.output_every=0.002"]


def run(argv, capsys=None) -> int:
    rc = main(["run", *argv, "--no-progress"])
    if capsys is not None:
        capsys.readouterr()
    return rc


def interrupt_at(monkeypatch, call: int, sig: int = signal.SIGINT) -> None:
    """Send a real ``sig`` (Ctrl-C's SIGINT unless told) to this process at the ``call``-th progress update
    (one per chunk or step)."""
    count = {"n": 0}

    def update(self, t):
        count["n"] += 1
        if count["n"] == call:
            os.kill(os.getpid(), sig)

    monkeypatch.setattr(progress.Progress, "update", update)


def n_arrays(run_dir: Path) -> int:
    return sum(isinstance(v, np.ndarray) for _, v in flat(read_checkpoint(latest_checkpoint(run_dir)).state))


def last_snapshot(run_dir: Path) -> meshio.Mesh:
    n = len(list(run_dir.glob("particles_*.vtu")))
    return meshio.read(run_dir / f"particles_{n - 1:06d}.vtu")


def summary(run_dir: Path) -> dict:
    return json.loads((run_dir / "summary.json").read_text())


# --------------------------------------------------------------------------------------- DEM scenes
def test_dem_bed_interrupted_by_ctrl_c_and_restarted_is_bit_identical(tmp_path, monkeypatch, capsys):
    """Stopped while the settling bed's contacts carry tangential history (the first contacts form at
    t = 0.0072-0.008 s; at the stop 140 grain pairs and 49 grain-wall contacts hold a nonzero spring), so
    a restart that lost or zeroed the history would not end where the uninterrupted run ends (zeroing it
    in DemRun.restore makes 12 engine arrays differ here, and passed the stop at t = 0.0074 s used before)."""
    plain, full, cut = tmp_path / "plain", tmp_path / "full", tmp_path / "cut"
    assert run([*SMALL_BED, "--out", str(plain)], capsys) == 0
    assert run([*SMALL_BED, *BED_CKPT, "--out", str(full)], capsys) == 0
    with monkeypatch.context() as m:
        interrupt_at(m, 66)  # t = 0.0132 s: mid-run, between the periodic checkpoints at 0.012 and 0.016 s
        assert run([*SMALL_BED, *BED_CKPT, "--out", str(cut)]) == 130
    err = capsys.readouterr().err
    assert f"continue with: fesed run --restart {cut}" in err
    s = summary(cut)
    assert s["status"] == "interrupted" and 0.012 < s["time_reached"] < 0.016
    saved = read_checkpoint(latest_checkpoint(cut))
    meta, engine = saved.meta, saved.state["engine"]
    assert meta["time"] == s["time_reached"] and meta["step"] == s["nsteps"]  # written where it stopped
    # what the restart must carry: tangential springs of grain-grain and grain-wall contacts
    pairs = np.count_nonzero(np.any(engine["_shear"] != 0, axis=-1))
    walls = np.count_nonzero(np.any(engine["_wall_shear"] != 0, axis=-1))
    assert pairs >= 50 and walls >= 20

    assert run(["--restart", str(cut)], capsys) == 0
    assert checkpoint_differences(full, cut)[0] == []
    assert n_arrays(full) >= 20
    # the snapshots and the measurement of the uninterrupted run without checkpoints, exactly
    a, b = last_snapshot(plain), last_snapshot(cut)
    assert np.array_equal(a.points, b.points)
    for name in ("velocity", "omega", "force", "contacts"):
        assert np.array_equal(a.point_data[name], b.point_data[name]), name
    assert summary(plain)["measurements"] == summary(cut)["measurements"]
    assert summary(cut)["checkpoints"]["restarts"][0]["time"] == meta["time"]


def test_restart_that_rebuilds_the_list_early_is_not_bit_identical():
    """The comparison above can fail: forcing one extra neighbour-list rebuild at the restart (what a
    naive restart from positions does) changes the summation order, and the trajectories differ."""
    from fesed.runs.dem_only import build_dem
    from fesed.scene.tables import load_scene

    scene = load_scene("bed-settle", ["particles.lattice.counts=[10,8,5]"])
    ref = build_dem(scene)
    ref.run(3000)
    state = ref.get_state()
    exact, naive = build_dem(scene), build_dem(scene)
    exact.set_state(state)
    naive.set_state(state)
    naive._rebuild()
    for d in (ref, exact, naive):
        d.run(2000)
    assert np.array_equal(ref.x, exact.x) and np.array_equal(ref.v, exact.v)
    assert not np.array_equal(ref.x, naive.x)


def test_two_sphere_collision_restarted_mid_contact_measures_the_same(tmp_path, monkeypatch, capsys):
    """The collision probe (per-step chunks) is part of the state: stopped during the contact, the restarted
    run measures exactly the restitution and contact time of the uninterrupted one."""
    base = ["two-sphere-collision", "--checkpoint-every", "1e-5"]
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert run([*base, "--out", str(full)], capsys) == 0
    with monkeypatch.context() as m:
        interrupt_at(m, 200)  # step 200 (t = 1.6e-4 s): inside the contact (1.35e-4 .. 2.2e-4 s)
        assert run([*base, "--out", str(cut)]) == 130
    capsys.readouterr()
    assert 1.35e-4 < summary(cut)["time_reached"] < 2.2e-4
    assert run(["--restart", str(cut)], capsys) == 0
    assert checkpoint_differences(full, cut)[0] == []
    col_a, col_b = summary(full)["measurements"]["collision"], summary(cut)["measurements"]["collision"]
    assert col_a == col_b and col_a["restitution"] is not None


# ----------------------------------------------------------------------------------- coupled scenes
def test_fluidized_bed_interrupted_and_restarted_is_bit_identical(tmp_path, monkeypatch, capsys):
    plain, full, cut = tmp_path / "plain", tmp_path / "full", tmp_path / "cut"
    ckpt = ["--checkpoint-every", "0.002"]
    assert run([*FLUIDIZED, "--out", str(plain)], capsys) == 0
    assert run([*FLUIDIZED, *ckpt, "--out", str(full)], capsys) == 0
    with monkeypatch.context() as m:
        interrupt_at(m, 23, signal.SIGTERM)  # as a batch scheduler stops a job at its time limit
        assert run([*FLUIDIZED, *ckpt, "--out", str(cut)]) == 130
    assert "fesed: SIGTERM: stopping at the end of this chunk and writing a checkpoint" in capsys.readouterr().err
    t_cut = summary(cut)["time_reached"]
    assert 0.002 < t_cut < 0.01
    assert run(["--restart", str(cut)], capsys) == 0
    # DEM, column DOFs and BDF levels, coupling forces, profiles, samples and history: all equal
    assert checkpoint_differences(full, cut)[0] == []
    state = read_checkpoint(latest_checkpoint(cut)).state
    assert state["sim"]["fluid"]["solver"]["w_nm1"].size > 0 and state["samples"]["t"]
    s_plain, s_cut = summary(plain), summary(cut)
    # checkpoints change nothing: the run without them has the same profiles, measurements and grains
    assert s_plain["profiles"] == s_cut["profiles"] and s_plain["measurements"] == s_cut["measurements"]
    a, b = last_snapshot(plain), last_snapshot(cut)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.point_data["velocity"],
                                                                   b.point_data["velocity"])
    assert np.array_equal(a.point_data["fluid_force"], b.point_data["fluid_force"])


def test_settling_grain_with_added_mass_lift_and_implicit_drag_extended_by_a_restart(tmp_path, capsys):
    """A finished run extended with --set run.t_end: the added mass's history, the implicit drag's
    coefficients and the vorticity path carry over exactly."""
    base = ["settling-grain", "--set", "coupling.added_mass=true", "--set", "coupling.lift=true", "--set",
            "coupling.implicit_drag=true", "--set", "run.output_every=0.002", "--checkpoint-every", "0.002"]
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert run([*base, "--set", "run.t_end=0.008", "--out", str(full)], capsys) == 0
    assert run([*base, "--set", "run.t_end=0.004", "--out", str(cut)], capsys) == 0
    assert run(["--restart", str(cut), "--set", "run.t_end=0.008"], capsys) == 0
    assert checkpoint_differences(full, cut, skip=("samples", "history"))[0] == []
    state = read_checkpoint(latest_checkpoint(cut)).state["sim"]
    assert state["history"] is not None and "drag_coefficient" in state["forces"]
    assert (cut / "summary.restart-1.json").is_file() and (cut / "scene.restart-1.toml").is_file()
    assert "t_end = 0.004" in (cut / "scene.restart-1.toml").read_text()
    assert "t_end = 0.008" in (cut / "scene.toml").read_text()


# ------------------------------------------------------------------------------------- fluid scenes
@pytest.mark.parametrize("scene, t_cut, t_end, every, extra", [
    ("stokes-layer-1dv", 0.5, 1.0, 0.25, []),  # laminar: linear solve, BDF2
    ("channel-les", 10.0, 20.0, 5.0, []),      # k-omega Newton on (u, k, ln omega)
    ("channel-les", 10.0, 20.0, 5.0, ["--set", "fluid.column.closure=spalart-allmaras"]),  # (u, nu tilde)
])
def test_fluid_column_restarted_is_bit_identical(scene, t_cut, t_end, every, extra, tmp_path, capsys):
    base = [scene, "--checkpoint-every", str(every), "--set", f"run.output_every={every}", *extra]
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert run([*base, "--set", f"run.t_end={t_end}", "--out", str(full)], capsys) == 0
    assert run([*base, "--set", f"run.t_end={t_cut}", "--out", str(cut)], capsys) == 0
    assert run(["--restart", str(cut), "--set", f"run.t_end={t_end}"], capsys) == 0
    assert checkpoint_differences(full, cut)[0] == []
    solver = read_checkpoint(latest_checkpoint(cut)).state["backend"]["solver"]
    assert solver["levels"] == 2 and solver["w_nm1"].size > 0
    assert summary(full)["profiles"] == summary(cut)["profiles"]


# ---------------------------------------------------------------------------- failures and the disk
def test_blow_up_keeps_the_last_good_checkpoint_and_names_the_restart_command(tmp_path, capsys):
    """Grains falling faster than dem.max_speed: the run stops (exit 3), its last checkpoint is from
    before the blow-up, and the message's command restarts from it with half the step."""
    out = tmp_path / "bed"
    argv = [*SMALL_BED, "--set", "dem.max_speed=0.02", "--checkpoint-every", "0.001", "--out", str(out)]
    assert run(argv) == 3
    err = capsys.readouterr().err
    s = summary(out)
    assert s["status"] == "blow-up"
    last = latest_checkpoint(out)
    meta = read_checkpoint(last).meta
    assert 0 < meta["time"] < s["blow_up"]["time"]
    command = f"fesed run --restart {out} --set dem.dt=1e-06"
    assert command in err and str(last) in err and command in s["blow_up"]["message"]
    argv = shlex.split(command)
    assert argv[:2] == ["fesed", "run"]
    main([*argv[1:], "--no-progress"])
    out_text = capsys.readouterr().out
    assert f"restarting bed-settle from {last}" in out_text
    s2 = summary(out)
    assert s2["dt"] == 1e-6 and s2["time_reached"] > meta["time"]
    assert (out / "summary.restart-1.json").is_file()


def test_blow_up_without_checkpoints_says_how_to_run_again(tmp_path, capsys):
    out = tmp_path / "bed"
    assert run([*SMALL_BED, "--set", "dem.max_speed=0.02", "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert f"fesed run {out / 'scene.toml'} --set dem.dt=1e-06 --out {out}-smaller-step" in err


def test_a_crash_while_writing_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    state = {"x": np.arange(6.0).reshape(2, 3), "n": 2, "nested": {"t": (0.1, None)}}
    first = write_checkpoint(tmp_path, state, {"time": 0.1, "step": 1})
    calls = {"n": 0}
    real_savez = np.savez

    def crash(fh, **arrays):  # half a file, then the machine "dies"
        calls["n"] += 1
        fh.write(b"PK\x03\x04 half")
        raise OSError("disk gone")

    monkeypatch.setattr(np, "savez", crash)
    with pytest.raises(OSError):
        write_checkpoint(tmp_path, {"x": np.zeros(3)}, {"time": 0.2, "step": 2})
    assert calls["n"] == 1
    assert latest_checkpoint(tmp_path) == first
    assert [p.name for p in (tmp_path / CHECKPOINT_DIR).iterdir()] and (tmp_path / CHECKPOINT_DIR /
                                                                       "ckpt-000002.partial").is_dir()
    back = read_checkpoint(first)
    assert np.array_equal(back.state["x"], state["x"]) and back.state["nested"]["t"] == (0.1, None)
    monkeypatch.setattr(np, "savez", real_savez)
    second = write_checkpoint(tmp_path, {"x": np.ones(2)}, {"time": 0.3, "step": 3}, previous=[first],
                              keep=1)
    assert [p for _, p in complete_checkpoints(tmp_path)] == [second]  # the old one went only after it
    assert not (tmp_path / CHECKPOINT_DIR / "ckpt-000002.partial").exists()


def test_engine_state_lists_every_array_the_engine_holds():
    """A new array in the DEM (or the column solver) must be either saved or rebuilt from the scene:
    this fails when one is added to neither list."""
    from fesed.runs.dem_only import build_dem
    from fesed.scene.tables import load_scene

    dem = build_dem(load_scene("bed-settle", ["particles.lattice.counts=[4,4,4]", "run.t_end=1e-4"]))
    dem.f_ext  # noqa: B018 - allocate the external loads
    from_scene = {"lo", "hi", "periodic", "gravity", "_mass", "_wall_point", "_wall_normal",
                  "_fbuf", "_tbuf", "_rowbuf", "_bounds"}  # scratch and row bounds: set_state remakes them
    arrays = {k for k, v in vars(dem).items() if isinstance(v, np.ndarray)}
    assert arrays - set(dem.STATE_ARRAYS) - from_scene == set()

    from dolfinx import fem

    from fesed.column import ColumnSolver
    from fesed.scene.tables import load_scene as ls
    from fesed.scene.fluid_config import fluid_config

    solver = ColumnSolver(fluid_config(ls("channel-les").fluid))
    functions = {k for k, v in vars(solver).items() if isinstance(v, fem.Function)}
    assert functions - set(solver._STATE_FUNCTIONS) - {"_w_bc"} == set()


def test_second_ctrl_c_inside_a_chunk_writes_no_checkpoint_and_the_last_one_still_restarts(
        tmp_path, monkeypatch, capsys):
    """An interrupt that lands inside DEM.run (a second Ctrl-C) leaves the state mid-chunk: no checkpoint is
    written from it, the periodic one before stays, and restarting from that is still bit-identical."""
    from fesed.dem import engine

    full, cut = tmp_path / "full", tmp_path / "cut"
    assert run([*SMALL_BED, *BED_CKPT, "--out", str(full)], capsys) == 0
    real_run, calls = engine.DEM.run, {"n": 0}

    def run_then_die(self, nsteps):
        calls["n"] += 1
        real_run(self, nsteps)
        if calls["n"] == 50:
            raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(engine.DEM, "run", run_then_die)
        assert run([*SMALL_BED, *BED_CKPT, "--out", str(cut)], capsys) == 130
    meta = read_checkpoint(latest_checkpoint(cut)).meta
    assert meta["time"] < summary(cut)["time_reached"] and meta["step"] % 2000 == 0  # a periodic one
    assert run(["--restart", str(cut)], capsys) == 0
    assert checkpoint_differences(full, cut)[0] == []


def test_overwrite_folder_keeps_an_earlier_runs_checkpoint(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["two-sphere-collision", "--checkpoint-every", "2e-4", "--out", str(out)]
    assert run(argv, capsys) == 0
    earlier = [p.name for _, p in complete_checkpoints(out)]
    assert len(earlier) == 2  # the newest two of the run's (default --checkpoint-keep 2)
    assert run([*argv, "--overwrite"], capsys) == 0
    names = [p.name for _, p in complete_checkpoints(out)]
    assert names[:2] == earlier and len(names) == 4 and latest_checkpoint(out).name not in earlier


def test_smaller_step_halves_the_step_that_failed():
    from fesed.runs.checkpoint import smaller_step
    from fesed.scene.tables import load_scene

    assert smaller_step(load_scene("bed-settle"), False) == ["dem.dt=1e-06"]
    sg = load_scene("settling-grain")  # 28 sub-steps: halving the fluid step keeps it a multiple
    assert smaller_step(sg, False) == [f"dem.dt={sg.dem.dt / 2!r}"]
    assert smaller_step(sg, True) == ["fluid.column.dt=0.0001"]
    odd = load_scene("settling-grain", ["dem.dt=2e-6", "fluid.column.dt=2.2e-5"])  # 11 sub-steps
    assert smaller_step(odd, True) == ["fluid.column.dt=1.1e-05", "dem.dt=1e-06"]
    assert smaller_step(load_scene("stokes-layer-1dv"), True) == ["fluid.column.dt=0.0125"]
    assert smaller_step(load_scene("stokes-layer"), True)[0].startswith("fluid.channel.dt=")
