#!/usr/bin/env python3
"""Stability of the oscillatory VANS channel over the vertical grading ratio and the time step.

Case: the 2D channel of Case 1 (Table 1): Lx = 37.4 mm, H = 75 mm, no-slip bed, free-slip top, periodic in
x; water (nu = 1e-6 m^2/s); the sheet-flow wave of eq. 12 (u1 = 1.06 m/s, u2 = 0.22 m/s, T = 5 s) driving
by the body force of eq. 13; Q2-Q1 quadrilaterals, nx x ny cells (default 8 x 32), IPCS (rotational,
BDF2) and skew-symmetric convection (the solver's defaults), convection linearised by Newton (default) or
Picard ("implicit"). Start: the laminar periodic
Stokes-layer state at t0 = 0.2 T (near the crest, u_inf = 1.19 m/s) and t0 - dt, plus a divergence-free
vortex row of amplitude 0.05 u1 (stream function psi = 0.05 u1 H sin(2 pi x / Lx) g(y / H),
g(s) = 27/4 s^2 (1 - s): zero velocity on the bed, u_y = 0 on the top) so that the convection term has work
to do (the unperturbed flow is x-homogeneous and its convection vanishes identically).

Swept: start (with the vortices, and without: the exact x-homogeneous laminar state) x convection
linearisation (newton, implicit) x grading = top / bed layer height ratio (1, 10, 100,
1000; ``ChannelConfig`` allows up to 1000) x time step, given by the streamwise cell Courant number of the
free stream, CFL_x = u_amp dt / dx (0.5, 1, 2, 5, 10; u_amp = max |u_inf|). Each run: min(one period,
``--steps``) steps, every step checked by
``fesed.runs.stability.StabilityMonitor`` (NaN/Inf, fluid speed above 10 u_amp, step-to-step oscillation) and
by the solver itself (``FluidSolveError``: KSP divergence, PETSc error or NaN after a sub-solve, naming the
sub-solve, step and time; the momentum GMRES is capped at 1000 iterations instead of PETSc's 10000, so that
a diverging solve costs seconds, not minutes: converging ones take 10-20). Reported per run: status
(stable / caught / error), the failure message, steps,
the solver's own cell Courant number (all components, so grading shows up through u_y / dy near the bed)
at the start and its maximum, the shear Courant number dt |du/dy| of the start at the wall and across the
bed cell, bed-cell aspect ratio dx / dy_bed, mean KSP iterations per step of the momentum and pressure
solves, wall seconds.

Two forced failures check the stop: the momentum KSP capped at one iteration (a real DIVERGED_ITS), and a
NaN body force from the third step on. Both must stop with a FluidSolveError whose message names the
step, the time and the sub-solve; the script exits 1 otherwise (or on any "error" row).

    .venv/bin/python benchmarks/fluid_grading_stability.py [--quick] [--json PATH] [--png PATH]

Writes benchmarks/results/fluid_grading_stability.json and .png (several minutes on the 2 shared cores;
--quick: newton only, 3 gradings x 2 time steps, 30 steps, about a minute).
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import itertools  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
GRADINGS = (1.0, 10.0, 100.0, 1000.0)
CFLS = (0.5, 1.0, 2.0, 5.0, 10.0)
CONVECTION = ("newton", "implicit")
MOMENTUM_MAX_IT = 1000  # a converging momentum solve takes ~10-20 GMRES iterations here


def channel(grading: float, cfl: float, nx: int, ny: int, petsc_options=None, nan_from_step=None,
            convection: str = "newton", perturbation: float = 0.05):
    """The perturbed oscillatory channel at the dt of ``cfl``; returns (channel, dt, u_amp)."""
    from fesed.fluid import ChannelConfig, FluidConfig, OscillatoryForcing, SchemeConfig
    from fesed.fluid.channel import VANSChannel, stokes_start

    forcing = OscillatoryForcing()  # Table 1, Case 1: u1 = 1.06 m/s, u2 = 0.22 m/s, T = 5 s
    u_amp = forcing.amplitude
    length = 0.0374
    dt = cfl * (length / nx) / u_amp
    t0 = 0.2 * forcing.period
    if nan_from_step is not None:
        t_bad = t0 + (nan_from_step - 0.5) * dt

        def force(t, f=forcing):
            return math.nan if t > t_bad else f.f_x(t)
    else:
        force = forcing
    opts = {"momentum": {"ksp_max_it": MOMENTUM_MAX_IT}}
    for key, val in (petsc_options or {}).items():
        opts[key] = {**opts.get(key, {}), **val}
    fluid = FluidConfig(nu=1e-6, dt=dt, scheme=SchemeConfig(convection=convection, petsc_options=opts))
    cfg = ChannelConfig(length=length, height=0.075, depth=None, nx=nx, ny=ny, grading=grading,
                        cell="quadrilateral", fluid=fluid, forcing=force, start="rest", t0=t0)
    ch = VANSChannel(cfg)
    lam = ChannelConfig(length=length, height=0.075, depth=None, nx=nx, ny=ny, grading=grading,
                        cell="quadrilateral", fluid=fluid, forcing=forcing, start="stokes", t0=t0)
    H, amp = cfg.height, perturbation * forcing.u1
    k = 2 * math.pi / length

    def perturbed(t):
        base = stokes_start(lam, t)

        def u0(x):
            out = base(x)
            y = x[1] / H
            # psi = amp H sin(k x) g(y / H), g(s) = 27/4 s^2 (1 - s): u = dpsi/dy, v = -dpsi/dx
            g_prime = (2 * y - 3 * y**2) * 27 / 4
            g = y**2 * (1 - y) * 27 / 4
            out[0] += amp * np.sin(k * x[0]) * g_prime
            out[1] += -amp * H * k * np.cos(k * x[0]) * g
            return out

        return u0

    ch.solver.initialize(perturbed(t0), u_prev=perturbed(t0 - dt), t0=t0)
    return ch, dt, u_amp


def run_case(grading: float, cfl: float, nx: int, ny: int, max_steps: int, **kw) -> dict:
    from fesed.fluid.linear import FluidSolveError
    from fesed.runs.stability import StabilityMonitor

    t_wall = time.perf_counter()
    ch, dt, u_amp = channel(grading, cfl, nx, ny, **kw)
    s = ch.solver
    period = ch.config.forcing.period if hasattr(ch.config.forcing, "period") else 5.0
    nsteps = min(max_steps, int(math.ceil(period / dt)))
    mon = StabilityMonitor(1.0, fluid_max_speed=10.0 * u_amp)
    edges = ch.domain.layer_edges
    from fesed.fluid.analytic import stokes_layer

    forcing, t0 = ch.config.forcing, s.t
    if not hasattr(forcing, "u1"):
        from fesed.fluid import OscillatoryForcing

        forcing = OscillatoryForcing()
    h = 1e-7
    shear_wall = abs(stokes_layer(np.array([h]), t0, forcing, 1e-6, 0.075)[0]) / h
    y1 = float(edges[1])
    shear_bed_cell = abs(stokes_layer(np.array([y1]), t0, forcing, 1e-6, 0.075)[0]) / y1
    row = {"grading": grading, "cfl_x": cfl, "convection": kw.get("convection", "newton"),
           "perturbation_over_u1": kw.get("perturbation", 0.05), "dt_s": dt,
           "nx": nx, "ny": ny, "steps_planned": nsteps,
           "shear_courant_wall": dt * shear_wall, "shear_courant_bed_cell": dt * shear_bed_cell,
           "bed_cell_m": float(edges[1]), "top_cell_m": float(edges[-1] - edges[-2]),
           "bed_aspect_dx_over_dy": float(ch.config.length / nx / edges[1]),
           "courant_start": s.courant_number()}
    its = {"momentum": 0, "pressure": 0}
    courant_max = row["courant_start"]
    status, failure, error, steps = "stable", None, None, 0
    try:
        for n in range(1, nsteps + 1):
            s.step()
            steps = n
            its["momentum"] += s.scheme.momentum.iterations
            its["pressure"] += s.scheme.pressure.iterations
            bad = mon.check_fluid(s, n, s.t)
            if bad is not None and bad.fatal:
                status, failure = "caught", {"kind": "monitor", "message": bad.message, "check": bad.check,
                                             "step": bad.step, "time_s": bad.time, "subsolve": None}
                break
            if n % 10 == 0 or n == nsteps:
                courant_max = max(courant_max, s.courant_number())
    except FluidSolveError as e:
        status = "caught"
        failure = {"kind": "FluidSolveError", "message": str(e), "check": "solver", "step": e.step,
                   "time_s": e.t, "subsolve": e.subsolve}
    except Exception as e:  # noqa: BLE001 - anything else is a bug to report
        status, error = "error", f"{type(e).__name__}: {e}"
    row.update({"status": status, "failure": failure, "error": error, "steps": steps,
                "t_end_s": s.t, "courant_max": courant_max,
                "ksp_iterations_per_step": {k: v / max(steps, 1) for k, v in its.items()},
                "wall_s": time.perf_counter() - t_wall})
    return row


def message_names_step_time_subsolve(failure: dict | None) -> bool:
    """The FluidSolveError message names the sub-solve, the step and the time."""
    if not failure or failure.get("kind") != "FluidSolveError":
        return False
    m = failure["message"]
    return bool(re.search(r"sub-solve '\w+'", m) and re.search(r"at step \d+", m)
                and re.search(r"t = [-+0-9.eE]+ s", m))


def plot(rows: list[dict], gradings, cfls, convections, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"stable": "#4caf50", "caught": "#ff9800", "error": "#e53935"}
    ncol = 2
    nrow = (len(convections) + ncol - 1) // ncol
    fig, axs = plt.subplots(nrow, ncol, figsize=(ncol * (1.6 * len(gradings) + 1.5),
                                                 nrow * (0.9 * len(cfls) + 1.5)), squeeze=False)
    for ax, (conv, pert) in zip(axs.ravel(), convections):
        _panel(ax, [r for r in rows if r["convection"] == conv and r["perturbation_over_u1"] == pert],
               gradings, cfls, colors)
        ax.set_title(f"{conv} convection, start + vortices {pert:g} u1\n"
                     "green stable, orange caught (sub-solve or check @ step)", fontsize=8.5)
    for ax in axs.ravel()[len(convections):]:
        ax.axis("off")
    fig.suptitle("2D oscillatory channel (eq. 12 wave, Case 1), Q2-Q1, IPCS, BDF2: stability over grading "
                 "and CFL_x", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _panel(ax, rows, gradings, cfls, colors) -> None:
    import matplotlib.pyplot as plt

    for i, cfl in enumerate(cfls):
        for j, g in enumerate(gradings):
            r = next((r for r in rows if r["grading"] == g and r["cfl_x"] == cfl), None)
            if r is None:
                continue
            ax.add_patch(plt.Rectangle((j, i), 0.95, 0.9, color=colors[r["status"]]))
            label = r["status"]
            if r["failure"]:
                label = (f"{r['failure']['subsolve'] or r['failure']['check']} @ step {r['failure']['step']}")
            ax.text(j + 0.47, i + 0.6, label, ha="center", va="center", fontsize=7)
            ax.text(j + 0.47, i + 0.28, f"Co_max {r['courant_max']:.2g}", ha="center", va="center",
                    fontsize=6.5)
    ax.set_xticks(np.arange(len(gradings)) + 0.47, [f"{g:g}" for g in gradings])
    ax.set_yticks(np.arange(len(cfls)) + 0.45, [f"{c:g}" for c in cfls])
    ax.set_xlim(0, len(gradings))
    ax.set_ylim(0, len(cfls))
    ax.set_xlabel("grading (top / bed layer height)")
    ax.set_ylabel("CFL_x = u_amp dt / dx")


def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """The files this run writes: the JSON (--json, default benchmarks/results/STEM.json) and, beside it
    unless given, the figure (--png: the JSON's path with .png); sets them on ``args``."""
    stem = "fluid_grading_stability" + ("_quick" if args.quick else "")
    args.json = Path(args.json or RESULTS / f"{stem}.json")
    args.png = Path(args.png or args.json.with_suffix(".png"))
    return {"json": args.json, "png": args.png}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--nx", type=int, default=8)
    ap.add_argument("--ny", type=int, default=32)
    ap.add_argument("--steps", type=int, default=3000,
                    help="at most this many steps per run (3000: one period at CFL_x >= 0.5)")
    ap.add_argument("--convection", nargs="+", default=list(CONVECTION))
    ap.add_argument("--perturbations", type=float, nargs="+", default=[0.05, 0.0],
                    help="vortex amplitudes / u1 (0: the exact laminar, x-homogeneous start)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--png", default=None, help="the figure (default: beside the JSON, .png)")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    logging.disable(logging.INFO)
    gradings = (1.0, 100.0, 1000.0) if args.quick else GRADINGS
    cfls = (0.5, 10.0) if args.quick else CFLS
    steps = 30 if args.quick and args.steps == 3000 else args.steps
    convections = ["newton"] if args.quick else args.convection
    paths = output_paths(args)
    json_path, png_path = paths["json"], paths["png"]
    t0 = time.perf_counter()
    rows = []
    perts = [0.05] if args.quick else args.perturbations
    for pert, conv, cfl, g in itertools.product(perts, convections, cfls, gradings):
        r = run_case(g, cfl, args.nx, args.ny, steps, convection=conv, perturbation=pert)
        rows.append(r)
        f = r["failure"] or {}
        print(f"pert {pert:4g} {conv:8s} grading {g:7g} CFL_x {cfl:5g} dt {r['dt_s']:.3e} s: "
              f"{r['status']:7s} steps {r['steps']:4d} shear-Co {r['shear_courant_bed_cell']:.3g}"
              f" Co {r['courant_start']:.3g}..{r['courant_max']:.3g} its mom "
              f"{r['ksp_iterations_per_step']['momentum']:.1f} "
              f"p {r['ksp_iterations_per_step']['pressure']:.1f}"
              f" {r['wall_s']:.1f} s {f.get('message', '') or r['error'] or ''}", flush=True)
    forced = []
    for name, kw in (("momentum KSP capped at 1 iteration",
                      {"petsc_options": {"momentum": {"ksp_max_it": 1}}}),
                     ("NaN body force from step 3", {"nan_from_step": 3})):
        r = run_case(10.0, 0.5, args.nx, args.ny, 10, **kw)
        r["forced"] = name
        r["message_names_step_time_subsolve"] = message_names_step_time_subsolve(r["failure"])
        forced.append(r)
        print(f"forced: {name}: {r['status']} {(r['failure'] or {}).get('message')} -> message ok "
              f"{r['message_names_step_time_subsolve']}", flush=True)
    problems = [f"error at grading {r['grading']}, CFL {r['cfl_x']}: {r['error']}" for r in rows + forced
                if r["status"] == "error"]
    problems += [f"forced failure '{r['forced']}' did not stop with a message naming step, time and sub-solve"
                 for r in forced if not r["message_names_step_time_subsolve"]]
    table: dict = {}
    for r in rows:
        key = f"{r['convection']}, perturbation {r['perturbation_over_u1']:g} u1"
        by_cfl = table.setdefault(key, {}).setdefault(f"{r['cfl_x']:g}", {})
        by_cfl[f"{r['grading']:g}"] = r["status"]
    out = {"benchmark": "fluid_grading_stability", "quick": args.quick, "machine": platform.machine(),
           "python": platform.python_version(), "wall_s": time.perf_counter() - t0,
           "case": {"channel": "2D, Lx 0.0374 m, H 0.075 m, no-slip bed, free-slip top, periodic x",
                    "wave": "eq. 12: u1 1.06 m/s, u2 0.22 m/s, T 5 s; start Stokes layer at t0 = 0.2 T + "
                            "vortices 0.05 u1", "nu": 1e-6, "elements": "Q2-Q1 quadrilaterals",
                    "scheme": "IPCS rotational, BDF2 (defaults); convection as swept",
                    "cells": [args.nx, args.ny], "max_steps": steps,
                    "momentum_ksp_max_it": MOMENTUM_MAX_IT,
                    "courant": "courant_*: the solver's cell Courant number dt sum_i |u_i| / h_i "
                               "(max over cells)",
                    "shear_courant": "dt |du/dy| of the laminar start at the wall (analytic) and across "
                                     "the bed "
                                     "cell (u(y1) / y1)"},
           "table_status_by_convection_cfl_grading": table,
           "summary": {st: sum(r["status"] == st for r in rows) for st in ("stable", "caught", "error")},
           "problems": problems, "rows": rows, "forced_failures": forced}
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(out, indent=1, allow_nan=False) + "\n")
    plot(rows, gradings, cfls, [(c, p) for p in perts for c in convections], png_path)
    print(json.dumps(out["summary"]), f"wall {out['wall_s']:.0f} s; {json_path}, {png_path}")
    for p in problems:
        print("PROBLEM:", p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
