"""Coupled runs built from plain configuration objects (no TOML): the DEM side as a :class:`BedConfig`, the
fluid as a ``ColumnConfig`` (1DV) or ``ChannelConfig`` (2D/3D), the coupling as a ``CouplingConfig``.

::

    sim = settling_grain(d=0.27e-3, drag="syamlal-obrien")     # one grain in still water (1DV)
    sim.run(until=0.06)
    sim.dem.v[0, 1]                                            # its settling velocity [m/s]

    sim = column_simulation(ColumnConfig(...), BedConfig(x=..., lo=..., hi=...), CouplingConfig(...), q=0.01)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fesed.closures import FluidForceConfig
from fesed.column import ColumnConfig, ColumnSolver
from fesed.coupling.config import CouplingConfig
from fesed.coupling.fluids import ChannelFluid, ColumnFluid
from fesed.coupling.loop import CoupledSimulation
from fesed.dem import DEM, ContactParams, PlaneWall, lattice_positions

G = (0.0, -9.81, 0.0)


@dataclass(frozen=True)
class BedConfig:
    """The grains and their DEM (SI units); y is vertical, the box [lo, hi] is the fluid's.

    x: centres (N, 3) [m]; radius [m] and density [kg/m^3]: scalars or (N,); v: initial velocities or None.
    periodic: per axis; walls: PlaneWalls (None: a bed plane at y = lo[1]); skin: Verlet skin (None: 0.4 r).
    """

    x: np.ndarray
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    radius: float | np.ndarray = 1.35e-4
    density: float | np.ndarray = 2650.0
    v: np.ndarray | None = None
    periodic: tuple[bool, bool, bool] = (True, False, True)
    contact: ContactParams = field(default_factory=lambda: ContactParams(kn=20.0, restitution=0.01,
                                                                         friction=0.4))
    dt: float = 2e-6
    skin: float | None = None
    walls: tuple | None = None
    gravity: tuple[float, float, float] = G

    def build(self) -> DEM:
        r = float(np.max(self.radius))
        walls = (PlaneWall(self.lo, (0.0, 1.0, 0.0)),) if self.walls is None else self.walls
        return DEM(self.x, self.radius, self.density, self.lo, self.hi, self.periodic, contact=self.contact,
                   dt=self.dt, skin=0.4 * r if self.skin is None else self.skin, walls=walls,
                   gravity=self.gravity, v=self.v)

    @property
    def area(self) -> float:
        """Horizontal area of the box (x z) [m^2]."""
        return float((self.hi[0] - self.lo[0]) * (self.hi[2] - self.lo[2]))


def column_simulation(column: ColumnConfig, bed: BedConfig, coupling: CouplingConfig = CouplingConfig(), *,
                      q: float = 0.0) -> CoupledSimulation:
    """A 1DV column of height column.H over the DEM box's horizontal area; q: superficial upward velocity."""
    if abs(bed.hi[1] - bed.lo[1] - column.H) > 1e-12 * column.H or bed.lo[1] != 0.0:
        raise ValueError(f"the DEM box spans y in [{bed.lo[1]}, {bed.hi[1]}], the column [0, {column.H}]")
    fluid = ColumnFluid(ColumnSolver(column), bed.area, q=q)
    return CoupledSimulation(fluid, bed.build(), coupling)


def channel_simulation(channel, bed: BedConfig, coupling: CouplingConfig = CouplingConfig()
                       ) -> CoupledSimulation:
    """A 2D/3D VANS channel (``fesed.fluid.ChannelConfig``) coupled to the bed; the DEM box must be the
    channel's (x, y; z too in 3D; in 2D its z extent is the spanwise depth)."""
    from fesed.fluid import VANSChannel

    channel_obj = VANSChannel(channel, eps_f=True, particle_flux=True, force=True)
    d = channel_obj.domain
    tol = 1e-9 * channel.height
    for a in range(channel.dim):
        if abs(d.lo[a] - bed.lo[a]) > tol or abs(d.hi[a] - bed.hi[a]) > tol:
            raise ValueError(f"DEM box [{bed.lo}, {bed.hi}] differs from the channel [{d.lo}, {d.hi}] along "
                             f"axis {a}")
    depth = None if channel.dim == 3 else bed.hi[2] - bed.lo[2]
    fluid = ChannelFluid(channel_obj.solver, body_force=channel_obj.body_force,
                         depth=depth)
    return CoupledSimulation(fluid, bed.build(), coupling)


