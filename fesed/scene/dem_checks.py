"""The checks of a scene's DEM tables, across tables: the box and the walls, the particles inside it and
clear of the walls and of each other, a sheet-flow bed that the box tiles, finite grain masses, the time
step against the contact time, the measurements. :func:`check_dem` runs them on a type-checked
:class:`fesed.scene.tables.Scene` with its derived defaults filled in; :func:`check_initial_state` runs
once ``dem.max_speed`` is known."""

from __future__ import annotations

import math

import numpy as np

from fesed.dem.params import max_steps_fraction
from fesed.scene.dem_derived import grain_kinds, k_of, population, scene_contact_time
from fesed.scene.dem_tables import Domain, Wall
from fesed.scene.schema import Interval, fmt, out_of_range


def check_dem(scene, sound: bool = True) -> list[str]:
    """The DEM checks of a scene with particles, one message per problem. ``sound``: the scene's other
    tables passed their checks; the particle checks need a sound scene, box and walls, and the time step
    particles with a finite mass and contact time, so each stage runs only when the earlier ones passed."""
    errs = _check_domain(scene) + _check_walls(scene) + _check_friction(scene) + _check_contact_law(scene)
    if sound and not errs:
        errs = _check_particles(scene)
    if sound and not errs:
        errs = _check_grain_numbers(scene) or _check_time(scene) + _check_measure(scene)
    return errs


def check_initial_state(scene) -> list[str]:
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



#: Coulomb friction above this is refused: with kt = 2/7 kn a contact slides only once its tangential
#: spring is stretched mu kn/kt = 3.5 mu normal overlaps, 35 at mu = 10, which no collision reaches: larger
#: values act exactly as mu = 10 (no slip) and are most likely a slip of the keyboard
FRICTION_MAX = 10.0


def _check_contact_law(scene) -> list[str]:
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


def _check_friction(scene) -> list[str]:
    c = scene.contact
    return [out_of_range(f"contact.{key}", getattr(c, key), Interval(0.0, FRICTION_MAX), "1",
                         f"above {fmt(FRICTION_MAX)} no contact ever slides (sliding needs a tangential "
                         f"displacement of 3.5 mu normal overlaps with kt = 2/7 kn); measured friction of "
                         f"sand and glass is 0.1-0.8")
            for key in ("friction", "wall_friction") if getattr(c, key) > FRICTION_MAX
            and (key == "friction" or c.wall_friction != c.friction)]  # (wall_friction defaults to friction)



def _check_grain_numbers(scene) -> list[str]:
    """Masses, moments of inertia, weights and the contact time finite and positive, computed as the
    engine does (density * 4/3 pi * r^3 overflows for density 1e308, underflows to 0 for diameter 1e-300),
    before anything divides by them."""
    errs, g = [], float(np.linalg.norm(scene.body.gravity))
    for key, d, rho in grain_kinds(scene.particles):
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



def _check_domain(scene) -> list[str]:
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
            key, d = max(grain_kinds(scene.particles), key=lambda kind: kind[1])[:2]
            errs.append(f"{key}.diameter = {fmt(d)} m is larger than the domain along {'xyz'[ax]} (domain.hi["
                        f"{ax}] - domain.lo[{ax}] = {fmt(length)} m): the grain does not fit in the box")
            break
    return errs


def _check_walls(scene) -> list[str]:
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


def _check_particles(scene) -> list[str]:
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


def _check_bed(scene) -> list[str]:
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


def _check_lattice(scene) -> list[str]:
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


def _check_list(scene) -> list[str]:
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


def _check_tangential_stiffness(scene, dt_max: float) -> list[str]:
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



def _check_time(scene) -> list[str]:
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


def _check_measure(scene) -> list[str]:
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

