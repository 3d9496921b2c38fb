"""Failure detectors of DEM, fluid and coupled runs: what broke, where and when, never silent garbage.

Each detector looks at the current state and returns ``None`` or a :class:`Failure`: the check that
fired, the quantity that broke with its value and limit, a location (particle id and position, the
contact point of a pair, or the height / point of a fluid dof) and, once the caller stamps it with
:meth:`Failure.at`, the step and time. The checks:

=================  ===================================================================================
``non-finite``     NaN or Inf in a particle's position, velocity or angular velocity
``overlap``        pair overlap above ``OVERLAP_LIMIT`` (10 %) of the smaller diameter of the pair
``wall-overlap``   particle-wall overlap above 10 % of the particle's diameter
``speed``          a particle faster than the scene-derived bound (``fesed.scene.checks.max_speed``:
                   ten times the speed the scene's energy allows, at most 0.1 r per step)
``fluid``          NaN or Inf in a fluid field, a fluid speed above a bound, or (checked every step) the
                   fluid velocity alternating in sign every step: a lagged explicit term at its limit
``solver``         a PETSc solve failed (KSP converged reason < 0, SNES divergence, NaN after a solve):
                   the column (``ColumnSolverError``), the VANS channel (``FluidSolveError``) and the
                   averaging (``AveragingSolveError``) raise; :func:`solver_failure` turns the exception
                   into a report
``eps_s-cap``      the averaged solid fraction exceeded its cap (``AveragingParams.cap``) and was clipped
``energy``         (opt-in, DEM without external work) mechanical energy above its initial value by more
                   than 10 % of a scale: energy made by a time step too large for the contacts
=================  ===================================================================================

The first four stop a run (``fatal``); eps_s above the cap is reported as an event with its location
(the averaging clips it by design, as SediFoam does) unless a caller asks for it to be fatal.

:func:`dem_failure` runs the particle checks on a ``fesed.dem.DEM`` (or anything with ``x``, ``v``,
``ids`` and optionally ``omega``, ``radius``, ``frozen``, ``contacts()``, ``walls``);
:class:`StabilityMonitor` bundles them for DEM and coupled loops; :func:`guarded_run` steps a
simulation with checks every few steps and returns (status, report) without raising, which is what the
stress tests and ``benchmarks/stability_map.py`` use. Values in reports are plain floats, None where
not finite, so a report's JSON never carries NaN as a number.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

OVERLAP_LIMIT = 0.10
SOLVER_ERRORS = ("ColumnSolverError", "FluidSolveError", "AveragingSolveError", "SubSolveError")


def finite_or_none(v) -> float | None:
    """A finite float, or None (NaN / Inf / None)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _vec(a) -> list:
    return [finite_or_none(c) for c in np.asarray(a, dtype=float).ravel()]


