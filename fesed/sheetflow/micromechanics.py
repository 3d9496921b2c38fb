r"""Per-particle granular micromechanics and their vertical profiles (section 4.2 and Appendix A).

Contact data come from ``fesed.dem.DEM.contacts()`` (a ``Contacts``: pair ids i, j (M,), the normal force
on i by j [N] (M, 3), the overlap [m] (M,); every touching pair once, periodic pairs included, wall
contacts not). The pair ids are particle ids; with the engine's default ids they are the row indices of
``DEM.x``, otherwise pass ``ids=DEM.ids`` to map them to rows.

- ``coordination_number``: contacts with positive overlap per particle (Appendix A.2).
- ``normal_force_ratio``: |F_n| / (m g) per contact (figure 9).
- ``resultant_contact_force``: the vector sum of a particle's normal contact forces [N].
- ``total_normal_force``: the sum of the magnitudes of a particle's normal contact forces [N] (figure 9's
  per-particle "total contact force": the only reading of section 4.2 whose scale is the paper's ~10 m g;
  the vector resultant of a grain at rest balances its submerged weight, about 0.6 m g).
- ``gaussian_profile``: horizontally averaged vertical profiles by the Gaussian kernel of eq. (A.1)-(A.2).
- ``probability_density``, ``cn_vs_voronoi``: the PDFs of figures 6-7, 9 and the relation of figure 8.

The kernel of eq. (A.2) is h(x - x_i) = exp(-|x - x_i|^2 / b^2) / (b^2 pi)^(3/2) [1/m^3]; its integral over
space is 1 (a Gaussian of variance b^2/2 per axis). The paper uses b = 4 d and a 1 x 30 x 1 grid of cells
of height d: one cell spans the whole horizontal area A, so its value is the horizontal mean of (A.1),
(1/A) int_A sum_i Z_i h dx dz = sum_i Z_i g(y - y_i) / A, with g(s) = exp(-s^2/b^2) / (b sqrt(pi)) [1/m] the
kernel integrated over the horizontal (exact on a periodic horizontal domain).
"""

from __future__ import annotations

import math

import numpy as np


def coordination_number(n: int, i, j, overlap, *, wall_contacts=None, ids=None) -> np.ndarray:
    """Coordination number CN (N,) int: pair contacts with overlap > 0 of each of the n particles.

    i, j: pair ids (M,); overlap: r_i + r_j - |x_i - x_j| [m] (M,); each pair counts once for i and once
    for j. wall_contacts: particle ids touching a wall, one entry per wall contact (counted only if given;
    ``Contacts`` has none). ids: the id of each row (``DEM.ids``) when ids are not the row indices.
    """
    touch = np.asarray(overlap, dtype=np.float64) > 0.0
    rows = [np.asarray(i)[touch], np.asarray(j)[touch]]
    if wall_contacts is not None:
        rows.append(np.asarray(wall_contacts))
    rows = rows_of(np.concatenate(rows), ids)
    if len(rows) and (rows.min() < 0 or rows.max() >= n):
        raise ValueError(f"contacts refer to rows outside 0..{n - 1}")
    return np.bincount(rows, minlength=n).astype(np.int64)


def normal_force_ratio(fn, i, j, mass, g: float = 9.81, *, ids=None) -> np.ndarray:
    """F_n / (m g) [-] per contact (M,) (figure 9).

    fn: normal force [N], (M, 3) vectors (``Contacts.normal_force``; their length is used) or (M,)
    magnitudes; i, j: pair ids (M,); mass [kg]: scalar or per row (N,) (``DEM.mass``); g [m/s^2]. For
    unequal grains m is the pair's mean mass (m_i + m_j) / 2. The sign of the force (a dashpot can pull
    briefly) is not kept: the ratio is of |F_n|.
    """
    fn = np.asarray(fn, dtype=np.float64)
    mag = np.linalg.norm(fn, axis=1) if fn.ndim == 2 else np.abs(fn)
    mass = np.asarray(mass, dtype=np.float64)
    if mass.ndim == 0:
        m = np.full(mag.shape, float(mass))
    else:
        m = 0.5 * (mass[rows_of(np.asarray(i), ids)] + mass[rows_of(np.asarray(j), ids)])
    return mag / (m * g)


