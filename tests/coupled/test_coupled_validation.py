"""Validation of the coupled CFD-DEM loop against references (issue 4, Tests).

1. Sand grains (d = 0.27 and 0.46 mm, rho_s = 2650, water) settling from rest in the 1DV column
   (``settling_grain``): the terminal velocity of the 0.46 mm grain against the drag law's
   (``settling_velocity``, 1%) and Ferguson & Church (2004) for natural sand (C1 = 18, C2 = 1; 10%); for
   both sizes the velocity history against an ODE integration (scipy ``solve_ivp``) of the same law,
   m dw/dt = (rho_s - rho_f) V_p g - K(w) w, within 1% of w_t. The coupling freezes the drag for one
   fluid step (forward Euler in dt_f; lag ~ dt_f / (2 tau)): measured 0.65% (0.27 mm) and 0.34% (0.46 mm)
   of w_t. The box is 2 cm wide so that the 0.46 mm grain's own eps_s stays ~ 2e-4.
2. SediFoam's single-particle relaxation benchmark (Xiao & Sun 2011, case 3; set-up in
   shared/data/SOURCES.md): d = 83 um, rho_s = 2000, accelerated from rest by a 0.05 m/s water stream,
   g = 0, Syamlal-O'Brien drag, no added mass. Reproduced with fesed's coupling: a 1DV column carrying the
   superficial upward flow q = 0.05 m/s (v_f = (q - eps_s v_s) / eps_f ~ q, the grain's eps_s ~ 1e-4),
   gravity off, the grain released at rest. Both data sets (SediFoam's xiaoCase3.dat, LAMMPS-coupled
   lammps08.dat) are compared with the run (tolerances justified at the comparison).
3. A suspension settling in a fully periodic box (no walls, zero net volume flux q = 0) at eps_s = 0.1,
   0.3, 0.5: the mean slip velocity equals Syamlal-O'Brien's own hindered-settling prediction
   (``settling_velocity(eps_f=...)`` = V_r times the single-grain speed at the Re of the slip) within 5%.
   Shrunk: 4 x 8 x 4 = 128 grains, 0.04 s (about 4 relaxation times). The averaging bandwidth is 6 d: at
   eps_s = 0.5 the lattice layers (1.02 d apart, nearly touching, so they move as one) stay visible in
   the eps_f field at 3 d (0.43 to 0.58, slip 7% low through the nonlinear law); at 6 d the field is
   uniform within 0.03.
4. A packed bed below minimum fluidization: frozen grains (gravity off, a huge density so that the fluid
   force cannot move them in the run) on a lattice at eps_s = 0.45 (Gidaspow/Ergun drag) in an upward
   flow q = U_mf / 2 (U_mf from Ergun = buoyant weight); the pressure drop across the column against the
   Ergun equation for the bed height L = 30 layers within 10%. 30 layers, not 12: the averaging smears
   the bed top over ~ the bandwidth (3 d) and the law is nonlinear in eps_s, which cost 16% with 12
   layers; measured -6.2% with 30.
"""
from __future__ import annotations

import numpy as np
import pytest
import ufl
from dolfinx import fem
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from fesed.coupling.averaging import AveragingParams
from fesed.closures import FluidForceConfig, drag_law, settling_velocity
from fesed.column import ColumnConfig
from fesed.coupling.build import BedConfig, column_simulation, periodic_suspension, settling_grain
from fesed.coupling.loop import CouplingConfig
from fesed.dem import lattice_positions

RHO_S, RHO_F, MU, G = 2650.0, 1000.0, 1.0e-3, 9.81


def ferguson_church(d, R=(RHO_S - RHO_F) / RHO_F, nu=MU / RHO_F, g=G, c1=18.0, c2=1.0):
    """Ferguson & Church (2004), J. Sed. Res. 74(6) 933, eq. 4: w = R g D^2 / (C1 nu + sqrt(0.75 C2 R g D^3)),
    C1 = 18, C2 = 1.0 for natural (sieve-diameter) sand."""
    return R * g * d**2 / (c1 * nu + np.sqrt(0.75 * c2 * R * g * d**3))


