"""Grains that leave the fluid (coupling.outside, fesed.runs.outside): a fluidized bed of 12 grains blown out of
the top of a 6 mm column by q = 0.5 m/s (terminal velocity 35 mm/s), under each policy, through the CLI.

On the code before the policy existed, every run here exits 0 with status "ok" and all 12 grains above the
column (summary.json's coupling.n_outside the only trace): each test below fails there."""

import json

import meshio
import numpy as np
import pytest

from fesed.runs.checkpoint import latest_checkpoint, read_checkpoint
from fesed.cli import main

H = 0.006  # column height [m]: the fluid is 0 <= y <= H
BLOWN_OUT = [
    "particles.lattice.counts=[2,3,2]", "particles.lattice.spacing=6.144e-4",
    "particles.lattice.origin=[3.072e-4,1.657e-4,3.072e-4]", "domain.hi=[0.0012288,0.006,0.0012288]",
    f"fluid.column.H={H}", "fluid.column.n_cells=40", "coupling.inflow=0.5", "run.output_every=0.01",
    "output.plots=false", "run.progress=false",
]
N = 12


def _run(out, policy, t_end=0.06, extra=(), checkpoint=None, restart=False):
    args = ["run", "--restart", str(out)] if restart else ["run", "fluidized-bed", "--out", str(out)]
    chosen = [] if policy == "error" else [f"coupling.outside={policy}"]  # "error": the default
    sets = ([] if restart else BLOWN_OUT + chosen) + [f"run.t_end={t_end}", *extra]
    for s in sets:
        args += ["--set", s]
    if checkpoint:
        args += ["--checkpoint-every", str(checkpoint)]
    rc = main(args)
    return rc, json.loads((out / "summary.json").read_text())


def _final_dem(out):
    """The DEM state of the run's newest checkpoint (written at its end, after the policy's last check)."""
    return read_checkpoint(latest_checkpoint(out)).state["sim"]["dem"]


def test_error_stops_at_the_step_with_ids_positions_and_a_final_checkpoint(tmp_path, capsys):
    out = tmp_path / "err"
    rc, s = _run(out, "error", checkpoint=0.004)
    err = capsys.readouterr().err
    assert rc == 3 and s["status"] == "grains-outside"  # (the code before the policy: 0, "ok")
    o = s["outside"]
    assert s["coupling_steps"] == o["step"] < s["coupling_steps_planned"]  # stopped there
    assert o["time"] == pytest.approx(o["step"] * 4e-4, rel=1e-9)
    assert f"left the fluid at coupling step {o['step']}" in err and 'coupling.outside = "error"' in err
    # the final checkpoint is the stopping state: exactly the reported grains are above the column top
    assert s["checkpoints"]["last_time_s"] == pytest.approx(o["time"], rel=1e-12)
    dem = _final_dem(out)
    n = int(dem["n"])
    x, ids = dem["_x"][:n], dem["_ids"][:n]
    above = ids[x[:, 1] > H]
    assert n == N and 0 < o["count"] == len(above) and sorted(o["ids"]) == sorted(above.tolist())
    np.testing.assert_array_equal(np.array(o["positions"]), x[np.argsort(ids)][np.sort(above)])
    assert "--restart" in o["message"] and "coupling.outside=remove" in o["message"]


def test_restart_after_an_error_stop_goes_on_under_another_policy(tmp_path, capsys):
    out = tmp_path / "err"
    _run(out, "error", checkpoint=0.004)
    rc, s = _run(out, None, restart=True, extra=["coupling.outside=remove"])
    capsys.readouterr()
    assert rc == 0 and s["status"] == "grains-removed" and s["time_reached"] == pytest.approx(0.06)
    assert s["n_particles"] == N - s["outside"]["count"]


