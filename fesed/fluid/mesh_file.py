"""Fluid mesh files named by a scene (``fluid.channel.mesh``): where they are found, and whether one can
make the channel's domain, checked when the scene is validated (before anything runs).

A relative path is looked up from the working folder, then from fesed's source tree (its ``meshes/``
folder holds the meshes of the built-in scenes). The file is read with meshio (any format it reads:
gmsh ``.msh``, ``.xdmf``, ``.vtu``, ...). The mesh is the whole fluid domain: its bounding box must be
[0, length] x [0, height] (x [0, depth] in 3D) of the channel's keys, so the derived values that use them
(heights above the bed, the periodic length) stay those of the mesh; x is periodic (the faces x = 0 and
x = length must match), facets on y = 0 are the no-slip bed, on y = height the free-slip top, every other
boundary facet a no-slip wall (fesed.fluid.mesh.tag_box_boundaries).
"""
from __future__ import annotations

from pathlib import Path

SOURCE_TREE = Path(__file__).resolve().parents[2]   # the repository: fesed/fluid/mesh_file.py -> ../..
CELLS_3D = ("tetra", "hexahedron")
CELLS_2D = ("triangle", "quad")


def resolve_mesh_path(text: str) -> Path:
    """The file a scene's mesh path names: absolute as given; relative, from the working folder if it is
    there, else from fesed's source tree (the working-folder path when neither has it)."""
    path = Path(text).expanduser()
    if path.is_absolute() or path.exists():
        return path
    in_tree = SOURCE_TREE / path
    return in_tree if in_tree.exists() else path


def mesh_file_problem(text: str, length: float, height: float, depth: float | None) -> str | None:
    """What stops mesh file ``text`` from being the channel's domain (None: nothing): missing, unreadable
    by meshio, without cells of the channel's dimension (3D: tetra, hexahedron; 2D, depth None:
    triangle, quad), or a bounding box other than [0, length] x [0, height] (x [0, depth]) [m]."""
    path = resolve_mesh_path(text)
    if not path.is_file():
        return (f"no such file {path} (a relative path is looked up from the working folder, then from "
                f"{SOURCE_TREE})")
    import meshio  # only for scenes that name a mesh file

    try:
        mesh = meshio.read(str(path))
    except Exception as e:  # noqa: BLE001 - meshio raises many types for a bad file; name it
        return f"{path} is not a mesh meshio can read ({type(e).__name__}: {e})"
    wanted = CELLS_2D if depth is None else CELLS_3D
    if not any(b.type in wanted and len(b.data) for b in mesh.cells):
        found = sorted({b.type for b in mesh.cells}) or ["no cells"]
        return (f"{path} has no {' or '.join(wanted)} cells for a {'2D' if depth is None else '3D'} channel "
                f"(fluid.channel.depth {'= 0' if depth is None else '> 0'}); it has {', '.join(found)}")
    extent = [length, height] + ([] if depth is None else [depth])
    pts = mesh.points[:, :len(extent)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    tol = 1e-9 * max(extent)
    if (abs(lo) > tol).any() or (abs(hi - extent) > tol).any():
        names = ["length", "height", "depth"][:len(extent)]
        return (f"{path} spans {' x '.join(f'[{a:.6g}, {b:.6g}]' for a, b in zip(lo, hi))} m; the channel's "
                f"{', '.join(names)} must be its bounding box from 0: set them to "
                f"{', '.join(f'{b:.6g}' for b in hi)} m")
    return None