def ode_velocity(law, d, rho_s, t, *, u_f=0.0, g=G, rho_f=RHO_F, mu_f=MU):
    """w(t) of m dw/dt = (rho_s - rho_f) V_p g + K(|u_f - w|) (u_f - w), w(0) = 0 (solve_ivp, tight tol)."""
    law = drag_law(law)
    c = law.constants()
    vp = np.pi / 6 * d**3
    m = rho_s * vp

    def rhs(_, y):
        s = u_f - y[0]
        return [((rho_s - rho_f) * vp * g + law.fn(d, abs(s), 1.0, rho_f, mu_f, c) * s) / m]

    sol = solve_ivp(rhs, (0.0, t[-1]), [0.0], t_eval=t, method="LSODA", rtol=1e-10, atol=1e-12)
    return sol.y[0]


def settle(d, t_end):
    sim = settling_grain(d, RHO_S, drag="syamlal-obrien", width=0.02)
    w = [0.0]
    sim.run(until=t_end, callback=lambda s: w.append(-s.dem.v[0, 1]))
    t = sim.fluid.dt * np.arange(len(w))
    return sim, t, np.array(w)


@pytest.mark.parametrize("d, t_end", [(0.27e-3, 0.05), (0.46e-3, 0.08)])
def test_settling_grain_follows_the_ode_of_its_drag_law(d, t_end):
    sim, t, w = settle(d, t_end)
    w_t = settling_velocity("syamlal-obrien", d, RHO_S, rho_f=RHO_F, mu_f=MU)
    w_ode = ode_velocity("syamlal-obrien", d, RHO_S, t)
    err = np.abs(w - w_ode).max() / w_t
    assert err < 0.01, f"d = {d}: max |w - w_ode| = {err:.4f} w_t"
    assert sim.dem.x[0, 1] > 0.2 * sim.fluid.solver.config.H       # still above the bed
    if d > 0.4e-3:
        assert abs(w[-1] - w[-11]) < 1e-4 * w_t, "not yet terminal"
        assert w[-1] == pytest.approx(w_t, rel=0.01)
        assert w[-1] == pytest.approx(ferguson_church(d), rel=0.10)


@pytest.mark.filterwarnings("ignore:DEM time step")      # one grain: no collisions to resolve
def test_sedifoam_single_particle_relaxation(shared_dir):
    data = shared_dir / "data" / "sedifoam_single_particle_relaxation"
    xiao = np.loadtxt(data / "xiaoCase3.dat")
    lmp = np.loadtxt(data / "lammps08.dat")[:, [0, 2]]
    d, rho_s, U, H, width = 83e-6, 2000.0, 0.05, 0.004, 0.004
    column = ColumnConfig(H=H, n_cells=20, grading=0.0, nu=MU / RHO_F, rho=RHO_F, period=None, dpdx=0.0,
                          dt=2e-5, closure="laminar")
    bed = BedConfig(x=np.array([[0.5 * width, 0.1 * H, 0.5 * width]]), lo=(0.0, 0.0, 0.0),
                    hi=(width, H, width), radius=0.5 * d, density=rho_s, dt=1e-6, gravity=(0.0, 0.0, 0.0))
    forces = FluidForceConfig(drag="syamlal-obrien", lift=False, gravity=(0.0, 0.0, 0.0))
    sim = column_simulation(column, bed, CouplingConfig(forces=forces, threads=1), q=U)
    v = [0.0]
    sim.run(until=0.006, callback=lambda s: v.append(s.dem.v[0, 1]))
    t = sim.fluid.dt * np.arange(len(v))
    v = np.array(v)
    ode = ode_velocity("syamlal-obrien", d, rho_s, t, u_f=U, g=0.0)
    assert np.abs(v - ode).max() < 0.01 * U                    # the loop integrates its own law
    # tolerances: the two reference sets themselves differ by 0.12 U at t = 0.5 ms (lammps08 0.0258,
    # xiaoCase3 interpolated 0.0316 m/s) and xiaoCase3 ends 0.9% above U (digitized, and SediFoam's
    # stream is the interstitial U / eps_f); fesed's run differs from xiaoCase3 by 3.8% U at most
    # (t ~ 1 ms) and from lammps08 by 9.5% U (t = 0.5 ms): tolerances 6% U and 12% U (that spread)
    for ref, tol in ((xiao, 0.06), (lmp, 0.12)):
        dev = np.abs(np.interp(ref[:, 0], t, v) - ref[:, 1])
        assert dev.max() < tol * U, f"max deviation {dev.max() / U:.4f} U"
        assert abs(v[-1] - ref[-1, 1]) < 0.02 * U                # the same final velocity


