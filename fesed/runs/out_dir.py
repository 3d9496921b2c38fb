"""The output folder of a run: chosen, checked and claimed (created and locked) before anything is written.

One run per folder: a run holds the lock ``OUT/.fesed.lock`` (fesed.runs.lock) from before it writes
anything until its summary is written, restarts included.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from fesed import __version__
if TYPE_CHECKING:
    from fesed.scene.tables import Scene
from fesed.runs.lock import FolderBusyError, FolderLock, OutputDirError, folder_entries, lock_folder


def _non_empty(path: Path) -> bool:
    return path.is_dir() and bool(folder_entries(path))  # (a run's lock file alone is not content)


def choose_out_dir(
    scene_name: str, out: str | None, overwrite: bool = False, runs: Path = Path("runs")
) -> Path:
    """The output folder for a run, checked but not created.

    ``out`` given: used as is; an existing non-empty folder is an error unless ``overwrite``. Otherwise
    ``runs/<scene_name>``, or ``runs/<scene_name>-2``, ``-3``, ... if that exists and is not empty.
    """
    if out is not None:
        if not out.strip():
            raise OutputDirError(f"--out = {out!r}: an empty folder name; give a folder, or leave --out out "
                                 f"for runs/<scene name>")
        check_name_lengths(out)
        path = Path(out)
        if path.exists() and not path.is_dir():
            raise OutputDirError(f"output folder {path} exists and is not a folder")
        if _non_empty(path) and not overwrite:
            raise OutputDirError(
                f"output folder {path} is not empty; choose another --out or add --overwrite "
                f"(files of the same name are then replaced; nothing is deleted)"
            )
    else:
        path, k = runs / scene_name, 1
        while path.exists() and (not path.is_dir() or _non_empty(path)):  # an empty folder is reused
            k += 1
            path = runs / f"{scene_name}-{k}"
    check_writable(path)
    return path


def check_name_lengths(out: str, option: str = "--out") -> None:
    """Each component of ``out`` within the file system's name length (NAME_MAX, 255 bytes on Linux)."""
    for part in Path(out).parts:
        size = len(os.fsencode(part))
        if size > 255:
            raise OutputDirError(f"{option} = {out[:40]!r}...: the component {part[:20]!r}... is {size} "
                                 "bytes "
                                 f"long, outside the allowed range [1, 255] bytes of a file name")


def check_writable(path: Path) -> None:
    """Fail early, naming ``path``, if it (or the folder it will be created in) cannot be written."""
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise OutputDirError(f"output folder {path} cannot be created: {existing} is not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputDirError(f"output folder {path} is not writable ({existing} does not allow writing)")
    try:  # permissions aside (root, read-only mounts, /sys): try it, with a file that vanishes at once
        tempfile.TemporaryFile(dir=existing).close()
    except OSError as e:
        raise OutputDirError(f"output folder {path} is not writable ({existing}: {e.strerror or e})") \
            from None


def claim_out_dir(
    scene_name: str, out: str | None, overwrite: bool = False, runs: Path = Path("runs")
) -> tuple[Path, FolderLock]:
    """The output folder of a new run (as :func:`choose_out_dir`), created and locked (fesed.runs.lock):
    (folder, lock). ``out`` given: FolderBusyError if another run holds it, OutputDirError if it is not
    empty (checked again under the lock); a folder made here is removed again on failure. Default name:
    ``runs/<scene_name>``, ``-2``, ``-3``, ... skipping folders that are not empty or that another run has
    claimed (locked), so that runs started at the same instant get different folders."""
    if out is not None:
        path = choose_out_dir(scene_name, out, overwrite, runs)
        return path, _claim(path, overwrite)
    k = 1
    while True:
        path = runs / (scene_name if k == 1 else f"{scene_name}-{k}")
        k += 1
        if path.exists() and (not path.is_dir() or _non_empty(path)):
            continue
        check_writable(path)
        try:
            return path, _claim(path, False)
        except FolderBusyError:
            continue
        except OutputDirError:
            if _non_empty(path):  # another run claimed it and has written into it
                continue
            raise


def _claim(path: Path, overwrite: bool) -> FolderLock:
    """Create ``path`` if needed and lock it; unless ``overwrite`` it must be empty under the lock (a run
    that held it may have written into it). On failure a folder made here is removed again."""
    made = _make_folder(path)
    try:
        lock = lock_folder(path)
    except OutputDirError:
        _remove_made(path, made)
        raise
    if not overwrite and _non_empty(path):
        lock.release()
        raise OutputDirError(f"output folder {path} is not empty; choose another --out or add --overwrite "
                             f"(files of the same name are then replaced; nothing is deleted)")
    return lock


def _make_folder(path: Path) -> Path | None:
    """Create ``path`` with its parents; the topmost folder created (None if it existed)."""
    top = None
    for p in reversed([path, *path.parents]):
        if not p.exists():
            top = p
            break
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputDirError(f"output folder {path} cannot be created: {e.strerror or e}") from None
    return top


def _remove_made(path: Path, top: Path | None) -> None:
    """Remove the empty folders from ``path`` up to ``top`` made by :func:`_make_folder`."""
    if top is None:
        return
    for p in [path, *path.parents]:
        try:
            p.rmdir()
        except OSError:
            return
        if p == top:
            return


def prepare_out_dir(out_dir: Path, scene: Scene) -> None:
    """Create ``out_dir`` and write the resolved ``scene.toml`` into it (which also proves it is writable)."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "scene.toml").write_text(
            f"# resolved scene written by fesed {__version__}\n" + scene.to_toml()
        )
    except OSError as e:
        raise OutputDirError(f"output folder {out_dir} is not writable: {e.strerror or e}") from None


__all__ = ["OutputDirError", "check_name_lengths", "check_writable", "choose_out_dir", "claim_out_dir",
           "prepare_out_dir"]
