"""Binary contacts against the analytic linear spring-dashpot (restitution, contact time, energy)."""
import math

import numpy as np
import pytest

from fesed.dem import DEM, ContactParams, PlaneWall, TimeStepError, contact_time

D = 2.7e-4  # m, medium sand of the paper's Case 1
RHO = 2650.0  # kg/m^3
KN = 20.0  # N/m (Table 1)
MASS = RHO * math.pi / 6 * D**3


def head_on(e, steps_per_tc=200, speed=0.05, friction=0.4):
    """Two equal spheres approaching head-on; returns (restitution, contact time) measured."""
    tc = contact_time(KN, MASS / 2, e)
    dt = tc / steps_per_tc
    x = np.array([[0.0, 0.0, 0.0], [D * 1.05, 0.0, 0.0]])
    v = np.array([[speed, 0, 0], [-speed, 0, 0]])
    dem = DEM(x, D / 2, RHO, (-D, -D, -D), (3 * D, D, D), contact=ContactParams(KN, e, friction), dt=dt,
              skin=0.1 * D, v=v)
    touching = 0
    for _ in range(int(3 * tc / dt) + int(0.05 * D / speed / dt) + 10):
        dem.step()
        gap = dem.x[1, 0] - dem.x[0, 0] - D
        touching += gap < 0
    vrel_after = dem.v[1, 0] - dem.v[0, 0]
    return vrel_after / (2 * speed), touching * dt, tc


@pytest.mark.parametrize("e", [0.01, 0.1, 0.5, 0.9, 1.0])
def test_head_on_restitution_and_contact_time(e):
    e_meas, tc_meas, tc = head_on(e)
    assert e_meas == pytest.approx(e, rel=0.01, abs=1e-4)
    assert tc_meas == pytest.approx(tc, rel=0.01)


def test_energy_conserved_without_damping_and_friction():
    """e = 1, mu = 0: a dense periodic gas keeps its kinetic energy over hundreds of collisions."""
    rng = np.random.default_rng(3)
    a = 1.6 * D
    n_side = 4
    g = np.arange(n_side) * a + 0.5 * a
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    v = rng.normal(0.0, 0.5, x.shape)
    v -= v.mean(axis=0)
    tc = contact_time(KN, MASS / 2, 1.0)
    L = n_side * a
    dem = DEM(x, D / 2, RHO, (0, 0, 0), (L, L, L), (True, True, True), contact=ContactParams(KN, 1.0, 0.0),
              dt=tc / 200, skin=0.2 * D, v=v)
    e0 = dem.kinetic_energy()
    collisions = 0
    prev = set()
    for _ in range(300):
        dem.run(20)
        c = dem.contacts()
        now = set(zip(c.i.tolist(), c.j.tolist()))
        collisions += len(now - prev)
        prev = now
    # compare at an instant without contacts (energy is partly elastic while touching)
    while len(dem.contacts().i):
        dem.step()
    drift = abs(dem.kinetic_energy() - e0) / e0
    assert collisions > 100
    print(f"energy drift {drift:.2e} over {collisions} collisions")
    assert drift / collisions < 1e-6, (drift, collisions)


def test_time_step_guard():
    tc = contact_time(KN, MASS / 2, 0.5)
    kw = dict(contact=ContactParams(KN, 0.5, 0.4), skin=0.1 * D)
    x = np.array([[0.0, 0.0, 0.0]])
    # t_c/20 with the default second-order dashpot velocity, t_c/10 with LAMMPS's half-step one
    with pytest.raises(TimeStepError, match="t_c/20"):
        DEM(x, D / 2, RHO, (-D,) * 3, (D,) * 3, dt=tc / 19, **kw)
    with pytest.warns(UserWarning, match="t_c/50"):
        DEM(x, D / 2, RHO, (-D,) * 3, (D,) * 3, dt=tc / 19, predict_velocity=False, **kw)
    with pytest.raises(TimeStepError, match="t_c/10"):
        DEM(x, D / 2, RHO, (-D,) * 3, (D,) * 3, dt=tc / 9, predict_velocity=False, **kw)
    with pytest.warns(UserWarning, match="t_c/50"):
        DEM(x, D / 2, RHO, (-D,) * 3, (D,) * 3, dt=tc / 30, **kw)


def test_sliding_sphere_decelerates_at_mu_g_then_rolls_at_five_sevenths():
    g, mu, v0 = 9.81, 0.4, 0.1
    tc = contact_time(KN, MASS, 0.5)
    dt = tc / 100
    overlap = MASS * g / KN  # resting overlap under gravity
    x = np.array([[0.0, D / 2 - overlap, 0.0]])
    dem = DEM(x, D / 2, RHO, (-1, -1, -1), (1, 1, 1), contact=ContactParams(KN, 0.5, mu), dt=dt, skin=0.1 * D,
              walls=[PlaneWall((0, 0, 0), (0, 1, 0))], gravity=(0, -g, 0), v=[[v0, 0, 0]])
    t_roll = 2 * v0 / (7 * mu * g)
    ts, vs = [], []
    while dem.time < 1.5 * t_roll:
        dem.step()
        ts.append(dem.time)
        vs.append(dem.v[0, 0])
    ts, vs = np.array(ts), np.array(vs)
    sliding = (ts > 0.1 * t_roll) & (ts < 0.9 * t_roll)
    decel = -np.polyfit(ts[sliding], vs[sliding], 1)[0]
    assert decel == pytest.approx(mu * g, rel=0.01)
    assert vs[-1] == pytest.approx(5 / 7 * v0, rel=0.01)
    # rolling without slip at the end: v = omega_z * r (omega_z < 0 for motion along +x)
    assert -dem.omega[0, 2] * D / 2 == pytest.approx(vs[-1], rel=0.01)


def test_resting_on_frozen_grain_carries_its_weight():
    """A grain on a frozen one: it settles at overlap m g / kn and the contact reports F_n = m g."""
    g = 9.81
    x = np.array([[0.0, 0.0, 0.0], [0.0, D, 0.0]])
    tc = contact_time(KN, MASS / 2, 0.3)
    dem = DEM(x, D / 2, RHO, (-D,) * 3, (D, 3 * D, D), contact=ContactParams(KN, 0.3, 0.4), dt=tc / 50,
              skin=0.1 * D, gravity=(0, -g, 0), frozen=[True, False])
    dem.run(int(20 * tc / dem.dt))
    assert np.all(dem.x[0] == 0.0)
    c = dem.contacts()
    assert len(c.i) == 1
    assert c.overlap[0] == pytest.approx(MASS * g / KN, rel=1e-3)
    fn_on_upper = -c.normal_force[0] if c.i[0] == 0 else c.normal_force[0]
    np.testing.assert_allclose(fn_on_upper, [0, MASS * g, 0], rtol=1e-3, atol=1e-6 * MASS * g)
    assert dem.contact_counts().tolist() == [1, 1]


def test_external_force_acts_from_the_first_half_kick():
    """A force switched on between runs gives exactly F dt / m per step to a free grain (no half-step lag)."""
    x = np.array([[0.0, 0.0, 0.0]])
    dt = contact_time(KN, MASS / 2, 0.5) / 100
    dem = DEM(x, D / 2, RHO, (-1,) * 3, (1,) * 3, contact=ContactParams(KN, 0.5, 0.4), dt=dt, skin=0.1 * D)
    dem.run(3)
    F = np.array([[1e-7, -2e-7, 0.0]])
    dem.set_external_force(F)
    dem.run(10)
    np.testing.assert_allclose(dem.v[0], 10 * dt * F[0] / MASS, rtol=1e-12)
