"""1DV steady half channel at Re_tau = 178 with k-omega (Wilcox 2006), Spalart-Allmaras and a mixing length
against the MKM (1999) DNS.

Wall units: H = 1 (the half height), u_tau = 1, nu = 1 / Re_tau, so (1/rho) dp/dx = -u_tau^2 / H = -1 and
y+ = y Re_tau, U+ = u. Free slip at the centreline y = H, no slip at the wall, resolved wall (bed cell at
y+ = 0.2, omega = 6 nu / (beta0 y^2) on the bed cell). The steady state is reached by BDF2 time stepping
from Reichardt's wall law.

Measured (64 P2 cells): U+ is 7.2 % below the DNS at y+ = 30, 5.7 % at y+ = 40, 4.4 % at y+ = 52 and
2.8-3.5 % above. That deficit is the model's: it is the same on 32, 64 and 128 cells, with P1 or P2
turbulence, and in an independent check with omega (not ln omega) as unknown. The standard (high-Re)
Wilcox (2006) model reaches the log law (kappa = 0.40, B ~ 5.3) only near y+ ~ 60, while the DNS at this
low Re_tau sits above it in 30 < y+ < 60. So the issue's bound, 5 % for y+ > 30, holds here for y+ >= 50;
the strict form is kept as an expected failure so that a model change that meets it shows up.
Neither part of the 2006 model is the cause: without its stress limiter (C_lim = 0) the profile is the
same, without cross diffusion (sigma_do = 0) the deficit at y+ = 30 is the same 7.2 % (centreline 4.2 %),
and the 1988 coefficients (alpha 5/9, beta 3/40, sigma = sigma* = 1/2) are further off (8.7 % at
y+ = 30, 5.9 % at the centreline). A van Driest mixing length (A+ = 26, capped at 0.09 H) gives 8.1 %
at y+ = 25-35, the same as an independent ODE integration of it to 4 digits.

Wilcox's (2006) low-Reynolds-number variant (ColumnConfig.low_re, sec. 4.9.1 of his book) does not help
the mean profile. Max |U+ - U+_MKM| / U+_MKM, 64 P2 cells (P1 turbulence) / 128 P2 cells (P2 turbulence):

    ============  =============  =============  =============  =============
    model         y+ > 30        y+ > 50        y+ > 100       centreline
    ============  =============  =============  =============  =============
    standard      7.2 / 7.2 %    4.4 / 4.5 %    3.5 / 3.6 %    3.5 / 3.6 %
    low-Re        10.7 / 10.8 %  7.8 / 7.8 %    4.9 / 4.9 %    4.8 / 4.8 %
    ============  =============  =============  =============  =============

(all below the DNS, largest at y+ = 30 and 52; the low-Re figures are the same within 0.3 % on 32 cells
and with P1 turbulence on 128 cells, and an independent finite-difference solution of the same equations
on 120 and 240 stretched nodes gave 10.7 %, 7.7-7.8 %, centre 4.7-4.8 %). Its outer profile sits lower
(U+ - ln(y+)/0.41 = 5.1 at y+ = 100, standard: 5.4); what it does reproduce is the near-wall peak of k+:
4.08 at y+ = 14.6 against the DNS's 4.10 at y+ = 15.3 (standard model: 2.29 at y+ = 28). Its tests assert
those measured bounds: U+ within 5 % only from y+ = 100.

Spalart-Allmaras (SA-noft2, closure = "spalart-allmaras") meets the issue's bound: U+ within 1.56 % of the
DNS for y+ > 30 (largest at y+ = 90-94, above it), 0.80 % at the centreline, with 64 P2/P1 cells, the same
within 2e-5 on 128 P2/P2 cells. Its FE solution agrees with an independent finite-volume solution of the
same equations (``sa_finite_difference_channel``) to 1e-4 on 200 nodes, converging at second order.
"""
import numpy as np
import pytest

from fesed.column import ColumnConfig, ColumnSolver, read_mkm_channel

RE_TAU = 178.12  # the DNS's Re_tau; its y+ runs 0 .. 178.12


def channel_solver(**kw):
    cfg = dict(H=1.0, nu=1.0 / RE_TAU, rho=1.0, period=None, dpdx=-1.0, dt=0.5, closure="k-omega",
               n_cells=64, grading=2.5, start="wall-law")
    cfg.update(kw)
    return ColumnSolver(ColumnConfig(**cfg))


