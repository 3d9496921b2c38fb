"""Smoke test of the 3D channel LES (benchmarks/fluid_channel_les.py) on a tiny grid: a few IPCS steps of the
Re_tau = 178 half channel (P2-P1 tetrahedra, kEqn SGS, body force u_tau^2 / delta, wall units) from a
wall-law profile with divergence-free perturbations. Checked, each against an independent evaluation:

* k_sgs is finite and non-negative at every dof, and grows from k_init where the flow is sheared;
* nu_sgs = Ck Delta sqrt(k_n) at every cell centre, with Delta = (cell volume)^(1/3) computed here from the
  vertex coordinates (not from the solver's DG0 field) and k_n at the centre as the mean of the P1 vertex
  values;
* the IPCS projection is weakly solenoidal (int w . grad q = 0 for all q) to the pressure solver's
  tolerance, relative to the divergence it removed;
* the momentum balance of the mean flow over each BDF2 step, with the momentum residual rebuilt here (own
  BDF2 weights, f = u_tau^2 / delta, nu, nu_sgs from the pre-step k_n and the Delta above, pressure and
  velocity levels copied before the step): tested with v = e_x - psi (psi = e_x on the bed nodes, 0
  elsewhere, so v is an admissible test function) it vanishes to solver tolerance, i.e.
  V dU~_b/dt = f V - int C_x - A tau_wall with the discrete wall stress tau_wall = -F(u~; psi) / A; a
  wrong body force, time level, viscosity or SGS viscosity in the solver's forms breaks it by O(f V).
  The stress the wall exerts then differs from nu <du_x/dy>_bed by the SGS stress inside the bed cells
  (k_sgs = 0 only at the bed nodes): measured, bounded here, and reported by the benchmark.
"""

import math

from petsc4py import PETSc

import numpy as np
import pytest
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.fluid import ChannelConfig, FluidConfig, SchemeConfig, SGSConfig, SteadyForcing
from fesed.fluid.channel import VANSChannel

RE_TAU = 178.12
NU = 1.0 / RE_TAU
CK, CE = 0.094, 1.048
DT = 0.01
LX, LZ = 2.0, 1.0
K_INIT = 1e-3
F_BODY = 1.0  # u_tau^2 / delta


def _u0(x: np.ndarray) -> np.ndarray:
    """Reichardt's wall law plus the curl of (0, 0, a_z) + (a_x, 0, 0), a = g(y) * trig(x, z) with
    g = y^2 (1 - y): zero (with its slope) on the bed, u_y = 0 on the top."""
    X, Y, Z = x
    yp = Y / NU
    out = np.zeros((3, x.shape[1]))
    out[0] = np.log1p(0.41 * yp) / 0.41 + 7.8 * (1 - np.exp(-yp / 11) - yp / 11 * np.exp(-yp / 3))
    a, b = 2 * math.pi / LX, 2 * math.pi / LZ
    g, dg = Y**2 * (1 - Y), 2 * Y - 3 * Y**2
    amp = 4.0
    # a_z = amp g sin(a x) cos(b z), a_x = amp g cos(a x) sin(b z)
    out[0] += amp * dg * np.sin(a * X) * np.cos(b * Z)                       # d a_z / dy
    out[1] += amp * g * (b * np.cos(a * X) * np.cos(b * Z)                   # d a_x / dz
                         - a * np.cos(a * X) * np.cos(b * Z))                # - d a_z / dx
    out[2] += -amp * dg * np.cos(a * X) * np.sin(b * Z)                      # - d a_x / dy
    return out


def _residual(s, delta, levels, psi_or_ex):
    """The BDF2 momentum residual of the tentative velocity, built independently of the solver's forms
    except the convection term (fesed.forms.vans.convection, skew form, Newton-linearised)."""
    from fesed.forms import vans

    msh = s.domain.mesh
    un, unm1, pn, kn = levels
    dt, nu = fem.Constant(msh, DT), fem.Constant(msh, NU)
    f = fem.Constant(msh, np.array([F_BODY, 0.0, 0.0]))
    ut = s.u_tilde
    u_adv = 2.0 * un - unm1
    nu_sgs = CK * delta * ufl.sqrt(ufl.max_value(kn, 0.0))
    c = vans.VANSCoefficients(nu=nu, rho=fem.Constant(msh, 1.0), dt=dt, bdf=(1.5, -2.0, 0.5), dx=s.dx)
    v = psi_or_ex
    F = ufl.inner((1.5 * ut - 2.0 * un + 0.5 * unm1) / dt, v) * s.dx
    conv = (vans.convection(ut, v, u_adv, c) + vans.convection(u_adv, v, ut, c)
            - vans.convection(u_adv, v, u_adv, c))
    F += conv
    F += ufl.inner(nu * ufl.grad(ut) + 2 * nu_sgs * ufl.sym(ufl.grad(ut)), ufl.grad(v)) * s.dx
    F += ufl.inner(ufl.grad(pn) - f, v) * s.dx
    return fem.form(F), fem.form(conv)


