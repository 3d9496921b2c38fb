"""The force network file (fesed.sheetflow.force_network) read back with meshio on a DEM-settled bed."""
from __future__ import annotations

import meshio
import numpy as np

from fesed.sheetflow.force_network import write_force_network


def test_force_network_round_trip(tmp_path, settled_bed):
    b = settled_bed
    c = b["contacts"]
    path = write_force_network(tmp_path / "network.vtu", b["x"], c.i, c.j, c.normal_force, lo=b["lo"],
                               hi=b["hi"], periodic=b["periodic"], mass=b["mass"])
    mesh = meshio.read(path)
    assert [blk.type for blk in mesh.cells] == ["line"]
    lines = mesh.cells[0].data
    assert len(lines) == len(c.i) > 100
    force = mesh.cell_data["force"][0]
    np.testing.assert_allclose(force, np.linalg.norm(c.normal_force, axis=1), rtol=1e-15)
    mg = 0.5 * (b["mass"][c.i] + b["mass"][c.j]) * 9.81
    np.testing.assert_allclose(mesh.cell_data["force_ratio"][0], force / mg, rtol=1e-14)
    np.testing.assert_array_equal(mesh.cell_data["i"][0], c.i)
    np.testing.assert_allclose(mesh.cell_data["normal_force"][0], c.normal_force, rtol=1e-15)
    # every segment is a contact: from centre i to (the nearest image of) centre j, r_i + r_j - overlap long
    p0, p1 = mesh.points[lines[:, 0]], mesh.points[lines[:, 1]]
    np.testing.assert_allclose(p0, b["x"][c.i], rtol=0, atol=0)
    length = np.linalg.norm(p1 - p0, axis=1)
    rsum = b["radius"][c.i] + b["radius"][c.j]
    assert np.all(length <= rsum + 1e-12)
    np.testing.assert_allclose(length, rsum - c.overlap, rtol=0, atol=1e-15)
    # pairs across a periodic face were redrawn to j's image (the stored centres are far apart)
    raw = np.linalg.norm(b["x"][c.j] - b["x"][c.i], axis=1)
    assert np.sum(raw > 2 * rsum) > 5
    assert not (tmp_path / "network.vtu.tmp").exists()


def test_force_network_without_box_or_mass(tmp_path):
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    fn = np.array([2.0, 3.0])
    path = write_force_network(tmp_path / "n.vtu", x, [0, 1], [1, 2], fn)
    mesh = meshio.read(path)
    np.testing.assert_allclose(mesh.cell_data["force"][0], fn)
    assert "force_ratio" not in mesh.cell_data
    empty = write_force_network(tmp_path / "e.vtu", x, [], [], np.zeros((0, 3)))
    assert 'NumberOfCells="0"' in empty.read_text()  # meshio's reader cannot read empty meshes back
