"""Voronoi cell volumes (fesed.sheetflow.voronoi) against voro++, a per-cell half-space intersection and lattices.

The voro++ command-line tool prints volumes with %g (6 significant digits), so against it the check is
that our volume prints to the same 6 digits (or sits within 1e-9 of a rounding midpoint), i.e. a relative
difference <= 5e-6 that is all rounding. The full precision is checked against an independent per-cell
computation: the intersection of the bisector half-spaces with every periodic image and the walls.
"""
from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from scipy.spatial import ConvexHull, HalfspaceIntersection

from fesed.sheetflow.voronoi import voronoi_cell_volumes, voronoi_volume_fraction

D = 2.7e-4  # grain diameter of the settled bed (conftest) [m]
VORO = shutil.which("voro++")
needs_voro = pytest.mark.skipif(VORO is None, reason="voro++ (Debian package voro++) is not on PATH")


def voro_volumes(tmp_path, x, lo, hi, periodic, scale=1.0):
    """Cell volumes printed by the voro++ command-line tool, as strings, in input order, for the
    coordinates multiplied by ``scale`` (voro++ uses absolute tolerances, 1e-11 in its units: a bed of
    sub-mm grains in metres loses ~5e-6 relative, so the beds are given to it in units of d)."""
    f = tmp_path / "points.txt"
    np.savetxt(f, np.column_stack([np.arange(len(x)), np.asarray(x) * scale]), fmt="%d %.17g %.17g %.17g")
    flags = [f"-p{'xyz'[a]}" for a in range(3) if periodic[a]]
    box = [f"{v * scale:.17g}" for pair in zip(lo, hi) for v in pair]
    subprocess.run([VORO, "-o", *flags, "-c", "%i %v", *box, str(f)], check=True, capture_output=True)
    rows = [line.split() for line in (tmp_path / "points.txt.vol").read_text().splitlines()]
    assert [int(r[0]) for r in rows] == list(range(len(x)))
    return [r[1] for r in rows]


def assert_matches_voro(ours, theirs):
    """Every volume (in voro++'s units) prints as voro++'s 6 digits, except exactly at a rounding
    midpoint; returns the max relative difference."""
    theirs_f = np.array([float(t) for t in theirs])
    rel = np.abs(ours - theirs_f) / theirs_f
    for k in np.flatnonzero([f"{v:g}" != t for v, t in zip(ours, theirs)]):
        mid = 0.5 * (float(f"{ours[k]:g}") + theirs_f[k])
        assert abs(ours[k] - mid) <= 1e-9 * ours[k], f"cell {k}: ours {ours[k]!r}, voro++ {theirs[k]}"
    assert rel.max() <= 5e-6
    return rel.max()


def halfspace_cell_volume(x, k, lo, hi, periodic, tiles=1):
    """Volume of cell k: intersection of the bisector half-spaces of all other centres and their periodic
    images (+-tiles periods) with the wall planes of the non-periodic axes (an independent computation)."""
    p = x[k]
    shifts = np.stack(np.meshgrid(*[np.arange(-tiles, tiles + 1) if periodic[a] else [0] for a in range(3)],
                                  indexing="ij"), axis=-1).reshape(-1, 3) * (hi - lo)
    q = (x[None, :, :] + shifts[:, None, :]).reshape(-1, 3)
    q = q[np.linalg.norm(q - p, axis=1) > 0.0]
    normal = q - p
    offset = -(np.einsum("ij,ij->i", q, q) - p @ p) / 2.0  # normal . y + offset <= 0
    rows = [np.column_stack([normal, offset])]
    for a in range(3):
        if not periodic[a]:
            e = np.zeros(3)
            e[a] = 1.0
            rows.append(np.array([[*(-e), lo[a]], [*e, -hi[a]]]))
    hs = HalfspaceIntersection(np.concatenate(rows), p)
    return ConvexHull(hs.intersections).volume


def random_points(n, lo, hi, seed):
    return lo + np.random.default_rng(seed).random((n, 3)) * (hi - lo)


