"""Adding a term to the VANS momentum equation: a body force that varies with height, checked against the
analytic channel flow it drives.

fesed's fluid solver takes extra UFL terms for its momentum equation (eq. 2b of the paper): each is a
Python function that receives the trial and test functions and the coefficients of the step
(``fesed.forms.terms.MomentumTermInputs``: u, v, u_n, eps_f, nu, rho, dt, t, x, dx, ...) and returns a UFL
form, a *source* s per unit mass tested with v. Here the source is a body force along the channel that
decreases linearly from the bed to the top,

    s = f(y) e_x,    f(y) = f0 (1 - y / H),

in a periodic channel with a no-slip bed (y = 0) and a free-slip top (y = H). The steady flow is then
unidirectional, u = (u(y), 0, 0), with nu u'' = -f(y), u(0) = 0, u'(H) = 0, so

    u(y) = f0 / nu (H y / 2 - y^2 / 2 + y^3 / (6 H)),

a cubic. The solver (Taylor-Hood Q2-Q1, BDF in time) is stepped to that steady state; the script compares
the computed profile at the velocity nodes with the formula, writes both to ``channel_body_force.csv`` in
the working directory and exits non-zero if they differ by more than the tolerance.

Run: ``python examples/channel_body_force.py`` (a 3D channel, a minute or so);
``FESED_EXAMPLES_QUICK=1 python examples/channel_body_force.py`` (2D, seconds).
"""
import os
import sys

from mpi4py import MPI

import numpy as np
import ufl

from fesed.fluid import ChannelConfig, FluidConfig
from fesed.fluid.mesh import build_channel
from fesed.fluid.solver import VANSSolver

QUICK = os.environ.get("FESED_EXAMPLES_QUICK") == "1"

# --- the channel: a viscous fluid (nu = 1e-3 m^2/s, glycerol-water) 2 cm deep, periodic along x (and z) ---
H, NU, F0 = 0.02, 1.0e-3, 0.05           # depth [m], kinematic viscosity [m^2/s], force at the bed [m/s^2]
cfg = ChannelConfig(length=0.02, height=H, depth=None if QUICK else 0.01,
                    nx=2, ny=8 if QUICK else 12, nz=2, grading=1.0,
                    cell="quadrilateral" if QUICK else "hexahedron",
                    forcing=None,         # no built-in forcing: the only driving is the term below
                    start="rest",
                    # dt = 2.5 viscous times H^2/nu: BDF is implicit, so large steps reach the steady state
                    fluid=FluidConfig(nu=NU, rho=1.0e3, dt=1.0))
domain = build_channel(cfg, MPI.COMM_WORLD)


# --- the user's term: a UFL form built from what the solver passes in --------------------------------
def height_varying_force(c):
    """+ f0 (1 - y/H) e_x per unit mass of fluid (multiply by c.eps_f for a force on the fluid phase only)."""
    y = c.x[1]                                   # height above the bed [m]
    f = F0 * (1.0 - y / H)
    e_x = ufl.as_vector([1.0] + [0.0] * (len(c.v) - 1))
    return f * ufl.inner(e_x, c.v) * c.dx


# --- the solver, with the term added to its momentum equation ----------------------------------------
solver = VANSSolver(domain, cfg.fluid, extra_terms=[height_varying_force])
solver.initialize(None)                          # at rest
for _ in range(25):                              # 25 s = 60 viscous times: steady to round-off
    solver.step()

# --- compare with the analytic profile -----------------------------------------------------------------
V = solver.V
n = V.dofmap.index_map.size_local
y = V.tabulate_dof_coordinates()[:n, 1]
u = solver.u.x.array[: n * solver.dim].reshape(-1, solver.dim)
exact = F0 / NU * (H * y / 2.0 - y**2 / 2.0 + y**3 / (6.0 * H))
scale = F0 * H**2 / (6.0 * NU)                   # u at the top [m/s]
error = solver.comm.allreduce(float(np.max(np.abs(u[:, 0] - exact))), op=MPI.MAX) / scale
cross = solver.comm.allreduce(float(np.max(np.abs(u[:, 1:]))), op=MPI.MAX) / scale

if solver.comm.rank == 0:
    order = np.argsort(y)
    np.savetxt("channel_body_force.csv", np.column_stack([y[order], u[order, 0], exact[order]]),
               delimiter=",", header="y [m],u_x computed [m/s],u_x analytic [m/s]", comments="")
    print(f"{'2D' if QUICK else '3D'} channel, {cfg.ny} Q2 layers: u_top = {scale:.4e} m/s, "
          f"max |u_x - analytic| / u_top = {error:.2e}, max |u_y, u_z| / u_top = {cross:.2e}")

# At the nodes the Galerkin solution of this 1D-like problem equals the cubic (the cubic's interpolation
# error vanishes at the three nodes of every Q2 layer), so what is left is the linear solvers' tolerance
# (ksp_rtol 1e-8): measured 8e-9 of u_top (2D, 8 layers). A wrong sign or a missing term is off by O(1).
TOLERANCE = 1e-6
if not (error < TOLERANCE and cross < 1e-8):
    sys.exit(f"channel_body_force: the profile differs from the analytic one by {error:.2e} of u_top "
             f"(tolerance {TOLERANCE:g}), cross-flow {cross:.2e}")
