"""fesed.run on a tiny sheet-flow scene: the result's transport, phase profiles and particles agree with
each other as eq. 14 and the averaging define them."""
from __future__ import annotations

import math

import numpy as np
import pytest

import fesed

D = 4.6e-4
LX, LZ = 6 * math.sqrt(3) / 2 * D, 4 * D    # 6 rows x 4 d: 120 grains at depth 5 (72 frozen)
# sheetflow-mini shrunk: the bed poured for 0.1 s, 20 fluid steps of T/2000 (t/T = 0 ... 0.01)
TINY_SHEETFLOW = [f"domain.hi=[{LX!r}, 0.075, {LZ!r}]", "particles.bed.depth=5.0",
                  "particles.bed.settle_time=0.1", "run.t_end=0.05", "run.output_every=0.025",
                  "fluid.column.n_cells=60", "sheetflow.phases=[0.0, 0.01]", "output.plots=false"]


@pytest.fixture(scope="module")
def sheetflow_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sheetflow")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(folder)  # the bed cache (meshes/beds) goes under it, not into the repository
        return fesed.run("sheetflow-mini", out="run", overrides=TINY_SHEETFLOW)


def test_transport_of_the_grains_is_the_snapshot_sum(sheetflow_run):
    """transport.csv's q_grains at each sample is sum V_p u_p,x / A over the mobile grains below y_s of
    the particle snapshot at that time (read with meshio): the definition, to round-off."""
    res = sheetflow_run
    assert res.ok and res.kind == "coupled"
    tr = res.transport()
    assert tr.t == pytest.approx([0.0, 0.05], abs=1e-12) and tr.period == 5.0  # samples every T/100
    assert tr.net_rate is None  # no whole period after spin-up yet
    y_bed = res.summary["sheetflow"]["y_bed_m"]
    assert np.all(tr.y_s > -y_bed)
    for k, t in enumerate(tr.t):
        grains = res.particles(t=t)
        assert grains.time == pytest.approx(t, abs=1e-12)
        sel = (grains.x[:, 1] < tr.y_s[k] + y_bed) & (grains.data["frozen"] == 0)
        q = np.sum(4 / 3 * np.pi * grains.radius[sel] ** 3 * grains.velocity[sel, 0]) / (LX * LZ)
        assert tr.q_grains[k] == pytest.approx(q, rel=1e-12, abs=1e-300)
    assert np.any(tr.q_grains != 0)  # the wave moves the top grains from the first step on
    assert tr.q == pytest.approx(res.summary["transport"]["q"], rel=1e-15)


def test_phase_profiles_hold_the_bed(sheetflow_run):
    """The phase-averaged eps_s profile (P1, exact by the trapezoid rule) holds every grain's volume:
    int eps_s dy Lx Lz = sum V_p (frozen grains included; the averaging conserves solid volume)."""
    res = sheetflow_run
    prof = res.phase_profiles()
    assert list(prof.phases) == [0.0, 0.01] and prof.ux.shape == prof.eps_s.shape == (2, prof.y.size)
    assert prof.y[0] == pytest.approx(-res.summary["sheetflow"]["y_bed_m"], rel=1e-12)  # from the bottom
    volume = np.sum(4 / 3 * np.pi * res.particles(t=0.0).radius ** 3)
    for k in range(2):
        assert np.trapz(prof.eps_s[k], prof.y) * LX * LZ == pytest.approx(volume, rel=1e-9)
    assert res.paths.profiles.name == "profiles.npz" and res.paths.transport.name == "transport.csv"