@pytest.fixture(scope="module")
def mkm(shared_dir):
    path = shared_dir / "data" / "mkm_channel_retau180" / "DNS_channel_Retau_180.d"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return read_mkm_channel(path)


@pytest.fixture(scope="module")
def steady_k_omega():
    solver = channel_solver()
    solver.run_to_steady(tol=1e-9, max_steps=2000)
    return solver


@pytest.fixture(scope="module")
def steady_k_omega_low_re():
    solver = channel_solver(low_re=True)
    solver.run_to_steady(tol=1e-9, max_steps=2000)
    return solver


def u_plus_error(solver, mkm, y_plus_min):
    sel = mkm["y_plus"] > y_plus_min
    u_plus = solver.sample(mkm["y_plus"][sel] / RE_TAU)
    return np.abs(u_plus - mkm["U_plus"][sel]) / mkm["U_plus"][sel]


def test_k_omega_matches_mkm_mean_profile(mkm, steady_k_omega):
    rel50 = u_plus_error(steady_k_omega, mkm, 50.0).max()
    rel30 = u_plus_error(steady_k_omega, mkm, 30.0).max()
    assert rel50 <= 0.05, f"max |U+ - U+_MKM| / U+_MKM = {rel50:.3f} for y+ > 50"
    assert rel30 <= 0.08, f"max |U+ - U+_MKM| / U+_MKM = {rel30:.3f} for y+ > 30"


@pytest.mark.xfail(strict=True, reason="Wilcox (2006) k-omega is 7.2 % low at y+ = 30 at Re_tau = 178 "
                                       "(model limit, mesh-converged; see the module docstring); "
                                       "Spalart-Allmaras meets the bound (1.56 %)")
def test_k_omega_within_5_percent_from_y_plus_30(mkm, steady_k_omega):
    assert u_plus_error(steady_k_omega, mkm, 30.0).max() <= 0.05


def test_bed_length_limit_is_inactive_in_a_clear_channel(steady_k_omega):
    # eps_f = 1: l = kappa y, never below k-omega's own length sqrt(k)/(beta*^(1/4) omega) here
    limited = channel_solver(bed_length_limit=True)
    limited.run_to_steady(tol=1e-9, max_steps=2000)
    y = np.geomspace(0.2, RE_TAU, 60) / RE_TAU
    np.testing.assert_allclose(limited.sample(y), steady_k_omega.sample(y), rtol=1e-9)


def test_k_omega_profile_is_mesh_converged(mkm, steady_k_omega):
    fine = channel_solver(n_cells=128, turbulence_degree=2)
    fine.run_to_steady(tol=1e-9, max_steps=2000)
    y = np.geomspace(1.0, RE_TAU, 40) / RE_TAU
    diff = np.abs(fine.sample(y) - steady_k_omega.sample(y)) / np.maximum(fine.sample(y), 1e-12)
    assert diff.max() <= 5e-3, f"U+ changes by {diff.max():.2e} from 64 P2/P1 to 128 P2/P2 cells"


def test_wall_shear_balances_the_pressure_gradient(steady_k_omega):
    # steady half channel: tau_w / rho = -H dp/dx / rho = u_tau^2 = 1
    tau = steady_k_omega.config.nu * steady_k_omega.wall_shear_rate()
    assert tau == pytest.approx(1.0, rel=1e-6)
    _, k = steady_k_omega.profile("k")
    assert k.min() >= 0.0 and 0.5 < k.max() < 10.0


def test_k_omega_low_re_mean_profile_bounds(mkm, steady_k_omega_low_re):
    # Measured (64 P2 cells, mesh-converged, see the module docstring): 10.7 % (y+ > 30), 7.8 % (y+ > 50),
    # 4.9 % (y+ > 100), 4.8 % at the centreline; the 5 % holds for the low-Re variant from y+ = 100.
    rel30, rel50, rel100 = (u_plus_error(steady_k_omega_low_re, mkm, y).max() for y in (30.0, 50.0, 100.0))
    centre = u_plus_error(steady_k_omega_low_re, mkm, 30.0)[-1]
    assert rel30 <= 0.11, f"max |U+ - U+_MKM| / U+_MKM = {rel30:.4f} for y+ > 30"
    assert rel50 <= 0.08, f"max |U+ - U+_MKM| / U+_MKM = {rel50:.4f} for y+ > 50"
    assert rel100 <= 0.05, f"max |U+ - U+_MKM| / U+_MKM = {rel100:.4f} for y+ > 100"
    assert centre <= 0.05, f"|U+ - U+_MKM| / U+_MKM = {centre:.4f} at the centreline"