def settling_grain(d: float = 0.27e-3, rho_s: float = 2650.0, *, drag: str = "syamlal-obrien",
                   H: float = 0.02, y0: float | None = None, width: float = 0.01, n_cells: int = 40,
                   fluid_dt: float = 2e-4, dem_dt: float = 2e-6, nu: float = 1e-6, rho_f: float = 1000.0,
                   lift: bool = False) -> CoupledSimulation:
    """One grain released from rest at y0 (default 3/4 H) in still water: a laminar 1DV column of height H
    over a width x width area (wide: the grain's own eps_s stays ~1e-4), no walls but the bed."""
    column = ColumnConfig(H=H, n_cells=n_cells, grading=0.0, nu=nu, rho=rho_f, period=None, dpdx=0.0,
                          dt=fluid_dt, closure="laminar")
    x = np.array([[0.5 * width, 0.75 * H if y0 is None else y0, 0.5 * width]])
    bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(width, H, width), radius=0.5 * d, density=rho_s, dt=dem_dt)
    forces = FluidForceConfig(drag=drag, lift=lift)
    return column_simulation(column, bed, CouplingConfig(forces=forces, threads=1))


def fluidized_bed(q: float, *, d: float = 0.27e-3, rho_s: float = 2650.0, layers: tuple[int, int, int] =
                  (5, 20, 5), spacing: float = 1.5, H: float | None = None, n_cells: int = 60,
                  drag: str = "syamlal-obrien", bandwidth: float | None = None, fluid_dt: float = 2e-4,
                  dem_dt: float = 2e-6, seed: int = 1) -> CoupledSimulation:
    """A liquid-fluidized bed: grains on a distributor (the plane y = 0, permeable to the fluid) in a
    column periodic in x and z, fluidized by the superficial upward velocity q [m/s]. The grains start
    on a jittered lattice ``layers`` (x, y, z) with ``spacing`` diameters between centres."""
    from fesed.coupling.averaging import AveragingParams

    s = spacing * d
    nx, ny, nz = layers
    H = 3.0 * ny * s if H is None else H
    x = lattice_positions(layers, spacing=s, origin=(0.5 * s, 0.5 * d + 0.1 * s, 0.5 * s), jitter=0.05 * s,
                          seed=seed)
    bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(nx * s, H, nz * s), radius=0.5 * d, density=rho_s,
                    contact=ContactParams(kn=20.0, restitution=0.1, friction=0.3), dt=dem_dt)
    column = ColumnConfig(H=H, n_cells=n_cells, grading=0.0, period=None, dpdx=0.0, dt=fluid_dt)
    avg = AveragingParams(bandwidth=3.0 * d if bandwidth is None else bandwidth)
    coupling = CouplingConfig(forces=FluidForceConfig(drag=drag, lift=False), averaging=avg, threads=1)
    return column_simulation(column, bed, coupling, q=q)


def periodic_suspension(eps_s: float, *, d: float = 0.27e-3, rho_s: float = 2650.0,
                        layers: tuple[int, int, int] = (4, 8, 4), drag: str = "syamlal-obrien",
                        bandwidth: float | None = None, fluid_dt: float = 2e-4,
                        seed: int = 3) -> CoupledSimulation:
    """A uniform suspension at solid fraction eps_s settling in a fully periodic box (no walls, zero net
    volume flux): grains on a jittered cubic lattice ``layers`` (x, y, z), spacing d (pi / (6 eps_s))^(1/3),
    in a laminar 1DV column of two cells per layer; averaging bandwidth 6 d unless given. The mean slip
    is then the hindered settling velocity of the drag law (tests/coupled/test_coupled_validation.py,
    benchmarks/hindered_settling.py)."""
    from fesed.coupling.averaging import AveragingParams

    s = d * (np.pi / 6 / eps_s) ** (1.0 / 3.0)
    nx, ny, nz = layers
    x = lattice_positions(layers, spacing=s, origin=(0.5 * s, 0.5 * s, 0.5 * s), jitter=0.02 * (s - d),
                          seed=seed)
    H = ny * s
    bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(nx * s, H, nz * s), radius=0.5 * d, density=rho_s,
                    periodic=(True, True, True), walls=())
    column = ColumnConfig(H=H, n_cells=2 * ny, grading=0.0, period=None, dpdx=0.0, dt=fluid_dt)
    avg = AveragingParams(bandwidth=6.0 * d if bandwidth is None else bandwidth)
    coupling = CouplingConfig(forces=FluidForceConfig(drag=drag, lift=False), averaging=avg, threads=1)
    return column_simulation(column, bed, coupling, q=0.0)
