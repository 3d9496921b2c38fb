"""A DEM-only scene never imports the fluid stack (DOLFINx, UFL, PETSc)."""
import subprocess
import sys

CODE = """
import sys
from fesed.scene.tables import load_scene
from fesed.runs.dem_only import run_dem_scene
import tempfile
scene = load_scene("two-sphere-collision", ["run.t_end=2e-5", "output.particles=false"])
run_dem_scene(scene, tempfile.mkdtemp(), progress=False)
print(sorted(m for m in ("dolfinx", "ufl", "petsc4py", "dolfinx_mpc") if m in sys.modules))
"""


def test_dem_scene_runs_without_importing_the_fluid_stack():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "[]"
