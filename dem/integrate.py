"""Velocity-Verlet integration of translation and rotation, as LAMMPS fix nve/sphere.

    v_h = v_n + dt/2 F_n/m,   x_{n+1} = x_n + dt v_h,   v_{n+1} = v_h + dt/2 F_{n+1}/m

(the same for omega with T/I, I = 2/5 m r^2 for solid spheres). Frozen particles are skipped.

LAMMPS evaluates the dashpot of F_{n+1} with the half-step velocity v_h, which makes the restitution
coefficient first-order accurate in dt (at e = 0.01 and dt = t_c/200 it comes out as 0.0083). With
`predict` the forces see v_h + dt/2 F_n/m instead, a second-order estimate of v_{n+1}; positions and the
update of v are unchanged, so conservative motion is exactly LAMMPS's.

Inside a run the final half kick of one step and the first of the next are done in one pass over the
particles (final_then_initial), with the same floating-point operations as the two separate passes.
"""
from __future__ import annotations

import numba
import numpy as np

from . import contact as ck
from . import neighbor as nk

NB = dict(cache=True, nogil=True)


@numba.njit(inline="always", **NB)
def _initial_one(i, a, b, dt, x, v, omega, f, tq, v_half, w_half, predict, gravity, mass, f_ext, t_ext,
                 has_ext):
    """Half kick (a = dt/2m, b = dt/2I) and drift of mobile particle i, then f, tq reset to gravity plus
    the external loads."""
    for c in range(3):
        dv = a * f[i, c]
        dw = b * tq[i, c]
        v[i, c] += dv
        omega[i, c] += dw
        x[i, c] += dt * v[i, c]
        if predict:
            v_half[i, c] = v[i, c]
            w_half[i, c] = omega[i, c]
            v[i, c] += dv
            omega[i, c] += dw
        f[i, c] = gravity[c] * mass[i]
        tq[i, c] = 0.0
        if has_ext:
            f[i, c] += f_ext[i, c]
            tq[i, c] += t_ext[i, c]


@numba.njit(inline="always", **NB)
def _final_one(i, a, b, v, omega, f, tq, v_half, w_half, predict):
    for c in range(3):
        if predict:
            v[i, c] = v_half[i, c] + a * f[i, c]
            omega[i, c] = w_half[i, c] + b * tq[i, c]
        else:
            v[i, c] += a * f[i, c]
            omega[i, c] += b * tq[i, c]


@numba.njit(inline="always", **NB)
def _moved_sq(i, x, x_build):
    d0 = x[i, 0] - x_build[i, 0]
    d1 = x[i, 1] - x_build[i, 1]
    d2 = x[i, 2] - x_build[i, 2]
    return d0 * d0 + d1 * d1 + d2 * d2


@numba.njit(inline="always", **NB)
def _kicks(i, dt, inv_mass, radius):
    """dt/2m and dt/2I of particle i."""
    a = 0.5 * dt * inv_mass[i]
    return a, a / (0.4 * radius[i] * radius[i])


@numba.njit(inline="always", **NB)
def _clear(i, f, tq):
    for c in range(3):
        f[i, c] = 0.0  # a frozen grain's force is the contact force on it, for output
        tq[i, c] = 0.0


@numba.njit(**NB)
def initial_integrate(n, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build, v_half, w_half, predict,
                      gravity, mass, f_ext, t_ext, has_ext):
    """First half kick and drift; with predict, v and omega then hold the predicted full-step values and
    v_half, w_half the half-step ones. Once used, f and tq are reset to gravity plus the external force
    and torque of the coming force evaluation (in the same pass, to read the arrays once).
    Returns the largest squared displacement since the list build."""
    dmax = 0.0
    for i in range(n):
        if frozen[i]:
            _clear(i, f, tq)
            continue
        a, b = _kicks(i, dt, inv_mass, radius)
        _initial_one(i, a, b, dt, x, v, omega, f, tq, v_half, w_half, predict, gravity, mass, f_ext, t_ext,
                     has_ext)
        dmax = max(dmax, _moved_sq(i, x, x_build))
    return dmax


@numba.njit(**NB)
def final_integrate(n, dt, v, omega, f, tq, inv_mass, radius, frozen, v_half, w_half, predict):
    """Second half kick with the forces of the new positions."""
    for i in range(n):
        if not frozen[i]:
            a, b = _kicks(i, dt, inv_mass, radius)
            _final_one(i, a, b, v, omega, f, tq, v_half, w_half, predict)


