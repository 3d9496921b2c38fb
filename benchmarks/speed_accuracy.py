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
  dt t_c/100, fluid dt 1e-4 s, 240 cells).
- ``sheetflow-mini`` (2400 grains of 0.46 mm under the asymmetric wave, 1DV column), shortened to
  t = 0 ... 0.5 s = T/10 (the wave accelerating onshore, the bed top starting to move; 0.25 s with --quick),
  every run from the scene's cached settled bed. Outputs against the finest run (DEM dt t_c/100, fluid dt
  T/16000, 600 cells): ``q_vs_finest``: the grains' transport rate q = sum V_p u_p,x / A, and
  ``top_vx_vs_finest``: the mean x velocity of the mobile grains above y_bed - d, both averaged over the
  last fifth of the run, relative; ``u_vs_finest``: max over the column of |u(y) - u_finest(y)| at t_end
  over max |u_finest|.

Knobs: DEM dt = t_c/k (the fluid step kept, the sub-step count the next integer, so dt <= t_c/k; k < 20
with ``dem.predict_velocity = false``, the DEM dt guard's documented override: LAMMPS's half-step dashpot
velocity, allowed to t_c/10), DEM sub-steps per fluid step n (fluid dt = n dt_DEM, DEM dt kept), fluid
cells, averaging bandwidth b (in grain diameters), velocity degree (P1, P2; not for the sheet flow); the
values per scene in ``SWEEP``. Also a ``previous_default`` row: the defaults before issue 6 (settling-grain
t_c/73 and 40 cells; fluidized-bed t_c/51 at 2e-4 s and 60 cells; sheetflow-mini 6.25e-4 s and 150 cells).

Cost is the process CPU time of the stepping (``time.process_time``; one thread), which a machine shared
with other jobs disturbs less than wall time (also recorded); the smallest of 5 (settling-grain) or 3
(fluidized-bed) identical runs. Per scene and output: the Pareto front (runs no other run clearly beats:
cheaper by more than 10 % at an error no larger beyond the tie, or more accurate beyond the tie at a cost
no more than 10 % higher; the tie: 2 % of the error or, for the many-grain scenes, the ``noise``, how far
two twins of the default, the DEM step 1 % smaller and larger, lie from it: chaotic grains give equivalent
runs different errors) and ``defaults_on_front``: whether the scene's default run is on it (with the runs
that beat it, if any, and their errors and CPU times).

Writes one JSON document (``--json``, default benchmarks/results/speed_accuracy.json) and a figure of the
fronts (``--png``, default benchmarks/results/speed_accuracy.png).

    .venv/bin/python benchmarks/speed_accuracy.py [--quick] [--cases A,B] [--json PATH] [--png PATH]

The default sweep takes about 7 minutes of CPU (10 of wall time) on the shared 2-core machine, most of it
the sheet flow; --quick about 1 (2 of wall time): no repeats, no twins, no finest bed run, fewer values,
the sheet flow to 0.25 s (a smoke test of the sweep: its fronts are within the noise).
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

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/: the shared figure_outputs
from figure_outputs import output_paths  # noqa: E402

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
D, RHO_S, RHO_F, MU, G, Q = 0.27e-3, 2650.0, 1000.0, 1.0e-3, 9.81, 0.006


def build(scene_name: str, sets: list[str], particles: dict | None = None):
    from fesed.runs.coupled import build_simulation
    from fesed.scene.tables import load_scene

    scene = load_scene(scene_name, ["run.progress=false", "output.particles=false", *sets])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return scene, build_simulation(scene, particles)