def hex_layers(nx, nz, d, layers):
    """ABC close-packed layers of spheres of diameter d touching in the plane (a degenerate lattice)."""
    from fesed.dem import hexagonal_layer

    offsets = [(0.0, 0.0), (0.5 * d, d * np.sqrt(3) / 6), (0.0, d * np.sqrt(3) / 3)]
    return np.concatenate([
        hexagonal_layer(nx, nz, d, 0.5 * d + k * d * np.sqrt(2.0 / 3.0),
                        origin=(0.25 * d + offsets[k % 3][0], 0.25 * d + offsets[k % 3][1]))
        for k in range(layers)])


LO, HI = np.array([0.0, -0.3, 0.1]), np.array([1.0, 0.9, 0.8])
PERIODIC_CASES = [(True, False, True), (False, False, False), (True, True, True), (False, True, False)]


@needs_voro
@pytest.mark.parametrize("periodic", PERIODIC_CASES)
def test_random_points_match_voropp(tmp_path, periodic):
    x = random_points(3000, LO, HI, seed=1)
    ours = voronoi_cell_volumes(x, LO, HI, periodic)
    rel = assert_matches_voro(ours, voro_volumes(tmp_path, x, LO, HI, periodic))
    print(f"random 3000, periodic {periodic}: max rel diff to voro++ {rel:.2e} (6-digit output)")
    assert abs(ours.sum() / np.prod(HI - LO) - 1.0) < 1e-12


@needs_voro
def test_settled_bed_matches_voropp(tmp_path, settled_bed):
    b = settled_bed
    ours = voronoi_cell_volumes(b["x"], b["lo"], b["hi"], b["periodic"])
    scale = 1.0 / D  # lengths in grain diameters for voro++ (see voro_volumes)
    rel = assert_matches_voro(ours * scale**3,
                              voro_volumes(tmp_path, b["x"], b["lo"], b["hi"], b["periodic"], scale))
    print(f"settled bed of {len(ours)}: max rel diff to voro++ {rel:.2e}")
    assert abs(ours.sum() / np.prod(b["hi"] - b["lo"]) - 1.0) < 1e-12


@needs_voro
def test_close_packed_layers_under_tall_void_match_voropp(tmp_path):
    """Three ABC layers (co-spherical points everywhere) under an empty box 40 d tall: the top cells reach
    the top wall, so the image margin must grow there."""
    d = 1e-3
    x = hex_layers(12, 12, d, 3)
    lo, hi = np.zeros(3), np.array([12 * d, 40 * d, 12 * d * np.sqrt(3) / 2])
    ours = voronoi_cell_volumes(x, lo, hi, (True, False, True))
    rel = assert_matches_voro(ours, voro_volumes(tmp_path, x, lo, hi, (True, False, True)))
    print(f"close-packed layers: max rel diff to voro++ {rel:.2e}")
    # the bottom layers' cells are the rhombic-dodecahedron / trapezo-rhombic cells of volume d^3 / sqrt(2)
    middle = np.abs(x[:, 1] - (0.5 * d + d * np.sqrt(2.0 / 3.0))) < 1e-9
    assert np.allclose(ours[middle], d**3 / np.sqrt(2.0), rtol=1e-12)


@needs_voro
def test_sparse_points_in_large_box_match_voropp(tmp_path):
    """A few grains above a bed in a box much taller than its width: large cells, many image passes."""
    rng = np.random.default_rng(3)
    lo, hi = np.zeros(3), np.array([1.0, 12.0, 0.7])
    bed = random_points(400, lo, np.array([1.0, 0.5, 0.7]), seed=4)
    flying = lo + rng.random((5, 3)) * (hi - lo)
    x = np.concatenate([bed, flying])
    ours, info = voronoi_cell_volumes(x, lo, hi, (True, False, True), return_info=True)
    assert info["passes"] >= 2
    assert_matches_voro(ours, voro_volumes(tmp_path, x, lo, hi, (True, False, True)))


