"""Stability stress cases: small set-ups driven toward the solver's limits, each run under the detectors of
:mod:`fesed.runs.stability` and summed up as one JSON-ready row.

Every function returns ``{"case", "params", "status", "failure", "metrics", "wall_s"}``: status "stable"
(ran to the end, no fatal report), "caught" (a detector stopped it; ``failure`` is the report: check,
quantity, value, limit, location, step, time) or "error" (an exception no detector explains, as text).
Metric values are finite floats or None, never NaN. The fast cases of ``tests/stress`` and the full map
of ``benchmarks/stability_map.py`` call these.

Cases (SI units; d = 0.27 mm sand in water unless said otherwise):

- :func:`dem_collision` -- head-on collision at dt = t_c / k (the engine refuses dt > t_c/10 at
  construction; the case builds it at t_c/50 and sets ``dem.dt`` afterwards, an explicit bypass of the
  guard): energy gain E_out / (e^2 E_in) - 1, restitution error, max overlap / d;
- :func:`dem_bed` -- a small bed of grains settling on a wall at dt = t_c / k: max overlap, kinetic energy;
- :func:`dem_overlap_start` -- two grains starting with an overlap of a fraction of d (``allow_overlap``);
- :func:`dem_shot` -- one grain shot at a frozen bed at a given speed;
- :func:`coupled_density` -- one grain in still water (1DV column), density ratio rho_s / rho_f, fluid step;
- :func:`coupled_high_re` -- one large grain settling at a high particle Reynolds number;
- :func:`coupled_dense` -- a frozen packed bed (fcc, eps_f down to 0.36) under a pressure gradient,
  explicit or semi-implicit drag, fluid step;
- :func:`fluid_cfl` -- the 2D VANS channel with a perturbed shear flow at cell Courant number 0.5 ... 10;
- :func:`forced_ksp_divergence` -- averaging or column KSP limited to one iteration: a real DIVERGED_ITS;
- :func:`eps_s_over_cap` -- a packed bed averaged with a low cap: the eps_s-cap event with its height.
"""
from __future__ import annotations

import math
import time
import warnings

import numpy as np

from fesed.runs.stability import StabilityMonitor, energy_bound_speed, finite_or_none, guarded_run, mechanical_energy

D, RHO_S, RHO_F, MU, G = 0.27e-3, 2650.0, 1000.0, 1.0e-3, 9.81


def _row(case: str, params: dict, res, metrics: dict, wall: float) -> dict:
    status = {"ok": "stable", "caught": "caught", "error": "error"}[res.status]
    clean = {k: (finite_or_none(v) if isinstance(v, (float, np.floating)) else v) for k, v in metrics.items()}
    return {"case": case, "params": params, "status": status,
            "failure": None if res.failure is None else res.failure.to_dict(), "error": res.error,
            "events": [e.to_dict() for e in res.events], "steps": res.steps, "metrics": clean,
            "wall_s": wall}


def _dem(x, v, *, dt_factor, restitution=0.5, friction=0.0, walls=(), gravity=(0.0, 0.0, 0.0), lo=None,
         hi=None, periodic=(False, False, False), frozen=None, d=D, predict_velocity=True):
    """A fesed.dem.DEM at dt = t_c / dt_factor, built at t_c/50 and then set (the guard bypass)."""
    from fesed.dem import DEM, ContactParams, contact_time

    x = np.asarray(x, dtype=float)
    m = RHO_S * math.pi / 6.0 * d**3
    contact = ContactParams(kn=20.0, restitution=restitution, friction=friction)
    tc = contact_time(20.0, 0.5 * m, restitution)
    lo = x.min(axis=0) - 5 * d if lo is None else lo
    hi = x.max(axis=0) + 5 * d if hi is None else hi
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dem = DEM(x, 0.5 * d, RHO_S, lo, hi, periodic, contact=contact, dt=tc / 50.0, skin=0.2 * d,
                  walls=walls, gravity=gravity, v=v, frozen=frozen, predict_velocity=predict_velocity)
    dem.dt = tc / dt_factor  # bypass of the t_c/10 guard: the stress map needs dt up to t_c/5 and beyond
    return dem, tc


def _dem_check(dem, mon):
    """(check, peak): the check of a DEM ``guarded_run`` (``mon.check_dem``) that also records the largest
    overlap over d seen, in peak["overlap"]."""
    peak = {"overlap": 0.0}

    def check(k):
        c = dem.contacts()
        if len(c.overlap):
            peak["overlap"] = max(peak["overlap"], float(np.max(c.overlap)) / D)
        return mon.check_dem(dem, k, dem.time)

    return check, peak


