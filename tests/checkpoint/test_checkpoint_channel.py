"""Checkpoint and restart of the VANS channel (fluid.mode = "channel"; fesed.runs.checkpoint,
VANSSolver.get_state).

A serial channel run interrupted (Ctrl-C, or a shorter run.t_end extended by the restart) and restarted
ends bit for bit where the uninterrupted run ends: every array of the final checkpoints is compared with
np.array_equal (velocity and pressure levels, tentative velocity and pressure increment, eps_f levels,
particle fields, k_sgs levels, the coupled scheme's w, profiles; the coupled run's DEM and coupling
state), so is the fields file and, for the coupled case, the last particle snapshot. Fluid-only: the
built-in 2D stokes-layer over one fifth of a period (IPCS with Newton convection, with the kEqn SGS model,
and the monolithic scheme); coupled: 54 grains settling in a 2D channel driven by a pressure gradient.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import meshio
import numpy as np
import pytest

from fesed import parallel
from fesed.runs import progress
from fesed.runs.checkpoint import check_restart, latest_checkpoint, read_checkpoint
from fesed.cli import checkpoint_interval, main
from fesed.fluid.output import written_times
from fesed.scene.tables import load_scene
from state_tree import checkpoint_differences
from coupled_channel_scene import channel_scene

STOKES = ["stokes-layer", "--set", "run.output_every=0.25", "--checkpoint-every", "0.25"]



def run(argv, capsys=None) -> int:
    rc = main(["run", *argv, "--no-progress"])
    if capsys is not None:
        capsys.readouterr()
    return rc


def interrupt_at(monkeypatch, call: int) -> None:
    """A real SIGINT to this process at the ``call``-th progress update (one per step or chunk)."""
    count = {"n": 0}

    def update(self, t):
        count["n"] += 1
        if count["n"] == call:
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(progress.Progress, "update", update)


def state(run_dir: Path) -> dict:
    return read_checkpoint(latest_checkpoint(run_dir)).state


def summary(run_dir: Path) -> dict:
    return json.loads((run_dir / "summary.json").read_text())


# ------------------------------------------------------------------------------------------ fluid only
@pytest.mark.parametrize("overrides, functions", [
    ([], {"u", "u_n", "u_nm1", "u_tilde", "p", "p_n", "phi"}),  # IPCS, rotational, Newton convection
    (['fluid.channel.sgs.model="keqn"'], {"u_tilde", "phi", "k_sgs", "k_n", "k_nm1"}),
    (['fluid.channel.scheme.scheme="coupled"'], {"u", "u_n", "u_nm1", "p", "scheme.w"}),
], ids=["ipcs-newton", "keqn", "coupled-scheme"])
def test_stokes_layer_channel_extended_by_a_restart_is_bit_identical(overrides, functions, tmp_path, capsys):
    sets = [a for o in overrides for a in ("--set", o)]
    plain, full, cut = tmp_path / "plain", tmp_path / "full", tmp_path / "cut"
    assert run([*STOKES, *sets, "--set", "run.t_end=1.0", "--out", str(full)], capsys) == 0
    assert run([*STOKES, *sets, "--set", "run.t_end=0.5", "--out", str(cut)], capsys) == 0
    assert run(["--restart", str(cut), "--set", "run.t_end=1.0"], capsys) == 0
    assert checkpoint_differences(full, cut)[0] == []
    solver = state(cut)["backend"]["solver"]
    assert functions <= set(solver["functions"]) and solver["order_next"] == 2 and solver["t"] == 1.0
    assert all(np.any(solver["functions"][f] != 0) for f in functions - {"p_n"})
    # the fields file goes on where it stopped: the same outputs as the uninterrupted run's
    assert (cut / "fluid.xdmf").read_text() == (full / "fluid.xdmf").read_text()
    assert (cut / "fluid.h5").stat().st_size == (full / "fluid.h5").stat().st_size
    s_full, s_cut = summary(full), summary(cut)
    assert s_cut["profiles"] == s_full["profiles"] and s_cut["measurements"] == s_full["measurements"]
    assert s_cut["nsteps"] == 40 and s_cut["checkpoints"]["restarts"][0]["time"] == 0.5
    if not overrides:  # checkpoints change nothing
        assert run([*STOKES[:3], "--set", "run.t_end=1.0", "--out", str(plain)], capsys) == 0
        assert summary(plain)["profiles"] == s_cut["profiles"]


def test_channel_restart_with_a_smaller_step_and_its_limits(tmp_path, capsys):
    """fluid.channel.dt may change at a restart when it divides the checkpoint's time (the next step is a
    BDF1 start); other channel keys may not."""
    cut = tmp_path / "cut"
    assert run([*STOKES, "--set", "run.t_end=0.5", "--out", str(cut)], capsys) == 0
    assert run(["--restart", str(cut), "--set", "fluid.channel.dt=0.03"]) == 2
    err = capsys.readouterr().err
    assert "fluid.channel.dt = 0.03 s: the checkpoint time t = 0.5 s is not a multiple" in err
    assert run(["--restart", str(cut), "--set", "fluid.channel.ny=16"]) == 2
    assert "fluid.channel.ny = 16 differs from the checkpointed run's 32" in capsys.readouterr().err
    assert run(["--restart", str(cut), "--set", "run.t_end=1.0", "--set", "fluid.channel.dt=0.0125"],
               capsys) == 0
    s = summary(cut)
    assert s["status"] == "ok" and s["dt"] == 0.0125 and s["time_reached"] == pytest.approx(1.0, abs=1e-12)
    assert s["nsteps"] == 80 and s["profiles"]["t"] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert s["measurements"]["stokes_layer"]["max_error"] < 2e-3
    solver = state(cut)["backend"]["solver"]
    assert solver["dt"] == 0.0125 and solver["t0"] == 0.5 and solver["n0"] == 20


def test_restart_after_a_solver_failure_from_an_older_checkpoint(tmp_path, monkeypatch, capsys):
    """A run that failed after its last checkpoint left outputs beyond it in fluid.xdmf: the restart from
    the checkpoint writes its fields to fluid.restart-1.xdmf (a warning says so) and still ends bit for
    bit where the run without the failure ends."""
    from fesed.fluid.linear import FluidSolveError, LinearSubSolve

    base = ["stokes-layer", "--set", "run.output_every=0.25", "--checkpoint-every", "0.5", "--set",
            "run.t_end=1.0"]
    full, failed = tmp_path / "full", tmp_path / "failed"
    assert run([*base, "--out", str(full)], capsys) == 0
    real_solve = LinearSubSolve.solve

    def fail_late(self, x, *, step, t):
        if t > 0.8:
            raise FluidSolveError(self.name, step, t, "KSP diverged (test)")
        return real_solve(self, x, step=step, t=t)

    with monkeypatch.context() as m:
        m.setattr(LinearSubSolve, "solve", fail_late)
        assert run([*base, "--out", str(failed)]) == 3
    err = capsys.readouterr().err
    assert f"fesed run --restart {failed} --set fluid.channel.dt=0.0125" in err
    assert written_times(failed / "fluid.xdmf") == [0.0, 0.25, 0.5, 0.75]
    assert read_checkpoint(latest_checkpoint(failed)).meta["time"] == 0.5
    assert run(["--restart", str(failed)], capsys) == 0
    assert checkpoint_differences(full, failed, skip=("field_times", "fields_file"))[0] == []
    assert written_times(failed / "fluid.restart-1.xdmf") == [0.75, 1.0]
    s = summary(failed)
    assert s["outputs"]["fields"] == "fluid.restart-1.xdmf"
    assert any("fluid.restart-1.xdmf" in w for w in s["warnings"])


def test_channel_checkpoint_restarts_only_on_its_rank_count(monkeypatch):
    """The channel's checkpoints hold each rank's part of the mesh: a restart on another rank count is
    refused with the command that works; checkpoints are accepted under mpirun."""

    class TwoRanks:
        def Get_size(self):
            return 2

    scene = load_scene("stokes-layer")
    monkeypatch.setattr(parallel, "world", lambda: TwoRanks())
    assert checkpoint_interval("0.25", scene) == 0.25
    restart = type("R", (), {"meta": {"mpi_ranks": 1, "scene": scene.to_dict(), "time": 0.5, "kind": "fluid"},
                             "path": Path("x/checkpoints/ckpt-000001"), "run_dir": Path("x")})()
    errs = check_restart(restart, scene, ranks=2)
    assert len(errs) == 1 and "written by 1 MPI rank(s), this run has 2" in errs[0], errs
    assert "mesh is split into 1 parts" in errs[0] and "(without mpirun)" in errs[0]
    assert check_restart(restart, scene, ranks=1) == []
    restart.meta["mpi_ranks"] = 2
    errs = check_restart(restart, scene, ranks=1)
    assert len(errs) == 1 and "mpirun -n 2 fesed run --restart x" in errs[0], errs
    column = load_scene("stokes-layer-1dv")
    restart.meta["scene"] = column.to_dict()
    assert check_restart(restart, column, ranks=1) == []  # the column is on every rank: any count


def test_solver_state_lists_every_field_the_solver_holds():
    """A new Function in the VANS solver must be saved or rebuilt from the configuration: this fails when
    one is added to neither list; set_state then reproduces get_state exactly, and refuses a state of
    another configuration, another rank count or another partition."""
    from dolfinx import fem

    from fesed.fluid import FluidConfig, SGSConfig, VANSSolver
    from fesed.fluid.mesh import build_channel
    from fesed.scene.fluid_config import fluid_config

    cfg = fluid_config(load_scene("stokes-layer", ["fluid.channel.ny=8", 'fluid.channel.sgs.model="keqn"'])
                       .fluid)
    domain = build_channel(cfg)
    solvers = [VANSSolver(domain, cfg.fluid, body_force=cfg.f_x, eps_f=True, particle_flux=True, force=True,
                          drag_coefficient=True) for _ in range(2)]
    a, b = solvers
    from_config = {"delta"}  # the cell sizes
    functions = {k for k, v in vars(a).items() if isinstance(v, fem.Function)}
    assert functions - set(a._STATE_FUNCTIONS) - from_config == set()
    a.u.interpolate(lambda x: np.vstack([np.sin(40 * x[1]), 0 * x[0]]))
    a.eps_f.x.array[:] = np.linspace(0.6, 1.0, len(a.eps_f.x.array))
    for _ in range(2):
        a.step()
    b.set_state(a.get_state())
    sa, sb = a.get_state(), b.get_state()
    assert sorted(sa["functions"]) == sorted(a._STATE_FUNCTIONS)
    assert all(np.array_equal(sa["functions"][k], sb["functions"][k]) for k in sa["functions"])
    a.step()
    b.step()
    assert np.array_equal(a.u.x.array, b.u.x.array) and np.array_equal(a.k_sgs.x.array, b.k_sgs.x.array)
    laminar = VANSSolver(domain, FluidConfig(nu=cfg.fluid.nu, dt=cfg.fluid.dt, sgs=SGSConfig()))
    with pytest.raises(ValueError, match="build it from the same configuration"):
        laminar.set_state(sa)
    # a per-rank state (as mpirun writes it) fits only its rank count and its partition of the mesh
    parted = {k: v for k, v in sa.items() if k != "functions"}
    key = a._partition_key()
    with pytest.raises(ValueError, match="saved on 2 MPI rank"):
        b.set_state({**parted, "ranks": [{"functions": sa["functions"], "partition": key}] * 2})
    with pytest.raises(ValueError, match="partitioned otherwise"):
        b.set_state({**parted, "ranks": [{"functions": sa["functions"], "partition": [key[0], key[1] + 1,
                                                                                     key[2]]}]})
    b.set_state({**parted, "ranks": [{"functions": sa["functions"], "partition": key}]})
    assert np.array_equal(b.u.x.array, sa["functions"]["u"])


# --------------------------------------------------------------------------------------------- coupled
def test_coupled_channel_interrupted_and_restarted_is_bit_identical(tmp_path, monkeypatch, capsys):
    path = tmp_path / "channel.toml"
    path.write_text(channel_scene(output_every=0.001, dpdx=-0.5, added_mass=True))
    plain, full, cut = tmp_path / "plain", tmp_path / "full", tmp_path / "cut"
    ckpt = ["--checkpoint-every", "0.001"]
    assert run([str(path), "--out", str(plain)], capsys) == 0
    assert run([str(path), *ckpt, "--out", str(full)], capsys) == 0
    with monkeypatch.context() as m:
        interrupt_at(m, 7)  # one chunk per step (20 steps < 100): stopped at step 7, between checkpoints
        assert run([str(path), *ckpt, "--out", str(cut)]) == 130
    capsys.readouterr()
    t_cut = summary(cut)["time_reached"]
    assert 0.001 < t_cut < 0.002 and read_checkpoint(latest_checkpoint(cut)).meta["step"] == 7
    assert run(["--restart", str(cut)], capsys) == 0
    # DEM, the channel's fields and levels, coupling forces and added-mass history, profiles: all equal
    assert checkpoint_differences(full, cut)[0] == []
    sim = state(cut)["sim"]
    fields = sim["fluid"]["solver"]["functions"]
    assert {"eps_f", "eps_n", "eps_nm1", "particle_flux", "force"} <= set(fields)
    assert fields["eps_nm1"].min() < 1 and sim["history"] is not None and "lift" in sim["forces"]
    s_plain, s_cut = summary(plain), summary(cut)
    assert s_plain["profiles"] == s_cut["profiles"] and s_cut["coupling_steps"] == 20
    n = len(list(plain.glob("particles_*.vtu")))
    a, b = (meshio.read(d / f"particles_{n - 1:06d}.vtu") for d in (plain, cut))
    assert np.array_equal(a.points, b.points)
    for name in ("velocity", "fluid_force", "lift", "added_mass"):
        assert np.array_equal(a.point_data[name], b.point_data[name]), name
    # the fluid fields (u, p, eps_f) at every output, the restart appending to the file it stopped in
    assert s_cut["fields"] == {"xdmf": "fluid.xdmf", "count": 5} == s_plain["fields"]
    assert written_times(cut / "fluid.xdmf") == pytest.approx([0.0, 0.001, 0.002, 0.003, 0.004], abs=1e-15)
    assert (cut / "fluid.xdmf").read_text() == (plain / "fluid.xdmf").read_text()
    assert (cut / "fluid.h5").stat().st_size == (plain / "fluid.h5").stat().st_size
