"""What the sheet-flow recorder reads from a running CoupledSimulation: which coupling steps are at the
requested phases (:class:`PhasePicker`), the horizontally averaged column profiles (:func:`column_profiles`),
the free stream of eq. 12 (:func:`free_stream_eq12`) and copies of the DEM state for the micromechanics
(:func:`micro_snapshot`).

The fields are the coupling step's averaged fields (``sim.fields``: grain positions at the step's start)
and the fluid velocity at its end; so eps_s lags U_f by one fluid step (dt_f = T/200 for the paper's
waves). MPI (a slab-decomposed DEM, the 1DV column on every rank): the fields are the same on every rank,
the micromechanics snapshot gathers the grains and contacts to rank 0. g = |gravity| (9.81 m/s^2 where the
DEM has none).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from fesed import parallel
from fesed.fluid.wave import free_stream

G_DEFAULT = 9.81            # [m/s^2]


class PhasePicker:
    """Which phases t/T (in [0, 1)) the step ending at t is nearest to, once per period.

    ``due(t)`` returns [(phase, k)]: the step with |t - (k + phase) T| <= dt/2 (the first one of a tie),
    each (phase, k) at most once.
    """

    def __init__(self, phases, period: float, dt: float):
        self.phases = tuple(float(p) for p in phases)
        if any(not 0.0 <= p < 1.0 for p in self.phases):
            raise ValueError(f"phases = {phases!r}: each t/T must be in [0, 1)")
        self.period, self.half = float(period), 0.5 * float(dt) * (1.0 + 1e-9)
        self.done: set[tuple[float, int]] = set()

    def due(self, t: float) -> list[tuple[float, int]]:
        out = []
        for p in self.phases:
            k = int(round(t / self.period - p))
            if abs(t - (k + p) * self.period) <= self.half and (p, k) not in self.done:
                self.done.add((p, k))
                out.append((p, k))
        return out


@dataclass
class ColumnProfiles:
    """Horizontally averaged fields at one instant: nodes y [m] (sorted, absolute), eps_s [-] and eps_s
    U_s,x [m/s] there (P1), and ``velocity(y)``: U_f,x [m/s] at any heights."""

    y: np.ndarray
    eps_s: np.ndarray
    flux_x: np.ndarray
    velocity: Callable[[np.ndarray], np.ndarray]


def _p1_nodes(func):
    """(heights, values (n, bs)) of a P1 Function on a 1D mesh, sorted by height."""
    y = func.function_space.tabulate_dof_coordinates()[:, 0]
    bs = func.function_space.dofmap.index_map_bs
    order = np.argsort(y, kind="stable")
    return y[order], np.asarray(func.x.array).reshape(-1, bs)[order]


def column_profiles(sim, fields=None) -> ColumnProfiles:
    """The profiles of a CoupledSimulation: its ColumnFluid's P1 nodes and P2 velocity (exact), or a
    ChannelFluid's dof heights (horizontal dof means over every rank's owned dofs, collective; the
    velocity interpolated linearly)."""
    f = sim.fields if fields is None else fields
    solver = sim.fluid.solver
    if hasattr(solver, "sample"):                      # the 1DV ColumnSolver
        y, eps = _p1_nodes(f.eps_s)
        _, flux = _p1_nodes(f.flux)
        return ColumnProfiles(y, eps[:, 0].copy(), flux[:, 0].copy(), solver.sample)
    from fesed.fluid.profiles import dof_height_mean

    y, eps = dof_height_mean(f.eps_s)
    _, flux = dof_height_mean(f.flux)
    yu, u = dof_height_mean(solver.u)
    return ColumnProfiles(y, eps, flux, lambda pts: np.interp(pts, yu, u))


def free_stream_eq12(t: float, config) -> float:
    """Eq. 12 u1 sin(w t) - u2 cos(2 w t) [m/s] of a ColumnConfig-like config (NaN without a wave)."""
    if getattr(config, "period", None) is None or not hasattr(config, "u1"):
        return math.nan
    return float(free_stream(t, config.u1, config.u2, config.period))


def micro_snapshot(dem) -> dict | None:
    """Copies of the DEM state the micromechanics need: x [m], radius [m], mass [kg], frozen, box, and the
    touching pairs as indices (i, j) with the normal force on i [N] (M, 3) and overlap [m].

    A distributed engine (fesed.dem.decomposition): the grains gathered and sorted by id and the contacts
    gathered by id (:func:`fesed.parallel.gather_contacts`), on rank 0; None on the other ranks
    (collective)."""
    if parallel.comm_of(dem) is not None:
        return _gathered_micro_snapshot(dem)
    c = dem.contacts()
    ids = np.asarray(dem.ids)
    if np.array_equal(ids, np.arange(dem.n)):
        i, j = np.asarray(c.i, dtype=np.int64), np.asarray(c.j, dtype=np.int64)
    else:
        order = np.argsort(ids)
        i = order[np.searchsorted(ids[order], c.i)]
        j = order[np.searchsorted(ids[order], c.j)]
    g = float(np.linalg.norm(dem.gravity))
    return {"x": np.array(dem.x), "radius": np.array(dem.radius), "mass": np.array(dem.mass),
            "frozen": np.array(dem.frozen, dtype=bool), "v": np.array(dem.v),
            "i": i, "j": j, "fn": np.array(c.normal_force), "overlap": np.array(c.overlap),
            "lo": np.array(dem.lo), "hi": np.array(dem.hi), "periodic": np.array(dem.periodic, dtype=bool),
            "g": g if g > 0 else G_DEFAULT}


def _gathered_micro_snapshot(dem) -> dict | None:
    g = parallel.gather_particles(dem, {"x": dem.x, "radius": dem.radius, "mass": dem.mass,
                                        "frozen": dem.frozen, "v": dem.v})
    c = parallel.gather_contacts(dem)
    if g is None:
        return None
    ids = g["ids"]  # sorted: a contact's index is the position of its id
    i, j = np.searchsorted(ids, c.i), np.searchsorted(ids, c.j)
    grav = float(np.linalg.norm(dem.gravity))
    return {"x": g["x"], "radius": g["radius"], "mass": g["mass"], "frozen": g["frozen"].astype(bool),
            "v": g["v"], "i": i.astype(np.int64), "j": j.astype(np.int64), "fn": np.array(c.normal_force),
            "overlap": np.array(c.overlap), "lo": np.array(dem.lo), "hi": np.array(dem.hi),
            "periodic": np.array(dem.periodic, dtype=bool), "g": grav if grav > 0 else G_DEFAULT}


__all__ = ["G_DEFAULT", "ColumnProfiles", "PhasePicker", "column_profiles", "free_stream_eq12",
           "micro_snapshot"]