@dataclass
class Failure:
    """One detected failure (see the module docstring for ``check``).

    quantity: what broke ("particle velocity", "pair overlap / d", "speed", "fluid u", "KSP converged
    reason", "eps_s", ...); value / limit: its value and the bound it crossed (None: not finite / none);
    location: dict (particle_id + position [m], particle_ids + contact point, height [m], field, ...);
    n_bad: how many particles / dofs are affected; step, time [s]: set by :meth:`at`.
    """

    check: str
    quantity: str
    value: float | None
    limit: float | None
    location: dict = field(default_factory=dict)
    n_bad: int = 1
    detail: str = ""
    fatal: bool = True
    step: int | None = None
    time: float | None = None

    def at(self, step: int | None, time: float | None) -> Failure:
        """Stamp with the step and time [s] where it was found (keeps an existing stamp)."""
        if self.step is None:
            self.step = None if step is None else int(step)
        if self.time is None:
            self.time = finite_or_none(time)
        return self

    @property
    def message(self) -> str:
        when = f"step {self.step}" if self.step is not None else "unknown step"
        t = f" (t = {self.time:.6g} s)" if self.time is not None else ""
        val = "NaN/Inf" if self.value is None else f"{self.value:.4g}"
        lim = "" if self.limit is None else f" > limit {self.limit:.4g}"
        if self.check == "solver":
            val = "unknown" if self.value is None else f"{self.value:.0f}"
            lim = " (< 0: diverged)" if self.value is not None and self.value < 0 else ""
        where = _format_location(self.location)
        extra = f"; {self.detail}" if self.detail else ""
        return (f"{self.check} at {when}{t}: {self.quantity} = {val}{lim} at {where}; {self.n_bad} affected"
                f"{extra}")

    def to_dict(self) -> dict:
        """JSON-ready (no NaN as a number)."""
        return {"check": self.check, "quantity": self.quantity, "value": finite_or_none(self.value),
                "limit": finite_or_none(self.limit), "location": _clean(self.location), "n_bad": int(self.n_bad),
                "step": self.step, "time": finite_or_none(self.time), "fatal": bool(self.fatal),
                "detail": self.detail, "message": self.message}

    def blow_up_dict(self) -> dict:
        """The report in the shape of ``fesed.runs.dem_only.find_blow_up`` (particle_id, position, velocity,
        reason, n_bad_particles; particle_id -1 for a fluid failure) plus the fields of :meth:`to_dict`."""
        loc = self.location
        pid = loc.get("particle_id", loc.get("particle_ids", [-1])[0] if "particle_ids" in loc else -1)
        pos = loc.get("position", loc.get("point", [math.nan] * 3))
        if "height" in loc and "point" not in loc and "position" not in loc:
            pos = [math.nan, loc["height"], math.nan]
        reason = self.detail or f"{self.quantity} {self.check}"
        out = {"particle_id": int(pid), "position": [float(c) if c is not None else math.nan for c in pos],
               "velocity": loc.get("velocity", [math.nan] * 3), "reason": reason,
               "n_bad_particles": int(self.n_bad) if pid >= 0 else 0, "where": _format_location(loc)}
        out.update({k: v for k, v in self.to_dict().items() if k not in ("message", "step", "time")})
        return out


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return finite_or_none(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _format_location(loc: dict) -> str:
    def fmt(p):
        return "(" + ", ".join("nan" if c is None or not math.isfinite(c) else f"{c:.4g}" for c in p) + ") m"

    parts = []
    if "particle_id" in loc:
        parts.append(f"particle id {loc['particle_id']}")
    if "particle_ids" in loc:
        parts.append(f"particles {loc['particle_ids'][0]} and {loc['particle_ids'][1]}")
    if "wall" in loc:
        parts.append(f"wall {loc['wall']}")
    if "position" in loc:
        parts.append(fmt(loc["position"]))
    if "point" in loc:
        parts.append(fmt(loc["point"]))
    if "height" in loc and "point" not in loc:
        parts.append(f"height y = {loc['height']:.4g} m" if loc["height"] is not None else "height nan")
    if "field" in loc:
        parts.append(f"field '{loc['field']}'")
    if "subsolve" in loc:
        parts.append(f"sub-solve '{loc['subsolve']}'")
    return ", ".join(parts) or "unknown location"


# ------------------------------------------------------------------------------------------ particles
def particle_nonfinite(ids, x, v, omega=None) -> Failure | None:
    """NaN/Inf in any particle's position, velocity (or angular velocity)."""
    x, v = np.asarray(x, dtype=float), np.asarray(v, dtype=float)
    ok = np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1)
    what = "position or velocity"
    if omega is not None:
        ok &= np.isfinite(np.asarray(omega, dtype=float)).all(axis=1)
        what = "position, velocity or angular velocity"
    if ok.all():
        return None
    k = int(np.flatnonzero(~ok)[0])
    bad_x = not np.isfinite(x[k]).all()
    bad_v = not np.isfinite(v[k]).all()
    quantity = "particle position" if bad_x else "particle velocity" if bad_v else "particle angular velocity"
    return Failure("non-finite", quantity, None, None,
                   {"particle_id": int(np.asarray(ids)[k]), "position": _vec(x[k]), "velocity": _vec(v[k])},
                   n_bad=int((~ok).sum()), detail=f"NaN/Inf {what}")


