"""The contact force network as VTK lines for ParaView (figure 10 of the paper).

One line cell per contact, from the centre of particle i to the centre of particle j; a pair that touches
across a periodic face is drawn from i to the periodic image of j nearest to i (the minimum image), so
every line is a short contact segment whose j end may stick out of the box by up to one diameter. Cell
data: ``force`` |F_n| [N]; ``force_ratio`` |F_n| / (m g) [-] (pair mean mass, see
``fesed.sheetflow.micromechanics.normal_force_ratio``) when masses are given; ``normal_force`` (the vector on i
by j [N]) when vectors are given; ``i``, ``j`` the particle ids (the table
:data:`fesed.output.fields.FORCE_NETWORK_FIELDS`, recorded in the folder's ``fields.json``). In ParaView:
Tube filter, colour and radius by ``force``.
"""

from __future__ import annotations

import os
from pathlib import Path

import meshio
import numpy as np

from fesed.output.fields import FORCE_NETWORK_FIELDS, describe
from fesed.sheetflow.micromechanics import normal_force_ratio, rows_of


def write_force_network(path, x, i, j, fn, *, lo=None, hi=None, periodic=None, mass=None, g: float = 9.81,
                        ids=None) -> Path:
    """Write the force network of the contacts (i, j) to ``path`` (.vtu) and return the path.

    x: particle centres [m] (N, 3), rows indexed by i, j (or through ``ids``, the id of each row); fn: normal
    force [N] (M, 3) vectors (``Contacts.normal_force``) or (M,) magnitudes; lo, hi [m] (3,) and periodic
    (three bools): the box, to draw pairs across a periodic face to j's nearest image (omit for a box
    without periodic axes); mass [kg] scalar or (N,) and g [m/s^2]: add ``force_ratio``. The file is
    written to a temporary name and renamed, so a reader never sees a half-written network.
    """
    path = Path(path)
    x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    i, j = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
    fn = np.asarray(fn, dtype=np.float64)
    xi, xj = x[rows_of(i, ids)], x[rows_of(j, ids)]
    if periodic is not None and np.any(periodic):
        if lo is None or hi is None:
            raise ValueError("periodic axes need the box lo and hi")
        per = np.asarray(periodic, dtype=bool)
        length = np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)
        d = xj - xi
        d[:, per] -= length[per] * np.round(d[:, per] / length[per])
        xj = xi + d
    m = len(i)
    points = np.concatenate([xi, xj]) if m else np.zeros((0, 3))
    lines = np.stack([np.arange(m), m + np.arange(m)], axis=1).astype(np.int64)
    cell_data = {
        "force": [np.linalg.norm(fn, axis=1) if fn.ndim == 2 else np.abs(fn)],
        "i": [i],
        "j": [j],
    }
    if fn.ndim == 2:
        cell_data["normal_force"] = [fn]
    if mass is not None:
        cell_data["force_ratio"] = [normal_force_ratio(fn, i, j, mass, g, ids=ids)]
    tmp = path.with_name(path.name + ".tmp")
    meshio.write(tmp, meshio.Mesh(points, [("line", lines)], cell_data=cell_data), file_format="vtu")
    os.replace(tmp, path)
    describe(path.parent, path.name, FORCE_NETWORK_FIELDS, cell_data)
    return path