def resultant_contact_force(n: int, i, j, fn, *, ids=None) -> np.ndarray:
    """Resultant of each particle's contact forces [N] (N, 3): sum of F_ij over its contacts.

    fn: force on i by j [N] (M, 3) (``Contacts.normal_force``); j receives -F_ij (Newton's third law).
    ``Contacts`` carries the normal forces only, so with friction this is the normal part of the paper's
    "total contact force"; wall contacts are not included.
    """
    fn = np.asarray(fn, dtype=np.float64).reshape(-1, 3)
    ri, rj = rows_of(np.asarray(i), ids), rows_of(np.asarray(j), ids)
    out = np.empty((n, 3))
    for a in range(3):
        out[:, a] = (np.bincount(ri, weights=fn[:, a], minlength=n)
                     - np.bincount(rj, weights=fn[:, a], minlength=n))[:n]
    return out


def total_normal_force(n: int, i, j, fn, *, ids=None) -> np.ndarray:
    """Sum of |F_n| over each particle's contacts [N] (N,): sum_j |F_ij|, both grains of a pair counted.

    fn: normal force [N], (M, 3) vectors or (M,) magnitudes; i, j: pair ids (M,). In a bed at rest it grows
    with depth like the weight the grain carries (about twice the submerged weight of the grains above it,
    over the area of one grain): the density per decade of total / (m g) peaks at 8.9 on the 15 d bed of
    sheetflow-case2-small and 17.8 on case 1's 20 d bed (benchmarks/results), the paper's figure 9 near 10.
    """
    fn = np.asarray(fn, dtype=np.float64)
    mag = np.linalg.norm(fn.reshape(-1, 3), axis=1) if fn.ndim == 2 else np.abs(fn)
    ri, rj = rows_of(np.asarray(i), ids), rows_of(np.asarray(j), ids)
    return (np.bincount(ri, weights=mag, minlength=n) + np.bincount(rj, weights=mag, minlength=n))[:n]


