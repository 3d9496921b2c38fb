#!/usr/bin/env python3
"""Benchmark: why the P2-P1 IPCS channel LES relaminarised -- one suspect per row, numerics apart from model.

Each row is one run of benchmarks/fluid_channel_les.py (no OpenFOAM twin) on the Re_tau = 180 half
channel (pi x 1 x pi/2 delta), changing one thing against its reference row, for ``--t-end`` delta / u_tau
(default 20). The two schemes are compared at the same node spacing: P1-P1 fractional step on
16 x 12 x 12 hexahedra and P2-P1 IPCS on 8 x 6 x 6 hexahedra have the same 17 x 13 x 13 velocity nodes.

Suspects (the issue's list):
- no SGS at all (an under-resolved DNS);
- the time step: the IPCS runs used dt = 0.01 delta / u_tau (cell Courant number about 1), OpenFOAM's
  tutorial runs near 0.3;
- the filter width on P2: Delta = cube root of the cell volume is twice the node spacing (delta_coeff 0.5
  makes it the node spacing);
- the start: perturbation amplitude and streaks;
- the convection form (skew-symmetric against conservative, IPCS);
- the splitting error of IPCS at large dt (the same as the time-step row for IPCS: its splitting error
  falls with dt);
- the SGS viscosity at the wall (kEqn's nu_sgs = Ck Delta sqrt(k) does not vanish there): the van Driest
  filter width.

Per row: resolved k (max over layers of the plane variance, u_tau^2) and <v'v'>, <w'w'> maxima averaged
over the last 2 delta / u_tau, the bulk velocity at the end, wall time, failure if any, and the verdict:
"turbulent" when fluid_channel_les.turbulent_mask holds at every sample of the last 2 delta / u_tau
(k_res > 1, <v'v'> and <w'w'> > 0.1), "relaminarised" when it holds at none, "intermittent" otherwise,
"failed" on a solver failure, "cut short" when the wall budget ended it before t_end.

Rows are run ``--jobs`` at a time (one thread each), each into its own JSON under ``--workdir``; a row whose
JSON or log is there is not run again (done, or running in another instance: two instances with the rows in
opposite orders share the work); ``--collect`` only collects.

    .venv/bin/python benchmarks/fluid_les_relaminarisation.py [--rows fs-keqn,fs-nosgs] [--jobs 2]
        [--t-end 20] [--max-wall-row 1800] [--collect]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
LES = REPO / "benchmarks" / "fluid_channel_les.py"

FS_GRID = ["--cell", "hexahedron", "--nx", "16", "--ny", "12", "--nz", "12", "--scheme", "fractional-step"]
IPCS_GRID = ["--cell", "hexahedron", "--nx", "8", "--ny", "6", "--nz", "6", "--scheme", "ipcs",
             "--convection-form", "conservative"]

# name -> (reference row or None, what changed, arguments of fluid_channel_les.py)
ROWS: dict[str, tuple[str | None, str, list[str]]] = {
    "fs-keqn": (None, "P1-P1 fractional step, kEqn, Courant 0.3 (the new scheme)",
                FS_GRID + ["--sgs", "keqn", "--cfl", "0.3"]),
    "fs-nosgs": ("fs-keqn", "no SGS model", FS_GRID + ["--sgs", "none", "--cfl", "0.3"]),
    "fs-weak-start": ("fs-keqn", "start: perturbation 0.3 (not 1), no streaks",
                      FS_GRID + ["--sgs", "keqn", "--cfl", "0.3", "--perturbation", "0.3", "--streaks", "0"]),
    "fs-cfl0.6": ("fs-keqn", "time step doubled (Courant 0.6)", FS_GRID + ["--sgs", "keqn", "--cfl", "0.6"]),
    "fs-keqn-kimplicit": ("fs-keqn", "kEqn dissipation implicit (not Crank-Nicolson)",
                          FS_GRID + ["--sgs", "keqn", "--cfl", "0.3", "--k-dissipation", "implicit"]),
    "fs-kimplicit-cfl0.6": ("fs-keqn-kimplicit", "time step doubled (Courant 0.6)",
                            FS_GRID + ["--sgs", "keqn", "--cfl", "0.6", "--k-dissipation", "implicit"]),
    "fs-keqn-seed2": ("fs-keqn", "another random start (seed 2)",
                      FS_GRID + ["--sgs", "keqn", "--cfl", "0.3", "--seed", "2"]),
    "fs-keqn-kimplicit-seed2": ("fs-keqn-kimplicit", "another random start (seed 2)",
                                FS_GRID + ["--sgs", "keqn", "--cfl", "0.3", "--k-dissipation", "implicit",
                                           "--seed", "2"]),
    "fs-keqn-vandriest": ("fs-keqn-kimplicit", "van Driest filter width near the bed (nu_sgs -> 0 at the wall)",
                          FS_GRID + ["--sgs", "keqn", "--cfl", "0.3", "--k-dissipation", "implicit",
                                     "--wall-damping", "van-driest"]),
    "fs-keqn-vandriest-cn": ("fs-keqn", "van Driest filter width with the Crank-Nicolson dissipation",
                             FS_GRID + ["--sgs", "keqn", "--cfl", "0.3", "--wall-damping", "van-driest"]),
    "ipcs-keqn-dt0.01": (None, "P2-P1 IPCS / BDF2, kEqn, dt = 0.01 (the relaminarised runs' setting)",
                         IPCS_GRID + ["--sgs", "keqn", "--dt", "0.01"]),
    "ipcs-keqn-cfl0.3": ("ipcs-keqn-dt0.01", "time step at Courant 0.3 (less BDF2 damping and splitting error)",
                         IPCS_GRID + ["--sgs", "keqn", "--cfl", "0.3"]),
    "ipcs-nosgs-dt0.01": ("ipcs-keqn-dt0.01", "no SGS model", IPCS_GRID + ["--sgs", "none", "--dt", "0.01"]),
    "ipcs-keqn-delta0.5": ("ipcs-keqn-dt0.01", "filter width = node spacing (delta_coeff 0.5)",
                           IPCS_GRID + ["--sgs", "keqn", "--dt", "0.01", "--delta-coeff", "0.5"]),
    "ipcs-keqn-skew": ("ipcs-keqn-dt0.01", "skew-symmetric convection (not conservative)",
                       [a if a != "conservative" else "skew" for a in IPCS_GRID]
                       + ["--sgs", "keqn", "--dt", "0.01"]),
}


def verdict(res: dict, t_end: float, window: float = 2.0) -> dict:
    """The row's figures over its last ``window`` delta / u_tau (module docstring)."""
    run = res.get("run", {})
    ts = res.get("timeseries", {})
    out = {"t_reached": run.get("t_reached"), "failure": run.get("failure"),
           "stop_reason": run.get("stop_reason"), "wall_s": res.get("wall_s_total"),
           "dt": run.get("dt"), "n_dofs": run.get("n_dofs"), "step_s_median": run.get("step_s_median")}
    if not ts.get("t"):
        return {**out, "verdict": "failed" if run.get("failure") else "no samples"}
    t = np.asarray(ts["t"])
    sel = t >= t[-1] - window - 1e-9
    turb = (np.asarray(ts["k_res_max"]) > 1.0) & (np.asarray(ts["vv_max"]) > 0.1) & \
           (np.asarray(ts["ww_max"]) > 0.1)
    for key in ("k_res_max", "vv_max", "ww_max", "u_bulk"):
        out[key + "_end"] = float(np.mean(np.asarray(ts[key])[sel]))
    frac = float(turb[sel].mean())
    if run.get("failure"):
        v = "failed"
    elif frac == 1.0:
        v = "turbulent"
    elif frac == 0.0:
        v = "relaminarised"
    else:
        v = "intermittent"
    if v != "failed" and run.get("stop_reason") != "t_end reached":
        v += " (cut short)"
    out.update(verdict=v, turbulent_fraction_end=frac, window=[float(t[sel][0]), float(t[-1])])
    return out


