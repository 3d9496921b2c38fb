"""A user's plugin, as a researcher would write it: a momentum term and a grain force, registered by name
(loaded by ``fesed run --plugin tests/plugins/plugin_physics.py``)."""

import math

import ufl

from fesed.closures import GrainForce, register_grain_force
from fesed.fluid.momentum_terms import register_momentum_term

PUSH = 0.01  # body force along x [m/s^2]


def push_x(c):
    """+PUSH along x: scalar in the 1DV column (u is u_x), a vector in the channel."""
    if c.v.ufl_shape == ():
        return PUSH * c.v * c.dx
    f = ufl.as_vector([PUSH] + [0.0] * (c.v.ufl_shape[0] - 1))
    return ufl.inner(f, c.v) * c.dx


def hold_up(grains, c, out):
    """c[0] times the buoyant weight (rho_s - rho_f) V g, upward: c[0] = 1 holds a grain still."""
    volume = math.pi / 6.0 * grains["d"] ** 3
    out[:] = 0.0
    out[:, 1] = c[0] * (grains["rho_s"] - grains["rho_f"]) * volume * 9.81


register_momentum_term("push_x", push_x, replace=True)
register_grain_force(GrainForce("hold_up", hold_up, (("fraction", 1.0),), needs=("d",)), replace=True)
