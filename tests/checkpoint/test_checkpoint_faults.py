"""Checkpoints you can trust (fesed.runs.checkpoint): the newest N kept (``--checkpoint-keep``), each with a
manifest of sha256 checksums; a restart verifies them and falls back to the newest intact checkpoint.

The fault tests damage the newest checkpoint of a run the way disks and careless users do (truncated,
one bit flipped, zero bytes, a damaged meta.json, a file or the manifest missing), restart, and compare
the final state array by array with an uninterrupted run (np.array_equal, tests/state_tree.py): the
restart from the checkpoint before must end bit for bit where the uninterrupted run ends, and say on one
stderr line which file it skipped. With no intact checkpoint left, each damage gives one error line
naming the file and what is wrong, exit 2, no traceback and the run folder byte-identical.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from fesed.runs.checkpoint import (CHECKPOINT_DIR, MANIFEST, CheckpointError, complete_checkpoints, find_restart,
                              read_checkpoint, write_checkpoint)
from fesed.cli import main
from state_tree import checkpoint_differences

# 400 settling grains: checkpoints every 0.004 s; the cut run stops at t = 0.0132 s, while 140 contacts
# carry tangential history, and keeps ckpt-000003 (t = 0.012 s) and ckpt-000004 (t = 0.0132 s)
BED = ["bed-settle", "--set", "particles.lattice.counts=[10,8,5]", "--set", "run.output_every=0.005",
       "--checkpoint-every", "0.004"]
T_END, T_CUT = "run.t_end=0.02", "run.t_end=0.0132"


def run(argv) -> int:
    return main(["run", *argv, "--no-progress"])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """(uninterrupted run to t = 0.02 s, run cut at t = 0.0132 s): the folders, written once."""
    root = tmp_path_factory.mktemp("faults")
    full, cut = root / "full", root / "cut"
    assert run([*BED, "--set", T_END, "--out", str(full)]) == 0
    assert run([*BED, "--set", T_CUT, "--out", str(cut)]) == 0
    return full, cut


def ckpt(run_dir: Path, index: int) -> Path:
    return run_dir / CHECKPOINT_DIR / f"ckpt-{index:06d}"


# ------------------------------------------------------------------------------------------ damages
def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def flip_bit(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x10  # in state.npz: inside an array's bytes; in meta.json: inside the tree
    path.write_bytes(bytes(data))


def empty(path: Path) -> None:
    path.write_bytes(b"")


def garble(path: Path) -> None:
    path.write_bytes(b"\x00\xffnot json {")


def remove(path: Path) -> None:
    path.unlink()


def edit_manifest(path: Path) -> None:
    """A valid manifest whose record of state.npz is changed (one hex digit of its sha256)."""
    doc = json.loads(path.read_text())
    digest = doc["files"]["state.npz"]["sha256"]
    doc["files"]["state.npz"]["sha256"] = digest[:-1] + ("0" if digest[-1] != "0" else "1")
    path.write_text(json.dumps(doc, indent=1))


DAMAGES = {  # name: (file, damage, what the message says)
    "truncated state.npz": ("state.npz", truncate, "truncated"),
    "bit-flipped state.npz": ("state.npz", flip_bit, "checksum mismatch"),
    "zero-byte state.npz": ("state.npz", empty, "empty (0 bytes"),
    "bit-flipped meta.json": ("meta.json", flip_bit, "checksum mismatch"),
    "garbled meta.json": ("meta.json", garble, "truncated"),  # shorter than recorded
    "missing state.npz": ("state.npz", remove, "missing"),
    "missing manifest": (MANIFEST, remove, "missing"),
    "garbled manifest": (MANIFEST, garble, "unreadable"),
    "edited manifest": (MANIFEST, edit_manifest, "checksum mismatch"),
}
RESTARTED = ("truncated state.npz", "bit-flipped state.npz", "zero-byte state.npz", "bit-flipped meta.json")


def folder_bytes(run_dir: Path) -> dict[str, str]:
    return {str(p.relative_to(run_dir)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(run_dir.rglob("*")) if p.is_file()}


def strip_manifest(folder: Path) -> None:
    """Make ``folder`` a checkpoint of the format before manifests (no manifest, no keep records)."""
    (folder / MANIFEST).unlink()
    meta = json.loads((folder / "meta.json").read_text())
    for key in ("manifest", "checkpoint_keep", "kept"):
        meta.pop(key)
    (folder / "meta.json").write_text(json.dumps(meta, indent=1))


# ------------------------------------------------------------------------------------ the fall-back
@pytest.mark.parametrize("name", RESTARTED)
def test_restart_skips_a_damaged_newest_checkpoint_and_ends_bit_identical(name, runs, tmp_path, capsys):
    full, cut = runs
    damaged = tmp_path / "cut"
    shutil.copytree(cut, damaged)
    file, damage, what = DAMAGES[name]
    damage(ckpt(damaged, 4) / file)
    capsys.readouterr()
    assert run(["--restart", str(damaged), "--set", T_END]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("fesed: warning: skipped")]
    assert len(err) == 1, err
    assert f"{ckpt(damaged, 4) / file}: {what}" in err[0] and f"newest intact one, {ckpt(damaged, 3)} " in err[0]
    assert "t = 0.012 s" in err[0]
    differ, n_arrays = checkpoint_differences(full, damaged)
    assert differ == [] and n_arrays >= 20
    s = json.loads((damaged / "summary.json").read_text())
    assert s["status"] == "ok" and s["checkpoints"]["restarts"][0]["from"] == str(ckpt(damaged, 3))
    # the damaged one is left for inspection; the run keeps its own newest two
    assert (ckpt(damaged, 4) / file).exists() or damage is remove
    assert [p.name for _, p in complete_checkpoints(damaged)][-2:] == ["ckpt-000005", "ckpt-000006"]


def test_checkpoints_without_a_manifest_still_restart_and_are_verified_by_loading(runs, tmp_path, capsys):
    """Checkpoints of the format before manifests: read by loading them; a truncated one is skipped."""
    full, cut = runs
    old = tmp_path / "cut"
    shutil.copytree(cut, old)
    for index in (3, 4):
        strip_manifest(ckpt(old, index))
    truncate(ckpt(old, 4) / "state.npz")
    capsys.readouterr()
    assert run(["--restart", str(old), "--set", T_END]) == 0
    err = capsys.readouterr().err
    assert f"{ckpt(old, 4) / 'state.npz'}: not a valid zip file" in err
    assert checkpoint_differences(full, old)[0] == []


@pytest.mark.parametrize("name", sorted(DAMAGES))
def test_the_newest_intact_checkpoint_is_found_past_each_damage(name, runs, tmp_path):
    _, cut = runs
    damaged = tmp_path / "cut"
    shutil.copytree(cut / CHECKPOINT_DIR, damaged / CHECKPOINT_DIR)
    file, damage, what = DAMAGES[name]
    damage(ckpt(damaged, 4) / file)
    restart, skipped = find_restart(damaged)
    assert restart.path == ckpt(damaged, 3) and abs(restart.meta["time"] - 0.012) < 1e-12
    assert len(skipped) == 1 and skipped[0].startswith(f"{ckpt(damaged, 4) / file}: {what}"), skipped


# ------------------------------------------------------------------------------- none intact: exit 2
OLD_FORMAT = {  # checkpoints without a manifest: what loading them finds
    "old format, truncated state.npz": ("state.npz", truncate, "not a valid zip file"),
    "old format, zero-byte state.npz": ("state.npz", empty, "empty (0 bytes)"),
    "old format, state.npz of other bytes": ("state.npz", garble, "not a zip file"),  # was "pickled data"
    "old format, bit-flipped state.npz": ("state.npz", flip_bit, "not a valid zip file"),
    "old format, garbled meta.json": ("meta.json", garble, "not valid JSON"),
    "old format, zero-byte meta.json": ("meta.json", empty, "empty (0 bytes)"),
}


@pytest.mark.parametrize("name", [*sorted(DAMAGES), *OLD_FORMAT])
def test_no_intact_checkpoint_is_one_error_line_naming_the_file(name, runs, tmp_path, capsys):
    _, cut = runs
    damaged = tmp_path / "cut"
    shutil.copytree(cut, damaged)
    file, damage, what = {**DAMAGES, **OLD_FORMAT}[name]
    for index in (3, 4):
        if name in OLD_FORMAT:
            strip_manifest(ckpt(damaged, index))
        damage(ckpt(damaged, index) / file)
    before = folder_bytes(damaged)
    capsys.readouterr()
    assert run(["--restart", str(damaged), "--set", T_END]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("fesed: error: ") and "Traceback" not in captured.err
    assert f"{ckpt(damaged, 4) / file}: {what}" in lines[0], lines[0]
    assert f"{ckpt(damaged, 3) / file}: " in lines[0]  # every checkpoint tried is named
    assert captured.out == "" and folder_bytes(damaged) == before


# ---------------------------------------------------------------------------- keeping the newest N
TWO = ["two-sphere-collision", "--checkpoint-every", "1e-4"]  # checkpoints at 1, 2, 3 and 4 x 1e-4 s


@pytest.mark.parametrize("keep, kept", [(None, [3, 4]), ("1", [4]), ("3", [2, 3, 4])])
def test_a_run_keeps_its_newest_n_checkpoints(keep, kept, tmp_path, capsys):
    out = tmp_path / "out"
    assert run([*TWO, "--out", str(out), *(["--checkpoint-keep", keep] if keep else [])]) == 0
    capsys.readouterr()
    assert [i for i, _ in complete_checkpoints(out)] == kept
    for i in kept:  # each one intact, and recording the run's kept list at its writing
        meta = read_checkpoint(ckpt(out, i)).meta
        assert meta["checkpoint_keep"] == int(keep or 2) and meta["kept"][-1] == f"ckpt-{i:06d}"
    assert json.loads((out / "summary.json").read_text())["checkpoints"]["keep"] == int(keep or 2)


def test_a_restart_keeps_the_checkpointed_runs_n_unless_told(tmp_path, capsys):
    out = tmp_path / "out"
    assert run([*TWO, "--set", "run.t_end=2e-4", "--checkpoint-keep", "3", "--out", str(out)]) == 0
    assert [i for i, _ in complete_checkpoints(out)] == [1, 2]
    assert run(["--restart", str(out), "--set", "run.t_end=4e-4"]) == 0
    assert [i for i, _ in complete_checkpoints(out)] == [2, 3, 4]  # the run's 3: 1 went when 4 came
    assert run(["--restart", str(out), "--set", "run.t_end=6e-4", "--checkpoint-keep", "1"]) == 0
    capsys.readouterr()
    assert [i for i, _ in complete_checkpoints(out)] == [6]


@pytest.mark.parametrize("value, expected", [
    ("0", "--checkpoint-keep = 0 is outside the allowed range [1, inf)"),
    ("-2", "--checkpoint-keep = -2 is outside the allowed range [1, inf)"),
    ("2.5", "--checkpoint-keep = '2.5' is not an integer"),
    ("many", "--checkpoint-keep = 'many' is not an integer"),
    ("", "--checkpoint-keep = '' is not an integer"),
])
def test_bad_checkpoint_keep_is_one_error_line_and_writes_nothing(value, expected, tmp_path, capsys):
    out = tmp_path / "new"
    assert run([*TWO, "--checkpoint-keep", value, "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"fesed: error: {expected}") and "[1, inf)" in err[0], err
    assert not out.exists()


def test_bad_checkpoint_keep_on_a_restart_leaves_the_folder_as_it_was(tmp_path, capsys):
    out = tmp_path / "out"
    assert run([*TWO, "--out", str(out)]) == 0
    before = folder_bytes(out)
    capsys.readouterr()
    assert run(["--restart", str(out), "--set", "run.t_end=6e-4", "--checkpoint-keep", "0"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["fesed: error: --checkpoint-keep = 0 is outside the allowed range [1, inf): the number of "
                   "newest checkpoints kept (at least the newest)"]
    assert folder_bytes(out) == before


def test_checkpoint_keep_without_checkpoints_is_an_error(tmp_path, capsys):
    out = tmp_path / "new"
    assert run(["two-sphere-collision", "--checkpoint-keep", "3", "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "--checkpoint-keep = 3 without --checkpoint-every" in err[0]
    assert not out.exists()


def test_write_checkpoint_keeps_the_newest_n_of_the_run_and_leaves_other_folders(tmp_path):
    other = write_checkpoint(tmp_path, {"x": np.zeros(1)}, {"time": 0.0, "step": 0})  # e.g. an earlier run's
    mine = []
    for k in range(1, 6):
        mine.append(write_checkpoint(tmp_path, {"x": np.full(2, float(k))}, {"time": k, "step": k},
                                     previous=mine, keep=3))
        mine = mine[-3:]
    assert [p for _, p in complete_checkpoints(tmp_path)] == [other, *mine]
    assert [read_checkpoint(p).state["x"][0] for p in mine] == [3.0, 4.0, 5.0]
    manifest = json.loads((mine[-1] / MANIFEST).read_text())
    for name in ("state.npz", "meta.json"):
        data = (mine[-1] / name).read_bytes()
        assert manifest["files"][name] == {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    with pytest.raises(CheckpointError, match="checksum mismatch"):
        flip_bit(mine[-1] / "state.npz")
        read_checkpoint(mine[-1])


# ------------------------------------------------------------------------------- advice at a blow-up
def test_blow_up_before_the_first_checkpoint_does_not_ask_for_checkpoints(tmp_path, capsys):
    """With --checkpoint-every given but the run breaking before the first was due, the advice runs again
    with checkpoints, and never points at an earlier run's checkpoint left in an --overwrite folder."""
    out = tmp_path / "bed"
    small = ["bed-settle", "--set", "particles.lattice.counts=[10,8,5]", "--set", "run.t_end=0.02"]
    assert run([*small, "--checkpoint-every", "0.01", "--out", str(out)]) == 0  # an earlier run's: t = 0.02
    capsys.readouterr()
    argv = [*small, "--set", "dem.max_speed=0.02", "--checkpoint-every", "0.015", "--out", str(out),
            "--overwrite"]
    assert run(argv) == 3
    err = capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "blow-up" and s["blow_up"]["time"] < 0.015
    assert "add --checkpoint-every" not in err and "--restart" not in err
    assert "no checkpoint yet (the first of --checkpoint-every 0.015 was due at t = 0.015 s)" in err
    assert f"fesed run {out / 'scene.toml'} --set dem.dt=1e-06 --out {out}-smaller-step " \
           f"--checkpoint-every 0.015" in err
