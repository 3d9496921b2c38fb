"""A fluid domain read from meshes/ (fluid.channel.mesh): the triangle duct of meshes/triangle-duct.xdmf
against the closed-form laminar duct flow, and the errors for a missing, unreadable or mismatched file.

Fully developed flow along a duct of equilateral-triangle section (side A, height h = sqrt(3)/2 A),
no-slip on all sides, driven by f = -dpdx / rho: u = f d1 d2 d3 / (nu h), d_i the distances to the sides
(White, Viscous Fluid Flow, 3rd ed., eq. 3-48), flow rate Q = sqrt(3) A^4 f / (320 nu).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import fesed

REPO = Path(__file__).resolve().parents[2]
A, NU, F = 0.01, 1.0e-6, 3.6e-3          # side [m], viscosity [m^2/s], -dpdx / rho [m/s^2] of the scene
H = math.sqrt(3) / 2 * A


def duct_u(y, z):
    """White's eq. 3-48 for the scene's triangle: base on y = 0 from z = 0 to A [m/s]."""
    d1, d2, d3 = y, (math.sqrt(3) * z - y) / 2, (math.sqrt(3) * (A - z) - y) / 2
    return F * d1 * d2 * d3 / (NU * H)


def layer_means(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean u, section area) of each layer y_j < y < y_(j+1) of the triangle, by 10 x 10 Gauss points
    (exact: u is a cubic, the layer a trapezoid)."""
    g, w = np.polynomial.legendre.leggauss(10)
    means, areas = [], []
    for y0, y1 in zip(edges[:-1], edges[1:]):
        total = area = 0.0
        for gy, wy in zip(y0 + (g + 1) / 2 * (y1 - y0), w * (y1 - y0) / 2):
            z0, z1 = gy / math.sqrt(3), A - gy / math.sqrt(3)
            z = z0 + (g + 1) / 2 * (z1 - z0)
            total += wy * np.sum(w * (z1 - z0) / 2 * duct_u(gy, z))
            area += wy * (z1 - z0)
        means.append(total / area)
        areas.append(area)
    return np.array(means), np.array(areas)


