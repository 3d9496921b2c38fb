"""Terminal and relaxing grain velocities against references independent of fesed's drag law.

The settling tests beside this one (test_coupled_settling.py, test_coupled_fluidized_bed.py,
tests/closures/test_closures_settling.py) are consistency checks: the coupled run against the same law's
own prediction. Here:

- SediFoam's single-particle relaxation benchmark (Xiao & Sun 2011, case 3; ../shared/data/SOURCES.md):
  d = 83 um, rho_s = 2000 kg/m3, a 0.05 m/s water stream (nu = 1e-6 m2/s), g = 0, Syamlal-O'Brien drag,
  no added mass. fesed's Syamlal-O'Brien closure (fesed.closures.drag_law, eps_f = 1: SediFoam's cell
  of 0.4 x 0.4 x 0.5 mm holds eps_s = 0.004) drives m du/dt = K(|U - u|) (U - u), solved to 1e-11.
- Ferguson & Church (2004), "A simple universal equation for grain settling velocity", J. Sediment. Res.
  74(6), 933-937: w = R g d^2 / (C1 nu + sqrt(0.75 C2 R g d^3)), C1 = 18, C2 = 0.4 for smooth spheres,
  against the terminal velocity of fesed's coupled settling run (1DV column, Syamlal-O'Brien) at
  Re_t = 0.75, 12 and 93; and Schiller & Naumann's standard drag curve for spheres (C_D = 24/Re
  (1 + 0.15 Re^0.687), within -4 % / +5 % of the measured curve for Re < 800, Clift, Grace & Weber 1978,
  Bubbles, Drops and Particles, table 5.2).
- Measured settling velocities: not compared (no table at hand that can be cited precisely).

Measured gaps are the test's documentation; the drag law is not tuned to them.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fesed.closures import drag_law
from fesed.coupling.build import settling_grain

RHO_F, MU, NU, G = 1000.0, 1.0e-3, 1.0e-6, 9.81


def relax(t_eval, d=83e-6, rho_s=2000.0, U=0.05):
    """Grain velocity u(t) [m/s] accelerated from rest by a uniform stream U under Syamlal-O'Brien drag."""
    law = drag_law("syamlal-obrien")
    m = rho_s * math.pi / 6 * d**3

    def rhs(_t, u):
        slip = U - u[0]
        return [law(d, abs(slip), 1.0, RHO_F, MU) * slip / m]

    sol = solve_ivp(rhs, (0.0, float(np.max(t_eval))), [0.0], rtol=1e-11, atol=1e-14, dense_output=True)
    return sol.sol(t_eval)[0]


def test_single_particle_relaxation_against_sedifoam(shared_dir):
    """fesed's u(t) against SediFoam's xiaoCase3.dat, error in units of the stream velocity U.

    Tolerance 0.05 U: SediFoam's own two versions of this case (xiaoCase3.dat and the older lammps08.dat)
    differ by up to 0.11 U (0.0313 vs 0.0258 m/s at t = 0.5 ms), and its curve settles at 0.0504 m/s,
    0.9 % above the stream it is driven by. Measured: largest gap -0.0445 U at t = 0.79 ms (fesed relaxes
    more slowly; SediFoam's curve implies a drag 18 % above Dalla Valle's at slip Re ~ 1.5), -0.009 U at
    the end; against lammps08.dat +0.088 U at 0.5 ms, -0.037 U at 1 ms. Both reach U within 1 % by
    t = 3.6 ms."""
    folder = shared_dir / "data" / "sedifoam_single_particle_relaxation"
    ref = np.loadtxt(folder / "xiaoCase3.dat")
    old = np.loadtxt(folder / "lammps08.dat")
    U = 0.05
    gap = (relax(ref[:, 0]) - ref[:, 1]) / U
    gap_old = (relax(old[1:, 0]) - old[1:, 2]) / U
    worst = int(np.argmax(np.abs(gap)))
    print(f"fesed - xiaoCase3: max {gap[worst]:+.4f} U at t = {ref[worst, 0]:.2e} s, end {gap[-1]:+.4f} U; "
          f"fesed - lammps08: {np.array2string(gap_old, precision=3)} U")
    assert np.abs(gap).max() < 0.05
    late = ref[:, 0] > 3.5e-3
    assert np.all(np.abs(relax(ref[late, 0]) - U) < 0.01 * U)
    assert np.all(np.abs(ref[late, 1] - U) < 0.01 * U)


