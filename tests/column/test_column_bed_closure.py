"""Closures of the 1DV column with a bed inside it: the bed-integral mixing length (Drake & Calantoni
2001) and the drag damping of k-omega (Hsu, Jenkins & Liu 2004), against analytic limits; and a short
coupled sheet-flow run whose column top must follow eq. 12 while the bed top moves onshore."""
import json
import math

import numpy as np
import pytest

from fesed.column import ColumnConfig, ColumnSolver
from fesed.column.mixing import bed_integral_mixing_length

KAPPA = 0.41


# ---- bed-integral mixing length ---------------------------------------------------------------------
def ramp_bed(y, y0=0.002, y1=0.006, packed=0.6):
    """eps_s = packed below y0, linear down to 0 at y1, 0 above."""
    return packed * np.clip((y1 - y) / (y1 - y0), 0.0, 1.0)


def ramp_bed_length(y, y0=0.002, y1=0.006):
    """kappa int_0^y (1 - eps_s/0.6) of ramp_bed: 0, kappa (y - y0)^2 / (2 (y1 - y0)), kappa (y - (y0 +
    y1)/2) below y0, on the ramp, above it."""
    ramp = (y - y0) ** 2 / (2 * (y1 - y0))
    return KAPPA * np.where(y < y0, 0.0, np.where(y < y1, ramp, y - 0.5 * (y0 + y1)))


def test_bed_integral_of_a_ramp_equals_its_analytic_integral():
    nodes = np.linspace(0.0, 0.075, 151)                          # 0.5 mm: y0, y1 are nodes
    y = np.linspace(0.0, 0.075, 1001)
    lm = bed_integral_mixing_length(nodes, ramp_bed(nodes), y, KAPPA, 0.6)
    assert np.max(np.abs(lm - ramp_bed_length(y))) <= 1e-15


def test_bed_integral_clips_inside_a_cell_exactly():
    # eps_s = 0.9 (1 - y/b) linear over one coarse segment, eps_s_max = 0.6: the integrand
    # 1 - 1.5 (1 - y/b) is negative below y = b/3 (clipped to 0) and never reaches 1 below b
    b = 0.01
    nodes = np.array([0.0, b, 0.02])
    eps = np.array([0.9, 0.0, 0.0])
    y = np.linspace(0.0, 0.02, 41)
    lm = bed_integral_mixing_length(nodes, eps, y, KAPPA, 0.6)
    ys = b / 3.0
    exact = KAPPA * np.where(y < ys, 0.0, np.where(y < b, 0.75 * (y - ys) ** 2 / b, 0.75 * (b - ys) ** 2 / b
                                                    + (y - b)))
    assert np.max(np.abs(lm - exact)) <= 1e-15


def test_bed_integral_eps_s_max_from_the_field():
    nodes = np.linspace(0.0, 0.02, 41)
    eps = ramp_bed(nodes, packed=0.55)
    # None: eps_s,max = the field's 0.55, so the integrand is 1 - eps_s/0.55 = the 0.6 ramp's
    assert np.allclose(bed_integral_mixing_length(nodes, eps, nodes, KAPPA, None), ramp_bed_length(nodes),
                       rtol=0, atol=1e-15)
    # a fixed 0.6 leaves 1 - 0.55/0.6 of the integrand in the packed bed
    lm = bed_integral_mixing_length(nodes, eps, [0.002], KAPPA, 0.6)
    assert lm[0] == pytest.approx(KAPPA * 0.002 * (1 - 0.55 / 0.6), rel=1e-12)


def bed_solver(eps_s=None, **kw):
    cfg = dict(closure="mixing-length", mixing_length="bed-integral", n_cells=150, grading=0.0, dt=1e-3)
    cfg.update(kw)
    solver = ColumnSolver(ColumnConfig(**cfg), implicit_drag=True)
    if eps_s is not None:
        solver.eps_f.x.array[:] = 1.0 - eps_s(solver.Q.tabulate_dof_coordinates()[:, 0])
    return solver


def lm_at_dofs(solver):
    return solver.l_m.function_space.tabulate_dof_coordinates()[:, 0], solver.l_m.x.array


