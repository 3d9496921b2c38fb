# # A coupled run with a callback and hooks
#
# `CoupledSimulation.run(..., callback=f)` calls f(sim) after every coupling step; `sim.add_hook(when, f)`
# hooks f(sim) into the step itself: "after_fluid" (the fluid has stepped, the grains not yet) and
# "before_dem" (the grain forces of the step are known, the DEM sub-steps not yet run).
#
# A cloud of 64 sand grains settles through still water in the coupled 1DV column. We record, per step,
# the grains' mean velocity (callback), the impulse the DEM is about to give them (before_dem hook) and
# the fluid's momentum source (after_fluid hook), and check two conservation properties:
#
# 1. the grains' momentum balance: M (<v>^(k+1) - <v>^k) = dt_f (sum of the step's fluid forces + M g),
#    exactly (contacts cancel in pairs, the fluid force is frozen over the n DEM sub-steps);
# 2. the momentum exchange: the fluid receives in step k+1 exactly minus the forces it owes the grains of
#    step k (those in `sim.feedback`): the deposited force density integrates to sum f_feedback, to
#    round-off (eq. 10-11; the fluid's source F_fp is minus that density).
#
# and, as physics, that the cloud accelerates to a mean settling velocity of the order of the single
# grain's terminal velocity (`fesed.closures.settling_velocity`).
#
# Run: `python examples/coupled_callback.py` (FESED_EXAMPLES_QUICK=1: a shorter run).

import os

import numpy as np

from fesed.closures import FluidForceConfig, settling_velocity
from fesed.column import ColumnConfig
from fesed.coupling.build import BedConfig, column_simulation
from fesed.coupling.config import CouplingConfig
from fesed.dem import lattice_positions

QUICK = os.environ.get("FESED_EXAMPLES_QUICK") == "1"

# ## The set-up
#
# Grains of d = 0.27 mm, 1 mm apart (eps_s ~ 1 % in the cloud), 1 cm above the bed of a 2 cm column; a
# laminar column of 40 cells; Syamlal-O'Brien drag, pressure-gradient force and buoyancy (model A: the
# fluid holds -eps_f grad p, so only the drag is fed back).
d, rho_s = 0.27e-3, 2650.0
H, width = 0.02, 4.0e-3
x = lattice_positions((4, 4, 4), spacing=1.0e-3, origin=(0.5e-3, 0.01, 0.5e-3), jitter=5e-5, seed=3)
bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(width, H, width), radius=0.5 * d, density=rho_s)
column = ColumnConfig(H=H, n_cells=40, grading=0.0, period=None, dpdx=0.0, dt=2e-4, closure="laminar")
sim = column_simulation(column, bed, CouplingConfig(forces=FluidForceConfig(lift=False), threads=1))
M = float(sim.dem.mass.sum())

# ## What we record
mean_velocity = [sim.dem.v.mean(axis=0)]   # <v> [m/s] at the end of every step (and at the start)
impulse = []                               # dt_f (sum of the fluid forces + M g) [kg m/s], per step
exchange = []                              # (fluid source, grains' feedback of the previous step) [N]
owed = [np.zeros(3)]                       # sum of the feedback forces of the last step [N]


def record_source(s):
    """after_fluid: A int (force density) dy [N], minus the force the fluid has just received."""
    exchange.append((s.averager.integral(s.fields.force), owed[-1]))


def record_impulse(s):
    """before_dem: what the DEM sub-steps are about to give the grains."""
    impulse.append(s.fluid.dt * (s.grain_force().sum(axis=0) + M * np.asarray(s.dem.gravity)))
    owed.append(s.feedback_force().sum(axis=0))


def record_mean_velocity(s):
    """The callback: after each step."""
    mean_velocity.append(s.dem.v.mean(axis=0))


sim.add_hook("after_fluid", record_source)
sim.add_hook("before_dem", record_impulse)
steps = sim.run(until=0.02 if QUICK else 0.06, callback=record_mean_velocity)

# ## The checks
v = np.array(mean_velocity)
dp = M * np.diff(v, axis=0)
J = np.array(impulse)
print(f"{steps} steps; mean settling velocity {-v[-1, 1] * 1e3:.3f} mm/s")
print(f"grains' momentum balance: max |M d<v> - J| = {np.abs(dp - J).max():.2e} of |J| ~ {np.abs(J).max():.2e}")
assert np.abs(dp - J).max() <= 1e-9 * np.abs(J).max()

source, debt = (np.array(a) for a in zip(*exchange))
print(f"momentum exchange: max |A int (force density) dy - sum f_feedback| = {np.abs(source - debt).max():.2e} N "
      f"of {np.abs(debt).max():.2e} N")
assert np.abs(source - debt).max() <= 1e-12 * np.abs(debt).max()

w_t = settling_velocity("syamlal-obrien", d, rho_s, rho_f=1000.0, mu_f=1e-3)
print(f"single-grain terminal velocity {w_t * 1e3:.3f} mm/s")
# the cloud falls faster than it started and (dilute, hindered only slightly) at the order of w_t
assert 0.3 * w_t < -v[-1, 1] < 1.5 * w_t