def ferguson_church(d, rho_s=2650.0, c1=18.0, c2=0.4):
    R = (rho_s - RHO_F) / RHO_F
    return R * G * d**2 / (c1 * NU + math.sqrt(0.75 * c2 * R * G * d**3))


def schiller_naumann(d, rho_s=2650.0):
    """Terminal velocity [m/s] under C_D = 24/Re (1 + 0.15 Re^0.687), by fixed-point iteration."""
    w_stokes = (rho_s - RHO_F) / RHO_F * G * d**2 / (18.0 * NU)
    w = w_stokes
    for _ in range(200):
        w = 0.5 * w + 0.5 * w_stokes / (1.0 + 0.15 * (w * d / NU) ** 0.687)
    return w


@pytest.fixture(scope="module")
def terminal_velocities():
    """d [m] -> terminal velocity [m/s] of fesed's coupled settling run (sand, 2650 kg/m3, in water)."""
    out = {}
    # d, simulated time [s], column height [m], DEM dt [s] (t_c/20 of the engine's contact guard)
    for d, t_end, H, dem_dt in ((1.0e-4, 0.02, 0.02, 5e-7), (3.0e-4, 0.05, 0.02, 2e-6),
                                (8.0e-4, 0.09, 0.04, 2e-6)):
        sim = settling_grain(d, 2650.0, drag="syamlal-obrien", H=H, dem_dt=dem_dt)
        w = []
        sim.run(until=t_end, callback=lambda s: w.append(-s.dem.v[0, 1]))
        assert abs(w[-1] - w[-11]) < 2e-4 * w[-1], f"d = {d}: not yet terminal"
        assert sim.dem.x[0, 1] > 0.25 * H, f"d = {d}: too near the bed"
        out[d] = w[-1]
    return out


def test_terminal_velocity_against_ferguson_church_and_the_sphere_drag_curve(terminal_velocities):
    """Gaps of fesed's terminal velocity (Syamlal-O'Brien = Dalla Valle's C_D at eps_f = 1).

    Ferguson & Church's smooth-sphere coefficients make the formula reach Stokes' law and C_D = 0.4, but
    in between it falls below the sphere drag curve: its w exceeds Schiller & Naumann's by up to
    21 % at these three sizes (computed here: +0.5, +14.4, +21.2 %). So the tolerance against it is 25 %:
    that departure plus Schiller-Naumann's own 5 %. Measured fesed - F&C: -5.8 %, -19.4 %, -23.8 %.
    Against Schiller & Naumann the tolerance is 10 %: Dalla Valle's C_D lies above the standard curve at
    intermediate Re (by 11 % at Re = 12); measured -5.3 %, -7.8 %, -7.7 %."""
    for d, w in terminal_velocities.items():
        w_fc, w_sn = ferguson_church(d), schiller_naumann(d)
        print(f"d = {d * 1e3:.2f} mm, Re_t = {w * d / NU:.2f}: w = {w * 1e3:.2f} mm/s, "
              f"F&C {100 * (w / w_fc - 1):+.1f} %, Schiller-Naumann {100 * (w / w_sn - 1):+.1f} % "
              f"(F&C - SN {100 * (w_fc / w_sn - 1):+.1f} %)")
        assert abs(w / w_fc - 1.0) < 0.25
        assert abs(w / w_sn - 1.0) < 0.10
    # Stokes regime: all three agree closely at Re_t < 1
    w = terminal_velocities[1.0e-4]
    assert w == pytest.approx(ferguson_church(1.0e-4), rel=0.07)