def test_solver_mixing_length_is_the_analytic_integral_and_zero_in_the_packed_bed():
    solver = bed_solver(ramp_bed)
    solver.beta.x.array[:] = 5e5 * ramp_bed(solver.Q.tabulate_dof_coordinates()[:, 0]) / 0.6  # a stiff bed
    for _ in range(20):          # the wave's first steps: the l_m in use is the one of the step's eps_f
        solver.step()
    y, lm = lm_at_dofs(solver)
    # P2 dofs: vertices and midpoints; the integral is piecewise quadratic (exact in P2)
    assert np.max(np.abs(lm - ramp_bed_length(y))) <= 1e-15
    packed = y < 0.002
    assert np.all(lm[packed] == 0.0)
    yc, nu_t = solver.profile("nu_t")
    assert np.all(nu_t[yc < 0.002] == 0.0) and nu_t[yc > 0.01].max() > 0.0


def test_clear_water_mixing_length_is_kappa_y():
    solver = bed_solver()                     # eps_f = 1: no grains
    y, lm = lm_at_dofs(solver)
    assert np.max(np.abs(lm - KAPPA * y)) <= 1e-15
    solver.step()
    assert np.max(np.abs(lm_at_dofs(solver)[1] - KAPPA * y)) <= 1e-15
    # nu_t = (kappa y)^2 |du/dy| at the cell centres, du/dy of the solved u
    import dolfinx.fem as fem
    for _ in range(30):
        solver.step()
    y_c, nu_t = solver.profile("nu_t")
    import ufl
    cells = np.arange(solver.config.n_cells, dtype=np.int32)
    at_mid = lambda e: fem.Expression(e, np.array([[0.5]])).eval(cells).reshape(-1)  # noqa: E731
    dudy, mid = at_mid(solver.u.dx(0)), at_mid(ufl.SpatialCoordinate(solver.mesh)[0])
    order = np.argsort(mid)
    np.testing.assert_allclose(nu_t, (KAPPA * mid[order]) ** 2 * np.abs(dudy[order]), rtol=1e-10, atol=1e-18)
    assert nu_t.max() > 1e-5          # a turbulent Stokes layer, not a laminar one


def test_mixing_length_options_are_validated():
    with pytest.raises(ValueError, match=r"ColumnConfig\.mixing_length = "):
        ColumnConfig(mixing_length="prandtl")
    with pytest.raises(ValueError, match=r"ColumnConfig\.eps_s_max = "):
        ColumnConfig(eps_s_max=1.5)
    with pytest.raises(ValueError, match=r"ColumnConfig\.drag_t_mf = "):
        ColumnConfig(drag_t_mf=1.0)
    with pytest.raises(ValueError, match=r"ColumnConfig\.drag_c3_omega = "):
        ColumnConfig(drag_c3_omega=-0.1)
    with pytest.raises(ValueError, match=r"ColumnConfig\.grain_velocity = "):
        ColumnConfig(grain_velocity="centre")
    with pytest.raises(ValueError, match="implicit_drag"):
        ColumnSolver(ColumnConfig(closure="k-omega", drag_damping=True))


# ---- k-omega bed length limit -----------------------------------------------------------------------
def k_omega_over_ramp_bed(limit: bool, steps: int = 250):
    """The wave's first 0.25 s over ramp_bed (packed below 2 mm) with a stiff bed's drag, k-omega."""
    cfg = dict(closure="k-omega", n_cells=150, grading=0.0, dt=1e-3, bed_length_limit=limit)
    solver = ColumnSolver(ColumnConfig(**cfg), implicit_drag=True)
    yq = solver.Q.tabulate_dof_coordinates()[:, 0]
    solver.eps_f.x.array[:] = 1.0 - ramp_bed(yq)
    solver.beta.x.array[:] = 5e5 * ramp_bed(yq) / 0.6
    for _ in range(steps):
        solver.step()
    return solver


