"""Particle snapshots for ParaView: one .vtu per output time (meshio, vertex cells) and a .pvd series.

Each snapshot carries point data in SI units: ``radius`` (m), ``velocity`` (m/s), ``omega`` (rad/s),
``force`` (N), ``contacts`` (pair contacts with positive overlap), ``id`` and ``frozen`` (0/1), and any
extra fields of :data:`fesed.output.fields.PARTICLE_FIELDS` (the fluid forces of a coupled run); the
folder's ``fields.json`` records their units (``fesed.output.fields``).
Snapshots are written to a temporary name and renamed, and the .pvd is rewritten the same way after
every snapshot, so an interrupted run always leaves a valid, readable series.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from fesed.output.fields import PARTICLE_FIELDS, describe


def write_pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    """Write, atomically, a ParaView collection of ``(time in s, file name relative to the .pvd)`` entries."""
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
        "  <Collection>",
    ]
    lines += [
        f'    <DataSet timestep="{t!r}" group="" part="0" file={quoteattr(name)}/>' for t, name in entries
    ]
    lines += ["  </Collection>", "</VTKFile>", ""]
    _write_via_tmp(path, lambda tmp: tmp.write_text("\n".join(lines)))


def _write_via_tmp(path: Path, write) -> None:
    """``write(tmp)`` then rename ``tmp`` to ``path``; on an error ``tmp`` is removed and the error raised."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise


class ParticleSeries:
    """A time series of particle snapshots ``<basename>_NNNNNN.vtu`` plus ``<basename>.pvd`` in ``folder``."""

    def __init__(self, folder: str | Path, basename: str = "particles"):
        self.folder = Path(folder)
        self.basename = basename
        self.entries: list[tuple[float, str]] = []  # (time in s, file name) of every finished snapshot
        self.described: tuple[str, ...] = ()         # the point-data names in fields.json

    @property
    def pvd_path(self) -> Path:
        return self.folder / f"{self.basename}.pvd"

    def write(
        self, time: float, x: np.ndarray, *, radius, velocity, omega, force, contacts, ids, frozen, extra=None
    ) -> Path:
        """Write the snapshot at simulated ``time`` (s) of particles at ``x`` (N, 3) m, then the .pvd.

        ``extra``: more point data, name -> (N,) or (N, 3) array in SI units (e.g. fluid force components),
        each name one of :data:`fesed.output.fields.PARTICLE_FIELDS` (KeyError otherwise, before writing).
        """
        import meshio  # here, not at the top: fluid-only runs import this module and never write particles

        name = f"{self.basename}_{len(self.entries):06d}.vtu"
        n = len(x)
        point_data = {
            "radius": np.asarray(radius, dtype=np.float64),
            "velocity": np.asarray(velocity, dtype=np.float64),
            "omega": np.asarray(omega, dtype=np.float64),
            "force": np.asarray(force, dtype=np.float64),
            "contacts": np.asarray(contacts, dtype=np.int32),
            "id": np.asarray(ids, dtype=np.int64),
            "frozen": np.asarray(frozen, dtype=np.uint8),  # VTK has no boolean arrays
            **{k: np.ascontiguousarray(v, dtype=np.float64) for k, v in (extra or {}).items()},
        }
        if tuple(point_data) != self.described:
            describe(self.folder, f"{self.basename}_*.vtu", PARTICLE_FIELDS, point_data)
            self.described = tuple(point_data)
        mesh = meshio.Mesh(
            np.ascontiguousarray(x, dtype=np.float64),
            [("vertex", np.arange(n, dtype=np.int64).reshape(n, 1))],
            point_data=point_data,
        )
        path = self.folder / name
        _write_via_tmp(path, lambda tmp: meshio.write(tmp, mesh, file_format="vtu"))
        # counted once the .pvd names it: a snapshot that failed is written again under the same name
        write_pvd(self.pvd_path, [*self.entries, (float(time), name)])
        self.entries.append((float(time), name))
        return path

    def record(self, time: float) -> None:
        """Count the snapshot at ``time`` (s) that another MPI rank wrote, so that every rank's ``entries``
        name the same files."""
        self.entries.append((float(time), f"{self.basename}_{len(self.entries):06d}.vtu"))
