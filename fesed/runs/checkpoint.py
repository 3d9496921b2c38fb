"""Checkpoints of a run and restarting from them (``fesed run --checkpoint-every T``, ``--restart DIR``).

A checkpoint is the complete state of a run at the end of a step: for DEM, fluid and coupled runs
whatever their next step reads (the DEM's rows, pending forces, Verlet list with its reference
positions, ghosts and tangential contact history keyed by particle id; the fluid's unknowns and BDF
levels, k-omega fields included; the coupling's last forces, drag coefficients and history) and what the
run has gathered (profiles, samples, snapshot list, counters, timers) and NumPy's global random state
(no random numbers are drawn after set-up; the lattice jitter comes from ``run.seed``). Restarting
builds the run from its ``scene.toml`` and loads that state, so the neighbour list is rebuilt at the
same steps and every sum is taken in the same order: a serial run interrupted and restarted ends, bit
for bit, where the uninterrupted run ends (tests/checkpoint).

The VANS channel (``fluid.mode = "channel"``, fluid-only and coupled;
:meth:`fesed.fluid.VANSSolver.get_state`) stores the local values (``x.array``) of every Function a step
reads: u, u^n, u^(n-1), p, p^n, the tentative velocity and the pressure increment (the KSPs' nonzero
initial guesses), eps_f and its two levels, the coupling's eps_s U_s, F_fp and implicit-drag fields, k_sgs
and its levels, the coupled scheme's w; the time, step counters, BDF order and weights. Restarted, every
matrix (and preconditioner) is assembled once more from those coefficients: the same values as the run's
lagged ones, since a matrix is reassembled only when a coefficient it depends on changes. The layer
profiles so far are in the state; the fields are appended to the run's ``fluid.xdmf`` (or, where it holds
outputs after the checkpoint, go to ``fluid.restart-<k>.xdmf``). Under mpirun each rank's arrays are
gathered into the checkpoint with a key of its part of the mesh; the run restarts on as many ranks, on
the same partition (checked), and goes on bit for bit as the uninterrupted run on that many ranks.

On disk, in the run's folder::

    checkpoints/ckpt-000007/meta.json      time, step, scene, the state's tree (JSON: floats exact)
    checkpoints/ckpt-000007/state.npz      the state's arrays (uncompressed)
    checkpoints/ckpt-000007/manifest.json  size and sha256 of the two files (and of its own entries)

MPI (``mpirun -n P``): rank 0 writes the one checkpoint; what is per rank (the slab-decomposed DEM's
rows, lists and histories, the coupling's per-grain forces) is gathered into it as a list by rank
(``DistributedDEM.get_state``), like the channel's local arrays (``VANSSolver.get_state``); what is
replicated (the 1DV column, the run's records) is rank 0's.
``meta.json`` records ``mpi_ranks``; the run restarts on that many ranks, each taking its own part, and
goes on bit for bit as the uninterrupted run on that many ranks (tests/mpi); another rank count is refused.

Writing is atomic: the files go to ``ckpt-000008.partial``, are flushed to disk, the manifest last, then
the folder is renamed to ``ckpt-000008``, and only then is the run's oldest checkpoint beyond the newest N
removed (``--checkpoint-keep N``, default 2). ``meta.json`` records N and the run's kept folders: a restart
keeps that N (or its own ``--checkpoint-keep``) of the same run, and leaves alone an ``--overwrite``
folder's earlier checkpoints and a corrupt one it skipped. A crash at any moment leaves the last complete
checkpoint (a ``.partial`` folder is never read and is cleared by the next write).

A restart (:func:`find_restart`) takes the newest intact checkpoint: sizes and checksums as the manifest
records them, then readable as written. A damaged newer one (truncated, zero bytes, a bit flipped,
missing files or manifest) is named on one warning line and skipped, so the run goes on, bit for bit,
from the one before (under mpirun every rank verifies and takes the same); with none intact the error
names each one's file and what is wrong. Checkpoints of fesed before manifests (no ``manifest.json``, and
none named in ``meta.json``) are verified by loading them: a damaged zip or JSON file is found, a changed
number in ``meta.json`` is not.

A restart may change only what leaves the physics alone (:data:`RESTART_KEYS`: the end time, the output
interval and switches, threads, the blow-up bound) and the time steps (``dem.dt``, ``fluid.column.dt``,
``fluid.channel.dt``; the checkpoint's time must be a multiple of the new step; a changed fluid step
restarts BDF2 at order 1), which is how a run that blew up goes on with a smaller step from its last good
checkpoint.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import shutil
import time
import zipfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from fesed import __version__
from fesed.runs.restart import (RESTART_KEYS, STEP_KEYS, check_restart, instability_advice,  # noqa: F401
                                preserve_previous_outputs, restart_command, smaller_step)

CHECKPOINT_DIR = "checkpoints"
FORMAT = 1
MANIFEST = "manifest.json"
DEFAULT_KEEP = 2  # checkpoints a run keeps: the newest and one to fall back to
_NAME = re.compile(r"ckpt-(\d{6})")

class CheckpointError(RuntimeError):
    """No usable checkpoint, or one that does not fit the run; the message names the folder or file."""


@dataclasses.dataclass
class Restart:
    """A checkpoint read back: its folder, its meta data and the run's state tree."""

    path: Path
    meta: dict
    state: dict

    @property
    def run_dir(self) -> Path:
        return self.path.parent.parent