@numba.njit(**NB)
def final_then_initial_rows(row0, row1, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build, v_half,
                            w_half, predict, gravity, mass, f_ext, t_ext, has_ext):
    """final_integrate of this step followed by initial_integrate of the next, in one pass over rows
    row0..row1-1; returns their largest squared displacement since the list build."""
    dmax = 0.0
    for i in range(row0, row1):
        if frozen[i]:
            _clear(i, f, tq)
            continue
        a, b = _kicks(i, dt, inv_mass, radius)
        _final_one(i, a, b, v, omega, f, tq, v_half, w_half, predict)
        _initial_one(i, a, b, dt, x, v, omega, f, tq, v_half, w_half, predict, gravity, mass, f_ext, t_ext,
                     has_ext)
        dmax = max(dmax, _moved_sq(i, x, x_build))
    return dmax


@numba.njit(**NB)
def final_then_initial(n, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build, v_half, w_half, predict,
                       gravity, mass, f_ext, t_ext, has_ext):
    """final_integrate of this step followed by initial_integrate of the next, in one pass."""
    return final_then_initial_rows(0, n, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build, v_half,
                                   w_half, predict, gravity, mass, f_ext, t_ext, has_ext)


@numba.njit(parallel=True, **NB)
def final_then_initial_threaded(nchunks, n, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build, v_half,
                                w_half, predict, gravity, mass, f_ext, t_ext, has_ext):
    """final_then_initial over nchunks contiguous blocks of rows, one per thread."""
    dmax = np.zeros(nchunks)
    for c in numba.prange(nchunks):
        dmax[c] = final_then_initial_rows(c * n // nchunks, (c + 1) * n // nchunks, dt, x, v, omega, f, tq,
                                          inv_mass, radius, frozen, x_build, v_half, w_half, predict, gravity,
                                          mass, f_ext, t_ext, has_ext)
    return dmax.max()


@numba.njit(**NB)
def _kick_rows(row0, row1, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build, v_half, w_half, predict,
               gravity, mass, f_ext, t_ext, has_ext, then_initial, dmax):
    """The end of a step for rows row0..row1-1 whose forces are complete: final half kick and, with
    then_initial, the next step's half kick and drift (final_then_initial_rows); returns the running
    largest squared displacement."""
    for i in range(row0, row1):
        if frozen[i]:
            if then_initial:
                _clear(i, f, tq)
            continue
        a, b = _kicks(i, dt, inv_mass, radius)
        _final_one(i, a, b, v, omega, f, tq, v_half, w_half, predict)
        if then_initial:
            _initial_one(i, a, b, dt, x, v, omega, f, tq, v_half, w_half, predict, gravity, mass, f_ext, t_ext,
                         has_ext)
            dmax = max(dmax, _moved_sq(i, x, x_build))
    return dmax


@numba.njit(**NB)
def fused_step(n, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build, v_half, w_half, predict, gravity,
               mass, f_ext, t_ext, has_ext, start, nbr, rowi, shear, kn, kt, zeta, ratio_t, mu, tangential,
               inv_mass_mono, law, wall_point, wall_normal, wall_start, wall_items, wall_shear, mu_wall,
               then_initial, S, P, wall_ptr):
    """Pair forces, wall forces and the end of the step in one pass over the rows (serial; ghosts already
    refreshed). Row i's force is complete once the entries of rows 0..i are done, as the half list holds,
    for owned i, only partners j > i and ghosts; so each block of contacts is followed by the wall
    forces and the kicks of the rows it completed, while their data are still in cache. Every grain's
    force is summed in the same order as pair_forces_rows, wall_forces, final_then_initial in turn
    (bit for bit). Returns the largest squared displacement since the list build (0 without
    then_initial)."""
    for w in range(wall_ptr.shape[0]):
        wall_ptr[w] = wall_start[w]
    dmax = 0.0
    done = 0
    k = start[0]
    k1 = start[n]
    while k < k1:
        k, m = ck.collect_touching(k, k1, x, radius, rowi, nbr, shear, tangential, P)
        if m > 0:
            ck.block_forces(S, P, m, n, x, v, omega, radius, inv_mass, rowi, nbr, shear, kn, kt, zeta, ratio_t,
                            mu, dt, inv_mass_mono, tangential, law, f, tq)
        # rows whose entries all lie before k are complete; the row of entry k - 1 only if it ends there
        row1 = rowi[k - 1] if k < k1 else n
        if k < k1 and start[rowi[k - 1] + 1] <= k:
            row1 = rowi[k - 1] + 1
        if row1 > done:
            ck.wall_forces_upto(row1, wall_ptr, x, v, omega, radius, inv_mass, wall_point, wall_normal,
                                wall_start, wall_items, wall_shear, kn, kt, zeta, ratio_t, mu_wall, dt,
                                tangential, law, f, tq)
            dmax = _kick_rows(done, row1, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build, v_half,
                              w_half, predict, gravity, mass, f_ext, t_ext, has_ext, then_initial, dmax)
            done = row1
    if done < n:
        ck.wall_forces_upto(n, wall_ptr, x, v, omega, radius, inv_mass, wall_point, wall_normal, wall_start,
                            wall_items, wall_shear, kn, kt, zeta, ratio_t, mu_wall, dt, tangential, law, f, tq)
        dmax = _kick_rows(done, n, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build, v_half, w_half,
                          predict, gravity, mass, f_ext, t_ext, has_ext, then_initial, dmax)
    return dmax


