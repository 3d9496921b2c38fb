"""The Newton sub-solve of the 1DV column (PETSc SNES under its own options prefix).

The column solves a residual form F(w; v) = 0 with Dirichlet conditions, from forms compiled once. A
residual linear in w (the laminar closure) is one correction w <- w - J^{-1} F(w) by
``fesed.fluid.linear.LinearSubSolve.for_residual`` (default KSP preonly + LU, refactorised only when its
``assembled`` flag was cleared); a nonlinear one is a ``NewtonSubSolve``:

PETSc SNES (default newtonls with the secant "l2" line search, LU; should a solve fail, it is retried once
from the same initial guess with the backtracking "bt" search) with its own convergence test: converged
when the residual norm fell below snes_rtol times its initial value (or below snes_atol), or when the
Newton update is small in every field f, max |dw_f| <= field_rtol max(max |w_f|, floor_f) (the fields of a
mixed unknown have unrelated scales, so one global norm would hide one of them). snes_stol is left tiny so
that the line search never stops on it; snes_max_it bounds the iterations.

Options (fesed.fluid.linear's convention for every sub-solve): :data:`SNES_DEFAULTS` < ``overrides`` (full
option names without the dash, those of this prefix) < PETSc's options database when the solver is built
(PETSC_OPTIONS, the command line); pushed into the database for setFromOptions and taken out again, so
solvers never leak options into each other.
"""
from __future__ import annotations

import math
import time

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np

from fesed.fluid.linear import ResidualSystem, SubSolveError, options_in_database, resolve_options

SNES_DEFAULTS = {"snes_type": "newtonls", "snes_linesearch_type": "l2", "snes_max_it": 50,
                 "snes_stol": 1e-14, "snes_atol": 0.0, "snes_rtol": 1e-9,
                 "ksp_type": "preonly", "pc_type": "lu"}


def prefixed_options(prefix: str, overrides) -> dict:
    """The entries of ``overrides`` (full option names) under ``prefix``, keys without it."""
    return {k[len(prefix):]: v for k, v in dict(overrides or {}).items() if k.startswith(prefix)}


class NewtonSubSolve(ResidualSystem):
    """SNES on F(w) = 0 with a per-field step convergence test (see the module docstring).

    fields: sequence of (name, local dof indices into w, floor) for the convergence test and messages.
    """

    def __init__(self, F, J, w, bcs, prefix: str, comm: MPI.Comm, fields, overrides=None,
                 field_rtol: float = 1e-7, fallback_linesearch: str | None = "bt"):
        super().__init__(F, J, w, bcs)
        self.prefix, self.fallback_linesearch = prefix, fallback_linesearch
        self.retries = 0
        self.options = resolve_options(prefix, SNES_DEFAULTS, prefixed_options(prefix, overrides))
        self.linesearch = str(self.options["snes_linesearch_type"])
        self.comm = comm
        self.fields = [(name, np.asarray(idx, dtype=np.int32), float(floor)) for name, idx, floor in fields]
        self.x = w.vector.duplicate()
        self.snes = PETSc.SNES().create(comm)
        self.snes.setFunction(self._residual, self.b)
        self.snes.setJacobian(self._jacobian, self.A)
        self.snes.setOptionsPrefix(prefix)
        with options_in_database(prefix, self.options):
            self.snes.setFromOptions()
        self.rtol, self.atol, _stol, self.max_it = self.snes.getTolerances()
        self.field_rtol = field_rtol
        self._fnorm0 = 0.0
        self.snes.setConvergenceTest(self._converged)
        self.iterations = 0
        self.last_update = {}

    def _residual(self, snes, x, b):
        x.copy(self.w.vector)
        self.w.x.scatter_forward()
        self.assemble_residual(x, b)

    def _jacobian(self, snes, x, A, P):
        self.assemble_jacobian(A)

    def _field_max(self, arr, idx) -> float:
        local = float(np.max(np.abs(arr[idx]))) if idx.size else 0.0
        return self.comm.allreduce(local, op=MPI.MAX)

    def _converged(self, snes, it, norms):
        _xnorm, _ynorm, fnorm = norms
        R = PETSc.SNES.ConvergedReason
        if not math.isfinite(fnorm):
            return R.DIVERGED_FNORM_NAN
        if it == 0:
            self._fnorm0 = fnorm
            return R.CONVERGED_FNORM_ABS if fnorm <= self.atol else R.ITERATING
        if fnorm <= self.atol:
            return R.CONVERGED_FNORM_ABS
        if fnorm <= self.rtol * self._fnorm0:
            return R.CONVERGED_FNORM_RELATIVE
        nown = self.x.getLocalSize()
        dx = snes.getSolutionUpdate().getArray(readonly=True)
        x = snes.getSolution().getArray(readonly=True)
        ok = True
        for name, idx, floor in self.fields:
            own = idx[idx < nown]
            rel = self._field_max(dx, own) / max(self._field_max(x, own), floor)
            self.last_update[name] = rel
            ok = ok and rel <= self.field_rtol
        if ok:
            return R.CONVERGED_SNORM_RELATIVE
        if it >= self.max_it:
            return R.DIVERGED_MAX_IT
        return R.ITERATING

    def solve(self, x=None, *, step: int = 0, t: float = 0.0) -> int:
        """Newton from the current w; returns the iteration count. Raises SubSolveError naming a field.
        (x, step and t: as LinearSubSolve.solve's, unused: the unknown is w.)"""
        t0 = time.perf_counter()
        self.w.vector.copy(self.x)
        x0 = self.x.copy()
        reason, its = self._run()
        if reason < 0 and self.fallback_linesearch:
            self.retries += 1
            x0.copy(self.x)
            self._set_linesearch(self.fallback_linesearch)
            try:
                reason, its2 = self._run()
            finally:
                self._set_linesearch(self.linesearch)
            its += its2
        x0.destroy()
        self.x.copy(self.w.vector)
        self.w.x.scatter_forward()
        self.iterations += its
        self.seconds += time.perf_counter() - t0
        if reason < 0:
            raise SubSolveError(f"SNES diverged (reason {reason}) after {its} iterations; last relative "
                                f"updates {self._fmt_updates()}", self._worst_field())
        return its

    def _run(self):
        self.last_update = {}
        self.snes.solve(None, self.x)
        return self.snes.getConvergedReason(), self.snes.getIterationNumber()

    def _set_linesearch(self, kind: str) -> None:
        """Switch the line search type (through the options database, which is left as it was)."""
        with options_in_database(self.prefix, dict(self.options, snes_linesearch_type=kind)):
            self.snes.setFromOptions()
        self.snes.setConvergenceTest(self._converged)

    def _worst_field(self) -> str:
        arr = self.w.x.array
        for name, idx, _floor in self.fields:
            if not np.all(np.isfinite(arr[idx])):
                return name
        if self.last_update:
            return max(self.last_update, key=lambda n: self.last_update[n])
        return self.fields[0][0]

    def _fmt_updates(self) -> str:
        return ", ".join(f"{n}: {v:.2e}" for n, v in self.last_update.items()) or "none"