def log_probability_density(values, edges):
    """Probability density per decade of positive values on log-spaced ``edges``: (geometric bin centres,
    pdf [1/decade]); sum pdf * dlog10 = 1 over the bins. Values <= 0 or non-finite are left out (a grain
    without contacts has no force to put on a log axis)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v) & (v > 0.0)]
    le = np.log10(np.asarray(edges, dtype=np.float64))
    centres, pdf = probability_density(np.log10(v), bins=le)
    return 10.0 ** centres, pdf


def gaussian_kernel(r, b: float) -> np.ndarray:
    """The averaging kernel of eq. (A.2), exp(-r^2/b^2) / (b^2 pi)^(3/2) [1/m^3], at distance r [m].

    b: bandwidth [m] (the paper: b = 4 d). Its integral over all space is 1."""
    r = np.asarray(r, dtype=np.float64)
    return np.exp(-(r / b) ** 2) / (b * b * math.pi) ** 1.5


def gaussian_profile(y_p, values, y_grid, b: float, *, area: float | None = None, mirror=None,
                     chunk: int = 4_000_000) -> np.ndarray:
    """Horizontally averaged vertical profile of a per-particle quantity Z by eq. (A.1)-(A.2).

    y_p: particle heights [m] (N,); values: Z_i (N,) or a scalar; y_grid: heights [m] where the profile is
    evaluated (the cell centres of the 1 x N_y x 1 grid, e.g. y0 + (k + 1/2) d); b: bandwidth [m] (4 d).

    area None (intensive quantities: phi_v, CN, F_n / m g, velocity): the kernel-weighted mean
    sum_i Z_i g(y - y_i) / sum_i g(y - y_i) [units of Z]; NaN where no particle weighs in (sum = 0).
    area A [m^2] given (densities): sum_i Z_i g(y - y_i) / A [units of Z / m^3], the horizontal mean of
    (A.1); with Z = particle volume this is eps_s, and its integral over y is sum_i Z_i / A.
    g(s) = exp(-s^2/b^2) / (b sqrt(pi)) [1/m] is (A.2) integrated over the horizontal.
    mirror: wall heights [m] (e.g. (y_bottom, y_top)) across which each particle's kernel is reflected,
    so that no weight leaks through a wall (one reflection per wall). Particles with a non-finite Z are
    left out.
    """
    y_p = np.asarray(y_p, dtype=np.float64).ravel()
    z = np.broadcast_to(np.asarray(values, dtype=np.float64), y_p.shape)
    keep = np.isfinite(z) & np.isfinite(y_p)
    y_p, z = y_p[keep], z[keep]
    if mirror is not None:
        walls = np.atleast_1d(np.asarray(mirror, dtype=np.float64))
        y_p = np.concatenate([y_p, *(2.0 * w - y_p for w in walls)])
        z = np.tile(z, len(walls) + 1)
    y_grid = np.asarray(y_grid, dtype=np.float64)
    flat = y_grid.ravel()
    num, den = np.zeros(flat.shape), np.zeros(flat.shape)
    step = max(1, chunk // max(len(y_p), 1))
    for s in range(0, len(flat), step):
        g = np.exp(-((flat[s:s + step, None] - y_p[None, :]) / b) ** 2) / (b * math.sqrt(math.pi))
        num[s:s + step] = g @ z
        den[s:s + step] = g.sum(axis=1)
    if area is not None:
        return (num / float(area)).reshape(y_grid.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0.0, num / den, np.nan).reshape(y_grid.shape)


def probability_density(values, bins=50, range=None):
    """Probability density of per-particle (or per-contact) values: (centres, pdf) of the bins.

    bins, range as ``numpy.histogram`` (for integer data such as CN use edges at half-integers); the pdf
    [1 / units of the values] integrates to 1 over the bins (sum pdf * width = 1). Non-finite values are
    left out; with no values the pdf is NaN.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    counts, edges = np.histogram(v, bins=bins, range=range)
    centres = 0.5 * (edges[1:] + edges[:-1])
    total = counts.sum()
    if total == 0:
        return centres, np.full(len(centres), np.nan)
    return centres, counts / (total * np.diff(edges))


def cn_vs_voronoi(cn, phi_v, bins=20, *, range=(0.0, 0.75), return_counts: bool = False):
    """Mean coordination number in bins of Voronoi volume fraction (figure 8): (centres, mean_cn).

    cn (N,), phi_v (N,) [-] of the same particles; bins, range as ``numpy.histogram`` on phi_v. Bins
    without particles give NaN. return_counts: also return the particles per bin.
    """
    cn = np.asarray(cn, dtype=np.float64).ravel()
    phi_v = np.asarray(phi_v, dtype=np.float64).ravel()
    ok = np.isfinite(cn) & np.isfinite(phi_v)
    counts, edges = np.histogram(phi_v[ok], bins=bins, range=range)
    sums, _ = np.histogram(phi_v[ok], bins=edges, weights=cn[ok])
    centres = 0.5 * (edges[1:] + edges[:-1])
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(counts > 0, sums / counts, np.nan)
    return (centres, mean, counts) if return_counts else (centres, mean)


def rows_of(pair_ids, ids):
    """Rows of the particles with the given ids (ids None: the ids are the rows)."""
    pair_ids = np.asarray(pair_ids, dtype=np.int64)
    if ids is None:
        return pair_ids
    ids = np.asarray(ids, dtype=np.int64)
    order = np.argsort(ids, kind="stable")
    pos = np.clip(np.searchsorted(ids, pair_ids, sorter=order), 0, len(ids) - 1)
    rows = order[pos]
    if np.any(ids[rows] != pair_ids):
        raise ValueError("a contact refers to a particle id that is not in ids")
    return rows