def test_bed_length_limit_removes_eddies_from_the_packed_bed():
    free, limited = k_omega_over_ramp_bed(False), k_omega_over_ramp_bed(True)
    y, lm = lm_at_dofs(limited)
    assert np.max(np.abs(lm - ramp_bed_length(y))) <= 1e-15        # the bed-integral l, as tested above
    yc, nu_free = free.profile("nu_t")
    _, nu_lim = limited.profile("nu_t")
    _, k_lim = limited.profile("k")
    _, om_lim = limited.profile("omega")
    packed = yc < 0.002
    # without the limit k-omega's eddies fill the packed bed; with it nu_t is exactly 0 where l = 0
    assert nu_free[packed].max() > 1e-3 * nu_free.max()
    assert np.all(nu_lim[packed] == 0.0)
    # the limit only ever lowers nu_t below k / omega (same state; the stress limiter's omega~ >= omega)
    assert np.all(nu_lim <= np.maximum(k_lim, 0.0) / om_lim * (1 + 1e-9) + 1e-18)
    # and it acts only near the bed: 3 cm up (l = kappa (y - 4 mm) > k-omega's length) nu_t is as free
    far = yc > 0.03
    assert nu_lim[far].min() > 0.5 * limited.config.nu
    np.testing.assert_allclose(nu_lim[far], nu_free[far], rtol=0.3)


def test_bed_length_limit_is_validated():
    with pytest.raises(ValueError, match=r"ColumnConfig\.bed_length_limit = .*closure = k-omega"):
        ColumnConfig(closure="mixing-length", bed_length_limit=True)
    with pytest.raises(ValueError, match=r"ColumnConfig\.bed_length_limit = "):
        ColumnConfig(closure="k-omega", bed_length_limit="yes")


# ---- k-omega drag damping -------------------------------------------------------------------------
RHO = 1000.0


def decaying_k_omega(beta, eps_f=1.0, damping=True, c3=0.0, steps=100, dt=2e-3):
    """Still water (dpdx = 0, u = 0: no production) with uniform k and omega; uniform beta and eps_f.
    Returns (t, k, omega) at mid-column, far from the bed's boundary layer of omega."""
    cfg = ColumnConfig(closure="k-omega", period=None, dpdx=0.0, dt=dt, start="rest", n_cells=60,
                       grading=0.0, rho=RHO, intensity_init=1e3, nut_ratio_init=100.0,
                       drag_damping=damping, drag_c3_omega=c3)
    solver = ColumnSolver(cfg, implicit_drag=True)
    solver.beta.x.array[:] = beta
    solver.eps_f.x.array[:] = eps_f
    out = []

    def mid(s):
        y, k = s.profile("k")
        _, om = s.profile("omega")
        i = np.argmin(np.abs(y - 0.5 * cfg.H))
        out.append((s.t, k[i], om[i]))

    mid(solver)
    for _ in range(steps):
        solver.step()
        mid(solver)
    assert np.all(solver.u.x.array == 0.0)
    return np.array(out).T


@pytest.mark.parametrize("eps_f", [1.0, 0.5])
def test_drag_damping_decays_k_at_two_beta_over_rho(eps_f):
    beta = 2500.0                                   # 2 beta / rho = 5 1/s
    t, k_d, om_d = decaying_k_omega(beta, eps_f)
    _, k_0, om_0 = decaying_k_omega(beta, eps_f, damping=False)
    # the undamped k decays by beta* k omega only (omega ~ 2.7 1/s here), the damped one faster
    assert k_d[-1] < 0.5 * k_0[-1]
    # c3_omega = 0: omega untouched but for k in its diffusivity (W is not quite uniform mid-column)
    np.testing.assert_allclose(om_d, om_0, rtol=2e-3)
    # d/dt ln(k_d / k_0) = -2 beta (1 - t_mf) / (rho eps_f) (the eps_f-weighted k equation)
    rate = -np.polyfit(t, np.log(k_d / k_0), 1)[0]
    assert rate == pytest.approx(2.0 * beta / (RHO * eps_f), rel=5e-3)


def test_drag_damping_of_omega_follows_its_ode():
    # c3_omega > 0, uniform fields: d omega/dt = -beta0 omega^2 - a omega, a = 2 c3 beta / rho, solved
    # exactly: omega = a w0 e^{-a t} / (a + beta0 w0 (1 - e^{-a t}))
    beta, c3, beta0 = 2500.0, 0.2, 0.0708
    t, _, om = decaying_k_omega(beta, c3=c3)
    a, w0 = 2.0 * c3 * beta / RHO, om[0]
    exact = a * w0 * np.exp(-a * t) / (a + beta0 * w0 * (1.0 - np.exp(-a * t)))
    np.testing.assert_allclose(om, exact, rtol=2e-3)
    assert om[-1] < 0.85 * w0