# ------------------------------------------------------------------------------------------ the tree
def pack(tree: Any, arrays: dict | None = None) -> tuple[Any, dict[str, np.ndarray]]:
    """``tree`` (dicts with string keys, lists, tuples, arrays, numbers, strings, None) as a JSON tree in
    which every array is replaced by ``{"__nd__": name}``, and the arrays by name."""
    arrays = {} if arrays is None else arrays
    if isinstance(tree, np.ndarray):
        name = f"a{len(arrays)}"
        arrays[name] = np.ascontiguousarray(tree)
        return {"__nd__": name}, arrays
    if isinstance(tree, dict):
        out = {}
        for k, v in tree.items():
            if not isinstance(k, str) or k in ("__nd__", "__tuple__"):
                raise TypeError(f"checkpoint: dict key {k!r} cannot be stored")
            out[k] = pack(v, arrays)[0]
        return out, arrays
    if isinstance(tree, tuple):
        return {"__tuple__": [pack(v, arrays)[0] for v in tree]}, arrays
    if isinstance(tree, list):
        return [pack(v, arrays)[0] for v in tree], arrays
    if isinstance(tree, np.generic):
        return tree.item(), arrays
    if tree is None or isinstance(tree, (bool, int, float, str)):
        return tree, arrays
    raise TypeError(f"checkpoint: cannot store a {type(tree).__name__}")


def unpack(tree: Any, arrays) -> Any:
    """The inverse of :func:`pack`."""
    if isinstance(tree, dict):
        if set(tree) == {"__nd__"}:
            return np.array(arrays[tree["__nd__"]])
        if set(tree) == {"__tuple__"}:
            return tuple(unpack(v, arrays) for v in tree["__tuple__"])
        return {k: unpack(v, arrays) for k, v in tree.items()}
    if isinstance(tree, list):
        return [unpack(v, arrays) for v in tree]
    return tree


def random_state() -> tuple:
    """NumPy's global random state (legacy MT19937), storable by :func:`pack`."""
    return np.random.get_state()


def set_random_state(state) -> None:
    if state is not None:
        np.random.set_state(tuple(state))


# ----------------------------------------------------------------------------------------- the disk
def _write_synced(path: Path, write) -> None:
    with open(path, "wb") as fh:
        write(fh)
        fh.flush()
        os.fsync(fh.fileno())


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def checkpoint_folders(run_dir: str | Path) -> list[tuple[int, Path]]:
    """(index, folder) of every ``ckpt-NNNNNN`` folder in ``run_dir/checkpoints``, complete or not, oldest
    first (``.partial`` folders are not among them)."""
    root = Path(run_dir) / CHECKPOINT_DIR
    if not root.is_dir():
        return []
    return sorted((int(m.group(1)), p) for p in root.iterdir()
                  if (m := _NAME.fullmatch(p.name)) and p.is_dir())


