"""Plots of fluid runs (matplotlib, Agg backend; written as PNG).

Figures are made with ``matplotlib.figure.Figure`` and the Agg canvas directly, so nothing here touches
pyplot's global state or needs a display.

- :func:`plot_stokes_layer`: computed against analytic velocity profiles at the phases t/T = 0, 1/8, ...,
  7/8 of the last period, and their difference relative to the free-stream amplitude;
- :func:`plot_wall_units`: the final mean profile of a pressure-driven channel in wall units (U+ against
  y+), with the viscous and log laws and, if given, the Moser-Kim-Mansour DNS;
- :func:`plot_profiles`: u_x(y) at a few output times (any other scene);
- coupled runs: :func:`plot_settling` (a settling grain against its drag law and ODE) and
  :func:`plot_bed` (eps_s profiles and pressure drop over buoyant weight of a fluidized bed).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

#: t/T of the profile panels of the fluid-only plots (eighths of the wave period)
WAVE_PLOT_PHASES = tuple(k / 8 for k in range(8))


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def phase_indices(t: np.ndarray, period: float, t0: float = 0.0,
                  phases=WAVE_PLOT_PHASES) -> list[tuple[float, int]]:
    """(phase, output index) of the outputs nearest t/T = phase in the last full period of ``t``.

    The last period ends at the last output; where the run is shorter than a period, the phases from the
    first output on. An output more than half an output interval from its phase is left out.
    """
    t = np.asarray(t, dtype=float)
    if len(t) == 0:
        return []
    step = float(np.median(np.diff(t))) if len(t) > 1 else period
    start = t[-1] - period
    start = t0 + period * np.ceil((start - t0) / period - 1e-9)  # a whole number of periods after t0
    if start < t[0] - 1e-9 * period:
        start = t0 + period * np.floor((t[0] - t0) / period + 1e-9)
    out = []
    for ph in phases:
        target = start + ph * period
        i = int(np.argmin(np.abs(t - target)))
        if abs(t[i] - target) <= 0.5 * step + 1e-9 * period and i not in [j for _, j in out]:
            out.append((ph, i))
    return out


def plot_stokes_layer(
    profiles: dict,
    info: dict,
    path: str | Path,
    *,
    title: str = "",
    phases=WAVE_PLOT_PHASES,
    depth_in_deltas: float = 7.0,
) -> Path:
    """Computed (markers) and analytic (lines) u_x(y) at the phases of the last period, and the error.

    ``profiles``: y, t, ux, ux_analytic (as in summary.json); ``info``: the summary's
    ``measurements.stokes_layer`` (period, u1, u2, nu, height, t0, amplitude, stokes_thickness).
    The heights shown are the bed region, 0 < y < ``depth_in_deltas`` Stokes thicknesses (above it
    u_x is the free stream).
    """
    from fesed.column.reference import stokes_layer

    y, t = np.asarray(profiles["y"]), np.asarray(profiles["t"])
    ux, ua = np.asarray(profiles["ux"]), np.asarray(profiles["ux_analytic"])
    T, amp, delta = info["period"], info["amplitude"], info["stokes_thickness"]
    kw = {"nu": info["nu"], "H": info["height"], "u1": info["u1"], "u2": info["u2"], "period": T}
    ymax = min(info["height"], depth_in_deltas * delta)
    yf = np.linspace(0.0, ymax, 400)
    shown = y <= ymax
    chosen = phase_indices(t, T, info.get("t0", 0.0), phases)

    fig = Figure(figsize=(11.0, 5.6))
    ax_u, ax_e = fig.subplots(1, 2, sharey=True, gridspec_kw={"width_ratios": [1.6, 1.0]})
    palette = matplotlib.colormaps["tab10"].colors
    colours = [palette[k % len(palette)] for k in range(len(chosen))]
    for (ph, i), c in zip(chosen, colours):
        ax_u.plot(stokes_layer(yf, t[i], **kw), 1e3 * yf, "-", color=c, lw=1.6)
        ax_u.plot(ux[i, shown], 1e3 * y[shown], "o", color=c, ms=4.5, mfc="none", mew=1.2)
        ax_e.plot(100.0 * (ux[i, shown] - ua[i, shown]) / amp, 1e3 * y[shown], "o-", color=c, ms=3.5, lw=1.0)
    ax_u.set_xlabel("streamwise velocity $u_x$ [m/s]")
    ax_u.set_ylabel("height above the bed $y$ [mm]")
    ax_u.set_ylim(0.0, 1e3 * ymax)
    ax_u.axvline(0.0, color="0.7", lw=0.8, zorder=0)
    ax_u.grid(alpha=0.3)
    handles = [
        Line2D([], [], color=c, lw=2.5, label=f"t/T = {ph:.3g}") for (ph, _), c in zip(chosen, colours)
    ]
    handles += [
        Line2D([], [], color="k", lw=1.6, label="analytic"),
        Line2D([], [], color="k", marker="o", ls="none", mfc="none", label="computed"),
    ]
    fig.legend(
        handles=handles,
        loc="lower center",
        ncol=len(handles) // 2 + len(handles) % 2,
        fontsize=9,
        frameon=False,
    )
    ax_u.set_title(
        f"last period, t = {t[chosen[0][1]]:.4g} .. {t[chosen[-1][1]]:.4g} s" if chosen else "", fontsize=10
    )
    ax_e.set_xlabel("$(u_x - u_{analytic})$ / max$|u_\\infty|$ [%]")
    ax_e.axvline(0.0, color="0.5", lw=0.8)
    ax_e.grid(alpha=0.3)
    ax_e.xaxis.set_major_locator(MaxNLocator(5))
    err = info.get("max_error")
    ax_e.set_title(
        f"max error over all outputs and heights: {100 * err:.3g} %" if err is not None else "", fontsize=10
    )
    ax_u.axhline(1e3 * delta, color="0.5", ls=":", lw=1.0)
    ax_u.annotate(
        f"Stokes thickness $\\delta$ = {1e3 * delta:.3g} mm",
        (ax_u.get_xlim()[0], 1e3 * delta),
        xytext=(4, 2),
        textcoords="offset points",
        ha="left",
        va="bottom",
        fontsize=8.5,
        color="0.35",
        bbox={"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1.0},
    )
    fig.suptitle(
        f"{title}\nu1 = {info['u1']:.4g} m/s, u2 = {info['u2']:.4g} m/s, T = {T:.4g} s, "
        f"nu = {info['nu']:.3g} m$^2$/s, depth {1e3 * info['height']:.4g} mm",
        fontsize=11,
    )
    fig.tight_layout(rect=(0.0, 0.09, 1.0, 1.0))
    return _save(fig, path)


def plot_wall_units(
    profiles: dict,
    u_tau: float,
    nu: float,
    path: str | Path,
    *,
    title: str = "",
    height: float | None = None,
    mkm: dict | None = None,
    kappa: float = 0.41,
    B: float = 5.2,
) -> Path:
    """U+ = u_x / u_tau against y+ = y u_tau / nu of the last output (semi-log), with the laws of the wall
    and, if given, the MKM DNS (dict with y_plus and U_plus as from fesed.column.read_mkm_channel)."""
    y, ux = np.asarray(profiles["y"]), np.asarray(profiles["ux"])
    y_plus, u_plus = y * u_tau / nu, ux[-1] / u_tau
    fig = Figure(figsize=(7.5, 5.2))
    ax = fig.subplots()
    yp = np.geomspace(max(y_plus.min(), 1e-2), y_plus.max(), 200)
    ax.semilogx(yp[yp < 15], yp[yp < 15], ":", color="0.5", label="$U^+ = y^+$")
    ax.semilogx(
        yp[yp > 10],
        np.log(yp[yp > 10]) / kappa + B,
        "--",
        color="0.5",
        label=f"log law, $\\kappa$ = {kappa}, B = {B}",
    )
    if mkm is not None:
        ax.semilogx(mkm["y_plus"], mkm["U_plus"], "k-", lw=1.8, label="DNS, Moser, Kim & Mansour (1999)")
    ax.semilogx(
        y_plus,
        u_plus,
        "o",
        color="tab:red",
        ms=4,
        mfc="none",
        label=f"computed, t = {profiles['t'][-1]:.4g} s",
    )
    ax.set_xlabel("$y^+ = y u_\\tau / \\nu$")
    ax.set_ylabel("$U^+ = u_x / u_\\tau$")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=9)
    re_tau = f", Re$_\\tau$ = {u_tau * height / nu:.4g}" if height else ""
    ax.set_title(f"{title}\n$u_\\tau$ = {u_tau:.4g} m/s{re_tau}, last output", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_profiles(profiles: dict, path: str | Path, *, title: str = "", n_curves: int = 6) -> Path:
    """u_x(y) at up to ``n_curves`` output times spread over the run."""
    y, t, ux = np.asarray(profiles["y"]), np.asarray(profiles["t"]), np.asarray(profiles["ux"])
    fig = Figure(figsize=(6.5, 5.2))
    ax = fig.subplots()
    for i in np.unique(np.linspace(0, len(t) - 1, min(n_curves, len(t))).round().astype(int)):
        ax.plot(ux[i], 1e3 * y, ".-", label=f"t = {t[i]:.4g} s")
    ax.set_xlabel("streamwise velocity $u_x$ [m/s]")
    ax.set_ylabel("height above the bed $y$ [mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_settling(t, w, path: str | Path, *, w_terminal: float, t_ode=None, w_ode=None, law: str = "",
                  diameter: float | None = None, title: str = "") -> Path:
    """A settling grain: its downward velocity w(t) [m/s] (markers), the drag law's terminal velocity
    (dashed) and, if given, the ODE solution of the same law from rest (line); with the relative
    difference to the ODE in a lower panel."""
    t, w = np.asarray(t, dtype=float), np.asarray(w, dtype=float)
    fig = Figure(figsize=(7.5, 6.2))
    ax, ax_e = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1.0]})
    if t_ode is not None and w_ode is not None:
        ax.plot(1e3 * np.asarray(t_ode), 1e3 * np.asarray(w_ode), "-", color="0.2", lw=1.6,
                label=f"ODE, m dw/dt = (rho_s - rho_f) V g - K(w) w ({law})")
        ref = np.interp(t, t_ode, w_ode)
        ok = ref > 1e-3 * abs(w_terminal)
        ax_e.plot(1e3 * t[ok], 100.0 * (w[ok] / ref[ok] - 1.0), "o-", color="tab:red", ms=3, lw=1.0)
    ax.plot(1e3 * t, 1e3 * w, "o", color="tab:red", ms=3.5, mfc="none", label="computed (CFD-DEM)")
    ax.axhline(1e3 * w_terminal, color="tab:blue", ls="--", lw=1.2,
               label=f"terminal velocity of the drag law, {1e3 * w_terminal:.4g} mm/s")
    ax.set_ylabel("settling velocity $w$ [mm/s]")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    d = f", d = {1e3 * diameter:.3g} mm" if diameter else ""
    ax.set_title(f"{title}{d}", fontsize=10)
    ax_e.axhline(0.0, color="0.5", lw=0.8)
    ax_e.set_xlabel("time $t$ [ms]")
    ax_e.set_ylabel("w / w_ODE - 1 [%]")
    ax_e.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def plot_bed(profiles: dict, history: dict, path: str | Path, *, weight: float, title: str = "",
             n_curves: int = 5) -> Path:
    """A fluidized bed: eps_s(y) at up to ``n_curves`` output times (left) and the pressure drop across
    the column over the buoyant weight of the bed per unit area against time (right).

    ``profiles``: y, t, eps_s (as in summary.json); ``history``: t [s] and dp [Pa]; ``weight`` [Pa]."""
    y, t, eps = np.asarray(profiles["y"]), np.asarray(profiles["t"]), np.asarray(profiles["eps_s"])
    fig = Figure(figsize=(11.0, 5.2))
    ax_p, ax_h = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.4]})
    have = [i for i in range(len(t)) if np.any(eps[i] > 0.0)]  # none before the first averaging
    if have:
        picks = np.unique(np.linspace(0, len(have) - 1, min(n_curves, len(have))).round().astype(int))
        for i in (have[k] for k in picks):
            ax_p.plot(eps[i], 1e3 * y, ".-", ms=3, label=f"t = {t[i]:.4g} s")
    ax_p.set_xlabel(r"solid fraction $\epsilon_s$")
    ax_p.set_ylabel("height $y$ [mm]")
    ax_p.set_xlim(left=0.0)
    ax_p.grid(alpha=0.3)
    ax_p.legend(fontsize=8)
    ht, dp = np.asarray(history.get("t", []), dtype=float), np.asarray(history.get("dp", []), dtype=float)
    if len(ht) and weight:
        ax_h.plot(ht, dp / weight, "-", color="tab:red", lw=1.4, label="computed pressure drop")
    ax_h.axhline(1.0, color="0.2", ls="--", lw=1.2, label=f"buoyant weight per area, {weight:.4g} Pa")
    ax_h.axhspan(0.98, 1.02, color="0.85", zorder=0, label="+-2 %")
    ax_h.set_xlabel("time $t$ [s]")
    ax_h.set_ylabel(r"$\Delta p$ / (buoyant weight / area)")
    ax_h.grid(alpha=0.3)
    ax_h.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
