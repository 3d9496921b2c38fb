r"""Sheet-flow outputs of a coupled run: transport rate, phase-averaged profiles and the granular
micromechanics of the seed paper's section 4 and appendix (O'Donoghue & Wright oscillatory sheet flow).

::

    rec = SheetFlowRecorder(sim, out_dir, period=5.0, y_bed=y_top_of_bed, diameter=0.27e-3)
    sim.run(until=3 * 5.0, callback=lambda s: rec.after_step())
    summary.update(rec.finish())          # transport, sheetflow, plots

Definitions (SI units throughout; heights in the files are the paper's y = height - y_bed, 0 the top of the
initial bed, unless a name says ``_abs``):

- sediment flux phi = eps_s U_f,x (section 4.1, the experiments' definition) and the particle version
  eps_s U_s,x (the averaged V_p u_p,x: its column integral is sum_p V_p u_p,x / A exactly);
- transport rate (eq. 14) q = int phi dy from the domain bottom (the paper's choice: the flux in the bottom
  layers is negligible) to the sheet-flow height y_s [m^2/s];
- y_s (:func:`sheet_flow_height`): scanning upward from the height of the largest eps_s (inside the dense
  bed; below lie only the frozen bottom layers and the wall), the first height where eps_s drops below
  0.08 (linear between the P1 nodes, on which eps_s is linear: exact); the domain bottom if eps_s < 0.08
  everywhere, the column top if it never drops;
- the integrals (:func:`integrate_product`) are exact for eps_s in P1 and U_f,x in P2 on the same cells
  (Simpson's rule on every cell and on the partial cell below y_s: the product is a cubic);
- net transport rate: the mean of q over each whole period [k T, (k+1) T], k >= spin_up_periods (absolute
  time, the phase of eq. 12), by the trapezoid rule on the samples (exact for a trigonometric polynomial of
  degree < samples per period); then the mean of those per-period rates (null until one such period has
  been simulated), their spread (sample standard deviation);
- phases: the coupling step nearest t = (k + phase) T in each period k (:class:`PhasePicker`); profiles
  and micromechanics averaged over the periods k >= spin_up_periods, or, while there are none, the
  first captured period's, flagged ``spin_up_only``. A recorder built before the first step also captures
  the initial state (t = t0) as a time-series sample and, if t0 is at a requested phase, a phase capture
  (the settled bed at t/T = 0), the averaged fields computed from the grains then;
- fields: the coupling step's averaged fields (``sim.fields``: grain positions at the step's start) and the
  fluid velocity at its end; so eps_s lags U_f by one fluid step (dt_f = T/200 for the paper's waves);
- micromechanics (:func:`micro_quantities`), per grain: Voronoi volume fraction (the tessellation of all
  grains, frozen ones included, periodic in x and z, bounded by the domain walls; ``fesed.sheetflow.voronoi``),
  coordination number (contacts with positive overlap, frozen partners included) and, per contact, the
  normal force over m g (``fesed.sheetflow.micromechanics``). Statistics (eq. A.1-A.2 profiles, PDFs, CN against
  Voronoi fraction) are of the mobile grains and of the contacts with at least one mobile grain; the
  profiles are on the paper's 1 x 30 x 1 grid of cells of height d starting at the domain bottom, b = 4 d,
  kernel-weighted means, blank where the same kernel's solid fraction is below 0.005 (above the grains);
  the PDFs pool every grain of the captures used, the profiles are the mean of the captures'. The
  sheet-flow layer's grains (:func:`sheet_layer_cn`): those below y_s moving at >= 0.1 x the column-top
  speed of the instant. g = |gravity| (9.81 m/s^2 where the DEM has none).

Restarts: :meth:`SheetFlowRecorder.get_state` / :meth:`~SheetFlowRecorder.set_state` carry everything
gathered (samples, phase captures and sums, pooled micromechanics, the phases already taken, the next
sample time) through a checkpoint, so a run interrupted and restarted (``restoring=True``, then
``set_state``) writes the transport.csv, profiles and micromechanics of the uninterrupted run. Without
that state (a checkpoint of an older fesed), a recorder built at t > 0 keeps the rows of the folder's
transport.csv from before t, so q(t) and the net rate span the whole run; the phase captures restart empty
(a warning).

MPI (a slab-decomposed DEM, the 1DV column on every rank): the fields are the same on every rank, sums over
grains (the grains' own transport rate) are allreduced, the micromechanics work on the grains and contacts
gathered to rank 0 (Voronoi there), and rank 0 writes the files.

Files (in out_dir): ``transport.csv`` (rows appended as the run goes, rewritten by :meth:`finish`),
``profiles.npz`` / ``profiles.csv``, ``micro_<phase>.npz`` (the last capture used: positions, radii,
contacts, per-grain values; and the pooled values, profiles and PDFs), ``force_network_<phase>.vtu`` and
``force_network.pvd``, ``sheetflow.json`` (what :meth:`finish` returns) and the PNG figures 2-9
(``fesed.sheetflow.plots``, from the saved files, so ``fesed report`` redraws the same ones).
"""
from __future__ import annotations

import csv
import json
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from fesed import parallel

