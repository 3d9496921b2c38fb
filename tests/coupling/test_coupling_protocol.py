"""The fluid protocol of the coupling: the adapters implement it and declare their optional capabilities;
the coupling decides by the declaration (a fluid that has a method but does not declare it is refused)."""
from __future__ import annotations

import numpy as np
import pytest

from fesed.closures import FluidForceConfig
from fesed.column import ColumnConfig, ColumnSolver
from fesed.coupling.build import BedConfig
from fesed.coupling.config import CouplingConfig
from fesed.coupling.fluids import ColumnFluid
from fesed.coupling.loop import CoupledSimulation
from fesed.coupling.protocol import (CAPABILITIES, IMPLICIT_DRAG, REPLICATED_MESH, TURBULENCE, CouplingFluid,
                                     ImplicitDragFluid, TurbulentFluid)


def members(protocol) -> set[str]:
    names = set()
    for cls in protocol.__mro__:
        if cls in (object,) or cls.__name__ in ("Protocol", "Generic"):
            continue
        names |= set(getattr(cls, "__annotations__", {}))
        names |= {k for k, v in vars(cls).items() if callable(v) or isinstance(v, property)}
    return {n for n in names if not n.startswith("_")}


def column(implicit: bool) -> ColumnFluid:
    cfg = ColumnConfig(H=0.01, n_cells=10, grading=0.0, period=None, dpdx=0.0, dt=2e-4, closure="laminar")
    return ColumnFluid(ColumnSolver(cfg, implicit_drag=implicit), 1.6e-5)


def test_the_column_adapter_implements_what_it_declares():
    plain, implicit = column(False), column(True)
    assert plain.capabilities == frozenset({TURBULENCE, REPLICATED_MESH})
    assert implicit.capabilities == plain.capabilities | {IMPLICIT_DRAG}
    assert implicit.capabilities <= CAPABILITIES
    for protocol in (CouplingFluid, ImplicitDragFluid, TurbulentFluid):
        missing = [m for m in members(protocol) if not hasattr(implicit, m)]
        assert not missing, (protocol.__name__, missing)
    assert {"set_drag_fields", "implicit_drag_force", "implicit_axes"} <= members(ImplicitDragFluid)
    assert {"capabilities", "t", "dt", "at_particles", "step", "momentum", "get_state"} <= members(CouplingFluid)


def dem_for(fluid):
    x = np.array([[2e-3, 5e-3, 2e-3]])
    return BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(4e-3, 0.01, 4e-3)).build()


def test_the_coupling_reads_the_declaration_not_the_methods():
    fluid = column(True)
    coupling = CouplingConfig(forces=FluidForceConfig(lift=False), implicit_drag=True)
    CoupledSimulation(fluid, dem_for(fluid), coupling)  # declared: accepted
    undeclared = column(True)
    undeclared.capabilities = undeclared.capabilities - {IMPLICIT_DRAG}  # the methods are still there
    with pytest.raises(ValueError, match="has no implicit drag term"):
        CoupledSimulation(undeclared, dem_for(undeclared), coupling)
    bad = column(False)
    bad.capabilities = frozenset({"telepathy"})
    with pytest.raises(ValueError, match="capabilities = frozenset"):
        CoupledSimulation(bad, dem_for(bad), CouplingConfig(forces=FluidForceConfig(lift=False)))
