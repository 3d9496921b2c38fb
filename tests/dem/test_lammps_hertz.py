"""The Hertz-Mindlin contact law (contact.law = "hertz-mindlin", LAMMPS gran/hertz/history) against Hertz's
analytic collision and against LAMMPS, pair by pair and on the reference settling bed.

1. Head-on, undamped (e = 1): the peak overlap delta_0 = (15 m_eff v^2 / (16 E* sqrt(R*)))^(2/5) and the
   contact time t_c = 2.9432 delta_0 / v (Johnson 1985, ch. 11; fesed.dem.hertz) to 1e-5, and the
   rebound speed to 1e-9. At dt = t_c/2000 the scheme's error is (dt/t_c)^2 ~ 3e-7; a wrong exponent or
   prefactor (a linear spring, 4/3 missing, R* = r) moves these by tens of percent. Damped: the rebound
   at the impact speed equals contact.restitution, and at other speeds follows the viscoelastic
   prediction (e falls with speed), to 1e-4.
2. Oblique impacts (30, 50 degrees 3-D with spin, 75 degrees sliding, head-on undamped) and a grain that
   bounces, slides and rolls on a wall, against LAMMPS gran/hertz/history and fix wall/gran hertz/history
   (lammps_hertz_cases.py): positions, velocities, spins, forces, torques and the history force every
   2 (wall: 50) steps within 1e-9 of each quantity's largest value, as test_lammps_tangential.py; fesed
   with predict_velocity = false does LAMMPS's steps, so only rounding separates them (measured 2e-13 at
   most: lammps_hertz_reference.md). A law differing in k_t (2/7 k_n instead of 8 G*), in the dashpot's
   a factor or in R* misses by percents.
3. The reference bed under Hertz-Mindlin (lammps_hertz_bed.py, 3,100 grains, 45,000 steps): solid fraction
   and mean contacts in the slab within 3 % of LAMMPS's (run alongside where `lmp` is on PATH, and then
   equal to the committed lammps_hertz_bed_reference.json; elsewhere that file).
"""
from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

import lammps_hertz_bed as bed
import lammps_hertz_cases as cases
import lammps_runs as runs

NAMES = [c["name"] for c in cases.CASES]


def _head_on(e, v, steps_per_tc=2000, speed_factor=1.0):
    """Two equal grains of the pair cases closing at v * speed_factor: (gap history, times, DEM, t_c)."""
    from fesed.dem import DEM, ContactParams, hertz

    d, rho = cases.D, cases.RHO
    c = ContactParams(None, e, 0.0, law="hertz-mindlin", youngs_modulus=cases.YOUNG,
                      poisson_ratio=cases.POISSON, impact_speed=v)
    m = rho * math.pi / 6 * d**3
    e_star = hertz.effective_modulus(cases.YOUNG, cases.POISSON)
    u = v * speed_factor
    e_u, t_c = hertz.head_on(e_star, d / 4, m / 2, e, v, u)
    dt = t_c / steps_per_tc
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="DEM time step")
        dem = DEM([[0, 0, 0], [d + 2.5 * u * dt, 0, 0]], d / 2, rho, (-5 * d,) * 3, (5 * d,) * 3, contact=c,
                  dt=dt, skin=0.1 * d, v=[[u / 2, 0, 0], [-u / 2, 0, 0]])
    gaps, times = [], []
    for _ in range(int(1.2 * steps_per_tc)):
        dem.run(1)
        gaps.append(dem.x[1, 0] - dem.x[0, 0] - d)
        times.append(dem.time)
    return np.array(gaps), np.array(times), dem, t_c, e_u, e_star, m


def _crossings(gaps, times):
    """Touch and separation times, interpolated linearly between steps."""
    k0 = np.argmax(gaps < 0)
    k1 = k0 + np.argmax(gaps[k0:] >= 0)
    t_in = times[k0 - 1] + (times[k0] - times[k0 - 1]) * gaps[k0 - 1] / (gaps[k0 - 1] - gaps[k0])
    t_out = times[k1 - 1] + (times[k1] - times[k1 - 1]) * -gaps[k1 - 1] / (gaps[k1] - gaps[k1 - 1])
    return t_in, t_out


