"""Free-stream control of the wave-driven VANS channel (fesed.fluid.control).

Started from rest, eq. 13 alone keeps a mean current forever: u_inf(0) = -u2 but u(0) = 0, so the whole
free stream is offset by +u2 (the start issue of the wave; the default start avoids it with the periodic
laminar state). The control must pull the plane-averaged top velocity onto eq. 12 within a few steps and
then hold it there to solver tolerance, and restart bit for bit.
"""
import numpy as np
import pytest

from fesed.fluid import ChannelConfig, FluidConfig, OscillatoryForcing, SchemeConfig
from fesed.fluid.channel import VANSChannel

T = 5.0
LAMINAR = OscillatoryForcing(u1=0.106, u2=0.022, period=T)


def channel(control: str, start: str = "rest") -> VANSChannel:
    cfg = ChannelConfig(length=0.01, height=0.02, depth=None, nx=2, ny=12, grading=8.0, cell="quadrilateral",
                        forcing=LAMINAR, start=start, forcing_control=control,
                        fluid=FluidConfig(dt=T / 100, scheme=SchemeConfig(convection="none")))
    return VANSChannel(cfg)


def run(ch: VANSChannel, t_end: float) -> np.ndarray:
    """Plane-averaged u_x at the top minus eq. 12 [m/s] after every step to t_end."""
    from fesed.fluid.control import FreeStreamControl

    probe = ch.body_force if isinstance(ch.body_force, FreeStreamControl) else FreeStreamControl(LAMINAR)
    if probe is not ch.body_force:  # the open-loop channel: the same plane average, compiled once
        probe.bind(ch.solver)
    dev = []
    while ch.solver.t < t_end - 1e-9:
        ch.solver.step()
        dev.append(probe.deviation("u", ch.solver.t))
    return np.array(dev)


def test_open_loop_from_rest_keeps_the_start_offset():
    # the failure the control removes: the top runs u2 = 0.022 m/s onshore of eq. 12 for good
    dev = run(channel("none"), 1.0 * T)
    assert np.all(np.abs(dev[-20:] - LAMINAR.u2) < 0.1 * LAMINAR.u2)


def test_control_pulls_the_top_onto_eq12_and_holds_it():
    dev = run(channel("free-stream"), 1.0 * T)
    assert abs(dev[0]) < 0.05 * LAMINAR.u2         # one step removes 95 % of the 22 mm/s offset
    assert np.max(np.abs(dev[5:])) < 1e-4 * LAMINAR.u1  # then the top stays on eq. 12


def test_control_leaves_the_periodic_start_alone():
    # from the periodic laminar state nothing drifts: the correction is only the gap between eq. 13 and the
    # BDF2 derivative of eq. 12 that the discrete top follows (O(dt^2), 3e-3 of eq. 13's amplitude here)
    ch = channel("free-stream", start="stokes")
    dt, u = T / 100, LAMINAR.u_inf
    gap = max(abs((1.5 * u(t) - 2 * u(t - dt) + 0.5 * u(t - 2 * dt)) / dt - LAMINAR.f_x(t))
              for t in np.arange(dt, 0.5 * T + dt / 2, dt))
    corrections = []
    while ch.solver.t < 0.5 * T - 1e-9:
        ch.solver.step()
        corrections.append(ch.body_force.correction)
    assert np.max(np.abs(corrections[2:])) <= 1.2 * gap


def test_control_restarts_bit_for_bit():
    whole = channel("free-stream")
    run(whole, 0.4 * T)
    first = channel("free-stream")
    run(first, 0.2 * T)
    state = first.solver.get_state()
    assert state["body_force"]["deviations"] is not None
    second = channel("free-stream")
    second.solver.set_state(state)
    run(second, 0.4 * T)
    assert np.array_equal(whole.solver.u.x.array, second.solver.u.x.array)
    assert whole.body_force.correction == second.body_force.correction


def test_control_needs_the_wave():
    from fesed.fluid.config import SteadyForcing

    with pytest.raises(ValueError, match="ChannelConfig.forcing_control"):
        ChannelConfig(forcing=SteadyForcing(1.0), start="rest", forcing_control="free-stream")