@pytest.mark.parametrize("eps_s", [0.1, 0.3, 0.5])
def test_periodic_suspension_slip_is_the_hindered_settling_of_the_law(eps_s):
    d = 0.27e-3
    sim = periodic_suspension(eps_s, d=d, rho_s=RHO_S)
    sim.run(until=0.04)
    eps_f = 1.0 - eps_s
    e = sim.fields.eps_f.x.array
    assert abs(e.mean() - eps_f) < 1e-3 and np.abs(e - eps_f).max() < 0.05     # a uniform suspension
    assert sim.n_outside == 0
    v_s = sim.dem.v[:, 1].mean()
    slip = -v_s / eps_f            # v_f - v_s with v_f = -eps_s v_s / eps_f (zero net volume flux)
    w = settling_velocity("syamlal-obrien", d, RHO_S, rho_f=RHO_F, mu_f=MU, eps_f=eps_f)
    assert slip == pytest.approx(w, rel=0.05), f"eps_s {eps_s}: slip {slip:.5f}, law {w:.5f}"


def ergun_dp_per_length(q, eps_f, d):
    """Ergun (1952): dp/L = 150 mu q eps_s^2 / (eps_f^3 d^2) + 1.75 rho_f q^2 eps_s / (eps_f^3 d)."""
    es = 1.0 - eps_f
    return 150.0 * MU * q * es**2 / (eps_f**3 * d**2) + 1.75 * RHO_F * q**2 * es / (eps_f**3 * d)


def test_packed_bed_below_minimum_fluidization_follows_ergun():
    d, eps_s, layers = 0.27e-3, 0.45, (4, 30, 4)
    eps_f = 1.0 - eps_s
    s = d * (np.pi / 6 / eps_s) ** (1.0 / 3.0)
    nx, ny, nz = layers
    L = ny * s
    weight = eps_s * (RHO_S - RHO_F) * G                         # buoyant weight per unit bed volume
    u_mf = brentq(lambda q: ergun_dp_per_length(q, eps_f, d) - weight, 1e-7, 1.0)
    q = 0.5 * u_mf
    H = 3.0 * L
    x = lattice_positions(layers, spacing=s, origin=(0.5 * s, 0.5 * s, 0.5 * s), jitter=0.0, seed=1)
    bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(nx * s, H, nz * s), radius=0.5 * d, density=1e12,
                    gravity=(0.0, 0.0, 0.0))
    column = ColumnConfig(H=H, n_cells=6 * ny, grading=0.0, period=None, dpdx=0.0, dt=2e-4)
    coupling = CouplingConfig(forces=FluidForceConfig(drag="gidaspow", lift=False, gravity=(0.0, 0.0, 0.0)),
                              averaging=AveragingParams(bandwidth=3.0 * d), threads=1)
    sim = column_simulation(column, bed, coupling, q=q)
    sim.run(steps=5)
    assert np.abs(sim.dem.v).max() < 1e-6 * q                    # frozen
    dp = -fem.assemble_scalar(fem.form(sim.fluid.dpdy * ufl.dx))
    ref = ergun_dp_per_length(q, eps_f, d) * L
    assert dp == pytest.approx(ref, rel=0.10), f"dp {dp:.4f} Pa, Ergun {ref:.4f} Pa"


def test_a_grain_across_a_periodic_face_between_rebuilds_is_still_deposited():
    """The DEM wraps positions only at neighbour-list rebuilds; the 1DV column's locator is not periodic
    along y, so the coupling must wrap before locating or the grain drops out of eps_s for a while
    (benchmarks/hindered_settling.py saw the slip spike by up to 75 % when that happened)."""
    from fesed.coupling.build import periodic_suspension

    sim = periodic_suspension(0.3, layers=(3, 4, 3))
    H = sim.dem.hi[1]
    sim.dem.x[0, 1] = -0.01 * H  # just below the periodic face, as between two rebuilds
    sim.dem.x[1, 1] = H + 0.01 * H
    sim.step()
    assert sim.n_outside == 0
    vol = float(np.sum(np.pi / 6 * (2 * sim.dem.radius) ** 3))
    from dolfinx import fem
    import ufl

    total = sim.fluid.area * fem.assemble_scalar(fem.form(sim.fields.eps_s * ufl.dx))
    assert total == pytest.approx(vol, rel=1e-12)
