#!/usr/bin/env python3
"""Accuracy and cost of the coupling's sub-cycling: one sand grain settling in still water (1DV column).

The grain (d = 0.27 mm, rho_s = 2650 kg/m^3, water) is released from rest (``fesed.coupling.build.
settling_grain``) and followed for t_end = 0.1 s (9 Stokes response times) with the DEM time step fixed at
2e-6 s and n DEM sub-steps per fluid step, so dt_f = n 2e-6 s (SediFoam's bedload case: n = 100). For each n
and drag law (Syamlal-O'Brien; Stokes, whose approach is analytic) it reports:

- ``terminal_error``: w(t_end) / w_t - 1, w_t = ``fesed.closures.settling_velocity`` of the same law
  (``ref_terminal_error``: the same for the exact ODE solution, i.e. how far from terminal t_end is;
  ``end_error_vs_ref``: w(t_end) / w_ref(t_end) - 1);
- ``approach_error``: max over the coupling steps of |w - w_ref| / w_t, w_ref the solution of
  m dw/dt = (rho_s - rho_f) V g - K(w) w (scipy ``solve_ivp``, rtol 1e-11; for Stokes exactly
  w_t (1 - exp(-t/tau))). The coupling holds the drag for a fluid step (explicit in dt_f), so this
  grows like dt_f / (2 tau);
- wall time of the run (JIT excluded by a warm-up run), per phase, coupling steps and DEM steps per second.

Prints one JSON line (and writes it to --json PATH).

    .venv/bin/python benchmarks/coupled_settling.py [--json PATH] [--substeps 5,10,...] [--t-end 0.1]
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import platform
import time

import numba
import numpy as np
from scipy.integrate import solve_ivp

from fesed.closures import drag_law, settling_velocity
from fesed.coupling.build import settling_grain

D, RHO_S, RHO_F, MU, G = 0.27e-3, 2650.0, 1000.0, 1.0e-3, 9.81
DEM_DT = 2e-6


def reference(law: str, t: np.ndarray) -> np.ndarray:
    """w(t) [m/s] of the grain's ODE with the drag law, from rest."""
    m = RHO_S * math.pi / 6 * D**3
    weight = (RHO_S - RHO_F) * math.pi / 6 * D**3 * G
    if law == "stokes":
        k = 3 * math.pi * MU * D
        return weight / k * (1 - np.exp(-t * k / m))
    fn = drag_law(law)
    def rhs(_, w):
        return [(weight - fn(D, abs(w[0]), 1.0, RHO_F, MU) * w[0]) / m]

    sol = solve_ivp(rhs, (0.0, t[-1]), [0.0], t_eval=t, rtol=1e-11, atol=1e-14, method="LSODA")
    return sol.y[0]


def run(law: str, n: int, t_end: float) -> dict:
    sim = settling_grain(D, RHO_S, drag=law, fluid_dt=n * DEM_DT, dem_dt=DEM_DT)
    w = []
    t0 = time.perf_counter()
    steps = sim.run(until=t_end, callback=lambda s: w.append(-s.dem.v[0, 1]))
    wall = time.perf_counter() - t0
    w = np.array(w)
    t = sim.fluid.dt * np.arange(1, len(w) + 1)
    w_t = settling_velocity(law, D, RHO_S, rho_f=RHO_F, mu_f=MU)
    ref = reference(law, t)
    return {"drag": law, "substeps": n, "fluid_dt_s": sim.fluid.dt, "coupling_steps": steps,
            "terminal_velocity_m_s": float(w[-1]), "settling_velocity_m_s": w_t,
            "terminal_error": float(w[-1] / w_t - 1.0), "ref_terminal_error": float(ref[-1] / w_t - 1.0),
            "end_error_vs_ref": float(w[-1] / ref[-1] - 1.0),
            "approach_error": float(np.max(np.abs(w - ref)) / w_t), "wall_s": wall,
            "coupling_steps_per_s": steps / wall, "dem_steps_per_s": sim.dem.nsteps / wall,
            "phases_s": {k: round(v, 4) for k, v in sim.timings.items()}}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", help="also write the JSON result here")
    ap.add_argument("--substeps", default="5,10,20,50,100,200,500,1000",
                    help="DEM sub-steps per fluid step, comma separated")
    ap.add_argument("--t-end", type=float, default=0.1, help="settling time [s]")
    ap.add_argument("--laws", default="syamlal-obrien,stokes")
    args = ap.parse_args(argv)
    logging.getLogger().setLevel(logging.WARNING)
    counts = [int(s) for s in args.substeps.split(",")]
    laws = args.laws.split(",")
    for law in laws:                                   # warm-up: JIT of every kernel and form
        settling_grain(D, RHO_S, drag=law).run(steps=3)
    rows = [run(law, n, args.t_end) for law in laws for n in counts]
    out = {"benchmark": "coupled_settling", "d_m": D, "rho_s": RHO_S, "t_end_s": args.t_end,
           "dem_dt_s": DEM_DT, "machine": platform.machine(), "numba_threads": 1,
           "cpu_count": numba.config.NUMBA_NUM_THREADS, "runs": rows}
    line = json.dumps(out)
    print(line)
    if args.json:
        with open(args.json, "w") as f:
            f.write(line + "\n")
    return out


if __name__ == "__main__":
    main()
