#!/usr/bin/env python3
"""Start-up benchmark: wall time from the command to the first step of a short run, and where it goes.

For each scene, a subprocess runs ``.venv/bin/python -c <the fesed entry point> run SCENE --set
run.t_end=<one step> --out TMP --no-progress`` (the entry point of ``.venv/bin/fesed``, with timers added:
see below), and the figures are read off its clock:

* ``first_step_s``: from the parent's launch of the subprocess to the end of the run's first step (the
  ``advance()`` of fesed.runs.control, which includes the t = 0 output); the headline;
* ``total_s``: to the process's exit (summary, plots and interpreter exit included);
* the split of ``first_step_s``, exclusive seconds (a nested phase's time is not counted in its parent):
  ``interpreter`` (until the entry point's first line runs), ``import`` (Python imports), ``mpi_petsc``
  (importing mpi4py.MPI and petsc4py.PETSc: MPI_Init and PetscInitialize), ``ffcx`` (dolfinx.jit.ffcx_jit:
  form and element compilation, or loading them from the JIT cache; ``ffcx_compiled`` counts the
  compilations, i.e. cache misses), ``numba`` (Numba dispatchers' compile: loading from the on-disk cache or
  compiling), ``setup`` (the rest until the time loop starts: scene parsing and checks, mesh, spaces,
  matrices, DEM build, output folder), ``step`` (the first ``advance()``, less its own JIT).

Caches: "cold" runs get a fresh empty Numba cache (``NUMBA_CACHE_DIR``) and a fresh DOLFINx/FFCx JIT cache
(``XDG_CACHE_HOME``, under which dolfinx 0.5.2 keeps ``fenics/``); "warm" runs share one pair of cache
folders per tree, filled by one unrecorded run of the same scene first (so "warm" is a user's second run).
Python's own bytecode (__pycache__) is warm in both. Best of ``--repeat`` for each figure (the run with the
smallest ``first_step_s`` is reported whole; cold: best of ``--cold-repeat``, default 1), passes interleaved
over trees and scenes so that they see the same load on a shared machine.

``--baseline REV`` times another commit side by side in the same invocation: a ``git worktree`` of REV in a
temporary folder, with its own .venv made by its tools/bootstrap.sh (about 20 s), removed at the end.

    .venv/bin/python benchmarks/startup.py --json /tmp/startup.json            # this tree, best of 3
    .venv/bin/python benchmarks/startup.py --baseline 5427f49 --repeat 3 \
        --json benchmarks/results/startup.json

Defaults: --json benchmarks/results/startup.json; the JSON is the only file written (besides temporary
folders). About 2-4 minutes for 4 scenes x (cold + warm) x 3 repeats x 2 trees on 2 shared cores.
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
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
SCENES = ("two-sphere-collision", "stokes-layer-1dv", "stokes-layer", "settling-grain")
TARGET_FLUID_S = 2.0  # issue 21: at most 2 s from the command to the first step of a fluid scene, warm

# The child: fesed's entry point (as .venv/bin/fesed) with exclusive-time phase timers. Each timed call
# charges the time since the last switch to the phase on top of the stack, so nested phases (a cache load
# inside an import, an import inside a compilation) are counted once, in the innermost phase.
CHILD = r'''
import builtins, json, os, sys, time
T0 = time.time()
stack, acc, marks, counts = ["setup"], {}, {"start": T0}, {"ffcx_compiled": 0}
last = [time.perf_counter()]
def switch(push=None):
    now = time.perf_counter()
    acc[stack[-1]] = acc.get(stack[-1], 0.0) + now - last[0]
    last[0] = now
    if push is None:
        stack.pop()
    else:
        stack.append(push)
def timed(phase, fn):
    def wrapper(*a, **k):
        switch(phase)
        try:
            return fn(*a, **k)
        finally:
            switch()
    wrapper.__wrapped__ = fn
    return wrapper
patched = set()
def patch():
    m = sys.modules.get("dolfinx.jit")
    if m is not None and "ffcx" not in patched and hasattr(m, "ffcx_jit"):
        patched.add("ffcx")
        orig = m.ffcx_jit
        def ffcx_jit(*a, **k):
            r = orig(*a, **k)
            if r[2][0] is not None:
                counts["ffcx_compiled"] += 1
            return r
        m.ffcx_jit = timed("ffcx", ffcx_jit)
    m = sys.modules.get("numba.core.dispatcher")
    if m is not None and "numba" not in patched and hasattr(m, "Dispatcher"):
        patched.add("numba")
        m.Dispatcher.compile = timed("numba", m.Dispatcher.compile)
orig_import = builtins.__import__
INIT = ("mpi4py.MPI", "petsc4py.PETSc")
def traced_import(name, globals=None, locals=None, fromlist=(), level=0):
    full = name + "." + fromlist[0] if fromlist else name
    init = next((m for m in (name, full) if m in INIT and m not in sys.modules), None)
    if init is None and stack[-1] in ("import", "mpi_petsc"):
        return orig_import(name, globals, locals, fromlist, level)
    switch("mpi_petsc" if init else "import")
    try:
        return orig_import(name, globals, locals, fromlist, level)
    finally:
        switch()
        patch()
builtins.__import__ = traced_import
from fesed.cli import main
import fesed.runs.control as rc
marks["cli_imported"] = time.time()
orig_execute = rc._execute
def _execute(run):
    orig_advance = run.advance
    def advance():
        switch()  # the set-up ends here
        marks["loop_start"] = time.time()
        stack.append("step")
        try:
            return orig_advance()
        finally:
            switch()
            stack.append("finish")
            marks["first_step"] = time.time()
            marks["split_at_first_step"] = dict(acc)
    run.advance = advance
    return orig_execute(run)
rc._execute = _execute
try:
    status = main()
finally:
    builtins.__import__ = orig_import
    switch()
    marks["end"] = time.time()
    marks["split_total"] = dict(acc)
    marks.update(counts)
    with open(os.environ["FESED_STARTUP_TRACE"], "w") as f:
        json.dump(marks, f)
sys.exit(status)
'''


def one_step(scene: str, tree: Path) -> float:
    """The run.t_end of a one-step run of ``scene`` [s]: its fluid step (fluid and coupled scenes, one
    coupling step) or its DEM step (DEM-only scenes), read from the built-in scene file."""
    raw = tomllib.loads((tree / "fesed" / "scenes" / f"{scene}.toml").read_text())
    fluid = raw.get("fluid")
    if fluid is not None:
        return float(fluid[fluid.get("mode", "channel")]["dt"])
    return float(raw["dem"]["dt"])


def run_once(tree: Path, scene: str, caches: Path, work: Path) -> dict:
    """One timed run of ``scene`` by ``tree``'s fesed with the caches under ``caches``; the figures."""
    out, trace = work / "out", work / "trace.json"
    shutil.rmtree(out, ignore_errors=True)
    trace.unlink(missing_ok=True)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(caches / "numba"), XDG_CACHE_HOME=str(caches / "xdg"),
               FESED_STARTUP_TRACE=str(trace), OMP_NUM_THREADS="1")
    cmd = [str(tree / ".venv" / "bin" / "python"), "-c", CHILD, "run", scene, "--out", str(out),
           "--no-progress", "--set", f"run.t_end={one_step(scene, tree)!r}"]
    t0 = time.time()
    proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True)
    t_exit = time.time()
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:1] + cmd[3:])} exited {proc.returncode}:\n{proc.stderr[-3000:]}")
    m = json.loads(trace.read_text())
    split = m.get("split_at_first_step", m["split_total"])
    row = {
        "first_step_s": m.get("first_step", m["end"]) - t0,
        "total_s": t_exit - t0,
        "interpreter_s": m["start"] - t0,
        "cli_imported_s": m["cli_imported"] - t0,
        "loop_start_s": m.get("loop_start", m["end"]) - t0,
        "ffcx_compiled": m["ffcx_compiled"],
    }
    for phase in ("import", "mpi_petsc", "ffcx", "numba", "setup", "step"):
        row[f"{phase}_s"] = split.get(phase, 0.0)
    row["after_first_step_s"] = row["total_s"] - row["first_step_s"]
    return row


