"""Force kernels of the linear spring-dashpot contact with tangential history (eq. 1; LAMMPS
gran/hooke/history, Cundall & Strack 1979).

    F_n = k_n delta n - gamma_n v_n                        (normal, delta = r_i + r_j - |x_i - x_j|)
    F_t = -k_t xi - gamma_t v_t,  |F_t| <= mu |F_n|       (tangential, xi: spring history)

gamma_n = 2 zeta sqrt(k_n m_eff) follows the restitution coefficient pair by pair (params.py);
gamma_t = ratio * gamma_n. A frozen particle is infinitely heavy: the engine stores inv_mass = 0 for it,
so m_eff is the mass of the mobile partner.
The history xi is rotated into the current contact plane each step, keeping its length, so the spring
follows the pair as it rolls; when Coulomb's limit is hit it is shortened to the length that the
limit force corresponds to.

Hertz-Mindlin (law HERTZ, LAMMPS gran/hertz/history; hertz.py) is the same law with its coefficients
scaled contact by contact by a = sqrt(R* delta): k_n a, k_t a (k_n = 4/3 E*, k_t = 8 G*) and the
dashpot a m_eff gamma_n; the kernels take the law as an integer (params.LINEAR, HERTZ) and branch once per
block of contacts, so the linear law runs the same instructions as before.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .params import HERTZ

NB = dict(cache=True, nogil=True)
# Fast-math without the no-NaN/no-Inf assumptions, so that a blow-up still propagates as NaN to the
# checks above the kernels; the contact tests (restitution, energy, momentum, sliding) run these kernels.
FAST = dict(NB, fastmath=True, error_model="numpy")


@numba.njit(inline="always", **FAST)
def spring_dashpot(d0, d1, d2, r, overlap, vr0, vr1, vr2, wr0, wr1, wr2, gamma_n, kn, kt, kt_inv, ratio_t, mu,
                   dt, s0, s1, s2, tangential):
    """Force on particle i from the contact: (fx, fy, fz, tx, ty, tz, s0, s1, s2), torque t = n x F_t, and
    the contact's tangential displacement (s0, s1, s2) updated from the one passed in.

    (d0, d1, d2) = x_i - x_j (or centre minus wall point) of length r; vr = v_i - v_j; wr = r_i omega_i +
    r_j omega_j; gamma_n: normal dashpot [kg/s]; kt_inv = 1 / kt (0 for kt = 0). The torque on particle i
    is -r_i * t and on particle j -r_j * t. Branch-free (selects), so that a loop over contacts vectorizes.
    """
    rinv = 1.0 / r
    n0 = d0 * rinv
    n1 = d1 * rinv
    n2 = d2 * rinv
    vn = vr0 * n0 + vr1 * n1 + vr2 * n2
    fn = kn * overlap - gamma_n * vn
    fx = fn * n0
    fy = fn * n1
    fz = fn * n2
    if not tangential:
        return fx, fy, fz, 0.0, 0.0, 0.0, s0, s1, s2
    # relative velocity at the contact point, tangential part: v_r - v_n n - (r_i w_i + r_j w_j) x n
    vt0 = vr0 - vn * n0 - (wr1 * n2 - wr2 * n1)
    vt1 = vr1 - vn * n1 - (wr2 * n0 - wr0 * n2)
    vt2 = vr2 - vn * n2 - (wr0 * n1 - wr1 * n0)
    # keep the stored spring in the current tangent plane as the pair rotates (projection, as LAMMPS
    # gran/hooke/history; restoring the length costs 15% of the kernel for a second-order effect)
    sn = s0 * n0 + s1 * n1 + s2 * n2
    s0 -= sn * n0
    s1 -= sn * n1
    s2 -= sn * n2
    s0 += vt0 * dt
    s1 += vt1 * dt
    s2 += vt2 * dt
    gamma_t = ratio_t * gamma_n
    ft0 = -(kt * s0 + gamma_t * vt0)
    ft1 = -(kt * s1 + gamma_t * vt1)
    ft2 = -(kt * s2 + gamma_t * vt2)
    ft_sq = ft0 * ft0 + ft1 * ft1 + ft2 * ft2
    fmax = mu * abs(fn)
    slide = ft_sq > fmax * fmax  # Coulomb's limit (ft_sq > 0 then)
    c = fmax / math.sqrt(ft_sq if slide else 1.0)
    c = c if slide else 1.0
    ft0 *= c
    ft1 *= c
    ft2 *= c
    # sliding: the spring length consistent with the sliding force, -k_t xi - gamma_t v_t = F_t
    reset = slide & (kt > 0.0)
    s0 = -(ft0 + gamma_t * vt0) * kt_inv if reset else s0
    s1 = -(ft1 + gamma_t * vt1) * kt_inv if reset else s1
    s2 = -(ft2 + gamma_t * vt2) * kt_inv if reset else s2
    tx = n1 * ft2 - n2 * ft1
    ty = n2 * ft0 - n0 * ft2
    tz = n0 * ft1 - n1 * ft0
    return fx + ft0, fy + ft1, fz + ft2, tx, ty, tz, s0, s1, s2


# The pair kernel works on blocks of BLOCK touching list entries: pass 1 over the entries collects them,
# the block is gathered into one flat structure-of-arrays scratch, the contact law runs over the whole block
# as one branch-free loop of fixed length, which LLVM vectorizes (the square roots and divisions were the
# bottleneck of the scalar loop), and the forces are scattered back. Padding lanes repeat lane 0, so every
# contact takes the same vector instructions: the two copies of an owned-ghost pair stay exact negatives.
# The scratch is one flat array: LLVM does not vectorize over the rows of a 2-d one (unknown row stride).
BLOCK = 64
(_DX, _DY, _DZ, _RSUM, _RI, _RJ, _GAMMA, _VX, _VY, _VZ, _WX, _WY, _WZ, _SX, _SY, _SZ, _FX, _FY, _FZ,
 _TIX, _TIY, _TIZ, _TJX, _TJY, _TJZ) = (BLOCK * c for c in range(25))
NFIELD = 25
_GATHERED = 16  # fields _DX.._SZ are the law's inputs


@numba.njit(inline="always", **FAST)
def _store_torque_history(S, q, ri, rj, tx, ty, tz, s0, s1, s2):
    """Write back entry q's torques -r_i t, -r_j t (t = n x F_t [N]) and its updated tangential
    displacement (s0, s1, s2) [m], shared by the laws with a tangential spring."""
    S[_TIX + q] = -ri * tx
    S[_TIY + q] = -ri * ty
    S[_TIZ + q] = -ri * tz
    S[_TJX + q] = -rj * tx
    S[_TJY + q] = -rj * ty
    S[_TJZ + q] = -rj * tz
    S[_SX + q] = s0
    S[_SY + q] = s1
    S[_SZ + q] = s2


@numba.njit(**FAST)
def _block_law_tangential(S, kn, kt, kt_inv, ratio_t, mu, dt):
    for q in range(BLOCK):
        d0 = S[_DX + q]
        d1 = S[_DY + q]
        d2 = S[_DZ + q]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        fx, fy, fz, tx, ty, tz, s0, s1, s2 = spring_dashpot(
            d0, d1, d2, r, S[_RSUM + q] - r, S[_VX + q], S[_VY + q], S[_VZ + q], S[_WX + q], S[_WY + q],
            S[_WZ + q], S[_GAMMA + q], kn, kt, kt_inv, ratio_t, mu, dt, S[_SX + q], S[_SY + q], S[_SZ + q],
            True)
        S[_FX + q] = fx
        S[_FY + q] = fy
        S[_FZ + q] = fz
        ri = S[_RI + q]
        rj = S[_RJ + q]
        _store_torque_history(S, q, ri, rj, tx, ty, tz, s0, s1, s2)


@numba.njit(**FAST)
def _block_law_normal(S, kn):
    for q in range(BLOCK):
        d0 = S[_DX + q]
        d1 = S[_DY + q]
        d2 = S[_DZ + q]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        fx, fy, fz, tx, ty, tz, s0, s1, s2 = spring_dashpot(
            d0, d1, d2, r, S[_RSUM + q] - r, S[_VX + q], S[_VY + q], S[_VZ + q], 0.0, 0.0, 0.0, S[_GAMMA + q],
            kn, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)
        S[_FX + q] = fx
        S[_FY + q] = fy
        S[_FZ + q] = fz


@numba.njit(**FAST)
def _block_law_hertz(S, kn, kt, ratio_t, mu, dt, tangential):
    """The Hertz-Mindlin law over the block: spring_dashpot with k_n a, k_t a and the dashpot
    S[_GAMMA] a (S[_GAMMA]: m_eff gamma_n [kg/(m s)]), a = sqrt(R* delta) (LAMMPS's polyhertz)."""
    for q in range(BLOCK):
        d0 = S[_DX + q]
        d1 = S[_DY + q]
        d2 = S[_DZ + q]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        ri = S[_RI + q]
        rj = S[_RJ + q]
        rsum = S[_RSUM + q]
        overlap = rsum - r
        a = math.sqrt(overlap * ri * rj / rsum)
        kt_a = kt * a
        kt_inv = 1.0 / kt_a if kt_a > 0.0 else 0.0
        fx, fy, fz, tx, ty, tz, s0, s1, s2 = spring_dashpot(
            d0, d1, d2, r, overlap, S[_VX + q], S[_VY + q], S[_VZ + q], S[_WX + q], S[_WY + q], S[_WZ + q],
            S[_GAMMA + q] * a, kn * a, kt_a, kt_inv, ratio_t, mu, dt, S[_SX + q], S[_SY + q], S[_SZ + q],
            tangential)
        S[_FX + q] = fx
        S[_FY + q] = fy
        S[_FZ + q] = fz
        if tangential:
            _store_torque_history(S, q, ri, rj, tx, ty, tz, s0, s1, s2)


@numba.njit(**FAST)
def _block_forces(S, P, m, n, x, v, omega, radius, inv_mass, rowi, nbr, shear, kn, kt, kt_inv, ratio_t, mu,
                  dt, c_damp, gamma_pair, gamma_frozen, inv_mass_mono, tangential, law, f, tq):
    """The contact forces of the m (<= BLOCK) list entries P[2 BLOCK:2 BLOCK + m] added into f, tq
    (law HERTZ: c_damp is hertz.py's c_h and inv_mass_mono must be None)."""
    for q in range(m):
        k = P[2 * BLOCK + q]
        i = np.uint64(rowi[k])  # unsigned indices: no negative-index wraparound code
        j = np.uint64(nbr[k])
        P[q] = i
        P[BLOCK + q] = j
        S[_DX + q] = x[i, 0] - x[j, 0]
        S[_DY + q] = x[i, 1] - x[j, 1]
        S[_DZ + q] = x[i, 2] - x[j, 2]
        ri = radius[i]
        rj = radius[j]
        S[_RSUM + q] = ri + rj
        S[_RI + q] = ri
        S[_RJ + q] = rj
        # frozen grains carry inv_mass = 0, so m_eff is the mobile partner's mass for them
        inv_sum = inv_mass[i] + inv_mass[j]
        if inv_mass_mono is None:
            S[_GAMMA + q] = inv_sum
        else:
            S[_GAMMA + q] = gamma_pair if inv_sum > 1.5 * inv_mass_mono else gamma_frozen
        S[_VX + q] = v[i, 0] - v[j, 0]
        S[_VY + q] = v[i, 1] - v[j, 1]
        S[_VZ + q] = v[i, 2] - v[j, 2]
        if tangential:
            S[_WX + q] = ri * omega[i, 0] + rj * omega[j, 0]
            S[_WY + q] = ri * omega[i, 1] + rj * omega[j, 1]
            S[_WZ + q] = ri * omega[i, 2] + rj * omega[j, 2]
            S[_SX + q] = shear[k, 0]
            S[_SY + q] = shear[k, 1]
            S[_SZ + q] = shear[k, 2]
    for c in range(_GATHERED):
        for q in range(m, BLOCK):
            S[c * BLOCK + q] = S[c * BLOCK]
    if law == HERTZ:
        # m_eff gamma_n = c_h (m_eff^2 / R*)^(1/5), S[_GAMMA] holding 1 / m_eff (hertz.pair_damping)
        for q in range(BLOCK):
            inv_m = S[_GAMMA + q]
            S[_GAMMA + q] = c_damp * (S[_RSUM + q] / (inv_m * inv_m * S[_RI + q] * S[_RJ + q])) ** 0.2
        _block_law_hertz(S, kn, kt, ratio_t, mu, dt, tangential)
    else:
        if inv_mass_mono is None:
            for q in range(BLOCK):
                S[_GAMMA + q] = c_damp / math.sqrt(S[_GAMMA + q])
        if tangential:
            _block_law_tangential(S, kn, kt, kt_inv, ratio_t, mu, dt)
        else:
            _block_law_normal(S, kn)
    nu = np.uint64(n)
    for q in range(m):
        i = P[q]
        j = P[BLOCK + q]
        f[i, 0] += S[_FX + q]
        f[i, 1] += S[_FY + q]
        f[i, 2] += S[_FZ + q]
        if j < nu:
            f[j, 0] -= S[_FX + q]
            f[j, 1] -= S[_FY + q]
            f[j, 2] -= S[_FZ + q]
        if tangential:
            k = P[2 * BLOCK + q]
            shear[k, 0] = S[_SX + q]
            shear[k, 1] = S[_SY + q]
            shear[k, 2] = S[_SZ + q]
            tq[i, 0] += S[_TIX + q]
            tq[i, 1] += S[_TIY + q]
            tq[i, 2] += S[_TIZ + q]
            if j < nu:
                tq[j, 0] += S[_TJX + q]
                tq[j, 1] += S[_TJY + q]
                tq[j, 2] += S[_TJZ + q]


@numba.njit(**FAST)
def pair_forces_rows(row0, row1, n, x, v, omega, radius, inv_mass, frozen, start, nbr, rowi, shear,
                     kn, kt, zeta, ratio_t, mu, dt, tangential, inv_mass_mono, law, f, tq):
    """Add the contact forces of list rows row0..row1-1 into f, tq (owned rows only, newton on for
    owned pairs). Entries out of contact get their history cleared.

    rowi: the row of each list entry (neighbor.entry_rows), so that pass 1 is one flat loop over the
    entries (a loop per row of ~5 entries mispredicts its exit at nearly every row).
    inv_mass_mono: None, or the inverse mass [1/kg] shared by every mobile grain; then the dashpot of a
    pair takes one of two precomputed values instead of a division and a square root per contact (None
    compiles a separate specialisation in which the other branch is pruned).
    law: params.LINEAR (kn, kt [N/m], zeta the damping ratio) or HERTZ (kn = 4/3 E*, kt = 8 G* [Pa], zeta
    the damping prefactor c_h of hertz.py; inv_mass_mono None)."""
    S = np.empty(NFIELD * BLOCK)
    P = np.empty(3 * BLOCK, np.uint64)
    c_damp = zeta if law == HERTZ else 2.0 * zeta * math.sqrt(kn)
    gamma_pair = 0.0
    gamma_frozen = 0.0
    if inv_mass_mono is not None:
        gamma_pair = c_damp * math.sqrt(0.5 / inv_mass_mono)
        gamma_frozen = c_damp * math.sqrt(1.0 / inv_mass_mono)
    kt_inv = 1.0 / kt if kt > 0.0 else 0.0
    # Pass 1, branch-free: collect the touching entries and clear the history of the others. About half
    # the entries of a packed bed touch, so a branch here would be mispredicted half the time.
    k, k1 = start[row0], start[row1]
    while k < k1:
        k, m = collect_touching(k, k1, x, radius, rowi, nbr, shear, tangential, P)
        if m > 0:
            _block_forces(S, P, m, n, x, v, omega, radius, inv_mass, rowi, nbr, shear, kn, kt, kt_inv,
                          ratio_t, mu, dt, c_damp, gamma_pair, gamma_frozen, inv_mass_mono, tangential, law, f,
                          tq)


@numba.njit(**FAST)
def collect_touching(k, k1, x, radius, rowi, nbr, shear, tangential, P):
    """Pass 1 of pair_forces_rows from entry k on: the touching entries go to P[2 BLOCK:], the history of
    the others is cleared, until BLOCK are collected or entry k1 is reached. Returns (next entry, count)."""
    m = 0
    while k < k1 and m < BLOCK:
        i = np.uint64(rowi[k])
        j = np.uint64(nbr[k])
        d0 = x[i, 0] - x[j, 0]
        d1 = x[i, 1] - x[j, 1]
        d2 = x[i, 2] - x[j, 2]
        rsum = radius[i] + radius[j]
        touch = d0 * d0 + d1 * d1 + d2 * d2 < rsum * rsum
        P[2 * BLOCK + m] = k
        m += touch
        if tangential:
            keep = 1.0 if touch else 0.0
            shear[k, 0] *= keep
            shear[k, 1] *= keep
            shear[k, 2] *= keep
        k += 1
    return k, m


@numba.njit(**FAST)
def block_forces(S, P, m, n, x, v, omega, radius, inv_mass, rowi, nbr, shear, kn, kt, zeta, ratio_t, mu, dt,
                 inv_mass_mono, tangential, law, f, tq):
    """_block_forces with the dashpot constants derived here (as pair_forces_rows does once per call)."""
    c_damp = zeta if law == HERTZ else 2.0 * zeta * math.sqrt(kn)
    gamma_pair = 0.0
    gamma_frozen = 0.0
    if inv_mass_mono is not None:
        gamma_pair = c_damp * math.sqrt(0.5 / inv_mass_mono)
        gamma_frozen = c_damp * math.sqrt(1.0 / inv_mass_mono)
    kt_inv = 1.0 / kt if kt > 0.0 else 0.0
    _block_forces(S, P, m, n, x, v, omega, radius, inv_mass, rowi, nbr, shear, kn, kt, kt_inv, ratio_t, mu,
                  dt, c_damp, gamma_pair, gamma_frozen, inv_mass_mono, tangential, law, f, tq)


@numba.njit(parallel=True, **FAST)
def pair_forces_threaded(bounds, n, x, v, omega, radius, inv_mass, frozen, start, nbr, rowi, shear,
                         kn, kt, zeta, ratio_t, mu, dt, tangential, inv_mass_mono, law, f, tq, fbuf, tbuf):
    """pair_forces_rows over chunks of rows, one chunk per thread, each into its own buffer
    (owned partners in another chunk would otherwise be written by two threads). Chunk 0 adds into f,
    tq directly; chunk c > 0 into fbuf[c - 1], tbuf[c - 1], summed afterwards by reduce_buffers."""
    for c in numba.prange(bounds.shape[0] - 1):
        if c == 0:
            pair_forces_rows(bounds[0], bounds[1], n, x, v, omega, radius, inv_mass, frozen, start, nbr, rowi,
                             shear, kn, kt, zeta, ratio_t, mu, dt, tangential, inv_mass_mono, law, f, tq)
        else:
            fb = fbuf[c - 1]
            tb = tbuf[c - 1]
            fb[:] = 0.0
            tb[:] = 0.0
            pair_forces_rows(bounds[c], bounds[c + 1], n, x, v, omega, radius, inv_mass, frozen, start, nbr,
                             rowi, shear, kn, kt, zeta, ratio_t, mu, dt, tangential, inv_mass_mono, law, fb, tb)


@numba.njit(**NB)
def reduce_buffers(fbuf, tbuf, f, tq, n):
    for c in range(fbuf.shape[0]):
        for i in range(n):
            for b in range(3):
                f[i, b] += fbuf[c, i, b]
                tq[i, b] += tbuf[c, i, b]


@numba.njit(**NB)
def wall_candidates(n, x, radius, frozen, wall_point, wall_normal, skin):
    """Per wall (CSR start, items): the mobile grains within r + skin of it, which are the only ones that
    can touch it before the next list build."""
    nw = wall_point.shape[0]
    start = np.zeros(nw + 1, np.int64)
    items = np.empty(nw * n, np.int64)
    m = 0
    for w in range(nw):
        for i in range(n):
            h = ((x[i, 0] - wall_point[w, 0]) * wall_normal[w, 0]
                 + (x[i, 1] - wall_point[w, 1]) * wall_normal[w, 1]
                 + (x[i, 2] - wall_point[w, 2]) * wall_normal[w, 2])
            if h < radius[i] + skin and not frozen[i]:
                items[m] = i
                m += 1
        start[w + 1] = m
    return start, items[:m].copy()


@numba.njit(inline="always", **FAST)
def _wall_contact(i, w, x, v, omega, radius, inv_mass, wall_point, wall_normal, hist, kn, kt, kt_inv, zeta,
                  ratio_t, mu, dt, tangential, law, f, tq):
    """The contact of particle i with wall w added to f, tq (its history hist = wall_shear[w] updated).
    law HERTZ: R* = r_i and m_eff = m_i (LAMMPS fix wall/gran hertz/history); kt_inv is unused there."""
    q0 = wall_normal[w, 0]
    q1 = wall_normal[w, 1]
    q2 = wall_normal[w, 2]
    h = (x[i, 0] - wall_point[w, 0]) * q0 + (x[i, 1] - wall_point[w, 1]) * q1 + (x[i, 2] - wall_point[w, 2]) * q2
    ri = radius[i]
    if h >= ri:
        if tangential:
            hist[i, 0] = 0.0
            hist[i, 1] = 0.0
            hist[i, 2] = 0.0
        return
    if law == HERTZ:
        a = math.sqrt((ri - h) * ri)
        m_i = 1.0 / inv_mass[i]
        gamma_n = zeta * (m_i * m_i / ri) ** 0.2 * a
        kn_c = kn * a
        kt_c = kt * a
        kt_inv_c = 1.0 / kt_c if kt_c > 0.0 else 0.0
    else:
        gamma_n = 2.0 * zeta * math.sqrt(kn / inv_mass[i])
        kn_c = kn
        kt_c = kt
        kt_inv_c = kt_inv
    s0 = s1 = s2 = 0.0
    if tangential:
        s0 = hist[i, 0]
        s1 = hist[i, 1]
        s2 = hist[i, 2]
    fx, fy, fz, tx, ty, tz, s0, s1, s2 = spring_dashpot(
        h * q0, h * q1, h * q2, h, ri - h, v[i, 0], v[i, 1], v[i, 2],
        ri * omega[i, 0], ri * omega[i, 1], ri * omega[i, 2], gamma_n,
        kn_c, kt_c, kt_inv_c, ratio_t, mu, dt, s0, s1, s2, tangential)
    if tangential:
        hist[i, 0] = s0
        hist[i, 1] = s1
        hist[i, 2] = s2
    f[i, 0] += fx
    f[i, 1] += fy
    f[i, 2] += fz
    tq[i, 0] -= ri * tx
    tq[i, 1] -= ri * ty
    tq[i, 2] -= ri * tz


@numba.njit(**FAST)
def wall_forces(x, v, omega, radius, inv_mass, wall_point, wall_normal, wall_start, wall_items, wall_shear,
                kn, kt, zeta, ratio_t, mu, dt, tangential, law, f, tq):
    """Particle-plane contacts with the same law; the wall is fixed and infinitely heavy."""
    kt_inv = 1.0 / kt if kt > 0.0 else 0.0
    for w in range(wall_point.shape[0]):
        hist = wall_shear[w]
        for p in range(wall_start[w], wall_start[w + 1]):
            _wall_contact(wall_items[p], w, x, v, omega, radius, inv_mass, wall_point, wall_normal, hist, kn, kt,
                          kt_inv, zeta, ratio_t, mu, dt, tangential, law, f, tq)


@numba.njit(**FAST)
def wall_forces_upto(row1, ptr, x, v, omega, radius, inv_mass, wall_point, wall_normal, wall_start, wall_items,
                     wall_shear, kn, kt, zeta, ratio_t, mu, dt, tangential, law, f, tq):
    """wall_forces of the candidates in rows below row1 not yet done (ptr[w]: the next candidate of wall
    w, advanced): the fused step adds a grain's wall forces once its pair forces are complete."""
    kt_inv = 1.0 / kt if kt > 0.0 else 0.0
    for w in range(wall_point.shape[0]):
        hist = wall_shear[w]
        p = ptr[w]
        while p < wall_start[w + 1] and wall_items[p] < row1:
            _wall_contact(wall_items[p], w, x, v, omega, radius, inv_mass, wall_point, wall_normal, hist, kn, kt,
                          kt_inv, zeta, ratio_t, mu, dt, tangential, law, f, tq)
            p += 1
        ptr[w] = p


@numba.njit(**NB)
def body_forces(n, inv_mass, frozen, gravity, f_ext, t_ext, has_ext, f, tq):
    """Reset the force accumulators to gravity plus the external (e.g. fluid) force and torque (set-up
    only; in the time loop initial_integrate does this in its own pass)."""
    for i in range(n):
        for b in range(3):
            f[i, b] = 0.0
            tq[i, b] = 0.0
        if frozen[i]:
            continue
        for b in range(3):
            f[i, b] = gravity[b] / inv_mass[i]
            if has_ext:
                f[i, b] += f_ext[i, b]
                tq[i, b] = t_ext[i, b]


@numba.njit(**NB)
def contact_list(n, x, v, radius, inv_mass, frozen, ids, src, start, nbr, kn, zeta, law):
    """Touching pairs of a half list: ids (i, j), normal force on i [N] (3,), overlap [m] (kn, zeta, law as
    pair_forces_rows takes them).

    Each pair is reported once: owned-ghost pairs (listed on both sides) only from the side with the
    smaller id."""
    m = 0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if j >= n and ids[j] < ids[i]:
                continue
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            rsum = radius[i] + radius[j]
            if d0 * d0 + d1 * d1 + d2 * d2 < rsum * rsum:
                m += 1
    pi = np.empty(m, np.int64)
    pj = np.empty(m, np.int64)
    fn_vec = np.empty((m, 3))
    ov = np.empty(m)
    c = 0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if j >= n and ids[j] < ids[i]:
                continue
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            rsum = radius[i] + radius[j]
            rsq = d0 * d0 + d1 * d1 + d2 * d2
            if rsq >= rsum * rsum:
                continue
            r = math.sqrt(rsq)
            n0 = d0 / r
            n1 = d1 / r
            n2 = d2 / r
            inv_sum = inv_mass[i] + inv_mass[j]
            m_eff = 1.0 / inv_sum if inv_sum > 0.0 else 0.0
            vn = (v[i, 0] - v[j, 0]) * n0 + (v[i, 1] - v[j, 1]) * n1 + (v[i, 2] - v[j, 2]) * n2
            if law == HERTZ:
                r_eff = radius[i] * radius[j] / rsum
                a = math.sqrt((rsum - r) * r_eff)
                fn = a * (kn * (rsum - r) - zeta * (m_eff * m_eff / r_eff) ** 0.2 * vn)
            else:
                fn = kn * (rsum - r) - 2.0 * zeta * math.sqrt(kn * m_eff) * vn
            pi[c] = ids[i]
            pj[c] = ids[j]
            fn_vec[c, 0] = fn * n0
            fn_vec[c, 1] = fn * n1
            fn_vec[c, 2] = fn * n2
            ov[c] = rsum - r
            c += 1
    return pi, pj, fn_vec, ov


@numba.njit(**NB)
def count_contacts(n, x, radius, start, nbr, counts):
    """Pair contacts (positive overlap) per owned particle, as LAMMPS compute contact/atom."""
    counts[:] = 0
    for i in range(n):
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            rsum = radius[i] + radius[j]
            if d0 * d0 + d1 * d1 + d2 * d2 < rsum * rsum:
                counts[i] += 1
                if j < n:
                    counts[j] += 1