def particle_speed(ids, x, v, bound: float) -> Failure | None:
    """A particle faster than ``bound`` [m/s] (the fastest one is reported)."""
    v = np.asarray(v, dtype=float)
    speed = np.linalg.norm(np.where(np.isfinite(v), v, 0.0), axis=1)
    over = speed > bound
    if not over.any():
        return None
    k = int(np.argmax(speed))
    return Failure("speed", "speed", float(speed[k]), float(bound),
                   {"particle_id": int(np.asarray(ids)[k]), "position": _vec(np.asarray(x)[k]),
                    "velocity": _vec(v[k])}, n_bad=int(over.sum()),
                   detail=f"speed {speed[k]:.4g} m/s > dem.max_speed {bound:.4g} m/s")


def _pair_ratios(dem):
    """(contacts, row of i, row of j, rows held, overlap / d_min per touching pair) of ``dem``, pairs of two
    frozen grains at 0; None without ``dem.contacts()``, grains or touching pairs."""
    contacts = getattr(dem, "contacts", None)
    if contacts is None or dem.n == 0:
        return None
    c = contacts()
    if len(c.overlap) == 0:
        return None
    # rows with ghosts: a partner may be another MPI rank's grain (fesed.dem.decomposition), which only
    # this rank's ghost rows hold; an owned row comes first among the images of the same id (stable sort)
    m = dem.n + int(getattr(dem, "ng", 0)) if hasattr(dem, "_ids") else dem.n
    ids = np.asarray(dem._ids[:m] if m > dem.n else dem.ids)
    order = np.argsort(ids, kind="stable")
    ri = order[np.searchsorted(ids, c.i, sorter=order)]
    rj = order[np.searchsorted(ids, c.j, sorter=order)]
    r = np.asarray(dem._radius[:m] if m > dem.n else dem.radius)
    frozen = np.asarray(dem._frozen[:m] if m > dem.n else getattr(dem, "frozen", np.zeros(dem.n, bool)))
    ratio = np.asarray(c.overlap) / (2.0 * np.minimum(r[ri], r[rj]))
    ratio = np.where(frozen[ri] & frozen[rj], 0.0, ratio)
    return c, ri, rj, m, ratio


def max_overlap_ratio(dem) -> float:
    """The largest pair overlap / d_min [-] of this rank's touching pairs (0 with none; pairs of two frozen
    grains left out), as :func:`pair_overlap` measures it; NaN for engines without ``dem.contacts()``."""
    if getattr(dem, "contacts", None) is None:
        return math.nan
    found = _pair_ratios(dem)
    return 0.0 if found is None else float(np.max(found[4]))


def pair_overlap(dem, limit: float = OVERLAP_LIMIT) -> Failure | None:
    """The pair with the largest overlap / d_min above ``limit`` (d_min: the smaller diameter of the pair;
    pairs of two frozen grains are not checked). Needs ``dem.contacts()``; None for engines without it."""
    found = _pair_ratios(dem)
    if found is None:
        return None
    c, ri, rj, m, ratio = found
    r = np.asarray(dem._radius[:m] if m > dem.n else dem.radius)
    over = ratio > limit
    if not over.any():
        return None
    k = int(np.argmax(ratio))
    a, b = int(ri[k]), int(rj[k])
    x = np.asarray(dem._x[:m] if m > dem.n else dem.x)
    # the contact point on the line of centres, the partner taken as its nearest periodic image
    d = x[b] - x[a]
    per = np.asarray(getattr(dem, "periodic", (False,) * 3), dtype=bool)
    if per.any():
        box = np.asarray(dem.hi, dtype=float) - np.asarray(dem.lo, dtype=float)
        d = np.where(per, d - box * np.round(d / np.where(per, box, 1.0)), d)
    point = x[a] + d / max(float(np.linalg.norm(d)), 1e-300) * (r[a] - 0.5 * float(c.overlap[k]))
    return Failure("overlap", "pair overlap / d", float(ratio[k]), float(limit),
                   {"particle_ids": [int(c.i[k]), int(c.j[k])], "particle_id": int(c.i[k]),
                    "position": _vec(x[a]), "point": _vec(point), "overlap_m": float(c.overlap[k])},
                   n_bad=int(over.sum()),
                   detail=f"pair overlap {c.overlap[k]:.4g} m = {ratio[k]:.3g} d > {limit:g} d")