# ------------------------------------------------------------------------------------------ DEM
def dem_collision(dt_factor: float, restitution: float = 0.5, v0: float = 0.1) -> dict:
    """Two grains meet head-on at +-v0; checks every step (overlap, speed, NaN)."""
    x = np.array([[-0.55 * D, 0.0, 0.0], [0.55 * D, 0.0, 0.0]])
    v = np.array([[v0, 0.0, 0.0], [-v0, 0.0, 0.0]])
    dem, tc = _dem(x, v, dt_factor=dt_factor, restitution=restitution)
    e_in = dem.kinetic_energy()
    bound = energy_bound_speed(v0, 0.0, 20 * D, D, dem.dt)
    mon = StabilityMonitor(bound, energy=(e_in, e_in))  # an isolated collision can only lose energy
    check, peak = _dem_check(dem, mon)

    nsteps = int(math.ceil(3.0 * tc / dem.dt)) + int(math.ceil(0.2 * D / v0 / dem.dt))
    t0 = time.perf_counter()
    res = guarded_run(lambda: dem.run(1), nsteps, check)
    wall = time.perf_counter() - t0
    vrel = float(dem.v[1, 0] - dem.v[0, 0])
    e_out = dem.kinetic_energy()
    e_meas = vrel / (2 * v0)
    return _row("dem_collision", {"dt_over_tc": 1.0 / dt_factor, "restitution": restitution, "v0_m_s": v0},
                res, {"energy_gain": e_out / (restitution**2 * e_in) - 1.0, "restitution_measured": e_meas,
                      "restitution_rel_error": e_meas / restitution - 1.0,
                      "max_overlap_over_d": peak["overlap"],
                      "t_c_s": tc, "dt_s": dem.dt}, wall)


def dem_bed(dt_factor: float, layers=(4, 6, 4), restitution: float = 0.01, t_end: float = 0.02,
            predict_velocity: bool = True) -> dict:
    """A jittered lattice of grains falling 0.5 d onto a wall and settling (periodic in x, z), checked every
    10 steps, with energy (mechanical energy above its start by 0.1 N m g d), overlap and speed.
    ``predict_velocity``: the engine's dashpot velocity (True, its default; False: LAMMPS's half step)."""
    from fesed.dem import PlaneWall, lattice_positions

    s = 1.05 * D
    nx, ny, nz = layers
    x = lattice_positions(layers, spacing=s, origin=(0.5 * s, 0.5 * D + 0.5 * D, 0.5 * s), jitter=0.02 * D,
                          seed=3)
    lo, hi = (0.0, 0.0, 0.0), (nx * s, (ny + 4) * s, nz * s)
    dem, tc = _dem(x, None, dt_factor=dt_factor, restitution=restitution, friction=0.4,
                   walls=(PlaneWall((0, 0, 0), (0, 1, 0)),), gravity=(0.0, -G * (1 - RHO_F / RHO_S), 0.0),
                   lo=lo, hi=hi, periodic=(True, False, True), predict_velocity=predict_velocity)
    bound = energy_bound_speed(0.0, G, hi[1], D, dem.dt)
    m = RHO_S * math.pi / 6 * D**3
    mon = StabilityMonitor(bound, energy=(mechanical_energy(dem), dem.n * m * G * D))
    check, peak = _dem_check(dem, mon)

    n = int(round(t_end / dem.dt))
    t0 = time.perf_counter()
    res = guarded_run(lambda: dem.run(10), int(math.ceil(n / 10)), check)
    wall = time.perf_counter() - t0
    ke = dem.kinetic_energy() if res.status == "ok" else math.nan
    return _row("dem_bed", {"dt_over_tc": 1.0 / dt_factor, "n": dem.n, "restitution": restitution,
                            "t_end_s": t_end, "predict_velocity": predict_velocity}, res,
                {"max_overlap_over_d": peak["overlap"], "final_kinetic_energy_J": ke,
                 "mean_y_over_d": float(np.mean(dem.x[:, 1])) / D if res.status == "ok" else math.nan,
                 "t_c_s": tc, "dt_s": dem.dt}, wall)


