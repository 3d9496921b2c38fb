"""Sheet-flow bed building (fesed.sheetflow.bed): the frozen close-packed layers against the geometry of
hexagonal packing (brute-force neighbour distances), the settled bed's count, depth and solid fraction,
bit-reproducibility from the seed, and the .npz cache."""

import math
import time

import numpy as np
import pytest

import fesed.sheetflow.bed as sb

D = 4.6e-4


def spec(seed=1, depth=6.0, rows=12, per_row=6, **kw):
    """A small coarse-sand bed (432 grains, 216 frozen) at the mini scene's DEM step."""
    lx, lz = rows * sb.ROW * D, per_row * D
    grid = sb.hex_grid(lx, lz, D)
    args = dict(diameter=D, density=2650.0, fluid_density=1000.0, gravity=(0.0, -9.81, 0.0),
                lo=(0.0, 0.0, 0.0), hi=(lx, 0.02, lz), frozen_layers=3,
                count=sb.total_count(grid, None, depth), seed=seed, spacing=1.2, jitter=0.1, settle_time=0.6, settle_ke=1e-6,
                contact=(20.0, 0.01, 0.4, 20.0 * 2 / 7, 0.5, 0.4), dt=6.25e-6, skin=0.2 * D)
    args.update(kw)
    return sb.BedSpec(**args)


def periodic_distances(a, b, lx, lz):
    """All centre distances between point sets a (n, 3) and b (m, 3), nearest periodic image in x and z."""
    dx = a[:, None, :] - b[None, :, :]
    dx[..., 0] -= lx * np.round(dx[..., 0] / lx)
    dx[..., 2] -= lz * np.round(dx[..., 2] / lz)
    return np.linalg.norm(dx, axis=2)


@pytest.fixture(scope="module")
def beds(tmp_path_factory):
    """Seed 1 built into a cache, seed 1 again without one, seed 2, and seed 1 loaded from the cache."""
    cache = tmp_path_factory.mktemp("beds")
    t0 = time.perf_counter()
    first = sb.build_bed(spec(1), cache)
    t_build = time.perf_counter() - t0
    again = sb.build_bed(spec(1), None)
    other = sb.build_bed(spec(2), None)
    t0 = time.perf_counter()
    loaded = sb.build_bed(spec(1), cache)
    t_load = time.perf_counter() - t0
    return {"first": first, "again": again, "other": other, "loaded": loaded, "cache": cache,
            "t_build": t_build, "t_load": t_load}


# ---- frozen layers --------------------------------------------------------------------------------------
@pytest.mark.parametrize("layers", [1, 3, 4])
def test_frozen_layers_are_hexagonally_close_packed(layers):
    rows, per_row = 8, 6
    lx, lz = rows * sb.ROW * D, per_row * D
    grid = sb.hex_grid(lx, lz, D)
    assert (grid.n_rows, grid.n_per_row, grid.x_error, grid.z_error) == (rows, per_row, 0.0, 0.0)
    x = sb.frozen_positions(grid, D, layers, (0.0, 0.0, 0.0))
    n = rows * per_row
    assert x.shape == (layers * n, 3)
    assert np.all((x[:, 0] >= 0) & (x[:, 0] < lx) & (x[:, 2] >= 0) & (x[:, 2] < lz))
    heights = np.unique(np.round(x[:, 1] / D, 12))
    assert heights == pytest.approx(0.5 + math.sqrt(2.0 / 3.0) * np.arange(layers), abs=1e-12)
    for k in range(layers):
        layer = x[k * n:(k + 1) * n]
        dist = periodic_distances(layer, layer, lx, lz)
        np.fill_diagonal(dist, np.inf)
        assert dist.min() == pytest.approx(D, rel=1e-12)                     # touching, no overlap
        assert np.all(np.sum(np.abs(dist - D) < 1e-9 * D, axis=1) == 6)       # six in-plane neighbours
        if k:
            below = x[(k - 1) * n:k * n]
            between = periodic_distances(layer, below, lx, lz)
            assert between.min() == pytest.approx(D, rel=1e-12)
            assert np.all(np.sum(np.abs(between - D) < 1e-9 * D, axis=1) == 3)  # in a hollow of three
        if k >= 2:  # ABC (fcc) stacking: the layer is not above the one two below
            two_below = x[(k - 2) * n:(k - 1) * n]
            assert periodic_distances(layer, two_below, lx, lz).min() > 1.1 * D


def test_hex_grid_reports_a_box_that_does_not_tile():
    g = sb.hex_grid(20.0 * D, 10.3 * D, D)  # 20 d is not an even number of sqrt(3)/2 d rows
    assert g.n_rows == 24 and g.n_per_row == 10
    assert g.x_error == pytest.approx(abs(20.0 / (24 * sb.ROW) - 1.0)) and g.z_error == pytest.approx(0.03)


