"""fesed's tangential contact law against LAMMPS, pair by pair (gran/hooke/history, fix wall/gran).

Oblique two-grain impacts (10 to 75 degrees: sticking for part of the contact up to Walton's limit of
64.5 degrees, gross sliding beyond; one 3-D, one of unequal grains with an initial spin, one with an
explicit kt and no tangential damping) and a grain that slides on a wall until it rolls (two wall
frictions). The cases, the parameter mapping and the LAMMPS input are in lammps_tangential_cases.py.

Positions, velocities, spins, total forces and torques (which hold the tangential force: the torque is
-r n x F_t) and, for pairs, the tangential force that the stored history gives (LAMMPS compute pair/local
p1-p3) are compared every sample. Tolerance: 1e-9 of the quantity's largest magnitude over the case.
fesed with predict_velocity = false does the same velocity-Verlet steps as LAMMPS's nve/sphere, so only
rounding separates them (measured: at most 1.3e-12, in the wall torque near zero while rolling); a
tangential law that differs in kt, gamma_t, the Coulomb cut or the history update moves these numbers by
percents (kt = kn instead of 2/7 kn: see the report in lammps_tangential_reference.md).

LAMMPS runs live where `lmp` is on PATH (about 0.4 s per case) and must then reproduce the committed
reference lammps_tangential_reference.json exactly; the comparison with that file runs everywhere.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import lammps_runs as runs
import lammps_tangential_cases as cases

NAMES = [c["name"] for c in cases.CASES]
# each case built from a scene and straight from the engine, except where a scene cannot hold it
BUILDS = [(c["name"], via) for c in cases.CASES for via in ("scene", "engine") if via == "engine"
          or c.get("scene", True)]


@pytest.fixture(scope="module")
def live_lammps(tmp_path_factory, lmp):
    """Case name -> LAMMPS's trajectory, run on first use; skips where `lmp` is absent."""
    return runs.live_runner(cases, tmp_path_factory, lmp, "test_tangential_matches_committed_lammps_reference")


assert_same_trajectory = runs.assert_same_trajectory


@pytest.mark.parametrize("name, via", BUILDS)
def test_tangential_matches_lammps_live(name, via, live_lammps):
    """Built from a scene (its derived kt, wall friction) and straight from the engine (ContactParams'
    defaults): both must follow LAMMPS to rounding."""
    ref = live_lammps(name)
    assert_same_trajectory(cases.run_fesed(cases.case(name), via), ref, name)


@pytest.mark.parametrize("name", NAMES)
def test_committed_reference_is_what_lammps_gives(name, live_lammps):
    ref = cases.load_reference(name)
    live = live_lammps(name)
    for key in live:
        np.testing.assert_array_equal(live[key], ref[key], err_msg=f"{name}: {key}")


@pytest.mark.parametrize("name, via", BUILDS)
def test_tangential_matches_committed_lammps_reference(name, via):
    assert_same_trajectory(cases.run_fesed(cases.case(name), via), cases.load_reference(name), name)


def _friction_ratio(c, every=1):
    """|F_t| / |F_n| of the pair force on grain 1 at each step in contact (fesed, no gravity)."""
    q = cases.run_fesed(c, "engine", every)
    d = q["x"][:, 0] - q["x"][:, 1]
    dist = np.linalg.norm(d, axis=1)
    rsum = 0.5 * (c["grains"][0]["d"] + c["grains"][1]["d"])
    touch = dist < rsum
    n = d[touch] / dist[touch, None]
    f = q["f"][touch, 0]
    fn = np.einsum("ij,ij->i", f, n)
    ft = np.linalg.norm(f - fn[:, None] * n, axis=1)
    return ft / np.abs(fn)


@pytest.mark.parametrize("name, sliding", [("oblique-10", False), ("oblique-30", False),
                                           ("oblique-75-sliding", True)])
def test_oblique_impacts_cover_sticking_and_sliding(name, sliding):
    """The cases span both regimes: beyond Walton's angle the force sits on Coulomb's cone for the whole
    contact; below it the contact sticks (|F_t| < mu |F_n|) for part of it."""
    ratio = _friction_ratio(cases.case(name))
    mu = cases.MU
    on_cone = np.isclose(ratio, mu, rtol=1e-9)
    print(name, f"{on_cone.sum()} of {ratio.size} contact steps on the cone")
    if sliding:
        assert on_cone[:-1].all()  # the last step (overlap ~ 0, F_n ~ 0) may fall inside
    else:
        assert (ratio < mu * (1 - 1e-6)).sum() >= ratio.size // 4


@pytest.mark.parametrize("name", ["wall-slide-roll", "wall-slide-roll-mu-0.25"])
def test_wall_slide_then_roll_matches_analytic(name):
    """A sphere launched at v0 without spin slides with slip velocity v0 - 7/2 mu g t and rolls from
    t_s = 2 v0 / (7 mu g) on at v = 5/7 v0 = omega r (Coulomb friction, I = 2/5 m r^2).

    The slip-velocity line is fitted over 0.1-0.9 t_s (the normal settling transient of the first few
    contact times, ~1e-4 s, is over by then); its zero and slope must give t_s and 7/2 mu g within
    1e-4 (measured 2e-6 and 5e-6), the final velocity 5/7 v0 within 1e-9 (measured 6e-13). Slip stops
    entirely (|slip| < 1e-3 v0) within 2.5 % of t_s after t_s (measured +2.0 % and -0.1 %: the tangential
    spring takes over near zero slip)."""
    c = cases.case(name)
    q = cases.run_fesed(c, "engine", every=10)
    r = 0.5 * c["grains"][0]["d"]
    t = q["step"] * cases.DT
    v0, mu = c["v0"], c["mu_wall"]
    slip = q["v"][:, 0, 0] + q["omega"][:, 0, 2] * r  # contact-point velocity (omega_z < 0 rolling along +x)
    t_s = 2 * v0 / (7 * mu * cases.G)
    sliding = (t > 0.1 * t_s) & (t < 0.9 * t_s)
    slope, intercept = np.polyfit(t[sliding], slip[sliding], 1)
    print(name, f"t_fit/t_s - 1 = {-intercept / slope / t_s - 1:.1e}, "
                f"decel/(3.5 mu g) - 1 = {-slope / (3.5 * mu * cases.G) - 1:.1e}")
    assert -intercept / slope == pytest.approx(t_s, rel=1e-4)
    assert -slope == pytest.approx(3.5 * mu * cases.G, rel=1e-4)
    t_stop = t[np.argmax(np.abs(slip) < 1e-3 * v0)]
    assert 0.998 * t_s <= t_stop <= 1.025 * t_s  # slip reaches 1e-3 v0 at (1 - 1e-3) t_s on the line
    assert t[-1] > 1.3 * t_s
    assert q["v"][-1, 0, 0] == pytest.approx(5 / 7 * v0, rel=1e-9)
    assert -q["omega"][-1, 0, 2] * r == pytest.approx(5 / 7 * v0, rel=1e-9)
    assert math.isclose(q["v"][-1, 0, 1], 0.0, abs_tol=1e-9 * v0)
