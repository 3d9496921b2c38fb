"""A sheet-flow run interrupted (Ctrl-C) and restarted keeps its recorder: the restarted run writes the
transport.csv, phase-averaged profiles and micromechanics of the uninterrupted run, bit for bit.

The recorder (fesed.sheetflow.recorder.SheetFlowRecorder) gathers samples, phase captures, profile and
micromechanics sums and pooled values over the whole run; its get_state / set_state go through the
checkpoint (SheetFlowRun.get_state delegates), so nothing is lost at a restart. Before, a restarted run
rebuilt the recorder at the scene's start time, overwrote transport.csv and took the t/T = 0 capture again.
"""
from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest

from fesed.runs import progress
from fesed.cli import main
from state_tree import checkpoint_differences

SMALL_AREA = "domain.hi=[0.004780460228890102, 0.075, 0.00276]"  # sheetflow-mini on a quarter: 720 grains


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("beds")


#: the small scenes' extra state: the control's pressure-gradient correction and each grain's dispersion
SMALL_SCENE_STATE = ["coupling.dispersion=true", 'fluid.column.forcing_control="free-stream"']
#: the small scenes' closure: k-omega (k, ln omega and the cross-diffusion switch) over the grains, its
#: length bounded by the bed-integral mixing length of the grains' eps_f
SMALL_SCENE_K_OMEGA = ['fluid.column.closure="k-omega"', 'fluid.column.forcing_control="free-stream"',
                       "fluid.column.bed_length_limit=true"]


def argv(out, cache, extra=()):
    # the fluid step pinned at 6.25e-4 s (the scene's is 2.5e-3 s): 40 coupling steps, samples every 2
    sets = [*extra, SMALL_AREA, f'particles.bed.cache="{cache}"', "fluid.column.dt=0.000625", "run.t_end=0.025",
            "run.output_every=0.00625",
            "sheetflow.phases=[0.0, 0.004]", "sheetflow.sample_every=0.00125"]
    return ["run", "sheetflow-mini", "--out", str(out), "--no-progress", "--checkpoint-every", "0.00625",
            *[a for s in sets for a in ("--set", s)]]


@pytest.mark.parametrize("extra", [(), SMALL_SCENE_STATE, SMALL_SCENE_K_OMEGA],
                         ids=["mini", "control-and-dispersion", "k-omega-and-control"])
def test_sheetflow_run_interrupted_and_restarted_keeps_its_recorder(tmp_path, cache, monkeypatch, capsys, extra):
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert main(argv(full, cache, extra)) == 0
    count = {"n": 0}

    def update(self, t):  # Ctrl-C at the 15th chunk (t = 15 dt_f), between two checkpoints
        count["n"] += 1
        if count["n"] == 15:
            os.kill(os.getpid(), signal.SIGINT)

    with monkeypatch.context() as m:
        m.setattr(progress.Progress, "update", update)
        assert main(argv(cut, cache, extra)) == 130
    s = json.loads((cut / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["coupling_steps"] == 15
    # the interrupted run's own files hold what it had: the samples up to t = 15 dt_f
    assert len((cut / "transport.csv").read_text().splitlines()) == 1 + 8
    assert main(["run", "--restart", str(cut), "--no-progress"]) == 0
    capsys.readouterr()

    assert (full / "transport.csv").read_text() == (cut / "transport.csv").read_text()
    assert len((cut / "transport.csv").read_text().splitlines()) == 1 + 21  # t = 0 ... 0.025 s
    for name in ("profiles.npz", "micro_0.00.npz", "micro_0.004.npz"):
        a, b = np.load(full / name), np.load(cut / name)
        assert a.files == b.files, name
        for k in a.files:
            assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), (name, k)
    assert (full / "profiles.csv").read_text() == (cut / "profiles.csv").read_text()
    sf, sc = (json.loads((d / "summary.json").read_text()) for d in (full, cut))
    assert sf["transport"] == sc["transport"] and sf["sheetflow"]["micro"] == sc["sheetflow"]["micro"]
    assert sf["sheetflow"]["profiles"] == sc["sheetflow"]["profiles"]
    assert sc["sheetflow"]["profiles"]["0.00"]["periods"] == [0]  # t/T = 0 captured once, before the cut
    assert sf["sheetflow_history"] == sc["sheetflow_history"] and sf["grains"] == sc["grains"]
    assert not any("resumed" in w or "recorder" in w for w in sc["warnings"])
    assert checkpoint_differences(full, cut)[0] == []
