"""MPI slab decomposition of the DEM along x: each rank integrates the grains of one slab.

Design
------
* Partition. The box is cut along x (the streamwise, periodic axis of the channels) into P slabs
  [c_r, c_r+1), one per rank in rank order. The cuts are chosen so that every rank owns about N/P grains
  (the x-quantiles of the grain centres; Lethe also balances particles rather than volume). Every slab is at
  least one halo width wide (below), so ghosts and migrants only ever come from the two neighbouring slabs;
  on a periodic x axis the first and last rank are neighbours across the faces (P * halo <= Lx is checked).
  Along a non-periodic x axis the end slabs are unbounded.
* Rebalancing. At every list rebuild the ranks allreduce their counts; when the largest exceeds the mean
  by more than ``balance_tol`` (10 %), the cuts move to the quantiles of an allreduced histogram of x
  (64 P bins), each by at most half a halo width per rebuild (so a grain still only moves to a neighbour).
* Halo. A grain can touch a grain of another slab before the next rebuild only if their centres were within
  r_i + r_j + skin <= 2 r_max + skin (the engine's ``cutoff``) at the rebuild, so each rank receives, as
  ghost rows, the neighbours' grains within ``cutoff`` of its faces (x, v, omega, radius, inverse mass,
  frozen, id at the rebuild; x, v, omega every step through persistent MPI requests). The ranks at the ends
  of a periodic x axis shift what they send across the face by -/+ Lx. Periodic images along y and z are
  then made locally, of the owned rows and of the x ghosts (which gives the edge and corner images), with
  the serial kernels (``neighbor.make_ghosts`` on the rows before them). Row layout: owned 0..n-1, ghosts
  from the left neighbour, from the right neighbour, then the local periodic images.
* Forces. The pair kernel is the serial one: an owned-ghost pair is listed on both ranks and each computes
  the force on its own grain ("newton off"), so the history of such a pair lives on both sides (as already
  for periodic images). The two copies are exact negatives (the kernel is odd in x_i - x_j, v_i - v_j and
  the history), so the force on each grain is bit-identical to the serial force of that pair; only the
  order in which a grain's pair forces are summed differs from serial (round-off, 1e-16 relative per step,
  which a dense granular packing amplifies over many steps).
* Rebuild decision. The Verlet criterion (a grain moved more than skin/2 since the last build) is taken over
  all ranks (one Allreduce of a double per step), so every rank rebuilds at the same steps as serial.
* Migration, at rebuilds only: after the periodic wrap, grains whose centre left the slab go to the
  neighbour that owns them now, with every per-particle array (x, v, omega, radius, inverse mass, frozen,
  id, mass, the pending force and torque, external loads, the half-step velocities of ``predict_velocity``,
  the wall contact histories) and every tangential pair history that involves them (keyed by the pair of
  ids; each pair history is matched by id in the new list, or from the other side of the pair with the
  opposite sign, as the serial transfer does).
* Invariants. At every rebuild the counts and an id checksum are allreduced against the initial ones
  (cheap; at every step as well with FESED_MPI_DEBUG=1); :meth:`DistributedDEM.check_ownership` (at every
  output, through :meth:`gather`) gathers the ids and checks that every particle is owned exactly once.
* Callers' per-particle state (``carried``: name -> (n, ...) arrays, e.g. the coupling's fluid forces of
  the last step) migrates with the particles and comes back in the new row order.
* One rank. :func:`make_dem` returns the serial :class:`~fesed.dem.engine.DEM` when the communicator has
  one rank: no code path, result or cost of serial runs changes.

Set-up: every rank builds the engine from the same global arrays (the scene is deterministic), the first
list build keeps the rank's slab; global quantities (largest radius, time-step check, monodisperse mass)
are therefore the serial ones. Measurements of the base class (``momentum``, ``kinetic_energy``) are
collective here; ``contact_counts`` and ``contacts`` are per rank (each cross-rank contact is listed once
over all ranks, by the side with the smaller id). Phase timers added to the engine's: ``sync`` (the
rebuild decision, where waiting for a slower rank shows), ``migrate`` and ``halo`` (both inside
``neighbor``); ``ghosts`` is the per-step halo exchange.

Checkpoints. :meth:`DistributedDEM.get_state` gathers every rank's own state (the serial engine's rows,
ghosts, Verlet list and contact history as they are, plus masses, cuts, the per-step exchange's rows,
counters and ``carried``) to rank 0 as one list; :meth:`~DistributedDEM.set_state` gives each rank its
part back and sets the exchange up again, so a run restarted on the same number of ranks continues bit
for bit (the list is rebuilt at the same steps, every sum in the same order). Another rank count is
refused (a redistribution would rebuild the lists: a new summation order, round-off apart).

Limits: one cut axis (the slab count is at most Lx / (2 d_max + skin)); the engine is built from the
global arrays on every rank; checkpoints restart on the rank count that wrote them.
"""
from __future__ import annotations

