"""Grains that leave an open DEM box (dem.outside, fesed.runs.outside): 48 grains falling out of a wall-less box
(bed-settle without its wall: the y = 0 face is open) under each policy, with the real engine; and the
engine's reflect / freeze / remove on a few grains.

On the code before the policy existed, the box runs end with status "ok" and the grains far below the box:
each run test below fails there."""

import json

import numpy as np
import pytest

from fesed.runs.checkpoint import latest_checkpoint, read_checkpoint
from fesed.cli import main
from fesed.runs.outside import OutsidePolicy, beyond, mpi_problem, open_box
from fesed.scene.dem_tables import Domain, Wall

N = 48
OPEN_FLOOR = ["walls=[]", "particles.lattice.counts=[4,3,4]", "domain.hi=[0.001188,0.002,0.001188]",
              "measure.slab=[0.0,0.001]", "output.particles=false", "run.progress=false"]
TICK = 50  # 1 % of the run's 5000 steps (dt = 2e-6 s): when the box is checked


def _run(out, policy, t_end=0.01, checkpoint=None):
    args = ["run", "bed-settle", "--out", str(out)]
    chosen = [] if policy == "error" else [f"dem.outside={policy}"]  # "error": the default
    for s in OPEN_FLOOR + chosen + [f"run.t_end={t_end}"]:
        args += ["--set", s]
    if checkpoint:
        args += ["--checkpoint-every", str(checkpoint)]
    rc = main(args)
    return rc, json.loads((out / "summary.json").read_text())


def _final(out):
    state = read_checkpoint(latest_checkpoint(out)).state["engine"]
    n = int(state["n"])
    return {k: state[k][:n] for k in ("_x", "_v", "_omega", "_ids", "_frozen")}


def test_error_stops_at_a_check_with_the_grains_below_the_floor(tmp_path, capsys):
    out = tmp_path / "err"
    rc, s = _run(out, "error", checkpoint=0.01)
    err = capsys.readouterr().err
    assert rc == 3 and s["status"] == "grains-outside"  # (the code before the policy: 0, "ok")
    o = s["outside"]
    assert s["nsteps"] == o["step"] < 5000
    assert o["step"] % TICK == 0 and f"left the box at step {o['step']}" in err
    g = _final(out)  # the final checkpoint: the stopping state
    below = np.sort(g["_ids"][g["_x"][:, 1] < 0.0])
    assert o["count"] == len(below) > 0 and o["ids"] == below.tolist()
    assert np.all(np.array(o["positions"])[:, 1] < 0.0)


def test_reflect_keeps_the_grains_in_the_box_and_conserves_the_count(tmp_path, capsys):
    out = tmp_path / "reflect"
    rc, s = _run(out, "reflect", checkpoint=0.01)
    capsys.readouterr()
    g = _final(out)
    assert rc == 0 and s["status"] == "grains-reflected" and s["outside"]["count"] > 0
    assert s["n_particles"] == len(g["_ids"]) == N and sorted(g["_ids"].tolist()) == list(range(N))
    assert g["_x"][:, 1].min() >= 0.0


def test_remove_takes_out_exactly_the_grains_reported(tmp_path, capsys):
    out = tmp_path / "remove"
    rc, s = _run(out, "remove", checkpoint=0.01)
    capsys.readouterr()
    o, g = s["outside"], _final(out)
    assert rc == 0 and s["status"] == "grains-removed" and 0 < o["count"]
    assert s["n_particles"] == len(g["_ids"]) == N - o["count"]
    assert set(g["_ids"].tolist()).isdisjoint(o["ids"]) and len(o["ids"]) == o["count"]


def test_freeze_holds_the_grains_below_the_floor(tmp_path, capsys):
    out = tmp_path / "freeze"
    rc, s = _run(out, "freeze", checkpoint=0.01)
    capsys.readouterr()
    o, g = s["outside"], _final(out)
    frozen = g["_frozen"].astype(bool)
    assert rc == 0 and s["status"] == "grains-frozen" and o["count"] == frozen.sum() > 0
    assert sorted(g["_ids"][frozen].tolist()) == o["ids"]
    assert np.all(g["_v"][frozen] == 0.0) and np.all(g["_x"][frozen, 1] < 0.0)


def test_a_closed_box_is_not_checked(tmp_path, capsys):
    """Walls on both y faces and periodic x, z: no open face, no outside block."""
    out = tmp_path / "closed"
    rc = main(["run", "bed-settle", "--out", str(out), "--set", "particles.lattice.counts=[4,3,4]",
               "--set", "domain.hi=[0.001188,0.002,0.001188]", "--set", "measure.slab=[0.0,0.001]",
               "--set", "walls=[{point=[0,0,0],normal=[0,1,0]},{point=[0,0.002,0],normal=[0,-1,0]}]",
               "--set", "run.t_end=0.002", "--set", "output.particles=false", "--set", "run.progress=false"])
    capsys.readouterr()
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and s["status"] == "ok" and s["outside"] is None