def test_head_on_undamped_matches_hertz():
    from fesed.dem import hertz

    v = 0.2
    gaps, times, dem, t_c, _, e_star, m = _head_on(1.0, v)
    delta0 = hertz.peak_overlap(e_star, cases.D / 4, m / 2, v)
    t_c_johnson = 2.868 * ((m / 2) ** 2 / (cases.D / 4 * e_star**2 * v)) ** 0.2
    assert t_c == pytest.approx(t_c_johnson, rel=2e-4)  # the textbook constant 2.868 has 4 digits
    t_in, t_out = _crossings(gaps, times)
    peak = -gaps.min()
    print(f"t_c/analytic - 1 = {(t_out - t_in) / t_c - 1:.1e}, "
          f"peak overlap/analytic - 1 = {peak / delta0 - 1:.1e}")
    assert t_out - t_in == pytest.approx(t_c, rel=1e-5)
    assert peak == pytest.approx(delta0, rel=1e-5)
    assert dem.v[1, 0] - dem.v[0, 0] == pytest.approx(v, rel=1e-9)


def test_static_overlap_force_is_hertz():
    """Grains at rest, overlapping each other (R* = r/2) and a wall (R* = r) by 1 % of d: the set-up
    force and DEM.contacts() give Hertz's 4/3 E* sqrt(R*) delta^(3/2) (the dashpot sees v = 0)."""
    from fesed.dem import DEM, ContactParams, PlaneWall, hertz

    d, rho, ov = cases.D, cases.RHO, 0.01 * cases.D
    c = ContactParams(None, 0.5, 0.4, law="hertz-mindlin", youngs_modulus=cases.YOUNG,
                      poisson_ratio=cases.POISSON, impact_speed=0.2)
    e_star = hertz.effective_modulus(cases.YOUNG, cases.POISSON)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="DEM time step")
        dem = DEM([[0, 3 * d, 0], [d - ov, 3 * d, 0], [0, d / 2 - ov, 3 * d]], d / 2, rho, (-5 * d, 0, -5 * d),
                  (5 * d, 5 * d, 5 * d), contact=c, dt=1e-7, skin=0.1 * d,
                  walls=[PlaneWall((0, 0, 0), (0, 1, 0))])
    f_pair = 4 / 3 * e_star * math.sqrt(d / 4) * ov**1.5
    f_wall = 4 / 3 * e_star * math.sqrt(d / 2) * ov**1.5
    assert dem.force[0] == pytest.approx([-f_pair, 0, 0], rel=1e-12)
    assert dem.force[1] == pytest.approx([f_pair, 0, 0], rel=1e-12)
    assert dem.force[2] == pytest.approx([0, f_wall, 0], rel=1e-12)
    contacts = dem.contacts()
    assert len(contacts.i) == 1
    assert np.linalg.norm(contacts.normal_force[0]) == pytest.approx(f_pair, rel=1e-12)


@pytest.mark.parametrize("e, speed_factor", [(0.5, 1.0), (0.5, 0.25), (0.5, 4.0), (0.1, 1.0)])
def test_head_on_damped_restitution(e, speed_factor):
    """At the impact speed the rebound is contact.restitution; slower impacts rebound more, as the
    viscoelastic collision predicts (hertz.head_on)."""
    v = 0.2
    gaps, times, dem, t_c, e_u, _, _ = _head_on(e, v, speed_factor=speed_factor)
    t_in, t_out = _crossings(gaps, times)
    u = v * speed_factor
    e_measured = (dem.v[1, 0] - dem.v[0, 0]) / u
    print(f"e = {e} at {v} m/s; at {u} m/s: measured {e_measured:.6f}, predicted {e_u:.6f}")
    if speed_factor == 1.0:
        assert e_u == pytest.approx(e, rel=1e-8)
    assert e_measured == pytest.approx(e_u, rel=1e-4)
    assert t_out - t_in == pytest.approx(t_c, rel=1e-4)
    if speed_factor < 1.0:
        assert e_u > e + 0.05
    if speed_factor > 1.0:
        assert e_u < e - 0.05


