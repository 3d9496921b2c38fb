"""The Python API (fesed.run, fesed.read_run): the same run as `fesed run`, returned as a typed result."""
from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

import fesed
from fesed.cli import main

# bed-settle shrunk to 3 x 3 x 3 grains and 10 steps of 2e-6 s (snapshots every 2 steps): seconds
TINY_BED = ["particles.lattice.counts=[3, 3, 3]", "domain.hi=[8.91e-4, 0.02673, 8.91e-4]", "run.t_end=2e-5",
            "run.output_every=4e-6"]
# settling-grain (one grain in the 1DV column) over 20 fluid steps of 2e-4 s
TINY_SETTLING = ["run.t_end=0.004", "run.output_every=0.002"]
# what differs between two runs of the same scene: timings, the host, the folder
VARYING = ("wall_time_s", "timers_s", "out_dir", "particle_steps_per_second", "platform", "threads",
           "timing_shares", "steps_per_second")


def _same_run(a: dict, b: dict) -> dict:
    return {k: v for k, v in a.items() if k not in VARYING}, {k: v for k, v in b.items() if k not in VARYING}


def _cli(tmp_path, scene, overrides, name="cli"):
    out = tmp_path / name
    rc = main(["run", scene, "--out", str(out), "--no-progress"]
              + [a for o in overrides for a in ("--set", o)])
    assert rc == 0
    return out


def test_dem_run_matches_its_summary_and_the_cli(tmp_path, capsys):
    res = fesed.run("bed-settle", out=tmp_path / "api", overrides=TINY_BED)
    assert isinstance(res, fesed.RunResult) and dataclasses.is_dataclass(res)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.status = "changed"
    on_disk = json.loads(res.paths.summary.read_text())
    assert json.loads(json.dumps(dict(res.summary))) == on_disk
    assert (res.status, res.kind, res.scene_name) == ("ok", "dem", "bed-settle") and res.ok
    assert res.t_end == pytest.approx(2e-5, rel=1e-12) and res.wall_time == on_disk["wall_time_s"]
    assert capsys.readouterr().out == ""  # quiet unless verbose

    cli = json.loads((_cli(tmp_path, "bed-settle", TINY_BED) / "summary.json").read_text())
    mine, theirs = _same_run(on_disk, cli)
    assert mine == theirs
    # the same grains at the end, bit for bit (one DEM thread)
    last = res.particles()
    again = fesed.read_run(tmp_path / "cli").particles()
    assert last.file.name == "particles_000005.vtu" and np.array_equal(last.x, again.x)


def test_dem_particles_follow_free_fall(tmp_path):
    """Grains 0.1 d apart (jitter 0.05 d) touch nothing in 20 us: each falls from rest under buoyant
    gravity, v_y = -g (1 - rho_f / rho_s) t exactly (velocity Verlet integrates a constant force
    exactly); the snapshot times come from particles.pvd."""
    res = fesed.run("bed-settle", out=tmp_path / "api", overrides=TINY_BED)
    times = [t for t, _ in res.snapshot_times()]
    assert times == pytest.approx([0, 4e-6, 8e-6, 1.2e-5, 1.6e-5, 2e-5], abs=1e-15)
    g_red = 9.81 * (1 - 1000.0 / 2650.0)
    for t in (8e-6, 2e-5):
        p = res.particles(t=t + 1e-7)  # the nearest snapshot
        assert p.time == pytest.approx(t, abs=1e-15)
        assert p.x.shape == (27, 3) and np.all(p.radius == 1.35e-4)
        assert np.all(p.data["contacts"] == 0)
        assert p.velocity[:, 1] == pytest.approx(np.full(27, -g_red * t), rel=1e-9)
        assert np.abs(p.velocity[:, [0, 2]]).max() < 1e-15
    first = res.particles(t=0.0)
    lattice = 2.97e-4 * np.array([[i, j + 1, k] for i in range(3) for j in range(3) for k in range(3)])
    gap = first.x[:, None, :] - lattice[None, :, :]
    gap[..., [0, 2]] -= 8.91e-4 * np.round(gap[..., [0, 2]] / 8.91e-4)  # periodic in x and z
    dist = np.linalg.norm(gap, axis=2).min(axis=1)
    assert dist.max() <= np.sqrt(3) * 1.35e-5 * (1 + 1e-12)  # within the 0.05 d jitter of a lattice site


def test_read_run_is_the_run_result(tmp_path):
    res = fesed.run("bed-settle", out=tmp_path / "api", overrides=TINY_BED)
    again = fesed.read_run(tmp_path / "api")
    assert again == dataclasses.replace(res, summary=again.summary)
    assert dict(again.summary) == json.loads(json.dumps(dict(res.summary)))
    assert again.paths.snapshots == tmp_path / "api" / "particles.pvd" and again.paths.fields is None
    with pytest.raises(fesed.RunFolderError, match="no height profiles"):
        again.profiles()
    with pytest.raises(fesed.RunFolderError, match="no sheet-flow transport"):
        again.transport()


def test_read_run_errors_name_the_path(tmp_path):
    missing = tmp_path / "no-such-run"
    with pytest.raises(fesed.RunFolderError, match=f"run folder {missing}: no such folder"):
        fesed.read_run(missing)
    (tmp_path / "empty").mkdir()
    with pytest.raises(fesed.RunFolderError, match=str(tmp_path / "empty" / "summary.json")):
        fesed.read_run(tmp_path / "empty")
    (tmp_path / "empty" / "summary.json").write_text("{not json")
    with pytest.raises(fesed.RunFolderError, match="not readable"):
        fesed.read_run(tmp_path / "empty")


