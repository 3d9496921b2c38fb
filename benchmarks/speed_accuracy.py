#!/usr/bin/env python3
"""Speed against error: the knobs that trade cost for accuracy, swept one at a time around each scene's
defaults, each output's error plotted against the CPU time of the run (a Pareto front).

Scenes (built from the built-in scene files with ``--set``-style overrides, stepped directly, no output):

- ``settling-grain`` (one 0.27 mm grain from rest in still water, t_end = 0.08 s). Outputs:
  ``terminal``: |w(t_end) / w_t - 1|, w_t the drag law's terminal velocity (what the scene reports);
  ``approach``: max over the coupling steps of |w - w_ode| / w_t, w_ode the solution of m dw/dt =
  (rho_s - rho_f) V g - K(w) w from rest (scipy LSODA, rtol 1e-11).
- ``fluidized-bed`` (320 grains, q = 6 mm/s, t_end = 0.2 s; samples every 1 % over the second half, as the
  scene does). Outputs: ``pressure_drop``: |dp / W - 1|, W the buoyant weight per unit area;
  ``bed_eps_f``: |eps_f(core) - eps_law|, eps_law the fluid fraction at which the drag law carries the
  grains at q (eps w_slip(eps) = q: 0.644); both targets hold for an infinitely deep bed, so the full
  sweep also measures ``pressure_drop_vs_finest`` and ``bed_eps_f_vs_finest`` against its finest run (DEM
  dt t_c/100, fluid dt 1e-4 s, 120 cells).

Knobs: DEM dt = t_c/k (k = 100, 50, 20, 10; the fluid step kept, the sub-step count adjusted to an
integer), DEM sub-steps per fluid step n (fluid dt = n dt_DEM, DEM dt kept), fluid cells, averaging
bandwidth b (in grain diameters), velocity degree (P1, P2). The small sheet flow (``sheetflow-mini``,
~4 min per run) is not in the sweep.

Cost is the process CPU time of the stepping (``time.process_time``; one thread), which a machine shared
with other jobs disturbs less than wall time (also recorded). Per scene and output: the Pareto front (runs
no other run clearly beats: cheaper by more than 10 % at an error no more than 2 % larger, or more accurate
by more than 2 % at a cost no more than 10 % higher) and ``defaults_on_front``: whether the scene's
default run is on it (with the runs that beat it, if any).

Writes one JSON document (``--json``, default benchmarks/results/speed_accuracy.json) and a figure of the
four fronts (``--png``, default benchmarks/results/speed_accuracy.png).

    .venv/bin/python benchmarks/speed_accuracy.py [--quick] [--json PATH] [--png PATH]

The default sweep takes a few minutes on the 2-core machine; --quick about one.
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
D, RHO_S, RHO_F, MU, G, Q = 0.27e-3, 2650.0, 1000.0, 1.0e-3, 9.81, 0.006


def build(scene_name: str, sets: list[str]):
    from fesed.coupled_run import build_simulation
    from fesed.scene import load_scene

    scene = load_scene(scene_name, ["run.progress=false", "output.particles=false", *sets])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return scene, build_simulation(scene)


def knob_sets(scene_name: str, quick: bool) -> list[tuple[str, object, list[str]]]:
    """(knob, value, overrides) of the sweep; the first row is the default."""
    from fesed.scene import load_scene
    from fesed.scene_checks import derive

    scene = load_scene(scene_name)
    dt_dem, dt_f = scene.dem.dt, scene.fluid.column.dt
    tc = derive(scene).contact_time
    rows = [("default", "default", [])]
    for k in ([100, 10] if quick else [100, 50, 20, 10]):
        n = max(1, round(dt_f / (tc / k)))
        rows.append(("dem_dt_tc_over", k, [f"dem.dt={dt_f / n!r}"]))
    subs = {"settling-grain": [10, 20, 50, 200, 500], "fluidized-bed": [20, 50, 200]}[scene_name]
    for n in (subs[1:3] if quick else subs):
        rows.append(("substeps", n, [f"fluid.column.dt={n * dt_dem!r}"]))
    cells = {"settling-grain": [10, 20, 80, 160], "fluidized-bed": [30, 120]}[scene_name]
    for c in (cells[:1] + cells[-1:] if quick else cells):
        rows.append(("n_cells", c, [f"fluid.column.n_cells={c}"]))
    bands = {"settling-grain": [3, 12], "fluidized-bed": [2, 6]}[scene_name]
    for b in (bands[:1] if quick else bands):
        rows.append(("bandwidth_d", b, [f"coupling.bandwidth={b * D!r}"]))
    rows.append(("degree", 1, ["fluid.column.degree=1"]))
    return rows


def settling_reference(t: np.ndarray) -> np.ndarray:
    from scipy.integrate import solve_ivp

    from fesed.closures import drag_law

    m = RHO_S * math.pi / 6 * D**3
    weight = (RHO_S - RHO_F) * math.pi / 6 * D**3 * G
    law = drag_law("syamlal-obrien")
    sol = solve_ivp(lambda _, w: [(weight - law(D, abs(w[0]), 1.0, RHO_F, MU) * w[0]) / m], (0.0, t[-1]),
                    [0.0], t_eval=t, rtol=1e-11, atol=1e-14, method="LSODA")
    return sol.y[0]


def run_settling(sets: list[str]) -> dict:
    from fesed.closures import settling_velocity

    scene, sim = build("settling-grain", sets)
    n = max(1, round(scene.run.t_end / sim.fluid.dt))
    w, t = [], []

    def record(s):
        w.append(-float(s.dem.v[0, 1]))
        t.append(s.t)

    c0, w0 = time.process_time(), time.perf_counter()
    sim.run(steps=n, callback=record)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    w_t = settling_velocity("syamlal-obrien", D, RHO_S, rho_f=RHO_F, mu_f=MU)
    ref = settling_reference(np.array(t))
    w = np.array(w)
    return {"cpu_s": cpu, "wall_s": wall, "coupling_steps": n, "substeps": int(sim.substeps),
            "dem_dt_s": sim.dem.dt, "fluid_dt_s": sim.fluid.dt, "n_cells": scene.fluid.column.n_cells,
            "bandwidth_m": sim.averager.params.bandwidth, "degree": scene.fluid.column.degree,
            "terminal_velocity_m_s": float(w[-1]), "drag_law_velocity_m_s": w_t,
            "errors": {"terminal": abs(float(w[-1]) / w_t - 1.0),
                       "approach": float(np.max(np.abs(w - ref))) / w_t},
            "ode_terminal_gap": abs(float(ref[-1]) / w_t - 1.0)}


def drag_law_eps(q: float) -> float:
    from scipy.optimize import brentq

    from fesed.closures import settling_velocity

    def excess(e):
        return e * settling_velocity("syamlal-obrien", D, RHO_S, rho_f=RHO_F, mu_f=MU, eps_f=e) - q

    return brentq(excess, 0.4, 0.99)


def run_bed(sets: list[str]) -> dict:
    import ufl
    from dolfinx import fem

    scene, sim = build("fluidized-bed", sets)
    fluid = sim.fluid
    dp_form = fem.form(fluid.dpdy * ufl.dx)
    n = max(1, round(scene.run.t_end / fluid.dt))
    every = max(1, n // 100)
    rec = {"dp": [], "eps": []}
    t_half = 0.5 * scene.run.t_end

    def sample(s):
        if s.steps % every or s.t <= t_half:
            return
        top = float(np.max(s.dem.x[:, 1]))
        coords = s.fields.eps_f.function_space.tabulate_dof_coordinates()[:, 0]
        core = (coords > 0.25 * top) & (coords < 0.75 * top)
        rec["dp"].append(-float(fem.assemble_scalar(dp_form)))
        rec["eps"].append(float(s.fields.eps_f.x.array[core].mean()))

    c0, w0 = time.process_time(), time.perf_counter()
    sim.run(steps=n, callback=sample)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    weight = sim.dem.n * (RHO_S - RHO_F) * math.pi / 6 * D**3 * G / fluid.area
    dp, eps = float(np.mean(rec["dp"])), float(np.mean(rec["eps"]))
    eps_law = drag_law_eps(Q)
    ok = bool(np.all(np.isfinite(sim.dem.x)))
    return {"cpu_s": cpu, "wall_s": wall, "coupling_steps": n, "substeps": int(sim.substeps),
            "dem_dt_s": sim.dem.dt, "fluid_dt_s": fluid.dt, "n_cells": scene.fluid.column.n_cells,
            "bandwidth_m": sim.averager.params.bandwidth, "degree": scene.fluid.column.degree,
            "pressure_drop_over_weight": dp / weight, "bed_eps_f": eps, "drag_law_eps_f": eps_law,
            "finite": ok,
            "errors": {"pressure_drop": abs(dp / weight - 1.0), "bed_eps_f": abs(eps - eps_law)}}


# Ties: CPU times within 10 % and errors within 2 % count as equal (run-to-run noise on a shared machine;
# an error that no knob changes, e.g. a modelling floor, is then a tie, not a win).
CPU_TOL, ERR_TOL = 0.10, 0.02


def dominates(o: dict, r: dict, output: str) -> bool:
    """Whether run ``o`` is clearly better than ``r``: cheaper (beyond CPU_TOL) and no less accurate (within
    ERR_TOL), or more accurate (beyond ERR_TOL) and no dearer (within CPU_TOL)."""
    co, cr, eo, er = o["cpu_s"], r["cpu_s"], o["errors"][output], r["errors"][output]
    return ((co < cr * (1 - CPU_TOL) and eo <= er * (1 + ERR_TOL))
            or (eo < er * (1 - ERR_TOL) and co <= cr * (1 + CPU_TOL)))


def pareto(rows: list[dict], output: str) -> list[int]:
    """Indices of the rows no other row clearly beats (:func:`dominates`), by CPU time."""
    front = [i for i, r in enumerate(rows)
             if not any(dominates(o, r, output) for j, o in enumerate(rows) if j != i)]
    return sorted(front, key=lambda i: rows[i]["cpu_s"])


def fronts(rows: list[dict], outputs: list[str]) -> dict:
    out = {}
    d = next(i for i, r in enumerate(rows) if r["knob"] == "default")
    dr = rows[d]
    for name in outputs:
        front = pareto(rows, name)
        beaten_by = [f"{r['knob']}={r['value']}" for r in rows if r is not dr and dominates(r, dr, name)]
        out[name] = {"front": [f"{rows[i]['knob']}={rows[i]['value']}" for i in front],
                     "defaults_on_front": d in front, "default_dominated_by": beaten_by,
                     "default_error": dr["errors"][name], "default_cpu_s": dr["cpu_s"]}
    return out


def add_finest_errors(rows: list[dict], finest: dict, keys: dict) -> None:
    """errors[name] = |row[key] - finest[key]| (relative to |finest[key]| where ``rel``) for ``keys``:
    name -> (key, rel)."""
    for r in rows:
        for name, (key, rel) in keys.items():
            diff = abs(r[key] - finest[key])
            r["errors"][name] = diff / abs(finest[key]) if rel else diff


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(c, o) for c in result["cases"] for o in result["cases"][c]["outputs"]]
    ncol = 3
    nrow = math.ceil(len(panels) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 4.0 * nrow), squeeze=False)
    for ax in axes.ravel()[len(panels):]:
        ax.axis("off")
    axes = axes.ravel()[: len(panels)]
    markers = {"default": "*", "dem_dt_tc_over": "o", "substeps": "s", "n_cells": "^", "bandwidth_d": "D",
               "degree": "v"}
    for ax, (case, output) in zip(np.atleast_1d(axes), panels):
        rows = result["cases"][case]["runs"]
        for knob, mk in markers.items():
            sel = [r for r in rows if r["knob"] == knob]
            if not sel:
                continue
            ax.scatter([r["cpu_s"] for r in sel], [max(r["errors"][output], 1e-12) for r in sel], marker=mk,
                       s=140 if knob == "default" else 36, label=knob, zorder=3,
                       color="k" if knob == "default" else None)
            for r in sel:
                if knob != "default":
                    ax.annotate(str(r["value"]), (r["cpu_s"], max(r["errors"][output], 1e-12)), fontsize=6,
                                xytext=(3, 2), textcoords="offset points")
        idx = pareto(rows, output)
        ax.step([rows[i]["cpu_s"] for i in idx], [max(rows[i]["errors"][output], 1e-12) for i in idx],
                where="post", color="0.5", lw=1, zorder=1, label="Pareto front")
        info = result["cases"][case]["fronts"][output]
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("CPU time of the run [s]")
        ax.set_ylabel(f"{output} error")
        ax.set_title(f"{case}: {output}\ndefault on front: {info['defaults_on_front']}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer knob values")
    ap.add_argument("--json", default=str(RESULTS / "speed_accuracy.json"))
    ap.add_argument("--png", default=str(RESULTS / "speed_accuracy.png"))
    args = ap.parse_args(argv)
    logging.getLogger().setLevel(logging.WARNING)
    warnings.simplefilter("ignore")
    import numba

    numba.set_num_threads(1)
    t0 = time.perf_counter()
    result = {"benchmark": "speed_accuracy", "quick": args.quick, "machine": platform.machine(),
              "python": platform.python_version(), "numba_threads": 1,
              "cost": "process CPU time of the stepping",
              "cases": {}}
    for case, runner, outputs in (("settling-grain", run_settling, ["terminal", "approach"]),
                                  ("fluidized-bed", run_bed, ["pressure_drop", "bed_eps_f"])):
        build(case, ["run.t_end=0.002"])[1].run(steps=2)  # warm-up: kernels and forms compiled or loaded
        rows = []
        for knob, value, sets in knob_sets(case, args.quick):
            r = runner(sets)
            r.update(knob=knob, value=value, overrides=sets)
            rows.append(r)
            print(f"{case:15s} {knob:15s} {value!s:>8}: cpu {r['cpu_s']:7.2f} s  " +
                  "  ".join(f"{k} {v:.3e}" for k, v in r["errors"].items()), flush=True)
        entry = {"outputs": outputs, "runs": rows}
        if case == "fluidized-bed" and not args.quick:
            # the bed's analytic targets hold for an infinitely deep bed; its finite-height discretisation
            # error is measured against the finest run: every resolution knob at its finest at once
            from fesed.scene import load_scene
            from fesed.scene_checks import derive

            tc = derive(load_scene(case)).contact_time
            n = round(1e-4 / (tc / 100))
            sets = [f"dem.dt={1e-4 / n!r}", "fluid.column.dt=0.0001", "fluid.column.n_cells=120"]
            finest = runner(sets)
            finest.update(knob="finest", value=f"t_c/{tc * n / 1e-4:.0f}, dt_f 1e-4, 120 cells",
                          overrides=sets)
            keys = {"pressure_drop_vs_finest": ("pressure_drop_over_weight", True),
                    "bed_eps_f_vs_finest": ("bed_eps_f", False)}
            add_finest_errors(rows, finest, keys)
            entry.update(finest=finest, outputs=outputs + list(keys))
            print(f"{case:15s} finest: cpu {finest['cpu_s']:7.2f} s  dp/W "
                  f"{finest['pressure_drop_over_weight']:.5f}  eps_f {finest['bed_eps_f']:.5f}", flush=True)
        entry["fronts"] = fronts(rows, entry["outputs"])
        result["cases"][case] = entry
    result["wall_s"] = time.perf_counter() - t0
    text = json.dumps(result, indent=1, allow_nan=False)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(text + "\n")
    plot(result, Path(args.png))
    for case, c in result["cases"].items():
        for out, f in c["fronts"].items():
            print(f"{case} {out}: defaults_on_front {f['defaults_on_front']}; front {f['front']}; default "
                  f"dominated by {f['default_dominated_by']}")
    print(f"wall {result['wall_s']:.0f} s; {args.json}, {args.png}")
    return result


if __name__ == "__main__":
    main()
    sys.exit(0)
