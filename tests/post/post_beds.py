"""A small bed of medium sand settled by fesed's DEM, for the post-processing tests."""
from __future__ import annotations

import numpy as np

D = 2.7e-4        # grain diameter [m] (medium sand of the paper)
RHO_S = 2650.0    # grain density [kg/m^3]


def settle_bed(nxh=8, nzh=10, layers=7, steps=40000, seed=7, friction=0.4):
    """A bed settled by fesed's DEM: one frozen triangular layer (nxh x nzh grains of diameter d, spacing
    1.02 d so frozen neighbours do not touch) under `layers` lattice layers of mobile grains (diameters
    0.9-1.1 d, jittered) dropped by buoyancy-reduced gravity; periodic in x and z, wall at y = 0.
    Medium sand of the paper (kn = 20 N/m, e = 0.01, dt = 2e-6 s); friction mu [-]."""
    from fesed.dem import DEM, ContactParams, PlaneWall, hexagonal_layer, lattice_positions

    s = 1.02 * D
    lx, lz = nxh * s, nzh * s * np.sqrt(3.0) / 2.0
    base = hexagonal_layer(nxh, nzh, s, 0.5 * D, origin=(0.25 * s, 0.25 * s))
    nx, nz = int(lx / (1.1 * D)), int(lz / (1.1 * D))
    mobile = lattice_positions((nx, layers, nz), 1.0, jitter=0.03, seed=seed)
    mobile = (mobile + 0.5) * np.array([lx / nx, 1.1 * D, lz / nz]) + np.array([0.0, 0.9 * D, 0.0])
    x = np.concatenate([base, mobile])
    rng = np.random.default_rng(seed)
    radius = np.concatenate([np.full(len(base), D / 2), rng.uniform(0.45 * D, 0.55 * D, len(mobile))])
    dem = DEM(x, radius=radius, density=RHO_S, lo=(0.0, 0.0, 0.0), hi=(lx, (layers + 4) * 1.1 * D, lz),
              periodic=(True, False, True),
              contact=ContactParams(kn=20.0, restitution=0.01, friction=friction),
              dt=2e-6, skin=0.2 * D, walls=[PlaneWall(point=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))],
              gravity=(0.0, -9.81 * (1.0 - 1000.0 / RHO_S), 0.0), frozen=np.arange(len(x)) < len(base))
    dem.run(steps)
    return dem
