#!/usr/bin/env python3
"""The stability map: every stress case of :mod:`fesed.runs.stress_cases` over its parameter range, each run
under the detectors of :mod:`fesed.runs.stability` (NaN/Inf, overlap > 10 % d, speed above the scene-derived
bound, KSP / SNES divergence, eps_s above the cap, and the opt-in energy gain of DEM-only cases).

For each case and parameter: ``status`` "stable" (ran to the end, no fatal report), "caught" (stopped by
a detector; ``failure`` names the check, quantity, value, limit, location, step and time) or "error" (an
exception no detector explained: a bug to fix). The script fails (exit 1) if any row is "error", if a
"caught" row lacks a quantity or a step, or if any row holds a NaN/Inf number.

Writes one JSON document (``--json``, default benchmarks/results/stability_map.json) and a PNG grid of the
map (``--png``, default benchmarks/results/stability_map.png): one row per case family, one cell per
parameter value, green = stable, orange = caught (labelled with the check), red = error.

    .venv/bin/python benchmarks/stability_map.py [--quick] [--json PATH] [--png PATH]

--quick runs a subset (a minute or so); the full map takes a few minutes on the 2-core machine.
"""
from __future__ import annotations

import argparse
import json
import logging
import platform
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/: the shared figure_outputs
from figure_outputs import output_paths  # noqa: E402

import numba

from fesed.runs import stress_cases as sc

RESULTS = Path(__file__).resolve().parent / "results"


def families(quick: bool, les: bool = False) -> list[tuple[str, str, list]]:
    """(family label, parameter label, [(parameter value, callable)]) of the map; ``les``: with the 3D
    channel LES of benchmarks/fluid_channel_les.py at cell Courant numbers 0.2 ... 2."""
    def q(full, fast):
        return fast if quick else full

    fam = [
        ("DEM collision e=0.5 (dt = t_c/k)", "k",
         [(k, lambda k=k: sc.dem_collision(k)) for k in q([50, 20, 10, 5, 3, 2, 1.5], [50, 10, 5, 2])]),
        ("DEM bed e=0.01, predicted dashpot velocity (default)", "k",
         [(k, lambda k=k: sc.dem_bed(k)) for k in q([50, 20, 15, 10, 5, 3, 2], [50, 10, 5])]),
        ("DEM bed e=0.01, half-step dashpot velocity (LAMMPS)", "k",
         [(k, lambda k=k: sc.dem_bed(k, predict_velocity=False)) for k in q([50, 20, 15, 10, 5, 3, 2],
                                                                              [50, 10, 5])]),
        ("overlapping start (overlap / d), checked every step", "overlap/d",
         [(f, lambda f=f: sc.dem_overlap_start(f)) for f in q([0.05, 0.1, 0.2, 0.5], [0.05, 0.5])]),
        ("overlapping start, checked every 100 steps (a scene's 1 %)", "overlap/d",
         [(f, lambda f=f: sc.dem_overlap_start(f, every=100)) for f in q([0.05, 0.2, 0.5], [0.5])]),
        ("grain shot at a frozen bed (m/s)", "speed",
         [(v, lambda v=v: sc.dem_shot(v)) for v in q([0.1, 0.5, 1.0, 1.5, 2.0, 5.0], [0.1, 2.0, 5.0])]),
    ]
    for dt in q([2e-4, 1e-3], [2e-4, 1e-3]):
        fam.append((f"grain in water, rho_s/rho_f (dt_f = {dt:g} s)", "ratio",
                    [(r, lambda r=r, dt=dt: sc.coupled_density(r, fluid_dt=dt, t_end=0.04))
                     for r in q([0.1, 0.5, 1.0, 2.65, 20.0], [0.1, 20.0])]))
    fam.append(("high Re_p grain (d in mm)", "d",
                [(d * 1e3, lambda d=d: sc.coupled_high_re(d, t_end=0.15))
                 for d in q([1e-3, 3e-3, 6e-3], [3e-3])]))
    for eps in q([0.48, 0.36], [0.36]):
        for imp in (False, True):
            kind = "implicit" if imp else "explicit"
            fam.append((f"packed bed eps_f {eps}, {kind} drag (dt_f in ms)", "dt_f",
                        [(dt * 1e3, lambda eps=eps, dt=dt, imp=imp: sc.coupled_dense(eps, dt, imp))
                         for dt in q([2e-3, 2e-2, 5e-2], [2e-2, 5e-2])]))
    for conv in q(["newton", "implicit", "explicit"], ["newton", "explicit"]):
        fam.append((f"2D VANS channel, {conv} convection (cell Courant)", "CFL",
                    [(c, lambda c=c, conv=conv: sc.fluid_cfl(c, conv))
                     for c in q([0.5, 1, 2, 5, 10], [1, 10])]))
    fam.append(("KSP limited to 1 iteration", "solve",
                [(w, lambda w=w: sc.forced_ksp_divergence(w)) for w in ("averaging", "column")]))
    fam.append(("eps_s above a cap of 0.4 (packed bed 0.64)", "cap", [(0.4, lambda: sc.eps_s_over_cap(0.4))]))
    if les:
        from fluid_channel_les import les_cfl_case

        for scheme, cell, damping in (("fractional-step", "hexahedron", "none"),
                                      ("fractional-step", "hexahedron", "van-driest"),
                                      ("fractional-step", "tetrahedron", "none"), ("ipcs", "tetrahedron", "none")):
            extra = ", van Driest" if damping != "none" else ""
            fam.append((f"3D channel LES Re_tau 180, kEqn{extra}, {scheme}, {cell[:-2]}a (cell Courant)", "CFL",
                        [(c, lambda c=c, sch=scheme, ce=cell, wd=damping:
                          les_cfl_case(c, scheme=sch, cell=ce, wall_damping=wd))
                         for c in q([0.2, 0.3, 0.4, 0.5, 1.0, 1.5, 2.0], [0.2, 2.0])]))
        # the grid of the committed turbulent state (tests/fluid/test_les_turbulent_state.py), 1 delta/u_tau
        fam.append(("3D channel LES Re_tau 180, kEqn, fractional-step, 16 x 12 x 12 hexahedra, 1 delta/u_tau "
                    "(cell Courant)", "CFL",
                    [(c, lambda c=c: les_cfl_case(c, scheme="fractional-step", cell="hexahedron",
                                                  grid=(16, 12, 12), t_end=1.0))
                     for c in q([0.2, 0.3, 0.4, 0.5, 1.0, 1.5, 2.0], [0.3])]))
    return fam


