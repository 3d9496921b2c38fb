"""Deposit, conservation, momentum exchange and the cap of fesed.coupling.averaging; the preassembled filter against
the plain UFL step form (forms/averaging.py) solved naively; random packings of known solid fraction."""
from __future__ import annotations

from mpi4py import MPI

import dolfinx_mpc
import numpy as np
import pytest
import ufl

import dolfinx.mesh as dmesh
from dolfinx import fem

from fesed.coupling.averaging import Averager, AveragingParams, constraint_for_domain, transfer
from fesed.fluid.mesh import tag_box_boundaries
from fesed.forms.averaging import BACKWARD_EULER, BDF2, diffusion_step, vertex_measure
from fesed.coupling.locate import make_locator

SIZE = np.array([1.2, 0.6, 0.8])
DIM = {"interval": 1, "triangle": 2, "quadrilateral": 2, "tetrahedron": 3, "hexahedron": 3}


def box(cell: str, n: int, periodic=(), graded: bool = False):
    """(mesh, V, constraint or None, locator, transverse measure) on [0, SIZE]; y graded if asked."""
    dim = DIM[cell]
    ct = getattr(dmesh.CellType, cell)
    if dim == 1:
        msh = dmesh.create_interval(MPI.COMM_SELF, n, [0.0, SIZE[1]])
    elif dim == 2:
        msh = dmesh.create_rectangle(MPI.COMM_SELF, [np.zeros(2), SIZE[:2]], [2 * n, n], ct)
    else:
        msh = dmesh.create_box(MPI.COMM_SELF, [np.zeros(3), SIZE], [2 * n, n, n], ct)
    if graded:
        a = 0 if dim == 1 else 1
        msh.geometry.x[:, a] = SIZE[1] * (msh.geometry.x[:, a] / SIZE[1]) ** 1.5
    V = fem.FunctionSpace(msh, ("Lagrange", 1))
    mpc = None
    if periodic:
        lo, hi = np.zeros(3), np.zeros(3)
        hi[:dim] = SIZE[:dim] if dim > 1 else 0.0
        mpc = constraint_for_domain(V, tag_box_boundaries(msh, lo, hi, periodic=periodic))
    transverse = {1: SIZE[0] * SIZE[2], 2: SIZE[2], 3: None}[dim]
    return msh, V, mpc, make_locator(msh, periodic=periodic or None), transverse


def random_particles(rng, n, periodic=()):
    """Positions in the box (beyond it along the periodic axes: the locator wraps them), radii."""
    x = rng.random((n, 3)) * SIZE
    for a in periodic:
        i = "xyz".index(a)
        x[:, i] += SIZE[i] * rng.integers(-2, 3, n)
    return x, 0.004 + 0.004 * rng.random(n)


def integral_ufl(f, msh, transverse):
    return fem.assemble_scalar(fem.form(f * ufl.dx(domain=msh))) * (transverse or 1.0)


CASES = [("interval", 12, ()), ("triangle", 6, ()), ("quadrilateral", 6, ("x",)), ("tetrahedron", 4, ("x",)),
         ("hexahedron", 4, ("x", "z"))]


@pytest.mark.parametrize("deposit", ["basis", "cell"])
@pytest.mark.parametrize("cell,n,periodic", CASES)
def test_averaging_deposit_integral_is_exact_before_smoothing(cell, n, periodic, deposit):
    msh, V, mpc, loc, At = box(cell, n, periodic, graded=True)
    avg = Averager(V, loc, AveragingParams(bandwidth=0.0, deposit=deposit), constraint=mpc,
                   transverse_measure=At)
    x, r = random_particles(np.random.default_rng(3), 3000, periodic)
    total = np.sum(4 / 3 * np.pi * r**3)
    eps = avg.solid_fraction(x, r)
    assert avg.n_capped == 0
    assert avg.integral(eps)[0] == pytest.approx(total, rel=1e-12)
    assert integral_ufl(eps, msh, At) == pytest.approx(total, rel=1e-12)
    if deposit == "cell":   # eq. (10): per cell; the deposit above is its conservative spread onto the DOFs
        cells = avg.solid_fraction_cells(x, r)
        assert np.sum(cells * loc.mesh_data.volume) * (At or 1.0) == pytest.approx(total, rel=1e-12)


