#!/usr/bin/env python3
"""Net sediment transport of the small sheet-flow case against the measured value, and what it costs.

Runs ``fesed run SCENE`` (default ``sheetflow-case2-small``: Table 1 case 2, coarse sand d = 0.46 mm, on a
20.8 d x 10 d periodic area, 1DV column) for ``--periods`` wave periods with ``--spin-up`` of them
discarded, as a subprocess (so the wall time is the user's, JIT and bed build included), then reads its
``summary.json`` and writes one JSON record:

- ``net_rate_mm2_s``: the net transport rate, q of eq. 14 averaged over the whole periods after spin-up,
  and ``per_period_mm2_s`` / ``spread_rel`` (period-to-period spread / |mean|);
- ``measured_mm2_s``: Malarkey et al. (2009) as quoted by the seed paper (56 medium, 45 coarse sand), the
  SediFoam value (53 / 44) and ``error_vs_measured`` (target |error| <= 0.15);
- ``wall_s`` (whole run), ``stepping_s`` (the coupling loop) and ``cost_us_per_particle_per_sim_s``:
  stepping wall seconds (the coupling loop, ``timers_s.stepping``) per grain per simulated second, in microseconds; ``phases_s``: the coupling
  phases (locate, average, fluid, evaluate, forces, dem);
- the peak of q(t) and its phase (paper: near t/T = 0.21).

The machine's load during the run is recorded (``load_avg``): on a shared machine the wall time is an upper
bound. Typical use::

    .venv/bin/python benchmarks/sheetflow_small.py --periods 3 --json benchmarks/results/sheetflow_small.json
    .venv/bin/python benchmarks/sheetflow_small.py --periods 0.3 --spin-up 0      # a cost estimate only
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MEASURED = {0.27e-3: (56.0, 53.0), 0.46e-3: (45.0, 44.0)}  # d -> (Malarkey et al. 2009, SediFoam) [mm^2/s]


def run_scene(scene: str, out: Path, periods: float, spin_up: int, period: float, extra: list[str]) -> float:
    cmd = [str(Path(sys.executable).parent / "fesed"), "run", scene, "--out", str(out), "--overwrite",
           "--set", f"run.t_end={periods * period}", "--set", f"sheetflow.spin_up_periods={spin_up}",
           "--set", "run.progress=false"]
    for s in extra:
        cmd += ["--set", s]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return time.perf_counter() - t0


def record(summary: dict, wall: float, args) -> dict:
    scene = summary["scene"]
    d = float(scene["particles"]["bed"]["diameter"])
    period = float(scene["fluid"]["forcing"]["period"])
    t_end = float(scene["run"]["t_end"])
    tr = summary.get("transport") or {}
    n = int(summary.get("n_particles", 0))
    timers = summary.get("timers_s", {})
    stepping = float(timers.get("stepping", 0.0))
    net = tr.get("net_rate")
    measured, sedifoam = MEASURED.get(min(MEASURED, key=lambda k: abs(k - d)))
    per_period = [1e6 * float(v["rate"] if isinstance(v, dict) else v) for v in tr.get("per_period") or []]
    net_mm = None if net is None else 1e6 * float(net)
    return {
        "benchmark": "sheetflow_small",
        "scene": scene["name"],
        "diameter_m": d,
        "particles": n,
        "periods": t_end / period,
        "spin_up_periods": args.spin_up,
        "net_rate_mm2_s": net_mm,
        "per_period_mm2_s": per_period,
        "spread_rel": tr.get("spread_rel"),
        "measured_mm2_s": measured,
        "sedifoam_mm2_s": sedifoam,
        "error_vs_measured": None if net_mm is None else net_mm / measured - 1.0,
        "within_15_percent": None if net_mm is None else abs(net_mm / measured - 1.0) <= 0.15,
        "q_peak_mm2_s": None if tr.get("peak_q") is None else 1e6 * tr["peak_q"],
        "q_peak_phase": tr.get("peak_phase"),
        "q_trough_mm2_s": None if tr.get("trough_q") is None else 1e6 * tr["trough_q"],
        "q_trough_phase": tr.get("trough_phase"),
        "sheetflow_time_s": float(timers.get("sheetflow", 0.0)),
        "wall_s": wall,
        "stepping_s": stepping,
        "phases_s": {p: timers.get(f"coupling.{p}") for p in ("locate", "average", "fluid", "evaluate", "forces", "dem")},
        "cost_us_per_particle_per_sim_s": None if not n else 1e6 * stepping / (n * t_end),
        "extrapolated_3_periods_s": (wall - stepping) + stepping * 3.0 * period / t_end,  # start-up once
        "status": summary.get("status"),
        "load_avg": os.getloadavg(),
        "machine": f"{platform.node()} {os.cpu_count()} cpus",
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="sheetflow-case2-small")
    ap.add_argument("--periods", type=float, default=3.0, help="wave periods to simulate")
    ap.add_argument("--spin-up", type=int, default=1, help="periods left out of the net rate")
    ap.add_argument("--period", type=float, default=5.0, help="the scene's wave period T [s]")
    ap.add_argument("--out", type=Path, default=None, help="run folder (default: a temporary one)")
    ap.add_argument("--set", action="append", default=[], help="extra scene overrides key=value")
    ap.add_argument("--json", type=Path, default=None, help="write the record here too")
    ap.add_argument("--from-run", type=Path, default=None,
                    help="analyse this finished run folder instead of running (wall_s: its summary's wall time)")
    args = ap.parse_args()
    if args.from_run:
        out = args.from_run
        summary = json.loads((out / "summary.json").read_text())
        wall = float(summary["wall_time_s"])
        args.spin_up = int(summary["transport"].get("spin_up_periods", args.spin_up))
    else:
        out = args.out or Path(tempfile.mkdtemp(prefix="fesed-sheetflow-"))
        wall = run_scene(args.scene, out, args.periods, args.spin_up, args.period, args.set)
        summary = json.loads((out / "summary.json").read_text())
    rec = record(summary, wall, args)
    rec["run_dir"] = str(out)
    text = json.dumps(rec, indent=1)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