def wall_overlap(dem, limit: float = OVERLAP_LIMIT) -> Failure | None:
    """The mobile particle with the largest wall overlap / d above ``limit``."""
    walls = tuple(getattr(dem, "walls", ()) or ())
    if not walls or dem.n == 0:
        return None
    x, r = np.asarray(dem.x), np.asarray(dem.radius)
    mobile = ~np.asarray(getattr(dem, "frozen", np.zeros(dem.n, bool)))
    best = (0.0, -1, -1)
    n_over = 0
    for w, wall in enumerate(walls):
        nrm = np.asarray(wall.normal, dtype=float)
        nrm = nrm / np.linalg.norm(nrm)
        h = (x - np.asarray(wall.point, dtype=float)) @ nrm
        ratio = np.where(mobile & np.isfinite(h), (r - h) / (2.0 * r), 0.0)
        n_over += int(np.count_nonzero(ratio > limit))
        k = int(np.argmax(ratio))
        if ratio[k] > best[0]:
            best = (float(ratio[k]), w, k)
    if best[0] <= limit:
        return None
    ratio, w, k = best
    return Failure("wall-overlap", "wall overlap / d", ratio, float(limit),
                   {"particle_id": int(np.asarray(dem.ids)[k]), "wall": w, "position": _vec(x[k])},
                   n_bad=n_over,
                   detail=f"wall overlap {ratio * 2 * r[k]:.4g} m = {ratio:.3g} d > {limit:g} d")


def mechanical_energy(dem) -> float:
    """Kinetic + gravitational (relative to y = 0 along the gravity vector) + normal spring energy
    0.5 k_n delta^2 of the pairs and walls [J] of the mobile grains (a DEM without external work can only
    lose it: the dashpots and friction dissipate)."""
    m = np.asarray(dem.mass)
    mob = ~np.asarray(dem.frozen)
    x = np.asarray(dem.x)
    e = dem.kinetic_energy() - float(np.sum(m[mob] * (x[mob] @ np.asarray(dem.gravity))))
    kn = dem.contact.kn
    c = dem.contacts()
    e += 0.5 * kn * float(np.sum(np.asarray(c.overlap) ** 2))
    r = np.asarray(dem.radius)
    for wall in getattr(dem, "walls", ()):
        h = (x - np.asarray(wall.point)) @ np.asarray(wall.normal)
        ov = np.where(mob, np.maximum(r - h, 0.0), 0.0)
        e += 0.5 * kn * float(np.sum(ov**2))
    return float(e)


def energy_gain(dem, e_ref: float, scale: float, limit: float = 0.10) -> Failure | None:
    """Mechanical energy above its reference ``e_ref`` by more than ``limit`` * ``scale`` [J] (scale: e.g.
    the initial kinetic energy, or m g d of the grains): energy created by the integration (a time step too
    large for the contacts), which the speed bound may not see in a small system."""
    e = mechanical_energy(dem)
    gain = (e - e_ref) / scale if scale > 0 else 0.0
    if math.isfinite(gain) and gain <= limit:
        return None
    return Failure("energy", "energy gain / reference", finite_or_none(gain), float(limit),
                   {"field": "mechanical energy", "energy_J": finite_or_none(e), "reference_J": float(e_ref)},
                   n_bad=int(dem.n),
                   detail=f"mechanical energy {e:.4g} J exceeds its reference {e_ref:.4g} J by {gain:.3g} x "
                   f"{scale:.3g} J (limit {limit:g})")


def dem_failure(dem, max_speed: float, overlap_limit: float | None = OVERLAP_LIMIT) -> Failure | None:
    """The first failure of the particles: non-finite, then overlap (pairs, walls), then speed.
    ``overlap_limit`` None skips the overlap checks."""
    ids, x, v = np.asarray(dem.ids), np.asarray(dem.x), np.asarray(dem.v)
    omega = getattr(dem, "omega", None)
    bad = particle_nonfinite(ids, x, v, None if omega is None else np.asarray(omega))
    if bad is None and overlap_limit is not None:
        bad = pair_overlap(dem, overlap_limit) or wall_overlap(dem, overlap_limit)
    if bad is None:
        bad = particle_speed(ids, x, v, max_speed)
    return bad