def dem_overlap_start(fraction: float, restitution: float = 0.5, every: int = 1) -> dict:
    """Two grains at rest overlapping by ``fraction`` d (a scene with ``allow_overlap``), dt = t_c/50;
    checked every ``every`` steps over 5 t_c."""
    c = 0.5 * (D - fraction * D)
    x = np.array([[-c, 0.0, 0.0], [c, 0.0, 0.0]])
    dem, tc = _dem(x, None, dt_factor=50.0, restitution=restitution)
    bound = energy_bound_speed(0.0, 0.0, 20 * D, D, dem.dt)
    e0 = mechanical_energy(dem)  # the spring energy of the initial overlap
    mon = StabilityMonitor(bound, energy=(e0, e0))
    n = int(math.ceil(5 * tc / dem.dt))
    t0 = time.perf_counter()
    res = guarded_run(lambda: dem.run(every), int(math.ceil(n / every)),
                      lambda k: mon.check_dem(dem, k * every, dem.time))
    wall = time.perf_counter() - t0
    sep = float(dem.v[1, 0] - dem.v[0, 0])
    return _row("dem_overlap_start", {"overlap_over_d": fraction, "restitution": restitution,
                                      "check_every": every}, res,
                {"separation_speed_m_s": sep if math.isfinite(sep) else math.nan, "speed_bound_m_s": bound},
                wall)


def dem_shot(speed: float, restitution: float = 0.01, layers: int = 2) -> dict:
    """One grain shot straight down at ``speed`` [m/s] onto ``layers`` frozen close-packed layers (periodic
    box), from 0.5 d above; checked every step until it has rebounded or rested (~4 t_c after impact)."""
    from fesed.dem import PlaneWall, hexagonal_layer

    nx, nz = 6, 6
    dz = D * math.sqrt(3.0) / 2.0
    bed = [hexagonal_layer(nx, nz, D, 0.5 * D + k * D * math.sqrt(2.0 / 3.0),
                           origin=((k % 2) * 0.5 * D, (k % 2) * dz / 3.0)) for k in range(layers)]
    bed = np.concatenate(bed)
    top = float(bed[:, 1].max())
    grain = np.array([[2.75 * D, top + 1.5 * D, 2.5 * dz]])
    x = np.concatenate([bed, grain])
    v = np.zeros_like(x)
    v[-1, 1] = -speed
    frozen = np.zeros(len(x), bool)
    frozen[:-1] = True
    lo, hi = (0.0, 0.0, 0.0), (nx * D, top + 20 * D, nz * dz)
    dem, tc = _dem(x, v, dt_factor=50.0, restitution=restitution, friction=0.4, frozen=frozen, lo=lo, hi=hi,
                   periodic=(True, False, True), walls=(PlaneWall((0, 0, 0), (0, 1, 0)),),
                   gravity=(0.0, -G, 0.0))
    bound = energy_bound_speed(speed, G, hi[1], D, dem.dt)
    e0 = mechanical_energy(dem)
    mon = StabilityMonitor(bound, energy=(e0, dem.kinetic_energy()))
    check, peak = _dem_check(dem, mon)

    n = int(math.ceil((0.5 * D / speed + 4 * tc) / dem.dt))
    t0 = time.perf_counter()
    res = guarded_run(lambda: dem.run(1), n, check)
    wall = time.perf_counter() - t0
    return _row("dem_shot", {"speed_m_s": speed, "restitution": restitution}, res,
                {"max_overlap_over_d": peak["overlap"], "rebound_speed_m_s": float(dem.v[-1, 1]),
                 "speed_bound_m_s": bound}, wall)


# ------------------------------------------------------------------------------------------ coupled
def _coupled_check(sim, mon):
    return lambda k: mon.check_coupled(sim, k, sim.t)


def _run_coupled(sim, mon, nsteps: int):
    t0 = time.perf_counter()
    res = guarded_run(sim.step, nsteps, _coupled_check(sim, mon), time=lambda: sim.t)
    res.events = list(mon.events)
    return res, time.perf_counter() - t0