def make_baseline(rev: str, root: Path) -> Path:
    """A git worktree of ``rev`` under ``root`` with its own .venv (its tools/bootstrap.sh)."""
    tree = root / f"baseline-{rev[:12]}"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(tree), rev], check=True,
                   capture_output=True)
    subprocess.run([str(tree / "tools" / "bootstrap.sh")], check=True, capture_output=True)
    return tree


def remove_baseline(tree: Path) -> None:
    subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], capture_output=True)


def measure(trees: dict[str, Path], scenes, repeat: int, cold_repeat: int, modes, root: Path, log) -> dict:
    """{tree: {scene: {mode: {"best": row, "runs": [rows]}}}}, passes interleaved over trees and scenes;
    cold runs in the first ``cold_repeat`` passes only (they are dominated by compilation, tens of s)."""
    res = {name: {s: {m: {"runs": []} for m in modes} for s in scenes} for name in trees}
    work = root / "work"
    work.mkdir(exist_ok=True)
    if "warm" in modes:
        for name, tree in trees.items():
            for s in scenes:  # the unrecorded first run that fills the warm caches
                run_once(tree, s, root / f"warm-{name}", work)
    order = list(trees.items())
    for k in range(repeat):
        for name, tree in order[k % len(order):] + order[:k % len(order)]:
            for s in scenes:
                for mode in modes:
                    if mode == "cold" and k >= cold_repeat:
                        continue
                    caches = root / f"warm-{name}"
                    if mode == "cold":
                        caches = root / "cold"
                        shutil.rmtree(caches, ignore_errors=True)
                    row = run_once(tree, s, caches, work)
                    res[name][s][mode]["runs"].append(row)
                    log(f"{name:>9} {s:<21} {mode}: first step {row['first_step_s']:.2f} s, total "
                        f"{row['total_s']:.2f} s (ffcx {row['ffcx_s']:.2f} s, {row['ffcx_compiled']} "
                        f"compiled; "
                        f"numba {row['numba_s']:.2f} s; import {row['import_s']:.2f} s)")
    for name in trees:
        for s in scenes:
            for mode in modes:
                entry = res[name][s][mode]
                entry["best"] = min(entry["runs"], key=lambda r: r["first_step_s"])
    return res