# ------------------------------------------------------------------------------------- pairs vs LAMMPS
@pytest.fixture(scope="module")
def live_lammps(tmp_path_factory, lmp):
    return runs.live_runner(cases, tmp_path_factory, lmp, "test_hertz_matches_committed_lammps_reference")


def assert_same_trajectory(ours, ref, name):
    # a quantity LAMMPS has identically zero (the head-on case's spin and tangential force) is compared
    # on the scale of the one it derives from
    floor = {"omega": np.abs(ref["v"]).max() / cases.D, "torque": np.abs(ref["f"]).max() * cases.D,
             "ft_hist": np.abs(ref["f"]).max()}
    runs.assert_same_trajectory(ours, ref, name, floor)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("via", ["engine", "scene"])
def test_hertz_matches_committed_lammps_reference(name, via):
    assert_same_trajectory(cases.run_fesed(cases.case(name), via), cases.load_reference(name), name)


@pytest.mark.parametrize("name", NAMES)
def test_committed_hertz_reference_is_what_lammps_gives(name, live_lammps):
    ref, live = cases.load_reference(name), live_lammps(name)
    for key in live:
        np.testing.assert_array_equal(live[key], ref[key], err_msg=f"{name}: {key}")


@pytest.mark.parametrize("name, sliding", [("hertz-oblique-30", False), ("hertz-oblique-75-sliding", True)])
def test_hertz_cases_cover_sticking_and_sliding(name, sliding):
    """Beyond Walton's angle the pair slides on Coulomb's cone through the contact; at 30 degrees it
    sticks for part of it (the Mindlin spring holds)."""
    c = cases.case(name)
    q = cases.run_fesed(c, "engine", every=1)
    d = q["x"][:, 0] - q["x"][:, 1]
    dist = np.linalg.norm(d, axis=1)
    touch = dist < cases.D
    n = d[touch] / dist[touch, None]
    f = q["f"][touch, 0]
    fn = np.einsum("ij,ij->i", f, n)
    ratio = np.linalg.norm(f - fn[:, None] * n, axis=1) / np.abs(fn)
    on_cone = np.isclose(ratio, cases.MU, rtol=1e-9)
    print(name, f"{on_cone.sum()} of {ratio.size} contact steps on the cone")
    if sliding:
        assert on_cone[:-1].all()
    else:
        assert (ratio < cases.MU * (1 - 1e-6)).sum() >= ratio.size // 4


# ------------------------------------------------------------------------------------- bed vs LAMMPS
def test_hertz_bed_matches_lammps(lmp, tmp_path):
    """fesed's Hertz bed against LAMMPS's: run alongside (a subprocess, one core) where `lmp` and
    ../shared/peers/lammps/bed.in are there, and then also equal to the committed reference exactly (the
    run is deterministic); elsewhere against the committed reference."""
    committed = json.loads(bed.REFERENCE.read_text())
    assert committed["scene"]["nx"] == bed.NX and committed["scene"]["youngs_modulus"] == bed.YOUNG
    bed_in = bed.SHARED_BED_IN
    proc = bed.start_lammps(bed_in, tmp_path, lmp) if lmp is not None and bed_in.is_file() else None
    ours = runs.run_beside(proc, bed.run_fesed)
    if proc is not None:
        ref, source = bed.finish_lammps(proc), "lmp, live"
        for key in ("particles", "solid_fraction", "mean_contacts"):
            assert ref[key] == committed[key], f"live LAMMPS {key} {ref[key]} != committed {committed[key]}"
    else:
        ref, source = committed, "tests/dem/lammps_hertz_bed_reference.json"
    assert ours["particles"] == ref["particles"] == bed.NX * (bed.NY + 1) * bed.NZ
    assert ours["bed_top_over_d"] > 22.0, "the slab 5 d < y < 20 d is not inside the settled bed"
    runs.assert_bed_agrees(ours, ref, source, 0.03)