def check_rows(rows: list[dict]) -> list[str]:
    """Problems that make the map invalid (see the module docstring)."""
    out = []
    for r in rows:
        name = f"{r['family']} @ {r['value']}"
        if r["status"] == "error":
            out.append(f"{name}: error {r['error']}")
        if r["status"] == "caught":
            f = r["failure"]
            if not f or not f.get("quantity") or f.get("step") is None:
                out.append(f"{name}: caught without quantity/step: {f}")
        if sc.any_nan(r):
            out.append(f"{name}: NaN/Inf number in the row")
    return out


def plot(rows: list[dict], fams: list, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"stable": "#4caf50", "caught": "#ff9800", "error": "#e53935"}
    width = max(len(v) for _, _, v in fams)
    fig, ax = plt.subplots(figsize=(2.0 + 1.55 * width, 0.55 * len(fams) + 1.2))
    for i, (label, plabel, values) in enumerate(fams):
        y = len(fams) - 1 - i
        fam_rows = [r for r in rows if r["family"] == label]
        for j, r in enumerate(fam_rows):
            ax.add_patch(plt.Rectangle((j, y), 0.95, 0.9, color=colors[r["status"]]))
            check = r["failure"]["check"] if r["failure"] else ("event: " + r["events"][0]["check"]
                                                                if r["events"] else "")
            ax.text(j + 0.47, y + 0.6, f"{plabel} {r['value']:g}" if isinstance(r["value"], (int, float))
                    else f"{r['value']}", ha="center", va="center", fontsize=7)
            ax.text(j + 0.47, y + 0.25, check, ha="center", va="center", fontsize=6.5)
        ax.text(-0.1, y + 0.45, label, ha="right", va="center", fontsize=7.5)
    ax.set_xlim(0, width)
    ax.set_ylim(0, len(fams))
    ax.axis("off")
    ax.set_title("fesed stability map: green stable, orange caught (by the named check), red error",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a subset of the map")
    ap.add_argument("--les", action="store_true",
                    help="add the 3D channel LES (benchmarks/fluid_channel_les.py) at CFL 0.2-2")
    ap.add_argument("--les-only", action="store_true", help="the 3D channel LES family alone")
    ap.add_argument("--json", default=str(RESULTS / "stability_map.json"))
    ap.add_argument("--png", type=Path, default=None, help="the figure (default: beside the JSON, .png)")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    output_paths(args)
    logging.getLogger().setLevel(logging.WARNING)
    warnings.simplefilter("ignore")
    numba.set_num_threads(1)
    fams = families(args.quick, les=args.les or args.les_only)
    if args.les_only:
        fams = [f for f in fams if f[0].startswith("3D channel LES")]
    rows = []
    t0 = time.perf_counter()
    for label, plabel, values in fams:
        for value, fn in values:
            r = fn()
            r.update(family=label, parameter=plabel, value=value)
            rows.append(r)
            f = r["failure"]
            print(f"{label:60s} {plabel} {value!s:>9}: {r['status']:7s} "
                  f"{(f or {}).get('message', '')[:110]}", flush=True)
    problems = check_rows(rows)
    out = {"benchmark": "stability_map", "quick": args.quick, "machine": platform.machine(),
           "python": platform.python_version(), "numba_threads": 1, "wall_s": time.perf_counter() - t0,
           "summary": {s: sum(r["status"] == s for r in rows) for s in ("stable", "caught", "error")},
           "problems": problems, "rows": rows}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1, allow_nan=False) + "\n")
    plot(rows, fams, Path(args.png))
    print(json.dumps(out["summary"]), f"wall {out['wall_s']:.0f} s; {args.json}, {args.png}")
    for p in problems:
        print("PROBLEM:", p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