# Per scene: the knob values of the full sweep (DEM dt as t_c/k; sub-steps n; fluid cells; bandwidth in
# grain diameters) and of --quick; ``half_step``: the k that need LAMMPS's half-step dashpot velocity
# (dem.predict_velocity = false: the guard's documented override above t_c/20); ``previous``: the
# overrides that restore the defaults before issue 6 (an extra row, in the fronts like any run).
SWEEP = {
    "settling-grain": {"dem_k": [100, 50, 30, 10], "substeps": [7, 14, 56, 140], "n_cells": [10, 40, 80],
                       "bandwidth_d": [3, 12], "quick": {"dem_k": [100, 10], "substeps": [14, 56],
                                                         "n_cells": [10, 80], "bandwidth_d": [12]},
                       "previous": ["dem.dt=2e-06", "fluid.column.n_cells=40"], "repeats": 5},
    "fluidized-bed": {"dem_k": [100, 50, 25, 10], "substeps": [20, 40, 160], "n_cells": [30, 60, 240],
                      "bandwidth_d": [2, 6], "quick": {"dem_k": [100, 10], "substeps": [40, 160],
                                                       "n_cells": [60, 240], "bandwidth_d": [2]},
                      "previous": ["dem.dt=2e-06", "fluid.column.dt=0.0002", "fluid.column.n_cells=60"],
                      "repeats": 3, "twins": True},
    "sheetflow-mini": {"dem_k": [100, 35, 25], "substeps": [200, 800], "n_cells": [150, 600],
                       "bandwidth_d": [4, 9], "quick": {"dem_k": [25], "substeps": [800], "n_cells": [],
                                                        "bandwidth_d": []},
                       "previous": ["fluid.column.dt=0.000625", "fluid.column.n_cells=150"], "repeats": 1,
                       "degree": False, "twins": True},
}
HALF_STEP_K = 20  # above t_c/20 the guard needs dem.predict_velocity = false (fesed.scene.checks)
SHEET_T_END, SHEET_T_END_QUICK = 0.5, 0.25  # s: t/T = 0.1 (0.05), the wave accelerating onshore


def knob_sets(scene_name: str, quick: bool) -> list[tuple[str, object, list[str]]]:
    """(knob, value, overrides) of the sweep; the first row is the default."""
    from fesed.scene.tables import load_scene
    from fesed.scene.dem_derived import derive

    scene = load_scene(scene_name)
    dt_dem, dt_f = scene.dem.dt, scene.fluid.column.dt
    tc = derive(scene).contact_time
    d = scene.particles.bed.diameter if scene.particles.bed is not None else D
    spec = SWEEP[scene_name]
    vals = spec["quick"] if quick else spec
    rows = [("default", "default", [])]
    if spec["previous"] and not quick:
        rows.append(("previous_default", "previous", list(spec["previous"])))
    for k in vals["dem_k"]:
        n = max(1, math.ceil(dt_f / (tc / k) - 1e-9))  # dt <= t_c/k: within the guard
        sets = [f"dem.dt={dt_f / n!r}"]
        if k < HALF_STEP_K:
            sets.append("dem.predict_velocity=false")
        rows.append(("dem_dt_tc_over", k, sets))
    for n in vals["substeps"]:
        rows.append(("substeps", n, [f"fluid.column.dt={n * dt_dem!r}"]))
    for c in vals["n_cells"]:
        rows.append(("n_cells", c, [f"fluid.column.n_cells={c}"]))
    for b in vals["bandwidth_d"]:
        rows.append(("bandwidth_d", b, [f"coupling.bandwidth={b * d!r}"]))
    if spec.get("degree", True) and not (quick and scene_name != "settling-grain"):
        rows.append(("degree", 1, ["fluid.column.degree=1"]))
    return rows


def repeated(runner, sets: list[str], repeats: int) -> dict:
    """``runner(sets)`` ``repeats`` times: the last run's outputs with the smallest CPU and wall times of
    the repeats (``cpu_s_repeats``: all of them). The DEM with one thread and the fluid solves are
    deterministic, so the repeats' errors agree (``repeats_agree``)."""
    runs = [runner(sets) for _ in range(repeats)]
    r = runs[-1]
    r["cpu_s_repeats"] = [x["cpu_s"] for x in runs]
    r["cpu_s"], r["wall_s"] = min(r["cpu_s_repeats"]), min(x["wall_s"] for x in runs)
    r["repeats_agree"] = all(x["errors"] == r["errors"] for x in runs)
    return r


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