def energy_bound_speed(v0_max: float, g: float, extent: float, d_min: float, dt: float) -> float:
    """The scene-derived speed bound of ``fesed.scene.checks.max_speed`` for runs built without a scene:
    10 (v0_max + sqrt(2 g extent)), at most 0.1 (d_min / 2) / dt [m/s]."""
    v_energy = 10.0 * (v0_max + math.sqrt(2.0 * abs(g) * extent))
    v_step = 0.1 * 0.5 * d_min / dt
    return min(v_energy, v_step) if v_energy > 0 else v_step


# ------------------------------------------------------------------------------------------ fluid
def _dof_points(func) -> np.ndarray:
    V = func.function_space
    bs = V.dofmap.index_map_bs
    pts = V.tabulate_dof_coordinates()
    return np.repeat(pts, bs, axis=0) if bs > 1 else pts


def _fluid_location(func, k: int, gdim: int) -> dict:
    p = _dof_points(func)[k]
    name = func.name
    if gdim == 1:  # the 1DV column: its only coordinate is the height
        return {"field": name, "dof": int(k), "height": finite_or_none(p[0])}
    return {"field": name, "dof": int(k), "point": _vec(p[:3]), "height": finite_or_none(p[1])}


def fluid_nonfinite(func, *, gdim: int | None = None) -> Failure | None:
    """NaN/Inf in a dolfinx Function's local values (the first bad dof's coordinate reported)."""
    arr = np.asarray(func.x.array)
    bad = ~np.isfinite(arr)
    if not bad.any():
        return None
    gdim = func.function_space.mesh.geometry.dim if gdim is None else gdim
    k = int(np.flatnonzero(bad)[0])
    return Failure("fluid", f"fluid {func.name}", None, None, _fluid_location(func, k, gdim),
                   n_bad=int(bad.sum()), detail=f"NaN/Inf fluid {func.name}")


def fluid_speed(func, bound: float) -> Failure | None:
    """Largest |u| of a (vector) velocity Function above ``bound`` [m/s] (the dof's point reported)."""
    V = func.function_space
    bs = V.dofmap.index_map_bs
    arr = np.asarray(func.x.array).reshape(-1, bs)
    speed = np.linalg.norm(np.where(np.isfinite(arr), arr, 0.0), axis=1)
    if not (speed > bound).any():
        return None
    k = int(np.argmax(speed))
    gdim = V.mesh.geometry.dim
    pts = V.tabulate_dof_coordinates()
    loc = ({"field": func.name, "dof": k, "height": finite_or_none(pts[k, 0])} if gdim == 1 else
           {"field": func.name, "dof": k, "point": _vec(pts[k, :3]), "height": finite_or_none(pts[k, 1])})
    return Failure("fluid", f"fluid speed |{func.name}|", float(speed[k]), float(bound), loc,
                   n_bad=int(np.count_nonzero(speed > bound)),
                   detail=f"fluid speed {speed[k]:.4g} m/s > {bound:.4g} m/s")


def fluid_oscillation(func, history: list, share: float = 0.1) -> Failure | None:
    """The step-to-step (odd-even in time) oscillation of a lagged explicit term at its stability limit:
    at some dof the change u^n - u^(n-1) alternates in sign at every one of the last len(history) - 1
    steps, with a mean size above ``share`` of max |u| (``history``: the values at consecutive steps,
    oldest first). Bounded, so no other check sees it, but not the flow. Physical oscillations resolved in
    time (a wave over thousands of steps) never alternate every step."""
    h = np.asarray(history)
    du = np.diff(h, axis=0)
    alternating = np.all(du[1:] * du[:-1] < 0.0, axis=0)
    scale = float(np.max(np.abs(h[-1])))
    size = np.mean(np.abs(du), axis=0)
    bad = alternating & (size > share * scale) & (scale > 0)
    if not bad.any():
        return None
    k = int(np.argmax(np.where(bad, size, 0.0)))
    loc = _fluid_location(func, k, func.function_space.mesh.geometry.dim)
    return Failure("fluid", f"fluid {func.name} step-to-step oscillation / max |{func.name}|",
                   float(size[k]) / scale, float(share), loc, n_bad=int(bad.sum()),
                   detail=f"fluid {func.name} alternates in sign every step for {len(du)} steps at "
                   f"{int(bad.sum())} dof(s), mean change {size[k]:.3g} m/s (max |{func.name}| "
                   f"{scale:.3g} m/s)")