def table(res: dict, modes) -> str:
    cols = ("first_step_s", "total_s", "interpreter_s", "import_s", "mpi_petsc_s", "ffcx_s", "numba_s",
            "setup_s", "step_s")
    lines = [f"{'tree':>9} {'scene':<21} {'caches':<5} " + " ".join(f"{c[:-2]:>10}" for c in cols)
             + "  ffcx compiled"]
    for name, scenes in res.items():
        for s, by_mode in scenes.items():
            for mode in modes:
                b = by_mode[mode]["best"]
                lines.append(f"{name:>9} {s:<21} {mode:<6}" + " ".join(f"{b[c]:10.3f}" for c in cols)
                             + f"  {b['ffcx_compiled']}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", type=Path, default=RESULTS / "startup.json", help="where the JSON goes")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per scene and cache state (best kept)")
    ap.add_argument("--scenes", default=",".join(SCENES), help="comma-separated built-in scene names")
    ap.add_argument("--baseline", metavar="REV", help="also time commit REV, side by side (git worktree)")
    ap.add_argument("--cold-repeat", type=int, default=1, help="cold runs per scene (default 1)")
    ap.add_argument("--no-cold", action="store_true", help="warm caches only")
    return ap


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """Every file this benchmark writes (temporary folders aside): the JSON only."""
    return {"json": args.json}


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    output_paths(args)
    scenes = [s for s in args.scenes.split(",") if s]
    modes = ("warm",) if args.no_cold else ("cold", "warm")
    log = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    with tempfile.TemporaryDirectory(prefix="fesed-startup-") as tmp:
        root = Path(tmp)
        trees = {"current": REPO}
        try:
            if args.baseline:
                rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", args.baseline], check=True,
                                     capture_output=True, text=True).stdout.strip()
                log(f"baseline {rev}: making a worktree and its .venv")
                trees = {"baseline": make_baseline(rev, root), "current": REPO}
            res = measure(trees, scenes, args.repeat, args.cold_repeat, modes, root, log)
        finally:
            if "baseline" in trees:
                remove_baseline(trees["baseline"])
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True,
                          text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True).stdout.strip())
    out = {
        "benchmark": "startup",
        "what": "wall time from launching `fesed run SCENE --set run.t_end=<one step>` to the end of its "
                "first step, and its split (exclusive seconds); best of repeat; cold = empty Numba and "
                "FFCx caches, warm = the second run of the scene",
        "commit": head + ("-dirty" if dirty else ""),
        "baseline": args.baseline and rev,
        "repeat": args.repeat,
        "cold_repeat": args.cold_repeat,
        "host": {"machine": platform.machine(), "cpus": os.cpu_count(), "load_avg": os.getloadavg()},
        "target_fluid_first_step_s": TARGET_FLUID_S,
        "results": res,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1))
    print(table(res, modes))
    print(f"JSON: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
