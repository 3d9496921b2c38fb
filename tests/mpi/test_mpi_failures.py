"""An exception on one rank ends the whole MPI run at once with that rank's traceback (fesed.runs.control:
the other ranks wait in the step's collectives, so a summary, which gathers, cannot be written)."""
from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent


def test_an_error_on_one_rank_stops_every_rank_with_its_traceback(mpirun, python, tmp_path):
    proc = mpirun(2, [python, str(HERE / "failing_rank.py"), str(tmp_path / "run")], timeout=150.0, check=False)
    assert proc.returncode != 0
    assert "fesed: error on MPI rank 1 of 2; stopping all ranks" in proc.stderr
    assert "RuntimeError: injected failure on rank 1" in proc.stderr
    # the other rank did not go on into mismatched collectives (the gathers of a summary)
    assert "TypeError" not in proc.stderr and not (tmp_path / "run" / "summary.json").exists()
