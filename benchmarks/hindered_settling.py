#!/usr/bin/env python3
"""Hindered settling of a uniform suspension against eps_f: fesed, the drag law's own Garside & Al-Dibouni
prediction, and Richardson & Zaki (issue 4).

Each point is the periodic-box suspension of tests/coupled/test_coupled_validation.py
(``fesed.coupling.build.periodic_suspension``: 4 x 8 x 4 = 128 sand grains, d = 0.27 mm, rho_s = 2650 kg/m^3,
water, no walls, zero net volume flux, Syamlal-O'Brien drag, averaging bandwidth 6 d) at one eps_s, run for
``--t-end`` (0.06 s, about 10 single-grain response times); the statistic is the median over the steps
from t_end / 3 on (the start transient is over in ~5 ms), with the 10-90 % quantiles as error bars. Steps
with a grain outside the column are left out (``steps_with_grains_outside``): the 1DV column's locator
is not periodic in y, so a grain that has settled through y = 0 and is not yet wrapped by the DEM (it wraps
at neighbour-list rebuilds) is not deposited; eps_f then rises by its share and the slip jumps (+75 % for
a step at eps_s = 0.45) and relaxes again over a few ms. With zero net flux v_f = -eps_s v_s / eps_f, so
the slip is w = v_f - v_s = -v_s / eps_f, and the grains settle through the box at U = -v_s = eps_f w (the
batch-settling velocity Richardson & Zaki correlate). Plotted against eps_f, both over the single-grain
terminal velocity w_t of the same law (``settling_velocity``, eps_f = 1):

- fesed: w / w_t (left) and U / w_t (right) of the run;
- drag law: Syamlal & O'Brien build their law on Garside & Al-Dibouni (1977), so its own prediction is
  w / w_t = V_r = (A + 0.06 Re_t B) / (1 + 0.06 Re_t), A = eps_f^4.14, B = c1 eps_f^1.28 (eps_f <= 0.85) or
  eps_f^d1 (c1 = 0.8, d1 = 2.65), Re_t = rho_f d w_t / mu_f; ``settling_velocity(eps_f=...)`` of the law is
  checked against this closed form (``law_vs_closed_form_max_rel``);
- Richardson & Zaki (1954): U / U_t = eps_f^n, i.e. w / w_t = eps_f^(n - 1), with n from the Garside &
  Al-Dibouni / Rowe correlation at Re_t, n = (5.1 + 0.27 Re_t^0.9) / (1 + 0.1 Re_t^0.9).

Writes benchmarks/results/hindered_settling.json and .png (about 20 s: one second per suspension).

    .venv/bin/python benchmarks/hindered_settling.py [--eps-s 0.02,0.05,...] [--t-end 0.06] [--json P]
        [--png P]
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

import numpy as np

from fesed.closures import drag_law, settling_velocity
from fesed.coupling.build import periodic_suspension

D, RHO_S, RHO_F, MU = 0.27e-3, 2650.0, 1000.0, 1.0e-3
LAW = "syamlal-obrien"
RESULTS = Path(__file__).parent / "results"
EPS_S = (0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5)


def rz_exponent(re_t: float) -> float:
    """Richardson-Zaki n from Garside & Al-Dibouni's (Rowe's) correlation [-]."""
    r = re_t**0.9
    return (5.1 + 0.27 * r) / (1.0 + 0.1 * r)


def garside_al_dibouni(eps_f, re_t: float, c1: float, d1: float):
    """V_r = w / w_t of Garside & Al-Dibouni in Syamlal & O'Brien's (interstitial-slip) form [-]."""
    eps_f = np.asarray(eps_f, dtype=float)
    a = eps_f**4.14
    b = np.where(eps_f <= 0.85, c1 * eps_f**1.28, eps_f**d1)
    x = 0.06 * re_t
    return (a + x * b) / (1.0 + x)


def run(eps_s: float, t_end: float) -> dict:
    """One suspension: the median slip and batch-settling velocity over the steps from t_end / 3 on with
    every grain inside the column, and their 10 and 90 % quantiles."""
    sim = periodic_suspension(eps_s, d=D, rho_s=RHO_S)
    v, t, out = [], [], []
    t0 = time.perf_counter()
    sim.run(until=t_end, callback=lambda s: (v.append(float(s.dem.v[:, 1].mean())), t.append(s.t),
                                             out.append(int(s.n_outside))))
    wall = time.perf_counter() - t0
    v, t, out = np.array(v), np.array(t), np.array(out)
    window = t >= t_end / 3.0
    used = window & (out == 0)
    eps_f = 1.0 - eps_s
    settling = -v[used]
    q10, q50, q90 = np.quantile(settling, [0.1, 0.5, 0.9])
    e = sim.fields.eps_f.x.array
    return {"eps_s": eps_s, "eps_f": eps_f, "n_grains": int(sim.dem.n),
            "eps_f_field_mean_end": float(e.mean()), "eps_f_field_spread_end": float(e.max() - e.min()),
            "settling_m_s": float(q50), "settling_q10_q90_m_s": [float(q10), float(q90)],
            "slip_m_s": float(q50 / eps_f), "slip_q10_q90_m_s": [float(q10 / eps_f), float(q90 / eps_f)],
            "coupling_steps": len(v), "steps_used": int(used.sum()),
            "steps_with_grains_outside": int(np.count_nonzero(window & (out > 0))), "wall_s": wall}


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w_t, n = result["w_t_m_s"], result["rz_n"]
    rows = result["runs"]
    ef = np.array([r["eps_f"] for r in rows])
    curve = result["curves"]
    e = np.array(curve["eps_f"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    law = np.array(curve["law_slip"])
    panels = ((axes[0], "slip_m_s", law, e ** (n - 1.0), r"slip $w / w_t$"),
              (axes[1], "settling_m_s", e * law, e**n, r"settling $U / w_t = \epsilon_f w / w_t$"))
    for ax, key, law_y, rz_y, label in panels:
        ax.plot(e, law_y, "-", color="C0", label="drag law: Garside & Al-Dibouni (Syamlal-O'Brien $V_r$)")
        ax.plot(e, rz_y, "--", color="C3", label=f"Richardson & Zaki, n = {n:.3f}")
        y = np.array([r[key] for r in rows]) / w_t
        band = np.array([r[key.replace("_m_s", "_q10_q90_m_s")] for r in rows]).T / w_t
        ax.errorbar(ef, y, yerr=np.abs(band - y), fmt="o", color="k", ms=4, capsize=2,
                    label="fesed (periodic box; median, 10-90 %)")
        ax.set_xlabel(r"$\epsilon_f$")
        ax.set_ylabel(label)
        ax.set_xlim(0.45, 1.0)
        ax.set_ylim(0.0, 1.05)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper left")
    fig.suptitle(f"Hindered settling, d = {1e3 * D:g} mm sand in water: $w_t$ = {100 * w_t:.3f} cm/s, "
                 f"Re$_t$ = {result['re_t']:.2f}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--eps-s", default=",".join(f"{e:g}" for e in EPS_S),
                    help="solid fractions, comma separated")
    ap.add_argument("--t-end", type=float, default=0.06, help="run length per suspension [s]")
    ap.add_argument("--json", default=str(RESULTS / "hindered_settling.json"))
    ap.add_argument("--png", type=Path, default=None, help="the figure (default: beside the JSON, .png)")
    return ap


def main(argv=None) -> dict:
    ap = build_parser()
    args = ap.parse_args(argv)
    output_paths(args)
    logging.getLogger().setLevel(logging.WARNING)
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    law = drag_law(LAW)
    c1, d1 = law.constants()
    w_t = settling_velocity(LAW, D, RHO_S, rho_f=RHO_F, mu_f=MU)
    re_t = RHO_F * D * w_t / MU
    n = rz_exponent(re_t)
    runs = [run(float(e), args.t_end) for e in args.eps_s.split(",")]
    e = np.linspace(0.45, 1.0, 111)
    law_slip = np.array([settling_velocity(LAW, D, RHO_S, rho_f=RHO_F, mu_f=MU, eps_f=x) for x in e]) / w_t
    gad = garside_al_dibouni(e, re_t, c1, d1)
    for r in runs:
        f = r["eps_f"]
        r["law_slip_m_s"] = settling_velocity(LAW, D, RHO_S, rho_f=RHO_F, mu_f=MU, eps_f=f)
        r["rz_slip_m_s"] = w_t * f ** (n - 1.0)
        r["slip_vs_law"] = r["slip_m_s"] / r["law_slip_m_s"] - 1.0
        r["slip_vs_rz"] = r["slip_m_s"] / r["rz_slip_m_s"] - 1.0
    result = {
        "benchmark": "hindered_settling", "drag": LAW, "d_m": D, "rho_s": RHO_S, "rho_f": RHO_F, "mu_f": MU,
        "layers": [4, 8, 4], "bandwidth_over_d": 6.0, "t_end_s": args.t_end,
        "statistic": "median (10, 90 % quantiles) over the steps with t >= t_end / 3, no grain outside",
        "w_t_m_s": w_t, "re_t": re_t, "rz_n": n, "c1": c1, "d1": d1,
        "law_vs_closed_form_max_rel": float(np.max(np.abs(law_slip / gad - 1.0))),
        "max_abs_slip_vs_law": max(abs(r["slip_vs_law"]) for r in runs),
        "max_abs_slip_vs_rz": max(abs(r["slip_vs_rz"]) for r in runs),
        "runs": runs,
        "curves": {"eps_f": e.tolist(), "law_slip": law_slip.tolist(), "rz_slip": (e ** (n - 1.0)).tolist()},
        "machine": platform.machine(), "python": platform.python_version(),
    }
    result["wall_s"] = time.perf_counter() - t0
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=1) + "\n")
    plot(result, Path(args.png))
    for r in runs:
        print(f"eps_s {r['eps_s']:.2f}: w/w_t fesed {r['slip_m_s'] / w_t:.4f}, "
              f"law {r['law_slip_m_s'] / w_t:.4f} ({100 * r['slip_vs_law']:+.2f} %), "
              f"RZ {r['rz_slip_m_s'] / w_t:.4f} ({100 * r['slip_vs_rz']:+.2f} %)")
    print(f"w_t {w_t:.5f} m/s, Re_t {re_t:.3f}, n {n:.3f}; wrote {args.json}, {args.png} "
          f"({result['wall_s']:.0f} s)")
    return result


if __name__ == "__main__":
    main()