def test_reflect_keeps_every_grain_in_the_fluid_and_conserves_the_count(tmp_path, capsys):
    out = tmp_path / "reflect"
    rc, s = _run(out, "reflect", checkpoint=0.06)
    err = capsys.readouterr().err
    o = s["outside"]
    assert rc == 0 and s["status"] == "grains-reflected" and "were reflected" in err
    assert o["count"] >= N and o["grains"] == N  # every grain reached the top, some many times
    assert s["n_particles"] == N and s["coupling"]["n_outside"] == 0
    dem = _final_dem(out)
    n = int(dem["n"])
    y = dem["_x"][:n, 1]
    assert n == N and sorted(dem["_ids"][:n].tolist()) == list(range(N))
    assert y.min() >= 0.0 and y.max() <= H


def test_remove_reduces_the_count_by_exactly_the_number_reported(tmp_path, capsys):
    out = tmp_path / "remove"
    rc, s = _run(out, "remove", t_end=0.0132, checkpoint=0.0132)
    err = capsys.readouterr().err
    o = s["outside"]
    assert rc == 0 and s["status"] == "grains-removed" and "were removed" in err
    dem = _final_dem(out)
    n = int(dem["n"])
    left = set(dem["_ids"][:n].tolist())
    assert 0 < o["count"] < N and s["n_particles"] == n == N - o["count"]
    assert o["count"] == sum(e["n"] for e in o["events"]) == len(o["ids"])
    assert left.isdisjoint(o["ids"]) and left | set(o["ids"]) == set(range(N))
    assert all(0.0 < e["time"] <= 0.0132 for e in o["events"])


def test_frozen_grains_do_not_move(tmp_path, capsys):
    out = tmp_path / "freeze"
    rc, s = _run(out, "freeze", t_end=0.04, extra=["output.particles=true"])
    capsys.readouterr()
    o = s["outside"]
    assert rc == 0 and s["status"] == "grains-frozen" and o["count"] > 0
    early = [i for e in o["events"] if e["time"] < 0.03 for i in e["ids"]]  # frozen before the last 2 outputs
    assert early
    snaps = []
    for name in ("particles_000003.vtu", "particles_000004.vtu"):  # t = 0.03, 0.04 s
        m = meshio.read(out / name)
        order = np.argsort(m.point_data["id"])
        snaps.append({k: np.asarray(v)[order] for k, v in m.point_data.items()} | {"x": m.points[order]})
    for snap in snaps:
        assert snap["frozen"][early].all() and np.all(snap["velocity"][early] == 0.0)
        assert np.all(snap["x"][early, 1] > H)
    np.testing.assert_array_equal(snaps[0]["x"][early], snaps[1]["x"][early])
    assert s["n_particles"] == N and o["grains"] == o["count"]  # each grain frozen once


def test_remove_restart_is_bit_for_bit(tmp_path, capsys):
    """Removals before and after the checkpoint: the restarted run ends in the same state, record included."""
    whole, split = tmp_path / "whole", tmp_path / "split"
    _, a = _run(whole, "remove", t_end=0.02, checkpoint=0.02)
    _, b0 = _run(split, "remove", t_end=0.012, checkpoint=0.012)
    _, b = _run(split, None, t_end=0.02, restart=True)
    capsys.readouterr()
    assert 0 < b0["outside"]["count"] < a["outside"]["count"]  # removals on both sides of the restart
    assert a["outside"] == b["outside"] and a["n_particles"] == b["n_particles"]
    da, db = _final_dem(whole), _final_dem(split)
    for key in ("n", "_x", "_v", "_omega", "_ids", "_shear", "f"):
        np.testing.assert_array_equal(da[key], db[key], err_msg=key)


@pytest.mark.parametrize(("raw", "value"), [("bounce", "bounce"), ("Error", "Error"), ('""', "")])
def test_a_bad_policy_is_one_line_naming_key_value_and_choices(raw, value, tmp_path, capsys):
    out = tmp_path / "bad"
    rc = main(["run", "fluidized-bed", "--out", str(out), "--set", f"coupling.outside={raw}"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert f'coupling.outside = "{value}"' in err and '"error", "reflect", "freeze", "remove"' in err
    assert not out.exists()