@pytest.fixture(scope="module")
def les():
    tight = {k: {"ksp_rtol": 1e-12, "ksp_atol": 1e-14}
             for k in ("momentum", "pressure", "correction", "pressure_update", "sgs")}
    fluid = FluidConfig(nu=NU, rho=1.0, dt=DT, scheme=SchemeConfig(petsc_options=tight),
                        sgs=SGSConfig(model="keqn", Ck=CK, Ce=CE, k_init=K_INIT))
    cfg = ChannelConfig(length=LX, height=1.0, depth=LZ, nx=3, ny=4, nz=2, grading=4.0, cell="tetrahedron",
                        fluid=fluid, forcing=SteadyForcing(1.0), start="rest")
    ch = VANSChannel(cfg)
    s = ch.solver
    s.initialize(_u0)
    d = ch.domain
    msh = d.mesh
    ds = ufl.Measure("ds", domain=msh, subdomain_data=d.facet_tags)
    one = fem.Constant(msh, 1.0)
    area = compat.assemble_scalar(fem.form(one * ds(d.markers["bed"])), s.comm)
    vol = compat.assemble_scalar(fem.form(one * ufl.dx(domain=msh)), s.comm)
    f_bulk = fem.form(s.u_tilde[0] * ufl.dx)
    f_bulk_end = fem.form(s.u[0] * ufl.dx)
    f_tau = fem.form(NU * s.u_tilde[0].dx(1) * ds(d.markers["bed"]))
    # Delta from the vertex coordinates, as a DG0 field for the rebuilt residual
    xc = compat.cell_node_coordinates(msh)
    delta = fem.Function(compat.dg0_space(msh))
    delta.x.array[: len(xc)] = (np.abs(np.linalg.det(xc[:, 1:4, :] - xc[:, :1, :])) / 6.0) ** (1.0 / 3.0)
    # psi = e_x on the bed nodes; e_x itself
    V = s.u.function_space
    psi, ex = fem.Function(V), fem.Function(V)
    ex.interpolate(lambda x: np.stack([np.ones(x.shape[1]), 0 * x[0], 0 * x[0]]))
    bed_dofs = fem.locate_dofs_topological(V.sub(0), msh.topology.dim - 1, d.facets("bed"))
    psi.x.array[bed_dofs] = 1.0
    levels = tuple(fem.Function(f.function_space) for f in (s.u_n, s.u_nm1, s.p, s.k_n))
    forms = {name: _residual(s, delta, levels, v) for name, v in (("ex", ex), ("psi", psi))}
    v_free = fem.Function(V)
    v_free.x.array[:] = ex.x.array - psi.x.array
    forms["free"] = _residual(s, delta, levels, v_free)
    history = []
    q = ufl.TestFunction(s.Q)
    div_tilde = fem.form(ufl.inner(s.u_tilde, ufl.grad(q)) * ufl.dx)
    div_vec = compat.mpc_create_vector(s.mpc_p)
    for n in range(6):
        for lev, f in zip(levels, (s.u_n, s.u_nm1, s.p, s.k_n)):
            lev.x.array[:] = f.x.array
        s.step()
        scale = compat.mpc_assemble_vector(div_vec, div_tilde, s.mpc_p).norm(PETSc.NormType.NORM_INFINITY)
        row = {"u_bulk_tilde": compat.assemble_scalar(f_bulk, s.comm) / vol,
               "u_bulk": compat.assemble_scalar(f_bulk_end, s.comm) / vol,
               "tau_grad": compat.assemble_scalar(f_tau, s.comm) / area,
               "weak_mass": s.scheme.weak_mass_residual(), "div_scale": scale}
        for name, (F, conv) in forms.items():
            row[f"F_{name}"] = compat.assemble_scalar(F, s.comm)
            row[f"conv_{name}"] = compat.assemble_scalar(conv, s.comm)
        history.append(row)
    return {"channel": ch, "solver": s, "history": history, "area": area, "volume": vol}


def test_k_sgs_stays_finite_non_negative_and_is_produced(les):
    s = les["solver"]
    k = s.k_sgs.x.array
    assert np.isfinite(k).all()
    assert k.min() >= 0.0, k.min()
    assert k.max() > 10 * K_INIT, k.max()  # production by the wall shear and the perturbations


def test_nu_sgs_equals_ck_delta_sqrt_k_at_cell_centres(les):
    s = les["solver"]
    msh = s.domain.mesh
    n_cells = compat.num_owned_cells(msh)
    cells = np.arange(n_cells, dtype=np.int32)
    expr = fem.Expression(s.nu_sgs, np.array([[0.25, 0.25, 0.25]]))
    nu_solver = expr.eval(cells).reshape(-1)
    # independent Delta from the vertex coordinates: |det(x1 - x0, x2 - x0, x3 - x0)| / 6
    xc = compat.cell_node_coordinates(msh)
    vols = np.abs(np.linalg.det(xc[:, 1:4, :] - xc[:, :1, :])) / 6.0
    assert np.isclose(vols.sum(), les["volume"], rtol=1e-12)
    delta = vols ** (1.0 / 3.0)
    K = s.k_n.function_space
    k_centre = np.array([s.k_n.x.array[K.dofmap.cell_dofs(c)].mean() for c in cells])
    nu_direct = CK * delta * np.sqrt(np.maximum(k_centre, 0.0))
    assert nu_direct.max() > 1e-2 * NU  # the model is active, not a trivially zero comparison
    assert np.allclose(nu_solver, nu_direct, rtol=1e-10, atol=1e-14), np.max(np.abs(nu_solver - nu_direct))