def test_k_omega_low_re_near_wall_k_peak(mkm, steady_k_omega_low_re, steady_k_omega):
    # the variant's purpose: the sharp near-wall peak of k (DNS: k+ = 4.10 at y+ = 15.3); standard: 2.29 at 28
    i = int(np.argmax(mkm["k_plus"]))
    y, k = steady_k_omega_low_re.profile("k")
    j = int(np.argmax(k))
    assert k[j] == pytest.approx(mkm["k_plus"][i], rel=0.03)
    assert abs(y[j] * RE_TAU - mkm["y_plus"][i]) <= 2.0
    assert steady_k_omega.profile("k")[1].max() < 0.6 * mkm["k_plus"][i]


def test_k_omega_low_re_wall_shear_balances_the_pressure_gradient(steady_k_omega_low_re):
    tau = steady_k_omega_low_re.config.nu * steady_k_omega_low_re.wall_shear_rate()
    assert tau == pytest.approx(1.0, rel=1e-6)
    _, k = steady_k_omega_low_re.profile("k")
    assert k.min() >= 0.0 and 0.5 < k.max() < 10.0


def test_k_omega_low_re_profile_is_mesh_converged(steady_k_omega_low_re):
    fine = channel_solver(low_re=True, n_cells=128, turbulence_degree=2)
    fine.run_to_steady(tol=1e-9, max_steps=2000)
    y = np.geomspace(1.0, RE_TAU, 40) / RE_TAU
    diff = np.abs(fine.sample(y) - steady_k_omega_low_re.sample(y)) / np.maximum(fine.sample(y), 1e-12)
    assert diff.max() <= 5e-3, f"U+ changes by {diff.max():.2e} from 64 P2/P1 to 128 P2/P2 cells"


@pytest.fixture(scope="module")
def steady_sa():
    solver = channel_solver(closure="spalart-allmaras")
    solver.run_to_steady(tol=1e-9, max_steps=2000)
    return solver


def test_spalart_allmaras_within_5_percent_from_y_plus_30(mkm, steady_sa):
    # the bound; measured 1.56 % (y+ = 90-94, above the DNS), 0.80 % at the centreline
    rel = u_plus_error(steady_sa, mkm, 30.0)
    assert rel.max() <= 0.05, f"max |U+ - U+_MKM| / U+_MKM = {rel.max():.4f} for y+ > 30"
    assert rel[-1] <= 0.015, f"|U+ - U+_MKM| / U+_MKM = {rel[-1]:.4f} at the centreline"


