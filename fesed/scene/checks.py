"""Cross-field physics of a scene: the checks that span several tables, and the quantities derived from it.

:func:`check_scene` runs on a type-checked scene whose derived defaults (``contact.kt``, ``dem.skin``) are
filled in, and returns one message per problem: which tables a scene of its kind (DEM, fluid, coupled) may
have; particles inside the domain and clear of the walls and of each other, walls that do not cross a
periodic axis, the time step against the contact time; the fluid's forcing, options and the solvers' own
validation (their ValueErrors, reworded with the scene's dotted keys). The other functions give numbers
that follow from a scene: :func:`population`, :func:`scene_contact_time`, :func:`effective_gravity`,
:func:`max_speed` and :func:`derive` (DEM step counts and warnings); :func:`fluid_config` (the solver's
configuration object) and :func:`derive_fluid` (fluid step counts, warnings and the active models).
"""

from __future__ import annotations

import difflib
import math
import os
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from fesed.column.config import ColumnConfig
from fesed.dem.params import contact_time, max_steps_fraction  # the engine's t_c, so the scene's dt guard and the engine's agree
from fesed.fluid.config import (
    SUBSOLVES,
    ChannelConfig,
    FluidConfig,
    OscillatoryForcing,
    SchemeConfig,
    SGSConfig,
    SteadyForcing,
)
from fesed.scene.schema import AUTO, Interval, SceneError, fmt, out_of_range

if TYPE_CHECKING:
    from fesed.scene.tables import Domain, Fluid, Particles, Scene, Wall


@dataclass(frozen=True)
class Population:
    """The initial particles in numbers: count, diameters (m), lightest mass (kg), densities, speed (m/s)."""

    n: int
    d_min: float
    d_max: float
    m_min: float
    rho_min: float
    rho_max: float
    speed_max: float

    @property
    def m_eff(self) -> float:
        """Effective mass (kg) of the lightest pair, m_min / 2: the one that limits the time step."""
        return self.m_min / 2.0


