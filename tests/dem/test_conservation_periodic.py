"""Momentum conservation, periodic ghosts and the Verlet list against brute force."""
import math

import numpy as np
import pytest

from fesed.dem import DEM, ContactParams, contact_time
from fesed.dem import neighbor as nk

D = 2.7e-4
RHO = 2650.0
KN = 20.0
MASS = RHO * math.pi / 6 * D**3
DT = contact_time(KN, MASS / 2, 0.3) / 100


def random_cluster(n, seed, spread=3.5 * D, speed=0.3):
    rng = np.random.default_rng(seed)
    x = []
    while len(x) < n:
        p = rng.uniform(0, spread, 3)
        if all(np.linalg.norm(p - q) > 0.98 * D for q in x):
            x.append(p)
    x = np.array(x)
    v = rng.normal(0, speed, x.shape)
    # converging so that the grains collide many times
    v -= 0.5 * (x - x.mean(axis=0)) / spread
    w = rng.normal(0, speed / D, x.shape)
    r = D / 2 * rng.uniform(0.8, 1.2, n)  # polydisperse
    return x, v, w, r


def test_isolated_cluster_conserves_momentum_to_round_off():
    x, v, w, r = random_cluster(30, 1)
    dem = DEM(x, r, RHO, (-1, -1, -1), (1, 1, 1), contact=ContactParams(KN, 0.3, 0.5), dt=DT, skin=0.2 * D,
              v=v, omega=w)
    p0 = dem.momentum()
    scale = np.sum(dem.mass * np.linalg.norm(dem.v, axis=1))
    touched = 0
    for _ in range(40):
        dem.run(50)
        touched += len(dem.contacts().i)
    assert touched > 100
    np.testing.assert_allclose(dem.momentum(), p0, rtol=0, atol=1e-13 * scale)


def pressed_pair(lo, hi, periodic, drift):
    """Two grains pressed together by external forces, sliding over each other with friction and
    drifting together; returns the DEM."""
    push = 3e-3 * KN * D  # N, holds them at an overlap of 0.3% of d
    n = np.array([0.4, 0.88, 0.1]) / np.linalg.norm([0.4, 0.88, 0.1])
    x0 = np.asarray(lo) + 0.25 * (np.asarray(hi) - np.asarray(lo))
    x = np.array([x0, x0 + (D - push / KN) * n])
    v = np.array([drift + [0.0, 0.0, 0.02], drift + [0.0, 0.0, -0.02]])
    dem = DEM(x, D / 2, RHO, lo, hi, periodic, contact=ContactParams(KN, 0.3, 0.4), dt=DT, skin=0.2 * D, v=v)
    press(dem, x[1] - x[0])
    return dem


