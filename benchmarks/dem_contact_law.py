#!/usr/bin/env python3
"""Time per DEM step of each contact law on the settled bed of bed.in, and of the linear law of another
git revision side by side (issue 19 item 2: the linear law must not get slower).

The bed is benchmarks/dem_bed.py's (10 x 31 x 10 = 3,100 grains by default, one thread): it settles for
--settle steps (not timed), then --blocks blocks of --steps steps are timed (time.perf_counter and
time.process_time around DEM.run). Hertz-Mindlin uses the parameters of tests/dem/lammps_hertz_bed.py
(E = 5 MPa, nu = 0.3, e = 0.01 at 0.2 m/s). Each run is a fresh process (two versions of fesed.dem cannot
share one); --repeat N runs every engine N times in turn (baseline, this tree's linear, Hertz; the order
reversed every other time) and reports per run the median over its blocks and per engine the median over
the runs, in us per step.

    .venv/bin/python benchmarks/dem_contact_law.py --baseline e8eef4e --repeat 3 --json out.json
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def one_run(engine: str, law: str, nx: int, ny: int, nz: int, settle: int, steps: int, blocks: int) -> dict:
    """In this process: the bed with `law`, fesed.dem from folder `engine` ("this": this tree's)."""
    import numpy as np

    sys.path.insert(0, str(REPO / "benchmarks"))
    import dem_bed as bench

    if engine != "this":
        bench.use_engine_from(Path(engine))
    bench.warm_up(1)
    if law == "linear":
        dem = bench.make_bed(nx, ny, nz, 1)
    else:
        sys.path.insert(0, str(REPO / "tests" / "dem"))
        import lammps_hertz_bed as hertz_bed
        from fesed.dem import DEM, PlaneWall, lattice_positions

        x = lattice_positions(counts=(nx, ny + 1, nz), spacing=bench.SPACING,
                              origin=(0.0, bench.SPACING, 0.0), jitter=bench.JITTER, seed=bench.SEED)
        dem = DEM(x, radius=np.full(len(x), bench.D / 2), density=np.full(len(x), bench.RHO_S),
                  lo=(0.0, 0.0, 0.0), hi=(nx * bench.SPACING, 3 * ny * bench.SPACING, nz * bench.SPACING),
                  periodic=(True, False, True), contact=hertz_bed.contact(), dt=bench.DT, skin=bench.SKIN,
                  walls=[PlaneWall((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))],
                  gravity=(0.0, -9.81 * (1.0 - bench.RHO_F / bench.RHO_S), 0.0))
    dem.run(settle)
    wall, cpu = [], []
    for _ in range(blocks):
        t0, c0 = time.perf_counter(), time.process_time()
        dem.run(steps)
        wall.append(1e6 * (time.perf_counter() - t0) / steps)
        cpu.append(1e6 * (time.process_time() - c0) / steps)
    return {"engine": engine, "law": law, "particles": dem.n,
            "pair_contacts": int(dem.contact_counts().sum() // 2), "wall_us_per_step": wall,
            "cpu_us_per_step": cpu, "median_wall_us_per_step": statistics.median(wall)}


def label(engine: str, law: str, baseline: str | None) -> str:
    return f"{law} ({'this tree' if engine == 'this' else 'baseline ' + str(baseline)})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=10)
    ap.add_argument("--ny", type=int, default=30)
    ap.add_argument("--nz", type=int, default=10)
    ap.add_argument("--settle", type=int, default=30000)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--blocks", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", help="git revision whose dem/ (linear law) runs alongside")
    ap.add_argument("--json", help="write the result here too")
    ap.add_argument("--one", nargs=2, metavar=("ENGINE", "LAW"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    size = (a.nx, a.ny, a.nz, a.settle, a.steps, a.blocks)
    if a.one:
        print(json.dumps(one_run(a.one[0], a.one[1], *size)))
        return 0
    engines = [("this", "linear"), ("this", "hertz-mindlin")]
    if a.baseline:
        sys.path.insert(0, str(REPO / "benchmarks"))
        import dem_bed as bench

        engines.insert(0, (str(bench.export_baseline(a.baseline)), "linear"))
    runs = []
    for r in range(a.repeat):
        # the order reversed every other repetition (ABBA), so that a drift in the machine's load falls on
        # every engine alike
        for engine, law in (engines if r % 2 == 0 else engines[::-1]):
            cmd = [sys.executable, __file__, "--one", engine, law, "--nx", str(a.nx), "--ny", str(a.ny),
                   "--nz", str(a.nz), "--settle", str(a.settle), "--steps", str(a.steps), "--blocks",
                   str(a.blocks)]
            out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
            res = json.loads([ln for ln in out.splitlines() if ln.startswith("{")][-1])
            res["repetition"] = r
            runs.append(res)
            print(f"dem_contact_law: run {r}: {label(engine, law, a.baseline)} "
                  f"{res['median_wall_us_per_step']:.1f} us/step", file=sys.stderr, flush=True)
    summary = {}
    for engine, law in engines:
        key = label(engine, law, a.baseline)
        meds = [x["median_wall_us_per_step"] for x in runs if x["engine"] == engine and x["law"] == law]
        summary[key] = {"median_us_per_step": statistics.median(meds), "run_medians": meds}
    bed = {"nx": a.nx, "ny": a.ny, "nz": a.nz, "settle": a.settle, "steps": a.steps, "blocks": a.blocks,
           "threads": 1}
    result = {"benchmark": "dem_contact_law", "bed": bed, "summary": summary, "runs": runs}
    line = json.dumps(result)
    print(line)
    if a.json:
        Path(a.json).write_text(line + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