_SHEET_BED = {}


def sheet_bed():
    """The settled bed of sheetflow-mini as shipped (its cache, meshes/beds/): every run of the sweep
    starts from these grains, so a knob changes the coupled run only, not the bed."""
    if "bed" not in _SHEET_BED:
        from fesed.scene.tables import load_scene
        from fesed.sheetflow.bed import scene_bed

        _SHEET_BED["bed"] = scene_bed(load_scene("sheetflow-mini"))
    return _SHEET_BED["bed"]


def run_sheet(sets: list[str], t_end: float = SHEET_T_END) -> dict:
    """sheetflow-mini from its settled bed to ``t_end``: the grains' transport rate q = sum_p V_p u_p,x / A
    (the mobile grains) and the mean x velocity of the mobile grains above y_bed - d, both averaged over
    the last fifth of the run, and the column velocity u(y) at t_end on 301 heights."""
    from fesed.sheetflow.sampling import column_profiles

    bed = sheet_bed()
    scene, sim = build("sheetflow-mini", [f"run.t_end={t_end!r}", *sets], particles=bed.particles())
    dom = scene.domain
    area = (dom.hi[0] - dom.lo[0]) * (dom.hi[2] - dom.lo[2])
    d = 2.0 * float(bed.radius.max())
    n = max(1, round(t_end / sim.fluid.dt))
    mobile = ~np.asarray(sim.dem.frozen, dtype=bool)
    vol = 4.0 / 3.0 * math.pi * np.asarray(sim.dem.radius) ** 3
    rec = {"t": [], "q": [], "top_vx": []}

    def record(s):
        x, v = s.dem.x, s.dem.v
        top = mobile & (x[:, 1] > bed.y_bed - d)
        rec["t"].append(s.t)
        rec["q"].append(float(np.sum(vol[mobile] * v[mobile, 0])) / area)
        rec["top_vx"].append(float(v[top, 0].mean()))

    c0, w0 = time.process_time(), time.perf_counter()
    sim.run(steps=n, callback=record)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    t = np.array(rec["t"])
    late = t >= 0.8 * t_end - 1e-12

    def late_mean(key):
        y = np.array(rec[key])[late]
        return float(np.trapz(y, t[late]) / (t[late][-1] - t[late][0]))

    heights = np.linspace(0.0, scene.fluid.column.H, 301)
    u = np.asarray(column_profiles(sim).velocity(heights), dtype=float)
    ok = bool(np.all(np.isfinite(sim.dem.x)) and np.all(np.isfinite(u)))
    return {"cpu_s": cpu, "wall_s": wall, "coupling_steps": n, "substeps": int(sim.substeps),
            "dem_dt_s": sim.dem.dt, "fluid_dt_s": sim.fluid.dt, "n_cells": scene.fluid.column.n_cells,
            "bandwidth_m": sim.averager.params.bandwidth, "degree": scene.fluid.column.degree,
            "t_end_s": t_end, "q_late_m2_s": late_mean("q"), "top_vx_late_m_s": late_mean("top_vx"),
            "q_end_m2_s": rec["q"][-1], "top_vx_end_m_s": rec["top_vx"][-1],
            "u_heights_m": heights.tolist(), "u_end_m_s": u.tolist(), "finite": ok, "errors": {}}


def add_sheet_errors(rows: list[dict], finest: dict) -> None:
    """q and the top-layer velocity (late means) relative to the finest run's; the column velocity's
    largest difference over the heights relative to the finest run's largest |u|."""
    uf = np.array(finest["u_end_m_s"])
    for r in rows:
        r["errors"]["q_vs_finest"] = abs(r["q_late_m2_s"] / finest["q_late_m2_s"] - 1.0)
        r["errors"]["top_vx_vs_finest"] = abs(r["top_vx_late_m_s"] / finest["top_vx_late_m_s"] - 1.0)
        r["errors"]["u_vs_finest"] = float(np.max(np.abs(np.array(r["u_end_m_s"]) - uf)) / np.max(np.abs(uf)))