EPS_S_SHEET = 0.08          # eps_s at the top of the sheet-flow layer (section 4.1) [-]
PHASES = (0.0, 0.21, 0.5, 0.71)
MICRO_CELLS = 30            # vertical cells of the post-processing grid (appendix A.3) [-]
BANDWIDTH_D = 4.0           # b / d of eq. A.2 [-]
G_DEFAULT = 9.81            # [m/s^2]
VORONOI_BINS = np.linspace(0.0, 1.0, 101)
CN_BINS = np.arange(-0.5, 16.5, 1.0)
FN_BINS = np.linspace(0.0, 50.0, 201)          # F_n / (m g): bins of 0.25
FN_TOTAL_BINS = np.logspace(-2.0, 3.0, 51)     # sum |F_n| / (m g) per grain: 10 bins per decade
CN_VORONOI_BINS = np.linspace(0.0, 0.75, 31)
MOVING_FRACTION = 0.1      # a grain of the sheet-flow layer moves at >= this x the column-top speed [-]
EPS_S_PROFILE = 0.005       # below this kernel eps_s a micromechanics profile is left blank [-]
TRANSPORT_COLUMNS = ("t_s", "t_over_T", "q_fluid_m2_s", "q_particle_m2_s", "y_s_m", "u_top_m_s",
                     "u_eq12_m_s", "q_grains_m2_s")


def phase_tag(phase: float) -> str:
    """The file-name tag of a phase t/T: two decimals ("0.21"), three where two would round it."""
    return f"{phase:.2f}" if abs(round(phase, 2) - phase) < 1e-9 else f"{phase:.3f}"


# ---- transport ---------------------------------------------------------------------------------------
def sheet_flow_height(y: np.ndarray, eps_s: np.ndarray, threshold: float = EPS_S_SHEET) -> float:
    """y_s [m]: from the height of the largest eps_s upward, the first height where eps_s (P1 values at the
    sorted nodes y [m]) falls below ``threshold`` (module docstring); y[0] if eps_s < threshold
    everywhere, y[-1] if it never drops."""
    y, eps = np.asarray(y, dtype=float), np.asarray(eps_s, dtype=float)
    k0 = int(np.argmax(eps))
    if eps[k0] < threshold:
        return float(y[0])
    below = np.flatnonzero(eps[k0:] < threshold)
    if below.size == 0:
        return float(y[-1])
    k = k0 + int(below[0])
    e0, e1 = eps[k - 1], eps[k]
    return float(y[k - 1] + (e0 - threshold) / (e0 - e1) * (y[k] - y[k - 1]))


def integrate_product(y: np.ndarray, a: np.ndarray, y_top: float,
                      u: Callable[[np.ndarray], np.ndarray] | None = None) -> float:
    """int_{y[0]}^{y_top} a(y) u(y) dy: a piecewise linear through (y, a) (sorted nodes), u a vectorised
    function (None: 1). Simpson's rule on every cell (and on the part of the cell below y_top): exact for
    u of degree <= 2 on each cell (eq. 14 with eps_s in P1, U_f,x in P2)."""
    y, a = np.asarray(y, dtype=float), np.asarray(a, dtype=float)
    y_top = min(max(float(y_top), y[0]), y[-1])
    k = int(np.searchsorted(y, y_top, side="right"))        # nodes y[:k] <= y_top
    lo = y[: k - 1] if k >= 1 else y[:0]
    hi = y[1:k]
    if k < len(y) and y_top > y[k - 1]:
        lo, hi = np.append(lo, y[k - 1]), np.append(hi, y_top)
    if lo.size == 0:
        return 0.0
    mid = 0.5 * (lo + hi)
    pts = np.concatenate([lo, mid, hi])
    f = np.interp(pts, y, a) * (1.0 if u is None else np.asarray(u(pts), dtype=float))
    n = lo.size
    return float(np.sum((hi - lo) / 6.0 * (f[:n] + 4.0 * f[n:2 * n] + f[2 * n:])))


def period_rates(t, q, period: float, first: int = 0) -> list[tuple[int, float]]:
    """(k, (1/T) int_{kT}^{(k+1)T} q dt) for every whole period k >= first that the samples (t, q) cover
    (to half a median sample interval at each end; the ends by linear interpolation), trapezoid rule."""
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    if t.size < 2:
        return []
    tol = 0.5 * float(np.median(np.diff(t))) + 1e-9 * period
    out = []
    for k in range(max(first, int(math.floor((t[0] - tol) / period))), int(math.floor(t[-1] / period)) + 1):
        a, b = k * period, (k + 1) * period
        if k < first or t[0] > a + tol or t[-1] < b - tol:
            continue
        inner = (t > a) & (t < b)
        tt = np.concatenate([[a], t[inner], [b]])
        qq = np.concatenate([[np.interp(a, t, q)], q[inner], [np.interp(b, t, q)]])
        out.append((k, float(np.trapz(qq, tt) / period)))
    return out


def net_transport(t, q, period: float, spin_up_periods: int) -> dict:
    """Net transport rate [m^2/s] over the whole periods after spin-up (module docstring): ``net_rate``
    (None without one), ``periods_averaged``, ``per_period`` [{period, rate}], ``spread`` (sample std of
    the per-period rates, 0 for one period; None for none) and ``spread_rel`` (spread / |net_rate|)."""
    rates = period_rates(t, q, period, first=spin_up_periods)
    vals = np.array([r for _, r in rates])
    net = float(vals.mean()) if vals.size else None
    spread = (float(vals.std(ddof=1)) if vals.size > 1 else 0.0) if vals.size else None
    rel = spread / abs(net) if (net and spread is not None) else None
    return {"net_rate": net, "periods_averaged": int(vals.size),
            "per_period": [{"period": k, "rate": r} for k, r in rates], "spread": spread, "spread_rel": rel}