import math
import os
import time

import numba
import numpy as np
from mpi4py import MPI

from . import contact as ck
from . import neighbor as nk
from .engine import DEM

NB = dict(cache=True, nogil=True)
TAG_SIZE, TAG_DATA, TAG_STATE = 11, 21, 31  # + 0: message travelling right (+x), + 1: travelling left
GHOST_COLS = 13  # x (3), v (3), omega (3), radius, inverse mass, frozen, id
HIST_COLS = 5    # row id, partner id, tangential displacement (3)


class OwnershipError(RuntimeError):
    """A particle is owned by two ranks or by none, or the global count changed."""


def make_dem(*args, comm=None, **kwargs):
    """The serial ``DEM`` (comm None or of one rank) or a :class:`DistributedDEM` over ``comm``."""
    if comm is None or comm.Get_size() == 1:
        return DEM(*args, **kwargs)
    return DistributedDEM(*args, comm=comm, **kwargs)


# ------------------------------------------------------------------------------------------- kernels
@numba.njit(**NB)
def pack_state(x, v, omega, idx, shift, buf):
    """buf[k] = (x + (shift, 0, 0), v, omega) of row idx[k]."""
    for k in range(idx.shape[0]):
        i = idx[k]
        buf[k, 0] = x[i, 0] + shift
        buf[k, 1] = x[i, 1]
        buf[k, 2] = x[i, 2]
        for b in range(3):
            buf[k, 3 + b] = v[i, b]
            buf[k, 6 + b] = omega[i, b]


@numba.njit(**NB)
def unpack_state(buf, x, v, omega, row0):
    for k in range(buf.shape[0]):
        r = row0 + k
        for b in range(3):
            x[r, b] = buf[k, b]
            v[r, b] = buf[k, 3 + b]
            omega[r, b] = buf[k, 6 + b]


@numba.njit(**NB)
def transfer_history_by_id(n, ids, start, nbr, keys, table, base, shear):
    """Tangential displacements of the new list from a table of old ones keyed row_id * base + partner_id
    (keys sorted, table (M, 3) in key order): the pair as seen from the row's particle, or from the
    partner's side with the opposite sign. Returns the number of contacts carried over."""
    carried = 0
    m = keys.shape[0]
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            sign = 0.0
            key = ids[i] * base + ids[j]
            p = np.searchsorted(keys, key)
            if p < m and keys[p] == key:
                sign = 1.0
            else:
                key = ids[j] * base + ids[i]
                p = np.searchsorted(keys, key)
                if p < m and keys[p] == key:
                    sign = -1.0
            for b in range(3):
                shear[k, b] = sign * table[p, b] if sign != 0.0 else 0.0
            if sign != 0.0:
                carried += 1
    return carried


def _id_hash(ids: np.ndarray) -> int:
    """Sum of a 32-bit multiplicative hash of the ids (a checksum of the id set that fits int64)."""
    h = (ids.astype(np.uint64) * np.uint64(2654435761)) & np.uint64(0xFFFFFFFF)
    return int(np.sum(h, dtype=np.uint64))


def _columns(a: np.ndarray) -> np.ndarray:
    return a.reshape(a.shape[0], int(np.prod(a.shape[1:], dtype=np.int64))).astype(np.float64)


