"""The terms and models a scene runs with, for the start-up block of ``fesed run`` and ``summary.json``
``active``.

:func:`active_terms` reads a loaded scene, so it describes what the run builds from it: for the grains the
contact law's parts (rotation and the tangential history only with friction: with mu = 0 on grains and
walls the engine keeps no history, and rotation has no effect on the motion, torques coming only from
the tangential force), walls and periodic axes, gravity and buoyancy (reduced gravity or an external
force in DEM-only scenes, a fluid force in coupled ones); for the fluid its mode and the solver's
models (:func:`fesed.scene.fluid_derived.active_models`); for a coupled scene the fluid forces on the grains
(drag law, lift, pressure gradient, buoyancy, added mass, lubrication), the averaged fields and
whether drag is semi-implicit. Nothing here imports DOLFINx or compiles a kernel.
"""

from __future__ import annotations

from fesed.scene.tables import Scene
from fesed.scene.dem_derived import population
from fesed.scene.fluid_config import fluid_config, fluid_dt
from fesed.scene.fluid_derived import active_models, format_active

AXES = "xyz"


def active_terms(scene: Scene) -> dict:
    """The active terms and models of ``scene`` as a JSON-ready dict (module docstring)."""
    out: dict = {"kind": scene.kind, "fluid": scene.fluid is not None, "fluid_mode": None, "turbulence": None}
    if scene.fluid is not None:
        cfg = fluid_config(scene.fluid)
        models = active_models(scene.fluid, cfg)
        out.update(models)
        out["fluid_dt"] = fluid_dt(cfg)
        out["turbulence"] = models["closure"] + (f" (SGS {models['sgs_model']})"
                                                 if models.get("sgs_model") not in (None, "none") else "")
    coupled = scene.kind == "coupled"
    c = scene.coupling if coupled else None
    out.update(
        particles=0, gravity=None, drag=None, lift=False, pressure_gradient=False, buoyancy=None,
        added_mass=False, lubrication=False, rotation=False, friction=False, friction_coefficients=None,
        walls=0, averaging=None, implicit_drag=False, velocity_gradient_at_particles=False,
        dispersion=False,
    )
    if scene.particles is not None:
        ct, body = scene.contact, scene.body
        tangential = ct.friction > 0.0 or ct.wall_friction > 0.0
        out.update(
            particles=population(scene.particles, scene.domain).n,
            gravity=list(body.gravity) if any(body.gravity) else None,
            rotation=tangential,
            friction=tangential,
            friction_coefficients={"particles": ct.friction, "walls": ct.wall_friction},
            walls=len(scene.walls),
            periodic_axes=[a for a, p in zip(AXES, scene.domain.periodic) if p],
            dem_dt=scene.dem.dt,
        )
        if not coupled and body.buoyancy_density > 0 and any(body.gravity):  # no gravity: no buoyancy
            p = scene.particles
            several = p.lattice is None and len({s.density for s in p.list}) > 1
            out["buoyancy"] = "external force" if several else "reduced gravity"
    if coupled:
        out.update(
            drag=None if c.drag == "none" else c.drag,
            lift=c.lift,
            pressure_gradient=c.pressure_gradient,
            buoyancy="fluid force" if c.buoyancy and any(scene.body.gravity) else None,
            added_mass=c.added_mass,
            lubrication=c.lubrication,
            implicit_drag=c.implicit_drag,
            dispersion=c.dispersion,
            velocity_gradient_at_particles=c.lift,
            averaging={
                "fields": ["eps_s", "eps_f", "particle_flux", "force_density"]
                + (["beta", "beta_U_s"] if c.implicit_drag else []),
                "bandwidth_m": c.bandwidth,
                "steps": c.averaging_steps,
                "eps_s_cap": c.eps_s_cap,
            },
        )
    return out


def _on_off(active: dict, names: dict[str, str]) -> tuple[list[str], list[str]]:
    on = [label for key, label in names.items() if active.get(key)]
    off = [label for key, label in names.items() if not active.get(key)]
    return on, off


def format_active_terms(active: dict) -> str:
    """The start-up block: one line each for the fluid, the grains, the forces and the averaging."""
    lines = ["active terms and models:"]
    if active["fluid"]:
        lines.append(f"  fluid      {format_active(active)}")
    else:
        lines.append("  fluid      off")
    if active["particles"]:
        fc = active["friction_coefficients"]
        friction = (f"friction mu = {fc['particles']:.4g}, walls {fc['walls']:.4g} (tangential history)"
                    if active["friction"] else "no friction (no tangential history)")
        periodic = ", ".join(active["periodic_axes"]) or "none"
        lines.append(
            f"  particles  {active['particles']}; rotation {'on' if active['rotation'] else 'off'}; "
            f"{friction}; {active['walls']} wall(s); periodic {periodic}"
        )
        forces = ["gravity" if active["gravity"] else "no gravity"]
        if active["buoyancy"]:
            forces.append(f"buoyancy ({active['buoyancy']})")
        if active["kind"] == "coupled":
            forces.append(f"drag {active['drag']}" if active["drag"] else "no drag")
            on, off = _on_off(active, {"lift": "lift", "pressure_gradient": "pressure gradient",
                                       "added_mass": "added mass", "lubrication": "lubrication"})
            forces += on
            if active.get("dispersion"):
                forces.append("turbulent dispersion (Langevin u')")
            if not active["buoyancy"]:
                off.insert(0, "buoyancy")
            text = "; ".join(forces) + (f"; off: {', '.join(off)}" if off else "")
        else:
            text = "; ".join(forces) + "; no fluid forces"
        lines.append(f"  forces     {text}")
    else:
        lines.append("  particles  none")
    if active["averaging"]:
        a = active["averaging"]
        lines.append(
            f"  averaging  {', '.join(a['fields'])}; bandwidth {a['bandwidth_m']:.4g} m, {a['steps']} steps, "
            f"eps_s cap {a['eps_s_cap']:.4g}; "
            f"drag {'semi-implicit' if active['implicit_drag'] else 'explicit'}"
        )
    return "\n".join(lines)