def fold_by_phase(t, q, period: float, bins: int = 100, first: int = 0):
    """(phase centres, mean q) of the samples with t >= first T, binned by t/T mod 1 into ``bins`` bins
    centred on k / bins; empty bins are NaN."""
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    keep = t >= first * period - 1e-9 * period
    ph = np.mod(t[keep] / period, 1.0)
    idx = np.mod(np.rint(ph * bins).astype(int), bins)
    counts = np.bincount(idx, minlength=bins)
    sums = np.bincount(idx, weights=q[keep], minlength=bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.arange(bins) / bins, np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def peak_and_trough(t, q, period: float, spin_up_periods: int) -> dict:
    """Phases t/T of the largest and smallest phase-folded q (periods after spin-up; all samples, flagged
    ``spin_up_only``, while none is whole), the values there [m^2/s]."""
    whole = bool(period_rates(t, q, period, first=spin_up_periods))
    ph, mean = fold_by_phase(t, q, period, first=spin_up_periods if whole else 0)
    if not np.isfinite(mean).any():
        return {"peak_phase": None, "peak_q": None, "trough_phase": None, "trough_q": None,
                "spin_up_only": not whole}
    i, j = int(np.nanargmax(mean)), int(np.nanargmin(mean))
    return {"peak_phase": float(ph[i]), "peak_q": float(mean[i]), "trough_phase": float(ph[j]),
            "trough_q": float(mean[j]), "spin_up_only": not whole}


# ---- phase picking -----------------------------------------------------------------------------------
class PhasePicker:
    """Which phases t/T (in [0, 1)) the step ending at t is nearest to, once per period.

    ``due(t)`` returns [(phase, k)]: the step with |t - (k + phase) T| <= dt/2 (the first one of a tie),
    each (phase, k) at most once.
    """

    def __init__(self, phases, period: float, dt: float):
        self.phases = tuple(float(p) for p in phases)
        if any(not 0.0 <= p < 1.0 for p in self.phases):
            raise ValueError(f"phases = {phases!r}: each t/T must be in [0, 1)")
        self.period, self.half = float(period), 0.5 * float(dt) * (1.0 + 1e-9)
        self.done: set[tuple[float, int]] = set()

    def due(self, t: float) -> list[tuple[float, int]]:
        out = []
        for p in self.phases:
            k = int(round(t / self.period - p))
            if abs(t - (k + p) * self.period) <= self.half and (p, k) not in self.done:
                self.done.add((p, k))
                out.append((p, k))
        return out


# ---- fields of the column ----------------------------------------------------------------------------
@dataclass
class ColumnProfiles:
    """Horizontally averaged fields at one instant: nodes y [m] (sorted, absolute), eps_s [-] and eps_s
    U_s,x [m/s] there (P1), and ``velocity(y)``: U_f,x [m/s] at any heights."""

    y: np.ndarray
    eps_s: np.ndarray
    flux_x: np.ndarray
    velocity: Callable[[np.ndarray], np.ndarray]


def _p1_nodes(func):
    """(heights, values (n, bs)) of a P1 Function on a 1D mesh, sorted by height."""
    y = func.function_space.tabulate_dof_coordinates()[:, 0]
    bs = func.function_space.dofmap.index_map_bs
    order = np.argsort(y, kind="stable")
    return y[order], np.asarray(func.x.array).reshape(-1, bs)[order]


def column_profiles(sim, fields=None) -> ColumnProfiles:
    """The profiles of a CoupledSimulation: its ColumnFluid's P1 nodes and P2 velocity (exact), or a
    ChannelFluid's dof heights (horizontal dof means over every rank's owned dofs, collective; the
    velocity interpolated linearly)."""
    f = sim.fields if fields is None else fields
    solver = sim.fluid.solver
    if hasattr(solver, "sample"):                      # the 1DV ColumnSolver
        y, eps = _p1_nodes(f.eps_s)
        _, flux = _p1_nodes(f.flux)
        return ColumnProfiles(y, eps[:, 0].copy(), flux[:, 0].copy(), solver.sample)
    from fesed.fluid.profiles import dof_height_mean

    y, eps = dof_height_mean(f.eps_s)
    _, flux = dof_height_mean(f.flux)
    yu, u = dof_height_mean(solver.u)
    return ColumnProfiles(y, eps, flux, lambda pts: np.interp(pts, yu, u))


def free_stream_eq12(t: float, config) -> float:
    """Eq. 12 u1 sin(w t) - u2 cos(2 w t) [m/s] of a ColumnConfig-like config (NaN without a wave)."""
    if getattr(config, "period", None) is None or not hasattr(config, "u1"):
        return math.nan
    w = 2.0 * math.pi / config.period
    return float(config.u1 * math.sin(w * t) - config.u2 * math.cos(2.0 * w * t))


# ---- micromechanics ----------------------------------------------------------------------------------
def micro_snapshot(dem) -> dict | None:
    """Copies of the DEM state the micromechanics need: x [m], radius [m], mass [kg], frozen, box, and the
    touching pairs as indices (i, j) with the normal force on i [N] (M, 3) and overlap [m].

    A distributed engine (fesed.dem.decomposition): the grains gathered and sorted by id and the contacts
    gathered by id (:func:`fesed.parallel.gather_contacts`), on rank 0; None on the other ranks
    (collective)."""
    if parallel.comm_of(dem) is not None:
        return _gathered_micro_snapshot(dem)
    c = dem.contacts()
    ids = np.asarray(dem.ids)
    if np.array_equal(ids, np.arange(dem.n)):
        i, j = np.asarray(c.i, dtype=np.int64), np.asarray(c.j, dtype=np.int64)
    else:
        order = np.argsort(ids)
        i = order[np.searchsorted(ids[order], c.i)]
        j = order[np.searchsorted(ids[order], c.j)]
    g = float(np.linalg.norm(dem.gravity))
    return {"x": np.array(dem.x), "radius": np.array(dem.radius), "mass": np.array(dem.mass),
            "frozen": np.array(dem.frozen, dtype=bool), "v": np.array(dem.v),
            "i": i, "j": j, "fn": np.array(c.normal_force), "overlap": np.array(c.overlap),
            "lo": np.array(dem.lo), "hi": np.array(dem.hi), "periodic": np.array(dem.periodic, dtype=bool),
            "g": g if g > 0 else G_DEFAULT}


def _gathered_micro_snapshot(dem) -> dict | None:
    g = parallel.gather_particles(dem, {"x": dem.x, "radius": dem.radius, "mass": dem.mass,
                                        "frozen": dem.frozen, "v": dem.v})
    c = parallel.gather_contacts(dem)
    if g is None:
        return None
    ids = g["ids"]  # sorted: a contact's index is the position of its id
    i, j = np.searchsorted(ids, c.i), np.searchsorted(ids, c.j)
    grav = float(np.linalg.norm(dem.gravity))
    return {"x": g["x"], "radius": g["radius"], "mass": g["mass"], "frozen": g["frozen"].astype(bool),
            "v": g["v"], "i": i.astype(np.int64), "j": j.astype(np.int64), "fn": np.array(c.normal_force),
            "overlap": np.array(c.overlap), "lo": np.array(dem.lo), "hi": np.array(dem.hi),
            "periodic": np.array(dem.periodic, dtype=bool), "g": grav if grav > 0 else G_DEFAULT}


def micro_quantities(snap: dict) -> dict:
    """Per grain ``phi_v`` (Voronoi volume fraction; NaN for a grain outside the box) and ``cn``
    (coordination number), ``fn_total_over_mg`` (sum of |F_n| over the grain's contacts / its m g), per
    contact ``fn_over_mg`` (|F_n| / m g, m the pair's mean mass) and ``contact_mobile`` (at least one
    mobile grain) of a micro_snapshot."""
    from fesed.sheetflow.micromechanics import coordination_number, normal_force_ratio, total_normal_force
    from fesed.sheetflow.voronoi import voronoi_volume_fraction

    x, n = snap["x"], len(snap["x"])
    walls = ~snap["periodic"]
    inside = np.all((x[:, walls] > snap["lo"][walls]) & (x[:, walls] < snap["hi"][walls]), axis=1)
    phi_v = np.full(n, np.nan)           # a grain outside the box (above the column top) has no cell
    phi_v[inside] = voronoi_volume_fraction(x[inside], snap["radius"][inside], snap["lo"], snap["hi"],
                                            snap["periodic"])
    cn = coordination_number(n, snap["i"], snap["j"], snap["overlap"])
    ratio = normal_force_ratio(snap["fn"], snap["i"], snap["j"], snap["mass"], g=snap["g"])
    total = total_normal_force(n, snap["i"], snap["j"], snap["fn"]) / (np.asarray(snap["mass"]) * snap["g"])
    fr = snap["frozen"]
    mobile_contact = ~(fr[snap["i"]] & fr[snap["j"]]) if len(snap["i"]) else np.zeros(0, bool)
    return {"phi_v": np.asarray(phi_v, dtype=float), "cn": np.asarray(cn, dtype=float),
            "fn_total_over_mg": np.asarray(total, dtype=float),
            "fn_over_mg": np.asarray(ratio, dtype=float), "contact_mobile": mobile_contact}


def micro_grid(y_bottom: float, diameter: float, cells: int = MICRO_CELLS) -> np.ndarray:
    """Cell centres [m] (absolute) of the 1 x cells x 1 post-processing grid of cell height d from
    y_bottom (appendix A.3)."""
    return y_bottom + (np.arange(cells) + 0.5) * diameter


def micro_profiles(y_p, values: dict, grid: np.ndarray, diameter: float, volume, area: float) -> dict:
    """Eq. A.1-A.2 profiles (b = 4 d) on ``grid`` [m] at the grain heights y_p [m]: ``eps_s`` (Z = the grain
    volumes ``volume`` [m^3] over the area A [m^2]: the solid fraction by the same kernel) and, for each
    array in ``values``, the kernel-weighted horizontal mean, NaN where that eps_s < EPS_S_PROFILE (no
    grains there: the mean would only repeat the nearest grain's value)."""
    from fesed.sheetflow.micromechanics import gaussian_profile

    b = BANDWIDTH_D * diameter
    eps = np.asarray(gaussian_profile(y_p, volume, grid, b, area=area), dtype=float)
    out = {k: np.where(eps >= EPS_S_PROFILE, np.asarray(gaussian_profile(y_p, v, grid, b), dtype=float),
                       np.nan) for k, v in values.items()}
    out["eps_s"] = eps
    return out


def micro_statistics(pool: dict) -> dict:
    """PDFs (``fesed.sheetflow.micromechanics.probability_density``) of the pooled values and the CN-Voronoi
    relation, with the PDF peaks (the centre of the largest bin)."""
    from fesed.sheetflow.micromechanics import cn_vs_voronoi, log_probability_density, probability_density

    out = {}
    for key, bins, log in (("phi_v", VORONOI_BINS, False), ("cn", CN_BINS, False),
                           ("fn_over_mg", FN_BINS, False), ("fn_total_over_mg", FN_TOTAL_BINS, True)):
        vals = np.asarray(pool.get(key, ()), dtype=float)   # no per-grain total in runs made before it
        if vals.size == 0:
            out[key] = (np.zeros(0), np.zeros(0), None)
            continue
        centres, pdf = (log_probability_density(vals, bins) if log
                        else probability_density(vals, bins, range=(bins[0], bins[-1])))
        centres, pdf = np.asarray(centres, dtype=float), np.asarray(pdf, dtype=float)
        ok = np.isfinite(pdf) & (pdf > 0)
        peak = float(centres[int(np.argmax(np.where(ok, pdf, -1.0)))]) if ok.any() else None
        out[key] = (centres, pdf, peak)
    rel = cn_vs_voronoi(np.asarray(pool["cn"], float), np.asarray(pool["phi_v"], float), CN_VORONOI_BINS)
    out["cn_vs_phi_v"] = tuple(np.asarray(r, dtype=float) for r in rel)
    return out


def sheet_layer_cn(y_p, cn, moving, y_s: float) -> tuple[float | None, int]:
    """(mean coordination number, count) of the grains of the sheet-flow layer: moving (|u_p,x| at least
    MOVING_FRACTION of the column-top speed, the ``moving`` flags) with centres below y_s [m, absolute];
    (None, 0) without any."""
    y_p, cn = np.asarray(y_p, dtype=float), np.asarray(cn, dtype=float)
    sel = np.asarray(moving, dtype=bool) & (y_p <= y_s)
    return (float(cn[sel].mean()) if sel.any() else None), int(sel.sum())


# ---- the recorder ------------------------------------------------------------------------------------
class _PhaseStore:
    """Captures of one phase: sums over the periods after spin-up, or the first period's capture."""

    def __init__(self):
        self.sums: dict[str, np.ndarray] = {}
        self.count = 0
        self.first: tuple[int, dict] | None = None
        self.periods: list[int] = []

    def add(self, k: int, arrays: dict, counted: bool) -> None:
        if self.first is None:
            self.first = (k, arrays)
        if counted:
            for key, a in arrays.items():
                self.sums[key] = self.sums.get(key, 0.0) + a
            self.count += 1
            self.periods.append(k)

    def get_state(self) -> dict:
        return {"sums": {k: np.array(v) for k, v in self.sums.items()}, "count": self.count,
                "first": None if self.first is None else (self.first[0], dict(self.first[1])),
                "periods": list(self.periods)}

    def set_state(self, state: dict) -> None:
        self.sums = {k: np.array(v) for k, v in state["sums"].items()}
        self.count = int(state["count"])
        first = state["first"]
        self.first = (None if first is None
                      else (int(first[0]), {k: np.array(v) for k, v in first[1].items()}))
        self.periods = [int(k) for k in state["periods"]]

    def result(self) -> tuple[dict | None, int, bool]:
        """(mean arrays, periods averaged, spin_up_only)."""
        if self.count:
            return {k: v / self.count for k, v in self.sums.items()}, self.count, False
        if self.first is not None:
            return dict(self.first[1]), 1, True
        return None, 0, True


class SheetFlowRecorder:
    """Samples a sheet-flow CoupledSimulation and writes the outputs of the module docstring.

    sim: a ``fesed.coupling.loop.CoupledSimulation`` (ColumnFluid; a ChannelFluid works approximately, with
    horizontal dof means); out_dir: folder (created); period T [s]; y_bed: top of the initial bed [m]
    (absolute: the paper's y = 0); diameter d [m]; phases: t/T of the profiles and micromechanics;
    spin_up_periods: whole periods left out of the averages; sample_every: time-series interval [s]
    (default T/100). Call :meth:`after_step` after every coupling step and :meth:`finish` at the end.
    """

    def __init__(self, sim, out_dir, *, period, y_bed, diameter, phases=PHASES, spin_up_periods=1,
                 sample_every=None, restoring=False):
        self.sim, self.out_dir = sim, Path(out_dir)
        self.comm = parallel.comm_of(sim.dem)  # a slab-decomposed DEM: sums over ranks, files from rank 0
        self.period, self.y_bed, self.diameter = float(period), float(y_bed), float(diameter)
        if not (self.period > 0 and self.diameter > 0):
            raise ValueError(f"SheetFlowRecorder: period = {period!r} s and diameter = {diameter!r} m must "
                             f"be > 0")
        self.phases = tuple(float(p) for p in phases)
        self.spin_up_periods = int(spin_up_periods)
        self.sample_every = self.period / 100.0 if sample_every is None else float(sample_every)
        self.dt = float(sim.fluid.dt)
        self.area = float(getattr(sim.fluid, "area", None) or
                          np.prod((np.asarray(sim.dem.hi) - np.asarray(sim.dem.lo))[[0, 2]]))
        self.picker = PhasePicker(self.phases, self.period, self.dt)
        self.series = {c: [] for c in TRANSPORT_COLUMNS}
        self.profiles = {p: _PhaseStore() for p in self.phases}
        self.micro = {p: _PhaseStore() for p in self.phases}
        self.micro_pool: dict[float, list] = {p: [] for p in self.phases}
        self.micro_first: dict[float, tuple] = {}
        self.micro_last: dict[float, tuple] = {}
        self.warnings: list[str] = []
        self._micro_failures: dict[str, list] = {}     # phase tag -> [first message, captures skipped]
        self._y_nodes = None
        self._next_sample = -math.inf
        parallel.on_root(self.comm, self.out_dir.mkdir, parents=True, exist_ok=True)
        self._csv = self.out_dir / "transport.csv"
        self._initial_fields = None
        if restoring:                            # set_state follows (a run restarted from a checkpoint)
            return
        self._resume(float(sim.t))
        if getattr(sim, "steps", 0) == 0:        # the initial state: fields from the grains now
            self._initial_fields = self._average_now()
            self.after_step()
            self._initial_fields = None
        else:
            self._initial_fields = None

    def _resume(self, t_now: float) -> None:
        """Start transport.csv; a recorder built later than t = 0.5 dt (a restarted run) keeps the rows of
        an existing transport.csv with the same columns from before t_now (read and written by rank 0)."""
        rows = parallel.on_root(self.comm, self._restart_csv, t_now)
        for r in rows:
            for c, val in zip(TRANSPORT_COLUMNS, r):
                self.series[c].append(float(val))
        if rows:
            self.warnings.append(f"resumed at t = {t_now:.6g} s: {len(rows)} transport samples kept from the "
                                 f"earlier transport.csv; profiles and micromechanics from t = {t_now:.6g} s on")

    def _restart_csv(self, t_now: float) -> list:
        rows = []
        if t_now > 0.5 * self.dt and self._csv.is_file():
            with open(self._csv, newline="") as fh:
                old = list(csv.reader(fh))
            if old and tuple(old[0]) == TRANSPORT_COLUMNS:
                rows = [r for r in old[1:] if len(r) == len(TRANSPORT_COLUMNS)
                        and float(r[0]) < t_now - 0.5 * self.dt]
        tmp = self._csv.with_name(self._csv.name + ".tmp")
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(TRANSPORT_COLUMNS)
            w.writerows(rows)
        os.replace(tmp, self._csv)
        return rows

    # ---- restart state -------------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Everything the recorder has gathered, for a checkpoint (fesed.runs.checkpoint): the time series, the
        phase captures (profile sums, micromechanics sums, pooled values, first and last snapshots), the
        phases and periods already captured, the next sample time, the warnings. With a distributed DEM the
        micromechanics are rank 0's (computed there), the rest is the same on every rank."""
        ph = self.phases
        return {
            "phases": list(ph), "period": self.period,
            "series": {c: list(v) for c, v in self.series.items()},
            "profiles": [self.profiles[p].get_state() for p in ph],
            "micro": [self.micro[p].get_state() for p in ph],
            "micro_pool": [list(self.micro_pool[p]) for p in ph],
            "micro_first": [self.micro_first.get(p) for p in ph],
            "micro_last": [self.micro_last.get(p) for p in ph],
            "picked": sorted([ph.index(p), int(k)] for p, k in self.picker.done),
            "next_sample": float(self._next_sample),
            "y_nodes": None if self._y_nodes is None else self._y_nodes.copy(),
            "warnings": list(self.warnings),
            "micro_failures": {tag: list(v) for tag, v in self._micro_failures.items()},
        }

    def set_state(self, state: dict) -> None:
        """Continue from :meth:`get_state` of the same run (same phases and period): the phase averages,
        pools and the time series go on as if never interrupted; transport.csv is rewritten with the
        saved samples (by rank 0)."""
        ph = self.phases
        if tuple(float(p) for p in state["phases"]) != ph or float(state["period"]) != self.period:
            raise ValueError(f"SheetFlowRecorder.set_state: saved phases {state['phases']} and period "
                             f"{state['period']} s differ from this recorder's {list(ph)}, {self.period} s")
        self.series = {c: [float(v) for v in state["series"][c]] for c in TRANSPORT_COLUMNS}
        for a, p in enumerate(ph):
            self.profiles[p].set_state(state["profiles"][a])
            self.micro[p].set_state(state["micro"][a])
            self.micro_pool[p] = list(state["micro_pool"][a])
        self.micro_first = {p: _record(v) for p, v in zip(ph, state["micro_first"]) if v is not None}
        self.micro_last = {p: _record(v) for p, v in zip(ph, state["micro_last"]) if v is not None}
        self.picker.done = {(ph[a], int(k)) for a, k in state["picked"]}
        self._next_sample = float(state["next_sample"])
        self._y_nodes = None if state["y_nodes"] is None else np.array(state["y_nodes"])
        self.warnings = list(state["warnings"])
        self._micro_failures = {tag: list(v) for tag, v in state["micro_failures"].items()}
        self._initial_fields = None
        parallel.on_root(self.comm, self._write_transport)

    # ---- sampling ------------------------------------------------------------------------------------
    def _average_now(self):
        sim = self.sim
        loc = sim.fluid.locator.locate(sim.dem.x)
        return sim.averager.average(loc, sim.dem.radius, velocity=sim.dem.v)

    def after_step(self) -> None:
        """Sample the time series when due and capture the phases the current step is nearest to."""
        t = float(self.sim.t)
        fields = self._initial_fields or self.sim.fields
        if fields is None:
            return
        prof = None
        if t >= self._next_sample - 0.5 * self.dt * (1 + 1e-9):
            prof = column_profiles(self.sim, fields)
            self._sample(t, prof)
            n = math.floor((t + 0.5 * self.dt) / self.sample_every) + 1
            self._next_sample = n * self.sample_every
        for phase, k in self.picker.due(t):
            prof = prof or column_profiles(self.sim, fields)
            self._capture(phase, k, t, prof)

    def _sample(self, t: float, prof: ColumnProfiles) -> None:
        sim = self.sim
        y_s = sheet_flow_height(prof.y, prof.eps_s)
        q_f = integrate_product(prof.y, prof.eps_s, y_s, prof.velocity)
        q_p = integrate_product(prof.y, prof.flux_x, y_s)
        dem = sim.dem
        x, v, r = dem.x, dem.v, dem.radius
        sel = (x[:, 1] < y_s) & ~np.asarray(dem.frozen)
        q_g = float(parallel.reduce(self.comm, np.sum(4.0 / 3.0 * np.pi * r[sel] ** 3 * v[sel, 0]))
                    / self.area)  # over all ranks' grains
        solver = sim.fluid.solver
        u_top = float(solver.u_top()) if hasattr(solver, "u_top") else float(prof.velocity(prof.y[-1:])[0])
        row = (t, t / self.period, q_f, q_p, y_s - self.y_bed, u_top,
               free_stream_eq12(t, getattr(solver, "config", None)), q_g)
        for c, val in zip(TRANSPORT_COLUMNS, row):
            self.series[c].append(float(val))
        if parallel.is_root(self.comm):
            with open(self._csv, "a", newline="") as fh:
                csv.writer(fh).writerow([repr(float(v)) for v in row])

    def _capture(self, phase: float, k: int, t: float, prof: ColumnProfiles) -> None:
        counted = k >= self.spin_up_periods
        if self._y_nodes is None:
            self._y_nodes = prof.y.copy()
        u = np.asarray(prof.velocity(self._y_nodes), dtype=float)
        eps = np.interp(self._y_nodes, prof.y, prof.eps_s)
        flux = np.interp(self._y_nodes, prof.y, prof.flux_x)
        self.profiles[phase].add(k, {"U_f_x": u, "eps_s": eps, "phi_fluid": eps * u, "phi_particle": flux},
                                 counted)
        snap = None
        if self.comm is not None:  # the gather is collective (outside the try); rank 0 computes
            snap = micro_snapshot(self.sim.dem)
            if snap is None:
                return
        try:
            self._capture_micro(phase, k, t, counted, snap)
        except Exception as e:  # noqa: BLE001 - the micromechanics never stop a run
            tag = phase_tag(phase)
            if tag not in self._micro_failures:
                msg = (f"micromechanics at t/T = {tag} skipped (first at t = {t:.6g} s): "
                       f"{type(e).__name__}: {e}")
                warnings.warn(msg, stacklevel=2)
                self._micro_failures[tag] = [msg, 0]
            self._micro_failures[tag][1] += 1

    def _capture_micro(self, phase: float, k: int, t: float, counted: bool, snap: dict | None = None) -> None:
        snap = micro_snapshot(self.sim.dem) if snap is None else snap
        qty = micro_quantities(snap)
        mob = ~snap["frozen"]
        y_p = snap["x"][mob, 1]
        grid = micro_grid(float(snap["lo"][1]), self.diameter)
        vol = 4.0 / 3.0 * np.pi * snap["radius"][mob] ** 3
        prof = micro_profiles(y_p, {"phi_v": qty["phi_v"][mob], "cn": qty["cn"][mob]}, grid, self.diameter,
                              vol, self.area)
        self.micro[phase].add(k, prof, counted)
        u_ref = abs(float(self.sim.fluid.solver.u_top())) if hasattr(self.sim.fluid.solver, "u_top") else 0.0
        snap["u_top"] = u_ref
        moving = np.abs(snap["v"][mob, 0]) >= MOVING_FRACTION * u_ref
        pooled = {"y": y_p.astype(np.float32), "phi_v": qty["phi_v"][mob].astype(np.float32),
                  "cn": qty["cn"][mob].astype(np.float32), "moving": moving,
                  "fn_total_over_mg": qty["fn_total_over_mg"][mob].astype(np.float32),
                  "fn_over_mg": qty["fn_over_mg"][qty["contact_mobile"]].astype(np.float32)}
        record = (k, t, snap, qty)
        if phase not in self.micro_first:
            self.micro_first[phase] = (record, pooled)
        if counted:
            self.micro_pool[phase].append(pooled)
            self.micro_last[phase] = record

    # ---- results -------------------------------------------------------------------------------------
    def transport_summary(self) -> dict:
        s = self.series
        out = {"t": s["t_s"], "q": s["q_fluid_m2_s"], "q_particle": s["q_particle_m2_s"]}
        out.update(net_transport(s["t_s"], s["q_fluid_m2_s"], self.period, self.spin_up_periods))
        part = net_transport(s["t_s"], s["q_particle_m2_s"], self.period, self.spin_up_periods)
        out["net_rate_particle"] = part["net_rate"]
        out["per_period_particle"] = part["per_period"]
        out.update(peak_and_trough(s["t_s"], s["q_fluid_m2_s"], self.period, self.spin_up_periods))
        out["spin_up_periods"] = self.spin_up_periods
        out["units"] = {"t": "s", "q": "m^2/s", "net_rate": "m^2/s"}
        return out

    def finish(self) -> dict:
        """Write every file; returns {"transport", "sheetflow", "plots"} for summary.json (also written to
        ``sheetflow.json``). With a distributed DEM rank 0 writes and every rank returns its result."""
        return parallel.on_root(self.comm, self._finish)

    def _finish(self) -> dict:
        self._write_transport()
        self.warnings += [f"{m} ({n} capture(s))" for m, n in self._micro_failures.values()]
        self._micro_failures = {}
        prof_info = self._write_profiles()
        micro_info = self._write_micro()
        files = sorted(p.name for p in self.out_dir.iterdir()
                       if p.suffix in (".csv", ".npz", ".vtu", ".pvd") and not p.name.endswith(".tmp"))
        result = {
            "transport": self.transport_summary(),
            "sheetflow": {"period_s": self.period, "y_bed_m": self.y_bed, "diameter_m": self.diameter,
                          "phases": list(self.phases), "spin_up_periods": self.spin_up_periods,
                          "sample_every_s": self.sample_every, "area_m2": self.area,
                          "eps_s_sheet": EPS_S_SHEET, "time_reached_s": float(self.sim.t),
                          "wave": self._wave(), "profiles": prof_info, "micro": micro_info, "files": files,
                          "warnings": self.warnings},
            "plots": [],
        }
        _write_json(self.out_dir / "sheetflow.json", result)
        from fesed.sheetflow import report
        from fesed.sheetflow import plots as sheetflow_plots

        try:
            written, problems = sheetflow_plots.plot_all(report.load_run(self.out_dir), self.out_dir)
        except Exception as e:  # noqa: BLE001 - a plot never fails a run
            written, problems = [], [f"plots not written: {type(e).__name__}: {e}"]
        for msg in problems:
            warnings.warn(msg, stacklevel=2)
        result["plots"] = written
        result["sheetflow"]["warnings"] = self.warnings + problems
        _write_json(self.out_dir / "sheetflow.json", result)
        return result

    def _wave(self) -> dict | None:
        """{u1, u2} [m/s] of eq. 12 from the column's config (None without a wave)."""
        cfg = getattr(self.sim.fluid.solver, "config", None)
        if getattr(cfg, "period", None) is None or not hasattr(cfg, "u1"):
            return None
        return {"u1": float(cfg.u1), "u2": float(cfg.u2), "period_s": float(cfg.period)}

    def _write_transport(self) -> None:
        rows = zip(*(self.series[c] for c in TRANSPORT_COLUMNS))
        tmp = self._csv.with_name(self._csv.name + ".tmp")
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(TRANSPORT_COLUMNS)
            w.writerows([repr(float(v)) for v in row] for row in rows)
        os.replace(tmp, self._csv)

    def _write_profiles(self) -> dict:
        info, keys = {}, ("U_f_x", "eps_s", "phi_fluid", "phi_particle")
        if self._y_nodes is None:
            return info
        y = self._y_nodes - self.y_bed
        arrays = {k: np.full((len(self.phases), y.size), np.nan) for k in keys}
        n_avg, spin = np.zeros(len(self.phases), int), np.ones(len(self.phases), bool)
        for a, p in enumerate(self.phases):
            mean, n, only = self.profiles[p].result()
            if mean is not None:
                for k in keys:
                    arrays[k][a] = mean[k]
            n_avg[a], spin[a] = n, only
            y_s = sheet_flow_height(self._y_nodes, mean["eps_s"]) - self.y_bed if mean else None
            info[phase_tag(p)] = {"periods_averaged": int(n) if mean else 0, "spin_up_only": bool(only),
                                  "periods": self.profiles[p].periods, "y_s_m": y_s}
        _savez(self.out_dir / "profiles.npz", y=y, y_abs=self._y_nodes, phases=np.array(self.phases),
               periods_averaged=n_avg, spin_up_only=spin, y_bed=self.y_bed, **arrays)
        tmp = self.out_dir / "profiles.csv.tmp"
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t_over_T", "y_m", "U_f_x_m_s", "eps_s", "phi_fluid_m_s", "phi_particle_m_s",
                        "periods_averaged", "spin_up_only"])
            for a, p in enumerate(self.phases):
                for m in range(y.size):
                    w.writerow([p, repr(float(y[m]))] + [repr(float(arrays[k][a, m])) for k in keys]
                               + [int(n_avg[a]), int(spin[a])])
        os.replace(tmp, self.out_dir / "profiles.csv")
        return info

    def _write_micro(self) -> dict:
        info, entries = {}, []
        for p in self.phases:
            tag = phase_tag(p)
            prof, n, only = self.micro[p].result()
            if prof is None:
                continue
            if only:
                record, pooled = self.micro_first[p]
                pools = [pooled]
            else:
                record, pools = self.micro_last[p], self.micro_pool[p]
            keys = [k for k in pools[0] if all(k in q for q in pools)]  # a restart may mix versions
            pool = {k: np.concatenate([q[k] for q in pools]) for k in keys}
            k, t, snap, qty = record
            path = self.out_dir / f"micro_{tag}.npz"
            _savez(path, phase=p, t=t, period_index=k, spin_up_only=only, captures=n, diameter=self.diameter,
                   y_bed=self.y_bed, area=self.area, grid_y=micro_grid(float(snap["lo"][1]), self.diameter),
                   profile_phi_v=prof["phi_v"], profile_cn=prof["cn"], profile_eps_s=prof["eps_s"],
                   **{k2: v for k2, v in snap.items()}, **{k2: v for k2, v in qty.items()},
                   **{f"pool_{k2}": v for k2, v in pool.items()})
            stats = micro_statistics(pool)
            mean, _, _ = self.profiles[p].result()
            y_s = sheet_flow_height(self._y_nodes, mean["eps_s"]) if mean is not None else -math.inf
            layer_cn, layer_n = sheet_layer_cn(pool["y"], pool["cn"], pool["moving"], y_s)
            info[tag] = {"captures": int(n), "spin_up_only": bool(only), "t_s": float(t),
                         "n_grains": int(len(snap["x"])), "n_contacts": int(len(snap["i"])),
                         "voronoi_pdf_peak": stats["phi_v"][2], "cn_pdf_peak": stats["cn"][2],
                         "fn_over_mg_pdf_peak": stats["fn_over_mg"][2],
                         "fn_total_over_mg_pdf_peak": stats["fn_total_over_mg"][2],
                         "mean_cn_mobile": float(np.mean(pool["cn"])) if pool["cn"].size else None,
                         "sheet_layer_cn": layer_cn, "sheet_layer_grains": layer_n,
                         "file": path.name}
            try:
                entries.append((p, self._write_network(tag, snap)))
            except Exception as e:  # noqa: BLE001
                self.warnings.append(f"force network at t/T = {tag} not written: {type(e).__name__}: {e}")
        if entries:
            from fesed.output.vtk import write_pvd

            write_pvd(self.out_dir / "force_network.pvd", entries)
        return info

    def _write_network(self, tag: str, snap: dict) -> str:
        from fesed.sheetflow.force_network import write_force_network

        name = f"force_network_{tag}.vtu"
        write_force_network(self.out_dir / name, snap["x"], snap["i"], snap["j"], snap["fn"], lo=snap["lo"],
                            hi=snap["hi"], periodic=snap["periodic"], mass=snap["mass"], g=snap["g"])
        return name


def _record(saved) -> tuple:
    """A micro_first / micro_last entry read back from a checkpoint (tuples may come back as lists)."""
    return tuple(saved)


def _savez(path: Path, **arrays) -> None:
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def _write_json(path: Path, data: dict) -> None:
    from fesed.output.summary import jsonable

    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(jsonable(data), indent=2) + "\n")
    os.replace(tmp, path)


__all__ = ["SheetFlowRecorder", "sheet_flow_height", "integrate_product", "period_rates", "net_transport",
           "fold_by_phase", "peak_and_trough", "PhasePicker", "column_profiles", "micro_snapshot",
           "micro_quantities", "micro_statistics", "micro_profiles", "micro_grid", "sheet_layer_cn",
           "phase_tag"]
