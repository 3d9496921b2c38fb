"""The DEM engine: state arrays and the time step loop (Python layer over the Numba kernels)."""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numba
import numpy as np

from . import contact as ck
from . import integrate as ik
from . import neighbor as nk
from .params import LINEAR, ContactParams, PlaneWall, max_steps_fraction


class TimeStepError(ValueError):
    """The DEM time step is too large for the contact time of the stiffest, lightest pair."""


@dataclass(frozen=True)
class Contacts:
    """Touching particle pairs: ids i, j (M,), normal force on i by j [N] (M, 3), overlap [m] (M,)."""

    i: np.ndarray
    j: np.ndarray
    normal_force: np.ndarray
    overlap: np.ndarray


_EMPTY3 = np.zeros((0, 3))
#: beds above this many grains step in the Python loop (bit for bit the compiled one): its fixed cost per
#: step is paid back by faster kernels there. Measured in one process, one thread, settled beds of
#: benchmarks/dem_bed.py, best of 3 (2026-12-23): 176 grains 23.6 us per step compiled against 33.1 Python,
#: 3,720 grains 458 against 471, 6,200 grains 823 against 795
COMPILED_LOOP_MAX_N = 5000
# "loop": the steps run inside one compiled loop (ghost refresh, forces, kicks, not split into phases);
# DEM.profile = True runs the Python loop instead, which times each phase apart.
DEM_TIMERS = ("integrate", "neighbor", "ghosts", "force", "wall", "loop")
# Chunks of the pair kernel in the reproducible mode, whatever the thread count: each chunk sums into its
# own buffer and the buffers are added in chunk order, so 1..REPRODUCIBLE_CHUNKS threads give the same bits.
REPRODUCIBLE_CHUNKS = 4