def coupled_density(ratio: float, fluid_dt: float = 2e-4, t_end: float = 0.03,
                    added_mass: bool = False) -> dict:
    """One d = 0.27 mm grain of density ratio * 1000 kg/m^3 released from rest in still water (laminar 1DV
    column, Syamlal-O'Brien): settles (ratio > 1), rises (< 1) or stays. Explicit drag held over a fluid
    step, so dt_f beyond ~2 tau_p (tau_p = m / K) is unstable for light grains."""
    from fesed.closures import FluidForceConfig, settling_velocity
    from fesed.column import ColumnConfig
    from fesed.coupling.build import BedConfig, column_simulation
    from fesed.coupling.loop import CouplingConfig

    rho_s = ratio * RHO_F
    H, W = 0.02, 0.01
    dem_dt = 1e-6  # t_c/28 for the lightest grain (ratio 0.1): within the t_c/20 guard
    column = ColumnConfig(H=H, n_cells=40, grading=0.0, nu=1e-6, rho=RHO_F, period=None, dpdx=0.0,
                          dt=fluid_dt, closure="laminar")
    bed = BedConfig(x=np.array([[0.5 * W, 0.5 * H, 0.5 * W]]), lo=(0, 0, 0), hi=(W, H, W), radius=0.5 * D,
                    density=rho_s, dt=dem_dt, walls=())
    forces = FluidForceConfig(drag="syamlal-obrien", lift=False, added_mass=added_mass)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = column_simulation(column, bed, CouplingConfig(forces=forces, threads=1))
    dv = abs(rho_s - RHO_F)
    w_law = settling_velocity("syamlal-obrien", D, RHO_F + dv, rho_f=RHO_F, mu_f=MU) if dv > 0 else 0.0
    g_eff = G * abs(1.0 - RHO_F / rho_s)
    mon = StabilityMonitor(energy_bound_speed(0.0, g_eff, H, D, dem_dt))
    res, wall = _run_coupled(sim, mon, int(round(t_end / fluid_dt)))
    w = -float(sim.dem.v[0, 1]) if res.status == "ok" else math.nan
    m = rho_s * math.pi / 6 * D**3
    tau_p = m / (3 * math.pi * MU * D)
    return _row("coupled_density", {"density_ratio": ratio, "fluid_dt_s": fluid_dt, "added_mass": added_mass,
                                    "t_end_s": t_end}, res,
                {"settling_velocity_m_s": w, "drag_law_velocity_m_s": math.copysign(w_law, ratio - 1.0),
                 "rel_error_at_t_end": ((w / math.copysign(w_law, ratio - 1.0) - 1.0) if w_law > 0
                                        else math.nan),
                 "tau_p_s": tau_p, "fluid_dt_over_tau_p": fluid_dt / tau_p}, wall)


def coupled_high_re(d: float, fluid_dt: float = 2e-4, t_end: float = 0.25) -> dict:
    """One sand grain of diameter d settling from rest in a tall laminar column: Re_p = w d / nu."""
    from fesed.closures import settling_velocity
    from fesed.coupling.build import settling_grain

    H = max(0.1, 40 * d)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = settling_grain(d, RHO_S, H=H, width=max(0.01, 10 * d), n_cells=80, fluid_dt=fluid_dt,
                             dem_dt=fluid_dt / 10, y0=0.9 * H)
    w_law = settling_velocity("syamlal-obrien", d, RHO_S, rho_f=RHO_F, mu_f=MU)
    mon = StabilityMonitor(energy_bound_speed(0.0, G, H, d, sim.dem.dt))
    n = int(round(min(t_end, 0.6 * H / w_law) / fluid_dt))
    res, wall = _run_coupled(sim, mon, n)
    w = -float(sim.dem.v[0, 1]) if res.status == "ok" else math.nan
    return _row("coupled_high_re", {"d_m": d, "fluid_dt_s": fluid_dt, "t_s": n * fluid_dt}, res,
                {"reynolds_p": w_law * d / 1e-6, "settling_velocity_m_s": w, "drag_law_velocity_m_s": w_law,
                 "rel_error_at_t_end": w / w_law - 1.0}, wall)


def fcc_positions(cells, d: float, scale: float) -> np.ndarray:
    """Centres of an fcc lattice of ``cells`` (nx, ny, nz) cubic cells of side sqrt(2) d scale, its first
    layer at y = d/2 scale (solid fraction 0.7405 / scale^3)."""
    a = math.sqrt(2.0) * d * scale
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    i, j, k = np.meshgrid(*(np.arange(c) for c in cells), indexing="ij")
    cell = np.stack([i.ravel(), j.ravel(), k.ravel()], axis=1)
    x = (cell[:, None, :] + base[None, :, :]).reshape(-1, 3) * a
    x[:, 1] += 0.5 * d * scale
    x[:, [0, 2]] += 0.25 * a
    return x