def population(p: Particles, domain: Domain | None = None) -> Population:
    """Summary of the initial particles of ``p`` (zeros when there are none). A sheet-flow bed's count
    follows from the box (``domain``; without it the count is 0, the sizes and densities are right)."""
    if p.bed is not None:
        b = p.bed
        n = 0
        if domain is not None:
            from fesed.sheetflow.bed import hex_grid, total_count

            lx, lz = domain.hi[0] - domain.lo[0], domain.hi[2] - domain.lo[2]
            n = total_count(hex_grid(lx, lz, b.diameter), b.count, b.depth) if lx > 0 and lz > 0 else 0
        m = b.density * math.pi / 6.0 * b.diameter**3
        return Population(n, b.diameter, b.diameter, m, b.density, b.density, 0.0)
    if p.lattice is not None:
        lat = p.lattice
        d, rho = np.array([lat.diameter]), np.array([lat.density])
        n, speed = int(np.prod(lat.counts)), 0.0
    elif p.list:
        d = np.array([s.diameter for s in p.list])
        rho = np.array([s.density for s in p.list])
        n, speed = len(p.list), float(max(np.linalg.norm(s.velocity) for s in p.list))
    else:
        return Population(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with np.errstate(over="ignore", under="ignore"):  # absurd sizes are refused by _check_grain_numbers
        m = rho * math.pi / 6.0 * d**3
    return Population(
        n, float(d.min()), float(d.max()), float(m.min()), float(rho.min()), float(rho.max()), speed
    )


def scene_contact_time(scene: Scene) -> float:
    """Contact time (s) of the lightest pair (m_eff = m_min / 2), the one that limits the time step.

    Linear law: pi / (omega_0 sqrt(1 - zeta^2)) (fesed.dem.params.contact_time). Hertz-Mindlin: the head-on
    collision at contact.impact_speed v, t_c = T_c(beta(e)) delta_0 / v with delta_0 = (15 m_eff v^2 /
    (16 E* sqrt(R*)))^(2/5), R* = d_min / 4 (fesed.dem.hertz.contact_time; undamped 2.868 (m_eff^2 /
    (R* E*^2 v))^(1/5)): the same function as the engine's guard."""
    c, pop = scene.contact, population(scene.particles)
    if c.law == "hertz-mindlin":
        from fesed.dem import hertz

        e_star = hertz.effective_modulus(c.youngs_modulus, c.poisson_ratio)
        return hertz.contact_time(e_star, pop.d_min / 4.0, pop.m_eff, c.restitution, c.impact_speed)
    return contact_time(c.kn, pop.m_eff, c.restitution)


def effective_gravity(scene: Scene, density: float) -> np.ndarray:
    """Gravity (m/s2) felt by a particle of ``density`` (kg/m3) after buoyancy: g (1 - rho_f / rho_s)."""
    return np.asarray(scene.body.gravity) * (1.0 - scene.body.buoyancy_density / density)


def max_speed(scene: Scene) -> float:
    """Derived blow-up bound (m/s) when ``dem.max_speed`` is not given.

    Ten times the largest speed the scene's energy allows one particle (initial speed plus a fall across
    the largest box extent), but no more than moving 0.1 radius per step, which no resolved contact allows.
    """
    pop = population(scene.particles, scene.domain)
    # 1 - rho_f/rho_s is monotonic in rho_s: net gravity is strongest for the lightest or the heaviest grain
    g = max(float(np.linalg.norm(effective_gravity(scene, rho))) for rho in (pop.rho_min, pop.rho_max))
    extent = float(max(np.subtract(scene.domain.hi, scene.domain.lo)))
    v_energy = 10.0 * (pop.speed_max + math.sqrt(2.0 * g * extent))
    v_step = 0.1 * (pop.d_min / 2.0) / scene.dem.dt
    return min(v_energy, v_step) if v_energy > 0 else v_step


def check_initial_state(scene: Scene) -> list[str]:
    """An initial state already beyond the blow-up detectors (a listed grain faster than dem.max_speed)
    would be reported as a blow-up at step 1; it is a scene error instead, naming the first such grain."""
    bound = scene.dem.max_speed
    speeds = [float(np.linalg.norm(s.velocity)) for s in scene.particles.list]
    fast = [i for i, v in enumerate(speeds) if v > bound]
    if not fast:
        return []
    i, more = fast[0], len(fast) - 1
    return [f"particles.list[{i}].velocity = {list(scene.particles.list[i].velocity)} m/s: speed "
            f"{fmt(speeds[i])} m/s is above the blow-up bound dem.max_speed = {fmt(bound)} m/s (allowed "
            "speeds "
            f"[0, {fmt(bound)}] m/s)" + (f", and so are {more} more listed grains" if more else "")
            + ": the run would stop at its first step; lower the speed, or set a smaller dem.dt or a larger "
            "dem.max_speed"]


# ---------------------------------------------------------------------------------------------- checks
def check_scene(scene: Scene) -> list[str]:
    """Cross-field checks of a type-checked scene; returns one message per problem."""
    errs = _check_name(scene) + _check_tables(scene) + check_threads(scene)
    if scene.particles is not None:
        dem = _check_domain(scene) + _check_walls(scene) + _check_friction(scene) + _check_contact_law(scene)
        if not (errs or dem):  # particle checks need a sound box and walls
            dem = _check_particles(scene)
        if not (errs or dem):  # the time step needs particles with a finite mass and contact time
            dem = _check_grain_numbers(scene) or _check_time(scene) + _check_measure(scene)
        errs += dem
    if scene.fluid is not None:
        fluid = _check_fluid(scene)
        errs += fluid
        if scene.particles is not None and not (errs or fluid):
            errs += _check_coupling(scene)
    errs += _check_sheetflow(scene)
    if not errs:
        errs += _check_work(scene)
    if scene.coupling is not None and (scene.particles is None or scene.fluid is None):
        missing = "[particles]" if scene.particles is None else "[fluid]"
        errs.append(
            f"[coupling] couples particles to a fluid, but the scene has no {missing}: remove [coupling] "
            f"or add {missing}"
        )
    return errs


def available_threads() -> tuple[int, str]:
    """How many Numba threads this process may start, and where that number comes from: NUMBA_NUM_THREADS
    when set (Numba's pool size, which it refuses to exceed), else the cores this process may run on
    (os.sched_getaffinity: a batch system's or taskset's share, not the machine's total)."""
    env = os.environ.get("NUMBA_NUM_THREADS", "").strip()
    if env.isdigit() and int(env) >= 1:
        return int(env), f"NUMBA_NUM_THREADS = {env}"
    return _affinity(), f"{_affinity()} core(s) available to this process"


def _affinity() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no sched_getaffinity (macOS)
        return os.cpu_count() or 1


def _node_ranks() -> int:
    """MPI ranks started on this node, as the launcher announces them (1 without one)."""
    for var in ("OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS", "MV2_COMM_WORLD_LOCAL_SIZE"):
        if os.environ.get(var, "").isdigit():
            return int(os.environ[var])
    from fesed.parallel import launched_size

    return launched_size()


def resolve_threads(value: int | str) -> int:
    """The thread count a ``dem.threads`` / ``coupling.threads`` value means in this process.

    An integer is itself. "auto" is :func:`available_threads`, and under mpirun that divided among the
    ranks started on this node (at least 1): 2 ranks on 2 cores run one thread each instead of four threads
    fighting for two cores. (A rank that mpirun binds to one core sees one core already; the division then
    errs on the side of fewer threads, never more.)"""
    if value != AUTO:
        return int(value)
    return max(1, available_threads()[0] // _node_ranks())


def check_threads(scene: Scene) -> list[str]:
    """dem.threads and coupling.threads within [1, available threads]: more would make Numba fail mid-run.
    The one place where thread counts meet the machine: "auto" is resolved by :func:`resolve_threads`."""
    n, source = available_threads()
    keys = []
    if scene.dem is not None:
        keys.append(("dem.threads", scene.dem.threads))
    if scene.coupling is not None:
        keys.append(("coupling.threads", scene.coupling.threads))
    return [out_of_range(key, value, Interval(1, n), None, f"{source}; Numba cannot start more threads")
            for key, value in keys if value != AUTO and value > n]


#: measured sizes of one particle snapshot (.vtu, binary): 1.7 kB for two grains, 889 kB for bed-settle's
#: 24,800 (36 bytes per grain); fluid fields (fluid.h5): fesed.fluid.output writes u, p, eps_f and k_sgs
#: interpolated onto the mesh's first-order nodes, at most dim + 3 doubles per vertex
SNAPSHOT_BYTES, SNAPSHOT_BYTES_PER_GRAIN = 1700.0, 36.0


def planned_work(scene: Scene) -> tuple[str, float, float, float]:
    """(step key, planned steps, planned outputs, estimated output volume in bytes) of a checked scene.

    Floats, not integers: a scene with dem.dt = 1e-300 plans 4e296 steps, which must be counted, not run."""
    if scene.particles is not None:
        key, dt, t0 = "dem.dt", scene.dem.dt, 0.0
    else:
        cfg = fluid_config(scene.fluid)
        key, dt, t0 = f"fluid.{scene.fluid.mode}.dt", _fluid_dt(cfg), cfg.t0
    steps = max(1.0, (scene.run.t_end - t0) / dt)
    ratio = scene.run.output_every / dt  # outputs come every round(ratio) steps, at least every step
    every = max(1.0, float(round(ratio))) if ratio < 1e15 else ratio
    outputs = 1.0 + math.ceil(steps / every)
    per_output = 0.0
    if scene.particles is not None and scene.output.particles:
        n = population(scene.particles, scene.domain).n
        per_output += SNAPSHOT_BYTES + SNAPSHOT_BYTES_PER_GRAIN * n
    if scene.fluid is not None and scene.fluid.mode == "channel" and scene.output.fields:
        cfg = fluid_config(scene.fluid)
        nodes = (cfg.nx + 1) * (cfg.ny + 1) * ((cfg.nz + 1) if cfg.dim == 3 else 1)
        per_output += 8.0 * (cfg.dim + 3) * nodes
    return key, steps, outputs, outputs * per_output


def _check_work(scene: Scene) -> list[str]:
    """Refuse runs that cannot finish or would fill the disk: planned steps above run.max_steps, outputs
    above run.max_output_gb (both overridable)."""
    run, errs = scene.run, []
    key, steps, outputs, volume = planned_work(scene)
    if steps > run.max_steps:
        errs.append(f"run.t_end = {fmt(run.t_end)} s with {key} = {fmt(_step_of(scene, key))} s plans "
                    f"{steps:.3g} steps, above run.max_steps = {fmt(run.max_steps)} (the allowed range of "
                    f"steps is [1, {fmt(run.max_steps)}]): choose a larger {key} or a shorter run.t_end, or "
                    f"raise run.max_steps if the run is meant to be this long")
    elif volume > run.max_output_gb * 1e9:
        errs.append(f"run.output_every = {fmt(run.output_every)} s plans {outputs:.3g} outputs of about "
                    f"{fmt(volume / outputs / 1e6)} MB, {fmt(volume / 1e9)} GB in all, above "
                    "run.max_output_gb "
                    f"= {fmt(run.max_output_gb)} GB (allowed: (0, {fmt(run.max_output_gb)}] GB): choose a "
                    f"larger run.output_every, set output.particles = false, or raise run.max_output_gb")
    return errs


def _step_of(scene: Scene, key: str) -> float:
    return scene.dem.dt if key == "dem.dt" else _fluid_dt(fluid_config(scene.fluid))


#: Coulomb friction above this is refused: with kt = 2/7 kn a contact slides only once its tangential
#: spring is stretched mu kn/kt = 3.5 mu normal overlaps, 35 at mu = 10, which no collision reaches: larger
#: values act exactly as mu = 10 (no slip) and are most likely a slip of the keyboard
FRICTION_MAX, FRICTION_WARN = 10.0, 1.0


def _check_friction(scene: Scene) -> list[str]:
    c = scene.contact
    return [out_of_range(f"contact.{key}", getattr(c, key), Interval(0.0, FRICTION_MAX), "1",
                         f"above {fmt(FRICTION_MAX)} no contact ever slides (sliding needs a tangential "
                         f"displacement of 3.5 mu normal overlaps with kt = 2/7 kn); measured friction of "
                         f"sand and glass is 0.1-0.8")
            for key in ("friction", "wall_friction") if getattr(c, key) > FRICTION_MAX
            and (key == "friction" or c.wall_friction != c.friction)]  # (wall_friction defaults to friction)


def _check_contact_law(scene: Scene) -> list[str]:
    """Each law's own keys: kn (and kt) for the linear law; youngs_modulus and impact_speed for
    hertz-mindlin, whose stiffnesses follow from E and nu."""
    c = scene.contact
    if c.law == "linear":
        return [] if c.kn is not None else [
            "missing required key 'contact.kn' of the linear law (contact.law = \"linear\", the default): "
            "normal spring stiffness (units: N/m), allowed (0, inf); or set contact.law = \"hertz-mindlin\""]
    errs = [f"missing required key 'contact.{key}' of contact.law = \"hertz-mindlin\": {what}"
            for key, what in (("youngs_modulus", "Young's modulus (units: Pa), allowed (0, inf)"),
                              ("impact_speed", "the impact speed at which the restitution holds (units: m/s), "
                                               "allowed (0, inf)")) if getattr(c, key) is None]
    errs += [f'contact.{key} = {fmt(getattr(c, key))} N/m belongs to the linear law: contact.law = '
             f'"hertz-mindlin" takes its stiffnesses from contact.youngs_modulus and contact.poisson_ratio; '
             f'remove contact.{key}' for key in ("kn", "kt") if getattr(c, key) is not None
             and (key == "kn" or c.kn is None)]  # (a given kn also resolved kt to 2/7 kn)
    if scene.particles.bed is not None:
        errs.append('contact.law = "hertz-mindlin" with [particles.bed]: the sheet-flow bed is settled with the '
                    'linear law (fesed.sheetflow.bed); use contact.law = "linear" there')
    return errs


def _grain_kinds(p: Particles) -> list[tuple[str, float, float]]:
    """(key of the grain or its table, diameter in m, density in kg/m3) of each kind of initial grain."""
    if p.bed is not None:
        return [("particles.bed", p.bed.diameter, p.bed.density)]
    if p.lattice is not None:
        return [("particles.lattice", p.lattice.diameter, p.lattice.density)]
    return [(f"particles.list[{i}]", s.diameter, s.density) for i, s in enumerate(p.list)]


def _check_grain_numbers(scene: Scene) -> list[str]:
    """Masses, moments of inertia, weights and the contact time finite and positive, computed as the
    engine does (density * 4/3 pi * r^3 overflows for density 1e308, underflows to 0 for diameter 1e-300),
    before anything divides by them."""
    errs, g = [], float(np.linalg.norm(scene.body.gravity))
    for key, d, rho in _grain_kinds(scene.particles):
        r = d / 2.0
        with np.errstate(all="ignore"):
            m = rho * (4.0 / 3.0 * math.pi) * r**3
            numbers = {"mass": m, "1/mass": 1.0 / m if m > 0 else math.inf,
                       "moment of inertia": 0.4 * m * r * r, "weight": m * g if g > 0 else 1.0}
        bad = [f"{name} {fmt(float(v))}" for name, v in numbers.items() if not 0.0 < v < math.inf]
        if bad == [f"weight {fmt(float(numbers['weight']))}"]:
            errs.append(f"body.gravity = {list(scene.body.gravity)} m/s2 gives a grain of {key} (mass "
                        f"{fmt(m)} kg) the weight {fmt(float(numbers['weight']))} N, not a finite number")
            break
        elif bad:
            big = m == math.inf or (0.0 < m and 0.4 * m * r * r == math.inf)
            which, value, units = ("density", rho, "kg/m3") if big else ("diameter", d, "m")
            errs.append(f"{key}.{which} = {fmt(value)} {units} (with {'diameter' if big else 'density'} = "
                        f"{fmt(d if big else rho)} {'m' if big else 'kg/m3'}) gives a grain "
                        f"{', '.join(bad)}: "
                        f"not a positive finite number in double precision; give SI units (m, kg/m3)")
    if errs:
        return errs
    pop = population(scene.particles)
    t_c = scene_contact_time(scene)
    if not 0.0 < t_c < math.inf and scene.contact.law == "hertz-mindlin":
        errs.append(f"contact.youngs_modulus = {fmt(scene.contact.youngs_modulus)} Pa with the lightest "
                    f"pair's effective mass m_eff = {fmt(pop.m_eff)} kg gives a contact time t_c = "
                    f"{fmt(t_c)} s, not a positive finite number: give contact.youngs_modulus in Pa and "
                    "contact.impact_speed in m/s")
    elif not 0.0 < t_c < math.inf:
        errs.append(f"contact.kn = {fmt(scene.contact.kn)} N/m with the lightest pair's effective mass "
                    f"m_eff = {fmt(pop.m_eff)} kg gives a contact time t_c = pi sqrt(m_eff/kn) / sqrt(1 - "
                    f"zeta^2) = {fmt(t_c)} s, not a positive finite number (kn / m_eff = "
                    f"{fmt(scene.contact.kn / pop.m_eff)} 1/s2): give contact.kn in N/m")
    return errs


def _check_sheetflow(scene: Scene) -> list[str]:
    """[sheetflow] belongs to a coupled scene with a bed and the wave; its phases are distinct."""
    sf = scene.sheetflow
    if sf is None:
        return []
    errs, missing = [], []
    if scene.particles is None or scene.particles.bed is None:
        missing.append("[particles.bed]")
    if scene.fluid is None or scene.fluid.forcing.kind != "wave":
        missing.append('fluid.forcing.kind = "wave"')
    if missing:
        errs.append(f"[sheetflow] records the sheet flow of a coupled scene with [particles.bed] and the "
                    f"wave forcing; this scene lacks {' and '.join(missing)}: remove [sheetflow] or add them")
    if not sf.phases:
        errs.append("sheetflow.phases = []: give at least one phase t/T in [0, 1)")
    elif len(set(sf.phases)) != len(sf.phases):
        errs.append(f"sheetflow.phases = {list(sf.phases)}: each phase once")
    return errs


def explicit_drag_limit(law: str, d: float, rho_s: float, rho_f: float, mu_f: float,
                        eps_s: float = 0.6) -> float:
    """Largest fluid time step [s] at which explicit drag feedback is stable in a bed of solid fraction
    eps_s: 2 rho_f eps_f / beta, beta = eps_s K / V_p the drag coefficient per unit volume [kg/(m^3 s)]
    (K of the drag law at creeping slip; section 3 of fesed.coupling.loop)."""
    from fesed.closures import drag_law

    K = drag_law(law)(d, 1e-6, 1.0 - eps_s, rho_f, mu_f)
    beta = eps_s * K / (math.pi / 6.0 * d**3)
    return 2.0 * rho_f * (1.0 - eps_s) / beta


def _check_coupling(scene: Scene) -> list[str]:
    """A coupled scene (fesed.runs.coupled): the DEM box = the fluid's (column or channel), the time steps."""
    from fesed.closures import DRAG_LAWS  # Numba, not DOLFINx; only coupled scenes need it

    c, fl, dom, errs = scene.coupling, scene.fluid, scene.domain, []
    if c.drag != "none" and c.drag not in DRAG_LAWS:
        names = [*DRAG_LAWS, "none"]
        errs.append(
            f"coupling.drag = {c.drag!r} is not a drag law{_nearest(c.drag, names)} "
            f"(laws: {', '.join(names)})"
        )
    height = dom.hi[1] - dom.lo[1]
    if c.bandwidth is not None and not c.bandwidth <= height:
        # the filter (eq. 10-11) spreads each grain over ~b: wider than the water depth it leaves a uniform
        # eps_s and no bed to resolve (and b^2/4 overflows long before b reaches inf)
        errs.append(out_of_range("coupling.bandwidth", c.bandwidth, Interval(0.0, height), "m",
                                 "the averaging bandwidth may not exceed the fluid's height "
                                 "(domain.hi[1] - domain.lo[1]); SediFoam uses 6 d"))
    if c.implicit_drag and c.drag == "none":
        errs.append('coupling.implicit_drag = true needs a drag law (coupling.drag is "none")')
    if c.implicit_drag and fl.mode != "column":
        errs.append("coupling.implicit_drag = true: allowed only with fluid.mode = \"column\" for now "
                    f"(fluid.mode = {fl.mode!r})")
    if c.dispersion and c.drag == "none":
        errs.append('coupling.dispersion = true needs a drag law (coupling.drag is "none"): u\' acts through it')
    if c.dispersion and fl.mode != "column":
        errs.append("coupling.dispersion = true: allowed only with fluid.mode = \"column\" (a RANS fluid; the "
                    f"channel's LES resolves its eddies; fluid.mode = {fl.mode!r})")
    if fl.mode == "column" and fl.column.closure == "spalart-allmaras":
        errs.append('fluid.column.closure = "spalart-allmaras": its wall distance is the height above y = 0, '
                    "not above a bed of grains; in a coupled scene use k-omega (with bed_length_limit) or "
                    "mixing-length (bed-integral)")
    if fl.mode == "channel" and c.inflow != 0.0:
        errs.append(f"coupling.inflow = {fmt(c.inflow)} m/s: an inflow needs the 1DV column (fluid.mode = "
                    f'"column"); the channel is closed at the bed')
    if scene.body.buoyancy_density != 0.0:
        errs.append(
            f"body.buoyancy_density = {fmt(scene.body.buoyancy_density)} kg/m3: in a coupled scene buoyancy "
            f"is a fluid force (coupling.buoyancy, with fluid.column.rho); set it to 0"
        )
    g = scene.body.gravity
    if g[0] != 0.0 or g[2] != 0.0:
        errs.append(f"body.gravity = {list(g)}: coupled runs need vertical gravity (0, g_y, 0)")
    if not (dom.periodic[0] and dom.periodic[2]) or dom.periodic[1]:
        errs.append(
            f"domain.periodic = {list(dom.periodic)}: the fluid ({fl.mode}) is periodic in x and z, "
            f"walled in y; use [true, false, true]"
        )
    cfg = fluid_config(fl)
    mode = fl.mode
    if mode == "column":
        H = cfg.H
        if dom.lo[1] != 0.0 or abs(dom.hi[1] - H) > 1e-12 * H:
            errs.append(
                f"domain y range [{fmt(dom.lo[1])}, {fmt(dom.hi[1])}] m must be the fluid column [0, "
                f"fluid.column.H = {fmt(H)}] m: set domain.lo[1] = 0 and domain.hi[1] = {fmt(H)}"
            )
    else:
        ext = {0: ("length", cfg.length), 1: ("height", cfg.height)}
        if cfg.depth is not None:
            ext[2] = ("depth", cfg.depth)
        for a, (key, size) in ext.items():
            if dom.lo[a] != 0.0 or abs(dom.hi[a] - size) > 1e-12 * size:
                errs.append(
                    f"domain {'xyz'[a]} range [{fmt(dom.lo[a])}, {fmt(dom.hi[a])}] m must be the channel's "
                    f"[0, fluid.channel.{key} = {fmt(size)}] m: set domain.lo[{a}] = 0 and domain.hi[{a}] = "
                    f"{fmt(size)}"
                )
    dt_f = _fluid_dt(cfg)
    n = dt_f / scene.dem.dt
    if round(n) < 1 or abs(n - round(n)) > 1e-9 * n:
        errs.append(
            f"fluid.{mode}.dt = {fmt(dt_f)} s must be an integer multiple of dem.dt = {fmt(scene.dem.dt)} s "
            f"(one fluid step per n DEM sub-steps; now n = {n:.6g})"
        )
    if scene.run.output_every < dt_f * (1 - 1e-9):
        errs.append(
            out_of_range("run.output_every", scene.run.output_every, Interval(dt_f), "s",
                         f"outputs come at fluid steps (fluid.{mode}.dt)")
        )
    bed = scene.particles.bed
    if bed is not None and c.drag in DRAG_LAWS and not c.implicit_drag:
        rho_f = cfg.rho if mode == "column" else cfg.fluid.rho
        nu = cfg.nu if mode == "column" else cfg.fluid.nu
        limit = explicit_drag_limit(c.drag, bed.diameter, bed.density, rho_f, rho_f * nu)
        if dt_f > limit:
            errs.append(out_of_range(
                f"fluid.{mode}.dt", dt_f, Interval(0.0, limit, lo_open=True), "s",
                "with explicit drag the settled bed (eps_s ~ 0.6) is unstable above 2 rho_f eps_f / beta; "
                "set coupling.implicit_drag = true (1DV column) or a smaller step"))
    every = scene.sheetflow.sample_every if scene.sheetflow is not None else None
    if every is not None and every < dt_f * (1 - 1e-9):
        errs.append(out_of_range("sheetflow.sample_every", scene.sheetflow.sample_every, Interval(dt_f), "s",
                                 f"samples come at fluid steps (fluid.{mode}.dt)"))
    return errs


def _check_tables(scene: Scene) -> list[str]:
    """A scene without particles has no DEM tables (they would be ignored)."""
    if scene.particles is not None:
        return []
    errs = [
        f"[{name}] is a DEM table, but the scene has no [particles]: remove it (a fluid-only scene takes "
        f"its geometry from [fluid]) or add [particles]"
        for name in ("domain", "contact", "dem")
        if getattr(scene, name) is not None
    ]
    if scene.walls:
        errs.append(
            "[[walls]] are DEM walls, but the scene has no [particles]: remove them or add [particles]"
        )
    for name in ("body", "measure"):
        if getattr(scene, name) != type(getattr(scene, name))():
            errs.append(
                f"[{name}] acts on particles, but the scene has no [particles]: remove it or add [particles]"
            )
    return errs


def _check_name(scene: Scene) -> list[str]:
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.\-]*", scene.name):
        return [f"name = {scene.name!r}: use letters, digits, '_', '-', '.' (it names the output folder)"]
    return []


def _check_domain(scene: Scene) -> list[str]:
    dom, errs = scene.domain, []
    pop = population(scene.particles, scene.domain)
    for ax in range(3):
        length = dom.hi[ax] - dom.lo[ax]
        if length <= 0:
            errs.append(
                f"domain.hi[{ax}] = {fmt(dom.hi[ax])} m must exceed domain.lo[{ax}] = {fmt(dom.lo[ax])} m"
            )
        elif dom.periodic[ax] and length <= 2.0 * (pop.d_max + scene.dem.skin):
            errs.append(
                f"domain: periodic length along {'xyz'[ax]} is {fmt(length)} m; it must exceed "
                f"2 (largest diameter + dem.skin) = {fmt(2.0 * (pop.d_max + scene.dem.skin))} m"
            )
        elif not dom.periodic[ax] and pop.d_max > length:
            key, d = max(_grain_kinds(scene.particles), key=lambda kind: kind[1])[:2]
            errs.append(f"{key}.diameter = {fmt(d)} m is larger than the domain along {'xyz'[ax]} (domain.hi["
                        f"{ax}] - domain.lo[{ax}] = {fmt(length)} m): the grain does not fit in the box")
            break
    return errs


def _check_walls(scene: Scene) -> list[str]:
    errs = []
    for w, wall in enumerate(scene.walls):
        n = np.asarray(wall.normal)
        if np.linalg.norm(n) == 0.0:
            errs.append(f"walls[{w}].normal = {list(wall.normal)} must be a non-zero vector")
            continue
        for ax in range(3):
            if scene.domain.periodic[ax] and abs(n[ax]) > 1e-12 * np.linalg.norm(n):
                errs.append(
                    f"walls[{w}].normal has a component along periodic axis {'xyz'[ax]}; "
                    f"a wall cannot cross a periodic direction"
                )
    return errs or _check_duplicate_walls(scene.walls, scene.domain)


def _check_duplicate_walls(walls, domain: Domain) -> list[str]:
    """No plane given twice with the same side: a grain touching it would feel twice the wall stiffness."""
    errs, scale = [], float(max(np.subtract(domain.hi, domain.lo)))
    planes = [(np.asarray(w.normal) / np.linalg.norm(w.normal), w) for w in walls]
    for j, (n_j, w_j) in enumerate(planes):
        for i, (n_i, w_i) in enumerate(planes[:j]):
            offset = float(np.dot(np.subtract(w_j.point, w_i.point), n_i))
            if np.abs(n_i - n_j).max() < 1e-12 and abs(offset) <= 1e-12 * scale:
                errs.append(f"walls[{j}] = {{point = {list(w_j.point)}, normal = {list(w_j.normal)}}} is the "
                            f"same plane as walls[{i}]: a grain touching it would feel twice the wall "
                            f"stiffness; remove one of them")
                break
    return errs


def _check_particles(scene: Scene) -> list[str]:
    p = scene.particles
    given = (p.lattice is not None) + bool(p.list) + (p.bed is not None)
    if given == 0:
        return ["particles.list = []: the scene has no particles; give [[particles.list]] entries, "
                "[particles.lattice] or [particles.bed] (or remove [particles] for a fluid-only scene)"]
    if given != 1:
        return ["particles: give exactly one of [particles.lattice], [[particles.list]] or [particles.bed]"]
    if p.bed is not None:
        return _check_bed(scene)
    return _check_lattice(scene) if p.lattice is not None else _check_list(scene)


def _check_bed(scene: Scene) -> list[str]:
    """A sheet-flow bed (fesed.sheetflow.bed): a periodic box that the frozen close-packed layers tile, a
    size (count or depth) above the frozen layers, a pour lattice without overlaps that fits the box."""
    from fesed.sheetflow.bed import GEOMETRY_TOL, ROW, frozen_top, hex_grid, pour_height, total_count

    b, dom, errs = scene.particles.bed, scene.domain, []
    d = b.diameter
    if tuple(dom.periodic) != (True, False, True):
        errs.append(f"domain.periodic = {[bool(v) for v in dom.periodic]}: a sheet-flow bed "
                    f"([particles.bed]) needs a box periodic in x and z, walled in y: use [true, false, true]")
    lx, lz = dom.hi[0] - dom.lo[0], dom.hi[2] - dom.lo[2]
    grid = hex_grid(lx, lz, d)
    if grid.x_error > GEOMETRY_TOL:
        fit = grid.n_rows * ROW * d
        errs.append(
            f"domain x length hi[0] - lo[0] = {fmt(lx)} m: the frozen close-packed layers of "
            f"particles.bed.diameter = {fmt(d)} m tile the periodic box only for an even number of row "
            f"spacings sqrt(3)/2 d = {fmt(ROW * d)} m; nearest: {grid.n_rows} rows = {fmt(fit)} m (set "
            f"domain.hi[0] = {fmt(dom.lo[0] + fit)})"
        )
    if grid.z_error > GEOMETRY_TOL:
        fit = grid.n_per_row * d
        errs.append(
            f"domain z length hi[2] - lo[2] = {fmt(lz)} m: the frozen close-packed layers tile the periodic "
            f"box only for a whole number of particles.bed.diameter = {fmt(d)} m; nearest: {grid.n_per_row} "
            f"grains = {fmt(fit)} m (set domain.hi[2] = {fmt(dom.lo[2] + fit)})"
        )
    if (b.count is None) == (b.depth is None):
        errs.append("particles.bed: give exactly one of particles.bed.count (total grains) or "
                    "particles.bed.depth (bed depth in diameters)")
    if b.spacing < 1.0 + 2.0 * b.jitter:
        errs.append(out_of_range("particles.bed.spacing", b.spacing, Interval(1.0 + 2.0 * b.jitter), "1",
                                 "the pour lattice needs spacing >= 1 + 2 particles.bed.jitter (diameters) "
                                 "so that no poured grains overlap"))
    if not b.cache:
        errs.append('particles.bed.cache = "": give a folder, "run" (the output folder) or "off"')
    if errs:
        return errs
    n_frozen = b.frozen_layers * grid.per_layer
    n = total_count(grid, b.count, b.depth)
    if n <= n_frozen:
        key, value = ("count", b.count) if b.count is not None else ("depth", b.depth)
        need = n_frozen + 1 if key == "count" else (n_frozen + 1) / grid.per_layer
        errs.append(out_of_range(
            f"particles.bed.{key}", value, Interval(need), "1",
            f"the bed must hold more than its {b.frozen_layers} frozen layers of {grid.per_layer} grains "
            f"({n_frozen} grains, {grid.n_rows} rows x {grid.n_per_row} along z)"))
        return errs
    top = pour_height(n - n_frozen, grid.n_rows * ROW * d, grid.n_per_row * d, d, b.frozen_layers, b.spacing,
                      b.jitter, dom.lo[1])
    if top > dom.hi[1]:
        errs.append(
            f"particles.bed: the pour lattice of {n - n_frozen} mobile grains (spacing {fmt(b.spacing)} d) "
            f"reaches y = {fmt(top)} m, above domain.hi[1] = {fmt(dom.hi[1])} m: raise the box or lower "
            f"particles.bed.count / depth or spacing"
        )
    for w, wall in enumerate(scene.walls):
        n_w = np.asarray(wall.normal) / np.linalg.norm(wall.normal)
        if abs(abs(n_w[1]) - 1.0) > 1e-12 or (n_w[1] > 0 and wall.point[1] > dom.lo[1] + 1e-12 * d) or (
                n_w[1] < 0 and wall.point[1] < frozen_top(d, b.frozen_layers, dom.lo[1]) + d):
            errs.append(f"walls[{w}] cuts the sheet-flow bed: with [particles.bed] only horizontal walls at "
                        f"or below the domain bottom (normal +y) or above the bed (normal -y) are allowed")
    return errs


def _wall_distance(wall: Wall, x: np.ndarray) -> np.ndarray:
    """Signed distance (m) of points ``x`` (..., 3) from ``wall``, positive on the particles' side."""
    n = np.asarray(wall.normal) / np.linalg.norm(wall.normal)
    return (x - np.asarray(wall.point)) @ n


def _check_lattice(scene: Scene) -> list[str]:
    lat, dom, errs = scene.particles.lattice, scene.domain, []
    allow = scene.particles.allow_overlap
    first = np.asarray(lat.origin) - lat.jitter  # reach of the jittered sites, per axis
    last = np.asarray(lat.origin) + (np.asarray(lat.counts) - 1) * lat.spacing + lat.jitter
    for ax in range(3):
        length = dom.hi[ax] - dom.lo[ax]
        if dom.periodic[ax]:
            if lat.counts[ax] * lat.spacing > length * (1 + 1e-9) and not allow:
                errs.append(
                    f"particles.lattice: counts[{ax}] * spacing = {fmt(lat.counts[ax] * lat.spacing)} m "
                    f"exceeds the periodic length {fmt(length)} m along {'xyz'[ax]}, so the lattice "
                    f"overlaps itself across the boundary"
                )
        elif first[ax] < dom.lo[ax] or last[ax] > dom.hi[ax]:
            errs.append(
                f"particles.lattice: particles reach {'xyz'[ax]} = [{fmt(first[ax])}, {fmt(last[ax])}] m "
                f"(origin = [{', '.join(fmt(float(o)) for o in lat.origin)}] m, counts, spacing, jitter), outside the "
                f"domain [{fmt(dom.lo[ax])}, {fmt(dom.hi[ax])}] m"
            )
    min_spacing = lat.diameter + 2.0 * lat.jitter
    if lat.spacing < min_spacing * (1 - 1e-9) and not allow:
        errs.append(
            out_of_range(
                "particles.lattice.spacing",
                lat.spacing,
                Interval(min_spacing),
                "m",
                "spacing must be at least diameter + 2 jitter so that no particles overlap "
                "(or set particles.allow_overlap = true)",
            )
        )
    corners = np.array([[(first, last)[(c >> ax) & 1][ax] for ax in range(3)] for c in range(8)])
    for w, wall in enumerate(scene.walls):
        gap = float(_wall_distance(wall, corners).min())
        need = 0.0 if allow else lat.diameter / 2.0
        if gap < 0.0:
            errs.append(f"particles.lattice: particles lie behind walls[{w}] by {fmt(-gap)} m (their centres "
                        f"are on the side its normal points away from)")
        elif gap < need * (1 - 1e-9):
            errs.append(
                f"particles.lattice: particles come within {fmt(gap)} m of walls[{w}], closer than "
                f"{'their centre' if allow else f'their radius {fmt(need)} m'}"
            )
    return errs


def _check_list(scene: Scene) -> list[str]:
    specs, dom, errs = scene.particles.list, scene.domain, []
    x = np.array([s.position for s in specs])
    r = np.array([s.diameter / 2.0 for s in specs])
    lo, hi = np.asarray(dom.lo), np.asarray(dom.hi)
    for i in np.flatnonzero(((x < lo) | (x > hi)).any(axis=1)):
        errs.append(
            f"particles.list[{i}].position = {list(specs[i].position)} m is outside the domain "
            f"lo = {list(dom.lo)}, hi = {list(dom.hi)} m"
        )
    allow = scene.particles.allow_overlap
    for w, wall in enumerate(scene.walls):
        centre = _wall_distance(wall, x)
        for i in np.flatnonzero(centre - (0.0 if allow else r) < 0.0):
            if centre[i] < 0.0:
                errs.append(f"particles.list[{i}] lies behind walls[{w}] by {fmt(float(-centre[i]))} m (its "
                            f"centre is on the side the wall's normal points away from)")
            else:
                errs.append(f"particles.list[{i}] overlaps walls[{w}]: its centre is "
                            f"{fmt(float(centre[i]))} m "
                            f"from the wall, less than its radius {fmt(float(r[i]))} m")
    if not allow:
        box, periodic = hi - lo, np.asarray(dom.periodic)
        for i in range(len(x) - 1):
            dx = x[i + 1 :] - x[i]
            dx -= periodic * box * np.round(dx / box)  # nearest periodic image
            dist = np.linalg.norm(dx, axis=1)
            for j in np.flatnonzero(dist < (r[i] + r[i + 1 :]) * (1 - 1e-12)):
                errs.append(
                    f"particles.list[{i}] and particles.list[{i + 1 + j}] overlap (centre distance "
                    f"{fmt(dist[j])} m < sum of radii {fmt(r[i] + r[i + 1 + j])} m); set "
                    f"particles.allow_overlap = true if intended"
                )
    return errs[:20]  # a broken list could report thousands; the first twenty are enough to act on


#: dem.dt below t_c / this is refused: 10,000 steps per contact put the scheme's second-order error
#: ((dt/t_c)^2 ~ 1e-8 of the rebound) far below the contact law's own, so a smaller step gains nothing and
#: only multiplies the run time (dem.dt = 1e-300 would plan 4e296 steps)
STEPS_PER_CONTACT_MAX = 1e4


def _check_tangential_stiffness(scene: Scene, dt_max: float) -> list[str]:
    """The dt guard for a tangential spring stiffer than LAMMPS's 2/7 kn.

    The tangential oscillation of two solid spheres (rotation included) has the effective mass 2/7 m_eff,
    so at kt = 2/7 kn its period equals the undamped normal one, which the guard t_c/k already covers.
    A stiffer kt shortens it by sqrt(2/7 kn / kt): the guard shrinks by that factor, so contact.kt may be
    at most 2/7 kn (t_c/k / dt)^2 for the scene's dem.dt.
    """
    kn, kt, dt = scene.contact.kn, scene.contact.kt, scene.dem.dt
    if kt is None:
        return []
    kt_max = 2.0 / 7.0 * kn * (dt_max / dt) ** 2
    if kt <= kt_max:
        return []
    return [out_of_range(
        "contact.kt", kt, Interval(0.0, kt_max), "N/m",
        f"a tangential spring stiffer than 2/7 kn shortens the tangential period by sqrt(2/7 kn / kt), "
        f"so dem.dt = {fmt(dt)} s (t_c/{k_of(scene):g} at kt = 2/7 kn is {fmt(dt_max)} s) allows at most "
        f"{fmt(kt_max)} N/m; lower contact.kt or dem.dt")]


def k_of(scene: Scene) -> float:
    """The guard's divisor k of dt <= t_c/k (fesed.dem.params.max_steps_fraction)."""
    return max_steps_fraction(scene.dem.predict_velocity)


def _check_time(scene: Scene) -> list[str]:
    t_c, errs = scene_contact_time(scene), []
    k = max_steps_fraction(scene.dem.predict_velocity)
    if scene.dem.dt > t_c / k:
        errs.append(
            out_of_range(
                "dem.dt",
                scene.dem.dt,
                Interval(0.0, t_c / k, lo_open=True),
                "s",
                f"it must not exceed t_c/{k:g}, where t_c = {fmt(t_c)} s is the contact time "
                f"of the lightest pair ("
                + ("contact.youngs_modulus, poisson_ratio, restitution at contact.impact_speed"
                   if scene.contact.law == "hertz-mindlin" else "contact.kn, contact.restitution")
                + ", particle mass)"
                + ("; t_c/10 with dem.predict_velocity = false" if scene.dem.predict_velocity else ""),
            )
        )
    elif scene.dem.dt < t_c / STEPS_PER_CONTACT_MAX:
        errs.append(out_of_range(
            "dem.dt", scene.dem.dt, Interval(t_c / STEPS_PER_CONTACT_MAX, t_c / k), "s",
            f"below t_c/{STEPS_PER_CONTACT_MAX:g} (t_c = {fmt(t_c)} s, the contact time of the lightest "
            "pair) a contact takes more than "
            f"{STEPS_PER_CONTACT_MAX:g} steps and a smaller step gains no accuracy"))
    else:
        errs += _check_tangential_stiffness(scene, t_c / k)
    if scene.run.t_end < scene.dem.dt:
        errs.append(
            out_of_range(
                "run.t_end",
                scene.run.t_end,
                Interval(scene.dem.dt),
                "s",
                "a run needs at least one time step (dem.dt)",
            )
        )
    return errs


def _check_measure(scene: Scene) -> list[str]:
    m, dom, errs = scene.measure, scene.domain, []
    if m.slab is not None:
        rng = Interval(dom.lo[1], dom.hi[1])
        if m.slab[0] >= m.slab[1]:
            errs.append(f"measure.slab = {list(m.slab)} m: need ylo < yhi")
        for k in (0, 1):
            if m.slab[k] not in rng:
                errs.append(
                    out_of_range(f"measure.slab[{k}]", m.slab[k], rng, "m", "the slab must lie in the domain")
                )
    if m.collision and len(scene.particles.list) != 2:
        errs.append("measure.collision = true needs exactly two particles in [[particles.list]]")
    return errs


# --------------------------------------------------------------------------------------------- derive
@dataclass(frozen=True)
class Derived:
    """Numbers that follow from a valid scene: particle count, contact time t_c (s), steps and warnings."""

    n_particles: int
    m_eff: float
    contact_time: float
    dt_over_tc: float
    nsteps: int
    output_steps: int
    n_snapshots: int
    warnings: tuple[str, ...]


def derive(scene: Scene) -> Derived:
    """Step counts, t_c and the warnings of a valid scene (dt above t_c/50, rounding of t_end, ...)."""
    pop, dt = population(scene.particles, scene.domain), scene.dem.dt
    t_c = scene_contact_time(scene)
    nsteps = max(1, round(scene.run.t_end / dt))
    output_steps = max(1, round(scene.run.output_every / dt))
    warnings = []
    if dt > t_c / 50.0:
        warnings.append(
            f"dem.dt = {fmt(dt)} s is t_c/{t_c / dt:.3g}; above t_c/50 (= {fmt(t_c / 50)} s) "
            f"contacts are resolved by fewer than 50 steps"
        )
    if abs(scene.run.t_end / dt - nsteps) > 1e-6 * nsteps:
        warnings.append(f"run.t_end is not a multiple of dem.dt; the run ends at {fmt(nsteps * dt)} s")
    if abs(scene.run.output_every / dt - output_steps) > 1e-6 * output_steps:
        warnings.append(f"run.output_every is rounded to {output_steps} steps = {fmt(output_steps * dt)} s")
    if scene.body.buoyancy_density >= pop.rho_min > 0:
        warnings.append("body.buoyancy_density is not below the particle density: particles float or hover")
    for key in ("friction", "wall_friction"):
        mu = getattr(scene.contact, key)
        if mu > FRICTION_WARN and (key == "friction" or mu != scene.contact.friction):
            warnings.append(f"contact.{key} = {fmt(mu)} is above {fmt(FRICTION_WARN)}: higher than any "
                            "measured "
                            f"friction of sand or glass grains (0.1-0.8); contacts will hardly slide")
    n_snapshots = 1 + nsteps // output_steps + (1 if nsteps % output_steps else 0)
    return Derived(pop.n, pop.m_eff, t_c, dt / t_c, nsteps, output_steps, n_snapshots, tuple(warnings))


# ----------------------------------------------------------------------------------------------- fluid
COLUMN_PREFIXES = {
    "laminar": "fesed_column_momentum_",
    "mixing-length": "fesed_column_momentum_",
    "k-omega": "fesed_column_komega_",
    "spalart-allmaras": "fesed_column_sa_",
}
_FORCING_KEYS = ("u1", "u2", "period", "dpdx")


def _config_path(cls: str, name: str) -> str:
    """Dotted scene key of the solver field ``cls.name`` (as named in the solvers' ValueErrors)."""
    if cls == "ColumnConfig":
        return f"fluid.forcing.{name}" if name in _FORCING_KEYS else f"fluid.column.{name}"
    table = {
        "ChannelConfig": "fluid.channel",
        "FluidConfig": "fluid.channel",
        "SchemeConfig": "fluid.channel.scheme",
        "SGSConfig": "fluid.channel.sgs",
        "OscillatoryForcing": "fluid.forcing",
    }.get(cls)
    if cls == "SteadyForcing":
        return "fluid.forcing.dpdx"
    return f"{table}.{name}" if table else f"{cls}.{name}"


def _reword(message: str, where: str) -> str:
    """A solver's ValueError "ChannelConfig.cell = 'x' ..." with the scene's key: "fluid.channel.cell = ..."."""
    m = re.match(r"([A-Z]\w*)\.(\w+)(.*)", message, re.DOTALL)
    if m:
        return _config_path(m.group(1), m.group(2)) + m.group(3)
    return f"{where}: {message}"


def _build(cls: type, kwargs: dict, where: str, errs: list[str]) -> Any:
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as e:
        errs.append(_reword(str(e), where))
        return None


def _mirrored(table: Any, cls: type) -> dict:
    """The fields of scene table ``table`` that mirror dataclass ``cls``, by their names there."""
    return {src: getattr(table, name) for name, (c, src) in type(table).__mirror__.items() if c is cls}


def fluid_config(fluid: Fluid) -> ChannelConfig | ColumnConfig:
    """The solver configuration of a resolved ``[fluid]`` table; raises SceneError with the scene's keys."""
    errs: list[str] = []
    f = fluid.forcing
    if fluid.mode == "column":
        kw = _mirrored(fluid.column, ColumnConfig)
        if f.kind == "wave":
            kw.update(u1=f.u1, u2=f.u2, period=f.period, dpdx=None)
        else:
            kw.update(period=None, dpdx=f.dpdx)
        cfg = _build(ColumnConfig, kw, "fluid.column", errs)
    else:
        ch = fluid.channel
        scheme = _build(SchemeConfig, _mirrored(ch.scheme, SchemeConfig), "fluid.channel.scheme", errs)
        sgs = _build(SGSConfig, _mirrored(ch.sgs, SGSConfig), "fluid.channel.sgs", errs)
        if f.kind == "wave":
            forcing = _build(
                OscillatoryForcing, {"u1": f.u1, "u2": f.u2, "period": f.period}, "fluid.forcing", errs
            )
        else:
            forcing = _build(SteadyForcing, {"f_x_value": -f.dpdx / ch.rho}, "fluid.forcing", errs)
        cfg = None
        if not errs:
            props = _build(
                FluidConfig,
                {**_mirrored(ch, FluidConfig), "scheme": scheme, "sgs": sgs},
                "fluid.channel",
                errs,
            )
            kw = _mirrored(ch, ChannelConfig)
            kw["depth"] = None if kw["depth"] == 0 else kw["depth"]
            if props is not None:
                cfg = _build(ChannelConfig, {**kw, "fluid": props, "forcing": forcing}, "fluid.channel", errs)
    if errs:
        raise SceneError(errs)
    return cfg


def _check_fluid(scene: Scene) -> list[str]:
    fl = scene.fluid
    errs = []
    other = "column" if fl.mode == "channel" else "channel"
    if getattr(fl, other) is not None:
        errs.append(
            f'[fluid.{other}] is given but fluid.mode = "{fl.mode}": remove it or set fluid.mode = "{other}"'
        )
    errs += _check_forcing(fl) + _check_petsc_options(fl)
    if errs:
        return errs
    try:
        cfg = fluid_config(fl)
    except SceneError as e:
        return e.errors
    dt, t0 = _fluid_dt(cfg), cfg.t0
    errs += _check_wave_step(fl, dt)
    if scene.run.t_end < t0 + dt * (1 - 1e-9):
        errs.append(
            out_of_range(
                "run.t_end",
                scene.run.t_end,
                Interval(t0 + dt),
                "s",
                f"a fluid run needs at least one time step (fluid.{fl.mode}.dt) after fluid.{fl.mode}.t0",
            )
        )
    return errs


#: the fluid step must sample the wave (eq. 12) at least this many times a period: eq. 12's second
#: harmonic then has 5 steps a period, the least at which BDF2 still follows it (amplitude error of
#: order (2 pi / 5)^2 / 2 per step); a coarser step aliases the forcing into a different flow
STEPS_PER_PERIOD_MIN = 10


def _check_wave_step(fl: Fluid, dt: float) -> list[str]:
    """The fluid step against the wave period (a defaulted step, period / 200, always passes)."""
    f = fl.forcing
    if f.kind != "wave" or f.period is None or dt <= f.period / STEPS_PER_PERIOD_MIN * (1 + 1e-12):
        return []
    return [out_of_range(
        f"fluid.{fl.mode}.dt", dt, Interval(0.0, f.period / STEPS_PER_PERIOD_MIN, lo_open=True), "s",
        f"the fluid step must sample the wave period fluid.forcing.period = {fmt(f.period)} s at least "
        f"{STEPS_PER_PERIOD_MIN} times (eq. 12's second harmonic at least 5 times)")]


def _check_forcing(fl: Fluid) -> list[str]:
    f, errs = fl.forcing, []
    if f.kind == "wave" and f.dpdx is not None:
        errs.append(
            'fluid.forcing.dpdx is used only with fluid.forcing.kind = "pressure-gradient"; '
            "remove it or set that kind"
        )
    if f.kind == "pressure-gradient":
        for key in ("u1", "u2", "period"):
            if getattr(f, key) is not None:
                errs.append(
                    f'fluid.forcing.{key} is used only with fluid.forcing.kind = "wave"; remove it '
                    f"or set that kind"
                )
        if f.dpdx is None:
            errs.append(
                "missing required key 'fluid.forcing.dpdx': constant pressure gradient dp/dx "
                '(units: Pa/m), a number (needed with fluid.forcing.kind = "pressure-gradient")'
            )
        if fl.mode == "column" and fl.column is not None and fl.column.dt is None:
            errs.append(
                "missing required key 'fluid.column.dt': time step (units: s), a number (needed with "
                "a pressure-gradient forcing; with the wave it defaults to period / 200)"
            )
    return errs


def _nearest(word: str, words) -> str:
    near = difflib.get_close_matches(word, list(words), n=1, cutoff=0.0)
    return f"; did you mean '{near[0]}'?" if near else ""


def _check_petsc_options(fl: Fluid) -> list[str]:
    errs = []
    if fl.mode == "channel" and fl.channel is not None:
        for key in fl.channel.scheme.petsc_options:
            if key not in SUBSOLVES:
                errs.append(
                    f"unknown sub-solve 'fluid.channel.scheme.petsc_options.{key}'{_nearest(key, SUBSOLVES)}"
                    f" (sub-solves: {', '.join(SUBSOLVES)})"
                )
    if fl.mode == "column" and fl.column is not None:
        prefix = COLUMN_PREFIXES.get(fl.column.closure)
        for key in fl.column.petsc_options:
            if prefix and not key.startswith(prefix):
                errs.append(
                    f"fluid.column.petsc_options.{key}: the {fl.column.closure} closure reads only "
                    f"options beginning with {prefix} (full PETSc names without the dash); this one "
                    f"would be ignored"
                )
    return errs


def _fluid_dt(cfg: ChannelConfig | ColumnConfig) -> float:
    return cfg.fluid.dt if isinstance(cfg, ChannelConfig) else cfg.time_step


def channel_bed_layer(cfg: ChannelConfig) -> float:
    """Height (m) of the channel's bed layer (fesed.fluid.mesh.layer_edges, without DOLFINx)."""
    if cfg.ny == 1 or abs(cfg.grading - 1.0) < 1e-14:
        return cfg.height / cfg.ny
    r = cfg.grading ** (1.0 / (cfg.ny - 1))
    return cfg.height * (r - 1.0) / (r**cfg.ny - 1.0)


def column_bed_cell(cfg: ColumnConfig) -> float:
    """Height (m) of the column's bed cell (fesed.column.mesh.first_cell_height)."""
    g, xi = cfg.grading, 1.0 / cfg.n_cells
    return cfg.H * (xi if g == 0.0 else 1.0 - math.tanh(g * (1.0 - xi)) / math.tanh(g))


@dataclass(frozen=True)
class FluidDerived:
    """Numbers that follow from a valid fluid scene: the solver configuration, steps, models, warnings.

    ``stokes_reference``: the flow is laminar and wave-driven, so the analytic periodic Stokes layer is its
    exact solution (compared in the run summary). ``facts``: Stokes-layer thickness, Reynolds numbers and
    bed-cell height, for the check output.
    """

    mode: str
    config: Any
    dt: float
    t0: float
    nsteps: int
    output_steps: int
    n_outputs: int
    warnings: tuple[str, ...]
    active: dict = field(default_factory=dict)
    stokes_reference: bool = False
    facts: dict = field(default_factory=dict)


def active_models(fl: Fluid, cfg: ChannelConfig | ColumnConfig) -> dict:
    """The models and numerics a fluid scene runs with (printed at start-up, kept in summary.json)."""
    if isinstance(cfg, ChannelConfig):
        k, sc, sgs = cfg.fluid.degree, cfg.fluid.scheme, cfg.fluid.sgs.model
        family = "Q" if cfg.cell in ("quadrilateral", "hexahedron") else "P"
        return {
            "fluid_mode": "channel",
            "solver": "fesed.fluid.VANSChannel",
            "dimension": cfg.dim,
            "mesh": [cfg.nx, cfg.ny] + ([cfg.nz] if cfg.dim == 3 else []),
            "cells": cfg.cell,
            "elements": f"{family}{k}-{family}{k - 1} (Taylor-Hood)",
            "closure": "laminar" if sgs == "none" else "LES",
            "sgs_model": sgs,
            "scheme": sc.scheme + (" (rotational)" if sc.scheme == "ipcs" and sc.rotational else ""),
            "time_scheme": "BDF2",
            "convection": f"{sc.convection} ({sc.convection_form})",
            "pressure_model": sc.pressure_model,
            "periodic_axes": ["x"] if cfg.dim == 2 else ["x", "z"],
            "forcing": fl.forcing.kind,
            "start": cfg.start,
        }
    closure = cfg.closure
    if closure == "k-omega":
        closure += (" (Wilcox 2006" + (", low-Re" if cfg.low_re else "")
                    + (", drag damping" if cfg.drag_damping else "")
                    + (", bed length limit" if cfg.bed_length_limit else "") + ")")
    elif closure == "mixing-length":
        closure += " (bed integral)" if cfg.mixing_length == "bed-integral" else " (van Driest)"
    elif closure == "spalart-allmaras":
        closure += " (SA-noft2, wall distance y)"
    turb = {"k-omega": f", P{cfg.turbulence_degree} (k, ln omega)",
            "spalart-allmaras": f", P{cfg.turbulence_degree} (nu tilde)"}.get(cfg.closure, "")
    return {
        "fluid_mode": "column",
        "solver": "fesed.column.ColumnSolver",
        "dimension": 1,
        "mesh": [cfg.n_cells],
        "cells": "interval",
        "elements": f"P{cfg.degree} (u){turb}",
        "closure": closure,
        "scheme": "linear solve (LU)" if cfg.closure == "laminar" else "Newton (PETSc SNES)",
        "time_scheme": "BDF2",
        "periodic_axes": ["x", "z"],
        "horizontal": "homogeneous (1DV: x and z averaged out)",
        "bed": "smooth" if cfg.ks == 0 else f"rough, ks = {fmt(cfg.ks)} m",
        "forcing": fl.forcing.kind + (" (free-stream control)" if cfg.forcing_control == "free-stream" else ""),
        "start": cfg.start_state,
    }


def format_active(active: dict) -> str:
    """The active models on one line: "channel (2D, 2 x 32 quadrilateral cells, Q2-Q1, ...); closure ..."."""
    mesh = " x ".join(map(str, active["mesh"]))
    if active["fluid_mode"] == "channel":
        return (
            f"channel ({active['dimension']}D, {mesh} {active['cells']} cells, "
            f"{active['elements'].split()[0]}, periodic {', '.join(active['periodic_axes'])}); closure "
            f"{active['closure']} (SGS {active['sgs_model']}); scheme {active['scheme']}, "
            f"{active['time_scheme']}, convection {active['convection']}, pressure model "
            f"{active['pressure_model']}; forcing {active['forcing']}, start {active['start']}"
        )
    return (
        f"column (1DV, {mesh} cells, {active['elements']}, horizontally homogeneous in x, z); "
        f"closure {active['closure']}; scheme {active['scheme']}, {active['time_scheme']}; "
        f"{active['bed']} bed; forcing {active['forcing']}, start {active['start']}"
    )


def derive_fluid(scene: Scene) -> FluidDerived:
    """Step counts, active models, physical numbers and warnings of a valid fluid scene."""
    fl = scene.fluid
    cfg = fluid_config(fl)
    dt, t0 = _fluid_dt(cfg), cfg.t0
    span = scene.run.t_end - t0
    nsteps = max(1, round(span / dt))
    output_steps = max(1, round(scene.run.output_every / dt))
    warnings = []
    key = f"fluid.{fl.mode}.dt"
    if abs(span / dt - nsteps) > 1e-6 * nsteps:
        warnings.append(
            f"run.t_end - t0 is not a multiple of {key}; the run ends at {fmt(t0 + nsteps * dt)} s"
        )
    if abs(scene.run.output_every / dt - output_steps) > 1e-6 * output_steps:
        warnings.append(f"run.output_every is rounded to {output_steps} steps = {fmt(output_steps * dt)} s")
    n_outputs = 1 + nsteps // output_steps + (1 if nsteps % output_steps else 0)
    channel = isinstance(cfg, ChannelConfig)
    nu = cfg.fluid.nu if channel else cfg.nu
    rho = cfg.fluid.rho if channel else cfg.rho
    height = cfg.height if channel else cfg.H
    bed = channel_bed_layer(cfg) if channel else column_bed_cell(cfg)
    laminar = cfg.fluid.sgs.model == "none" if channel else cfg.closure == "laminar"
    f = fl.forcing
    facts: dict[str, float] = {"bed_cell_m": bed, "height_m": height}
    start = cfg.start if channel else cfg.start_state
    if f.kind == "wave":
        omega = 2.0 * math.pi / f.period
        delta = math.sqrt(2.0 * nu / omega)
        facts.update(
            stokes_thickness_m=delta,
            re_delta=f.u1 * delta / nu,
            bed_cell_over_delta=bed / delta,
            steps_per_period=f.period / dt,
        )
        if laminar and bed > 0.5 * delta:
            warnings.append(
                f"the bed cell is {bed / delta:.3g} Stokes-layer thicknesses high (delta = "
                f"{fmt(delta)} m); the laminar layer needs bed cells of a fraction of delta"
            )
        if start == "rest":
            warnings.append(
                "starting the wave from rest leaves a mean current u2 that decays only on the "
                f"viscous time H^2/nu = {fmt(height**2 / nu)} s"
            )
    else:
        u_tau = math.sqrt(height * abs(f.dpdx) / rho)
        facts.update(u_tau=u_tau, re_tau=u_tau * height / nu, bed_cell_y_plus=bed * u_tau / nu)
        if (not channel and cfg.closure in ("k-omega", "spalart-allmaras") and cfg.ks == 0
                and bed * u_tau / nu > 1.0):
            warnings.append(
                f"the bed cell is at y+ = {bed * u_tau / nu:.3g}; the smooth-wall {cfg.closure} "
                f"condition expects a resolved wall (y+ < 1: raise fluid.column.grading or n_cells)"
            )
    return FluidDerived(
        fl.mode,
        cfg,
        dt,
        t0,
        nsteps,
        output_steps,
        n_outputs,
        tuple(warnings),
        active_models(fl, cfg),
        laminar and f.kind == "wave",
        facts,
    )