def run_row(name: str, args) -> Path:
    path = Path(args.workdir) / f"{name}.json"
    log = path.with_suffix(".log")
    if path.exists() or log.exists():  # done, or running in another instance of this script
        return path
    cmd = [sys.executable, str(LES), "--no-openfoam", *ROWS[name][2],
           "--t-transient", str(args.t_end - 2.0), "--t-average", "2", "--max-wall", str(args.max_wall_row),
           "--json", str(path), "--png", str(path.with_suffix(".png")),
           "--samples", str(path.with_suffix(".npz")), "--print-every", "50",
           "--save-nodal", str(path.with_suffix(".nodal.npz"))]
    with open(log, "w") as fh:
        subprocess.run(["nice", "-n", str(args.nice), *cmd], stdout=fh, stderr=subprocess.STDOUT, check=False)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default=",".join(ROWS), help=f"comma-separated, of {', '.join(ROWS)}")
    ap.add_argument("--t-end", type=float, default=20.0, help="[delta / u_tau] per row")
    ap.add_argument("--max-wall-row", type=float, default=2400.0, help="wall seconds per row's time loop")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--nice", type=int, default=5)
    ap.add_argument("--workdir", default="/work/runs/les_relaminarisation")
    ap.add_argument("--collect", action="store_true", help="only collect the rows' JSON already there")
    ap.add_argument("--json", default=str(RESULTS / "fluid_les_relaminarisation.json"))
    args = ap.parse_args(argv)
    names = [r for r in args.rows.split(",") if r]
    bad = [r for r in names if r not in ROWS]
    if bad:
        ap.error(f"--rows: unknown {bad}; allowed: {list(ROWS)}")
    Path(args.workdir).mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if not args.collect:
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            list(pool.map(lambda n: run_row(n, args), names))
    rows = []
    for name in names:
        path = Path(args.workdir) / f"{name}.json"
        ref, what, cli = ROWS[name]
        row = {"row": name, "reference": ref, "changed": what, "arguments": cli}
        if path.exists():
            row.update(verdict(json.loads(path.read_text()), args.t_end))
        else:
            row["verdict"] = "not run"
        rows.append(row)
    out = {"benchmark": "fluid_les_relaminarisation", "machine": platform.machine(),
           "python": platform.python_version(), "argv": sys.argv[1:], "t_end": args.t_end,
           "wall_s": time.perf_counter() - t0, "rows": rows,
           "note": "one run per row (seed 1); each row changes one thing against its reference row"}
    Path(args.json).write_text(json.dumps(out, indent=1))
    print("| row | changed | resolved k (end) | <v'v'> | <w'w'> | U_b | verdict |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        f = (lambda k: f"{r[k]:.2f}" if isinstance(r.get(k), float) else "-")
        print(f"| {r['row']} | {r['changed']} | {f('k_res_max_end')} | {f('vv_max_end')} | {f('ww_max_end')} "
              f"| {f('u_bulk_end')} | {r['verdict']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
