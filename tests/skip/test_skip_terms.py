"""What a scene does not need costs nothing: a fluid-only scene compiles no DEM kernel, zero friction skips
the tangential history (bit-equal to the tangential path with mu = 0), no lift skips the velocity gradient
at the particles, a structured box mesh takes the arithmetic location path. (A DEM-only scene never imports
DOLFINx: tests/fesed/test_fesed_no_dolfinx.py.) benchmarks/skip_savings.py measures what each skip saves."""
import subprocess
import sys

import numpy as np
import pytest

FLUID_ONLY = """
import sys, tempfile
from numba.core.registry import CPUDispatcher
from fesed.scene.tables import load_scene
from fesed.runs.fluid_only import run_fluid_scene
run_fluid_scene(load_scene("stokes-layer-1dv", ["run.progress=false"]), tempfile.mkdtemp(), progress=False)
mods = [m for n, m in list(sys.modules.items()) if n.startswith("fesed.dem.")]
kernels = {f"{m.__name__}.{k}": len(v.signatures) for m in mods for k, v in vars(m).items()
           if isinstance(v, CPUDispatcher)}
print(len(kernels), sorted(k for k, n in kernels.items() if n))
"""


def test_fluid_only_scene_compiles_no_dem_kernel():
    out = subprocess.run([sys.executable, "-c", FLUID_ONLY], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    n, compiled = out.stdout.strip().splitlines()[-1].split(" ", 1)
    # fesed.dem loads its kernel modules on first use (dem/__init__.py), and a fluid-only run uses none: not
    # one module of kernels is imported, so none is compiled (tests/fesed/test_fesed_startup.py: no Numba)
    assert int(n) == 0 and compiled == "[]"


def _bed(friction, force_tangential=False, steps=1500):
    from fesed.dem import DEM, ContactParams, PlaneWall, lattice_positions

    d = 2.7e-4
    x = lattice_positions((5, 8, 5), spacing=1.05 * d, origin=(0.5 * d, d, 0.5 * d), jitter=0.03 * d, seed=7)
    v = np.random.default_rng(1).normal(0.0, 0.02, x.shape)
    dem = DEM(x, 0.5 * d, 2650.0, (0, 0, 0), (5.25 * d, 12 * d, 5.25 * d), (True, False, True),
              contact=ContactParams(kn=20.0, restitution=0.3, friction=friction), dt=1.5e-6, skin=0.2 * d,
              walls=[PlaneWall((0, 0, 0), (0, 1, 0))], gravity=(0, -9.81, 0), v=v)
    if force_tangential:  # the tangential-history path of the kernels, with its arrays
        dem.tangential = True
        dem._shear = np.zeros((dem._nbr.shape[0], 3))
        dem._wall_shear = np.zeros((1, dem.n, 3))
    dem.run(steps)
    return dem


def test_zero_friction_skips_the_tangential_history_bit_equal():
    skip = _bed(0.0)
    assert skip.tangential is False and skip._shear.size == 0 and skip._wall_shear.size == 0
    full = _bed(0.0, force_tangential=True)
    assert full._shear.size > 0 and np.abs(full._shear).max() > 0  # the history was carried
    assert skip.rebuilds == full.rebuilds > 1
    for name in ("x", "v", "omega", "force", "torque"):
        assert np.array_equal(getattr(skip, name), getattr(full, name)), name
    # and the comparison can fail: friction changes the result
    assert not np.array_equal(_bed(0.4).x, skip.x)


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("lift", [False, True])
def test_no_lift_skips_the_velocity_gradient_at_the_particles(lift, monkeypatch):
    from fesed.coupling.build import settling_grain
    from fesed.coupling.interpolate import FieldEvaluator

    calls = {"values": 0, "gradients": 0}
    values, both = FieldEvaluator.values, FieldEvaluator.values_and_gradients

    def count_values(self, *a, **k):
        calls["values"] += 1
        return values(self, *a, **k)

    def count_both(self, *a, **k):
        calls["gradients"] += 1
        return both(self, *a, **k)

    monkeypatch.setattr(FieldEvaluator, "values", count_values)
    monkeypatch.setattr(FieldEvaluator, "values_and_gradients", count_both)
    sim = settling_grain(lift=lift)
    sim.run(steps=3)
    assert calls["values"] > 0
    assert calls["gradients"] == (3 if lift else 0)
    assert ("lift" in sim.forces) == lift


def test_structured_box_meshes_take_the_arithmetic_location_path():
    import warnings

    from fesed.coupling.build import settling_grain
    from fesed.fluid import ChannelConfig
    from fesed.fluid.mesh import build_channel
    from fesed.coupling.locate import StructuredLocator, TreeLocator, locator_for_domain, make_locator

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert isinstance(settling_grain().fluid.locator, StructuredLocator)          # the 1DV column
    for cell, depth in (("quadrilateral", None), ("triangle", None), ("hexahedron", 0.02)):
        cfg = ChannelConfig(length=0.04, height=0.02, depth=depth, nx=4, ny=6, nz=2, cell=cell, grading=4.0,
                            forcing=None, start="rest")
        domain = build_channel(cfg)
        assert isinstance(locator_for_domain(domain), StructuredLocator), cell     # graded channel meshes
    x = domain.mesh.geometry.x
    inner = (x[:, 1] > 1e-9) & (x[:, 1] < 0.02 - 1e-9) & (x[:, 0] > 1e-9) & (x[:, 0] < 0.04 - 1e-9)
    x[np.flatnonzero(inner)[0], 0] += 1e-3                                           # not a lattice any more
    assert isinstance(make_locator(domain.mesh), TreeLocator)