def test_committed_mesh_is_the_script_output(tmp_path):
    """meshes/triangle-duct.{msh,xdmf} are what meshes/make_triangle_duct.py writes (and are conforming:
    the tetrahedra fill the prism A^2 sqrt(3)/4 x L without overlap)."""
    import importlib.util

    import meshio

    script = REPO / "meshes" / "make_triangle_duct.py"
    spec = importlib.util.spec_from_file_location("make_triangle_duct", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(tmp_path)
    for name in ("triangle-duct.msh", "triangle-duct.xdmf"):
        mine, committed = meshio.read(tmp_path / name), meshio.read(REPO / "meshes" / name)
        assert np.array_equal(mine.points, committed.points)
        assert np.array_equal(mine.cells_dict["tetra"], committed.cells_dict["tetra"])
    p, t = committed.points, committed.cells_dict["tetra"]
    edges = [p[t[:, k]] - p[t[:, 0]] for k in (1, 2, 3)]
    vol = np.einsum("ij,ij->i", np.cross(edges[0], edges[1]), edges[2])
    assert np.all(np.abs(vol) > 0)
    assert np.abs(vol).sum() / 6 == pytest.approx(math.sqrt(3) / 4 * A ** 2 * mod.L, rel=1e-12)


def test_triangle_duct_scene_matches_the_analytic_duct_flow(tmp_path):
    """The built-in scene triangle-duct (a fluid-only run on the meshio-read mesh) reaches White's
    solution. The run's layer-averaged profile (the mesh's 8 vertex layers) against the exact layer means
    of eq. 3-48, and the flow rate sum_j ux_j area_j against Q. The P2 velocity matches the cubic at its
    nodes (see the next test) and departs from it between them by the P2 interpolation error, O(h^3)
    with h = A / 8: measured 1.3e-3 u_max in the layer means and 2.4e-4 in Q; tolerances 3e-3 and 1e-3."""
    res = fesed.run("triangle-duct", out=tmp_path / "duct")
    assert res.status == "ok" and res.kind == "fluid"
    prof = res.profiles()
    edges = np.linspace(0.0, H, 9)                      # the mesh's rows of vertices
    assert prof.y == pytest.approx(0.5 * (edges[1:] + edges[:-1]), rel=1e-9)
    means, areas = layer_means(edges)
    u_max = F * H ** 2 / (27 * NU)                      # at the centroid: 10 mm/s
    assert np.abs(prof.ux[-1] - means).max() < 3e-3 * u_max
    q = float(np.sum(prof.ux[-1] * areas))
    assert q == pytest.approx(math.sqrt(3) * A ** 4 * F / (320 * NU), rel=1e-3)
    assert np.sum(means * areas) == pytest.approx(math.sqrt(3) * A ** 4 * F / (320 * NU), rel=1e-12)
    # steady: the last two outputs (100 s apart, 1.3 viscous times h^2 / nu) agree
    assert np.abs(prof.ux[-1] - prof.ux[-2]).max() < 1e-6 * u_max


def test_mesh_domain_reproduces_the_cubic_at_the_nodes():
    """The domain built from the scene's fluid.channel.mesh (fesed.fluid.mesh.build_channel) and stepped
    to the steady state: the P2 velocity at every dof equals eq. 3-48 to the linear solvers' tolerance
    (1e-6 u_max; measured 1.5e-8 with the scene's Krylov tolerances, 5e-13 with ksp_rtol = 1e-12), far
    below the 1.3e-3 u_max by which the layer means (integrals of the P2 field between the nodes) differ;
    no cross-flow; no-slip on the three sides (no free-slip top: the section ends in a corner at y = h)."""
    from fesed.fluid.channel import VANSChannel
    from fesed.scene.fluid_config import fluid_config

    scene = fesed.load_scene("triangle-duct", ["fluid.channel.dt=50.0"])
    cfg = fluid_config(scene.fluid)
    ch = VANSChannel(cfg)
    assert set(ch.domain.markers) == {"bed", "wall", "x_min", "x_max"}
    s = ch.solver
    for _ in range(25):
        s.step()
    n = s.V.dofmap.index_map.size_local
    X = s.V.tabulate_dof_coordinates()[:n]
    u = s.u.x.array[: 3 * n].reshape(-1, 3)
    u_max = F * H ** 2 / (27 * NU)
    assert np.abs(u[:, 0] - duct_u(X[:, 1], X[:, 2])).max() < 1e-6 * u_max
    assert np.abs(u[:, 1:]).max() < 1e-6 * u_max


@pytest.mark.parametrize("mesh, expected", [
    ("meshes/no-such-mesh.xdmf", "no such file"),
    ("BAD", "is not a mesh meshio can read"),
    ("SQUARE", "spans [0, 1] x [0, 1] x [0, 1] m; the channel's length, height, depth must be its bounding"),
    ("FLAT", "has no tetra or hexahedron cells for a 3D channel"),
])
def test_bad_mesh_file_is_a_scene_error(tmp_path, mesh, expected):
    import meshio

    if mesh == "BAD":
        mesh = str(tmp_path / "bad.xdmf")
        Path(mesh).write_text("<Xdmf><not a mesh")
    elif mesh == "SQUARE":
        mesh = str(tmp_path / "cube.vtu")
        pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
        meshio.write(mesh, meshio.Mesh(pts, [("tetra", np.array([[0, 1, 2, 3]]))]))
    elif mesh == "FLAT":
        mesh = str(tmp_path / "flat.vtu")
        pts = np.array([[0, 0, 0], [0.005, 0, 0], [0, H, 0]], float)
        meshio.write(mesh, meshio.Mesh(pts, [("triangle", np.array([[0, 1, 2]]))]))
    out = tmp_path / "out"
    with pytest.raises(fesed.SceneError) as err:
        fesed.run("triangle-duct", out=out, overrides=[f"fluid.channel.mesh = {mesh!r}"])
    assert "fluid.channel.mesh" in str(err.value) and expected in str(err.value)
    assert not out.exists()


def test_mesh_file_in_a_coupled_scene_is_refused(tmp_path):
    """A coupled scene with fluid.channel.mesh: a clear SceneError (the coupling is not tested on mesh
    files), before anything is written."""
    text = (REPO / "fesed" / "scene" / "builtin" / "triangle-duct.toml").read_text()
    text += ("\n[domain]\nlo = [0.0, 0.0, 0.0]\nhi = [0.005, 0.008660254037844386, 0.01]\n"
             "periodic = [true, false, false]\n[contact]\nkn = 20.0\nrestitution = 0.5\nfriction = 0.4\n"
             "[dem]\ndt = 1e-6\n[[particles.list]]\nposition = [0.002, 0.004, 0.005]\ndiameter = 2.7e-4\n"
             "density = 2650.0\n")
    path = tmp_path / "coupled-duct.toml"
    path.write_text(text.replace('mesh = "meshes/triangle-duct.xdmf"',
                                 f'mesh = "{REPO / "meshes" / "triangle-duct.xdmf"}"'))
    with pytest.raises(fesed.SceneError, match="a mesh file is a fluid-only domain for now"):
        fesed.run(path, out=tmp_path / "out")
    assert not (tmp_path / "out").exists()