@pytest.mark.parametrize("mass", ["lumped", "consistent"])
@pytest.mark.parametrize("scheme", ["bdf2", "backward-euler"])
@pytest.mark.parametrize("cell,n,periodic", [CASES[0], CASES[2], CASES[4]])
def test_averaging_integrals_and_momentum_exchange_are_exact_after_smoothing(cell, n, periodic, scheme, mass):
    msh, V, mpc, loc, At = box(cell, n, periodic)
    avg = Averager(V, loc, AveragingParams(bandwidth=0.15, steps=4, scheme=scheme, mass=mass),
                   constraint=mpc, transverse_measure=At)
    rng = np.random.default_rng(5)
    x, r = random_particles(rng, 2000, periodic)
    U, f = rng.standard_normal((len(x), 3)), rng.standard_normal((len(x), 3))
    rho_f = 1000.0
    res = avg.average(x, r, velocity=U, force=f, rho_f=rho_f)
    vol = 4 / 3 * np.pi * r**3
    ax = list(avg.vector_axes)
    assert avg.integral(res.eps_s)[0] == pytest.approx(vol.sum(), rel=1e-12)
    assert avg.integral(res.eps_f)[0] == pytest.approx(np.prod(SIZE) - vol.sum(), rel=1e-12)
    scale_u, scale_f = np.sum(vol * np.abs(U).sum(1)), np.abs(f).sum()
    assert np.max(np.abs(avg.integral(res.flux) - (vol[:, None] * U)[:, ax].sum(0))) < 1e-13 * scale_u
    assert np.max(np.abs(avg.integral(res.force) - f[:, ax].sum(0))) < 1e-13 * scale_f
    # the fluid receives exactly minus the particle forces: sum f_p + rho_f A_t int F_fp = 0 to round-off
    assert np.max(np.abs(f[:, ax].sum(0) + rho_f * avg.integral(res.source))) < 1e-13 * scale_f
    src = avg.momentum_source(x, f, rho_f=rho_f)
    assert np.max(np.abs(f[:, ax].sum(0) + rho_f * avg.integral(src))) < 1e-13 * scale_f


@pytest.mark.parametrize("cell", ["interval", "triangle", "quadrilateral", "tetrahedron", "hexahedron"])
def test_averaging_deposit_is_the_adjoint_of_evaluation(cell):
    # sum_i b_i g_i = sum_p w_p g(x_p) for every g in V: the deposit uses DOLFINx's basis functions
    msh, V, _, loc, At = box(cell, 4, graded=True)
    avg = Averager(V, loc, AveragingParams(bandwidth=0.0), transverse_measure=At)
    rng = np.random.default_rng(7)
    x, _ = random_particles(rng, 500)
    w = rng.random(len(x))
    b, totals = avg.deposit(avg.locate(x), w)
    g = fem.Function(V)
    g.x.array[:] = rng.standard_normal(g.x.array.shape)
    located = avg.locate(x)
    pts = np.zeros((len(x), 3))
    pts[:, : msh.geometry.dim] = x[:, list(avg.locator.axes)]
    g_at = g.eval(pts, located.cells)[:, 0]
    assert b[:, 0] @ g.x.array == pytest.approx(w @ g_at, rel=1e-12)
    assert totals[0] == pytest.approx(w.sum(), rel=1e-14)