@numba.njit(**NB)
def run_serial(nsteps, rebuild_d2, fresh, n, ng, src, shift, dt, x, v, omega, f, tq, inv_mass, radius, frozen,
               x_build, v_half, w_half, predict, gravity, mass, f_ext, t_ext, has_ext, start, nbr, rowi, shear, kn,
               kt, zeta, ratio_t, mu, tangential, inv_mass_mono, law, wall_point, wall_normal, wall_start,
               wall_items, wall_shear, mu_wall, fuse):
    """Up to nsteps steps of the serial engine (ghost refresh, then fused_step), the first half kick of
    the first step already done; fresh: the list was just rebuilt (ghosts current). Stops early after a
    step at whose end a grain has moved more than allowed (squared displacement > rebuild_d2), so that the
    caller rebuilds the list. Returns (steps done, largest squared displacement)."""
    S = np.empty(ck.NFIELD * ck.BLOCK)
    P = np.empty(3 * ck.BLOCK, np.uint64)
    wall_ptr = np.empty(wall_start.shape[0] - 1, np.int64)
    for s in range(nsteps):
        if s > 0 or not fresh:
            nk.update_ghosts(x, v, omega, n, ng, src, shift)
        then_initial = s < nsteps - 1
        if fuse:
            dmax = fused_step(n, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build, v_half, w_half,
                              predict, gravity, mass, f_ext, t_ext, has_ext, start, nbr, rowi, shear, kn, kt, zeta,
                              ratio_t, mu, tangential, inv_mass_mono, law, wall_point, wall_normal, wall_start,
                              wall_items, wall_shear, mu_wall, then_initial, S, P, wall_ptr)
        else:
            ck.pair_forces_rows(0, n, n, x, v, omega, radius, inv_mass, frozen, start, nbr, rowi, shear, kn, kt,
                                zeta, ratio_t, mu, dt, tangential, inv_mass_mono, law, f, tq)
            ck.wall_forces(x, v, omega, radius, inv_mass, wall_point, wall_normal, wall_start, wall_items,
                           wall_shear, kn, kt, zeta, ratio_t, mu_wall, dt, tangential, law, f, tq)
            if then_initial:
                dmax = final_then_initial_rows(0, n, dt, x, v, omega, f, tq, inv_mass, radius, frozen, x_build,
                                               v_half, w_half, predict, gravity, mass, f_ext, t_ext, has_ext)
            else:
                final_integrate(n, dt, v, omega, f, tq, inv_mass, radius, frozen, v_half, w_half, predict)
                dmax = 0.0
        if then_initial and dmax > rebuild_d2:
            return s + 1, dmax
    return nsteps, 0.0


@numba.njit(**NB)
def run_threaded(nsteps, rebuild_d2, fresh, nchunks, n, ng, src, shift, dt, x, v, omega, f, tq, inv_mass, radius,
                 frozen, x_build, v_half, w_half, predict, gravity, mass, f_ext, t_ext, has_ext, bounds, start,
                 nbr, rowi, shear, kn, kt, zeta, ratio_t, mu, tangential, inv_mass_mono, law, fbuf, tbuf,
                 wall_point, wall_normal, wall_start, wall_items, wall_shear, mu_wall):
    """run_serial with the threaded kernels of the Python loop (pair forces over the chunks of bounds,
    buffers reduced in chunk order, wall forces, the threaded kicks)."""
    for s in range(nsteps):
        if s > 0 or not fresh:
            nk.update_ghosts(x, v, omega, n, ng, src, shift)
        ck.pair_forces_threaded(bounds, n, x, v, omega, radius, inv_mass, frozen, start, nbr, rowi, shear, kn,
                                kt, zeta, ratio_t, mu, dt, tangential, inv_mass_mono, law, f, tq, fbuf, tbuf)
        ck.reduce_buffers(fbuf, tbuf, f, tq, n)
        ck.wall_forces(x, v, omega, radius, inv_mass, wall_point, wall_normal, wall_start, wall_items,
                       wall_shear, kn, kt, zeta, ratio_t, mu_wall, dt, tangential, law, f, tq)
        if s < nsteps - 1:
            dmax = final_then_initial_threaded(nchunks, n, dt, x, v, omega, f, tq, inv_mass, radius, frozen,
                                               x_build, v_half, w_half, predict, gravity, mass, f_ext, t_ext,
                                               has_ext)
            if dmax > rebuild_d2:
                return s + 1, dmax
        else:
            final_integrate(n, dt, v, omega, f, tq, inv_mass, radius, frozen, v_half, w_half, predict)
    return nsteps, 0.0