@pytest.mark.parametrize("periodic", [(True, False, True), (False, False, False), (True, True, True)])
def test_cells_equal_halfspace_intersection_to_round_off(periodic):
    x = random_points(400, LO, HI, seed=2)
    ours = voronoi_cell_volumes(x, LO, HI, periodic)
    picks = np.random.default_rng(0).choice(len(x), 40, replace=False)
    ref = np.array([halfspace_cell_volume(x, k, LO, HI, np.array(periodic)) for k in picks])
    rel = np.abs(ours[picks] - ref) / ref
    print(f"periodic {periodic}: max rel diff to half-space intersection {rel.max():.1e}")
    assert rel.max() < 1e-10


def test_settled_bed_cells_equal_halfspace_intersection(settled_bed):
    b = settled_bed
    ours = voronoi_cell_volumes(b["x"], b["lo"], b["hi"], b["periodic"])
    top = np.argsort(b["x"][:, 1])[-10:]  # the surface grains: tall cells clipped by the top wall
    picks = np.concatenate([np.arange(0, len(ours), 23), top])
    ref = np.array([halfspace_cell_volume(b["x"], k, b["lo"], b["hi"], b["periodic"]) for k in picks])
    assert np.max(np.abs(ours[picks] - ref) / ref) < 1e-10


def test_simple_cubic_lattice_cells_are_cubes():
    a = 1e-3
    from fesed.dem import lattice_positions

    x = lattice_positions((6, 5, 7), a, origin=(0.5 * a, 0.5 * a, 0.5 * a))
    hi = np.array([6, 5, 7]) * a
    for periodic in [(True, True, True), (True, False, True), (False, False, False)]:
        vol = voronoi_cell_volumes(x, np.zeros(3), hi, periodic)
        assert np.allclose(vol, a**3, rtol=1e-12, atol=0.0)


def test_volume_fraction_is_particle_over_cell_volume(settled_bed):
    b = settled_bed
    vol = voronoi_cell_volumes(b["x"], b["lo"], b["hi"], b["periodic"])
    phi = voronoi_volume_fraction(b["x"], b["radius"], b["lo"], b["hi"], b["periodic"])
    np.testing.assert_allclose(phi, 4.0 / 3.0 * np.pi * b["radius"] ** 3 / vol, rtol=1e-14)
    inside = (b["x"][:, 1] > 2 * D) & (b["x"][:, 1] < 4.5 * D)  # inside the settled bed (top near 6 d)
    assert 0.5 < np.median(phi[inside]) < 0.7  # a loose random packing: near 0.6


def test_periodic_coordinates_outside_the_box_are_wrapped():
    x = random_points(300, LO, HI, seed=5)
    shifted = x + np.array([3.0, 0.0, -2.0]) * (HI - LO)
    np.testing.assert_allclose(voronoi_cell_volumes(shifted, LO, HI, (True, False, True)),
                               voronoi_cell_volumes(x, LO, HI, (True, False, True)), rtol=1e-12)


def test_centres_outside_the_walls_are_rejected():
    x = random_points(50, LO, HI, seed=6)
    x[0, 1] = HI[1] + 0.01
    with pytest.raises(ValueError, match="strictly inside"):
        voronoi_cell_volumes(x, LO, HI, (True, False, True))


def test_small_first_margin_grows_until_cells_are_exact(settled_bed, monkeypatch):
    """Started with images only 0.05 d deep, the check grows the margins until every cell is exact;
    without the check the same start gives wrong cells (so the check is what makes them right)."""
    import fesed.sheetflow.voronoi as vor

    b = settled_bed
    args = (b["x"], b["lo"], b["hi"], b["periodic"])
    ref = voronoi_cell_volumes(*args)
    grown, info = voronoi_cell_volumes(*args, margin=0.05 * D, return_info=True)
    assert info["passes"] >= 2
    np.testing.assert_allclose(grown, ref, rtol=1e-12)
    monkeypatch.setattr(vor, "_margin_shortfall", lambda *a: (np.zeros(3), np.zeros(3)))
    unchecked = voronoi_cell_volumes(*args, margin=0.05 * D)
    assert np.max(np.abs(unchecked - ref) / ref) > 1e-3
