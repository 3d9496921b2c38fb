"""Free-stream control of the wave-driven column (``forcing_control = "free-stream"``).

Eq. 13 alone drives a column whose bed friction is larger under the onshore crest than under the offshore
trough: a period-mean offshore current grows until the mean friction vanishes. The O'Donoghue & Wright
U-tube instead fixes the free stream with its piston. The control corrects the uniform pressure gradient
every step so that the top velocity is eq. 12 to solver tolerance; where no current grows (a smooth wall
whose boundary layer stays below the top) it must do nothing at all.
"""
import math

import numpy as np
import pytest

from fesed.column import ColumnConfig, ColumnSolver
from fesed.column.reference import free_stream

U1, U2, T = 1.06, 0.22, 5.0
D = 4.6e-4          # grain diameter of case 2 [m]
Y_BED = 0.007       # top of a packed bed inside the column [m]


def packed_bed_column(control: str, dt: float = 4e-3) -> ColumnSolver:
    """The Table 1 column with a fixed packed bed (eps_s = 0.6 below Y_BED, Kozeny-Carman drag on
    resting grains, beta = 150 mu eps_s^2 / (eps_f d^2)) and the capped bed-integral mixing length of
    the sheet-flow scenes."""
    cfg = ColumnConfig(closure="mixing-length", mixing_length="bed-integral", lm_max=2.7e-3, n_cells=180,
                       grading=0.0, dt=dt, forcing_control=control)
    s = ColumnSolver(cfg, implicit_drag=True)
    y = s.Q.tabulate_dof_coordinates()[:, 0]
    eps_s = np.where(y < Y_BED, 0.6, 0.0)
    s.eps_f.x.array[:] = 1.0 - eps_s
    s.beta.x.array[:] = 150.0 * 1e-3 * eps_s**2 / ((1.0 - eps_s) * D**2)
    s.beta_U_s.x.array[:] = 0.0
    return s


def run_periods(s: ColumnSolver, periods: int):
    """Top-velocity deviation from eq. 12 [m/s] and the control's correction [m/s^2] after every step."""
    dev, corr = [], []

    def record(s):
        dev.append(s.u_top() - float(free_stream(s.t, U1, U2, T)))
        corr.append(s.forcing_correction)
    s.advance(periods * T, record)
    return np.array(dev), np.array(corr)


@pytest.fixture(scope="module")
def packed_runs():
    return {c: run_periods(packed_bed_column(c), 2) for c in ("none", "free-stream")}


def test_open_loop_column_grows_an_offshore_current(packed_runs):
    # the failure the control removes: eq. 13 alone, the second period's mean top velocity lies offshore
    # of eq. 12 (by 1.8 mm/s at dt = 2 ms; the sheet-flow runs reached 30 mm/s in their third period)
    dev, _ = packed_runs["none"]
    n = dev.size // 2
    assert dev[n:].mean() < -1e-3


def test_control_keeps_the_top_on_eq12_and_pushes_onshore(packed_runs):
    dev, corr = packed_runs["free-stream"]
    tol = 1e-7 * (U1 + U2)                  # the control's tolerance
    assert np.max(np.abs(dev)) <= 1.01 * tol
    # the correction is the mean pressure gradient of a U-tube: negative dp/dx (onshore) on average,
    # balancing the mean offshore friction of the bed
    n = corr.size // 2
    assert corr[n:].mean() < 0.0
    # and small against eq. 13's amplitude u1 omega (1.33 m/s^2)
    assert np.max(np.abs(corr)) < 0.02 * U1 * 2 * math.pi / T


def test_control_does_nothing_where_no_current_grows():
    # smooth wall, van Driest mixing length: the boundary layer stays below the top, which follows eq. 12
    # by itself (5e-8 m/s); the control must not re-solve and must give the same numbers bit for bit
    runs = {}
    for control in ("none", "free-stream"):
        cfg = ColumnConfig(closure="mixing-length", lm_max=2.7e-3, n_cells=100, grading=2.0, dt=1e-2,
                           forcing_control=control)
        s = ColumnSolver(cfg)
        s.advance(T)
        runs[control] = s
    assert runs["free-stream"].control_solves == 0
    assert runs["free-stream"].forcing_correction == 0.0
    assert np.array_equal(runs["none"].u.x.array, runs["free-stream"].u.x.array)


def test_control_restarts_bit_for_bit():
    whole = packed_bed_column("free-stream", dt=1e-2)
    whole.advance(7.0)
    first = packed_bed_column("free-stream", dt=1e-2)
    first.advance(6.0)
    state = first.get_state()
    assert state["forcing_correction"] != 0.0
    second = packed_bed_column("free-stream", dt=1e-2)
    second.set_state(state)
    second.advance(7.0)
    assert np.array_equal(whole.u.x.array, second.u.x.array)
    assert whole.forcing_correction == second.forcing_correction
    assert whole.control_solves == second.control_solves
