"""The 1DV mode: a horizontally homogeneous column (u_x(y, t), k, omega) instead of a 3D fluid.

    from fesed.column import ColumnConfig, ColumnSolver
    solver = ColumnSolver(ColumnConfig(closure="k-omega"))
    solver.advance(5.0)
    y, ux = solver.profiles()

Forms live in ``fesed.forms.column`` and ``fesed.forms.turbulence``; this package holds the mesh, the
configuration, the closure registry (``fesed.column.closures.register_closure``; the built-ins in
``fesed.column.builtin_closures``), the PETSc sub-solves and the time loop. User momentum terms:
``ColumnSolver(config, extra_terms=[...])`` (``fesed.forms.terms``).
"""
from fesed.column.config import CLOSURES, ColumnConfig

# The DOLFINx-backed parts load on first use of their names, so that importing the configuration (as the
# scene layer does for every scene, DEM-only ones included) never imports DOLFINx.
_LAZY = {
    "graded_interval": "fesed.column.mesh",
    "stretch": "fesed.column.mesh",
    "free_stream": "fesed.column.reference",
    "read_mkm_channel": "fesed.column.reference",
    "reichardt_u_plus": "fesed.column.reference",
    "stokes_layer": "fesed.column.reference",
    "ColumnSolver": "fesed.column.solver",
    "ColumnSolverError": "fesed.column.solver",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'fesed.column' has no attribute {name!r}")


__all__ = ["CLOSURES", "ColumnConfig", "ColumnSolver", "ColumnSolverError", "free_stream", "graded_interval",
           "read_mkm_channel", "reichardt_u_plus", "stokes_layer", "stretch"]