def press(dem, dx):
    """Central external forces (3e-3 kn d) pulling the pair together along the line of centres dx, and
    equal torques about z on both grains, below the friction limit, that keep the tangential spring
    loaded (a sticking contact that exists only through its history)."""
    n = dx / np.linalg.norm(dx)
    push = 3e-3 * KN * D
    dem.f_ext[0] = push * n
    dem.f_ext[1] = -push * n
    dem.t_ext[:, 2] = 0.3 * 0.4 * push * D / 2


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_crossing_every_periodic_face_keeps_count_and_contact_history(sign):
    """The same pressed, sliding pair in a periodic box (crossing faces on all axes, both ways when
    sign flips) and in an unbounded box: identical relative motion, so the tangential history was
    carried through every wrap and every owned <-> ghost switch."""
    drift = sign * np.array([0.9, -0.7, 0.5])  # m/s
    L = 3.0 * D
    per = pressed_pair((0, 0, 0), (L, L, L), (True, True, True), drift)
    ref = pressed_pair((0, 0, 0), (L, L, L), (False, False, False), drift)
    ref.lo[:] = -1.0
    ref.hi[:] = 1.0
    steps = 4000
    crossings = 0
    prev = per.x.copy()
    for _ in range(steps // 10):
        per.run(10)
        ref.run(10)
        press(per, (per.x[1] - per.x[0] + L / 2) % L - L / 2)
        press(ref, ref.x[1] - ref.x[0])
        crossings += int(np.sum(np.abs(per.x - prev) > L / 2))
        prev = per.x.copy()
        assert per.n == 2 and sorted(per.ids.tolist()) == [0, 1]
        assert np.all((per.x >= per.lo - 0.2 * D) & (per.x < per.hi + 0.2 * D))
    assert crossings >= 6
    dx_per = (per.x[1] - per.x[0] + L / 2) % L - L / 2
    dx_ref = ref.x[1] - ref.x[0]
    np.testing.assert_allclose(dx_per, dx_ref, rtol=0, atol=1e-9 * D)
    np.testing.assert_allclose(per.v, ref.v, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(per.omega, ref.omega, rtol=1e-7, atol=1e-5)
    # the pair really slid and spun: the tangential spring mattered
    assert np.abs(ref.omega).max() > 1.0


def test_verlet_list_matches_brute_force_with_periodic_images():
    rng = np.random.default_rng(7)
    n, L, skin = 400, 12 * D, 0.2 * D
    x = rng.uniform(0, L, (n, 3))
    r = D / 2 * rng.uniform(0.7, 1.3, n)
    dem = DEM(x, r, RHO, (0, 0, 0), (L, L, L), (True, False, True), contact=ContactParams(KN, 0.3, 0.4), dt=DT,
              skin=skin)
    got = set()
    for i in range(n):
        for k in range(dem._start[i], dem._start[i + 1]):
            j = dem._nbr[k]
            got.add((i, int(dem._ids[j])) if j < n or i < dem._ids[j] else (int(dem._ids[j]), i))
    want = set()
    for i in range(n):
        d = x[i] - x
        d[:, 0] -= L * np.round(d[:, 0] / L)
        d[:, 2] -= L * np.round(d[:, 2] / L)
        dist = np.linalg.norm(d, axis=1)
        for j in np.nonzero(dist < r[i] + r + skin)[0]:
            if j > i:
                want.add((i, int(j)))
    assert got == want
    # each owned-ghost pair is listed from both sides
    ghost_pairs = sum(1 for i in range(n) for k in range(dem._start[i], dem._start[i + 1]) if dem._nbr[k] >= n)
    assert ghost_pairs % 2 == 0


def test_list_rebuilt_after_half_skin_and_never_misses_a_contact():
    """Forces with the Verlet list equal forces from a fresh list every step (brute-force reference)."""
    x, v, w, r = random_cluster(40, 5, spread=4 * D, speed=0.5)
    kw = dict(contact=ContactParams(KN, 0.3, 0.0), dt=DT, v=v, omega=w)
    lazy = DEM(x, r, RHO, (0, 0, 0), (4 * D,) * 3, (True, True, True), skin=0.3 * D, **kw)
    eager = DEM(x, r, RHO, (0, 0, 0), (4 * D,) * 3, (True, True, True), skin=1e-9 * D, **kw)
    for _ in range(20):
        lazy.run(25)
        eager.run(25)
    assert lazy.rebuilds > 2
    assert eager.rebuilds > 20 * lazy.rebuilds / 2
    np.testing.assert_allclose(lazy.force, eager.force, rtol=1e-9, atol=1e-12)


def test_two_threads_give_the_serial_forces():
    """The threaded pair kernel (per-thread force buffers) sums the same contacts as the serial one."""
    rng = np.random.default_rng(11)
    L = 8 * D
    g = (np.arange(7) + 0.5) * (L / 7)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + rng.uniform(-0.1, 0.1, (343, 3)) * D
    v = rng.normal(0, 0.2, x.shape)
    kw = dict(contact=ContactParams(KN, 0.3, 0.4), dt=DT, skin=0.2 * D, v=v, gravity=(0, -9.81, 0))
    one = DEM(x, D / 2 * 1.05, RHO, (0, 0, 0), (L,) * 3, (True, True, True), threads=1, **kw)
    two = DEM(x, D / 2 * 1.05, RHO, (0, 0, 0), (L,) * 3, (True, True, True), threads=2, **kw)
    one.run(200)
    two.run(200)
    assert len(one.contacts().i) > 50
    np.testing.assert_allclose(two.x, one.x, rtol=0, atol=1e-12 * D)
    np.testing.assert_allclose(two.force, one.force, rtol=1e-6, atol=1e-9 * KN * D)


def _entry_by_entry(dem):
    """Contact forces, torques and new histories of one force evaluation, computed list entry by list entry
    with the scalar contact law (the blocked, vectorized pair kernel must give the same)."""
    from fesed.dem.contact import spring_dashpot

    law, c, n = spring_dashpot.py_func, dem.contact, dem.n
    x, v, w, r, inv_m = dem._x, dem._v, dem._omega, dem._radius, dem._inv_mass
    f, tq, shear = np.zeros((n, 3)), np.zeros((n, 3)), dem._shear.copy()
    kt, touching, sliding = c.kt_value, 0, 0
    for i in range(n):
        for k in range(dem._start[i], dem._start[i + 1]):
            j = dem._nbr[k]
            d = x[i] - x[j]
            dist, rsum = np.linalg.norm(d), r[i] + r[j]
            if dist >= rsum:
                shear[k] = 0.0
                continue
            touching += 1
            gamma = 2 * c.zeta * math.sqrt(c.kn / (inv_m[i] + inv_m[j]))
            wr = r[i] * w[i] + r[j] * w[j]
            *force, tx, ty, tz, s0, s1, s2 = law(*d, dist, rsum - dist, *(v[i] - v[j]), *wr, gamma, c.kn, kt,
                                                 1 / kt, c.tangential_damping_ratio, c.friction, dem.dt,
                                                 *shear[k], True)
            shear[k] = s0, s1, s2
            fn = np.dot(force, d) / dist
            sliding += np.linalg.norm(force - fn * d / dist) > (1 - 1e-9) * c.friction * abs(fn)
            f[i] += force
            tq[i] -= r[i] * np.array([tx, ty, tz])
            if j < n:
                f[j] -= force
                tq[j] -= r[j] * np.array([tx, ty, tz])
    return f, tq, shear, touching, sliding


@pytest.mark.parametrize("scene", ["big-grain", "mono-lattice"])
def test_blocked_pair_kernel_matches_the_contact_law_entry_by_entry(scene):
    """Rows longer than a block (a big grain touched by 90 small ones), many blocks, periodic images,
    frozen grains, sliding and sticking contacts: every force, torque and history as the scalar law gives."""
    rng = np.random.default_rng(3)
    if scene == "big-grain":  # polydisperse: the dashpot from each pair's masses
        k = np.arange(90) + 0.5
        polar, azim = np.arccos(1 - 2 * k / 90), np.pi * (1 + 5**0.5) * k
        shell = np.stack([np.sin(polar) * np.cos(azim), np.cos(polar), np.sin(polar) * np.sin(azim)], -1)
        centre = np.array([1.0, 6.0, 6.0]) * D  # near the periodic x face: images touch the big grain
        x = np.vstack([centre, centre + 2.97 * D * shell])
        r = np.r_[2.5 * D, np.full(90, D / 2)]
        L = 12 * D
    else:  # one mass: the dashpot's two precomputed values
        L = 6 * 0.98 * D
        g = (np.arange(6) + 0.5) * 0.98 * D
        x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        x += rng.uniform(-0.02, 0.02, x.shape) * D
        r = np.full(216, D / 2)
    frozen = np.zeros(len(x), bool)
    frozen[1:len(x):17] = True
    v = np.where(frozen[:, None], 0.0, rng.normal(0, 0.3, x.shape))
    w = np.where(frozen[:, None], 0.0, rng.normal(0, 0.3 / D, x.shape))
    dem = DEM(x, r, RHO, (0, 0, 0), (L,) * 3, (True, False, True), contact=ContactParams(KN, 0.3, 0.4), dt=DT,
              skin=0.2 * D, v=v, omega=w, frozen=frozen)
    dem.run(3)  # contact histories
    dem.refresh_ghosts()
    f_ref, tq_ref, shear_ref, touching, sliding = _entry_by_entry(dem)
    assert (dem._nbr >= dem.n).any()
    if scene == "big-grain":
        assert touching > 64 and np.diff(dem._start).max() > 64
    else:
        assert touching > 3 * 64
    dem.f[:] = 0.0
    dem.tq[:] = 0.0
    dem._compute_forces()
    fs, ts = np.abs(f_ref).max(), np.abs(tq_ref).max()
    np.testing.assert_allclose(dem.f, f_ref, rtol=0, atol=1e-12 * fs)
    np.testing.assert_allclose(dem.tq, tq_ref, rtol=0, atol=1e-12 * ts)
    np.testing.assert_allclose(dem._shear, shear_ref, rtol=0, atol=1e-12 * np.abs(shear_ref).max())
    assert 0 < sliding < touching  # both sides of the Coulomb limit
