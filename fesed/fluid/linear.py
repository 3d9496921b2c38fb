"""One linear sub-problem of a fluid step: compiled forms, constrained matrix and vector, and its KSP.

Each sub-solve has its own PETSc options prefix ``fesed_<name>_`` (``fesed_momentum_``,
``fesed_pressure_``, ``fesed_correction_``, ``fesed_pressure_update_``, ``fesed_sgs_``, ``fesed_coupled_``).
Options come, in rising precedence, from :data:`DEFAULT_OPTIONS`, the caller's dict and the PETSc options
database as it stood when this module was imported (the command line, e.g.
``-fesed_pressure_ksp_monitor``). They are pushed to the database for the set-up and for every solve
and taken out again afterwards, so two solvers in one process never read each other's settings.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping
from typing import Any

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
from dolfinx import fem

from fesed import dolfinx_compat as compat

# ksp_max_it: these systems converge in tens of iterations (mass-dominated momentum, AMG pressure); a
# sub-solve that has not converged in 1000 is failing, and PETSc's default of 10000 took minutes per
# failure on the 3D channel before the run could stop and report it.
DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "momentum": {"ksp_type": "gmres", "pc_type": "bjacobi", "sub_pc_type": "ilu", "ksp_rtol": 1e-8,
                 "ksp_max_it": 1000},
    "pressure": {"ksp_type": "cg", "pc_type": "hypre", "pc_hypre_type": "boomeramg", "ksp_rtol": 1e-8,
                 "ksp_max_it": 1000},
    "correction": {"ksp_type": "cg", "pc_type": "jacobi", "ksp_rtol": 1e-8, "ksp_max_it": 1000},
    "pressure_update": {"ksp_type": "cg", "pc_type": "jacobi", "ksp_rtol": 1e-8, "ksp_max_it": 1000},
    "sgs": {"ksp_type": "gmres", "pc_type": "bjacobi", "sub_pc_type": "ilu", "ksp_rtol": 1e-8,
            "ksp_max_it": 1000},
    "coupled": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"},
}

# Options given on the command line (or set before import) for fesed's prefixes win over everything.
_USER_OPTIONS = {k: v for k, v in PETSc.Options().getAll().items() if k.startswith("fesed_")}


class FluidSolveError(RuntimeError):
    """A fluid sub-solve failed: the KSP diverged, PETSc raised, or the solution holds NaN/Inf."""

    def __init__(self, subsolve: str, step: int, t: float, what: str):
        self.subsolve, self.step, self.t = subsolve, step, t
        super().__init__(f"fluid sub-solve '{subsolve}' failed at step {step} (t = {t:.6g} s): {what}")


_REASONS = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if isinstance(v, int)}


def merged_options(name: str, options: Mapping[str, Any] | None) -> dict[str, Any]:
    """Defaults < caller's options < command-line options, for sub-solve ``name`` (keys without prefix)."""
    opts = dict(DEFAULT_OPTIONS.get(name, {}))
    opts.update(options or {})
    prefix = f"fesed_{name}_"
    opts.update({k[len(prefix):]: v for k, v in _USER_OPTIONS.items() if k.startswith(prefix)})
    return opts


class LinearSubSolve:
    """a(x, v) = L(v) under a periodic constraint and Dirichlet conditions; collective throughout.

    Attributes
    ----------
    name: sub-solve name (PETSc prefix ``fesed_<name>_``).
    A, b: the constrained PETSc matrix and right-hand side.
    ksp: the Krylov solver; its preconditioner is rebuilt only when A is reassembled.
    iterations: KSP iterations of the last solve.
    """

    def __init__(self, name: str, a, L, mpc, bcs=(), *, options: Mapping[str, Any] | None = None,
                 nullspace: bool = False, comm: MPI.Comm = MPI.COMM_WORLD):
        self.name = name
        self.mpc = mpc
        self.bcs = list(bcs)
        self.a = fem.form(a)
        self.L = fem.form(L)
        self.A = compat.mpc_create_matrix(self.a, mpc)
        self.b = compat.mpc_create_vector(mpc)
        self.prefix = f"fesed_{name}_"
        self.options = merged_options(name, options)
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setOptionsPrefix(self.prefix)
        with self._options():
            self.ksp.setFromOptions()
        self.ksp.setOperators(self.A)
        if self.ksp.getType() != PETSc.KSP.Type.PREONLY:
            self.ksp.setInitialGuessNonzero(True)
        self._nullspace = self._constant_nullspace() if nullspace else None
        self.iterations = 0
        self.assembled = False

    @contextlib.contextmanager
    def _options(self):
        """This sub-solve's options in the PETSc database for the duration of the block."""
        db = PETSc.Options()
        for k, v in self.options.items():
            db[self.prefix + k] = v
        try:
            yield
        finally:
            for k in self.options:
                key = self.prefix + k
                if key in _USER_OPTIONS:
                    db[key] = _USER_OPTIONS[key]
                else:
                    db.delValue(key)

    def _constant_nullspace(self) -> PETSc.NullSpace:
        """The constant vector of the reduced (master) space: 1 on owned non-slave dofs, 0 on slaves."""
        vec = self.A.createVecRight()
        n_owned = vec.getLocalSize()
        mask = compat.mpc_is_slave(self.mpc)[:n_owned]
        arr = np.ones(n_owned)
        arr[mask] = 0.0
        vec.array[:] = arr
        vec.normalize()
        return PETSc.NullSpace().create(vectors=[vec], comm=self.A.getComm())

    def assemble_matrix(self) -> None:
        """(Re)assemble A from the current coefficients; the preconditioner is rebuilt on the next solve."""
        self.A.zeroEntries()
        compat.mpc_assemble_matrix(self.A, self.a, self.mpc, self.bcs)
        if self._nullspace is not None:
            self.A.setNullSpace(self._nullspace)
        self.ksp.setOperators(self.A)
        self.assembled = True

    def solve(self, x: fem.Function, *, step: int, t: float) -> fem.Function:
        """Solve into x (its values are the initial guess); raises FluidSolveError on any failure."""
        if not self.assembled:
            self.assemble_matrix()
        b = compat.mpc_assemble_rhs(self.b, self.L, self.a, self.mpc, self.bcs)
        if self._nullspace is not None:
            self._nullspace.remove(b)
        try:
            with self._options():
                self.ksp.solve(b, compat.petsc_vector(x))
        except PETSc.Error as e:
            raise FluidSolveError(self.name, step, t, f"PETSc error {e}") from e
        reason = self.ksp.getConvergedReason()
        self.iterations = self.ksp.getIterationNumber()
        if reason < 0:
            raise FluidSolveError(self.name, step, t, f"KSP diverged ({_REASONS.get(reason, '?')}, reason "
                                  f"{reason}) after {self.iterations} iterations")
        compat.mpc_backsubstitution(self.mpc, x)
        norm = compat.petsc_vector(x).norm()
        if not math.isfinite(norm):
            raise FluidSolveError(self.name, step, t, "the solution holds NaN or Inf")
        return x

    def destroy(self) -> None:
        self.ksp.destroy()
        self.A.destroy()
        self.b.destroy()