class DEM:
    """Soft-sphere DEM of spheres with rotation, plane walls, periodic axes and frozen grains.

    x [m], radius [m], density [kg/m^3] per particle; box lo, hi [m]; periodic: three bools; contact:
    ContactParams; dt [s]; skin: Verlet skin [m]; walls: PlaneWall list; gravity [m/s^2] (3,);
    v [m/s], omega [rad/s] initial velocities; frozen: bool mask of grains that push but never move;
    threads: Numba threads for the pair forces; predict_velocity: evaluate the dashpots with a
    second-order estimate of the end-of-step velocity (integrate.py) instead of LAMMPS's half-step one;
    spatial_sort: reorder the owned rows by cell at every list rebuild, so that neighbours are near in
    memory (rows then move: read ``ids`` after each run(); ``carried`` arrays move with them);
    reproducible: the pair forces summed in REPRODUCIBLE_CHUNKS fixed chunks whatever ``threads`` is, so
    that 1 to REPRODUCIBLE_CHUNKS threads give the same results bit for bit (otherwise the thread count
    sets the chunks, and with it the order in which a grain's pair forces are summed: round-off).

    Owned-particle views (re-read after run(): ghost growth may reallocate): x, v, omega, radius, mass,
    frozen, ids; force, torque [N, N m] of the last step; f_ext, t_ext [N, N m] are added every step.
    """

    def __init__(self, x, radius, density, lo, hi, periodic=(False, False, False), *, contact: ContactParams,
                 dt: float, skin: float, walls=(), gravity=(0.0, 0.0, 0.0), v=None, omega=None, frozen=None,
                 ids=None, threads: int = 1, predict_velocity: bool = True, reproducible: bool = False,
                 spatial_sort: bool = False):
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        n = x.shape[0]
        self.n = n
        self.lo = np.asarray(lo, dtype=np.float64).copy()
        self.hi = np.asarray(hi, dtype=np.float64).copy()
        self.periodic = np.asarray(periodic, dtype=np.bool_).copy()
        self.contact = contact
        self.dt = float(dt)
        self.skin = float(skin)
        self.gravity = np.asarray(gravity, dtype=np.float64).copy()
        self.threads = int(threads)
        self.reproducible = bool(reproducible)
        self.spatial_sort = bool(spatial_sort)
        self.sorts = 0  # rebuilds at which the sort moved rows
        # callers' per-particle arrays (name -> (n, ...)) that the sort (and an MPI migration) moves with the rows
        self.carried: dict[str, np.ndarray] = {}
        # fuse = True: the serial compiled loop does pair forces, wall forces and kicks in one pass
        # (integrate.fused_step, bit for bit the same); measured 1.4 x slower per step than the separate
        # passes on a settled 6,200-grain bed (979 against 698 us, best of 7 from one state), so off
        self.fuse = False
        self.profile = False  # True: the Python step loop with per-phase timers (benchmarks' profiles)
        radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
        density = np.broadcast_to(np.asarray(density, dtype=np.float64), (n,))
        if n and (radius.min() <= 0 or density.min() <= 0):
            raise ValueError("radius and density must be > 0")
        if self.skin <= 0:
            raise ValueError(f"skin = {skin!r} m: must be > 0")
        self.rmax = float(radius.max()) if n else 0.0
        self.cutoff = 2.0 * self.rmax + self.skin  # largest pair distance kept in the list
        for a in range(3):
            if self.periodic[a] and self.hi[a] - self.lo[a] <= 2.0 * self.cutoff:
                raise ValueError(f"periodic length along axis {a} = {self.hi[a] - self.lo[a]:g} m must exceed "
                                 f"2 (d_max + skin) = {2 * self.cutoff:g} m")
        mass = density * (4.0 / 3.0 * math.pi) * radius**3
        r_light = float(radius[np.argmin(mass)]) if n else 1.0
        self._check_time_step(mass.min() if n else 1.0, bool(predict_velocity), r_light)

        self._cap = max(16, int(n * 1.25) + 16)
        self._alloc_rows(self._cap)
        self._x[:n] = x
        if v is not None:
            self._v[:n] = np.asarray(v, dtype=np.float64).reshape(n, 3)
        if omega is not None:
            self._omega[:n] = np.asarray(omega, dtype=np.float64).reshape(n, 3)
        self._radius[:n] = radius
        self._frozen[:n] = False if frozen is None else np.asarray(frozen, dtype=np.bool_)
        self._mass = np.array(mass)
        # a frozen grain is infinitely heavy for the contact law (m_eff = mass of its mobile partner)
        self._inv_mass[:n] = np.where(self._frozen[:n], 0.0, 1.0 / mass)
        mobile = mass[~self._frozen[:n]]
        mono = mobile.size > 0 and mobile.min() == mobile.max()
        # the Hertz dashpot depends on R* too: it takes every pair's masses and radii (no shortcut)
        self._inv_mass_mono = 1.0 / mobile[0] if mono and contact.law_id == LINEAR else None
        self._law = contact.law_id
        self._kn, self._kt, self._zeta = contact.kernel_constants()
        self._v[:n][self._frozen[:n]] = 0.0
        self._omega[:n][self._frozen[:n]] = 0.0
        self._ids[:n] = np.arange(n) if ids is None else np.asarray(ids, dtype=np.int64)
        self.f = np.zeros((n, 3))
        self.tq = np.zeros((n, 3))
        self._f_ext = None  # allocated on first use: a scene without external forces never reads them
        self._t_ext = None
        self._x_build = np.zeros((n, 3))
        self.predict_velocity = bool(predict_velocity)
        npred = n if self.predict_velocity else 0
        self._v_half = np.zeros((npred, 3))
        self._w_half = np.zeros((npred, 3))
        self.walls = tuple(walls)
        self._wall_point = np.array([w.point for w in self.walls], dtype=np.float64).reshape(-1, 3)
        self._wall_normal = np.array([w.normal for w in self.walls], dtype=np.float64).reshape(-1, 3)
        self.tangential = contact.friction > 0.0 or contact.mu_wall > 0.0
        self._wall_shear = np.zeros((len(self.walls), n if self.tangential else 0, 3))
        self._fbuf = np.zeros((self._nchunks - 1, n, 3))
        self._tbuf = np.zeros((self._nchunks - 1, n, 3))
        self.ng = 0
        self._src = np.zeros(self._cap - n, np.int64)
        self._shift = np.zeros((self._cap - n, 3))
        self._start = np.zeros(n + 1, np.int64)
        self._nbr = np.zeros(0, np.int32)
        self._shear = np.zeros((0, 3))
        self.time = 0.0
        self.nsteps = 0
        self.rebuilds = 0
        self._rowbuf = np.zeros(0, np.int32)
        self._rows_at = -1  # value of rebuilds when _rowbuf was derived from the list
        self.timers = {p: 0.0 for p in DEM_TIMERS}
        self._rebuild()
        # The set-up force call of the first half kick, as LAMMPS's: pair and wall contacts, with the
        # tangential history not advanced (dt = 0), so that a contact present at t = 0 pushes with the
        # spring it starts from (zero), not with one step of displacement that is then discarded.
        self._reset_forces()
        self._compute_forces(history_dt=0.0)
        self._add_wall_forces(history_dt=0.0)
        if self.tangential:
            # the set-up force call must not leave a tangential displacement behind
            self._shear[:] = 0.0
            self._wall_shear[:] = 0.0

    # ---------------------------------------------------------------- set-up
    def _check_time_step(self, m_min, predict_velocity=True, r_light=1.0):
        """dt against t_c of the lightest grain's equal pair (m_eff = m_min / 2, R* = r_light / 2)."""
        tc = self.contact.pair_contact_time(0.5 * m_min, 0.5 * r_light)
        self.t_contact = tc
        k = max_steps_fraction(predict_velocity)
        if self.dt > tc / k:
            raise TimeStepError(f"DEM time step dt = {self.dt:g} s is t_c/{tc / self.dt:.1f}; allowed dt <= t_c/{k:g} "
                                f"= {tc / k:g} s (t_c = {tc:g} s from "
                                + ("kn" if self.contact.law_id == LINEAR else "E, nu, the impact speed")
                                + ", the lightest pair and e"
                                + ("; t_c/10 with predict_velocity=False" if predict_velocity else "") + ")")
        if self.dt > tc / 50.0:
            warnings.warn(f"DEM time step dt = {self.dt:g} s is t_c/{tc / self.dt:.1f} (> t_c/50): collisions are "
                          "resolved by fewer than 50 steps", stacklevel=3)

    def _alloc_rows(self, cap):
        old = getattr(self, "_x", None)
        m = 0 if old is None else min(old.shape[0], cap)
        new = {}
        for name, shape, dtype in (("_x", (cap, 3), np.float64), ("_v", (cap, 3), np.float64),
                                   ("_omega", (cap, 3), np.float64), ("_radius", (cap,), np.float64),
                                   ("_inv_mass", (cap,), np.float64), ("_frozen", (cap,), np.bool_),
                                   ("_ids", (cap,), np.int64)):
            arr = np.zeros(shape, dtype)
            if old is not None:
                arr[:m] = getattr(self, name)[:m]
            new[name] = arr
        self.__dict__.update(new)
        self._cap = cap

    def _rebuild(self, history=None):
        """Wrap, remake ghosts, rebuild the Verlet list and carry the contact history over (``history``:
        (start, partner ids, shear) of the old list in the current rows, where the rows changed since)."""
        n = self.n
        if history is None:
            partner_old = nk.partner_ids(self._nbr, self._ids) if self.tangential else None
            start_old, shear_old = self._start, self._shear
        else:
            start_old, partner_old, shear_old = history
        nk.wrap_periodic(self._x, n, self.lo, self.hi, self.periodic)
        if self.spatial_sort:
            start_old, partner_old, shear_old = self._sort_rows(start_old, partner_old, shear_old)
        while True:
            g = nk.make_ghosts(self._x, n, self.lo, self.hi, self.periodic, self.cutoff, self._src, self._shift)
            if g >= 0:
                break
            self._alloc_rows(n + 2 * (self._cap - n) + 16)
            self._src = np.zeros(self._cap - n, np.int64)
            self._shift = np.zeros((self._cap - n, 3))
        self.ng = g
        nk.copy_ghost_props(self._radius, self._inv_mass, self._frozen, self._ids, n, g, self._src)
        nk.update_ghosts(self._x, self._v, self._omega, n, g, self._src, self._shift)
        self._start, self._nbr = nk.build_half_list(self._x, self._radius, self._frozen, n, n + g, self.skin,
                                                    self.cutoff, False)
        if self.tangential:
            self._shear = np.zeros((self._nbr.shape[0], 3))
            nk.transfer_history(n, self._ids, self._src, start_old, partner_old, shear_old,
                                self._start, self._nbr, self._shear)
        else:
            self._shear = np.zeros((0, 3))
        self._x_build[:] = self._x[:n]
        self._wall_start, self._wall_items = ck.wall_candidates(n, self._x, self._radius, self._frozen,
                                                                self._wall_point, self._wall_normal, self.skin)
        self.rebuilds += 1
        self._list_rows()

    def _sort_rows(self, start_old, partner_old, shear_old):
        """Owned rows reordered by cell (edge 2 r_max + skin; x slowest, z fastest, stable within a cell),
        every per-particle array with them; returns the old list's history (start, partner ids, shear)
        in the new rows. Ghost rows are remade after this, from the new rows."""
        n = self.n
        perm = nk.cell_order(self._x, n, self.lo, self.hi, self.cutoff)
        if perm.shape[0] != n:  # already in order
            return start_old, partner_old, shear_old
        for name in ("_x", "_v", "_omega", "_radius", "_inv_mass", "_frozen", "_ids"):
            arr = getattr(self, name)
            arr[:n] = arr[:n][perm]
        self._mass = self._mass[perm]
        self.f, self.tq = self.f[perm], self.tq[perm]
        if self._f_ext is not None:
            self._f_ext, self._t_ext = self._f_ext[perm], self._t_ext[perm]
        if self.predict_velocity:
            self._v_half, self._w_half = self._v_half[perm], self._w_half[perm]
        if self._wall_shear.shape[1]:
            self._wall_shear = np.ascontiguousarray(self._wall_shear[:, perm])
        for name, a in self.carried.items():
            if a.shape[0] != n:
                raise ValueError(f"DEM.carried[{name!r}] has {a.shape[0]} rows, not n = {n}")
            self.carried[name] = a[perm]
        self.sorts += 1
        if partner_old is None:
            return start_old, partner_old, shear_old
        seg = np.diff(start_old)[perm]
        start = np.zeros(n + 1, np.int64)
        np.cumsum(seg, out=start[1:])
        entries = np.repeat(start_old[:-1][perm] - start[:-1], seg) + np.arange(start[n])
        return start, partner_old[entries], shear_old[entries]

    # ---------------------------------------------------------------- time step
    # Hooks of the time loop that an MPI subdomain (decomposition.DistributedDEM) replaces: the rebuild
    # decision (there: the largest displacement over all ranks) and the per-step ghost refresh (there:
    # the halo exchange with the neighbouring ranks, then the periodic images).
    def _must_rebuild(self, dmax2) -> bool:
        return dmax2 > 0.25 * self.skin * self.skin

    def _update_ghosts(self):
        nk.update_ghosts(self._x, self._v, self._omega, self.n, self.ng, self._src, self._shift)

    def _refresh_images(self):
        """The ghost rows set to the owned rows' current state (local)."""
        nk.update_ghosts(self._x, self._v, self._omega, self.n, self.ng, self._src, self._shift)

    def refresh_ghosts(self):
        """Every ghost row set to its owner's current state (collective for an MPI subdomain)."""
        self._update_ghosts()

    def _external(self):
        """(f_ext, t_ext, has_ext) as the kernels take them."""
        if self._f_ext is None:
            return _EMPTY3, _EMPTY3, False
        return self._f_ext, self._t_ext, True

    @property
    def _nchunks(self) -> int:
        """Chunks of rows the pair kernel splits the list into (1: the serial kernel)."""
        return REPRODUCIBLE_CHUNKS if self.reproducible else max(self.threads, 1)

    def _reset_forces(self):
        ck.body_forces(self.n, self._inv_mass, self._frozen, self.gravity, *self._external(), self.f, self.tq)

    def _list_rows(self):
        """What the pair kernel derives from the Verlet list: the row of each entry (_rowbuf) and the rows
        of each thread's chunk (_bounds)."""
        self._rowbuf = nk.entry_rows(self._start)
        self._rows_at = self.rebuilds
        self._bounds = np.searchsorted(self._start, np.linspace(0, self._nbr.shape[0], self._nchunks + 1))
        self._bounds[0], self._bounds[-1] = 0, self.n

    def _compute_forces(self, history_dt=None):
        """Contact forces added to f, tq (which hold gravity and the external forces already); the
        tangential history advances by v_t history_dt (default dt)."""
        if self._rows_at != self.rebuilds or self._rowbuf.shape != self._nbr.shape:
            self._list_rows()  # a subclass's _rebuild (decomposition.DistributedDEM) made a new list
        c = self.contact
        n = self.n
        dt = self.dt if history_dt is None else history_dt
        args = (n, self._x, self._v, self._omega, self._radius, self._inv_mass, self._frozen, self._start,
                self._nbr, self._rowbuf, self._shear, self._kn, self._kt, self._zeta, c.tangential_damping_ratio,
                c.friction, dt, self.tangential, self._inv_mass_mono, self._law)
        if self._nchunks > 1:
            ck.pair_forces_threaded(self._bounds, *args, self.f, self.tq, self._fbuf, self._tbuf)
            ck.reduce_buffers(self._fbuf, self._tbuf, self.f, self.tq, n)
        else:
            ck.pair_forces_rows(0, n, *args, self.f, self.tq)

    def _add_wall_forces(self, history_dt=None):
        """Wall contact forces added to f, tq; the history advances by v_t history_dt (default dt)."""
        if len(self.walls):
            c = self.contact
            ck.wall_forces(self._x, self._v, self._omega, self._radius, self._inv_mass, self._wall_point,
                           self._wall_normal, self._wall_start, self._wall_items, self._wall_shear, self._kn,
                           self._kt, self._zeta, c.tangential_damping_ratio, c.mu_wall,
                           self.dt if history_dt is None else history_dt, self.tangential, self._law, self.f,
                           self.tq)

    def _integration_state(self):
        return (self.n, self.dt, self._x, self._v, self._omega, self.f, self.tq, self._inv_mass, self._radius,
                self._frozen, self._x_build, self._v_half, self._w_half, self.predict_velocity, self.gravity,
                self._mass, *self._external())

    def step(self):
        """Advance one time step dt (velocity Verlet, LAMMPS nve/sphere order)."""
        self.run(1)

    def run(self, nsteps: int):
        """Advance nsteps time steps dt.

        Each step: half kick and drift; ghosts refreshed (or the list rebuilt once a grain has moved more
        than half the skin); contact and wall forces; second half kick. The second half kick of a step
        and the first of the next share one pass over the particles.
        """
        nsteps = int(nsteps)
        if nsteps <= 0:
            return
        if self.threads > 1:
            numba.set_num_threads(self.threads)
        if self.profile or not self._own_loop_hooks() or self.n > COMPILED_LOOP_MAX_N:
            self._run_python(nsteps)
        else:
            self._run_compiled(nsteps)

    def _own_loop_hooks(self) -> bool:
        """Whether the rebuild decision and the ghost refresh are this class's (the compiled loop does
        them itself; an MPI subdomain's need its Python hooks every step)."""
        cls = type(self)
        return cls._must_rebuild is DEM._must_rebuild and cls._update_ghosts is DEM._update_ghosts

    def _run_compiled(self, nsteps: int):
        """run() with the steps between two list rebuilds inside one compiled loop (integrate.run_serial
        or run_threaded): the same floating-point operations as the Python loop, without its fixed cost
        per step (about 25 us of dispatch and timers). Timed as phases "neighbor" and "loop"."""
        tm = self.timers
        t0 = time.perf_counter()
        t_list = 0.0
        dmax2 = ik.initial_integrate(*self._integration_state())
        rebuild_d2 = 0.25 * self.skin * self.skin
        done = 0
        while done < nsteps:
            fresh = self._must_rebuild(dmax2)
            if fresh:
                t1 = time.perf_counter()
                self._rebuild()
                t_list += time.perf_counter() - t1
            if self._rows_at != self.rebuilds or self._rowbuf.shape != self._nbr.shape:
                self._list_rows()
            c = self.contact
            tail = (self._start, self._nbr, self._rowbuf, self._shear, self._kn, self._kt, self._zeta,
                    c.tangential_damping_ratio, c.friction, self.tangential, self._inv_mass_mono, self._law)
            walls = (self._wall_point, self._wall_normal, self._wall_start, self._wall_items, self._wall_shear,
                     c.mu_wall)
            head = (nsteps - done, rebuild_d2, fresh)
            ghosts = (self.n, self.ng, self._src, self._shift)
            state = self._integration_state()[1:]
            if self._nchunks == 1:
                steps, dmax2 = ik.run_serial(*head, *ghosts, *state, *tail, *walls, self.fuse)
            else:
                steps, dmax2 = ik.run_threaded(*head, self._nchunks, *ghosts, *state, self._bounds, *tail,
                                               self._fbuf, self._tbuf, *walls)
            done += steps
            for _ in range(steps):
                self.time += self.dt  # as the Python loop adds it, step by step
            self.nsteps += steps
        tm["neighbor"] += t_list
        tm["loop"] += time.perf_counter() - t0 - t_list

    def _run_python(self, nsteps: int):
        tm = self.timers
        state = self._integration_state()
        t0 = time.perf_counter()
        dmax2 = ik.initial_integrate(*state)
        tm["integrate"] += time.perf_counter() - t0
        for s in range(nsteps):
            rebuild = self._must_rebuild(dmax2)
            t1 = time.perf_counter()
            if rebuild:
                self._rebuild()
                state = self._integration_state()  # rows may have been reallocated for more ghosts
                t2 = time.perf_counter()
                tm["neighbor"] += t2 - t1
            else:
                self._update_ghosts()
                t2 = time.perf_counter()
                tm["ghosts"] += t2 - t1
            self._compute_forces()
            t3 = time.perf_counter()
            self._add_wall_forces()
            t4 = time.perf_counter()
            if s < nsteps - 1 and self.threads > 1:
                dmax2 = ik.final_then_initial_threaded(self.threads, *state)
            elif s < nsteps - 1:
                dmax2 = ik.final_then_initial(*state)
            else:
                ik.final_integrate(self.n, self.dt, self._v, self._omega, self.f, self.tq, self._inv_mass,
                                   self._radius, self._frozen, self._v_half, self._w_half, self.predict_velocity)
            t5 = time.perf_counter()
            tm["force"] += t3 - t2
            tm["wall"] += t4 - t3
            tm["integrate"] += t5 - t4
            self.time += self.dt
            self.nsteps += 1

    # ---------------------------------------------------------------- grains that left the box
    # (fesed.runs.outside: the policies of coupling.outside / dem.outside; between two run() calls, serial)
    def _serial_only(self, what: str) -> None:
        if getattr(self, "comm", None) is not None:
            raise NotImplementedError(f"DEM.{what}: not with a distributed DEM (fesed.runs.outside refuses it)")

    def reflect_particles(self, rows, lo, hi) -> None:
        """Mirror the owned grains ``rows`` back across each face of the box [lo, hi] [m] (3,) they are
        beyond (+-inf: no face) and reverse that velocity component. The jump counts as a displacement
        for the Verlet list (rebuilt at the next step if it exceeds half the skin), as any drift does."""
        self._serial_only("reflect_particles")
        rows = np.asarray(rows, dtype=np.int64)
        x, v = self._x[rows], self._v[rows]
        for a in range(3):
            below, above = x[:, a] < lo[a], x[:, a] > hi[a]
            x[below, a] = 2.0 * lo[a] - x[below, a]
            x[above, a] = 2.0 * hi[a] - x[above, a]
            flip = below | above
            v[flip, a] = -v[flip, a]
            if self.predict_velocity:
                self._v_half[rows[flip], a] = -self._v_half[rows[flip], a]
        self._x[rows], self._v[rows] = x, v

    def freeze_particles(self, rows) -> None:
        """Hold the owned grains ``rows`` where they are: frozen (velocity and spin zero, never integrated
        again, infinitely heavy in contacts); the list is rebuilt (frozen pairs are left out of it)."""
        self._serial_only("freeze_particles")
        rows = np.asarray(rows, dtype=np.int64)
        self._frozen[rows] = True
        self._inv_mass[rows] = 0.0
        self._v[rows] = 0.0
        self._omega[rows] = 0.0
        if self.predict_velocity:
            self._v_half[rows] = 0.0
            self._w_half[rows] = 0.0
        self._rebuild()

    def remove_particles(self, rows) -> np.ndarray:
        """Take the owned grains ``rows`` out of the engine; returns the mask (N,) of the rows kept (the
        remaining grains keep their order, ids and contact history). Per-grain arrays held outside the
        engine must be cut with the same mask."""
        self._serial_only("remove_particles")
        n = self.n
        keep = np.ones(n, dtype=bool)
        keep[np.asarray(rows, dtype=np.int64)] = False
        m = int(keep.sum())
        history = None
        if self.tangential:
            seg = np.diff(self._start)
            entries = np.repeat(keep, seg)
            start = np.zeros(m + 1, np.int64)
            start[1:] = np.cumsum(seg[keep])
            history = (start, nk.partner_ids(self._nbr, self._ids)[entries], self._shear[entries])
            self._wall_shear = np.ascontiguousarray(self._wall_shear[:, keep])
        for name in ("_x", "_v", "_omega", "_radius", "_inv_mass", "_frozen", "_ids"):
            arr = getattr(self, name)
            arr[:m] = arr[:n][keep]
        self._mass = self._mass[keep]
        self.f, self.tq, self._x_build = self.f[keep], self.tq[keep], self._x_build[keep]
        if self._f_ext is not None:
            self._f_ext, self._t_ext = self._f_ext[keep], self._t_ext[keep]
        if self.predict_velocity:
            self._v_half, self._w_half = self._v_half[keep], self._w_half[keep]
        self.n = m
        self._src = np.zeros(self._cap - m, np.int64)
        self._shift = np.zeros((self._cap - m, 3))
        self._fbuf = np.zeros((self._nchunks - 1, m, 3))
        self._tbuf = np.zeros((self._nchunks - 1, m, 3))
        self._rebuild(history)
        return keep

    # ---------------------------------------------------------------- checkpoint
    # What the next step reads or carries over: rows (owned and ghost), the pending forces of the last
    # step (the next run's first half kick), external loads, the Verlet list with its reference
    # positions, ghost map and contact history, wall candidates, and the counters. Everything else (box,
    # contact law, walls, dt, skin, gravity, masses) comes from the constructor's arguments.
    STATE_ARRAYS = ("_x", "_v", "_omega", "_radius", "_inv_mass", "_frozen", "_ids", "f", "tq", "_f_ext",
                    "_t_ext", "_x_build", "_v_half", "_w_half", "_wall_shear", "_src", "_shift", "_start",
                    "_nbr", "_shear", "_wall_start", "_wall_items")
    STATE_SCALARS = ("n", "ng", "_cap", "time", "nsteps", "rebuilds", "threads")

    def get_state(self) -> dict:
        """Copies of everything :meth:`set_state` needs to continue this engine exactly (name -> array,
        scalar, or None for external loads never used) plus the phase timers."""
        out = {}
        for name in self.STATE_ARRAYS:
            arr = getattr(self, name)
            out[name] = None if arr is None else arr.copy()
        out.update({name: getattr(self, name) for name in self.STATE_SCALARS})
        out["timers"] = dict(self.timers)
        return out

    def set_state(self, state: dict) -> None:
        """Continue from ``get_state()`` of an engine built from the same particles, box, contact law and
        walls (dt and threads may differ). The Verlet list, ghosts, contact history and the pending force
        are taken as saved, so the list is rebuilt at the same steps as in the saved run and, with the
        same dt and threads, the steps that follow are identical bit for bit."""
        n = int(state["n"])
        rows = np.arange(n)
        saved, mine = state["_ids"][:n], self._ids[: self.n]
        if n <= self.n and not np.array_equal(saved, mine[:n]):
            # grains removed (remove_particles) or rows reordered (spatial_sort): this engine's rows by id
            order = np.argsort(mine, kind="stable")
            rows = order[np.minimum(np.searchsorted(mine[order], saved), self.n - 1)]
        if (n > self.n or (n <= self.n and not np.array_equal(mine[rows], saved))
                or not np.array_equal(state["_radius"][:n], self._radius[rows])):
            raise ValueError(f"DEM.set_state: the saved engine has {n} particles of other radii than this "
                             f"one ({self.n}); build the engine from the same scene")
        mass = self._mass[rows]
        self._load_state(state)
        self._mass = mass

    def _load_state(self, state: dict) -> None:
        """set_state without the check (an MPI subdomain's rows differ from the constructor's)."""
        n = self.n = int(state["n"])
        for name in self.STATE_ARRAYS:
            arr = state[name]
            setattr(self, name, None if arr is None else np.array(arr))
        self.ng, self._cap, self.nsteps, self.rebuilds = (int(state[k]) for k in ("ng", "_cap", "nsteps",
                                                                                   "rebuilds"))
        self.time = float(state["time"])
        self.timers.update(state.get("timers", {}))
        # per-thread scratch and row bounds follow from the list and this engine's thread count
        self._fbuf = np.zeros((self._nchunks - 1, n, 3))
        self._tbuf = np.zeros((self._nchunks - 1, n, 3))
        self._list_rows()

    # ---------------------------------------------------------------- views and measurements
    x = property(lambda self: self._x[: self.n], doc="positions [m] (N, 3)")
    v = property(lambda self: self._v[: self.n], doc="velocities [m/s] (N, 3)")
    omega = property(lambda self: self._omega[: self.n], doc="angular velocities [rad/s] (N, 3)")
    radius = property(lambda self: self._radius[: self.n], doc="radii [m] (N,)")
    mass = property(lambda self: self._mass, doc="masses [kg] (N,)")
    frozen = property(lambda self: self._frozen[: self.n], doc="frozen mask (N,)")
    ids = property(lambda self: self._ids[: self.n], doc="particle ids (N,)")
    force = property(lambda self: self.f, doc="total force of the last step [N] (N, 3)")

    @property
    def f_ext(self) -> np.ndarray:
        """External force [N] (N, 3) added every step (the coupling's fluid forces); writable."""
        if self._f_ext is None:
            self._f_ext = np.zeros((self.n, 3))
            self._t_ext = np.zeros((self.n, 3))
        return self._f_ext

    def set_external_force(self, force, torque=None) -> None:
        """Replace the external force [N] (N, 3) (and torque [N m]) from now on, including the first half
        kick of the next step: the stored force of the current step is updated by the difference, as if
        the new load had been present when it was computed (a piecewise-constant coupling force)."""
        force = np.asarray(force, dtype=np.float64).reshape(self.n, 3)
        mobile = ~self.frozen
        self.f[mobile] += force[mobile] - self.f_ext[mobile]
        self._f_ext[:] = force
        if torque is not None:
            torque = np.asarray(torque, dtype=np.float64).reshape(self.n, 3)
            self.tq[mobile] += torque[mobile] - self._t_ext[mobile]
            self._t_ext[:] = torque

    @property
    def t_ext(self) -> np.ndarray:
        """External torque [N m] (N, 3) added every step; writable."""
        self.f_ext  # noqa: B018 (allocates both)
        return self._t_ext
    torque = property(lambda self: self.tq, doc="total torque of the last step [N m] (N, 3)")

    def contact_time(self) -> float:
        """Contact time t_c [s] of the lightest particle pair."""
        return self.t_contact

    def _touch_list(self):
        if self._frozen[: self.n].any():
            return nk.build_half_list(self._x, self._radius, self._frozen, self.n, self.n + self.ng, 0.0,
                                      self.cutoff, True)
        return self._start, self._nbr

    def contact_counts(self) -> np.ndarray:
        """Pair contacts with positive overlap per particle (N,) (wall contacts not counted)."""
        start, nbr = self._touch_list()
        counts = np.zeros(self.n, np.int32)
        ck.count_contacts(self.n, self._x, self._radius, start, nbr, counts)
        return counts

    def contacts(self) -> Contacts:
        """Every touching pair once, with its normal force (spring plus dashpot) and overlap.

        The periodic images are refreshed first: within a step the ghost rows hold the half-step
        velocities, and a pair with a ghost would otherwise report its dashpot with those (the next step
        overwrites the ghost rows anyway). An MPI subdomain refreshes its local images only (this call is
        not collective); :meth:`refresh_ghosts` (collective there) also brings the neighbours' rows."""
        self._refresh_images()
        start, nbr = self._touch_list()
        i, j, fn, ov = ck.contact_list(self.n, self._x, self._v, self._radius, self._inv_mass, self._frozen,
                                       self._ids, self._src, start, nbr, self._kn, self._zeta, self._law)
        return Contacts(i, j, fn, ov)

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy [J] of the mobile particles."""
        m = self.mass
        mob = ~self.frozen
        r = self.radius
        et = 0.5 * np.sum(m[mob] * np.sum(self.v[mob] ** 2, axis=1))
        er = 0.5 * np.sum(0.4 * m[mob] * r[mob] ** 2 * np.sum(self.omega[mob] ** 2, axis=1))
        return float(et + er)

    def momentum(self) -> np.ndarray:
        """Total linear momentum [kg m/s] (3,) of the mobile particles."""
        mob = ~self.frozen
        return (self.mass[mob, None] * self.v[mob]).sum(axis=0)

    def particle_steps_per_second(self) -> float:
        wall = sum(self.timers.values())
        return self.n * self.nsteps / wall if wall > 0 else float("nan")

    def memory_bytes(self) -> dict:
        """Bytes held by the engine's persistent arrays, with per-particle and per-contact figures."""
        rows = sum(getattr(self, a).nbytes for a in ("_x", "_v", "_omega", "_radius", "_inv_mass", "_frozen",
                                                      "_ids", "_src", "_shift"))
        ext = () if self._f_ext is None else (self._f_ext, self._t_ext)
        owned = sum(a.nbytes for a in (self.f, self.tq, *ext, self._x_build, self._v_half, self._w_half,
                                       self._wall_shear, self._fbuf, self._tbuf, self._start))
        lists = self._nbr.nbytes + self._rowbuf.nbytes + self._shear.nbytes
        total = rows + owned + lists
        ncontact = int(self.contact_counts().sum() // 2) if self.n else 0
        return {"total": int(total), "rows": int(rows), "per_particle_arrays": int(owned),
                "neighbor_list": int(lists), "particles": self.n, "ghosts": self.ng,
                "list_entries": int(self._nbr.shape[0]), "contacts": ncontact,
                "bytes_per_particle": total / max(self.n, 1),
                "budget_bytes": 500 * self.n + 64 * ncontact}