def test_ipcs_projection_is_weakly_solenoidal(les):
    for row in les["history"]:
        assert row["div_scale"] > 1e-6  # the tentative velocity carries a divergence to remove
        assert row["weak_mass"] < 1e-7 * row["div_scale"], row


def test_mean_momentum_balance_over_a_step(les):
    """BDF2 steps (2 .. 6): the rebuilt residual vanishes for the admissible v = e_x - psi, i.e.
    V (1.5 U~_b^(n+1) - 2 U_b^n + 0.5 U_b^(n-1)) / dt = f V - int C_x(u~) - A tau_wall with
    tau_wall = -F(u~; psi) / A (the pressure term integrates to zero by periodicity)."""
    h, A, V = les["history"], les["area"], les["volume"]
    fV = 1.0 * V
    for n in range(1, len(h)):
        r = h[n]
        assert abs(r["F_free"]) < 1e-8 * fV, (n, r["F_free"])
        tau_wall = -r["F_psi"] / A
        assert np.isfinite(tau_wall) and 0.2 < tau_wall < 5.0, tau_wall
        if n >= 2:  # both earlier levels are end-of-step velocities of BDF2-consistent steps
            prev, prev2 = h[n - 1]["u_bulk"], h[n - 2]["u_bulk"]
            accel = (1.5 * r["u_bulk_tilde"] - 2.0 * prev + 0.5 * prev2) / DT
            budget = 1.0 - tau_wall * A / V - r["conv_ex"] / V
            assert abs(accel - budget) < 1e-6, (n, accel, budget)
    # the balance is a statement about the flow: out of equilibrium (wall stress != f delta) and the
    # bulk accelerates accordingly
    taus = [-r["F_psi"] / A for r in h[2:]]
    assert max(abs(1.0 - t) for t in taus) > 0.1, taus


def test_sgs_stress_in_the_bed_cells_adds_to_the_wall_stress(les):
    """tau_wall (the discrete reaction) exceeds nu <du_x/dy>_bed: k_sgs vanishes at the bed nodes only,
    and the SGS viscosity inside the bed cells carries stress to the wall (a first-cell effect of the
    model on this coarse grid; the benchmark reports its size on the LES grid)."""
    h, A = les["history"], les["area"]
    for r in h[2:]:
        assert -r["F_psi"] / A > r["tau_grad"], (r["F_psi"] / A, r["tau_grad"])


def test_conservative_convection_removes_no_mean_momentum(les):
    """int div(u (x) w) . e_x vanishes (periodic x, z; u = 0 on the bed; u_y = w_y = 0 on the top) for any
    discrete u, w: the conservative form conserves the mean momentum, which the skew form does only for a
    solenoidal w (it removes -1/2 int div(w) u_x; with the IPCS end-of-step velocity on coarse LES grids that
    is comparable to the driving force: benchmarks/fluid_channel_les.py reports it as conv_sink)."""
    from fesed.forms import vans

    s = les["solver"]
    V = s.u.function_space
    ex = fem.Function(V)
    ex.interpolate(lambda x: np.stack([np.ones(x.shape[1]), 0 * x[0], 0 * x[0]]))
    w = 2.0 * s.u_n - s.u_nm1
    c = s.coefficients

    def net(form):
        F = (vans.convection(s.u, ex, w, c, form) + vans.convection(w, ex, s.u, c, form)
             - vans.convection(w, ex, w, c, form))
        return compat.assemble_scalar(fem.form(F), s.comm)

    grad_mag = ufl.sqrt(ufl.inner(ufl.grad(s.u), ufl.grad(s.u)))
    scale = compat.assemble_scalar(fem.form(abs(s.u[0]) * grad_mag * ufl.dx), s.comm)
    skew_identity = compat.assemble_scalar(fem.form(-0.5 * ufl.div(s.u) * s.u[0] * ufl.dx), s.comm)
    assert abs(net("conservative")) < 1e-10 * scale, (net("conservative"), scale)
    # the skew form's net source at w = u is exactly -1/2 int div(u) u_x (and not zero here)
    F_skew_u = vans.convection(s.u, ex, s.u, c, "skew")
    skew = compat.assemble_scalar(fem.form(F_skew_u), s.comm)
    assert np.isclose(skew, skew_identity, rtol=1e-8, atol=1e-12 * scale), (skew, skew_identity)
    assert abs(skew_identity) > 1e-6 * scale
