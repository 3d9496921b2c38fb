"""SheetFlowRecorder on the real 1DV column fields, set to prescribed profiles (a few seconds).

1. q(t) of eq. 14 from prescribed fields equals the closed-form integral: eps_s = e0 - e1 y (exactly P1),
   U_f,x = a y + b y^2 (exactly P2), eps_s U_s,x linear; y_s = (e0 - 0.08) / e1 exactly; the grains'
   sum V_p u_p,x / A below y_s, the column-top velocity and eq. 12 too.
2. q_fluid (eps_s U_f,x) against q_particle (eps_s U_s,x) for grains moving with the fluid, through the
   real averaging (eq. 10-11): for a uniform velocity they are equal to round-off; for a sheared profile
   (u(y_p) for each grain) they differ by the filter only: it spreads eps_s of the bed top into faster fluid
   (q_particle 3.7% below q_fluid, measured; the grains' own sum V_p u_p,x / A below y_s 0.8% below
   q_particle); the column integral of eps_s U_s,x equals sum V_p u_p,x / A to round-off.
3. Phase picking and averaging: over 3 periods of time-dependent prescribed fields, the profiles at each
   phase are the mean over the periods after the spin-up period of the fields at the step nearest each phase
   (brute force); a recorder finished after one period gives period 0's, flagged; the recorder built at
   t = 0 captures the initial state at t/T = 0.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fesed.coupling.averaging import AveragingParams
from fesed.column import ColumnConfig, ColumnSolver
from fesed.coupling.loop import ColumnFluid
from fesed.dem import DEM, ContactParams, PlaneWall, lattice_positions
from fesed.sheetflow.recorder import SheetFlowRecorder

T, H, D = 0.4, 0.02, 1.0e-3
W = 6 * D                     # DEM box width (x and z) [m]


def make_column(dt=T / 40, n_cells=30, grading=2.0, bandwidth=2 * D):
    cfg = ColumnConfig(H=H, n_cells=n_cells, grading=grading, period=T, u1=0.8, u2=0.2, dt=dt)
    fluid = ColumnFluid(ColumnSolver(cfg), W * W)
    avg = fluid.make_averager(AveragingParams(bandwidth=bandwidth))
    return fluid, avg


def make_dem(x, v=None, frozen=None):
    return DEM(x, 0.5 * D, 2650.0, (0.0, 0.0, 0.0), (W, H, W), (True, False, True),
               contact=ContactParams(kn=20.0, restitution=0.01, friction=0.4), dt=2e-5, skin=0.2 * D,
               walls=(PlaneWall((0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),), gravity=(0.0, -9.81, 0.0), v=v,
               frozen=frozen)


def fake_sim(fluid, avg, dem, fields, t=0.0, steps=1):
    return SimpleNamespace(fluid=fluid, averager=avg, dem=dem, fields=fields, t=t, steps=steps)


def test_transport_rate_of_prescribed_fields_equals_the_closed_form(tmp_path):
    fluid, avg = make_column()
    e0, e1, a, b, f0 = 0.6, 60.0, 30.0, -400.0, 0.02           # eps_s = 0 at y = 10 mm
    avg.eps_s.interpolate(lambda x: e0 - e1 * x[0])
    avg.flux.interpolate(lambda x: np.vstack([f0 * (1.0 - x[0] / H), 0 * x[0], 0 * x[0]]))
    fluid.solver.u.interpolate(lambda x: a * x[0] + b * x[0] ** 2)
    x = lattice_positions((2, 2, 2), spacing=2 * D, origin=(D, 2 * D, D))       # y = 2, 4 mm
    x = np.vstack([x, [[2.5 * D, 12 * D, 2.5 * D]]])                               # one above y_s
    v = np.zeros_like(x)
    v[:, 0] = np.linspace(0.1, 0.3, len(x))
    t = 0.37 * T
    sim = fake_sim(fluid, avg, make_dem(x, v), SimpleNamespace(eps_s=avg.eps_s, flux=avg.flux), t=t)
    rec = SheetFlowRecorder(sim, tmp_path, period=T, y_bed=3e-3, diameter=D, phases=())
    rec.after_step()
    s = {k: v[0] for k, v in rec.series.items()}
    y_s = (e0 - 0.08) / e1
    q_exact = (e0 * (a * y_s**2 / 2 + b * y_s**3 / 3) - e1 * (a * y_s**3 / 3 + b * y_s**4 / 4))
    assert s["y_s_m"] == pytest.approx(y_s - 3e-3, rel=1e-12)
    assert s["q_fluid_m2_s"] == pytest.approx(q_exact, rel=1e-10)
    assert s["q_particle_m2_s"] == pytest.approx(f0 * (y_s - y_s**2 / (2 * H)), rel=1e-12)
    vol = math.pi / 6 * D**3
    assert s["q_grains_m2_s"] == pytest.approx(vol * v[:8, 0].sum() / (W * W), rel=1e-12)
    assert s["u_top_m_s"] == pytest.approx(a * H + b * H**2, rel=1e-10)
    w = 2 * math.pi / T
    assert s["u_eq12_m_s"] == pytest.approx(0.8 * math.sin(w * t) - 0.2 * math.cos(2 * w * t), rel=1e-12)
    assert s["t_over_T"] == pytest.approx(0.37)
    lines = (tmp_path / "transport.csv").read_text().splitlines()
    assert lines[0].split(",")[:7] == ["t_s", "t_over_T", "q_fluid_m2_s", "q_particle_m2_s", "y_s_m",
                                       "u_top_m_s", "u_eq12_m_s"]
    assert float(lines[1].split(",")[2]) == s["q_fluid_m2_s"]          # written as it is sampled


def _bed_with_the_fluid(u_of_y, uniform_u=None):
    """A lattice bed (5 layers, y up to 5.5 mm) whose grains move with the fluid, averaged for real."""
    fluid, avg = make_column(n_cells=60, grading=1.0, bandwidth=2 * D)
    x = lattice_positions((6, 5, 6), spacing=D, origin=(0.5 * D, 0.5 * D + 1e-6, 0.5 * D))
    x = np.vstack([x, lattice_positions((3, 3, 3), spacing=2 * D, origin=(D, 6.5 * D, D))])  # loose top
    if uniform_u is not None:
        fluid.solver.u.x.array[:] = uniform_u
    else:
        fluid.solver.u.interpolate(lambda p: u_of_y(p[0]))
    v = np.zeros_like(x)
    v[:, 0] = fluid.solver.sample(x[:, 1])
    dem = make_dem(x, v)
    fields = avg.average(fluid.locator.locate(dem.x), dem.radius, velocity=dem.v)
    return fluid, avg, dem, fields, v


def test_fluid_and_particle_transport_agree_for_grains_moving_with_the_fluid(tmp_path):
    fluid, avg, dem, fields, v = _bed_with_the_fluid(None, uniform_u=0.3)
    rec = SheetFlowRecorder(fake_sim(fluid, avg, dem, fields), tmp_path / "a", period=T, y_bed=5e-3,
                            diameter=D, phases=())
    rec.after_step()
    s = {k: v[0] for k, v in rec.series.items()}
    assert s["q_fluid_m2_s"] > 0.3 * 2.5e-3                   # sum V_p / A = 3.0 mm, most below y_s
    assert s["q_particle_m2_s"] == pytest.approx(s["q_fluid_m2_s"], rel=1e-9)

    u = lambda y: 0.05 + 40.0 * y + 1500.0 * y**2  # noqa: E731  (sheared, P2: exact in the column)
    fluid, avg, dem, fields, v = _bed_with_the_fluid(u)
    rec = SheetFlowRecorder(fake_sim(fluid, avg, dem, fields), tmp_path / "b", period=T, y_bed=5e-3,
                            diameter=D, phases=())
    rec.after_step()
    s = {k: v[0] for k, v in rec.series.items()}
    assert s["q_particle_m2_s"] == pytest.approx(s["q_fluid_m2_s"], rel=0.05)       # measured -3.7%
    assert s["q_grains_m2_s"] == pytest.approx(s["q_particle_m2_s"], rel=0.02)      # measured -0.8%
    vol = math.pi / 6 * D**3
    from fesed.sheetflow.analysis import integrate_product
    from fesed.sheetflow.sampling import column_profiles

    prof = column_profiles(SimpleNamespace(fluid=fluid, fields=fields))
    whole = integrate_product(prof.y, prof.flux_x, H)
    assert whole == pytest.approx(vol * v[:, 0].sum() / (W * W), rel=1e-9)   # eq. 10-11 conserve


def test_phase_averaged_profiles_are_the_mean_over_periods_after_spin_up(tmp_path):
    steps = 40
    dt = T / steps
    fluid, avg = make_column(dt=dt, n_cells=20, grading=0.0)
    x = lattice_positions((3, 2, 3), spacing=2 * D, origin=(D, 0.5 * D, D))
    dem = make_dem(x)

    def u_field(t):
        k = math.floor(t / T + 1e-9)
        return lambda p: (1.0 + k) * math.sin(2 * math.pi * t / T + 0.3) * p[0] / H

    phases = (0.0, 0.21, 0.5, 0.71)
    sim = fake_sim(fluid, avg, dem, None, t=0.0, steps=0)
    fluid.solver.u.interpolate(u_field(0.0))
    rec = SheetFlowRecorder(sim, tmp_path / "three", period=T, y_bed=3e-3, diameter=D, phases=phases)
    short = SheetFlowRecorder(sim, tmp_path / "one", period=T, y_bed=3e-3, diameter=D, phases=phases)
    avg.eps_s.interpolate(lambda p: np.maximum(0.6 - 100 * p[0], 0.0))     # after the initial capture
    sim.steps, sim.fields = 1, SimpleNamespace(eps_s=avg.eps_s, flux=avg.flux)
    for s in range(1, 3 * steps + 1):
        sim.t = s * dt
        fluid.solver.u.interpolate(u_field(sim.t))
        rec.after_step()
        if s < steps:                                   # finished before t = T: period 0 only
            short.after_step()
        if s == steps - 1:
            short.finish()
    out = rec.finish()
    step_times = np.arange(0, 3 * steps + 1) * dt
    y_abs = np.load(tmp_path / "three" / "profiles.npz")["y_abs"]

    def expected(p, periods):
        vals = []
        for k in periods:
            t = step_times[np.argmin(np.abs(step_times - (k + p) * T))]
            vals.append(u_field(t)(y_abs[None, :]))
        return np.mean(vals, axis=0)

    three = np.load(tmp_path / "three" / "profiles.npz")
    one = np.load(tmp_path / "one" / "profiles.npz")
    for a, p in enumerate(phases):
        after = [1, 2, 3] if p == 0.0 else [1, 2]          # the last step, t = 3 T, is period 3's t/T = 0
        assert np.allclose(three["U_f_x"][a], expected(p, after), rtol=1e-10, atol=1e-14), p
        assert np.allclose(one["U_f_x"][a], expected(p, [0]), rtol=1e-10, atol=1e-14), p
        assert np.allclose(three["phi_fluid"][a], three["eps_s"][a] * three["U_f_x"][a])
    assert list(three["periods_averaged"]) == [3, 2, 2, 2] and not three["spin_up_only"].any()
    assert one["spin_up_only"].all() and list(one["periods_averaged"]) == [1, 1, 1, 1]
    assert np.allclose(three["y"], y_abs - 3e-3)
    # profiles.csv: one row per height and phase, the same numbers
    rows = (tmp_path / "three" / "profiles.csv").read_text().splitlines()
    assert len(rows) == 1 + len(phases) * len(y_abs)
    last = rows[-1].split(",")
    assert float(last[0]) == 0.71 and float(last[2]) == pytest.approx(three["U_f_x"][3, -1], rel=1e-15)
    # the micromechanics were captured at each phase too: two periods after spin-up
    assert {k: v["captures"] for k, v in out["sheetflow"]["micro"].items()} == {
        "0.00": 3, "0.21": 2, "0.50": 2, "0.71": 2}
    assert out["sheetflow"]["profiles"]["0.21"]["periods"] == [1, 2]


def test_a_recorder_without_samples_finishes_and_reports_not_available(tmp_path):
    fluid, avg = make_column()
    dem = make_dem(lattice_positions((2, 1, 2), spacing=2 * D, origin=(D, D, D)))
    rec = SheetFlowRecorder(fake_sim(fluid, avg, dem, None, steps=1), tmp_path, period=T, y_bed=2e-3,
                            diameter=D)
    out = rec.finish()                       # e.g. a run stopped before its first step
    assert out["transport"]["net_rate"] is None and out["transport"]["t"] == []
    assert out["plots"] == ["fig2_free_stream.png"]
    from fesed.sheetflow.report import write_report

    text = write_report(tmp_path).read_text()
    assert "n/a: no whole period after the 1 spin-up period(s) simulated" in text
    assert "n/a: no capture at t/T = 0" in text


def test_a_restarted_recorder_keeps_the_earlier_time_series(tmp_path):
    fluid, avg = make_column(dt=T / 40)
    avg.eps_s.interpolate(lambda x: 0.6 - 60.0 * x[0])
    fluid.solver.u.interpolate(lambda x: 20.0 * x[0])
    dem = make_dem(lattice_positions((2, 1, 2), spacing=2 * D, origin=(D, D, D)))
    sim = fake_sim(fluid, avg, dem, SimpleNamespace(eps_s=avg.eps_s, flux=avg.flux), steps=1)
    first = SheetFlowRecorder(sim, tmp_path, period=T, y_bed=2e-3, diameter=D, phases=())
    for s in range(1, 31):                      # to t = 0.75 T; the "restart" comes from t = 0.5 T
        sim.t = s * T / 40
        first.after_step()
    sim.t = 0.5 * T
    again = SheetFlowRecorder(sim, tmp_path, period=T, y_bed=2e-3, diameter=D, phases=())
    assert again.series["t_s"] == first.series["t_s"][:19]          # t < 0.5 T: 0.025 T ... 0.475 T
    again.after_step()
    for s in range(21, 81):
        sim.t = s * T / 40
        again.after_step()
    out = again.finish()
    t = np.array(out["transport"]["t"])
    assert np.allclose(t, np.arange(1, 81) * T / 40)
    assert out["transport"]["periods_averaged"] == 1
    assert any("resumed at t" in w for w in out["sheetflow"]["warnings"])
    # a fresh run (t = 0) into the same folder starts a new file
    sim.t = 0.0
    SheetFlowRecorder(sim, tmp_path, period=T, y_bed=2e-3, diameter=D, phases=())
    assert (tmp_path / "transport.csv").read_text().count("\n") == 1