def complete_checkpoints(run_dir: str | Path) -> list[tuple[int, Path]]:
    """(index, folder) of every checkpoint in ``run_dir/checkpoints`` that has its meta.json and state.npz,
    oldest first (present, not verified: :func:`find_restart` verifies)."""
    return [(i, p) for i, p in checkpoint_folders(run_dir)
            if (p / "meta.json").is_file() and (p / "state.npz").is_file()]


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The newest complete checkpoint folder of a run, or None."""
    found = complete_checkpoints(run_dir)
    return found[-1][1] if found else None


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()


def _kept(previous: list[Path], new: Path, keep: int) -> list[Path]:
    """The run's checkpoints left once ``new`` is written: the newest ``keep - 1`` of ``previous`` and
    ``new``, oldest first."""
    return [*previous[max(0, len(previous) - keep + 1):], new]


def write_checkpoint(run_dir: str | Path, state: dict, meta: dict, previous: list[Path] | tuple = (),
                     keep: int = DEFAULT_KEEP) -> Path:
    """Write ``state`` (a tree for :func:`pack`) and ``meta`` (JSON) as the next checkpoint of ``run_dir``,
    atomically and with a manifest of checksums written last (module docstring); returns its folder.
    ``previous``: the run's earlier checkpoints, oldest first; once the new one is complete, all but the
    newest ``keep - 1`` of them are removed. Other folders are left alone (an --overwrite folder may hold
    an earlier run's, a restart may have skipped a corrupt one)."""
    root = Path(run_dir) / CHECKPOINT_DIR
    root.mkdir(exist_ok=True)
    existing = checkpoint_folders(run_dir)
    index = existing[-1][0] + 1 if existing else 1
    final, tmp = root / f"ckpt-{index:06d}", root / f"ckpt-{index:06d}.partial"
    for p in root.glob("ckpt-*.partial"):  # left by a crash during an earlier write
        shutil.rmtree(p, ignore_errors=True)
    tmp.mkdir()
    previous = [Path(p) for p in previous]
    kept = _kept(previous, final, keep)
    tree, arrays = pack(state)
    _write_synced(tmp / "state.npz", lambda fh: np.savez(fh, **arrays))
    doc = {**meta, "format": FORMAT, "index": index, "fesed_version": __version__,
           "written": datetime.now(timezone.utc).isoformat(timespec="seconds"), "manifest": MANIFEST,
           "checkpoint_keep": keep, "kept": [p.name for p in kept], "state": tree}
    _write_synced(tmp / "meta.json", lambda fh: fh.write(json.dumps(doc, indent=1).encode()))
    files = {name: {"bytes": (tmp / name).stat().st_size, "sha256": _sha256(tmp / name)}
             for name in ("state.npz", "meta.json")}
    manifest = json.dumps({"manifest": 1, "files": files, "sha256": _entries_sha256(files)}, indent=1)
    _write_synced(tmp / MANIFEST, lambda fh: fh.write(manifest.encode()))
    os.rename(tmp, final)
    _fsync_dir(root)
    for p in previous:
        if p not in kept and p != final:
            shutil.rmtree(p, ignore_errors=True)
    return final


def _entries_sha256(files: dict) -> str:
    """The manifest's checksum of its own entries (a damaged manifest is then named as such)."""
    return hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def _file_problem(path: Path, expected: dict | None) -> str | None:
    """What is wrong with the file ``path`` against its manifest entry ``expected`` (bytes, sha256), or
    None; without an entry only whether it is there and not empty."""
    if not path.is_file():
        return "missing"
    size = path.stat().st_size
    want = None if expected is None else int(expected["bytes"])
    if size == 0:
        return "empty (0 bytes" + (f", the manifest records {want})" if want else ")")
    if want is not None:
        if size < want:
            return f"truncated ({size} of {want} bytes)"
        if size > want:
            return f"{size} bytes, longer than the {want} the manifest records"
        if _sha256(path) != expected["sha256"]:
            return "checksum mismatch (sha256 differs from the manifest's: the file is corrupt)"
    return None


def verify_checkpoint(path: str | Path) -> str | None:
    """None if the checkpoint in folder ``path`` is intact: its manifest's sizes and sha256 checksums match
    state.npz and meta.json. Otherwise what is wrong, as ``<file>: <problem>``. A checkpoint without a
    manifest (written before fesed had them) passes here and is verified by loading it
    (:func:`read_checkpoint`)."""
    path = Path(path)
    manifest_path = path / MANIFEST
    if not manifest_path.exists():
        problem = _file_problem(path / "meta.json", None)
        if problem is None:
            try:
                wanted = json.loads((path / "meta.json").read_bytes()).get("manifest")
            except (ValueError, AttributeError) as e:
                return f"{path / 'meta.json'}: not valid JSON ({_one_line(e)})"
            if wanted:  # written with one: it went missing
                return f"{manifest_path}: missing"
        return None if problem is None else f"{path / 'meta.json'}: {problem}"
    try:
        doc = json.loads(manifest_path.read_bytes())
        files = doc["files"]
        entries = {name: files[name] for name in ("state.npz", "meta.json")}
        for entry in entries.values():
            int(entry["bytes"]), str(entry["sha256"])
    except (ValueError, KeyError, TypeError) as e:
        problem = "empty (0 bytes)" if manifest_path.stat().st_size == 0 else f"unreadable ({_one_line(e)})"
        return f"{manifest_path}: {problem}"
    if doc.get("sha256") != _entries_sha256(files):
        return f"{manifest_path}: checksum mismatch (its entries do not match its own sha256: it is corrupt)"
    for name, entry in entries.items():
        problem = _file_problem(path / name, entry)
        if problem is not None:
            return f"{path / name}: {problem}"
    return None


def _read_meta(file: Path) -> dict:
    meta = json.loads(file.read_bytes())
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise CheckpointError(f"{file}: format {found!r}, this fesed reads format {FORMAT}")
    return meta


def _read_arrays(file: Path) -> dict[str, np.ndarray]:
    with open(file, "rb") as fh:
        if fh.read(4) != b"PK\x03\x04":  # (else np.load would try it as a pickle)
            raise CheckpointError(f"{file}: not a zip file (a .npz is a zip archive; this one does not begin "
                                  f"like one)")
    with np.load(file, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def _load(file: Path, load):
    """``load(file)``, with whatever a damaged or missing file raises as one CheckpointError naming it."""
    problem = _file_problem(file, None)
    if problem is not None:
        raise CheckpointError(f"{file}: {problem}")
    try:
        return load(file)
    except CheckpointError:
        raise
    except zipfile.BadZipFile as e:
        raise CheckpointError(f"{file}: not a valid zip file (truncated or corrupt; {_one_line(e)})") \
            from None
    except Exception as e:  # noqa: BLE001 - what a damaged file raises varies (ValueError, EOFError, ...)
        raise CheckpointError(f"{file}: cannot be read ({_one_line(e)})") from None


def read_checkpoint(path: str | Path) -> Restart:
    """The checkpoint in folder ``path``, verified (:func:`verify_checkpoint`); CheckpointError naming the
    file and what is wrong with it (missing, empty, truncated, checksum mismatch, not a zip file, ...) if
    it cannot be used."""
    path = Path(path)
    problem = verify_checkpoint(path)
    if problem is not None:
        raise CheckpointError(problem)
    meta = _load(path / "meta.json", _read_meta)
    arrays = _load(path / "state.npz", _read_arrays)
    try:
        state = unpack(meta.pop("state"), arrays)
    except (KeyError, TypeError, AttributeError) as e:
        raise CheckpointError(f"{path / 'meta.json'}: its state tree does not match state.npz "
                              f"({_one_line(e)})") from None
    return Restart(path, meta, state)


def find_restart(run_dir: str | Path) -> tuple[Restart, list[str]]:
    """The newest intact checkpoint of ``run_dir`` read back, and what is wrong with each newer one that
    was skipped (``<file>: <problem>``, newest first). CheckpointError if none is intact, naming every
    checkpoint's file and problem."""
    folders = checkpoint_folders(run_dir)
    if not folders:
        raise CheckpointError(f"--restart = {str(run_dir)!r}: the folder has no checkpoint (looked for "
                              f"{Path(run_dir) / CHECKPOINT_DIR}/ckpt-NNNNNN/); runs write them with "
                              f"--checkpoint-every T")
    skipped = []
    for _, folder in reversed(folders):
        try:
            return read_checkpoint(folder), skipped
        except CheckpointError as e:
            skipped.append(str(e))
    raise CheckpointError(f"--restart = {str(run_dir)!r}: no intact checkpoint: {'; '.join(skipped)}")


def folder_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in Path(path).iterdir() if p.is_file())


# --------------------------------------------------------------------------------------- during a run
_WORLD = object()  # Checkpointer's default communicator: fesed.parallel.world()


class Checkpointer:
    """Writes a run's checkpoints every ``every_steps`` steps (of ``dt`` [s]: the DEM step, or the fluid step
    of fluid and coupled runs), keeps the run's newest ``keep`` and records their count, size and write
    time for the summary."""

    def __init__(self, run_dir: Path, every: float, dt: float, kind: str, scene, restart: Restart | None,
                 comm=_WORLD, keep: int | None = None):
        from fesed import parallel

        self.comm = parallel.world() if comm is _WORLD else comm  # rank 0 writes (module docstring)
        self.run_dir, self.every, self.dt = Path(run_dir), float(every), dt
        self.kind, self.scene = kind, scene
        self.every_steps = max(1, round(self.every / dt))
        self.count, self.seconds, self.bytes, self.last, self.last_step = 0, 0.0, None, None, None
        self.restarts = list(restart.meta.get("restarts", [])) if restart else []
        self.keep = DEFAULT_KEEP if keep is None else int(keep)
        self._kept = _run_checkpoints(restart)  # this run's, oldest first: the next writes drop the oldest
        if restart is not None:
            self.restarts.append({"from": str(restart.path), "time": restart.meta["time"],
                                  "step": restart.meta["step"], "dt": restart.meta["dt"]})
            self.last_step = restart.meta["step"] if restart.meta["dt"] == dt else None

    def next_step(self, step: int) -> int:
        """The first checkpoint step after ``step``."""
        return (step // self.every_steps + 1) * self.every_steps

    def due(self, step: int) -> bool:
        return step % self.every_steps == 0 and step != self.last_step

    def write(self, state: dict, step: int, t: float, wall_time: float) -> Path:
        """Write ``state`` as the next checkpoint; under MPI on every rank, with rank 0's ``state`` (the
        callers gather what is per rank into it) written by rank 0 (collective)."""
        from fesed import parallel

        t0 = time.perf_counter()
        ranks = 1 if self.comm is None else self.comm.Get_size()
        meta = {"kind": self.kind, "scene_name": self.scene.name, "time": float(t), "step": int(step),
                "dt": self.dt, "checkpoint_every": self.every, "wall_time_s": wall_time,
                "restarts": self.restarts, "mpi_ranks": ranks, "scene": self.scene.to_dict()}

        def write():
            p = write_checkpoint(self.run_dir, state, meta, previous=self._kept, keep=self.keep)
            return p, folder_bytes(p)

        path, self.bytes = parallel.on_root(self.comm, write)
        self._kept = _kept(self._kept, path, self.keep)
        self.seconds += time.perf_counter() - t0
        self.count, self.last, self.last_step = self.count + 1, path, step
        self.last_time = float(t)
        return path

    def summary(self) -> dict:
        """What summary.json records: interval, count, last folder and time, size and write seconds, and
        the command that continues the run."""
        return {
            "every_s": self.every,
            "every_steps": self.every_steps,
            "keep": self.keep,
            "written": self.count,
            "last": str(self.last) if self.last else None,
            "last_time_s": getattr(self, "last_time", None),
            "bytes": self.bytes,
            "write_seconds_total": self.seconds,
            "restarts": self.restarts,
            "restart_command": restart_command(self.run_dir) if self.last or self.restarts else None,
        }

    def newest(self) -> Path | None:
        """This run's newest checkpoint (written by it, or the one it restarted from), or None."""
        return self._kept[-1] if self._kept else None


def _run_checkpoints(restart: Restart | None) -> list[Path]:
    """The checkpoints of the run a restart continues, oldest first: those its meta.json lists as kept with
    it that are still there, then itself (a corrupt newer one skipped by the restart is not among them)."""
    if restart is None:
        return []
    own = _NAME.fullmatch(restart.path.name)
    index = int(own.group(1)) if own else 0
    out = []
    for name in restart.meta.get("kept", []):
        m, p = _NAME.fullmatch(name), restart.path.parent / name
        if m and int(m.group(1)) < index and p.is_dir():
            out.append(p)
    return [*out, restart.path]


def start_checkpointing(run, ckpt, restart) -> None:
    """The checkpoint attributes every run loop (DEM, fluid, coupled) keeps, then ``run.restore(restart)``
    when resuming. With checkpoints, Ctrl-C stops at the end of the current chunk (run_control), which is
    then saved (``defer_interrupt``)."""
    run.ckpt = ckpt
    run.defer_interrupt, run.stop_requested, run._consistent = ckpt is not None, False, True
    run.resumed = restart is not None
    run._wall_before = restart.meta.get("wall_time_s", 0.0) if restart else 0.0
    if restart is not None:
        run.restore(restart)