@pytest.mark.parametrize("mass", ["lumped", "consistent"])
def test_averaging_preassembled_filter_equals_naive_ufl_steps(mass):
    # the same BDF2 filter written as plain UFL (forms.averaging.diffusion_step, vertex rule for the lumped
    # mass) and solved step by step with dolfinx_mpc.LinearProblem (reassembled, LU)
    msh, V, mpc, loc, At = box("quadrilateral", 6, ("x",))
    p = AveragingParams(bandwidth=0.2, steps=3, mass=mass)
    opts = {"ksp_rtol": 1e-13}
    x, r = random_particles(np.random.default_rng(11), 400, ("x",))
    raw = Averager(V, loc, AveragingParams(bandwidth=0.0, mass=mass), constraint=mpc, transverse_measure=At,
                   petsc_options=opts).solid_fraction(x, r)
    fast = Averager(V, loc, p, constraint=mpc, transverse_measure=At, petsc_options=opts).solid_fraction(x, r)
    Vm = mpc.function_space
    u, v = ufl.TrialFunction(Vm), ufl.TestFunction(Vm)
    u_n, u_nm1 = fem.Function(Vm), fem.Function(Vm)
    u_n.x.array[:] = raw.x.array
    u_nm1.x.array[:] = raw.x.array
    dxm = vertex_measure(msh) if mass == "lumped" else ufl.dx
    lu = {"ksp_type": "preonly", "pc_type": "lu"}
    for step in range(p.steps):
        a, L = diffusion_step(u, v, (u_n, u_nm1), p.tau / p.steps, BACKWARD_EULER if step == 0 else BDF2,
                              dx_mass=dxm)
        new = dolfinx_mpc.LinearProblem(a, L, mpc, bcs=[], petsc_options=lu).solve()
        u_nm1.x.array[:] = u_n.x.array
        u_n.x.array[:] = new.x.array
    assert np.max(np.abs(fast.x.array - u_n.x.array)) < 1e-10 * np.max(u_n.x.array)
    assert np.max(np.abs(fast.x.array - raw.x.array)) > 1e-2 * np.max(raw.x.array)   # it did smooth


