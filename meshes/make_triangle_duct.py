#!/usr/bin/env python3
"""Write meshes/triangle-duct.msh (gmsh format 2.2) and its XDMF conversion meshes/triangle-duct.xdmf.

A straight duct along x whose cross-section (the y-z plane) is an equilateral triangle of side A: the
base on the bed y = 0 from z = 0 to z = A, the apex at y = sqrt(3)/2 A, z = A/2; length L along x
(periodic in the scenes that read it). Fully developed laminar flow in it has the closed form of
White, Viscous Fluid Flow (3rd ed., eq. 3-48): u = f d1 d2 d3 / (nu h), with d_i the distances to the
three sides and h the triangle's height (tests/meshes/test_mesh_scene.py checks fesed against it).

The cross-section is cut into N^2 equal triangles (N per side), extruded into NL layers; each prism is
split into three tetrahedra by the sorted-vertex rule (every quadrilateral face is cut along the diagonal
from its lowest-numbered vertex), so neighbouring prisms share their cut faces and the mesh is conforming.
gmsh is not needed: the points and cells are computed here and written with meshio (the .msh as gmsh
would write it, then converted to XDMF as ``meshio convert`` does; the scenes read the .xdmf).

    .venv/bin/python meshes/make_triangle_duct.py        # rewrites both files
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

A = 0.01          # side of the triangle [m]
L = 0.005         # duct length along x [m]
N = 8             # cross-section subdivisions per side
NL = 2            # cell layers along x


def cross_section(n: int, side: float) -> tuple[np.ndarray, np.ndarray]:
    """(points (m, 2) as (y, z), triangles (n^2, 3)) of the equilateral triangle cut n times per side."""
    h = math.sqrt(3) / 2 * side
    index, pts = {}, []
    for j in range(n + 1):            # row j at height y = j h / n, n - j + 1 points across
        for i in range(n - j + 1):
            index[i, j] = len(pts)
            pts.append((j * h / n, (i + 0.5 * j) * side / n))
    tris = []
    for j in range(n):
        for i in range(n - j):
            tris.append((index[i, j], index[i + 1, j], index[i, j + 1]))
            if i < n - j - 1:
                tris.append((index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]))
    return np.array(pts), np.array(tris)


def extrude(pts2: np.ndarray, tris: np.ndarray, length: float, layers: int) -> tuple[np.ndarray, np.ndarray]:
    """(points (m, 3), tetrahedra) of the cross-section swept along x into ``layers`` prism layers."""
    m = len(pts2)
    xs = np.linspace(0.0, length, layers + 1)
    points = np.array([(x, y, z) for x in xs for y, z in pts2])
    tets = []
    for k in range(layers):
        for tri in tris:
            a, b, c = sorted(tri)               # the sorted-vertex rule: a < b < c in every layer
            a0, b0, c0 = a + k * m, b + k * m, c + k * m
            a1, b1, c1 = a0 + m, b0 + m, c0 + m
            tets += [(a0, b0, c0, c1), (a0, b0, b1, c1), (a0, a1, b1, c1)]
    return points, np.array(tets)


def main(here: Path = Path(__file__).resolve().parent) -> None:
    """Write both files into ``here`` (default: this folder)."""
    import meshio

    points, tets = extrude(*cross_section(N, A), L, NL)
    mesh = meshio.Mesh(points, [("tetra", tets)])
    msh = here / "triangle-duct.msh"
    meshio.write(msh, mesh, file_format="gmsh22", binary=False)
    # the conversion: read the .msh back, keep the tetrahedra, write XDMF with the data inline (one file)
    read = meshio.read(msh)
    tetra = [b for b in read.cells if b.type == "tetra"]
    meshio.xdmf.write(here / "triangle-duct.xdmf", meshio.Mesh(read.points, tetra), data_format="XML")
    print(f"{msh.name} and triangle-duct.xdmf: {len(points)} points, {len(tets)} tetrahedra")


if __name__ == "__main__":
    main()
