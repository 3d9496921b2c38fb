#!/usr/bin/env python3
"""Accuracy and cost of fesed's 1DV column (fesed.column): channel at Re_tau = 180 and the Stokes layer.

Part "channel": the half channel of Moser, Kim & Mansour (1999) at Re_tau = 178 in wall units (H = 1,
u_tau = 1, nu = 1/178.12, (1/rho) dp/dx = -1), free slip at the centreline, run to a steady state with BDF2
(dt = 0.5 H/u_tau) from Reichardt's wall law, with k-omega (Wilcox 2006), Spalart-Allmaras (SA-noft2) and
the van Driest mixing length (cap 0.09 H). Reported: wall time of the run (JIT compilation is done by a
warm-up and not timed), steps,
Newton iterations, and the U+ error against ../shared/data/mkm_channel_retau180 (max relative error for
y+ > 30 and y+ > 50, and at the centreline).

Part "stokes": the laminar Stokes layer of the paper's wave (Table 1: u1 = 1.06 m/s, u2 = 0.22 m/s,
T = 5 s, H = 75 mm, nu = 1e-6 m^2/s) over a ladder of resolutions (n_cells, T/dt) = (25, 50) ... (400, 800)
started from the exact periodic state: max error over one period (20 sampled times, 8 points per cell)
relative to max |u_inf|, against the wall time of that period.

Part "wave": k-omega and Spalart-Allmaras over the same wave on a smooth bed resolved to the wall (120 cells,
grading 3.5):
wall time per period, Newton iterations per step, peak friction velocity, and the period-mean velocity at
the top for the first periods (the turbulent, asymmetric wave drives a mean current; the laminar start
itself adds none).

Prints one JSON line (and writes it to --json PATH).

    .venv/bin/python benchmarks/column_channel.py [--json PATH] [--quick]
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import time
from pathlib import Path

import numpy as np

from fesed.column import ColumnConfig, ColumnSolver, free_stream, read_mkm_channel, stokes_layer, stretch

REPO = Path(__file__).resolve().parents[1]
RE_TAU = 178.12
MKM = REPO.parent / "shared" / "data" / "mkm_channel_retau180" / "DNS_channel_Retau_180.d"


def channel_config(**kw) -> ColumnConfig:
    cfg = dict(H=1.0, nu=1.0 / RE_TAU, rho=1.0, period=None, dpdx=-1.0, dt=0.5, closure="k-omega",
               n_cells=64, grading=2.5, start="wall-law")
    cfg.update(kw)
    return ColumnConfig(**cfg)


def channel(closure: str, mkm, **kw) -> dict:
    ColumnSolver(channel_config(closure=closure, **kw)).step()  # warm-up: JIT of this closure's forms
    t0 = time.perf_counter()
    solver = ColumnSolver(channel_config(closure=closure, **kw))
    setup = time.perf_counter() - t0
    t0 = time.perf_counter()
    steps = solver.run_to_steady(tol=1e-9, max_steps=4000)
    run = time.perf_counter() - t0
    res = {"closure": closure, "n_cells": solver.config.n_cells, "setup_s": setup, "run_s": run,
           "steps": steps, "newton_iterations": solver.newton_iterations,
           "tau_w_over_u_tau2": solver.config.nu * solver.wall_shear_rate(), **kw}
    if mkm is not None:
        u = solver.sample(mkm["y_plus"] / RE_TAU)
        rel = np.abs(u - mkm["U_plus"]) / np.maximum(mkm["U_plus"], 1e-12)
        for lo in (30.0, 50.0):
            sel = mkm["y_plus"] > lo
            res[f"u_plus_max_rel_err_y+>{lo:g}"] = float(rel[sel].max())
        res["u_plus_rel_err_centreline"] = float(rel[-1])
    return res


def stokes_error(n_cells: int, steps_per_period: int) -> dict:
    cfg = ColumnConfig(closure="laminar", n_cells=n_cells, dt=5.0 / steps_per_period)
    solver = ColumnSolver(cfg)
    y = cfg.H * stretch(np.linspace(0.0, 1.0, 8 * n_cells + 1), cfg.grading)
    amp = float(np.max(np.abs(free_stream(np.linspace(0, cfg.period, 4001), cfg.u1, cfg.u2, cfg.period))))
    kw = dict(nu=cfg.nu, H=cfg.H, u1=cfg.u1, u2=cfg.u2, period=cfg.period)
    every = max(1, steps_per_period // 20)
    err, run = 0.0, 0.0
    for i in range(1, steps_per_period + 1):
        t0 = time.perf_counter()
        solver.step()
        run += time.perf_counter() - t0
        if i % every == 0:
            err = max(err, float(np.max(np.abs(solver.sample(y) - stokes_layer(y, solver.t, **kw)))))
    return {"n_cells": n_cells, "steps_per_period": steps_per_period, "max_err_over_amplitude": err / amp,
            "run_s_per_period": run}


def wave(periods: int, closure: str = "k-omega") -> dict:
    cfg = ColumnConfig(closure=closure, n_cells=120, grading=3.5)
    solver = ColumnSolver(cfg)
    tops, taus = [], []

    def record(s):
        tops.append(s.u_top())
        taus.append(s.config.nu * s.wall_shear_rate())

    t0 = time.perf_counter()
    solver.advance(solver.t + periods * cfg.period, callback=record)
    run = time.perf_counter() - t0
    n = round(cfg.period / solver.dt)
    means = [float(np.mean(tops[i * n:(i + 1) * n])) / cfg.u1 for i in range(periods)]
    u_tau_max = math.sqrt(max(abs(t) for t in taus))
    return {"n_cells": cfg.n_cells, "grading": cfg.grading, "steps_per_period": n,
            "run_s_per_period": run / periods,
            "newton_per_step": solver.newton_iterations / solver.step_count,
            "newton_retries": solver.newton_retries, "u_tau_max": u_tau_max,
            "bed_cell_y_plus_at_peak": solver.h_bed * u_tau_max / cfg.nu,
            "mean_top_velocity_over_u1_per_period": means}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", type=Path, help="also write the JSON result here")
    ap.add_argument("--quick", action="store_true", help="shorter ladder and one wave period")
    a = ap.parse_args()
    logging.disable(logging.INFO)  # FFCx's compiler chatter on a first (uncached) JIT
    mkm = read_mkm_channel(MKM) if MKM.is_file() else None
    ladder = [(25, 50), (50, 100), (100, 200)] + ([] if a.quick else [(200, 400), (400, 800)])
    stokes_error(8, 4)  # warm-up (JIT)
    res = {
        "benchmark": "column_channel",
        "mkm_data": str(MKM) if mkm is not None else None,
        "channel": [channel("k-omega", mkm), channel("k-omega", mkm, n_cells=128),
                    channel("spalart-allmaras", mkm), channel("spalart-allmaras", mkm, n_cells=128),
                    channel("mixing-length", mkm, lm_max=0.09)],
        "stokes": [stokes_error(n, s) for n, s in ladder],
        "wave_k_omega": wave(1 if a.quick else 4),
        "wave_spalart_allmaras": wave(1 if a.quick else 4, "spalart-allmaras"),
    }
    st = res["stokes"]
    err = [row["max_err_over_amplitude"] for row in st]
    res["stokes_observed_orders"] = [math.log(err[i] / err[i + 1], 2.0) for i in range(len(err) - 1)]
    line = json.dumps(res, allow_nan=True)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(line + "\n")
    print(line)


if __name__ == "__main__":
    main()