# ------------------------------------------------------------------------------------------- engine
class DistributedDEM(DEM):
    """The DEM of one x slab of the box on each rank of ``comm`` (module docstring).

    Arguments as :class:`~fesed.dem.engine.DEM`, with the global particle arrays on every rank, plus comm
    (an mpi4py communicator of two or more ranks), balance_tol (relative load imbalance above which the
    cuts move at a rebuild) and cuts (the P - 1 interior slab bounds [m], fixed: no rebalancing; e.g. a
    fluid mesh partitioned in the same slabs, fesed.runs.coupled). Owned-particle views (x, v, ids, ...) are this rank's; ``n_global`` is the
    total count; ``cuts`` the slab bounds (P + 1,) [m].
    """

    def __init__(self, x, radius, density, lo, hi, periodic=(False, False, False), *, comm, balance_tol=0.10,
                 cuts=None, **kwargs):
        self.comm = comm
        self.rank, self.size = comm.Get_rank(), comm.Get_size()
        self.balance_tol = float(balance_tol)
        # cuts: the P - 1 interior slab bounds [m], fixed (no rebalancing), e.g. those of a fluid mesh
        # partitioned in the same slabs; None: particle quantiles, rebalanced
        self.fixed_cuts = None if cuts is None else np.array(cuts, dtype=np.float64).reshape(-1)
        if self.fixed_cuts is not None and self.fixed_cuts.size != self.size - 1:
            raise ValueError(f"DistributedDEM: cuts needs {self.size - 1} interior slab bounds, got "
                             f"{self.fixed_cuts.size}")
        self._partitioned = False
        self._reqs = []
        self._stray = 0
        self.migrated = 0  # particles received from the neighbours so far
        # per-particle arrays of a caller ((n, ...) each, e.g. the coupling's fluid forces of the last step)
        # that migrate with the particles; the same names and trailing shapes on every rank
        self.carried: dict[str, np.ndarray] = {}
        self._red = np.zeros(1)
        # FESED_MPI_DEBUG=1: the count and id checksum of every rebuild, at every step as well
        self.debug = os.environ.get("FESED_MPI_DEBUG", "") not in ("", "0")
        super().__init__(x, radius, density, lo, hi, periodic, **kwargs)

    # ------------------------------------------------------------ timers and neighbours
    def _tick(self, phase, seconds):
        self.timers[phase] = self.timers.get(phase, 0.0) + seconds

    def _neighbours(self):
        per = bool(self.periodic[0])
        p, r = self.size, self.rank
        self._left = (r - 1) % p if (per or r > 0) else MPI.PROC_NULL
        self._right = (r + 1) % p if (per or r < p - 1) else MPI.PROC_NULL
        length = self.hi[0] - self.lo[0]
        self._shift_r = -length if per and r == p - 1 else 0.0  # what crosses the +x face arrives at x - L
        self._shift_l = length if per and r == 0 else 0.0

    def _swap(self, to_right: np.ndarray, to_left: np.ndarray, ncol: int, tag: int):
        """Send float64 (m, ncol) blocks to the right and left neighbours; returns (from_left, from_right)."""
        comm = self.comm
        send = [np.array([to_right.shape[0]], np.int64), np.array([to_left.shape[0]], np.int64)]
        got = [np.zeros(1, np.int64), np.zeros(1, np.int64)]
        reqs = [comm.Irecv(got[0], source=self._left, tag=TAG_SIZE + tag),
                comm.Irecv(got[1], source=self._right, tag=TAG_SIZE + tag + 1),
                comm.Isend(send[0], dest=self._right, tag=TAG_SIZE + tag),
                comm.Isend(send[1], dest=self._left, tag=TAG_SIZE + tag + 1)]
        MPI.Request.Waitall(reqs)
        from_left = np.zeros((int(got[0][0]), ncol))
        from_right = np.zeros((int(got[1][0]), ncol))
        to_right = np.ascontiguousarray(to_right, dtype=np.float64)
        to_left = np.ascontiguousarray(to_left, dtype=np.float64)
        reqs = [comm.Irecv(from_left, source=self._left, tag=TAG_DATA + tag),
                comm.Irecv(from_right, source=self._right, tag=TAG_DATA + tag + 1),
                comm.Isend(to_right, dest=self._right, tag=TAG_DATA + tag),
                comm.Isend(to_left, dest=self._left, tag=TAG_DATA + tag + 1)]
        MPI.Request.Waitall(reqs)
        return from_left, from_right

    # ------------------------------------------------------------ slabs
    @property
    def cuts(self) -> np.ndarray:
        """Slab bounds [m] (P + 1,): rank r owns c[r] <= x < c[r + 1] (+-inf at non-periodic ends)."""
        per = bool(self.periodic[0])
        ends = (self.lo[0], self.hi[0]) if per else (-math.inf, math.inf)
        return np.concatenate([[ends[0]], self._cuts, [ends[1]]])

    def _owner(self, xs: np.ndarray) -> np.ndarray:
        return np.searchsorted(self._cuts, xs, side="right")

    def _limit_widths(self, c: np.ndarray) -> np.ndarray:
        """Cuts moved so that every bounded slab is at least one halo (cutoff) wide."""
        w, per = self.cutoff, bool(self.periodic[0])
        lo, hi = (self.lo[0], self.hi[0]) if per else (-math.inf, math.inf)
        c = c.copy()
        prev = lo
        for k in range(c.size):
            c[k] = max(c[k], prev + w)
            prev = c[k]
        nxt = hi
        for k in range(c.size - 1, -1, -1):
            c[k] = min(c[k], nxt - w)
            nxt = c[k]
        bounds = np.concatenate([[lo], c, [hi]])
        if np.any(np.diff(bounds) < w * (1.0 - 1e-12)):
            raise ValueError(f"slab decomposition along x: {self.size} slabs of at least 2 d_max + skin = "
                             f"{w:g} m do not fit in Lx = {self.hi[0] - self.lo[0]:g} m; use at most "
                             f"{int((self.hi[0] - self.lo[0]) / w)} ranks")
        return c

    def _initial_cuts(self, xs: np.ndarray) -> np.ndarray:
        """Quantile cuts of the (global) x coordinates (the fixed cuts where given)."""
        if self.fixed_cuts is not None:
            c = self._limit_widths(self.fixed_cuts)
            if not np.array_equal(c, self.fixed_cuts):
                raise ValueError(f"DistributedDEM: the slabs of the cuts {self.fixed_cuts.tolist()} are "
                                 f"narrower than 2 d_max + skin = {self.cutoff:g} m")
            return c
        s = np.sort(xs)
        p, n = self.size, s.size
        c = np.empty(p - 1)
        for k in range(1, p):
            m = k * n // p
            if n == 0:
                c[k - 1] = self.lo[0] + k * (self.hi[0] - self.lo[0]) / p
            elif m <= 0:
                c[k - 1] = s[0]
            elif m >= n:
                c[k - 1] = s[-1]
            else:
                c[k - 1] = 0.5 * (s[m - 1] + s[m])
        return self._limit_widths(c)

    def _rebalance(self, ntot: int, xmin: float, xmax: float) -> None:
        """Move the cuts towards the quantiles of an allreduced histogram of x (collective)."""
        per = bool(self.periodic[0])
        lo, hi = (self.lo[0], self.hi[0]) if per else (xmin, xmax + 1e-12 * max(1.0, abs(xmax)))
        nbins = 64 * self.size
        hist = np.histogram(self._x[: self.n, 0], bins=nbins, range=(lo, hi))[0].astype(np.int64)
        self.comm.Allreduce(MPI.IN_PLACE, hist, op=MPI.SUM)
        cdf = np.concatenate([[0], np.cumsum(hist)]).astype(np.float64)
        edges = np.linspace(lo, hi, nbins + 1)
        target = np.arange(1, self.size) * ntot / self.size
        new = np.interp(target, cdf, edges)
        step = 0.5 * self.cutoff
        new = np.clip(new, self._cuts - step, self._cuts + step)
        self._cuts = self._limit_widths(new)

    # ------------------------------------------------------------ per-particle data
    def _fields(self) -> dict:
        """name -> the owned part (n, ...) of every per-particle array, in record order."""
        n = self.n
        f = {"_x": self._x[:n], "_v": self._v[:n], "_omega": self._omega[:n], "_radius": self._radius[:n],
             "_inv_mass": self._inv_mass[:n], "_frozen": self._frozen[:n], "_ids": self._ids[:n],
             "_mass": self._mass, "f": self.f, "tq": self.tq}
        if self._f_ext is not None:
            f["_f_ext"], f["_t_ext"] = self._f_ext, self._t_ext
        if self.predict_velocity:
            f["_v_half"], f["_w_half"] = self._v_half, self._w_half
        if self.tangential and len(self.walls):
            f["_wall_shear"] = self._wall_shear.transpose(1, 0, 2)  # (n, walls, 3)
        for name, a in sorted(self.carried.items()):
            if a.shape[0] != n:
                raise ValueError(f"DistributedDEM.carried[{name!r}] has {a.shape[0]} rows, not n = {n}")
            f["carried:" + name] = a
        return f

    def _records(self, fields: dict, idx: np.ndarray) -> np.ndarray:
        return np.concatenate([_columns(a[idx]) for a in fields.values()], axis=1) if fields else None

    def _compact(self, keep: np.ndarray, received: list[np.ndarray]) -> None:
        """Owned rows := the kept ones in order, then the received records; every per-particle array."""
        fields = self._fields()
        parts = {name: [a[keep]] for name, a in fields.items()}
        for rec in received:
            col = 0
            for name, a in fields.items():
                shape = a.shape[1:]
                w = int(np.prod(shape, dtype=np.int64))
                block = rec[:, col:col + w].reshape((rec.shape[0],) + shape)
                if a.dtype == np.bool_:
                    block = block > 0.5
                elif a.dtype.kind == "i":
                    block = np.rint(block)
                parts[name].append(block.astype(a.dtype))
                col += w
        new = {name: np.concatenate(p) for name, p in parts.items()}
        carried = {name[8:]: a for name, a in new.items() if name.startswith("carried:")}
        self.carried.clear()
        self.carried.update(carried)  # the same dict: callers keep a reference
        n = new["_x"].shape[0]
        cap = max(16, n + int(1.25 * max(self.ng, 16)) + 16)
        for name in ("_x", "_v", "_omega", "_radius", "_inv_mass", "_frozen", "_ids"):
            arr = np.zeros((cap,) + new[name].shape[1:], new[name].dtype)
            arr[:n] = new[name]
            setattr(self, name, arr)
        self._cap = cap
        self.n = n
        self._mass, self.f, self.tq = new["_mass"], new["f"], new["tq"]
        if "_f_ext" in new:
            self._f_ext, self._t_ext = new["_f_ext"], new["_t_ext"]
        if self.predict_velocity:
            self._v_half, self._w_half = new["_v_half"], new["_w_half"]
        nw = len(self.walls)
        if "_wall_shear" in new:
            self._wall_shear = np.ascontiguousarray(new["_wall_shear"].transpose(1, 0, 2))
        else:
            self._wall_shear = np.zeros((nw, 0, 3))
        extra = max(self.threads - 1, 0)
        self._fbuf = np.zeros((extra, n, 3))
        self._tbuf = np.zeros((extra, n, 3))
        self._x_build = np.zeros((n, 3))
        self._src = np.zeros(cap - n, np.int64)
        self._shift = np.zeros((cap - n, 3))
        self.ng = 0

    def _history_table(self) -> np.ndarray:
        """(row id, partner id, tangential displacement) of every list entry with a history, (M, 5)."""
        if not self.tangential or self._nbr.shape[0] == 0:
            return np.zeros((0, HIST_COLS))
        nz = np.flatnonzero(np.any(self._shear != 0.0, axis=1))
        rows = np.repeat(np.arange(self.n), np.diff(self._start))[nz]
        return np.column_stack([self._ids[rows], self._ids[self._nbr[nz]], self._shear[nz]]).astype(float)

    # ------------------------------------------------------------ rebuild: partition, migration, halo, list
    def _first_partition(self):
        """At the first list build: the global arrays are on every rank; keep this rank's slab."""
        n = self.n
        ids = self._ids[:n]
        self.n_global = n
        self._id_base = int(ids.max()) + 1 if n else 1
        self._id_sum, self._id_hash = int(ids.sum()), _id_hash(ids)
        self._all_ids = np.sort(ids) if self.rank == 0 else None
        self._neighbours()
        self._cuts = self._initial_cuts(self._x[:n, 0])
        self._compact(self._owner(self._x[:n, 0]) == self.rank, [])
        self._partitioned = True

    def _check_counts(self, rebalance: bool = True):
        """Allreduced count, id checksum and load (collective); rebalances the cuts when needed. Returns
        whether any rank holds external loads."""
        n = self.n
        ids = self._ids[:n]
        sums = np.array([n, int(ids.sum()), _id_hash(ids), self._stray, int(self._f_ext is not None)],
                        np.int64)
        self.comm.Allreduce(MPI.IN_PLACE, sums, op=MPI.SUM)
        xs = self._x[:n, 0]
        finite = xs[np.isfinite(xs)]  # a NaN grain (a blow-up) is reported by the run's checks, not here
        top, bottom = (finite.max(), -finite.min()) if finite.size else (-np.inf, -np.inf)
        peaks = np.array([n, top, bottom])
        self.comm.Allreduce(MPI.IN_PLACE, peaks, op=MPI.MAX)
        ids_ok = sums[1] == self._id_sum and sums[2] == self._id_hash
        if sums[0] != self.n_global or not ids_ok or sums[3]:
            raise OwnershipError(f"DEM decomposition: {sums[0]} particles owned over {self.size} ranks "
                                 f"(expected {self.n_global}), id checksum {'ok' if ids_ok else 'changed'}, "
                                 f"{sums[3]} particle(s) moved beyond a neighbouring slab in one rebuild")
        if (rebalance and self.fixed_cuts is None
                and peaks[0] > (1.0 + self.balance_tol) * self.n_global / self.size):
            self._rebalance(self.n_global, -peaks[2], peaks[1])
        return bool(sums[4])

    def _migrate(self, table: np.ndarray, has_ext: bool) -> np.ndarray:
        """Send grains that left the slab (and the pair histories that involve them) to their new owner;
        returns the history table with the received entries appended."""
        if has_ext and self._f_ext is None:
            self.f_ext  # noqa: B018 (allocates zero external loads, as the other ranks have them)
        n = self.n
        dest = self._owner(self._x[:n, 0])
        out = dest != self.rank
        go_r = out & (dest == self._right)
        go_l = out & (dest == self._left) & ~go_r
        stray = out & ~go_r & ~go_l
        self._stray += int(stray.sum())  # kept here and reported at the next rebuild
        fields = self._fields()
        ncol = sum(_columns(a[:0]).shape[1] for a in fields.values())
        ids = self._ids[:n]
        msgs = []
        for go in (go_r, go_l):
            idx = np.flatnonzero(go)
            rec = self._records(fields, idx)
            if table.shape[0] and idx.size:
                mig = ids[idx].astype(np.float64)
                sel = np.isin(table[:, 0], mig) | np.isin(table[:, 1], mig)
                hist = table[sel]
            else:
                hist = np.zeros((0, HIST_COLS))
            msgs.append(np.concatenate([[idx.size, hist.shape[0], ncol], rec.ravel(), hist.ravel()])[:, None])
        got = self._swap(msgs[0], msgs[1], 1, 0)
        received, tables = [], [table]
        for g in got:
            flat = g.ravel()
            if flat.size == 0:  # no neighbour on that side
                continue
            m, h = int(flat[0]), int(flat[1])
            if int(flat[2]) != ncol:
                raise OwnershipError(f"DEM migration: a neighbour sends {int(flat[2])} values per particle, "
                                     f"this rank expects {ncol} (per-particle arrays differ between ranks)")
            if m:
                received.append(flat[3: 3 + m * ncol].reshape(m, ncol))
            if h:
                tables.append(flat[3 + m * ncol: 3 + m * ncol + h * HIST_COLS].reshape(h, HIST_COLS))
        self.migrated += sum(r.shape[0] for r in received)
        if go_r.any() or go_l.any() or received:
            self._compact(~(go_r | go_l), received)
        return np.concatenate(tables) if len(tables) > 1 else table

    def _halo(self):
        """Ghost rows: the neighbours' grains within the cutoff of this slab's faces (props and state),
        then the periodic images along the other axes; sets up the per-step exchange."""
        n, rc = self.n, self.cutoff
        xs = self._x[:n, 0]
        c = self.cuts
        a, b = c[self.rank], c[self.rank + 1]
        none = np.zeros(0, np.int64)
        self._idx_r = np.flatnonzero(xs >= b - rc) if self._right != MPI.PROC_NULL else none
        self._idx_l = np.flatnonzero(xs < a + rc) if self._left != MPI.PROC_NULL else none
        blocks = []
        for idx, shift in ((self._idx_r, self._shift_r), (self._idx_l, self._shift_l)):
            rec = np.empty((idx.size, GHOST_COLS))
            pack_state(self._x, self._v, self._omega, idx, shift, rec)
            rec[:, 9] = self._radius[idx]
            rec[:, 10] = self._inv_mass[idx]
            rec[:, 11] = self._frozen[idx]
            rec[:, 12] = self._ids[idx]
            blocks.append(rec)
        from_left, from_right = self._swap(blocks[0], blocks[1], GHOST_COLS, 2)
        gl, gr = from_left.shape[0], from_right.shape[0]
        gx = gl + gr
        if self._cap < n + gx + 16:
            self._alloc_rows(n + int(1.25 * gx) + 16)
        for rec, row0 in ((from_left, n), (from_right, n + gl)):
            m = rec.shape[0]
            unpack_state(np.ascontiguousarray(rec[:, :9]), self._x, self._v, self._omega, row0)
            self._radius[row0:row0 + m] = rec[:, 9]
            self._inv_mass[row0:row0 + m] = rec[:, 10]
            self._frozen[row0:row0 + m] = rec[:, 11] > 0.5
            self._ids[row0:row0 + m] = np.rint(rec[:, 12]).astype(np.int64)
        base = n + gx
        per = self.periodic.copy()
        per[0] = False
        while True:
            if self._src.shape[0] != self._cap - base:
                self._src = np.zeros(self._cap - base, np.int64)
                self._shift = np.zeros((self._cap - base, 3))
            g = nk.make_ghosts(self._x, base, self.lo, self.hi, per, rc, self._src, self._shift)
            if g >= 0:
                break
            self._alloc_rows(base + 2 * (self._cap - base) + 16)
        nk.copy_ghost_props(self._radius, self._inv_mass, self._frozen, self._ids, base, g, self._src)
        nk.update_ghosts(self._x, self._v, self._omega, base, g, self._src, self._shift)
        self._gl, self._gx, self._g_local = gl, gx, g
        self.ng = gx + g
        self._exchange_requests()

    def _exchange_requests(self):
        """Persistent requests of the per-step exchange (x, v, omega of the rows _idx_r, _idx_l to the
        neighbours, into the ghost rows from the left and right) until the next rebuild."""
        for r in self._reqs:
            r.Free()
        gl, gr = self._gl, self._gx - self._gl
        self._send_r = np.zeros((self._idx_r.size, 9))
        self._send_l = np.zeros((self._idx_l.size, 9))
        self._recv_l = np.zeros((gl, 9))
        self._recv_r = np.zeros((gr, 9))
        comm = self.comm
        self._reqs = [comm.Recv_init(self._recv_l, source=self._left, tag=TAG_STATE),
                      comm.Recv_init(self._recv_r, source=self._right, tag=TAG_STATE + 1),
                      comm.Send_init(self._send_r, dest=self._right, tag=TAG_STATE),
                      comm.Send_init(self._send_l, dest=self._left, tag=TAG_STATE + 1)]

    def _rebuild(self):
        """Wrap, migrate, exchange the halo, rebuild the Verlet list, carry the contact history over."""
        t0 = time.perf_counter()
        table = self._history_table() if self._partitioned else np.zeros((0, HIST_COLS))
        nk.wrap_periodic(self._x, self.n, self.lo, self.hi, self.periodic)
        if not self._partitioned:
            self._first_partition()
        else:
            has_ext = self._check_counts()
            table = self._migrate(table, has_ext)
        t1 = time.perf_counter()
        self._halo()
        t2 = time.perf_counter()
        self._tick("migrate", t1 - t0)
        self._tick("halo", t2 - t1)
        n = self.n
        if n:
            self._start, self._nbr = nk.build_half_list(self._x, self._radius, self._frozen, n, n + self.ng,
                                                        self.skin, self.cutoff, False)
        else:
            self._start, self._nbr = np.zeros(1, np.int64), np.zeros(0, np.int32)
        if self.tangential:
            self._shear = np.zeros((self._nbr.shape[0], 3))
            if table.shape[0] and self._nbr.shape[0]:
                keys = (np.rint(table[:, 0]).astype(np.int64) * self._id_base
                        + np.rint(table[:, 1]).astype(np.int64))
                order = np.argsort(keys, kind="stable")
                transfer_history_by_id(n, self._ids, self._start, self._nbr, keys[order],
                                       np.ascontiguousarray(table[order, 2:]), self._id_base, self._shear)
        else:
            self._shear = np.zeros((0, 3))
        self._x_build = self._x[:n].copy()
        self._wall_start, self._wall_items = ck.wall_candidates(
            n, self._x, self._radius, self._frozen, self._wall_point, self._wall_normal, self.skin)
        self.rebuilds += 1
        self._list_rows()

    # ------------------------------------------------------------ time-loop hooks
    def _must_rebuild(self, dmax2) -> bool:
        t0 = time.perf_counter()
        self._red[0] = dmax2 if dmax2 == dmax2 else 0.0  # NaN: as serial (NaN > limit is False)
        self.comm.Allreduce(MPI.IN_PLACE, self._red, op=MPI.MAX)
        self._tick("sync", time.perf_counter() - t0)
        if self.debug:
            self._check_counts(rebalance=False)
        return self._red[0] > 0.25 * self.skin * self.skin

    def _update_ghosts(self):
        pack_state(self._x, self._v, self._omega, self._idx_r, self._shift_r, self._send_r)
        pack_state(self._x, self._v, self._omega, self._idx_l, self._shift_l, self._send_l)
        MPI.Prequest.Startall(self._reqs)
        MPI.Request.Waitall(self._reqs)
        n = self.n
        unpack_state(self._recv_l, self._x, self._v, self._omega, n)
        unpack_state(self._recv_r, self._x, self._v, self._omega, n + self._gl)
        nk.update_ghosts(self._x, self._v, self._omega, n + self._gx, self._g_local, self._src, self._shift)

    # ------------------------------------------------------------ checkpoint (collective)
    # A rank's state: the serial engine's (its rows, owned and ghost, pending forces, external loads, Verlet
    # list with reference positions, ghost map and contact history, counters), plus the owned masses (they
    # migrate), the cuts, the rows sent to the neighbours every step and the ghost counts (the per-step
    # exchange is set up again from them), the migration counters and the callers' carried arrays. The
    # global bookkeeping (count, id checksums, id base) follows from the scene and is checked.
    RANK_ARRAYS = ("_mass", "_cuts", "_idx_r", "_idx_l")
    RANK_SCALARS = ("_gl", "_gx", "_g_local", "_stray", "migrated", "n_global", "_id_sum", "_id_hash")

    def get_state(self) -> dict | None:
        """Every rank's state (the list "ranks", in rank order) on rank 0, None on the others (collective).
        :meth:`set_state` on the same number of ranks continues bit for bit."""
        local = DEM.get_state(self)
        local.update({k: getattr(self, k).copy() for k in self.RANK_ARRAYS})
        local.update({k: int(getattr(self, k)) for k in self.RANK_SCALARS})
        local["carried"] = {k: v.copy() for k, v in self.carried.items()}
        local["rank"] = self.rank
        parts = self.comm.gather(local, root=0)
        if parts is None:
            return None
        return {"decomposition": "slabs along x", "size": self.size, "ranks": parts}

    def set_state(self, state: dict) -> None:
        """Continue from :meth:`get_state` of an engine built from the same scene on as many ranks: this
        rank takes its own part (rows, list, ghosts, history as saved: the list is rebuilt at the same steps
        and every sum is taken in the same order as in the saved run). ValueError (on every rank) for a
        serial engine's state or another rank count."""
        ranks = state.get("ranks") if isinstance(state, dict) else None
        if ranks is None:
            raise ValueError(f"DistributedDEM.set_state: the state is a serial engine's (1 rank); restart it "
                             f"without mpirun, or start a new run on {self.size} ranks")
        if len(ranks) != self.size:
            raise ValueError(f"DistributedDEM.set_state: the state was saved on {len(ranks)} MPI ranks, this "
                             f"run has {self.size}; restart with mpirun -n {len(ranks)}")
        s = ranks[self.rank]
        if (int(s["n_global"]), int(s["_id_sum"]), int(s["_id_hash"])) != (self.n_global, self._id_sum,
                                                                            self._id_hash):
            raise ValueError(f"DistributedDEM.set_state: the saved engine has {int(s['n_global'])} particles "
                             f"(or other ids) than this one ({self.n_global}); build it from the same scene")
        self._load_state(s)
        for k in self.RANK_ARRAYS:
            setattr(self, k, np.array(s[k]))
        self._idx_r = self._idx_r.astype(np.int64)
        self._idx_l = self._idx_l.astype(np.int64)
        for k in self.RANK_SCALARS:
            setattr(self, k, int(s[k]))
        self.carried.clear()
        self.carried.update({k: np.array(v) for k, v in s["carried"].items()})
        self._partitioned = True
        self._neighbours()
        self._exchange_requests()

    def _refresh_images(self):
        """The local periodic images (of owned and x-ghost rows) refreshed; not collective."""
        n = self.n
        nk.update_ghosts(self._x, self._v, self._omega, n + self._gx, self._g_local, self._src, self._shift)

    # ------------------------------------------------------------ global views (collective)
    def gather(self, arrays: dict, root: int | None = 0) -> dict | None:
        """Per-particle arrays (name -> (n, ...) of the owned rows) gathered and sorted by id, with the
        ownership check of :meth:`check_ownership`; on ``root`` (None: on every rank), None elsewhere.
        The ids come as "ids"."""
        local = {"ids": np.array(self.ids), **{k: np.asarray(v)[: self.n] for k, v in arrays.items()}}
        if root is None:
            parts = self.comm.allgather(local)
        else:
            parts = self.comm.gather(local, root=root)
        out = None
        msg = None
        if parts is not None:
            out = {k: np.concatenate([p[k] for p in parts]) for k in local}
            order = np.argsort(out["ids"], kind="stable")
            out = {k: v[order] for k, v in out.items()}
            msg = self._ownership_message(out["ids"])
        if root is not None:
            msg = self.comm.bcast(msg, root=root)
        if msg:
            raise OwnershipError(msg)
        return out

    def _ownership_message(self, ids_sorted: np.ndarray) -> str | None:
        if ids_sorted.size != self.n_global:
            return f"DEM decomposition: {ids_sorted.size} particles owned, expected {self.n_global}"
        dup = ids_sorted[1:][ids_sorted[1:] == ids_sorted[:-1]]
        if dup.size:
            return f"DEM decomposition: particle id(s) {dup[:5].tolist()} owned by two ranks"
        if self._all_ids is not None and not np.array_equal(ids_sorted, self._all_ids):
            missing = np.setdiff1d(self._all_ids, ids_sorted)
            return f"DEM decomposition: particle id(s) {missing[:5].tolist()} owned by no rank"
        return None

    def check_ownership(self) -> None:
        """Raise OwnershipError on every rank unless each particle is owned by exactly one rank
        (collective)."""
        self.gather({})

    def allreduce(self, value, op=MPI.SUM):
        """comm.allreduce of a float array or scalar (collective)."""
        arr = np.array(value, dtype=np.float64)
        self.comm.Allreduce(MPI.IN_PLACE, arr, op=op)
        return arr if arr.ndim else float(arr)

    def kinetic_energy(self) -> float:
        return float(self.allreduce(super().kinetic_energy()))

    def momentum(self) -> np.ndarray:
        return self.allreduce(super().momentum())

    def particle_steps_per_second(self) -> float:
        wall = self.allreduce(sum(self.timers.values()), MPI.MAX)
        return self.n_global * self.nsteps / wall if wall > 0 else float("nan")
