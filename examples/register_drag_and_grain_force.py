# # Registering a drag law and a grain force
#
# fesed computes the fluid forces on the grains from two registries, both extendable from a driver
# script without touching a loop:
#
# - the drag-law registry (`fesed.closures.DRAG_LAWS`): a Numba function K = law(d, slip, eps_f, rho_f,
#   mu_f, c) returning the drag coefficient K [kg/s], the drag being K (U_f - U_s);
# - the grain-force registry (`fesed.closures.GRAIN_FORCES`): every other force, a function
#   fn(grains, c, out) that fills the (N, 3) force [N] on each grain from the per-grain arrays.
#
# Here we register Oseen's drag (Stokes' drag with the first inertial correction) and a constant
# downward force on every grain (e.g. a magnetised grain in a uniform field gradient), let one grain
# settle in still water in the coupled 1DV column, and check its terminal velocity against the analytic
# one, the root of
#
#     3 pi mu d w (1 + 3/16 Re) = (rho_s - rho_f) V_p g + F_m,     Re = rho_f d w / mu.
#
# Run: `python examples/register_drag_and_grain_force.py` (FESED_EXAMPLES_QUICK=1: a shorter run).

import math
import os

import numba
import numpy as np

from fesed.closures import (DragLaw, FluidForceConfig, GrainForce, register_drag_law, register_grain_force)
from fesed.column import ColumnConfig
from fesed.coupling.build import BedConfig, column_simulation
from fesed.coupling.config import CouplingConfig

QUICK = os.environ.get("FESED_EXAMPLES_QUICK") == "1"

# ## The drag law
#
# A drag law is a `numba.njit(inline="always")` function of scalars; `c` holds its constants (here the
# Oseen coefficient 3/16, so that a scene could tune it). It must give a finite K at zero slip.


@numba.njit(inline="always", cache=True)
def drag_oseen(d, slip, eps_f, rho_f, mu_f, c):
    re = rho_f * d * slip / mu_f
    return 3.0 * math.pi * mu_f * d * (1.0 + c[0] * re)


register_drag_law(DragLaw("oseen", drag_oseen, (("c_oseen", 3.0 / 16.0),), "Oseen (1910)"), replace=True)

# ## The grain force
#
# `fn(grains, c, out)` is called once per coupling step from Python; the per-grain work is NumPy (as
# here) or a Numba kernel it calls (as the built-in lift, pressure and buoyancy do). `grains["d"]`,
# `grains["U_s"]`, ... are the per-grain arrays (SI); `needs` names the inputs the force reads.


def magnetic_pull(grains, c, out):
    """A force (0, -c[0], 0) [N] on every grain."""
    out[:] = 0.0
    out[:, 1] = -c[0]


register_grain_force(GrainForce("magnetic-pull", magnetic_pull, (("F_m", 1.0e-8),)), replace=True)

# ## The coupled run
#
# One sand grain (d = 0.27 mm) released from rest in a 2 cm laminar water column, 1 cm wide (its own solid
# fraction stays ~1e-4). The configuration names both registered records; `grain_force_params` sets the
# grain force's constant. The lift is off (there is no shear).

d, rho_s, rho_f, mu = 0.27e-3, 2650.0, 1000.0, 1.0e-3
H, width, F_m = 0.02, 0.01, 5.0e-9
forces = FluidForceConfig(drag="oseen", lift=False, grain_forces=("magnetic-pull",),
                          grain_force_params={"magnetic-pull": {"F_m": F_m}})
column = ColumnConfig(H=H, n_cells=40, grading=0.0, nu=mu / rho_f, rho=rho_f, period=None, dpdx=0.0,
                      dt=2e-4, closure="laminar")
bed = BedConfig(x=np.array([[0.5 * width, 0.8 * H, 0.5 * width]]), lo=(0.0, 0.0, 0.0), hi=(width, H, width),
                radius=0.5 * d, density=rho_s, dt=2e-6)
sim = column_simulation(column, bed, CouplingConfig(forces=forces, threads=1))
print(sim.summary())

# The grain's response time is rho_s d^2 / (18 mu) ~ 11 ms: after 5-8 of them it settles at its
# terminal velocity to well below a per cent.
sim.run(until=0.05 if QUICK else 0.08)
w = -sim.dem.v[0, 1]

# ## The check
#
# The analytic terminal velocity: the positive root of a w^2 + b w - W = 0 with b = 3 pi mu d,
# a = b (3/16) rho_f d / mu and W the buoyant weight plus the pull.
V_p = math.pi * d**3 / 6.0
W = (rho_s - rho_f) * V_p * 9.81 + F_m
b = 3.0 * math.pi * mu * d
a = b * (3.0 / 16.0) * rho_f * d / mu
w_analytic = (-b + math.sqrt(b * b + 4.0 * a * W)) / (2.0 * a)
print(f"terminal velocity: coupled {w * 1e3:.4f} mm/s, analytic {w_analytic * 1e3:.4f} mm/s "
      f"({abs(w / w_analytic - 1) * 100:.3f} % apart); without the pull it would be "
      f"{(-b + math.sqrt(b * b + 4 * a * (W - F_m))) / (2 * a) * 1e3:.4f} mm/s")
# The grain's own eps_s (~1e-4) and the return flow it drives shift it by about that much.
assert abs(w / w_analytic - 1.0) < 1e-3, (w, w_analytic)  # measured 6e-5 (quick run)
assert np.allclose(sim.forces["magnetic-pull"], [0.0, -F_m, 0.0])
