"""Bad input is refused with a ValueError naming the field (before any form is compiled), and a failing
sub-solve raises FluidSolveError naming the sub-solve, the step and the time."""

import numpy as np
import pytest

from fesed.fluid import ChannelConfig, FluidConfig, OscillatoryForcing, SchemeConfig, SGSConfig, SteadyForcing
from fesed.fluid.linear import FluidSolveError
from fesed.fluid.mesh import MARKERS, build_channel
from fesed.fluid.solver import VANSSolver


@pytest.mark.parametrize("make,words", [
    (lambda: FluidConfig(nu=-1e-6), ["FluidConfig.nu = -1e-06", "(0, inf)", "m^2/s"]),
    (lambda: FluidConfig(dt=0.0), ["FluidConfig.dt = 0.0", "(0, inf)", "units: s"]),
    (lambda: FluidConfig(degree=1), ["FluidConfig.degree = 1", "Taylor-Hood"]),
    (lambda: ChannelConfig(height=-0.075), ["ChannelConfig.height = -0.075", "(0, inf)", "units: m"]),
    (lambda: ChannelConfig(ny=0), ["ChannelConfig.ny = 0", "[1, inf)"]),
    (lambda: ChannelConfig(grading=1e4), ["ChannelConfig.grading = 10000.0", "[1e-3, 1e3]"]),
    (lambda: ChannelConfig(depth=None, cell="hexahedron"), ["ChannelConfig.cell = 'hexahedron'", "triangle"]),
    (lambda: ChannelConfig(forcing=SteadyForcing(1.0)), ["ChannelConfig.start = 'stokes'", "'rest'"]),
    (lambda: OscillatoryForcing(period=-5.0), ["OscillatoryForcing.period = -5.0", "(0, inf)"]),
    (lambda: SchemeConfig(scheme="piso"), ["SchemeConfig.scheme = 'piso'", "'ipcs'", "'coupled'"]),
    (lambda: SchemeConfig(petsc_options={"momentun": {}}), ["petsc_options = 'momentun'", "momentum"]),
    (lambda: SGSConfig(model="wale"), ["SGSConfig.model = 'wale'", "'keqn'"]),
    (lambda: SGSConfig(Ck=-0.094), ["SGSConfig.Ck = -0.094", "(0, inf)"]),
])
def test_config_validation(make, words):
    with pytest.raises(ValueError) as info:
        make()
    for w in words:
        assert w in str(info.value), f"{w!r} not in {info.value}"


def _no_compile(monkeypatch):
    """Make any form compilation fail loudly: the checks must come first."""
    import fesed.fluid.linear

    def refuse(*a, **k):
        raise AssertionError("a form was compiled before the input was checked")

    monkeypatch.setattr(fesed.fluid.linear.fem, "form", refuse)


def _channel_2d(**kw):
    return ChannelConfig(length=1.0, height=1.0, depth=None, nx=4, ny=4, cell="triangle", forcing=None,
                         start="rest", **kw)


def test_non_periodic_mesh_declared_periodic(monkeypatch):
    """Nodes of the x = L face moved up and down: the faces no longer match under the shift."""
    domain = build_channel(_channel_2d())
    x = domain.mesh.geometry.x
    on_right = np.isclose(x[:, 0], 1.0) & (x[:, 1] > 1e-9) & (x[:, 1] < 1 - 1e-9)
    x[on_right, 1] += 0.05
    _no_compile(monkeypatch)
    with pytest.raises(ValueError, match=r"not periodic in x: \d+ of 4 facets on 'x_max' have no partner"):
        VANSSolver(domain, FluidConfig())


def test_periodic_length_mismatch(monkeypatch):
    """A domain whose declared period is not its length."""
    from dataclasses import replace

    domain = build_channel(_channel_2d())
    domain.periodic = (replace(domain.periodic[0], shift=0.9),)
    _no_compile(monkeypatch)
    with pytest.raises(ValueError, match="not periodic in x"):
        VANSSolver(domain, FluidConfig())


@pytest.mark.parametrize("change,message", [
    (lambda d: d.markers.update(top=42), r"boundary 'top' \(marker 42\) has no facets"),
    (lambda d: d.markers.pop("bed"), r"boundary 'bed' is missing"),
    (lambda d: d.markers.pop("x_min"), r"periodic boundary 'x_min' is missing"),
    (lambda d: d.markers.update(x_min=9, spare=3), r"boundary 'x_min' \(marker 9\) has no facets"),
])
def test_inconsistent_boundary_markers(monkeypatch, change, message):
    domain = build_channel(_channel_2d())
    change(domain)
    _no_compile(monkeypatch)
    with pytest.raises(ValueError, match=message):
        VANSSolver(domain, FluidConfig())


def test_facets_marked_on_the_wrong_plane(monkeypatch):
    """Bed facets relabelled as the periodic face x_max."""
    from fesed import dolfinx_compat as compat

    domain = build_channel(_channel_2d())
    tags = domain.facet_tags
    values = tags.values.copy()
    values[values == MARKERS["bed"]] = MARKERS["x_max"]
    values[np.flatnonzero(values == MARKERS["top"])[:1]] = MARKERS["bed"]
    domain.facet_tags = compat.facet_tags(domain.mesh, tags.indices.copy(), values)
    _no_compile(monkeypatch)
    with pytest.raises(ValueError, match=r"periodic boundary 'x_max' is not the plane x = 1"):
        VANSSolver(domain, FluidConfig())


def test_unnamed_marker_value(monkeypatch):
    from fesed import dolfinx_compat as compat

    domain = build_channel(_channel_2d())
    values = domain.facet_tags.values.copy()
    values[np.flatnonzero(values == MARKERS["top"])[:1]] = 9
    domain.facet_tags = compat.facet_tags(domain.mesh, domain.facet_tags.indices.copy(), values)
    _no_compile(monkeypatch)
    with pytest.raises(ValueError, match=r"facet tags hold marker values \[9\] that name no boundary"):
        VANSSolver(domain, FluidConfig())


def _poiseuille_solver(**scheme):
    cfg = _channel_2d(fluid=FluidConfig(nu=0.5, dt=0.1, scheme=SchemeConfig(**scheme)))
    solver = VANSSolver(build_channel(cfg), cfg.fluid, body_force=lambda t: 1.0)
    solver.initialize(None)
    return solver


def test_ksp_divergence_raises_fluid_solve_error():
    solver = _poiseuille_solver(petsc_options={"momentum": {"ksp_max_it": 1, "ksp_rtol": 1e-14,
                                                            "pc_type": "none"}})
    with pytest.raises(FluidSolveError, match=r"sub-solve 'momentum' failed at step 1 \(t = 0.1 s\): KSP "
                                              r"diverged \(DIVERGED_MAX_IT"):
        solver.step()


def test_nan_raises_fluid_solve_error():
    solver = _poiseuille_solver()
    for _ in range(2):
        solver.step()
    solver._body_force = lambda t: float("nan")
    with pytest.raises(FluidSolveError) as info:
        solver.step()
    assert info.value.subsolve == "momentum" and info.value.step == 3
    assert "t = 0.3 s" in str(info.value)