def test_open_faces_follow_the_walls_and_periodic_axes():
    dom = Domain(lo=(0.0, 0.0, 0.0), hi=(1.0, 2.0, 3.0), periodic=(True, False, False))
    lo, hi = open_box(dom, [Wall(point=(0, 0, 0), normal=(0, 2.0, 0)), Wall(point=(0, 0, 3), normal=(0, 0, -1))])
    assert lo.tolist() == [-np.inf, -np.inf, 0.0] and hi.tolist() == [np.inf, 2.0, np.inf]
    x = np.array([[5.0, 1.0, 1.0], [0.5, -4.0, 9.0], [0.5, 2.5, 1.0], [0.5, 1.0, -0.1]])
    assert beyond(x, lo, hi).tolist() == [False, False, True, True]


def _engine(n=4):
    from fesed.dem import DEM, ContactParams

    x = np.array([[0.5e-3 + 1e-3 * i, 0.5e-3, 0.5e-3] for i in range(n)])
    return DEM(x, 1e-4, 2650.0, (0, 0, 0), (4e-3, 1e-3, 1e-3), contact=ContactParams(kn=20.0, restitution=0.5,
               friction=0.3), dt=1e-6, skin=4e-5, v=np.tile([0.0, 0.3, 0.0], (n, 1)))


def test_engine_reflect_mirrors_across_the_face_and_reverses_the_normal_velocity():
    dem = _engine()
    dem.run(3000)  # 0.3 m/s for 3 ms: 0.9 mm up, 0.4 mm beyond y = 1 mm
    x0, v0 = dem.x.copy(), dem.v.copy()
    dem.reflect_particles([1, 2], np.full(3, -np.inf), np.array([np.inf, 1e-3, np.inf]))
    np.testing.assert_allclose(dem.x[[1, 2], 1], 2e-3 - x0[[1, 2], 1], rtol=0, atol=1e-18)
    np.testing.assert_array_equal(dem.v[[1, 2], 1], -v0[[1, 2], 1])
    np.testing.assert_array_equal(dem.x[[0, 3]], x0[[0, 3]])
    dem.run(10)
    assert dem.v[1, 1] < 0 and dem.v[0, 1] > 0


def test_engine_freeze_and_remove():
    dem = _engine()
    dem.run(100)
    dem.freeze_particles([0])
    x0 = dem.x[0].copy()
    dem.run(100)
    np.testing.assert_array_equal(dem.x[0], x0)
    assert dem.frozen[0] and np.all(dem.v[0] == 0.0) and dem.v[1, 1] > 0
    keep = dem.remove_particles([1, 3])
    assert keep.tolist() == [True, False, True, False] and dem.n == 2 and dem.ids.tolist() == [0, 2]
    ref = _engine()
    ref.run(200)
    dem.run(50)
    ref.run(50)
    np.testing.assert_allclose(dem.x[1], ref.x[2], rtol=0, atol=1e-15)  # the others go on unchanged
    # a checkpoint of the cut engine restores into a fresh one from the same particles
    fresh = _engine()
    fresh.set_state(dem.get_state())
    assert fresh.n == 2 and fresh.ids.tolist() == [0, 2]
    np.testing.assert_array_equal(fresh.mass, dem.mass)


def test_policies_other_than_error_are_refused_on_several_ranks():
    class Comm:
        def Get_size(self):
            return 2

    assert mpi_problem("error", "dem.outside", 2) is None and mpi_problem("remove", "dem.outside", 1) is None
    msg = mpi_problem("reflect", "coupling.outside", 4)
    assert 'coupling.outside = "reflect" is not supported under mpirun' in msg and '"error"' in msg
    with pytest.raises(NotImplementedError, match="not supported under mpirun"):
        OutsidePolicy("freeze", comm=Comm())
    OutsidePolicy("error", comm=Comm())


@pytest.mark.parametrize(("raw", "value"), [("wrap", "wrap"), ("REMOVE", "REMOVE")])
def test_a_bad_dem_policy_is_one_line_naming_key_value_and_choices(raw, value, tmp_path, capsys):
    out = tmp_path / "bad"
    rc = main(["run", "bed-settle", "--out", str(out), "--set", f"dem.outside={raw}"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert f'dem.outside = "{value}"' in err and '"error", "reflect", "freeze", "remove"' in err
    assert not out.exists()
