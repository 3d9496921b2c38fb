"""dem.threads / coupling.threads = "auto" (the default): what it resolves to, how the scene reads and lists
it, and that summary.json records the count a run used (fesed.scene.checks.resolve_threads)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fesed.scene.tables import load_scene
from fesed.scene.threads import available_threads, resolve_threads
from fesed.scene.schema import SceneError

REPO = Path(__file__).resolve().parents[2]
LAUNCHER = ("OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS", "MV2_COMM_WORLD_LOCAL_SIZE",
            "OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE")


@pytest.fixture
def no_launcher(monkeypatch):
    for var in LAUNCHER:
        monkeypatch.delenv(var, raising=False)
    return monkeypatch


def test_auto_is_the_cores_of_the_process(no_launcher):
    no_launcher.delenv("NUMBA_NUM_THREADS", raising=False)
    assert resolve_threads("auto") == len(os.sched_getaffinity(0)) == available_threads()[0]
    assert resolve_threads(1) == 1 and resolve_threads(3) == 3  # a count is itself


def test_auto_honours_numba_num_threads(no_launcher):
    no_launcher.setenv("NUMBA_NUM_THREADS", "3")
    assert resolve_threads("auto") == 3


@pytest.mark.parametrize("cores, ranks, expected", [(2, 2, 1), (4, 2, 2), (2, 3, 1), (6, 4, 1), (8, 1, 8)])
def test_auto_under_mpirun_shares_the_cores(no_launcher, cores, ranks, expected):
    """Ranks of one node divide the cores (at least one each): 2 ranks on 2 cores do not start 4 threads."""
    no_launcher.setenv("NUMBA_NUM_THREADS", str(cores))
    no_launcher.setenv("OMPI_COMM_WORLD_LOCAL_SIZE", str(ranks))
    assert resolve_threads("auto") == expected
    no_launcher.delenv("OMPI_COMM_WORLD_LOCAL_SIZE")
    no_launcher.setenv("PMI_SIZE", str(ranks))  # a launcher that only gives the world size
    assert resolve_threads("auto") == expected


def test_scene_default_and_values(no_launcher):
    no_launcher.setenv("NUMBA_NUM_THREADS", "2")
    s = load_scene("fluidized-bed")
    assert (s.dem.threads, s.coupling.threads) == ("auto", "auto")
    s = load_scene("fluidized-bed", ["dem.threads=2", "coupling.threads=auto"])
    assert (s.dem.threads, s.coupling.threads) == (2, "auto")
    assert type(s).from_dict(s.to_dict()) == s


@pytest.mark.parametrize("value, words", [
    ("automatic", ['dem.threads: expected an integer or "auto", got string "automatic"']),
    ("0", ["dem.threads = 0", "[1, inf)"]),
    ("1.5", ['dem.threads: expected an integer or "auto", got float 1.5']),
])
def test_bad_thread_values(value, words):
    with pytest.raises(SceneError) as e:
        load_scene("fluidized-bed", [f"dem.threads={value}"])
    assert all(w in str(e.value) for w in words), str(e.value)


def test_schema_lists_the_type_and_default():
    out = subprocess.run([str(Path(sys.executable).with_name("fesed")), "schema"], capture_output=True,
                         text=True, check=True).stdout
    for key in ("dem.threads", "coupling.threads"):
        line = next(x for x in out.splitlines() if x.strip().startswith(key + ":"))
        assert 'an integer or "auto" in [1, inf), default "auto"' in line, line


def test_summary_records_the_resolved_count(tmp_path):
    """A DEM run with the default "auto" under NUMBA_NUM_THREADS = 2 ran 2 threads and says so."""
    env = {k: v for k, v in os.environ.items() if k not in LAUNCHER}
    env.update(NUMBA_NUM_THREADS="2", NUMBA_CACHE_DIR=str(REPO / ".venv" / "numba-cache"))
    fesed = str(Path(sys.executable).with_name("fesed"))
    subprocess.run([fesed, "run", "two-sphere-collision", "--out", str(tmp_path / "r"), "--no-progress"],
                   check=True, env=env, capture_output=True, cwd=tmp_path)
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["threads"]["dem"] == 2 and s["threads"]["scene"] == {"dem": "auto"}
    assert s["threads"]["available"] == 2 and s["threads"]["available_from"] == "NUMBA_NUM_THREADS = 2"
