"""Faults around a run (issue 20): one run per folder (the lock), an output that cannot be written mid-run,
and SIGTERM / SIGUSR1 without checkpoints.

The concurrency tests start real ``fesed`` processes, held at a chosen point by ``held_run.py`` until the
test lets them go, so that the overlap they test is certain rather than a matter of timing. Every wait is
bounded (subprocess timeouts, 60 s at most)."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import meshio
import numpy as np
import pytest

from fesed.runs import checkpoint
from fesed.runs import progress
from fesed.runs.checkpoint import latest_checkpoint, read_checkpoint
from fesed.cli import main
from fesed.runs.lock import LOCK_NAME
from state_tree import checkpoint_differences

HELD = str(Path(__file__).with_name("held_run.py"))
TWO = "two-sphere-collision"
SMALL_BED = ["bed-settle", "--set", "particles.lattice.counts=[10,8,5]", "--set", "run.output_every=0.005",
             "--set", "run.t_end=0.02"]
FLUIDIZED = ["fluidized-bed", "--set", "run.t_end=0.01", "--set", "run.output_every=0.002"]
TIMEOUT = 60


def tree(folder: Path) -> dict:
    """Every file under ``folder``: relative path -> (bytes, modification time in ns)."""
    return {str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def start_held(tmp_path: Path, tag: str, hold: str, *fesed_args: str, cwd: Path | None = None):
    """(process, its READY file, its GO file): ``fesed`` started and held at ``hold`` (held_run.py)."""
    ready, go = tmp_path / f"{tag}.ready", tmp_path / f"{tag}.go"
    proc = subprocess.Popen([sys.executable, HELD, hold, str(ready), str(go), *fesed_args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, ready, go


def wait_for(path: Path, proc) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not path.exists():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the held run ended early (exit {proc.returncode}):\n{out}\n{err}")
        assert time.monotonic() < deadline, f"the held run never reached its hold point ({path})"
        time.sleep(0.02)


def fesed(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fesed.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=TIMEOUT)


def finish(proc, go: Path) -> tuple[int, str, str]:
    go.write_text("go\n")
    out, err = proc.communicate(timeout=TIMEOUT)
    return proc.returncode, out, err


def assert_one_error_line(err: str, *expected: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith("fesed: error:")]
    assert len(lines) == 1, err
    assert "Traceback" not in err, err
    for text in expected:
        assert text in lines[0], f"{text!r} not in {lines[0]!r}"
    return lines[0]


# ------------------------------------------------------------------------------------- one run per folder
def test_a_second_run_on_a_folder_in_use_fails_at_once_and_touches_nothing(tmp_path):
    """A restart holds its folder: a second ``--restart`` of it and an ``--overwrite`` run into it exit 2
    with one line naming the folder and the holder's pid, and leave every file (the lock file too) as it
    was; the held run then finishes normally and removes its lock file."""
    out = tmp_path / "two"
    assert main(["run", TWO, "--out", str(out), "--checkpoint-every", "1e-4", "--no-progress"]) == 0
    first, ready, go = start_held(tmp_path, "first", "progress", "run", "--restart", str(out), "--set",
                                  "run.t_end=8e-4", "--no-progress")
    try:
        wait_for(ready, first)
        before = tree(out)
        for argv in (["run", "--restart", str(out), "--set", "run.t_end=8e-4", "--no-progress"],
                     ["run", TWO, "--out", str(out), "--overwrite", "--no-progress"]):
            t0 = time.monotonic()
            second = fesed(*argv)
            assert second.returncode == 2, second.stderr
            assert_one_error_line(second.stderr, str(out), "in use by another fesed run",
                                  f"pid {first.pid}")
            assert time.monotonic() - t0 < 30  # at once: it never waits for the lock
            assert tree(out) == before
        assert (out / LOCK_NAME).read_text().split()[0] == str(first.pid)
    finally:
        rc, _, err = finish(first, go)
    assert rc == 0, err
    assert summary(out)["status"] == "ok" and summary(out)["time_reached"] == pytest.approx(8e-4)
    assert not (out / LOCK_NAME).exists()


def test_two_default_name_runs_started_together_get_two_folders(tmp_path):
    """Two runs without --out, both past the choice of their folder before either writes anything (held
    there, as a slow set-up would hold them): they run in runs/<scene> and runs/<scene>-2."""
    procs = [start_held(tmp_path, tag, "prepare", "run", TWO, "--set", "run.t_end=2e-5", "--no-progress",
                        cwd=tmp_path) for tag in ("a", "b")]
    results = []
    try:
        for proc, ready, _ in procs:
            wait_for(ready, proc)
    finally:
        results = [finish(proc, go) for proc, _, go in procs]
    for rc, _, err in results:
        assert rc == 0, err
    runs = tmp_path / "runs"
    assert sorted(p.name for p in runs.iterdir()) == [TWO, f"{TWO}-2"]
    for name in (TWO, f"{TWO}-2"):
        s = summary(runs / name)
        assert s["status"] == "ok" and Path(s["out_dir"]) == Path("runs") / name
        assert not (runs / name / LOCK_NAME).exists()
    printed = sorted(line.rsplit("output in ", 1)[1] for _, out, _ in results
                     for line in out.splitlines() if "output in " in line)
    assert printed == [f"runs/{TWO}", f"runs/{TWO}-2"]


def test_a_stale_lock_file_of_a_killed_run_is_taken_over(tmp_path):
    """SIGKILL leaves the lock file (the kernel releases its lock): the restart takes it over."""
    out = tmp_path / "two"
    proc, ready, go = start_held(tmp_path, "k", "progress", "run", TWO, "--out", str(out),
                                 "--checkpoint-every", "1e-4", "--no-progress")
    wait_for(ready, proc)
    proc.kill()
    proc.communicate(timeout=TIMEOUT)
    assert (out / LOCK_NAME).exists()
    assert main(["run", TWO, "--out", str(out), "--overwrite", "--no-progress"]) == 0
    assert summary(out)["status"] == "ok" and not (out / LOCK_NAME).exists()


# ---------------------------------------------------------------------------------- I/O errors mid-run
def block_next_snapshot_at(monkeypatch, folder: Path, call: int) -> None:
    """At the ``call``-th progress update (one per chunk), put a folder where the next particle snapshot
    goes, so that writing it fails (as an unwritable target does; the tests run as root, where permissions
    do not stop a write)."""
    count = {"n": 0}
    real = progress.Progress.update

    def update(self, t):
        count["n"] += 1
        if count["n"] == call:
            n = len(list(folder.glob("particles_*.vtu")))
            (folder / f"particles_{n:06d}.vtu").mkdir()
        real(self, t)

    monkeypatch.setattr(progress.Progress, "update", update)


def leftovers(folder: Path) -> list[str]:
    return [str(p) for p in folder.rglob("*") if p.name.endswith((".tmp", ".partial"))]


def test_dem_snapshot_that_cannot_be_written_stops_with_one_line_and_restarts_bit_identical(
        tmp_path, monkeypatch, capsys):
    """The bed's second snapshot target is blocked: exit 4, one error line naming the file, no temporary
    file left, summary.json with status "io-error", and the state at the failure checkpointed; once the
    target is free the restart writes the missing snapshot and ends bit for bit where the uninterrupted
    run ends."""
    full, cut = tmp_path / "full", tmp_path / "cut"
    ck = ["--checkpoint-every", "0.004", "--no-progress"]
    assert main(["run", *SMALL_BED, *ck, "--out", str(full)]) == 0
    capsys.readouterr()
    with monkeypatch.context() as m:
        block_next_snapshot_at(m, cut, 3)
        assert main(["run", *SMALL_BED, *ck, "--out", str(cut)]) == 4
    blocked = cut / "particles_000001.vtu"
    line = assert_one_error_line(capsys.readouterr().err, f"cannot write {blocked}", "Is a directory",
                                 "fesed run --restart")
    assert leftovers(cut) == [] and not (cut / LOCK_NAME).exists()
    s = summary(cut)
    assert s["status"] == "io-error" and str(blocked) in s["error"]
    ckpt = read_checkpoint(latest_checkpoint(cut))
    assert ckpt.meta["time"] == s["time_reached"] == pytest.approx(0.005) and str(ckpt.path) in line
    assert ckpt.state["output_pending"] is True and s["snapshots"]["count"] == 1
    blocked.rmdir()
    assert main(["run", "--restart", str(cut), "--no-progress"]) == 0
    assert checkpoint_differences(full, cut)[0] == []
    names = sorted(p.name for p in cut.glob("particles_*.vtu"))
    assert names == sorted(p.name for p in full.glob("particles_*.vtu")) and len(names) == 5
    for name in names:
        a, b = meshio.read(full / name), meshio.read(cut / name)
        assert np.array_equal(a.points, b.points)
        assert np.array_equal(a.point_data["velocity"], b.point_data["velocity"])


def test_dem_snapshot_failure_without_checkpoints_says_so(tmp_path, monkeypatch, capsys):
    out = tmp_path / "two"
    block_next_snapshot_at(monkeypatch, out, 3)
    assert main(["run", TWO, "--out", str(out), "--no-progress"]) == 4
    assert_one_error_line(capsys.readouterr().err, f"cannot write {out / 'particles_000001.vtu'}",
                          "no checkpoint (add --checkpoint-every")
    assert summary(out)["status"] == "io-error" and leftovers(out) == []


def test_dem_checkpoint_that_cannot_be_written_keeps_the_previous_one(tmp_path, monkeypatch, capsys):
    """The disk fills up while the second checkpoint's state.npz is written (ENOSPC from the write, as a
    full disk gives it): exit 4 naming the file, no .partial left, the previous complete checkpoint kept
    and named. (A folder in the way no longer stops a checkpoint: the numbering skips taken names.)"""
    out = tmp_path / "two"
    real = checkpoint._write_synced

    def write_synced(path, write):
        if path.name == "state.npz" and latest_checkpoint(out) is not None:
            with open(path, "wb") as fh:
                fh.write(b"PK")  # a few bytes got out before the disk was full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(path, write)

    monkeypatch.setattr(checkpoint, "_write_synced", write_synced)
    assert main(["run", TWO, "--out", str(out), "--checkpoint-every", "1e-4", "--no-progress"]) == 4
    first = latest_checkpoint(out)
    assert first is not None and first.name == "ckpt-000001"
    assert_one_error_line(capsys.readouterr().err, "cannot write", "state.npz", "No space left on device",
                          f"last checkpoint {first}")
    assert leftovers(out) == []
    assert summary(out)["status"] == "io-error" and summary(out)["checkpoints"]["last"] == str(first)


def test_coupled_snapshot_that_cannot_be_written_stops_with_one_line_and_restarts(tmp_path, monkeypatch,
                                                                                  capsys):
    """The fluidized bed's second snapshot target is blocked: exit 4 (not the solver failure's 3), one
    line naming the file, no temporary file, status "io-error" without a smaller-step advice, the state
    checkpointed; the restart writes the missing snapshot and ends bit for bit as the uninterrupted run."""
    full, cut = tmp_path / "full", tmp_path / "cut"
    ck = ["--checkpoint-every", "0.004", "--no-progress"]
    assert main(["run", *FLUIDIZED, *ck, "--out", str(full)]) == 0
    capsys.readouterr()
    with monkeypatch.context() as m:
        block_next_snapshot_at(m, cut, 2)
        assert main(["run", *FLUIDIZED, *ck, "--out", str(cut)]) == 4
    blocked = cut / "particles_000001.vtu"
    assert_one_error_line(capsys.readouterr().err, f"cannot write {blocked}", "fesed run --restart")
    s = summary(cut)
    assert s["status"] == "io-error" and "restart" not in s and leftovers(cut) == []
    assert read_checkpoint(latest_checkpoint(cut)).meta["time"] == s["time_reached"]
    blocked.rmdir()
    assert main(["run", "--restart", str(cut), "--no-progress"]) == 0
    assert checkpoint_differences(full, cut)[0] == []
    names = sorted(p.name for p in cut.glob("particles_*.vtu"))
    assert names == sorted(p.name for p in full.glob("particles_*.vtu")) and len(names) == 6
    for name in names:  # the one written by the restart too, with the fluid force of its step
        a, b = meshio.read(full / name), meshio.read(cut / name)
        assert np.array_equal(a.points, b.points)
        assert np.array_equal(a.point_data["fluid_force"], b.point_data["fluid_force"])


# --------------------------------------------------------------------------------------------- signals
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGUSR1], ids=["SIGTERM", "SIGUSR1"])
def test_sigterm_and_sigusr1_without_checkpoints_end_the_run_like_ctrl_c(sig, tmp_path):
    """A run without --checkpoint-every that gets SIGTERM or SIGUSR1 mid-run ends as on Ctrl-C: exit 130,
    a message naming the signal, summary.json with status "interrupted"."""
    out = tmp_path / "two"
    proc, ready, go = start_held(tmp_path, "s", "progress", "run", TWO, "--out", str(out), "--no-progress")
    try:
        wait_for(ready, proc)
        proc.send_signal(sig)
    finally:
        rc, _, err = finish(proc, go)
    assert rc == 130, err
    assert f"fesed: {signal.Signals(sig).name}: stopping" in err and "Traceback" not in err
    s = summary(out)
    assert s["status"] == "interrupted" and 0 < s["nsteps"] < s["nsteps_planned"]
    assert not (out / LOCK_NAME).exists()
