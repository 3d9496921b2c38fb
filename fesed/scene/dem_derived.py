"""Numbers that follow from the DEM tables of a scene: the initial particles in numbers
(:func:`population`), the contact time of the lightest pair, the buoyancy-reduced gravity, the blow-up
speed bound, and :func:`derive` (step counts and warnings). Each function takes a checked (or, where it
says so, type-checked) :class:`fesed.scene.tables.Scene`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# the engine's t_c, so that the scene's dt guard and the engine's agree
from fesed.dem.params import contact_time, max_steps_fraction
from fesed.scene.dem_tables import Domain, Particles
from fesed.scene.schema import fmt

#: contact.friction / wall_friction above this is warned about: higher than any measured friction of sand
#: or glass grains (0.1-0.8); fesed.scene.dem_checks.FRICTION_MAX refuses it
FRICTION_WARN = 1.0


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


def scene_contact_time(scene) -> float:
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


def effective_gravity(scene, density: float) -> np.ndarray:
    """Gravity (m/s2) felt by a particle of ``density`` (kg/m3) after buoyancy: g (1 - rho_f / rho_s)."""
    return np.asarray(scene.body.gravity) * (1.0 - scene.body.buoyancy_density / density)


def max_speed(scene) -> float:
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



def grain_kinds(p: Particles) -> list[tuple[str, float, float]]:
    """(key of the grain or its table, diameter in m, density in kg/m3) of each kind of initial grain."""
    if p.bed is not None:
        return [("particles.bed", p.bed.diameter, p.bed.density)]
    if p.lattice is not None:
        return [("particles.lattice", p.lattice.diameter, p.lattice.density)]
    return [(f"particles.list[{i}]", s.diameter, s.density) for i, s in enumerate(p.list)]



def k_of(scene) -> float:
    """The guard's divisor k of dt <= t_c/k (fesed.dem.params.max_steps_fraction)."""
    return max_steps_fraction(scene.dem.predict_velocity)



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


def derive(scene) -> Derived:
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