def test_bad_input_raises_before_anything_is_written(tmp_path):
    out = tmp_path / "api"
    with pytest.raises(fesed.SceneError, match="run.t_end"):
        fesed.run("bed-settle", out=out, overrides=TINY_BED + ["run.t_end=-1"])
    with pytest.raises(fesed.SceneError, match="no_such_key"):
        fesed.run("bed-settle", out=out, overrides=["dem.no_such_key=1"])
    with pytest.raises(TypeError, match="list of 'dotted.key=value'"):
        fesed.run("bed-settle", out=out, overrides="run.t_end=1")
    assert not out.exists()


def test_scene_object_with_overrides(tmp_path):
    scene = fesed.Scene.from_toml("bed-settle", TINY_BED)
    res = fesed.run(scene, out=tmp_path / "api", overrides=["run.output_every=1e-5"])
    assert res.summary["snapshots"]["count"] == 3  # t = 0, 1e-5, 2e-5
    assert res.summary["scene"]["run"]["output_every"] == 1e-5


def test_coupled_run_matches_its_summary_and_the_cli(tmp_path):
    """One grain settling in the 1DV column through fesed.run and through `fesed run`: the same numbers.
    The result's eps_s profiles hold the grain's volume: int eps_s dy x (Lx Lz) = pi d^3 / 6 (the
    averaging conserves solid volume; trapezoid rule exact on the P1 profile), from the first coupling
    step on (t = 0 is before it)."""
    with pytest.warns(UserWarning, match="above t_c/50"):  # the scene's warning, as fesed run prints it
        res = fesed.run("settling-grain", out=tmp_path / "api", overrides=TINY_SETTLING)
    on_disk = json.loads(res.paths.summary.read_text())
    assert json.loads(json.dumps(dict(res.summary))) == on_disk
    assert (res.status, res.kind) == ("ok", "coupled") and res.t_end == pytest.approx(0.004, rel=1e-9)
    cli = json.loads((_cli(tmp_path, "settling-grain", TINY_SETTLING) / "summary.json").read_text())
    mine, theirs = _same_run(on_disk, cli)
    assert mine == theirs

    prof = res.profiles()
    assert prof.t == pytest.approx([0.0, 0.002, 0.004], abs=1e-12)
    assert prof.ux.shape == prof.eps_s.shape == (3, prof.y.size)
    assert prof.y[0] == 0.0 and prof.y[-1] == pytest.approx(0.02)
    volume = np.pi * 2.7e-4 ** 3 / 6
    assert np.trapz(prof.eps_s[1:], prof.y, axis=1) * 0.01 * 0.01 == pytest.approx([volume] * 2, rel=1e-9)
    assert np.all(prof.eps_s[0] == 0)
    grain = res.particles()
    assert grain.x.shape == (1, 3) and grain.velocity[0, 1] < 0 and grain.x[0, 1] < 0.015  # settling
    assert {"drag", "fluid_force"} <= set(grain.data)  # a coupled run's snapshots carry the fluid forces
    assert grain.data["drag"][0, 1] > 0  # drag opposes the settling


def test_checkpoints_and_verbose_output_as_the_cli(tmp_path, capsys):
    """checkpoint_every / checkpoint_keep act as --checkpoint-every / --checkpoint-keep; verbose prints
    what `fesed run` prints (but the folder and the timings)."""
    res = fesed.run("bed-settle", out=tmp_path / "api", overrides=TINY_BED, checkpoint_every=1e-5,
                    checkpoint_keep=1, verbose=True)
    api_out = capsys.readouterr().out
    kept = sorted(p.name for p in (tmp_path / "api" / "checkpoints").iterdir())
    assert len(kept) == 1 and res.summary["checkpoints"]["last"].endswith(kept[0])
    main(["run", "bed-settle", "--out", str(tmp_path / "cli"), "--no-progress", "--checkpoint-every", "1e-5",
          "--checkpoint-keep", "1"] + [a for o in TINY_BED for a in ("--set", o)])
    cli_out = capsys.readouterr().out

    def same(text, folder):  # (timings vary: the wall time, and the seconds checkpoints took)
        return [re.sub(r"[0-9.]+ s in all", "T s in all", line.replace(str(tmp_path / folder), "OUT"))
                for line in text.splitlines() if "wall" not in line]

    assert same(api_out, "api") == same(cli_out, "cli") and len(same(api_out, "api")) > 5
    with pytest.raises(fesed.SceneError, match="checkpoint-keep"):
        fesed.run("bed-settle", out=tmp_path / "x", overrides=TINY_BED, checkpoint_keep=2)


def test_public_names_load_on_use():
    """`import fesed` loads none of the API's modules (nor numpy); every name of __all__ resolves."""
    import subprocess
    import sys

    code = ("import sys, fesed; print(sorted(m for m in ('numpy', 'fesed.api', 'fesed.results', "
            "'fesed.scene.tables') if m in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.strip() == "[]"
    assert {"run", "read_run", "RunResult", "Scene"} <= set(fesed.__all__)
    for name in fesed.__all__:
        assert getattr(fesed, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        fesed.nope
