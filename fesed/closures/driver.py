"""The Python layer over the force kernels: check and pack the inputs once, call the active kernels only.

``fluid_forces`` returns the force of the fluid *on each particle* [N], one (N, 3) array per active force
(``FluidForceConfig.enabled``); an inactive force is neither computed nor allocated, and an input it would
need may be left out. The DEM takes the sum (:func:`total_force`) as its external force; by Newton's third
law the fluid receives minus that sum, deposited into the mesh by the coupling (see
:mod:`fesed.closures.drag` for which forces the fluid's pressure model expects back).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from fesed.closures.config import FluidForceConfig
from fesed.closures.grain_forces import GrainInputs, checked_array

_EMPTY_1D = np.zeros(0)


def fluid_forces(config: FluidForceConfig, *, d, U_s, rho_f: float, mu_f: float, U_f=None, eps_f=None,
                 grad_p=None, grad_p_mean=None, vorticity=None, DU_f_Dt=None, a_s=None, x=None,
                 walls: Iterable = (), rho_s=None, drag_coefficient: bool = False,
                 out: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Fluid forces on N particles [N]: {"drag", "lift", "pressure", "buoyancy", "added_mass",
    "lubrication"}, the active ones only, each (N, 3).

    Parameters (SI; per particle (N,) or (N, 3), fields evaluated at the particle centres)
    ----------
    config: which forces and their constants.
    d: diameter [m], (N,) or a scalar. U_s: particle velocity [m/s]. rho_f [kg/m^3], mu_f [Pa s]: fluid.
    U_f: fluid velocity [m/s] (drag, lift). eps_f: fluid fraction, in (0, 1] (drag).
    grad_p: gradient of the solved pressure [Pa/m]; grad_p_mean: an imposed uniform gradient (3,) [Pa/m],
        e.g. the channel drive -rho_f f (pressure force; at least one of the two).
    vorticity: curl U_f [1/s] (lift; :func:`fesed.closures.forces.vorticity_from_gradient`).
    DU_f_Dt: fluid material acceleration [m/s^2]; a_s: particle acceleration of the previous step
        [m/s^2] (added mass). rho_s: particle density [kg/m^3], optional: checks that the explicit added
        mass is stable (C_a rho_f / rho_s < 1).
    x: particle centres [m] and walls: planes with .point and .normal into the fluid (lubrication).
    drag_coefficient: also return "drag_coefficient", the (N,) K [kg/s] with F_drag = K (U_f - U_s).
    out: arrays to reuse, by the same keys (e.g. the previous call's result); others are allocated.
    """
    if not isinstance(config, FluidForceConfig):
        raise TypeError(f"fluid_forces: config must be a FluidForceConfig, not {type(config).__name__}")
    U_s = checked_array("U_s", U_s, np.shape(U_s)[:1] + (3,))
    n = U_s.shape[0]
    d = np.full(n, float(d)) if np.ndim(d) == 0 else checked_array("d", d, (n,))
    if n and d.min() <= 0:
        raise ValueError("fluid_forces: the diameters d must be positive")
    rho_f, mu_f = float(rho_f), float(mu_f)
    if not (rho_f > 0 and mu_f > 0):
        raise ValueError(f"fluid_forces: rho_f = {rho_f!r} and mu_f = {mu_f!r} must be positive")
    out = out or {}
    result: dict[str, np.ndarray] = {}

    def buffer(key: str, shape=(n, 3)) -> np.ndarray:
        a = out.get(key)
        ok = (isinstance(a, np.ndarray) and a.shape == shape and a.dtype == np.float64
              and a.flags.c_contiguous and a.flags.writeable)
        result[key] = a if ok else np.empty(shape)
        return result[key]

    on = config.enabled
    checked = {"d": d, "U_s": U_s, "rho_f": rho_f, "mu_f": mu_f}
    if "drag" in on or "lift" in on:
        checked["U_f"] = checked_array("U_f", U_f, (n, 3))
    if "drag" in on:
        eps_f = checked["eps_f"] = checked_array("eps_f", eps_f, (n,))
        if n and not eps_f.min() > 0:
            raise ValueError(f"fluid_forces: eps_f must lie in (0, 1]; min is {eps_f.min()!r}")
        K = buffer("drag_coefficient", (n,)) if drag_coefficient else _EMPTY_1D
        config.drag_law.apply(config.drag_constants(), d, U_s, checked["U_f"], eps_f, rho_f, mu_f,
                              buffer("drag"), K)
    grains = GrainInputs(n, dict(U_f=U_f, eps_f=eps_f, grad_p=grad_p, grad_p_mean=grad_p_mean,
                                 vorticity=vorticity, DU_f_Dt=DU_f_Dt, a_s=a_s, x=x, rho_s=rho_s,
                                 walls=walls), checked)
    for force in config.grain_force_records:  # the registered forces (fesed.closures.grain_forces)
        force.fn(grains, config.grain_force_constants(force), buffer(force.name))
    return result


def total_force(forces: Mapping[str, np.ndarray], out: np.ndarray | None = None) -> np.ndarray:
    """Sum of the (N, 3) force arrays in ``forces`` [N] (the DEM's external force; the fluid gets minus it).

    Entries that are not (N, 3), such as "drag_coefficient", are skipped.
    """
    arrays = [a for a in forces.values() if a.ndim == 2 and a.shape[1] == 3]
    if not arrays:
        raise ValueError("total_force: no (N, 3) force arrays")
    total = np.zeros_like(arrays[0]) if out is None else out
    if out is not None:
        total[...] = 0.0
    for a in arrays:
        total += a
    return total
