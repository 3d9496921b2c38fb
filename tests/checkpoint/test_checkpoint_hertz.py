"""Checkpoint and restart of a DEM run under the Hertz-Mindlin law (contact.law = "hertz-mindlin").

The law and its keys are part of the scene a checkpoint records: the restart rebuilds the engine from
scene.toml with the same law, so a run interrupted by Ctrl-C while its contacts carry Mindlin springs
and restarted ends bit for bit where the uninterrupted run ends (a restart under the linear law, or
with another Young's modulus, would not); changing a Hertz key at the restart is refused, naming it.
"""
from __future__ import annotations

import numpy as np

from fesed.runs.checkpoint import latest_checkpoint, read_checkpoint
from state_tree import checkpoint_differences

from test_checkpoint_restart import interrupt_at, last_snapshot, run, summary

# bed-settle's small bed (10 x 8 x 5 grains, 0.02 s) with the linear spring replaced by Hertz-Mindlin
# (t_c = 1.7e-4 s at the impact speed 0.2 m/s: dt = 2e-6 s is t_c/87)
HERTZ_BED = """
name = "bed-settle-hertz"
description = "a small bed settles under Hertz-Mindlin contacts"
[run]
t_end = 0.02
output_every = 0.005
seed = 12345
[domain]
lo = [0.0, 0.0, 0.0]
hi = [0.00297, 0.02673, 0.001485]
periodic = [true, false, true]
[[walls]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
[contact]
law = "hertz-mindlin"
youngs_modulus = 5.0e6
poisson_ratio = 0.3
impact_speed = 0.2
restitution = 0.01
friction = 0.4
[body]
gravity = [0.0, -9.81, 0.0]
buoyancy_density = 1000.0
[dem]
dt = 2.0e-6
skin = 5.4e-5
threads = 1
[particles.lattice]
counts = [10, 8, 5]
spacing = 2.97e-4
origin = [0.0, 2.97e-4, 0.0]
jitter = 1.35e-5
diameter = 2.7e-4
density = 2650.0
"""
CKPT = ["--checkpoint-every", "0.004"]


def test_hertz_bed_interrupted_and_restarted_is_bit_identical(tmp_path, monkeypatch, capsys):
    scene = tmp_path / "bed-settle-hertz.toml"
    scene.write_text(HERTZ_BED)
    plain, full, cut = tmp_path / "plain", tmp_path / "full", tmp_path / "cut"
    assert run([str(scene), "--out", str(plain)], capsys) == 0
    assert run([str(scene), *CKPT, "--out", str(full)], capsys) == 0
    with monkeypatch.context() as m:
        interrupt_at(m, 66)  # mid-run, between the periodic checkpoints at 0.012 and 0.016 s
        assert run([str(scene), *CKPT, "--out", str(cut)]) == 130
    capsys.readouterr()
    saved = read_checkpoint(latest_checkpoint(cut))
    assert saved.meta["scene"]["contact"]["law"] == "hertz-mindlin"
    engine = saved.state["engine"]
    pairs = np.count_nonzero(np.any(engine["_shear"] != 0, axis=-1))
    walls = np.count_nonzero(np.any(engine["_wall_shear"] != 0, axis=-1))
    assert pairs >= 50 and walls >= 20  # Mindlin springs the restart must carry

    assert run(["--restart", str(cut), "--set", "contact.youngs_modulus=6e6"]) == 2
    err = capsys.readouterr().err
    assert "contact.youngs_modulus = " in err and "differs from the checkpointed run's" in err
    assert run(["--restart", str(cut)], capsys) == 0
    assert checkpoint_differences(full, cut)[0] == []
    a, b = last_snapshot(plain), last_snapshot(cut)
    assert np.array_equal(a.points, b.points)
    for name in ("velocity", "omega", "force", "contacts"):
        assert np.array_equal(a.point_data[name], b.point_data[name]), name
    assert summary(cut)["status"] == "ok"