# Ties: CPU times within 10 % and errors within 2 % count as equal (run-to-run noise on a shared machine;
# an error that no knob changes, e.g. a modelling floor, is then a tie, not a win); for the chaotic
# many-grain scenes also errors that differ by less than the scene's noise (``noise``: how far the
# errors of two twins of the default, the same run with the DEM step 1 % smaller or larger, lie from the
# default's: the spread of equivalent runs, a change of resolution far below any knob's).
CPU_TOL, ERR_TOL = 0.10, 0.02


def dominates(o: dict, r: dict, output: str, noise: float = 0.0) -> bool:
    """Whether run ``o`` is clearly better than ``r``: cheaper (beyond CPU_TOL) and no less accurate (within
    ERR_TOL or ``noise``), or more accurate (beyond both) and no dearer (within CPU_TOL)."""
    co, cr, eo, er = o["cpu_s"], r["cpu_s"], o["errors"][output], r["errors"][output]
    tol = max(ERR_TOL * er, noise)
    return ((co < cr * (1 - CPU_TOL) and eo <= er + tol)
            or (eo < er - tol and co <= cr * (1 + CPU_TOL)))


def pareto(rows: list[dict], output: str, noise: float = 0.0) -> list[int]:
    """Indices of the rows no other row clearly beats (:func:`dominates`), by CPU time."""
    front = [i for i, r in enumerate(rows)
             if not any(dominates(o, r, output, noise) for j, o in enumerate(rows) if j != i)]
    return sorted(front, key=lambda i: rows[i]["cpu_s"])


def label(r: dict) -> str:
    return f"{r['knob']}={r['value']}"


def fronts(rows: list[dict], outputs: list[str], noise: dict | None = None) -> dict:
    out = {}
    d = next(i for i, r in enumerate(rows) if r["knob"] == "default")
    dr = rows[d]
    for name in outputs:
        eps = (noise or {}).get(name, 0.0)
        front = pareto(rows, name, eps)
        beaten_by = {label(r): {"error": r["errors"][name], "cpu_s": r["cpu_s"]}
                     for r in rows if r is not dr and dominates(r, dr, name, eps)}
        out[name] = {"front": [label(rows[i]) for i in front],
                     "defaults_on_front": d in front, "default_dominated_by": list(beaten_by),
                     "dominating": beaten_by, "default_error": dr["errors"][name], "default_cpu_s": dr["cpu_s"],
                     "noise": eps}
    return out


def twin_sets(case: str) -> list[list[str]]:
    """The default's twins: the DEM step 1 % smaller and larger (the fluid step kept, an integer number of
    sub-steps; within the dt guard: the larger twin of a default at t_c/20.4 is t_c/20.1)."""
    from fesed.scene.tables import load_scene

    scene = load_scene(case)
    dt_f = scene.fluid.column.dt
    n = round(dt_f / scene.dem.dt)
    m = max(1, round(0.01 * n))
    return [[f"dem.dt={dt_f / (n + m)!r}"], [f"dem.dt={dt_f / (n - m)!r}"]]


