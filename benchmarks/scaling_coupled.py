#!/usr/bin/env python3
"""Two cores on a coupled scene: 1 vs 2 threads (one process) and 1 vs 2 MPI ranks, side by side, per phase.

Runs ``fesed run SCENE`` (default ``sheetflow-mini``: 2400 coarse grains over the 1DV column) for ``--t-end``
simulated seconds in each configuration of ``--configs`` (``PxT``: P ranks (``mpirun -n P`` for P > 1) of
T threads each, dem.threads = coupling.threads = T; default 1x1, 1x2, 2x1), ``--repeat`` times, the
configurations interleaved within each repeat (the machine is shared: the best of the repeats is reported,
and the JSON keeps every run with the load average before and after). ``--tree LABEL=PATH``
(repeatable) adds another source tree, e.g. the code before a change (``git archive BASE | tar -x -C
PATH``), run through the same interpreter with its fesed first on sys.path (links fesed/dem and
fesed/forms are made in PATH) in the same interleaved loop, so old and new are compared side by side. Each
run is a subprocess, in the repository root (one bed cache); the phases come from its ``summary.json``:

    coupling phases  locate, average, fluid, evaluate, forces, dem (``timers_s["coupling.*"]``: rank 0's)
    DEM per rank     compute (integrate + neighbor + force + wall), exchange (ghosts + halo), migration,
                     sync (the rebuild decision), from ``mpi.per_rank[*].timers_s``

Waiting for a slower or descheduled rank or thread appears in exchange and sync (ranks) or in the DEM's
force phase (threads), so on a machine with other jobs the speed-up understates what idle cores give. The
set-up (JIT, bed from the cache) is excluded: ``stepping`` is the coupling loop. Speed-ups are best-of
stepping of 1x1 over each configuration, per tree.

    .venv/bin/python benchmarks/scaling_coupled.py --json /tmp/scaling_coupled.json     # 0.25 s, 2 repeats
    .venv/bin/python benchmarks/scaling_coupled.py --tree old=/tmp/fesed-base --repeat 3 --json OUT.json

Writes its JSON only where --json says.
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
COUPLING = ("locate", "average", "fluid", "evaluate", "forces", "dem")
DEM_TIMER_GROUPS = {"compute": ("integrate", "neighbor", "force", "wall"), "exchange": ("ghosts", "halo"),
              "migration": ("migrate",), "sync": ("sync",)}


def env() -> dict:
    e = dict(os.environ)
    e.setdefault("NUMBA_CACHE_DIR", str(REPO / ".venv" / "numba-cache"))
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        e.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        e.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    e.setdefault("OMPI_MCA_mpi_yield_when_idle", "1")
    return e


# `fesed` from another source tree: the editable install's finder (which maps fesed to this checkout) is
# dropped, the tree goes first on sys.path; fesed.dem and fesed.forms are its dem/ and forms/ (linked).
LAUNCH = ("import sys; sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in "
          "getattr(f, '__module__', '')]; sys.path.insert(0, sys.argv.pop(1)); "
          "from fesed.cli import main; sys.exit(main())")


def fesed_command(path: str | None) -> list[str]:
    if path is None:
        return [str(Path(sys.executable).with_name("fesed"))]
    for sub in ("dem", "forms"):
        link = Path(path) / "fesed" / sub
        if not link.exists():
            link.symlink_to(Path(path).resolve() / sub, target_is_directory=True)
    return [sys.executable, "-c", LAUNCH, str(Path(path).resolve())]


def run_once(tree: str, path: str | None, nranks: int, threads: int, args, out: Path) -> dict:
    cmd = [*fesed_command(path), "run", args.scene, "--out", str(out), "--overwrite", "--no-progress",
           "--set", f"run.t_end={args.t_end}", "--set", f"run.output_every={args.t_end}",
           "--set", f"dem.threads={threads}", "--set", f"coupling.threads={threads}"]
    for s in args.set:
        cmd += ["--set", s]
    if nranks > 1:
        cmd = [shutil.which("mpirun"), "-n", str(nranks), "--oversubscribe", *cmd]
    e = env()
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=e, cwd=REPO, stdout=subprocess.DEVNULL)  # one bed cache
    wall = time.perf_counter() - t0
    s = json.loads((out / "summary.json").read_text())
    timers = s["timers_s"]
    rec = {"tree": tree, "ranks": nranks, "threads": threads, "wall_s": wall,
           "stepping_s": timers["stepping"],
           "coupling_s": {k: timers.get(f"coupling.{k}", 0.0) for k in COUPLING},
           "particles": s["n_particles"], "coupling_steps": s["coupling_steps"],
           "load_avg": [load0, os.getloadavg()[0]], "threads_used": s.get("threads")}
    mpi = s.get("mpi")
    if mpi:
        rec["dem_per_rank_s"] = [{name: sum(r["timers_s"].get(k, 0.0) for k in keys)
                                  for name, keys in DEM_TIMER_GROUPS.items()} for r in mpi["per_rank"]]
        rec["particles_per_rank"] = [r["particles"] for r in mpi["per_rank"]]
        rec["migrated"] = mpi["migrated"]
    return rec


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="sheetflow-mini")
    ap.add_argument("--t-end", type=float, default=0.25, help="simulated seconds per run [s]")
    ap.add_argument("--configs", nargs="+", default=["1x1", "1x2", "2x1"], help="RANKSxTHREADS")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--tree", action="append", default=[], metavar="LABEL=PATH",
                    help="another source tree to time side by side (e.g. the code before a change)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scene override")
    ap.add_argument("--json", default=None, help="write the figures here (nothing written without it)")
    args = ap.parse_args()
    configs = [tuple(int(v) for v in c.split("x")) for c in args.configs]
    if any(p > 1 for p, _ in configs) and shutil.which("mpirun") is None:
        print("scaling_coupled: mpirun not found (openmpi-bin)", file=sys.stderr)
        return 2
    trees = [("this", None)] + [tuple(t.split("=", 1)) for t in args.tree]
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            for tree, path in trees:
                for p, t in configs:
                    rec = run_once(tree, path, p, t, args, Path(tmp) / f"{tree}-{p}x{t}-{k}")
                    runs.append(rec)
                    print(f"{tree} {p} rank(s) x {t} thread(s): stepping {rec['stepping_s']:.2f} s (wall "
                          f"{rec['wall_s']:.1f} s), dem {rec['coupling_s']['dem']:.2f} s, average "
                          f"{rec['coupling_s']['average']:.2f} s, load {rec['load_avg'][0]:.1f}", flush=True)
    best, speedup = {}, {}
    for tree, _ in trees:
        for p, t in configs:
            mine = [r for r in runs if r["tree"] == tree and r["ranks"] == p and r["threads"] == t]
            best[f"{tree} {p}x{t}"] = min(mine, key=lambda r: r["stepping_s"])
        base = best.get(f"{tree} 1x1")
        for p, t in configs:
            if base is not None:
                speedup[f"{tree} {p}x{t}"] = base["stepping_s"] / best[f"{tree} {p}x{t}"]["stepping_s"]
    out = {"benchmark": "scaling_coupled", "scene": args.scene, "t_end_s": args.t_end, "overrides": args.set,
           "trees": {t: p for t, p in trees}, "repeat": args.repeat,
           "machine": {"cpus": os.cpu_count(), "affinity": len(os.sched_getaffinity(0)),
                       "platform": platform.platform()},
           "best_stepping_s": {k: r["stepping_s"] for k, r in best.items()},
           "best_phases_s": {k: r["coupling_s"] for k, r in best.items()},
           "speedup_best": speedup,
           "runs": runs,
           "note": "stepping = the coupling loop (set-up excluded), best of the repeats, configurations "
                   "interleaved; exchange and sync include waiting for a descheduled rank on a shared "
                   "machine; load_avg: 1-minute load before and after each run"}
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({"best_stepping_s": out["best_stepping_s"], "speedup_best": speedup}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
