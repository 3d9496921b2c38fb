"""Fluid-particle force closures (paper eq. 4-9): Numba laws with one signature, kernels, one driver.

A drag law is a ``numba.njit(inline="always", cache=True)`` function
``K = law(d, slip, eps_f, rho_f, mu_f, c)`` returning the particle drag coefficient K [kg/s], the drag
on the particle being ``K (U_f - U_s)`` (:mod:`fesed.closures.drag` gives the units and the eps_f
convention). Add one without touching a loop::

    @numba.njit(inline="always", cache=True)
    def drag_twice_stokes(d, slip, eps_f, rho_f, mu_f, c):
        return c[0] * 3.0 * math.pi * mu_f * d

    register_drag_law(DragLaw("twice-stokes", drag_twice_stokes, (("factor", 2.0),)))
    cfg = FluidForceConfig(drag="twice-stokes")        # or drag=DragLaw(...) without registering

Every other force on a grain is a :class:`GrainForce` of the registry :data:`GRAIN_FORCES` (the built-in
lift, pressure gradient, buoyancy, added mass and lubrication, and the user's), a function of the per-grain
arrays (:mod:`fesed.closures.grain_forces`)::

    def uniform_push(grains, c, out):          # c[0] [N] along x on every grain
        out[:] = 0.0
        out[:, 0] = c[0]

    register_grain_force(GrainForce("push", uniform_push, (("f_x", 1e-9),)))
    cfg = FluidForceConfig(grain_forces=("push",), grain_force_params={"push": {"f_x": 2e-9}})

Modules: ``drag`` (laws, :data:`DRAG_LAWS`, :func:`drag_law`, the drag kernel), ``forces`` (lift,
pressure gradient, buoyancy, added mass, lubrication kernels), ``grain_forces`` (the registry of the
non-drag forces), ``config`` (:class:`FluidForceConfig`),
``driver`` (:func:`fluid_forces`, :func:`total_force`), ``settling`` (:func:`settling_velocity`).
"""

from fesed.closures.config import FORCE_NAMES, FluidForceConfig
from fesed.closures.drag import (DRAG_LAW_SIGNATURE, DRAG_LAWS, DragLaw, drag_di_felice, drag_gidaspow,
                                 drag_kernel, drag_law, drag_stokes, drag_syamlal_obrien, register_drag_law,
                                 syamlal_obrien_d1)
from fesed.closures.driver import fluid_forces, total_force
from fesed.closures.grain_forces import (GRAIN_FORCES, GrainForce, GrainInputs, grain_force,
                                         register_grain_force, unregister_grain_force)
from fesed.closures.forces import (brenner_wall_factor, lift_saffman, lubrication_time_scale,
                                   particle_volume, vorticity_from_gradient)
from fesed.closures.settling import settling_velocity

__all__ = ["DRAG_LAWS", "DRAG_LAW_SIGNATURE", "DragLaw", "FORCE_NAMES", "FluidForceConfig", "GRAIN_FORCES",
           "GrainForce", "GrainInputs", "grain_force", "register_grain_force", "unregister_grain_force",
           "brenner_wall_factor", "drag_di_felice", "drag_gidaspow", "drag_kernel", "drag_law",
           "drag_stokes", "drag_syamlal_obrien", "fluid_forces", "lift_saffman", "lubrication_time_scale",
           "particle_volume", "register_drag_law", "settling_velocity", "syamlal_obrien_d1", "total_force",
           "vorticity_from_gradient"]
