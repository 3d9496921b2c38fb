"""A sheet-flow run ends with its headline (issue 19 item 6): the transport peak and its phase, the net rate
over the whole periods after spin-up, the path of report.md, which the run writes itself; and its thermo
rows carry q. Checked against the run's own transport.csv, recomputed here (fesed.sheetflow.analysis's
period averages and phase folding), and against the report `fesed report` writes.

The mini scene on a quarter of its area with a short, weak wave (T = 0.05 s, one whole period, no spin-up,
u1 = 0.1 m/s, u2 = 0.02 m/s): the grains barely move; what is checked is where the numbers go."""

import contextlib
import io
import json
import re

import numpy as np
import pytest

from fesed.cli import main
from fesed.runs.thermo import SHEETFLOW_COLUMNS, read_thermo
from fesed.sheetflow.analysis import net_transport, peak_and_trough

SMALL_AREA = "domain.hi=[0.004780460228890102, 0.075, 0.00276]"
T = 0.05


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sfh") / "run"
    cache = tmp_path_factory.mktemp("beds")
    args = ["run", "sheetflow-mini", "--out", str(out), "--no-progress", "--thermo", "4"]
    for o in (SMALL_AREA, f'particles.bed.cache="{cache}"', f"fluid.forcing.period={T}", "fluid.forcing.u1=0.1",
              "fluid.forcing.u2=0.02", f"run.t_end={T}", f"run.output_every={T}", "sheetflow.spin_up_periods=0",
              f"sheetflow.sample_every={T / 20}", "sheetflow.phases=[0.0, 0.25, 0.5]"):
        args += ["--set", o]
    return out, args


@pytest.fixture(scope="module")
def done(run):
    out, args = run
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(args) == 0
    return out, json.loads((out / "summary.json").read_text()), printed.getvalue()


def _csv(path):
    rows = [line.split(",") for line in path.read_text().splitlines()]
    return {name: np.array([float(r[k]) for r in rows[1:]]) for k, name in enumerate(rows[0])}


def test_the_headline_has_the_peak_the_net_rate_and_the_report(done):
    out, s, printed = done
    tr = _csv(out / "transport.csv")
    net = net_transport(tr["t_s"], tr["q_fluid_m2_s"], T, 0)
    peak = peak_and_trough(tr["t_s"], tr["q_fluid_m2_s"], T, 0)
    assert net["periods_averaged"] == 1 and net["net_rate"] is not None
    m = re.search(r"net transport rate (\S+) m\^2/s over 1 whole period\(s\) after 0 spin-up", printed)
    assert m and float(m.group(1)) == pytest.approx(net["net_rate"], rel=1e-3)
    m = re.search(r"q peak (\S+) m\^2/s at t/T = (\S+), trough", printed)
    assert m and float(m.group(1)) == pytest.approx(peak["peak_q"], rel=1e-3)
    assert float(m.group(2)) == pytest.approx(peak["peak_phase"], abs=0.005)
    assert s["report"] == "report.md" and (out / "report.md").is_file()
    assert f"report: {out / 'report.md'}" in printed
    assert "# Sheet-flow validation report: sheetflow-mini" in (out / "report.md").read_text()


def test_sheetflow_thermo_rows_carry_the_latest_q(done):
    out, s, _ = done
    th = read_thermo(out)
    assert (out / "thermo.csv").read_text().splitlines()[0].split(",") == list(SHEETFLOW_COLUMNS)
    tr = _csv(out / "transport.csv")
    assert th["step"].tolist() == list(range(0, s["coupling_steps"] + 1, 4))
    for t, q in zip(th["t_s"], th["q_m2_s"]):  # the newest transport sample at or before the row
        k = np.flatnonzero(tr["t_s"] <= t + 1e-12)[-1]
        assert q == tr["q_fluid_m2_s"][k]
    assert s["thermo"]["last"]["contacts"] > 0  # a settled bed: its grains touch


def test_sheetflow_thermo_kinetic_energy_is_the_snapshots(done):
    """The last thermo row (t = T) against the kinetic energy recomputed from the particle snapshot written
    at the same time: sum over mobile grains of m v^2 / 2 + I w^2 / 2, m = rho_s 4/3 pi r^3, I = 2/5 m r^2."""
    import meshio

    out, s, _ = done
    th = read_thermo(out)
    name = s["snapshots"]["last"]  # written at t = T, the run's end
    t_snap = T
    assert th["t_s"][-1] == pytest.approx(t_snap, rel=1e-12)
    pd = meshio.read(out / name).point_data
    mobile = pd["frozen"] == 0
    r, v, w = pd["radius"][mobile], pd["velocity"][mobile], pd["omega"][mobile]
    m = 2650.0 * 4.0 / 3.0 * np.pi * r**3
    ke = float(np.sum(0.5 * m * np.sum(v**2, axis=1)) + np.sum(0.5 * 0.4 * m * r**2 * np.sum(w**2, axis=1)))
    assert ke > 0 and th["kinetic_energy_J"][-1] == pytest.approx(ke, rel=1e-9)