# ---- solid fraction -------------------------------------------------------------------------------------
def test_solid_fraction_profile_is_exact_for_spheres():
    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 1.0, (50, 3)) * [1e-2, 5e-3, 1e-2] + [0.0, 2e-3, 0.0]
    r = rng.uniform(1e-4, 3e-4, 50)
    area, dy = 1e-4, 1.7e-5
    y, phi = sb.solid_fraction_profile(x, r, area, 0.0, 1e-2, dy)
    assert np.sum(phi) * area * dy == pytest.approx(np.sum(4.0 / 3.0 * np.pi * r**3), rel=1e-12)
    one = np.array([[0.0, 5e-3, 0.0]])
    y, phi = sb.solid_fraction_profile(one, np.array([1e-3]), 1.0, 0.0, 1e-2, 1e-4)
    inside = np.abs(y - 5e-3) < 1e-3 - 5e-5
    # slab volume of a sphere: pi (r^2 - (y - y_c)^2) dy to O(dy^3)
    assert phi[inside] == pytest.approx(np.pi * (1e-6 - (y[inside] - 5e-3) ** 2), rel=1e-2, abs=1e-12)


def test_bed_surface_of_a_step_profile():
    y = np.arange(0.0, 40.0, 0.05) * D + 0.025 * D
    phi = np.where(y < 12.3 * D, 0.6, 0.0)
    y_bed, phi_bed = sb.bed_surface(y, phi, D, 2.6 * D)
    assert phi_bed == pytest.approx(0.6)
    assert y_bed == pytest.approx(12.3 * D, abs=0.06 * D)


# ---- the settled bed ------------------------------------------------------------------------------------
def test_bed_counts_and_frozen_grains(beds):
    bed, s = beds["first"], spec(1)
    assert bed.n == 6 * 72 == s.count and int(bed.frozen.sum()) == 3 * 72
    xf = sb.frozen_positions(s.grid, D, 3, s.lo)
    assert np.array_equal(bed.x[bed.frozen], xf)  # the frozen grains never moved
    assert np.all(bed.frozen[:216]) and not bed.frozen[216:].any()
    assert bed.info["settled"] and bed.info["settle_time_s"] < s.settle_time
    mob = ~bed.frozen
    assert bed.x[mob, 1].min() > sb.frozen_top(D, 3, 0.0) - 0.5 * D  # on top of the frozen layers


def test_settled_bed_depth_and_packing(beds):
    bed, s = beds["first"], spec(1)
    lx, lz = s.lengths
    dist = periodic_distances(bed.x, bed.x, lx, lz)
    np.fill_diagonal(dist, np.inf)
    assert dist.min() > 0.97 * D  # settled: overlaps of a few percent of d at most (kn = 20 N/m)
    assert 0.55 < bed.phi_bed < 0.64  # random close packing of frictional spheres
    # depth = 6: six close-packed layers' worth of grains is 6 d deep at phi = 0.605
    assert bed.y_bed / D == pytest.approx(6.0, rel=0.1)
    volume = bed.n * np.pi / 6.0 * D**3
    dy = bed.profile_y[1] - bed.profile_y[0]
    assert np.sum(bed.profile_phi) * lx * lz * dy == pytest.approx(volume, rel=1e-12)  # every grain counted


def test_same_seed_same_bits_other_seed_other_bed(beds):
    a, b, c = beds["first"], beds["again"], beds["other"]
    assert np.array_equal(a.x, b.x) and a.y_bed == b.y_bed and a.key == b.key
    assert np.array_equal(a.x[a.frozen], c.x[c.frozen])
    assert not np.allclose(a.x[~a.frozen], c.x[~c.frozen]) and a.key != c.key


def test_cache_is_reused_and_keyed_by_every_parameter(beds):
    first, loaded, cache = beds["first"], beds["loaded"], beds["cache"]
    assert first.path == cache / f"bed-{spec(1).key()}.npz" and first.path.is_file() and not first.cached
    assert loaded.cached and loaded.path == first.path
    for name in ("x", "radius", "density", "frozen", "profile_phi"):
        assert np.array_equal(getattr(loaded, name), getattr(first, name))
    assert loaded.y_bed == first.y_bed and loaded.info["settle_steps"] == first.info["settle_steps"]
    assert beds["t_load"] < 0.1 * beds["t_build"]
    keys = {spec(1).key()}
    hi = spec().hi
    for change in ({"settle_ke": 2e-6}, {"dt": 6e-6}, {"fluid_density": 1025.0}, {"frozen_layers": 2},
                   {"contact": (20.0, 0.02, 0.4, 20.0 * 2 / 7, 0.5, 0.4)}, {"hi": (hi[0], 0.03, hi[2])}):
        keys.add(spec(1, **change).key())
    assert len(keys) == 7
    assert sorted(p.name for p in cache.iterdir()) == [first.path.name]  # no temporary files left


def test_a_damaged_cache_file_is_rebuilt(tmp_path, beds):
    path = tmp_path / beds["first"].path.name
    path.write_bytes(b"not an npz")
    bed = sb.build_bed(spec(1), tmp_path)
    assert not bed.cached and np.array_equal(bed.x, beds["first"].x)
    assert sb.build_bed(spec(1), tmp_path).cached