def fluid_velocity(fluid):
    """The velocity Function of a coupling fluid (ColumnFluid / ChannelFluid) or a solver."""
    solver = getattr(fluid, "solver", fluid)
    return solver.u


def eps_s_cap(averager, fields=None, cap: float | None = None) -> Failure | None:
    """eps_s above the averaging's cap in the last average (``averager.n_capped`` dofs): the dof of the
    largest uncapped value (``averager.eps_s_peak`` when recorded) or of the first capped one."""
    n = int(getattr(averager, "n_capped", 0))
    if n == 0:
        return None
    cap = averager.params.cap if cap is None else cap
    eps = averager.eps_s
    peak = getattr(averager, "eps_s_peak", None)
    if peak is not None:
        value, k = peak
    else:
        arr = np.asarray(eps.x.array)
        k = int(np.argmax(arr))
        value = float(arr[k])
    gdim = eps.function_space.mesh.geometry.dim
    loc = _fluid_location(eps, int(k), gdim)
    loc["field"] = "eps_s"
    vol = getattr(fields, "capped_volume", None)
    detail = f"eps_s {value:.4g} above the cap {cap:g} on {n} dof(s), clipped"
    if vol is not None:
        detail += f" ({vol:.3g} m^3 of solid removed)"
    return Failure("eps_s-cap", "eps_s", float(value), float(cap), loc, n_bad=n, detail=detail, fatal=False)


# ------------------------------------------------------------------------------------------ solvers
def is_solver_error(exc: BaseException) -> bool:
    """Whether ``exc`` is one of the fluid / averaging solver failures (by class name, so that this module
    imports neither PETSc nor DOLFINx)."""
    return any(cls.__name__ in SOLVER_ERRORS for cls in type(exc).__mro__)


def solver_failure(exc: BaseException, step: int | None = None, time: float | None = None) -> Failure:
    """A report of a solver exception: which solve, the PETSc converged reason where the message has one
    (KSP reason < 0: diverged), the field, and the solver's own step and time where it knows them."""
    text = str(exc)
    m = re.search(r"reason (-?\d+)", text)
    reason = int(m.group(1)) if m else None
    name = type(exc).__name__
    loc: dict = {}
    if name == "ColumnSolverError":  # the solver's own step and time (the start of the failed step)
        loc = {"field": exc.field, "subsolve": "column"}
        step, time = exc.step, exc.t
    elif name == "FluidSolveError":  # the solver's own step and time (the end of the failed step)
        loc = {"field": "u" if exc.subsolve in ("momentum", "correction") else "p", "subsolve": exc.subsolve}
        step, time = exc.step, exc.t
    elif name == "AveragingSolveError":
        pm = re.search(r"KSP '([^']*)'", text)
        loc = {"field": "averaged fields", "subsolve": pm.group(1) if pm else "averaging"}
    else:
        loc = {"field": getattr(exc, "field", "?"), "subsolve": "?"}
    if "KSP" in text:
        quantity = "KSP converged reason"
    elif "SNES" in text:
        quantity = "SNES converged reason"
    else:
        quantity = "solution (non-finite after the solve)" if "finite" in text or "NaN" in text else "solve"
    f = Failure("solver", quantity, reason, 0 if reason is not None else None, loc, n_bad=0,
                detail=f"{name}: {text}")
    return f.at(step, time)


