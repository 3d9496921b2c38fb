"""XDMF output of the fluid fields for ParaView (u, p and, where present, eps_f and k_sgs).

XDMF stores fields at the mesh nodes, so each field is interpolated onto the first-order Lagrange space of
the mesh (P1 / Q1) before it is written; one file ``fluid.xdmf`` (+ ``fluid.h5``) holds all time steps.
"""

from __future__ import annotations

from pathlib import Path

from dolfinx import fem

from fesed import dolfinx_compat as compat


class XDMFOutput:
    """Write ``solver.fields()`` at chosen times; collective. Use as a context manager or call close()."""

    def __init__(self, path: str | Path, solver):
        self.path = Path(path)
        if solver.comm.rank == 0:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        solver.comm.barrier()
        self.solver = solver
        msh = solver.domain.mesh
        self._file = compat.xdmf_file(solver.comm, str(self.path), "w")
        self._file.write_mesh(msh)
        self._out = {}
        for name, f in solver.fields().items():
            shape = "vector" if len(f.ufl_shape) == 1 else "scalar"
            self._out[name] = fem.Function(compat.lagrange_space(msh, 1, shape), name=name)

    def write(self, t: float | None = None) -> None:
        t = self.solver.t if t is None else t
        for name, f in self.solver.fields().items():
            out = self._out[name]
            out.interpolate(f)
            out.x.scatter_forward()
            self._file.write_function(out, t)

    def close(self) -> None:
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
