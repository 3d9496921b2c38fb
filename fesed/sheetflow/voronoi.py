r"""Voronoi cell volumes and the Voronoi solid volume fraction of spheres in a box (Appendix A.1).

The Voronoi cell of particle p is the region closer to its centre than to any other centre. In the box
[lo, hi] a periodic axis repeats the particles with period L = hi - lo; a non-periodic axis has a plane
wall at lo and at hi that clips the cells (as voro++ and LAMMPS ``compute voronoi/atom`` do). The Voronoi
solid volume fraction is phi_v = (4/3 pi r_p^3) / V_cell [-].

Method (all vectorised numpy / Qhull, no per-particle loop):

1. **Images.** A wall clips a cell exactly like the mirror image of the particle across the wall (their
   bisector is the wall plane), and any point of the box is nearer to a particle than to that particle's
   mirror image, so the other particles' mirrors change no cell inside the box. So a wall axis is
   handled as a periodic axis of period 2 L on the particles plus their mirror images across lo. Along
   each axis in turn, the periodic copies that fall within a margin m_lo / m_hi [m] of the faces are
   added (edges and corners follow from doing the axes one after the other).
2. **Delaunay.** ``scipy.spatial.Delaunay`` (Qhull) of originals plus images.
3. **Cell volumes** from the Delaunay tetrahedra T by the circumcentric subdivision: for every vertex p of
   T, edge pq and face pqr of T, the signed tetrahedron (p, midpoint of pq, circumcentre of pqr,
   circumcentre of T) belongs to the Voronoi cell of p; the signed sum over all T around p is exactly its
   Voronoi volume (signs make it right where a circumcentre lies outside its simplex). Flat tetrahedra
   (co-spherical points of a lattice) contribute nothing in the limit and are skipped.
4. **Check of the margins.** A cell is exact if no left-out image lies inside the circumsphere of any
   tetrahedron around it. A left-out image lies beyond the extended box along some axis, and each of its
   coordinates is one of the particles' coordinates on that axis, tiled periodically or by reflection;
   that bounds its distance from each circumcentre from below. A side whose bound falls short of a
   circumradius gets a larger margin and the computation is repeated (1 pass for a bed in a box a few
   grains taller, 2 when the box reaches far above the bed). So large empty regions (the water above a
   bed, cells bounded by the top wall) cost images only where the cells reach.

Checked (tests/post) against the voro++ command-line tool and a per-cell half-space intersection.
voro++ itself uses absolute tolerances (1e-11 in its length unit), so given sub-mm grains in metres it
is off by up to ~5e-6 relative; feed it lengths in grain diameters.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay, QhullError

_FLAT = 1e-10  # tetrahedra with |6 V| < _FLAT * (longest edge)^3 are treated as flat
_MAX_PASSES = 12


def voronoi_volume_fraction(x, radius, lo, hi, periodic=(True, False, True), **kwargs) -> np.ndarray:
    """Voronoi solid volume fraction phi_v = (4/3) pi r^3 / V_cell [-] per particle (N,).

    x: centres [m] (N, 3); radius [m] scalar or (N,); lo, hi: box corners [m] (3,); periodic: three bools
    (default: periodic x and z, walls in y as in the sheet-flow bed). Cells are clipped at the walls of the
    non-periodic axes, so the fraction of a surface grain depends on how far the box reaches above it.
    kwargs go to ``voronoi_cell_volumes``.
    """
    vol = voronoi_cell_volumes(x, lo, hi, periodic, **kwargs)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), vol.shape)
    return (4.0 / 3.0 * np.pi) * r**3 / vol


def voronoi_cell_volumes(x, lo, hi, periodic=(True, False, True), *, margin=None,
                         return_info: bool = False):
    """Voronoi cell volume [m^3] of every centre (N,) in the box [lo, hi] with periodic axes and walls.

    x: centres [m] (N, 3), inside the box on wall axes (periodic coordinates are wrapped); lo, hi [m] (3,);
    periodic: three bools; margin: first image margin [m] beyond the empty gap between the particles and
    each wall (default: a few mean spacings (V_box/N)^(1/3), more sideways when a wall is far above the
    particles); it grows where the check asks. return_info: also return a dict with the passes made, the
    margins [m] (lo and hi, (2, 3)) and the number of points triangulated. The volumes sum to the box
    volume.
    """
    x = np.array(x, dtype=np.float64).reshape(-1, 3)
    lo = np.asarray(lo, dtype=np.float64).reshape(3)
    hi = np.asarray(hi, dtype=np.float64).reshape(3)
    periodic = np.asarray(periodic, dtype=bool).reshape(3)
    n = len(x)
    length = hi - lo
    if np.any(length <= 0):
        raise ValueError(f"box hi {hi} must exceed lo {lo}")
    if n == 0:
        return (np.zeros(0), {}) if return_info else np.zeros(0)
    x[:, periodic] = lo[periodic] + np.mod(x[:, periodic] - lo[periodic], length[periodic])
    inside = (x > lo) & (x < hi)
    if not inside[:, ~periodic].all():
        raise ValueError("every centre must lie strictly inside the box along the wall (non-periodic) axes")
    centre = 0.5 * (lo + hi)  # Qhull works on coordinates about the box centre
    xl, lol, hil = x - centre, lo - centre, hi - centre
    spacing = (np.prod(length) / n) ** (1.0 / 3.0)
    wall = ~periodic
    gap_lo, gap_hi = np.zeros(3), np.zeros(3)  # empty space between the particles and each wall
    gap_lo[wall] = xl[:, wall].min(axis=0) - lol[wall]
    gap_hi[wall] = hil[wall] - xl[:, wall].max(axis=0)
    if margin is None:
        # the cells of the outermost grains reach across an empty gap g to the wall, and there a grain
        # standing out by h above its neighbours owns a patch ~sqrt(2 g h) wide: widen the sides by that
        spread = 0.0
        for a in np.flatnonzero(wall):
            for sign, gap in ((-1.0, gap_lo[a]), (1.0, gap_hi[a])):
                spread = max(spread, np.sqrt(2.0 * gap * _relief(sign * xl[:, a], np.delete(xl, a, axis=1),
                                                                   2.0 * spacing)))
        side = np.minimum(2.5 * spacing + spread, np.maximum(2.5 * spacing, length))
        m_lo = np.where(wall, gap_lo + 1.5 * spacing, side)
        m_hi = np.where(wall, gap_hi + 1.5 * spacing, side)
    else:
        m_lo, m_hi = gap_lo + float(margin), gap_hi + float(margin)
    coords = [_AxisCoordinates(xl[:, a], lol[a], hil[a], periodic[a]) for a in range(3)]

    for npass in range(1, _MAX_PASSES + 1):
        pts = _with_images(xl, lol, hil, periodic, m_lo, m_hi)
        # Qhull inserts points in the given order; a shuffled order is ~1.5x faster than a lattice's
        order = np.random.default_rng(0).permutation(len(pts))
        try:
            tri = Delaunay(pts[order])
        except QhullError:  # too few points, or all in a plane: more images
            tri = None
        if tri is not None and len(tri.coplanar) and np.any(order[tri.coplanar[:, 0]] < n):
            raise ValueError("coincident particle centres: their Voronoi cells are undefined")
        if tri is None or np.any(order[tri.convex_hull] < n):  # an unbounded cell: more images all round
            m_lo += spacing
            m_hi += spacing
            continue
        simp = order[tri.simplices]
        simp = simp[(simp < n).any(axis=1)]
        vol, cc, r2 = _cell_volumes(pts, simp, n)
        grow_lo, grow_hi = _margin_shortfall(cc, r2, coords, lol, hil, m_lo, m_hi)
        if max(grow_lo.max(), grow_hi.max()) <= 0.0:
            break
        # a cell left open by too few images can ask for a huge margin: at most double it (or add a box
        # length) per pass; the cells shrink as images come in
        for m, grow in ((m_lo, grow_lo), (m_hi, grow_hi)):
            m += np.where(grow > 0.0, np.minimum(grow + 0.25 * spacing, np.maximum(m, length)), 0.0)
    else:
        raise RuntimeError(f"Voronoi image margins did not settle in {_MAX_PASSES} passes")
    if return_info:
        return vol, {"passes": npass, "margin": np.stack([m_lo, m_hi]), "points": len(pts)}
    return vol


def _relief(height, lateral, cell):
    """How far the highest particle stands out [m]: max height minus the 10th percentile of the column
    tops, the columns being cells of width ``cell`` [m] in the two lateral coordinates (N, 2)."""
    col = np.floor((lateral - lateral.min(axis=0)) / cell).astype(np.int64)
    key = col[:, 0] * (col[:, 1].max() + 1) + col[:, 1]
    tops = np.full(key.max() + 1, -np.inf)
    np.maximum.at(tops, key, height)
    return float(height.max() - np.percentile(tops[np.isfinite(tops)], 10.0))


def _with_images(x, lo, hi, periodic, m_lo, m_hi):
    """Originals (first N rows) plus the periodic / mirror images within the margins of the faces."""
    pts = x
    for a in range(3):
        if periodic[a]:
            base, period = pts, hi[a] - lo[a]
        else:
            mirror = pts.copy()
            mirror[:, a] = 2.0 * lo[a] - mirror[:, a]
            base, period = np.concatenate([pts, mirror]), 2.0 * (hi[a] - lo[a])
        lo_ext, hi_ext = lo[a] - m_lo[a], hi[a] + m_hi[a]
        kmin = int(np.floor((lo_ext - base[:, a].max()) / period))
        kmax = int(np.ceil((hi_ext - base[:, a].min()) / period))
        parts = [pts]  # k = 0 of the unmirrored copy: the current points, kept in front
        for k in range(kmin, kmax + 1):
            c = base[:, a] + k * period
            keep = (c >= lo_ext) & (c <= hi_ext)
            if k == 0:
                keep[: len(pts)] = False
            if keep.any():
                img = base[keep].copy()
                img[:, a] = c[keep]
                parts.append(img)
        pts = np.concatenate(parts)
    return pts


def _cell_volumes(pts, simp, n):
    """Voronoi volumes of the first n points from the Delaunay tetrahedra simp (T, 4) around them.

    Returns volumes (n,), circumcentres (T, 3) and squared circumradii (T,) of the non-flat tetrahedra."""
    p = pts[simp]  # (T, 4, 3)
    a = p[:, 0]
    u, v, w = p[:, 1] - a, p[:, 2] - a, p[:, 3] - a
    vxw, wxu, uxv = np.cross(v, w), np.cross(w, u), np.cross(u, v)
    det = np.einsum("ij,ij->i", u, vxw)  # 6 x signed volume
    edge = np.max([np.einsum("ij,ij->i", e, e) for e in (u, v, w, v - u, w - u, w - v)], axis=0)
    ok = np.abs(det) > _FLAT * edge**1.5
    p, simp, det = p[ok], simp[ok], det[ok]
    a, u, v, w = a[ok], u[ok], v[ok], w[ok]
    num = (np.einsum("ij,ij->i", u, u)[:, None] * vxw[ok] + np.einsum("ij,ij->i", v, v)[:, None] * wxu[ok]
           + np.einsum("ij,ij->i", w, w)[:, None] * uxv[ok])
    cc = a + num / (2.0 * det[:, None])  # circumcentre of the tetrahedron
    r2 = np.einsum("ij,ij->i", cc - a, cc - a)
    face = np.empty_like(p)  # face[:, l]: circumcentre of the face opposite vertex l
    for q in range(4):
        i, j, k = (s for s in range(4) if s != q)
        face[:, q] = _triangle_circumcentre(p[:, i], p[:, j], p[:, k])
    orient = np.sign(det)
    vol = np.zeros(n)
    for i in range(4):
        own = simp[:, i] < n
        if not own.any():
            continue
        pi = p[own, i]
        ci = cc[own] - pi
        fxc = {l: np.cross(face[own, l] - pi, ci) for l in range(4) if l != i}  # faces through vertex i
        acc = np.zeros(own.sum())
        for j in range(4):
            if j == i:
                continue
            mij = 0.5 * (p[own, j] - pi)
            for k in range(4):
                if k in (i, j):
                    continue
                (l,) = (s for s in range(4) if s not in (i, j, k))
                acc += _perm_sign((i, j, k, l)) * np.einsum("ij,ij->i", mij, fxc[l])
        vol += np.bincount(simp[own, i], weights=orient[own] * acc / 6.0, minlength=n)[:n]
    return vol, cc, r2


def _triangle_circumcentre(a, b, c):
    """Circumcentres (T, 3) of the triangles (a, b, c) [m] in 3D."""
    u, v = b - a, c - a
    uxv = np.cross(u, v)
    num = np.cross(np.einsum("ij,ij->i", u, u)[:, None] * v - np.einsum("ij,ij->i", v, v)[:, None] * u, uxv)
    return a + num / (2.0 * np.einsum("ij,ij->i", uxv, uxv))[:, None]


def _perm_sign(perm) -> int:
    perm = list(perm)
    sign = 1
    for s in range(len(perm)):
        while perm[s] != s:
            t = perm[s]
            perm[s], perm[t] = perm[t], perm[s]
            sign = -sign
    return sign


class _AxisCoordinates:
    """What a left-out image's coordinate along one axis can be: the particles' coordinates repeated with
    the period (periodic axis: c + k L) or mirrored and repeated (wall axis: c + 2 k L, 2 lo - c + 2 k L)."""

    def __init__(self, c, lo, hi, periodic):
        if periodic:
            self.base, self.start, self.period = np.sort(c), lo, hi - lo
        else:
            self.base = np.sort(np.concatenate([c, 2.0 * lo - c]))
            self.start, self.period = 2.0 * lo - hi, 2.0 * (hi - lo)
        # one period and its two neighbouring values, for distances with wrap-around
        self.ring = np.concatenate([[self.base[-1] - self.period], self.base, [self.base[0] + self.period]])

    def distance(self, v):
        """Distance from each v to the nearest repeated coordinate."""
        w = self.start + np.mod(v - self.start, self.period)
        k = np.clip(np.searchsorted(self.ring, w), 1, len(self.ring) - 1)
        return np.minimum(w - self.ring[k - 1], self.ring[k] - w)

    def last_below(self, t):
        """The largest repeated coordinate <= t."""
        return float(np.max(self.base + np.floor((t - self.base) / self.period) * self.period))

    def first_above(self, t):
        """The smallest repeated coordinate >= t."""
        return float(np.min(self.base + np.ceil((t - self.base) / self.period) * self.period))


def _margin_shortfall(cc, r2, coords, lo, hi, m_lo, m_hi):
    """How much each side's margin [m] (3,), (3,) falls short of a proof that every cell is exact.

    A left-out image q lies beyond the extended box along some axis a, and each of its coordinates is one
    of the repeated particle coordinates of that axis; so |q - c|^2 >= E_a^2 + sum_{b != a} D_b^2, E_a the
    distance from the circumcentre c to the left-out coordinates of axis a and D_b that to any coordinate
    of axis b. Every circumsphere (radius r around c) must pass: E_a^2 + sum_{b != a} D_b^2 >= r^2.
    """
    d2 = np.stack([coords[a].distance(cc[:, a]) ** 2 for a in range(3)])
    total = d2.sum(axis=0)
    short_lo, short_hi = np.zeros(3), np.zeros(3)
    for a in range(3):
        v = cc[:, a]
        lo_ext, hi_ext = lo[a] - m_lo[a], hi[a] + m_hi[a]
        need2 = r2 * (1.0 + 1e-9) - (total - d2[a])  # E_a^2 must reach this
        # beyond the extended range the nearest left-out coordinate could be any: use D_a there
        e_lo = np.where(v >= lo_ext, v - coords[a].last_below(lo_ext), np.sqrt(d2[a]))
        e_hi = np.where(v <= hi_ext, coords[a].first_above(hi_ext) - v, np.sqrt(d2[a]))
        for e, short, gap in ((e_lo, short_lo, v - lo_ext), (e_hi, short_hi, hi_ext - v)):
            fail = e**2 < need2
            if fail.any():
                worst = np.max(np.sqrt(need2[fail]) - np.maximum(gap[fail], 0.0))
                short[a] = max(worst, np.finfo(float).tiny)
    return short_lo, short_hi
