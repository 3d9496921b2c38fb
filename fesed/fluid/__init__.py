"""The VANS fluid solver (FEniCSx / DOLFINx 0.5, dolfinx_mpc for periodicity).

``fesed.fluid.config`` (the parameter dataclasses) is light and imported here; the DOLFINx-backed parts
load on first use of their names, e.g. ``fesed.fluid.VANSSolver`` or ``fesed.fluid.VANSChannel``.

Modules: ``config`` (parameters), ``mesh`` (channel and meshio domains, boundary markers), ``periodic``
(dolfinx_mpc constraints and boundary checks), ``linear`` (one sub-solve: matrix, KSP, options prefix),
``solver`` (:class:`VANSSolver`), ``schemes`` (IPCS and coupled), ``profiles`` (horizontal averages),
``output`` (XDMF), ``channel`` (:class:`VANSChannel`: the oscillatory channel end to end), ``analytic``
(Stokes layer, half-Poiseuille). The version-sensitive DOLFINx calls are in ``fesed.dolfinx_compat``.
"""

from fesed.fluid.config import (ChannelConfig, FluidConfig, OscillatoryForcing, SchemeConfig, SGSConfig,
                                SteadyForcing)

_LAZY = {
    "VANSSolver": "fesed.fluid.solver",
    "FluidSolveError": "fesed.fluid.linear",
    "FluidDomain": "fesed.fluid.mesh",
    "build_channel": "fesed.fluid.mesh",
    "read_meshio": "fesed.fluid.mesh",
    "HorizontalAverager": "fesed.fluid.profiles",
    "XDMFOutput": "fesed.fluid.output",
    "VANSChannel": "fesed.fluid.channel",
}

__all__ = ["ChannelConfig", "FluidConfig", "OscillatoryForcing", "SGSConfig", "SchemeConfig",
           "SteadyForcing", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'fesed.fluid' has no attribute {name!r}")
