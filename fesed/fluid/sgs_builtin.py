"""The channel's built-in SGS models, registered through fesed.fluid.sgs_models like a user's: "none",
"smagorinsky" (nu_sgs = (Cs Delta)^2 |S| of the advecting velocity) and "keqn" (the one-equation model,
its k_sgs equation solved after each step); the forms are fesed.forms.sgs.
"""
from __future__ import annotations

import numpy as np
import ufl
from dolfinx import fem
from petsc4py import PETSc

from fesed import dolfinx_compat as compat
from fesed.fluid.linear import LinearSubSolve
from fesed.fluid.periodic import periodic_constraint
from fesed.fluid.sgs_models import SGSInputs, SGSParts, register_closure
from fesed.forms import sgs as sgs_forms


def smagorinsky(c: SGSInputs) -> SGSParts:
    return SGSParts(nu_sgs=sgs_forms.nu_smagorinsky(c.u_adv, c.delta, c.config.Cs))


def keqn(c: SGSInputs) -> SGSParts:
    """One-equation model (fesed.forms.sgs.k_equation): k_sgs on P_k_degree, 0 on no-slip walls."""
    s, cfg = c.solver, c.config
    d = s.domain
    msh = d.mesh
    K = compat.lagrange_space(msh, cfg.k_degree)
    noslip = np.concatenate([d.facets(n) for n in ("bed", "wall") if n in d.markers])
    bcs = [fem.dirichletbc(PETSc.ScalarType(0), fem.locate_dofs_topological(K, msh.topology.dim - 1,
                                                                             noslip), K)]
    mpc = periodic_constraint(K, d, bcs)
    Km = mpc.function_space
    k_sgs, k_n, k_nm1 = (fem.Function(Km, name=n) for n in ("k_sgs", "k_n", "k_nm1"))
    for k in (k_sgs, k_n, k_nm1):
        k.x.array[:] = cfg.k_init
    nu_sgs = sgs_forms.nu_keqn(k_n, c.delta, cfg.Ck)
    k, w = ufl.TrialFunction(K), ufl.TestFunction(K)
    a, L = sgs_forms.k_equation(k, w, k_n=k_n, k_nm1=k_nm1, u=c.u, u_prod=c.u, nu=c.nu, nu_sgs=nu_sgs,
                                delta=c.delta, Ce=cfg.Ce, bdf=c.bdf, dt=c.dt, eps=c.eps, dx=c.dx)
    solve = LinearSubSolve("sgs", a, L, mpc, bcs, comm=s.comm,
                           options=s.config.scheme.petsc_options.get("sgs"))
    return SGSParts(nu_sgs=nu_sgs, k=(k_sgs, k_n, k_nm1), constraint=mpc, solve=solve)


register_closure("none", None, replace=True)
register_closure("smagorinsky", smagorinsky, replace=True)
register_closure("keqn", keqn, replace=True)


__all__ = ["keqn", "smagorinsky"]
