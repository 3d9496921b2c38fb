"""XDMF output of the fluid fields for ParaView (u, p and, where present, eps_f and k_sgs).

XDMF stores fields at the mesh nodes, so each field is interpolated onto the first-order Lagrange space of
the mesh (P1 / Q1) before it is written; one file ``fluid.xdmf`` (+ ``fluid.h5``) holds all time steps.
The fields' units are in the folder's ``fields.json`` (``fesed.output.fields.FLUID_FIELDS``).
A restarted run (fesed.runs.checkpoint) appends to the file its checkpointed run wrote (``append=True``: the mesh
is already in it); :func:`written_times` reads the times a file holds, :func:`continued_fields` decides
where a restart writes.
"""

from __future__ import annotations

import re
from pathlib import Path

from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.output.fields import FLUID_FIELDS, describe


class XDMFOutput:
    """Write ``solver.fields()`` at chosen times; collective. Use as a context manager or call close()."""

    def __init__(self, path: str | Path, solver, *, append: bool = False):
        self.path = Path(path)
        if solver.comm.rank == 0:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        solver.comm.barrier()
        self.solver, self._append = solver, append
        msh = solver.domain.mesh
        self._file = compat.xdmf_file(solver.comm, str(self.path), "a" if append else "w")
        if not append:
            self._file.write_mesh(msh)
        self._out = {}
        for name, f in solver.fields().items():
            shape = "vector" if len(f.ufl_shape) == 1 else "scalar"
            self._out[name] = fem.Function(compat.lagrange_space(msh, 1, shape), name=name)
        if solver.comm.rank == 0:
            describe(self.path.parent, self.path.name, FLUID_FIELDS, self._out)

    def write(self, t: float | None = None) -> None:
        t = self.solver.t if t is None else t
        for name, f in self.solver.fields().items():
            out = self._out[name]
            out.interpolate(f)
            out.x.scatter_forward()
            self._file.write_function(out, t)

    def close(self) -> None:
        self._file.close()
        if self._append and self.solver.comm.rank == 0:  # DOLFINx drops the DOCTYPE when it appends
            text = self.path.read_text()
            head = '<?xml version="1.0"?>\n'
            if text.startswith(head) and _DOCTYPE not in text:
                self.path.write_text(head + _DOCTYPE + "\n" + text[len(head):])
        self.solver.comm.barrier()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


_DOCTYPE = '<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>'
_TIME = re.compile(r'<Time Value="([^"]+)"')


def written_times(path: str | Path) -> list[float] | None:
    """The output times of the first field series in the XDMF file ``path`` [s]; None where the file or
    its HDF5 part is missing or unreadable."""
    path = Path(path)
    try:
        text = path.read_text()
        if not path.with_suffix(".h5").is_file():
            return None
    except OSError:
        return None
    start = text.find('GridType="Collection"')
    if start < 0:
        return []
    end = text.find('GridType="Collection"', start + 1)
    return [float(v) for v in _TIME.findall(text[start: end if end > 0 else len(text)])]


class FieldSeries:
    """The fluid fields at a run's outputs in ``fluid.xdmf``, or, restarted (``saved``: the checkpointed
    series' :meth:`get_state`, ``restart_meta`` its checkpoint's meta), in the file
    :func:`continued_fields` chooses (``note`` says why when it is a new one); collective."""

    def __init__(self, out_dir: Path, solver, saved: dict | None = None, restart_meta: dict | None = None):
        name, append, self.times, self.note = "fluid", False, [], None
        if restart_meta is not None:
            saved = saved or {}
            name, append, self.times, self.note = continued_fields(
                out_dir, saved.get("fields_file"), saved.get("field_times"), restart_meta)
        self.files = [f"{name}.xdmf", f"{name}.h5"]
        self._out = XDMFOutput(Path(out_dir) / self.files[0], solver, append=append)

    def write(self, t: float) -> None:
        self._out.write(t)
        self.times.append(float(t))

    def get_state(self) -> dict:
        return {"fields_file": self.files[0], "field_times": list(self.times)}

    def close(self) -> None:
        self._out.close()


def continued_fields(out_dir: Path, fields_file: str | None, field_times, restart_meta: dict
                     ) -> tuple[str, bool, list[float], str | None]:
    """Where a restarted run writes its fields: (file stem, append, the outputs already in that file, a
    note or None). ``fields_file`` and ``field_times`` [s]: the checkpointed run's file and the outputs it
    had written to it at the checkpoint. The run appends to that file when it holds exactly those outputs;
    otherwise (missing, or with later outputs: a restart from an older checkpoint) it starts
    ``fluid.restart-<k>.xdmf``, which the note names. Reads files only: every rank may call it."""
    stem = (fields_file or "fluid.xdmf").rsplit(".", 1)[0]
    saved = [float(t) for t in field_times or []]
    held = written_times(Path(out_dir) / f"{stem}.xdmf")
    if held is None and not saved and not (Path(out_dir) / f"{stem}.xdmf").exists():
        return stem, False, [], None  # the checkpointed run wrote no fields: a new file
    if held is not None and len(held) == len(saved) and all(
            abs(a - b) <= 1e-12 * max(abs(a), abs(b)) for a, b in zip(held, saved)):
        return stem, bool(saved), saved, None
    k = len(restart_meta.get("restarts", [])) + 1
    new = f"fluid.restart-{k}"
    why = ("is missing" if held is None else f"holds {len(held)} outputs, the checkpoint at t = "
           f"{restart_meta['time']:.6g} s counts {len(saved)}"
           + (" (a restart from an older checkpoint)" if len(held) > len(saved) else ""))
    return new, False, [], (f"{stem}.xdmf {why}: the fields from t = {restart_meta['time']:.6g} s on are in "
                            f"{new}.xdmf")