def noise_floor(twins: list[dict], default: dict, outputs: list[str]) -> dict:
    return {o: max(abs(t["errors"][o] - default["errors"][o]) for t in twins) for o in outputs}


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
    markers = {"default": "*", "previous_default": "X", "dem_dt_tc_over": "o", "substeps": "s", "n_cells": "^",
               "bandwidth_d": "D", "degree": "v"}
    for ax, (case, output) in zip(np.atleast_1d(axes), panels):
        rows = result["cases"][case]["runs"]
        for knob, mk in markers.items():
            sel = [r for r in rows if r["knob"] == knob]
            if not sel:
                continue
            ax.scatter([r["cpu_s"] for r in sel], [max(r["errors"][output], 1e-12) for r in sel], marker=mk,
                       s=140 if knob == "default" else 36, label=knob, zorder=3,
                       color={"default": "k", "previous_default": "0.6"}.get(knob))
            for r in sel:
                if knob != "default":
                    ax.annotate(str(r["value"]), (r["cpu_s"], max(r["errors"][output], 1e-12)), fontsize=6,
                                xytext=(3, 2), textcoords="offset points")
        idx = pareto(rows, output, result["cases"][case]["fronts"][output]["noise"])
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


def finest_sets(case: str) -> tuple[list[str], str]:
    """Overrides of the finest run of a case (every resolution knob at its finest at once) and its label."""
    from fesed.scene.tables import load_scene
    from fesed.scene.dem_derived import derive

    tc = derive(load_scene(case)).contact_time
    dt_f, cells = {"fluidized-bed": (1e-4, 240), "sheetflow-mini": (3.125e-4, 600)}[case]
    n = math.ceil(dt_f / (tc / 100))
    return ([f"dem.dt={dt_f / n!r}", f"fluid.column.dt={dt_f!r}", f"fluid.column.n_cells={cells}"],
            f"t_c/{tc * n / dt_f:.0f}, dt_f {dt_f:g} s, {cells} cells")


def describe_default(case: str) -> dict:
    from fesed.scene.tables import load_scene
    from fesed.scene.dem_derived import derive

    scene = load_scene(case)
    d = scene.particles.bed.diameter if scene.particles.bed is not None else D
    col = scene.fluid.column
    return {"dem_dt_s": scene.dem.dt, "dem_dt_over_tc": scene.dem.dt / derive(scene).contact_time,
            "fluid_dt_s": col.dt, "substeps": round(col.dt / scene.dem.dt), "n_cells": col.n_cells,
            "cell_height_m": col.H / col.n_cells, "bandwidth_m": scene.coupling.bandwidth,
            "bandwidth_d": scene.coupling.bandwidth / d, "degree": col.degree,
            "predict_velocity": scene.dem.predict_velocity}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer knob values, no repeats, a shorter sheet flow")
    ap.add_argument("--cases", default="settling-grain,fluidized-bed,sheetflow-mini",
                    help="comma-separated scenes to sweep (default: all three)")
    ap.add_argument("--json", default=str(RESULTS / "speed_accuracy.json"))
    ap.add_argument("--png", type=Path, default=None, help="the figure (default: beside the JSON, .png)")
    return ap