# ---- coupled: the sheet-flow scenes' default closure -----------------------------------------------
U1, U2, T = 1.06, 0.22, 5.0


SMALL_AREA = "domain.hi=[0.004780460228890102, 0.075, 0.00276]"  # sheetflow-mini on a quarter: 720 grains


@pytest.fixture(scope="module")
def bed_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("beds")


@pytest.mark.parametrize("grain_velocity", ["point", "filtered"])
def test_filtered_grain_velocity_balances_the_implicit_drag(bed_cache, tmp_path, grain_velocity):
    # the first 0.3 s of the quarter mini: the fluid's implicit drag loss A int beta (u - U_s) dy against
    # the grains' gain sum K_p (u_p - v_p); with u sampled at the grain centres the shear layer at the bed
    # top (u from ~0 to ~0.2 m/s over the filter width) makes them differ by a factor ~3
    from fesed.runs.coupled import build_simulation
    from fesed.runs.plan import plan_run
    from fesed.scene.tables import Scene
    from fesed.sheetflow.run import SheetFlowRun

    scene = Scene.from_toml("sheetflow-mini", overrides=[
        SMALL_AREA, f'particles.bed.cache="{bed_cache}"', f'fluid.column.grain_velocity="{grain_velocity}"'])
    sim = build_simulation(scene, SheetFlowRun(plan_run(scene).sheetflow, tmp_path).particles())
    sim.run(until=0.3)
    fluid, grains = sim.implicit_drag_exchange[:, 0]
    assert fluid < -5.0 * sim.fluid.area                        # [N]: > 5 Pa of bed shear
    if grain_velocity == "filtered":
        assert abs(fluid + grains) < 0.1 * abs(fluid)
    else:
        assert abs(fluid + grains) > 0.3 * abs(fluid)           # the known imbalance of "point"


@pytest.fixture(scope="module")
def mini_crest(tmp_path_factory, bed_cache):
    """sheetflow-mini as shipped ([fluid.column]: the bed-integral mixing length capped at 2.7 mm, grains
    seeing the filtered u) on a quarter of its area (720 grains), t = 0 ... 1.5 s = 0.3 T through the
    onshore crest."""
    from fesed.cli import main

    out = tmp_path_factory.mktemp("bed_closure") / "mini"
    args = ["run", "sheetflow-mini", "--out", str(out)]
    for o in ("run.progress=false", SMALL_AREA, f'particles.bed.cache="{bed_cache}"', "run.t_end=1.5",
              "run.output_every=0.75",
              "output.particles=false", "output.plots=false"):
        args += ["--set", o]
    assert main(args) == 0
    return json.loads((out / "summary.json").read_text())


def test_sheetflow_default_keeps_the_free_stream_and_moves_the_bed(mini_crest):
    s = mini_crest
    col = s["scene"]["fluid"]["column"]
    assert col["closure"] == "mixing-length" and col["mixing_length"] == "bed-integral"
    assert col["grain_velocity"] == "filtered"
    h = s["sheetflow_history"]
    t, u_top, u12, vx = (np.array(h[k]) for k in ("t", "u_top", "u_eq12", "top_vx"))
    w = 2.0 * math.pi / T
    np.testing.assert_allclose(u12, U1 * np.sin(w * t) - U2 * np.cos(2 * w * t), atol=1e-12)
    # the column top is the free stream of eq. 12 over the whole 0.3 T (within 3 % of u1 + u2)
    assert t[-1] == pytest.approx(1.5) and np.max(np.abs(u_top - u12)) < 0.03 * (U1 + U2)
    # the bed top moves onshore at the crest (t/T = 0.2 ... 0.26), and the rate q of eq. 14 is onshore
    crest = (t > 1.0) & (t < 1.3)
    assert np.all(vx[crest] > 5e-3), vx[crest]
    tr = s["transport"]
    tq, q = np.array(tr["t"]), np.array(tr["q"])
    assert np.all(q[(tq > 1.0) & (tq < 1.3)] > 0.0)
