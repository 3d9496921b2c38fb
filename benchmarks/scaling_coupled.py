#!/usr/bin/env python3
"""Strong scaling of a coupled scene from 1 to 2 MPI ranks, time split per phase.

Runs ``fesed run SCENE`` (default ``sheetflow-mini``: 2400 coarse grains over the 1DV column, the DEM in x
slabs under MPI, the column replicated on every rank) for ``--t-end`` simulated seconds, once per rank
count and ``--repeat`` times alternating between the counts (the machine is shared), each as a subprocess
(``mpirun -n P`` for P > 1), and reads the phases from its ``summary.json``:

    coupling phases  locate, average, fluid, evaluate, forces, dem (``timers_s["coupling.*"]``: rank 0's)
    DEM per rank     compute (integrate + neighbor + force + wall), exchange (ghosts + halo), migration,
                     sync (the rebuild decision), from ``mpi.per_rank[*].timers_s``

Waiting for a slower or descheduled rank appears in exchange and sync, so on a machine with other jobs
(the JSON records the load average) the speed-up understates what idle cores give; read the per-phase
split. The set-up (JIT, bed from the cache) is excluded: ``stepping`` is the coupling loop.

    .venv/bin/python benchmarks/scaling_coupled.py                       # sheetflow-mini, 0.05 s, 2 repeats
    .venv/bin/python benchmarks/scaling_coupled.py --t-end 0.02 --repeat 1

Writes benchmarks/results/scaling_coupled.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "scaling_coupled.json"
COUPLING = ("locate", "average", "fluid", "evaluate", "forces", "dem")
DEM_PHASES = {"compute": ("integrate", "neighbor", "force", "wall"), "exchange": ("ghosts", "halo"),
              "migration": ("migrate",), "sync": ("sync",)}


def env() -> dict:
    e = dict(os.environ)
    e.setdefault("NUMBA_CACHE_DIR", str(REPO / ".venv" / "numba-cache"))
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        e.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        e.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    e.setdefault("OMPI_MCA_mpi_yield_when_idle", "1")
    return e


def run_once(nranks: int, args, out: Path) -> dict:
    fesed = str(Path(sys.executable).with_name("fesed"))
    cmd = [fesed, "run", args.scene, "--out", str(out), "--overwrite", "--no-progress",
           "--set", f"run.t_end={args.t_end}", "--set", f"run.output_every={args.t_end}"]
    for s in args.set:
        cmd += ["--set", s]
    if nranks > 1:
        cmd = [shutil.which("mpirun"), "-n", str(nranks), "--oversubscribe", *cmd]
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env(), cwd=REPO, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    s = json.loads((out / "summary.json").read_text())
    timers = s["timers_s"]
    rec = {"ranks": nranks, "wall_s": wall, "stepping_s": timers["stepping"],
           "coupling_s": {k: timers.get(f"coupling.{k}", 0.0) for k in COUPLING},
           "particles": s["n_particles"], "coupling_steps": s["coupling_steps"],
           "load_avg": [load0, os.getloadavg()[0]]}
    mpi = s.get("mpi")
    if mpi:
        rec["dem_per_rank_s"] = [{name: sum(r["timers_s"].get(k, 0.0) for k in keys)
                                  for name, keys in DEM_PHASES.items()} for r in mpi["per_rank"]]
        rec["particles_per_rank"] = [r["particles"] for r in mpi["per_rank"]]
        rec["migrated"] = mpi["migrated"]
    return rec


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="sheetflow-mini")
    ap.add_argument("--t-end", type=float, default=0.05, help="simulated seconds per run [s]")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scene override")
    ap.add_argument("--json", default=str(RESULTS))
    args = ap.parse_args()
    if any(p > 1 for p in args.ranks) and shutil.which("mpirun") is None:
        print("scaling_coupled: mpirun not found (openmpi-bin)", file=sys.stderr)
        return 2
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            for p in args.ranks:
                rec = run_once(p, args, Path(tmp) / f"p{p}-{k}")
                runs.append(rec)
                print(f"{p} rank(s): stepping {rec['stepping_s']:.1f} s (wall {rec['wall_s']:.1f} s), "
                      f"dem {rec['coupling_s']['dem']:.1f} s, load {rec['load_avg'][0]:.1f}", flush=True)
    best = {p: min((r for r in runs if r["ranks"] == p), key=lambda r: r["stepping_s"]) for p in args.ranks}
    base = best[min(args.ranks)]["stepping_s"]
    out = {"benchmark": "scaling_coupled", "scene": args.scene, "t_end_s": args.t_end, "overrides": args.set,
           "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
           "runs": runs,
           "speedup_best": {str(p): base / best[p]["stepping_s"] for p in args.ranks},
           "note": "stepping = the coupling loop (set-up excluded); exchange and sync include waiting for a "
                   "descheduled rank on a shared machine"}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out["speedup_best"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