def coupled_dense(eps_f: float = 0.36, fluid_dt: float = 5e-3, implicit: bool = False, t_end: float = 0.1,
                  cap: float = 0.70) -> dict:
    """A frozen fcc bed of 1 mm grains at solid fraction 1 - eps_f filling half a 1DV column driven by
    dp/dx = -10 Pa/m, Syamlal-O'Brien drag, explicit or semi-implicit (``implicit_drag``), for t_end or
    30 fluid steps, whichever is more."""
    sim, mon = dense_simulation(eps_f, fluid_dt, implicit, cap)
    y_bed = 0.5 * float(np.max(sim.dem.x[:, 1]))
    u_bed = []

    def check(k):
        u_bed.append(float(sim.fluid.solver.sample(np.array([y_bed]))[0]))
        return mon.check_coupled(sim, k, sim.t)

    nsteps = max(30, int(round(t_end / fluid_dt)))  # >= 30 steps: time for an unstable mode to grow
    t0 = time.perf_counter()
    res = guarded_run(sim.step, nsteps, check, time=lambda: sim.t)
    res.events, wall = list(mon.events), time.perf_counter() - t0
    eps = sim.fields.eps_f.x.array if sim.fields is not None else np.array([math.nan])
    u = sim.fluid.solver.u.x.array
    last = np.asarray(u_bed[-11:])
    flips = float(np.mean(np.sign(last[1:]) != np.sign(last[:-1]))) if len(last) > 2 else math.nan
    return _row("coupled_dense", {"eps_f_lattice": eps_f, "fluid_dt_s": fluid_dt, "implicit_drag": implicit,
                                  "steps": nsteps}, res,
                {"min_eps_f_averaged": float(np.min(eps)) if np.all(np.isfinite(eps)) else math.nan,
                 "max_u_m_s": float(np.max(np.abs(u))) if np.all(np.isfinite(u)) else math.nan,
                 "u_bed_m_s": u_bed[-1] if u_bed and math.isfinite(u_bed[-1]) else math.nan,
                 # share of the last 10 steps in which the in-bed velocity changed sign: ~1 is the explicit
                 # drag's neutral oscillation (bounded, but not the flow)
                 "u_bed_sign_flip_share": flips, "n_particles": int(sim.dem.n)}, wall)


def dense_simulation(eps_f: float, fluid_dt: float, implicit: bool, cap: float = 0.70):
    """(CoupledSimulation, StabilityMonitor) of :func:`coupled_dense`."""
    from fesed.coupling.averaging import AveragingParams
    from fesed.closures import FluidForceConfig
    from fesed.column import ColumnConfig, ColumnSolver
    from fesed.coupling.loop import ColumnFluid, CoupledSimulation, CouplingConfig
    from fesed.dem import DEM, ContactParams, PlaneWall

    d = 1.0e-3
    scale = (0.7405 / (1.0 - eps_f)) ** (1.0 / 3.0)
    a = math.sqrt(2.0) * d * scale
    cells = (2, 4, 2)
    x = fcc_positions(cells, d, scale)
    W = cells[0] * a
    H = 2.0 * cells[1] * a
    dpdx = -10.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dem = DEM(x, 0.5 * d, RHO_S, (0, 0, 0), (W, H, W), (True, False, True),
                  contact=ContactParams(kn=20.0, restitution=0.01, friction=0.4), dt=5e-5, skin=0.2 * d,
                  walls=(PlaneWall((0, 0, 0), (0, 1, 0)),), gravity=(0, 0, 0), frozen=np.ones(len(x), bool))
        cfg = ColumnConfig(H=H, n_cells=40, grading=0.0, period=None, dpdx=dpdx, dt=fluid_dt,
                           closure="laminar")
        fluid = ColumnFluid(ColumnSolver(cfg, implicit_drag=implicit), W * W)
        coupling = CouplingConfig(forces=FluidForceConfig(drag="syamlal-obrien", gravity=(0, 0, 0)),
                                  averaging=AveragingParams(bandwidth=2 * d, cap=cap), threads=1,
                                  implicit_drag=implicit)
        sim = CoupledSimulation(fluid, dem, coupling)
    u_free = abs(dpdx) * H**2 / (2 * RHO_F * 1e-6)  # the free column's top speed
    return sim, StabilityMonitor(1.0, fluid_max_speed=10.0 * u_free)


def eps_s_over_cap(cap: float = 0.4) -> dict:
    """The dense frozen bed (eps_f 0.36 lattice) averaged with a cap below its solid fraction: the eps_s-cap
    event (non-fatal by default) with the height of the largest uncapped value."""
    row = coupled_dense(eps_f=0.36, fluid_dt=1e-3, implicit=True, t_end=3e-3, cap=cap)
    row["case"] = "eps_s_over_cap"
    row["params"]["cap"] = cap
    return row


