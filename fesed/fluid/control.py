"""Free-stream control of the wave-driven channel (``ChannelConfig.forcing_control = "free-stream"``).

Eq. 13 alone drives the channel open loop: the bed's friction, larger under the onshore crest than under
the offshore trough, lets a period-mean offshore current grow; a start that is not the periodic state
(rest) keeps a mean current of its own. The O'Donoghue & Wright U-tube fixes the free stream with its
piston. This body force is eq. 13 plus a uniform correction f_c chosen before every step so that the
plane-averaged velocity of the free-slip top, U_top, lands on eq. 12 at the end of the step.

At the top, where there is no shear, the BDF step of the deviation d = U_top - u_inf reads
(c0 d^{n+1} + c1 d^n + c2 d^{n-1}) / dt = f_c^{n+1} + r^{n+1}, r the rest (stress divergence, the
O(dt^2) gap between eq. 13 and the BDF derivative of eq. 12). r is estimated from the last step, and
f_c^{n+1} = (c1 d^n + c2 d^{n-1}) / dt - r^n makes d^{n+1} = r^n - r^{n+1} (times dt / c0): a deadbeat
control with a one-step disturbance estimate, one solve per step (the 1DV column's control re-solves
instead, fesed.column).
"""
from __future__ import annotations

import ufl
from dolfinx import fem
from mpi4py import MPI

from fesed.fluid.config import OscillatoryForcing
from fesed.forms.time import bdf_coefficients


class FreeStreamControl:
    """Body force f_x(t) = du_inf/dt (eq. 13) + f_c [m/s^2], f_c set before each step (module docstring).

    A VANSSolver built with it calls ``bind`` once, ``reset`` at ``initialize``, ``before_step`` once the
    step's BDF weights are set and ``after_step`` at its end; ``get_state`` / ``set_state`` go with the
    solver's checkpoint.
    """

    def __init__(self, forcing: OscillatoryForcing):
        if not isinstance(forcing, OscillatoryForcing):
            raise ValueError(f"FreeStreamControl: forcing = {forcing!r}: the free-stream control needs the "
                             "wave (OscillatoryForcing)")
        self.forcing = forcing
        self.correction = 0.0   # f_c of the current step [m/s^2]
        self._d = None           # deviations [d^n, d^{n-1}] at the start of the step [m/s]
        self._rest = 0.0         # r of the last step [m/s^2]
        self._coeffs = bdf_coefficients(1)

    def __call__(self, t: float) -> float:
        return self.forcing.f_x(t) + self.correction

    def bind(self, solver) -> None:
        """Compile the plane averages of u_x over the top for the solver's three velocity levels."""
        d = solver.domain
        ds = ufl.Measure("ds", domain=d.mesh, subdomain_data=d.facet_tags)(d.markers["top"])
        self._comm = solver.comm
        self._area = self._comm.allreduce(fem.assemble_scalar(fem.form(1.0 * ds)), op=MPI.SUM)
        self._forms = {name: fem.form(getattr(solver, name)[0] * ds) for name in ("u", "u_n", "u_nm1")}

    def top_velocity(self, level: str = "u") -> float:
        """Plane average of u_x over the top [m/s] of the solver level "u", "u_n" or "u_nm1" (collective)."""
        return self._comm.allreduce(fem.assemble_scalar(self._forms[level]), op=MPI.SUM) / self._area

    def deviation(self, level: str, t: float) -> float:
        """U_top - u_inf(t) [m/s] of a level at its time t [s]."""
        return self.top_velocity(level) - self.forcing.u_inf(t)

    def reset(self) -> None:
        self.correction, self._d, self._rest = 0.0, None, 0.0

    def before_step(self, solver, coeffs) -> None:
        """Set f_c for the step t -> t + dt with BDF weights coeffs = (c0, c1, c2)."""
        dt = float(solver.config.dt)
        if self._d is None:
            self._d = [self.deviation("u_n", solver.t), self.deviation("u_nm1", solver.t - dt)]
        _c0, c1, c2 = coeffs
        self._coeffs = tuple(float(c) for c in coeffs)
        self.correction = (c1 * self._d[0] + c2 * self._d[1]) / dt - self._rest

    def after_step(self, solver) -> None:
        """Estimate the rest r of the step just taken; shift the deviations."""
        dt = float(solver.config.dt)
        d_new = self.deviation("u", solver.t)
        c0, c1, c2 = self._coeffs
        self._rest = (c0 * d_new + c1 * self._d[0] + c2 * self._d[1]) / dt - self.correction
        self._d = [d_new, self._d[0]]

    def get_state(self) -> dict:
        return {"correction": self.correction, "deviations": None if self._d is None else list(self._d),
                "rest": self._rest, "coeffs": list(self._coeffs)}

    def set_state(self, state: dict) -> None:
        self.correction, self._rest = float(state["correction"]), float(state["rest"])
        self._d = None if state["deviations"] is None else [float(v) for v in state["deviations"]]
        self._coeffs = tuple(float(c) for c in state["coeffs"])
