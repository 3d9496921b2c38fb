"""`fesed run` under `mpirun` for the MPI CLI tests: one helper that both test modules share."""
from __future__ import annotations

import json


def run_scene(mpirun, fesed_exe, out, nranks, scene, *sets, timeout=180.0):
    """(summary dict, CompletedProcess) of `fesed run SCENE --out OUT --set ...` on ``nranks`` ranks."""
    args = [fesed_exe, "run", scene, "--out", str(out), "--no-progress"]
    for s in sets:
        args += ["--set", s]
    proc = mpirun(nranks, args, timeout=timeout)
    return json.loads((out / "summary.json").read_text()), proc