def test_averaging_cap_limits_and_counts():
    msh, V, mpc, loc, At = box("hexahedron", 8, ("x", "z"))
    rng = np.random.default_rng(13)
    x = np.vstack([rng.random((4000, 3)) * SIZE,                                   # dilute background
                   np.array([0.6, 0.3, 0.4]) + 0.1 * rng.standard_normal((6000, 3))])  # dense cluster
    x[:, 1] = np.clip(x[:, 1], 0.0, SIZE[1])
    r = np.full(len(x), 0.01)
    free = Averager(V, loc, AveragingParams(bandwidth=0.1, cap=1.0), constraint=mpc)
    capped = Averager(V, loc, AveragingParams(bandwidth=0.1, cap=0.7), constraint=mpc)
    e_free = free.solid_fraction(x, r).x.array.copy()
    res = capped.average(x, r)
    unique = np.ones(len(e_free), dtype=bool)
    unique[: capped.n_owned] = capped.dof_weights > 0
    expect = int(np.count_nonzero(e_free[unique] > 0.7))
    assert free.n_capped == 0 and 0 < expect < unique.sum() // 2
    assert res.n_capped == capped.n_capped == expect
    assert res.eps_s.x.array.max() == pytest.approx(0.7, abs=1e-15)
    np.testing.assert_allclose(res.eps_s.x.array, np.minimum(e_free, 0.7), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(res.eps_f.x.array, 1.0 - res.eps_s.x.array)
    total = np.sum(4 / 3 * np.pi * r**3)
    assert res.capped_volume > 0
    assert capped.integral(res.eps_s)[0] == pytest.approx(total - res.capped_volume, rel=1e-12)


@pytest.mark.parametrize("cell,periodic", [("hexahedron", ("x", "z")), ("hexahedron", ()),
                                           ("quadrilateral", ())])
def test_averaging_uniform_random_packing_has_its_solid_fraction(cell, periodic):
    # N spheres uniform in the box, phi0 = N V_p / |box| = 0.3: the mean is exact, and with walls the field
    # stays phi0 up to them (zero flux reflects the kernel: no near-wall deficit), within the sampling noise,
    # whose relative std for the Gaussian kernel is (|mesh box| / (N (2 pi b^2)^(d/2)))^(1/2) ~ 1% here
    # (measured 0.6-1.4 times that inside, up to 2.2 times on the walls, where the kernel is folded)
    msh, V, mpc, loc, At = box(cell, 6, periodic)
    dim = DIM[cell]
    phi0, r, b = 0.3, 0.01, 0.2
    N = int(round(phi0 * np.prod(SIZE) / (4 / 3 * np.pi * r**3)))
    x = np.random.default_rng(17).random((N, 3)) * SIZE
    avg = Averager(V, loc, AveragingParams(bandwidth=b), constraint=mpc, transverse_measure=At)
    eps = avg.solid_fraction(x, r)
    vol = N * 4 / 3 * np.pi * r**3
    assert avg.integral(eps)[0] == pytest.approx(vol, rel=1e-12)
    xd = V.tabulate_dof_coordinates()[: avg.n_owned, :dim]
    e = eps.x.array[: avg.n_owned]
    wall = np.abs(xd[:, 1]) < 1e-12
    noise = np.sqrt(np.prod(SIZE[:dim]) / (N * (2 * np.pi * b * b) ** (dim / 2)))
    assert np.mean(e) == pytest.approx(phi0, rel=0.02)
    assert np.mean(e[wall]) == pytest.approx(phi0, rel=0.03)
    assert np.std(e) / phi0 < 3 * noise


def test_averaging_outside_particles_are_counted_not_deposited():
    msh, V, mpc, loc, At = box("quadrilateral", 6, ("x",))
    avg = Averager(V, loc, AveragingParams(bandwidth=0.1), constraint=mpc, transverse_measure=At)
    x = np.array([[0.3, 0.3, 0.1], [0.5, 1.5, 0.1], [7.0, 0.2, 0.1]])   # inside, above the top, wrapped in x
    res = avg.average(x, 0.01)
    assert res.n_outside == 1
    assert avg.integral(res.eps_s)[0] == pytest.approx(2 * 4 / 3 * np.pi * 0.01**3, rel=1e-12)


def test_averaging_transfer_into_a_p2_field_keeps_the_integral():
    msh, V, mpc, loc, At = box("triangle", 6)
    avg = Averager(V, loc, AveragingParams(bandwidth=0.1), transverse_measure=At)
    x, r = random_particles(np.random.default_rng(19), 300)
    f = np.random.default_rng(20).standard_normal((len(x), 3))
    W = fem.VectorFunctionSpace(msh, ("Lagrange", 2))
    out = transfer(avg.force_density(x, f), fem.Function(W))
    for k in range(2):
        assert integral_ufl(out[k], msh, At) == pytest.approx(f[:, k].sum(), rel=1e-11, abs=1e-12)
    same = transfer(avg.eps_s, fem.Function(V))
    np.testing.assert_array_equal(same.x.array, avg.eps_s.x.array)


def test_averaging_rejects_bad_input():
    with pytest.raises(ValueError, match="steps"):
        AveragingParams(bandwidth=1.0, steps=0)
    with pytest.raises(ValueError, match="scheme"):
        AveragingParams(bandwidth=1.0, scheme="crank-nicolson")
    msh, V, mpc, loc, At = box("quadrilateral", 2)
    with pytest.raises(ValueError, match="transverse_measure"):
        Averager(V, loc, AveragingParams(bandwidth=0.1))
    W = fem.FunctionSpace(msh, ("Lagrange", 2))
    with pytest.raises(ValueError, match="degree 1"):
        Averager(W, loc, AveragingParams(bandwidth=0.1), transverse_measure=1.0)
