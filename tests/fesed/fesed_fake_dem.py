"""A small stand-in for ``fesed.dem`` with the same API, for fast tests of the scene/run/output layer.

Brute-force pairs, linear spring-dashpot normal force (gamma_n from the restitution as in the engine),
no friction, velocity Verlet. Good for a handful of particles; its collisions are accurate enough to
test the restitution/contact-time probe. ``DEM.poison_at`` makes velocities NaN from that step on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np


@dataclass(frozen=True)
class ContactParams:
    kn: float
    restitution: float
    friction: float
    kt: float | None = None
    tangential_damping_ratio: float = 0.5
    wall_friction: float | None = None
    law: str = "linear"  # the real engine's contact-law fields (fesed.dem.params), unused here
    youngs_modulus: float | None = None
    poisson_ratio: float = 0.3
    impact_speed: float | None = None


@dataclass(frozen=True)
class PlaneWall:
    point: tuple
    normal: tuple


def lattice_positions(counts, spacing, origin, jitter, seed):
    i, j, k = np.meshgrid(*(np.arange(c) for c in counts), indexing="ij")
    x = np.stack([i, j, k], axis=-1).reshape(-1, 3) * spacing + np.asarray(origin)
    return x + np.random.default_rng(seed).uniform(-jitter, jitter, x.shape)


def slab_solid_fraction(x, radius, ylo, yhi, area):
    inside = (x[:, 1] > ylo) & (x[:, 1] < yhi)
    return float(np.sum(4.0 / 3.0 * math.pi * radius[inside] ** 3) / (area * (yhi - ylo)))


def _zeta(e):
    return -math.log(e) / math.sqrt(math.pi**2 + math.log(e) ** 2)


class DEM:
    poison_at: int | None = None  # step from which the fake "blows up"
    interrupt_at: int | None = None  # step at which run() raises KeyboardInterrupt
    instances: ClassVar[list] = []  # every DEM built, newest last

    def __init__(
        self,
        x,
        radius,
        density,
        lo,
        hi,
        periodic,
        contact,
        dt,
        skin,
        walls,
        gravity,
        v=None,
        omega=None,
        frozen=None,
        threads=1,
        predict_velocity=True,
        reproducible=False,
    ):
        n = len(x)
        self.x = np.array(x, dtype=np.float64)
        self.radius = np.asarray(radius, dtype=np.float64)
        self.mass = np.asarray(density) * 4.0 / 3.0 * math.pi * self.radius**3
        self.v = np.zeros((n, 3)) if v is None else np.array(v, dtype=np.float64)
        self.omega = np.zeros((n, 3)) if omega is None else np.array(omega, dtype=np.float64)
        self.frozen = np.zeros(n, bool) if frozen is None else np.asarray(frozen, bool)
        self.ids = np.arange(n, dtype=np.int64)
        self.f_ext = np.zeros((n, 3))
        self.t_ext = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self.lo, self.hi, self.periodic = np.asarray(lo, float), np.asarray(hi, float), np.asarray(periodic)
        self.contact, self.dt, self.walls, self.gravity = contact, dt, walls, np.asarray(gravity, float)
        self.threads, self.time, self.nsteps = threads, 0.0, 0
        self.timers = {"force": 0.0, "integrate": 0.0}
        self.force = self._forces()
        DEM.instances.append(self)

    @property
    def n(self):
        return len(self.x)

    def _pairs(self):
        dx = self.x[None, :, :] - self.x[:, None, :]
        box = self.hi - self.lo
        dx -= self.periodic * box * np.round(dx / box)
        dist = np.linalg.norm(dx, axis=2)
        overlap = self.radius[:, None] + self.radius[None, :] - dist
        np.fill_diagonal(overlap, -1.0)
        return dx, dist, overlap

    def _forces(self):
        c = self.contact
        dx, dist, overlap = self._pairs()
        f = self.mass[:, None] * self.gravity + self.f_ext
        i, j = np.nonzero(overlap > 0)
        if len(i):
            n = dx[i, j] / dist[i, j, None]
            m_eff = self.mass[i] * self.mass[j] / (self.mass[i] + self.mass[j])
            gamma = 2.0 * _zeta(c.restitution) * np.sqrt(c.kn * m_eff)
            vn = np.einsum("ij,ij->i", self.v[j] - self.v[i], n)
            fn = (c.kn * overlap[i, j] - gamma * vn)[:, None] * n  # force on j
            np.add.at(f, j, fn)
        return f

    def run(self, nsteps):
        for _ in range(nsteps):
            if DEM.interrupt_at is not None and self.nsteps >= DEM.interrupt_at:
                raise KeyboardInterrupt
            moving = ~self.frozen[:, None]
            self.v += 0.5 * self.dt * self.force / self.mass[:, None] * moving
            self.x += self.dt * self.v * moving
            self.force = self._forces()
            self.v += 0.5 * self.dt * self.force / self.mass[:, None] * moving
            self.nsteps += 1
            self.time = self.nsteps * self.dt
            if DEM.poison_at is not None and self.nsteps >= DEM.poison_at:
                self.v[-1] = np.nan

    def contact_counts(self):
        return (self._pairs()[2] > 0).sum(axis=1).astype(np.int32)

    def contact_time(self):
        m_eff = self.mass.min() / 2.0
        return math.pi / math.sqrt(self.contact.kn / m_eff * (1.0 - _zeta(self.contact.restitution) ** 2))

    def memory_bytes(self):
        return {"particles": int(self.x.nbytes * 6)}
