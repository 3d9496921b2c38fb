"""The channel's SGS registry from outside the package: a user's constant eddy viscosity nu_t, registered
here, gives the laminar half-Poiseuille profile with nu + nu_t, u_x = f y (2H - y) / (2 (nu + nu_t)).

For u = (u(y), 0, 0) the stress nu grad u + 2 nu_t S(u) has the shear component (nu + nu_t) du/dy, so the
eddy viscosity acts as extra viscosity; Q2 / P2 reproduce the quadratic exactly (solver tolerance).
"""
from mpi4py import MPI

import numpy as np
import pytest

from fesed.column.closures import ClosureCoefficient
from fesed.fluid import ChannelConfig, FluidConfig, SchemeConfig, SGSConfig, SteadyForcing
from fesed.fluid.analytic import half_poiseuille
from fesed.fluid.channel import VANSChannel
from fesed.fluid.sgs_models import SGSParts, model_names, register_closure, unregister_closure

TIGHT = {name: {"ksp_rtol": 1e-13, "ksp_atol": 1e-15}
         for name in ("momentum", "pressure", "correction", "pressure_update")}
F, NU, H = 2.0, 0.5, 1.0


@pytest.fixture
def constant_model():
    register_closure("test-constant", lambda c: SGSParts(nu_sgs=c.coefficients["nu_t"]), coefficients=[
        ClosureCoefficient("nu_t", "m^2/s", (0.0, None), "constant eddy viscosity", default=0.0,
                           open_low=False)])
    yield "test-constant"
    unregister_closure("test-constant")


@pytest.mark.parametrize("depth,cell,scheme", [(None, "quadrilateral", "ipcs"),
                                               (0.5, "hexahedron", "coupled")])
def test_constant_eddy_viscosity_gives_half_poiseuille_with_nu_plus_nu_t(constant_model, depth, cell, scheme):
    nu_t = 1.5
    assert constant_model in model_names()
    cfg = ChannelConfig(length=1.5, height=H, depth=depth, nx=2, ny=4, nz=2, grading=3.0, cell=cell,
                        forcing=SteadyForcing(F), start="rest",
                        fluid=FluidConfig(nu=NU, dt=50.0, sgs=SGSConfig(model=constant_model,
                                                                        coefficients={"nu_t": nu_t}),
                                          scheme=SchemeConfig(scheme=scheme, petsc_options=TIGHT)))
    solver = VANSChannel(cfg).solver
    for _ in range(30):
        solver.step()
    n = solver.V.dofmap.index_map.size_local
    X = solver.V.tabulate_dof_coordinates()[:n]
    u = solver.u.x.array[: n * solver.dim].reshape(-1, solver.dim)
    exact = half_poiseuille(X[:, 1], F, NU + nu_t, H)
    scale = half_poiseuille(H, F, NU + nu_t, H)
    err = solver.comm.allreduce(float(np.max(np.abs(u[:, 0] - exact), initial=0.0)), op=MPI.MAX)
    assert err < 1e-9 * scale, f"max |u_x - exact| = {err:.3e} (scale {scale})"


def test_sgs_coefficients_are_checked(constant_model):
    with pytest.raises(ValueError, match=r"SGSConfig.coefficients\['nu_t'\] = -2.0 is out of range"):
        SGSConfig(model=constant_model, coefficients={"nu_t": -2.0})
    with pytest.raises(ValueError, match=r"'Cs'.*not a coefficient of SGS model 'smagorinsky'"):
        SGSConfig(model="smagorinsky", coefficients={"Cs": 0.1})
    with pytest.raises(ValueError, match="SGSConfig.model = 'nope'.*'keqn'"):
        SGSConfig(model="nope")
    with pytest.raises(ValueError, match="registered already"):
        register_closure("keqn", None)