# ------------------------------------------------------------------------------------------ monitor
class StabilityMonitor:
    """The checks of a DEM or coupled loop. ``max_speed`` [m/s]: particle speed bound; ``overlap_limit``:
    fraction of d (None: off); ``fluid_max_speed`` [m/s] (None: only NaN/Inf checked); ``cap_fatal``: stop
    on eps_s above the cap (default: an event). ``events`` holds the non-fatal reports (the first of each
    check), ``checks`` counts the calls."""

    def __init__(self, max_speed: float, *, overlap_limit: float | None = OVERLAP_LIMIT,
                 fluid_max_speed: float | None = None, cap_fatal: bool = False, energy: tuple | None = None,
                 oscillation: int | None = 8):
        self.max_speed, self.overlap_limit = float(max_speed), overlap_limit
        self.fluid_max_speed, self.cap_fatal = fluid_max_speed, cap_fatal
        self.energy = energy  # (e_ref, scale[, limit]) for energy_gain (DEM without external work), or None
        # fluid_oscillation over this many consecutive checks (meaningful when checked every step), or None
        self.oscillation, self._u_history = oscillation, []
        self.events: list[Failure] = []
        self.checks = 0

    def check_dem(self, dem, step: int, time: float) -> Failure | None:
        self.checks += 1
        bad = dem_failure(dem, self.max_speed, self.overlap_limit)
        if bad is None and self.energy is not None:
            bad = energy_gain(dem, *self.energy)
        return None if bad is None else bad.at(step, time)

    def check_fluid(self, fluid, step: int, time: float) -> Failure | None:
        u = fluid_velocity(fluid)
        bad = fluid_nonfinite(u)
        if bad is None and self.fluid_max_speed is not None:
            bad = fluid_speed(u, self.fluid_max_speed)
        if bad is None and self.oscillation:
            self._u_history = (self._u_history + [np.array(u.x.array)])[-(self.oscillation + 2):]
            if len(self._u_history) == self.oscillation + 2:
                bad = fluid_oscillation(u, self._u_history)
        return None if bad is None else bad.at(step, time)

    def check_coupled(self, sim, step: int, time: float) -> Failure | None:
        """DEM, fluid and eps_s checks of a ``fesed.coupling.loop.CoupledSimulation``."""
        bad = self.check_dem(sim.dem, step, time) or self.check_fluid(sim.fluid, step, time)
        if bad is not None:
            return bad
        cap = eps_s_cap(sim.averager, sim.fields)
        if cap is not None:
            cap.fatal = self.cap_fatal
            cap.at(step, time)
            if cap.fatal:
                return cap
            if not any(e.check == cap.check for e in self.events):
                self.events.append(cap)
        return None


@dataclass
class GuardedResult:
    """What :func:`guarded_run` returns: status "ok" / "caught" (a fatal report) / "error" (an exception
    that no detector explains, kept as text), the report, steps done and the non-fatal events."""

    status: str
    failure: Failure | None
    steps: int
    events: list = field(default_factory=list)
    error: str | None = None

    def to_dict(self) -> dict:
        return {"status": self.status, "failure": None if self.failure is None else self.failure.to_dict(),
                "steps": self.steps, "events": [e.to_dict() for e in self.events], "error": self.error}


def guarded_run(step, nsteps: int, check, *, every: int = 1, time=None) -> GuardedResult:
    """Call ``step()`` ``nsteps`` times and ``check(k)`` (k: steps done; returns a Failure or None) every
    ``every`` steps and at the end; a solver exception becomes a ``solver`` report, any other exception
    status "error". ``time()``: the current time, for the stamp of solver reports."""
    k = 0
    try:
        while k < nsteps:
            step()
            k += 1
            if k % every == 0 or k == nsteps:
                bad = check(k)
                if bad is not None and bad.fatal:
                    return GuardedResult("caught", bad, k)
    except Exception as e:  # noqa: BLE001 - every failure becomes a report
        if is_solver_error(e):
            return GuardedResult("caught", solver_failure(e, k + 1, time() if time else None), k)
        return GuardedResult("error", None, k, error=f"{type(e).__name__}: {e}")
    return GuardedResult("ok", None, k)


__all__ = ["OVERLAP_LIMIT", "Failure", "GuardedResult", "StabilityMonitor", "dem_failure",
           "energy_bound_speed",
           "energy_gain", "fluid_oscillation", "mechanical_energy",
           "eps_s_cap", "fluid_nonfinite", "fluid_speed", "fluid_velocity", "guarded_run", "is_solver_error",
           "finite_or_none", "max_overlap_ratio", "pair_overlap", "particle_nonfinite", "particle_speed",
           "solver_failure", "wall_overlap"]
