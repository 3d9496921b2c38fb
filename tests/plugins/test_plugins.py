"""``fesed run --plugin FILE``: user code registers a momentum term and a grain force that a scene then
names; their effect is checked against the analytic answer, and a scene naming them without the plugin
is refused before anything is written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
FESED = [str(ROOT / ".venv" / "bin" / "fesed")]
PLUGIN = str(Path(__file__).with_name("plugin_physics.py"))

# a laminar column driven only by the plugin's body force f = 0.01 m/s^2: steady u = f/nu (H y - y^2/2),
# u_top = f H^2 / (2 nu) = 5 mm/s; the slowest mode decays as exp(-(pi/2)^2 nu t / H^2), 5e-5 by t = 4 s
COLUMN = """name = "plugin-column"
[run]
t_end = 4.0
output_every = 1.0
[fluid]
mode = "column"
[fluid.forcing]
kind = "pressure-gradient"
dpdx = 0.0
[fluid.column]
H = 0.01
n_cells = 16
degree = 2
nu = 1.0e-4
rho = 1000.0
dt = 0.01
closure = "laminar"
start = "rest"
extra_terms = ["push_x"]
"""


def _fesed(*args, cwd):
    return subprocess.run(FESED + list(args), cwd=cwd, capture_output=True, text=True, timeout=600)


def test_a_plugin_momentum_term_drives_the_analytic_column(tmp_path):
    scene = tmp_path / "col.toml"
    scene.write_text(COLUMN)
    out = _fesed("run", str(scene), "--plugin", PLUGIN, "--out", "run", "--no-progress", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    import fesed

    res = fesed.read_run(tmp_path / "run")
    prof = res.profiles()
    ux, _ = prof.at(4.0)
    f, nu, H = 0.01, 1e-4, 0.01
    exact = f / nu * (H * prof.y - prof.y**2 / 2)  # at the profile heights (layer centres)
    # 4 s = 9.9 diffusion times (H^2 / nu / (pi/2)^2): the transient is 5e-5 of u_top = 5 mm/s; P2 holds
    # the parabola exactly; 1e-4 of u_top leaves room for the BDF2 start
    assert np.max(np.abs(ux - exact)) < 1e-4 * f * H**2 / (2 * nu)
    without = prof.at(0.0)[0]
    assert np.max(np.abs(without)) == 0.0  # at rest before the term acts


def test_without_the_plugin_the_scene_is_refused_naming_the_key(tmp_path):
    scene = tmp_path / "col.toml"
    scene.write_text(COLUMN)
    out = _fesed("run", str(scene), "--out", "run", "--no-progress", cwd=tmp_path)
    assert out.returncode == 2
    assert "fluid.column.extra_terms" in out.stderr and "'push_x'" in out.stderr and "--plugin" in out.stderr
    assert not (tmp_path / "run").exists()


def test_a_plugin_grain_force_holds_a_grain_against_its_buoyant_weight(tmp_path):
    common = ["--set", "run.t_end=0.01", "--no-progress"]
    held = _fesed("run", "settling-grain", "--plugin", PLUGIN, "--set", 'coupling.grain_forces=["hold_up"]',
                  "--out", "held", *common, cwd=tmp_path)
    assert held.returncode == 0, held.stderr
    free = _fesed("run", "settling-grain", "--out", "free", *common, cwd=tmp_path)
    assert free.returncode == 0, free.stderr
    import fesed

    v_held = fesed.read_run(tmp_path / "held").particles().velocity
    v_free = fesed.read_run(tmp_path / "free").particles().velocity
    assert abs(v_free[0, 1]) > 1e-4  # the free grain falls (mm/s after 10 ms)
    # the registered force cancels the buoyant weight; what is left is the pressure gradient that its
    # feedback (-F on the fluid) sets up in the column, of order eps_s of the weight: measured 5e-5
    assert np.max(np.abs(v_held)) < 1e-3 * abs(v_free[0, 1])
    summary = json.loads((tmp_path / "held" / "summary.json").read_text())
    assert "hold_up" in json.dumps(summary)


def test_a_missing_or_failing_plugin_is_named(tmp_path):
    out = _fesed("check", "bed-settle", "--plugin", "nowhere.py", cwd=tmp_path)
    assert out.returncode == 2 and "--plugin nowhere.py: no such file" in out.stderr
    bad = tmp_path / "bad.py"
    bad.write_text("raise RuntimeError('boom')\n")
    out = _fesed("check", "bed-settle", "--plugin", str(bad), cwd=tmp_path)
    assert out.returncode == 2 and "RuntimeError while loading it: boom" in out.stderr


def test_load_plugin_from_python_registers(tmp_path):
    import fesed
    from fesed.fluid.momentum_terms import MOMENTUM_TERMS

    fesed.load_plugin(PLUGIN)
    assert "push_x" in MOMENTUM_TERMS
    with pytest.raises(fesed.plugins.PluginError, match="no such file"):
        fesed.load_plugin(tmp_path / "absent.py")


def test_a_restart_loads_the_runs_own_plugins(tmp_path):
    scene = tmp_path / "col.toml"
    scene.write_text(COLUMN.replace("t_end = 4.0", "t_end = 2.0"))
    first = _fesed("run", str(scene), "--plugin", PLUGIN, "--out", "run", "--no-progress",
                   "--checkpoint-every", "1.0", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert json.loads((tmp_path / "run" / "plugins.json").read_text()) == [str(Path(PLUGIN).resolve())]
    again = _fesed("run", "--restart", "run", "--set", "run.t_end=4.0", "--no-progress", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    import fesed

    prof = fesed.read_run(tmp_path / "run").profiles()
    ux, _ = prof.at(4.0)
    f, nu, H = 0.01, 1e-4, 0.01
    assert abs(prof.t[-1] - 4.0) < 1e-9
    assert np.max(np.abs(ux - f / nu * (H * prof.y - prof.y**2 / 2))) < 1e-4 * f * H**2 / (2 * nu)
    (tmp_path / "run" / "plugins.json").unlink()  # without the record (and no --plugin) the names are unknown
    third = _fesed("run", "--restart", "run", "--set", "run.t_end=5.0", "--no-progress", cwd=tmp_path)
    assert third.returncode == 2 and "'push_x' is not a registered momentum term" in third.stderr