def sa_finite_difference_channel(n_nodes=200, grading=2.5):
    """U+(y+) of the same SA-noft2 half channel by node-centred finite volumes and Newton (numerical
    Jacobian): an independent discretisation of forms.turbulence.spalart_allmaras_residual's equations."""
    from fesed.forms.turbulence import SPALART_ALLMARAS as c
    nu = 1.0 / RE_TAU
    s = np.linspace(0.0, 1.0, n_nodes + 1)
    y = 1.0 - np.tanh(grading * (1.0 - s)) / np.tanh(grading)
    dy = np.diff(y)
    vol = np.r_[1.0, 0.5 * (y[2:] - y[:-2]), 0.5 * dy[-1]]
    d = np.r_[1.0, y[1:]]

    def nu_t(nt):
        chi3 = (nt / nu) ** 3
        return nt * chi3 / (chi3 + c.cv1**3)

    def residual(nt):
        chi = nt / nu
        fv1 = chi**3 / (chi**3 + c.cv1**3)
        omega = (1.0 - y) / (nu + nu_t(nt))       # total stress (nu + nu_t) dU/dy = 1 - y
        s_b = nt * (1.0 - chi / (1.0 + chi * fv1)) / (c.kappa * d) ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            s_t = np.where(s_b >= -c.c2 * omega, omega + s_b, omega + omega * (c.c2**2 * omega + c.c3 * s_b)
                           / ((c.c3 - 2.0 * c.c2) * omega - s_b))
            r = np.where(nt > 0, np.minimum(nt / (s_t * (c.kappa * d) ** 2), 10.0), 0.0)
        g = r + c.cw2 * (r**6 - r)
        fw = g * ((1.0 + c.cw3**6) / (g**6 + c.cw3**6)) ** (1.0 / 6.0)
        grad = np.diff(nt) / dy
        flux = np.r_[(nu + 0.5 * (nt[1:] + nt[:-1])) * grad / c.sigma, 0.0]   # zero flux at y = H
        grad_node = np.r_[0.0, 0.5 * (grad[1:] + grad[:-1]), 0.0]
        src = c.cb1 * s_t * nt - c.cw1 * fw * (nt / d) ** 2 + c.cb2 / c.sigma * grad_node**2
        res = (flux[1:] - flux[:-1]) / vol[1:] + src[1:]
        return np.r_[nt[0], res]

    nt = 0.41 * y * (1.0 - y) * (1.0 - np.exp(-y * RE_TAU / 26.0)) / 2.0
    dtau = 1e-2
    for _ in range(200):
        r0 = residual(nt)
        jac = np.empty((nt.size, nt.size))
        for j in range(nt.size):
            h = 1e-7 * max(abs(nt[j]), 1e-6)
            e = np.zeros(nt.size)
            e[j] = h
            jac[:, j] = (residual(nt + e) - r0) / h
        a = np.eye(nt.size) / dtau - jac
        a[0] = 0.0
        a[0, 0] = 1.0
        step = np.linalg.solve(a, np.r_[-nt[0], r0[1:]])
        nt = np.maximum(nt + step, 0.0)
        dtau = min(1.5 * dtau, 1e6)
        if np.abs(step).max() < 1e-12:
            break
    else:
        raise RuntimeError("finite-difference SA channel did not converge")
    dudy = (1.0 - y) / (nu + nu_t(nt))
    u = np.r_[0.0, np.cumsum(0.5 * (dudy[1:] + dudy[:-1]) * dy)]
    return y * RE_TAU, u


def test_spalart_allmaras_matches_an_independent_finite_difference_solution(steady_sa):
    # measured max relative difference over 1 <= y+ <= 178: 4.2e-4, 1.0e-4, 2.1e-5 on 100, 200, 400 FD nodes
    # (second order toward the FE profile)
    y_plus, u_fd = sa_finite_difference_channel()
    yp = np.geomspace(1.0, RE_TAU, 50)
    u_fe = steady_sa.sample(yp / RE_TAU)
    diff = np.abs(u_fe - np.interp(yp, y_plus, u_fd)) / np.interp(yp, y_plus, u_fd)
    assert diff.max() <= 1e-3, f"FE and FD SA profiles differ by {diff.max():.2e}"


def test_spalart_allmaras_is_mesh_and_quadrature_converged(steady_sa):
    # measured 2.1e-5 (and 8e-7 from quadrature degree 6 to 12 alone, on 64 cells)
    fine = channel_solver(closure="spalart-allmaras", n_cells=128, turbulence_degree=2, quadrature_degree=12)
    fine.run_to_steady(tol=1e-9, max_steps=2000)
    y = np.geomspace(1.0, RE_TAU, 40) / RE_TAU
    diff = np.abs(fine.sample(y) - steady_sa.sample(y)) / fine.sample(y)
    assert diff.max() <= 5e-4, f"U+ changes by {diff.max():.2e} from 64 P2/P1 (q 6) to 128 P2/P2 (q 12)"


def test_spalart_allmaras_wall_shear_and_near_wall_nu_tilde(steady_sa):
    tau = steady_sa.config.nu * steady_sa.wall_shear_rate()
    assert tau == pytest.approx(1.0, rel=1e-6)
    # SA's design (Spalart & Allmaras 1994, sec. "near-wall region"): nu tilde = kappa u_tau y down to the
    # wall; measured 0.989-0.993 of it for y+ <= 2 (the channel's falling stress 1 - y lowers it further up)
    y, nt = steady_sa.profile("nu_tilde")
    assert nt.min() >= 0.0
    sel = y * RE_TAU <= 2.0
    np.testing.assert_allclose(nt[sel], 0.41 * y[sel], rtol=0.02)


def test_mixing_length_channel(mkm):
    solver = channel_solver(closure="mixing-length", lm_max=0.09)  # Escudier's cap 0.09 H
    solver.run_to_steady(tol=1e-9, max_steps=2000)
    rel = u_plus_error(solver, mkm, 30.0)
    assert rel.max() <= 0.09 and rel[-1] <= 0.02, \
        f"U+ errors {rel.max():.3f} (y+ > 30), {rel[-1]:.3f} (centre)"
