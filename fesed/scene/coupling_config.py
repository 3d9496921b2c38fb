"""The ``fesed.coupling.loop.CouplingConfig`` of a coupled scene, from its ``[coupling]`` table: the one
rule by which every coupling key (forces and their coefficients, registered grain forces, averaging,
threads, implicit drag, dispersion, outside policy) reaches the coupling. Imports ``fesed.coupling`` (and
so DOLFINx) when called."""

from __future__ import annotations

from fesed.scene.tables import Scene
from fesed.scene.threads import resolve_threads

__all__ = ["coupling_config", "coupling_config_of"]


def coupling_config(scene: Scene):
    """The ``fesed.coupling.loop.CouplingConfig`` of a coupled scene (:func:`coupling_config_of` its
    ``[coupling]`` table and ``body.gravity``)."""
    return coupling_config_of(scene.coupling, scene.body.gravity)


def coupling_config_of(c, gravity):
    """The ``fesed.coupling.loop.CouplingConfig`` of a ``[coupling]`` table ``c``: its ``FluidForceConfig``
    (drag law and ``drag_params``, lift and ``lift_coefficient``, pressure gradient, buoyancy, added mass
    and ``added_mass_coefficient``, lubrication and its gaps, the registered grain forces) with
    ``gravity`` [m/s^2]; the averaging filter; the threads; implicit drag; the turbulent dispersion; the
    outside policy."""
    from fesed.closures import FluidForceConfig
    from fesed.closures.dispersion import TurbulentDispersion
    from fesed.coupling.averaging import AveragingParams
    from fesed.coupling.loop import CouplingConfig

    forces = FluidForceConfig(
        drag=None if c.drag == "none" else c.drag,
        drag_params=dict(c.drag_params),
        lift=c.lift,
        lift_coefficient=c.lift_coefficient,
        pressure_gradient=c.pressure_gradient,
        buoyancy=c.buoyancy,
        gravity=tuple(gravity),
        added_mass=c.added_mass,
        added_mass_coefficient=c.added_mass_coefficient,
        lubrication=c.lubrication,
        lubrication_gap_min=c.lubrication_gap_min,
        lubrication_gap_max=c.lubrication_gap_max,
        grain_forces=tuple(c.grain_forces),
        grain_force_params={k: dict(v) for k, v in c.grain_force_params.items()},
    )
    avg = AveragingParams(bandwidth=c.bandwidth, steps=c.averaging_steps, cap=c.eps_s_cap)
    dispersion = (TurbulentDispersion(time_scale=c.dispersion_time_scale, seed=c.dispersion_seed)
                  if c.dispersion else None)
    return CouplingConfig(forces=forces, averaging=avg, threads=resolve_threads(c.threads),
                          implicit_drag=c.implicit_drag, dispersion=dispersion, outside=c.outside)
