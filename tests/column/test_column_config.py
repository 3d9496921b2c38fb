"""ColumnConfig validation: bad input raises ValueError naming the field; failures name step, time, field."""
import math

import numpy as np
import pytest

from fesed.column import ColumnConfig, ColumnSolver, ColumnSolverError


@pytest.mark.parametrize("kwargs, field", [
    (dict(nu=-1.0e-6), "nu"),
    (dict(nu=0.0), "nu"),
    (dict(n_cells=0), "n_cells"),
    (dict(n_cells=2.5), "n_cells"),
    (dict(closure="k-epsilon"), "closure"),
    (dict(H=-0.1), "H"),
    (dict(rho=math.nan), "rho"),
    (dict(degree=3), "degree"),
    (dict(grading=-1.0), "grading"),
    (dict(dt=0.0), "dt"),
    (dict(period=-5.0), "period"),
    (dict(period=None), "dpdx"),
    (dict(period=None, dpdx=-1.0), "dt"),
    (dict(dpdx=-1.0), "dpdx"),
    (dict(start="wall-law"), "start"),
    (dict(start="sideways"), "start"),
    (dict(ks=-1e-3), "ks"),
    (dict(closure="spalart-allmaras", ks=1e-3), "ks"),
    (dict(closure="spalart-allmaras", quadrature_degree=1), "quadrature_degree"),
    (dict(quadrature_degree=6.0), "quadrature_degree"),
    (dict(forcing_control="piston"), "forcing_control"),
    (dict(period=None, dpdx=-1.0, dt=1e-3, forcing_control="free-stream"), "forcing_control"),
])
def test_bad_input_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=rf"ColumnConfig\.{field} = "):
        ColumnConfig(**kwargs)


def test_defaults_are_the_paper_wave():
    cfg = ColumnConfig()
    assert (cfg.u1, cfg.u2, cfg.period, cfg.H, cfg.nu) == (1.06, 0.22, 5.0, 0.075, 1.0e-6)
    assert cfg.time_step == pytest.approx(5.0 / 200) and cfg.start_state == "laminar-periodic"
    assert ColumnConfig(period=None, dpdx=lambda t: -1.0, dt=0.1).start_state == "rest"


def test_nan_force_raises_naming_step_time_and_field():
    solver = ColumnSolver(ColumnConfig(n_cells=8, closure="laminar"))
    solver.step()
    solver.F_fp.x.array[:] = np.nan
    with pytest.raises(ColumnSolverError, match=r"step 2 \(from t = 0\.025 s\), field 'u'"):
        solver.step()


def test_newton_failure_names_a_field_and_options_do_not_leak():
    opts = {"fesed_column_komega_snes_max_it": 1}
    cfg = ColumnConfig(closure="k-omega", n_cells=16, grading=3.0, petsc_options=opts)
    solver = ColumnSolver(cfg)
    with pytest.raises(ColumnSolverError, match=r"step 1 \(from t = 0 s\), field '(u|k|omega)': SNES diverged"):
        solver.step()
    assert solver.newton_retries == 1  # the fallback line search was tried before giving up
    fresh = ColumnSolver(ColumnConfig(closure="k-omega", n_cells=16, grading=3.0))
    fresh.step()  # the max_it = 1 override stayed with the first solver
    assert fresh.newton_iterations > 1


def test_spalart_allmaras_newton_failure_names_its_sub_solve():
    opts = {"fesed_column_sa_snes_max_it": 1}
    cfg = ColumnConfig(closure="spalart-allmaras", n_cells=16, grading=3.0, petsc_options=opts)
    msg = r"step 1 \(from t = 0 s\), field '(u|nu_tilde)': SNES diverged"
    with pytest.raises(ColumnSolverError, match=msg):
        ColumnSolver(cfg).step()
    fresh = ColumnSolver(ColumnConfig(closure="spalart-allmaras", n_cells=16, grading=3.0))
    fresh.step()
    assert fresh.newton_iterations > 1 and np.isfinite(fresh.u_top())
