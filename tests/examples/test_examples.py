"""Every examples/*.py runs at its tiny size (FESED_EXAMPLES_QUICK=1) and exits 0; each checks its own
result (an assert or a non-zero exit). Run as a subprocess in an empty folder, as a user would run it;
an example writes only under its working folder, never into the repository."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((REPO / "examples").glob("*.py"))


def _tree(folder: Path) -> set[str]:
    """The repository's files outside the ignored run outputs and caches (what an example must not touch)."""
    skip = {".venv", ".git", "runs", "__pycache__", "bench-out", "build"}
    return {str(p.relative_to(folder)) for p in folder.rglob("*")
            if not skip.intersection(p.relative_to(folder).parts) and "numba-cache" not in str(p)}


def test_there_are_examples():
    assert len(EXAMPLES) >= 2, f"no examples found in {REPO / 'examples'}"


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs_quick(script: Path, tmp_path: Path):
    before = _tree(REPO / "examples")
    env = {**os.environ, "FESED_EXAMPLES_QUICK": "1"}
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=1200)
    tail = (proc.stdout + proc.stderr)[-4000:]
    assert proc.returncode == 0, f"{script.name} exited {proc.returncode}:\n{tail}"
    assert _tree(REPO / "examples") == before, f"{script.name} wrote into {REPO / 'examples'}"