def main(argv=None) -> dict:
    ap = build_parser()
    args = ap.parse_args(argv)
    output_paths(args)
    logging.getLogger().setLevel(logging.WARNING)
    warnings.simplefilter("ignore")
    import numba

    numba.set_num_threads(1)
    t0, c0 = time.perf_counter(), time.process_time()
    result = {"benchmark": "speed_accuracy", "quick": args.quick, "machine": platform.machine(),
              "python": platform.python_version(), "numba_threads": 1,
              "cost": "process CPU time of the stepping (the smallest of the repeats)",
              "tie_tolerances": {"cpu": CPU_TOL, "error": ERR_TOL},
              "cases": {}}
    sheet_t_end = SHEET_T_END_QUICK if args.quick else SHEET_T_END
    runners = {"settling-grain": (run_settling, ["terminal", "approach"]),
               "fluidized-bed": (run_bed, ["pressure_drop", "bed_eps_f"]),
               "sheetflow-mini": (lambda sets: run_sheet(sets, sheet_t_end), [])}
    for case in args.cases.split(","):
        from fesed.scene.tables import load_scene
        from fesed.scene.dem_derived import derive

        runner, outputs = runners[case]
        repeats = 1 if args.quick else SWEEP[case]["repeats"]
        case_c0 = time.process_time()
        # warm-up (kernels and forms compiled or loaded; the sheet flow's bed from its cache): two steps
        warm = [f"run.t_end={2 * load_scene(case).fluid.column.dt!r}"]
        build(case, warm, particles=sheet_bed().particles() if case == "sheetflow-mini" else None)[1].run(steps=2)
        tc = derive(load_scene(case)).contact_time
        rows = []
        for knob, value, sets in knob_sets(case, args.quick):
            r = repeated(runner, sets, repeats)
            r.update(knob=knob, value=value, overrides=sets, tc_over_dem_dt=tc / r["dem_dt_s"])
            rows.append(r)
            print(f"{case:15s} {knob:16s} {value!s:>8}: cpu {r['cpu_s']:7.2f} s  " +
                  "  ".join(f"{k} {v:.3e}" for k, v in r["errors"].items()), flush=True)
        entry = {"default": describe_default(case), "outputs": outputs, "runs": rows}
        twins = []
        if SWEEP[case].get("twins") and not args.quick:
            for sets in twin_sets(case):
                t = runner(sets)
                t.update(knob="twin", value=sets[0], overrides=sets)
                twins.append(t)
        if case == "sheetflow-mini" or (case == "fluidized-bed" and not args.quick):
            # targets that a finite run does not meet exactly (the bed's hold for an infinitely deep bed;
            # the sheet flow has none): the discretisation error against the finest run
            sets, what = finest_sets(case)
            finest = runner(sets)
            finest.update(knob="finest", value=what, overrides=sets)
            if case == "fluidized-bed":
                keys = {"pressure_drop_vs_finest": ("pressure_drop_over_weight", True),
                        "bed_eps_f_vs_finest": ("bed_eps_f", False)}
                add_finest_errors(rows + twins, finest, keys)
                extra = list(keys)
                print(f"{case:15s} finest: cpu {finest['cpu_s']:7.2f} s  dp/W "
                      f"{finest['pressure_drop_over_weight']:.5f}  eps_f {finest['bed_eps_f']:.5f}", flush=True)
            else:
                add_sheet_errors(rows + twins, finest)
                extra = ["q_vs_finest", "top_vx_vs_finest", "u_vs_finest"]
                for r in rows + twins:
                    r.pop("u_heights_m")
                    r.pop("u_end_m_s")
                    print(f"{case:15s} {r['knob']:16s} {r['value']!s:>8}: " +
                          "  ".join(f"{k} {r['errors'][k]:.3e}" for k in extra), flush=True)
                print(f"{case:15s} finest: cpu {finest['cpu_s']:7.2f} s  q {finest['q_late_m2_s']:.4e} m2/s  "
                      f"top vx {finest['top_vx_late_m_s']:.4f} m/s", flush=True)
            entry.update(finest=finest, outputs=outputs + extra)
        if twins:
            entry["twins"] = twins
            entry["noise"] = noise_floor(twins, rows[0], entry["outputs"])
            print(f"{case:15s} noise (twins of the default): " +
                  "  ".join(f"{k} {v:.2e}" for k, v in entry["noise"].items()), flush=True)
        entry["fronts"] = fronts(rows, entry["outputs"], entry.get("noise"))
        entry["process_cpu_s"] = time.process_time() - case_c0
        result["cases"][case] = entry
    result["wall_s"] = time.perf_counter() - t0
    result["process_cpu_s"] = time.process_time() - c0
    text = json.dumps(result, indent=1, allow_nan=False)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(text + "\n")
    plot(result, Path(args.png))
    for case, c in result["cases"].items():
        for out, f in c["fronts"].items():
            print(f"{case} {out}: defaults_on_front {f['defaults_on_front']}; front {f['front']}; default "
                  f"dominated by {f['default_dominated_by']}")
    print(f"wall {result['wall_s']:.0f} s, CPU {result['process_cpu_s']:.0f} s; {args.json}, {args.png}")
    return result


if __name__ == "__main__":
    main()
    sys.exit(0)
