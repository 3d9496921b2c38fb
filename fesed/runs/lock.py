"""One run per output folder: an advisory lock on ``OUT/.fesed.lock`` held for the whole run.

``fesed run`` takes the lock (``fcntl.flock``, exclusive, non-blocking) of its output folder before it
writes anything there, restarts included, and holds it until the run has written its summary; under mpirun
rank 0 alone holds it. A second run on a locked folder stops at once with an error naming the folder and
the holder's pid (written into the lock file). The lock file is removed when the run ends; one left by a
killed run (SIGKILL) is stale: the kernel released its lock with the process, so the next run takes it over.
Folder-emptiness checks ignore the lock file.

The lock is advisory: it keeps fesed runs apart, not other programs. ``flock`` works across processes of one
machine and, on Linux, over NFS (emulated with POSIX locks); it is released by the kernel on any exit.
"""

from __future__ import annotations

import fcntl
import os
import socket
from pathlib import Path

LOCK_NAME = ".fesed.lock"


class OutputDirError(RuntimeError):
    """The output folder cannot be used: not empty (without --overwrite), not a folder, or not writable."""


class FolderBusyError(OutputDirError):
    """Another fesed run holds the lock of the output folder."""


def folder_entries(path: Path) -> list[Path]:
    """The entries of folder ``path`` other than its lock file."""
    return [p for p in path.iterdir() if p.name != LOCK_NAME]


class FolderLock:
    """The held lock of one run folder; :meth:`release` (or the process's end) gives it up."""

    def __init__(self, folder: Path, fd: int):
        self.folder, self.path, self._fd = folder, folder / LOCK_NAME, fd

    def release(self) -> None:
        """Remove the lock file (while still holding its lock, so that no other run waits on a removed
        file: :func:`lock_folder` checks that it locked the file the path names) and unlock."""
        if self._fd is None:
            return
        try:
            if _same_file(self._fd, self.path):
                os.unlink(self.path)
        except OSError:
            pass  # a folder made read-only during the run: the lock file stays, stale (harmless)
        finally:
            os.close(self._fd)
            self._fd = None


def _same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except FileNotFoundError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _holder(fd: int) -> str:
    """" (pid N on HOST)" from a held lock file, or "" if it names none yet."""
    try:
        words = os.pread(fd, 200, 0).decode(errors="replace").split()
    except OSError:
        return ""
    return f" (pid {words[0]} on {words[1]})" if len(words) >= 2 else ""


def lock_folder(folder: str | Path) -> FolderLock:
    """The lock of the existing folder ``folder``; FolderBusyError naming the folder and the holder's pid
    when another run holds it, OutputDirError when the lock file cannot be created."""
    folder = Path(folder)
    path = folder / LOCK_NAME
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as e:
            raise OutputDirError(f"output folder {folder} cannot be locked: {path}: {e.strerror or e}") \
                from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise FolderBusyError(f"output folder {folder} is in use by another fesed run{holder} (lock "
                                  f"file {path}); wait for it to end, or choose another --out") from None
        except OSError as e:
            os.close(fd)
            raise OutputDirError(f"output folder {folder} cannot be locked: {path}: {e.strerror or e}") \
                from None
        if _same_file(fd, path):  # not removed by the previous holder between our open and our flock
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
    return FolderLock(folder, fd)
