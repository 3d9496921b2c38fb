"""The small coupled VANS channel of several tests (checkpoints, the CLI run, MPI): a 2D channel (x-y,
2 mm deep for the grains) 4 mm long and periodic in x, 54 grains settling from a lattice over a wall, lift
and the pressure-gradient force on (model B); the fluid at rest, no driving pressure gradient."""

CHANNEL_2D = """
name = "coupled-channel"
[run]
t_end = 0.004
output_every = 0.002
[domain]
lo = [0.0, 0.0, 0.0]
hi = [0.004, 0.008, 0.002]
periodic = [true, false, true]
[contact]
kn = 20.0
restitution = 0.01
friction = 0.4
[dem]
dt = 2.0e-6
[body]
gravity = [0.0, -9.81, 0.0]
[[walls]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
[particles.lattice]
counts = [6, 3, 3]
spacing = 6.0e-4
diameter = 2.7e-4
density = 2650.0
origin = [3.0e-4, 4.0e-3, 3.0e-4]
jitter = 2.0e-5
[fluid]
mode = "channel"
[fluid.forcing]
kind = "pressure-gradient"
dpdx = 0.0
[fluid.channel]
length = 0.004
height = 0.008
depth = 0.0
nx = 8
ny = 16
cell = "quadrilateral"
start = "rest"
dt = 2.0e-4
[coupling]
lift = true
"""


def channel_scene(*, output_every: float = 0.002, dpdx: float = 0.0, added_mass: bool = False) -> str:
    """CHANNEL_2D with another output interval [s], driving pressure gradient [Pa/m] or added mass."""
    text = CHANNEL_2D.replace("output_every = 0.002", f"output_every = {output_every!r}")
    text = text.replace("dpdx = 0.0", f"dpdx = {dpdx!r}")
    return text + ("added_mass = true\n" if added_mass else "")