# ------------------------------------------------------------------------------------------ fluid
def fluid_cfl(cfl: float, convection: str = "newton", t_end: float = 2.0, n: int = 8) -> dict:
    """A 2D periodic channel (1 m x 1 m, n x n Q2-Q1 cells, nu = 1e-3 m^2/s, no-slip bed, free-slip top)
    started from a shear flow u = sin(pi y / 2) plus a vortex of amplitude 0.3 m/s, run for t_end at the
    dt that gives the cell Courant number ``cfl`` (OpenFOAM's, measured at t = 0); fluid speed bound
    10 x the initial maximum."""
    from fesed.fluid import ChannelConfig, FluidConfig, SchemeConfig
    from fesed.fluid.channel import VANSChannel

    def u0(x):
        out = np.zeros((2, x.shape[1]))
        out[0] = np.sin(0.5 * math.pi * x[1]) + 0.3 * np.cos(2 * math.pi * x[0]) * np.sin(math.pi * x[1])
        out[1] = 0.3 * np.sin(2 * math.pi * x[0]) * np.sin(math.pi * x[1])
        return out

    def build(dt):
        fluid = FluidConfig(nu=1e-3, dt=dt, scheme=SchemeConfig(convection=convection))
        cfg = ChannelConfig(length=1.0, height=1.0, depth=None, nx=n, ny=n, cell="quadrilateral",
                            forcing=None, start="rest", fluid=fluid)
        ch = VANSChannel(cfg)
        ch.solver.initialize(u0, t0=0.0)
        return ch.solver

    h = 1.0 / n
    mid = (np.arange(n) + 0.5) * h
    X, Y = np.meshgrid(mid, mid)
    c1 = float(np.max(np.abs(u0(np.stack([X.ravel(), Y.ravel()]))).sum(axis=0))) / h  # per unit dt
    dt = cfl / c1
    solver = build(dt)
    cfl0 = solver.courant_number()  # the solver's own measure at t = 0 (u interpolated to the midpoints)
    umax0 = float(np.max(np.abs(solver.u.x.array)))
    mon = StabilityMonitor(1.0, fluid_max_speed=10.0 * umax0)
    e0 = float(np.sum(solver.u.x.array ** 2))
    nsteps = max(2, int(math.ceil(t_end / dt)))
    t0 = time.perf_counter()
    res = guarded_run(solver.step, nsteps, lambda k: mon.check_fluid(solver, k, solver.t),
                      time=lambda: solver.t)
    wall = time.perf_counter() - t0
    ok = res.status == "ok"
    return _row("fluid_cfl", {"cfl": cfl, "convection": convection, "dt_s": dt, "cells": f"{n}x{n} Q2-Q1"},
                res,
                {"courant_start": cfl0,
                 "energy_ratio": float(np.sum(solver.u.x.array ** 2)) / e0 if ok else math.nan,
                 "courant_end": solver.courant_number() if ok else math.nan}, wall)


# ------------------------------------------------------------------------------------------ solvers
def forced_ksp_divergence(where: str = "averaging") -> dict:
    """The packed bed of :func:`coupled_dense` (eps_f 0.48) with the averaging's CG (or the column's KSP,
    switched from LU to CG) capped at one iteration: PETSc reports DIVERGED_ITS (-3), the solver raises,
    the report names the KSP reason, the sub-solve and the step."""
    sim, mon = dense_simulation(0.48, 1e-3, False)  # the column is driven along x: its solves have work
    if where == "averaging":
        for _, ksp in sim.averager._ops.values():
            ksp.setTolerances(rtol=1e-30, atol=1e-300, max_it=1)
    else:
        ksp = sim.fluid.solver._sub.ksp
        ksp.setType("cg")
        ksp.getPC().setType("jacobi")
        ksp.setTolerances(rtol=1e-30, atol=1e-300, max_it=1)
    res, wall = _run_coupled(sim, mon, 5)
    return _row("forced_ksp_divergence", {"where": where}, res, {}, wall)


def any_nan(obj) -> bool:
    """Whether a (nested) row holds a NaN or Inf float anywhere (rows must not)."""
    if isinstance(obj, dict):
        return any(any_nan(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return any(any_nan(v) for v in obj)
    if isinstance(obj, float):
        return not math.isfinite(obj)
    return False


__all__ = ["any_nan", "coupled_dense", "coupled_density", "coupled_high_re", "dem_bed", "dem_collision",
           "dem_overlap_start", "dem_shot", "dense_simulation", "eps_s_over_cap", "fcc_positions",
           "fluid_cfl", "forced_ksp_divergence"]
