"""fesed.sheetflow.micromechanics against independent computations: brute-force pair searches on a DEM-settled bed,
explicit loops, a 3D kernel sum over a horizontal grid and known distributions."""
from __future__ import annotations

import math

import numpy as np
import pytest
from post_beds import settle_bed

from fesed.sheetflow.micromechanics import (cn_vs_voronoi, coordination_number, gaussian_kernel, gaussian_profile,
                                  log_probability_density, normal_force_ratio, probability_density,
                                  resultant_contact_force, total_normal_force)

D = 2.7e-4  # grain diameter of the settled bed (conftest) [m]


def brute_force_neighbours(x, radius, lo, hi, periodic):
    """All pairs (a < b) closer than r_a + r_b, minimum-image distances on periodic axes: O(N^2)."""
    d = x[:, None, :] - x[None, :, :]
    length = hi - lo
    for ax in range(3):
        if periodic[ax]:
            d[..., ax] -= length[ax] * np.round(d[..., ax] / length[ax])
    dist = np.sqrt((d**2).sum(axis=-1))
    touch = dist < radius[:, None] + radius[None, :]
    a, b = np.nonzero(np.triu(touch, k=1))
    return a, b, d


def test_coordination_number_equals_brute_force_count(settled_bed):
    b = settled_bed
    c = b["contacts"]
    n = len(b["x"])
    a, bb, d = brute_force_neighbours(b["x"], b["radius"], b["lo"], b["hi"], b["periodic"])
    raw = b["x"][a] - b["x"][bb]
    crossing = np.any(np.abs(raw - d[a, bb]) > 0.0, axis=1)
    assert crossing.sum() > 5, "the bed must have contacts across the periodic faces"
    ref = np.bincount(np.concatenate([a, bb]), minlength=n)
    cn = coordination_number(n, c.i, c.j, c.overlap)
    assert cn.dtype.kind == "i" and cn.shape == (n,)
    np.testing.assert_array_equal(cn, ref)
    mobile = ~np.asarray(b["dem"].frozen)
    print(f"mean CN of {mobile.sum()} mobile grains {cn[mobile].mean():.2f}, "
          f"{crossing.sum()} of {len(a)} contacts cross a periodic face")
    assert 3.0 < cn[mobile].mean() < 7.0


def test_coordination_number_ignores_separated_pairs_and_counts_walls_on_request(settled_bed):
    b = settled_bed
    c = b["contacts"]
    n = len(b["x"])
    # a pair list that also holds separated pairs (overlap <= 0) must count only the touching ones
    i = np.concatenate([c.i, [0, 1]])
    j = np.concatenate([c.j, [2, 3]])
    overlap = np.concatenate([c.overlap, [0.0, -1e-6]])
    base = coordination_number(n, c.i, c.j, c.overlap)
    np.testing.assert_array_equal(coordination_number(n, i, j, overlap), base)
    at_wall = np.flatnonzero(b["x"][:, 1] - b["radius"] < 1e-9 * D)
    wall = coordination_number(n, c.i, c.j, c.overlap, wall_contacts=at_wall)
    np.testing.assert_array_equal(wall - base, np.isin(np.arange(n), at_wall).astype(int))


def test_ids_map_contacts_to_rows(settled_bed):
    b = settled_bed
    c = b["contacts"]
    n = len(b["x"])
    ids = np.random.default_rng(1).permutation(n) + 1000  # row r holds the particle with id ids[r]
    cn = coordination_number(n, ids[c.i], ids[c.j], c.overlap, ids=ids)
    np.testing.assert_array_equal(cn, coordination_number(n, c.i, c.j, c.overlap))
    with pytest.raises(ValueError, match="not in ids"):
        coordination_number(n, c.i, c.j, c.overlap, ids=ids)


def test_normal_force_ratio_against_loop_and_contact_law(settled_bed):
    b = settled_bed
    c = b["contacts"]
    mass, g = b["mass"], 9.81
    ratio = normal_force_ratio(c.normal_force, c.i, c.j, mass, g)
    for k in range(0, len(c.i), 7):
        fi = c.normal_force[k]
        ref = math.sqrt(fi[0] ** 2 + fi[1] ** 2 + fi[2] ** 2) / (0.5 * (mass[c.i[k]] + mass[c.j[k]]) * g)
        assert ratio[k] == pytest.approx(ref, rel=1e-14)
    # at rest the force is the spring's, kn overlap (kn = 20 N/m)
    spring = 20.0 * c.overlap / (0.5 * (mass[c.i] + mass[c.j]) * g)
    assert np.median(np.abs(ratio - spring) / spring) < 1e-2
    # magnitudes and a scalar mass give the same figures for equal grains
    mag = np.linalg.norm(c.normal_force, axis=1)
    np.testing.assert_allclose(normal_force_ratio(mag, c.i, c.j, 2.0e-8, g), mag / (2.0e-8 * g), rtol=1e-15)


def test_resultant_contact_force_against_loop(settled_bed):
    b = settled_bed
    c = b["contacts"]
    n = len(b["x"])
    res = resultant_contact_force(n, c.i, c.j, c.normal_force)
    ref = np.zeros((n, 3))
    for k in range(len(c.i)):
        ref[c.i[k]] += c.normal_force[k]
        ref[c.j[k]] -= c.normal_force[k]
    np.testing.assert_allclose(res, ref, rtol=0, atol=1e-15 * np.abs(c.normal_force).max())
    np.testing.assert_allclose(res.sum(axis=0), 0.0, atol=1e-12 * np.abs(c.normal_force).sum())


def test_total_normal_force_against_loop(settled_bed):
    b = settled_bed
    c = b["contacts"]
    n = len(b["x"])
    total = total_normal_force(n, c.i, c.j, c.normal_force)
    ref = np.zeros(n)
    for k in range(len(c.i)):
        f = math.sqrt(sum(float(c.normal_force[k][a]) ** 2 for a in range(3)))
        ref[c.i[k]] += f
        ref[c.j[k]] += f
    np.testing.assert_allclose(total, ref, rtol=1e-14, atol=0.0)
    # every contact counted twice; the sum of magnitudes bounds the resultant's length (triangle inequality)
    assert total.sum() == pytest.approx(2.0 * np.linalg.norm(c.normal_force, axis=1).sum(), rel=1e-13)
    res = np.linalg.norm(resultant_contact_force(n, c.i, c.j, c.normal_force), axis=1)
    assert np.all(res <= total * (1 + 1e-12))
    # magnitudes give the same as vectors
    np.testing.assert_allclose(total_normal_force(n, c.i, c.j, np.linalg.norm(c.normal_force, axis=1)), total,
                               rtol=1e-14)


@pytest.fixture(scope="module")
def frictionless_bed():
    """Frictionless and at rest: 48 mobile grains, 120,000 steps."""
    return settle_bed(nxh=5, nzh=6, layers=3, steps=120000, friction=0.0)


def test_total_normal_force_grows_with_the_weight_carried(frictionless_bed):
    """Frictionless and at rest: the vertical parts of a grain's contact forces carry its submerged weight
    plus the load from above, so a bottom-layer mobile grain's total exceeds a top grain's, and summed over
    the mobile grains the vertical components (over the contacts with frozen grains) equal the mobile grains'
    weight: each grain's upward and downward contact forces differ by m g."""
    dem = frictionless_bed
    c = dem.contacts()
    total = total_normal_force(dem.n, c.i, c.j, c.normal_force)
    mobile = ~np.asarray(dem.frozen)
    mass = np.asarray(dem.mass)
    g = float(np.linalg.norm(dem.gravity))
    frozen = np.asarray(dem.frozen)
    to_frozen = frozen[c.i] ^ frozen[c.j]
    # the frozen layers carry the whole submerged weight of the mobile grains
    fy = np.where(frozen[c.i], -c.normal_force[:, 1], c.normal_force[:, 1])[to_frozen]
    assert fy.sum() == pytest.approx((mass[mobile] * g).sum(), rel=1e-4)
    y = np.asarray(dem.x)[:, 1]
    ym = y[mobile]
    low, high = ym <= np.quantile(ym, 0.25), ym >= np.quantile(ym, 0.75)
    ratio = total[mobile] / (mass[mobile] * g)
    print(f"sum |F_n| / m g: lowest quarter {ratio[low].mean():.2f}, "
          f"highest quarter {ratio[high].mean():.2f}")
    assert ratio[low].mean() > 1.5 * ratio[high].mean()
    assert np.all(ratio >= 1.0 - 1e-4)  # at least its own weight: |sum F| <= sum |F|


def test_log_probability_density_of_a_log_normal_sample():
    rng = np.random.default_rng(7)
    v = 10.0 ** rng.normal(1.0, 0.3, 200000)   # log10 v ~ N(1, 0.3): the density per decade peaks at 10
    edges = np.logspace(-2.0, 3.0, 51)
    centres, pdf = log_probability_density(np.concatenate([v, [0.0, -1.0, np.nan]]), edges)
    assert np.sum(pdf * np.diff(np.log10(edges))) == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(centres, np.sqrt(edges[1:] * edges[:-1]), rtol=1e-12)
    exact = np.exp(-0.5 * ((np.log10(centres) - 1.0) / 0.3) ** 2) / (0.3 * math.sqrt(2 * math.pi))
    assert np.abs(pdf - exact).max() < 0.03 * exact.max()    # binning (0.1 decade) and sampling
    # the mode, 10, is an edge: the peak is one of the two bins beside it (0.9-1.0 or 1.0-1.1 decades)
    assert abs(math.log10(centres[np.argmax(pdf)]) - 1.0) == pytest.approx(0.05, abs=1e-9)


def test_resultant_balances_submerged_weight_in_a_frictionless_bed(frictionless_bed):
    """Frictionless and at rest (48 mobile grains, 120,000 steps), each mobile grain's normal contact
    forces carry its submerged weight."""
    dem = frictionless_bed
    c = dem.contacts()
    res = resultant_contact_force(dem.n, c.i, c.j, c.normal_force)
    mobile = ~np.asarray(dem.frozen)
    weight = np.asarray(dem.mass)[mobile, None] * dem.gravity[None, :]
    err = np.linalg.norm(res[mobile] + weight, axis=1) / np.linalg.norm(weight, axis=1)
    print(f"frictionless bed: max |F_c + m g'| / m g' = {err.max():.1e}")
    assert err.max() < 1e-4


def test_kernel_of_eq_a2_integrates_to_one():
    b = 4 * D
    r = np.linspace(0.0, 12 * b, 200001)
    integrand = 4 * np.pi * r**2 * gaussian_kernel(r, b)
    assert np.trapz(integrand, r) == pytest.approx(1.0, rel=1e-10)
    assert gaussian_kernel(0.0, b) == pytest.approx(1.0 / (b * b * np.pi) ** 1.5, rel=1e-15)


def test_profile_equals_double_loop_gaussian_sum():
    rng = np.random.default_rng(2)
    y_p = rng.uniform(0.0, 20 * D, 60)
    z = rng.uniform(0.3, 0.7, 60)
    y_grid = (np.arange(30) + 0.5) * D
    b = 4 * D
    mean = gaussian_profile(y_p, z, y_grid, b)
    dens = gaussian_profile(y_p, z, y_grid, b, area=3e-6)
    for k, y in enumerate(y_grid):
        num = den = 0.0
        for yi, zi in zip(y_p, z):
            h = math.exp(-((y - yi) / b) ** 2) / (b * math.sqrt(math.pi))
            num += zi * h
            den += h
        assert mean[k] == pytest.approx(num / den, rel=1e-13)
        assert dens[k] == pytest.approx(num / 3e-6, rel=1e-13)


def test_density_profile_is_horizontal_mean_of_the_3d_kernel_sum():
    """(1/A) int_A sum_i Z_i h(x - x_i) dx dz (eq. A.1-A.2, periodic horizontal, by a 32 x 32 midpoint sum
    with 9 x 9 periodic images) equals the density profile."""
    rng = np.random.default_rng(3)
    lx, lz, b = 8 * D, 6 * D, 4 * D
    xp = rng.random((12, 3)) * np.array([lx, 10 * D, lz])
    z = rng.uniform(1.0, 2.0, 12)
    y_grid = (np.arange(12) + 0.5) * D
    gx, gz = np.meshgrid((np.arange(32) + 0.5) * lx / 32, (np.arange(32) + 0.5) * lz / 32, indexing="ij")
    ref = np.zeros(len(y_grid))
    for kx in range(-4, 5):
        for kz in range(-4, 5):
            dx = gx[..., None] - (xp[:, 0] + kx * lx)
            dz = gz[..., None] - (xp[:, 2] + kz * lz)
            for m, y in enumerate(y_grid):
                r = np.sqrt(dx**2 + (y - xp[:, 1]) ** 2 + dz**2)
                ref[m] += (gaussian_kernel(r, b) * z).sum(axis=-1).mean()
    ours = gaussian_profile(xp[:, 1], z, y_grid, b, area=lx * lz)
    np.testing.assert_allclose(ours, ref, rtol=1e-10)


def test_volume_density_integrates_to_total_volume_over_area(settled_bed):
    b = settled_bed
    vol = 4.0 / 3.0 * np.pi * b["radius"] ** 3
    area = (b["hi"][0] - b["lo"][0]) * (b["hi"][2] - b["lo"][2])
    bw = 4 * D
    y = np.linspace(-30 * bw, 30 * bw, 60001)
    eps = gaussian_profile(b["x"][:, 1], vol, y, bw, area=area)
    assert np.trapz(eps, y) == pytest.approx(vol.sum() / area, rel=1e-10)
    # with the kernel mirrored at the bottom wall and at a top wall, nothing leaks out of [0, top]
    top = b["hi"][1] + 20 * bw
    y = np.linspace(0.0, top, 60001)
    eps = gaussian_profile(b["x"][:, 1], vol, y, bw, area=area, mirror=(0.0, top))
    assert np.trapz(eps, y) == pytest.approx(vol.sum() / area, rel=1e-8)
    # inside the bed it is a solid fraction like 0.6
    assert 0.45 < gaussian_profile(b["x"][:, 1], vol, [3 * D], bw, area=area, mirror=(0.0,))[0] < 0.7


def test_mean_profile_of_a_constant_is_that_constant_and_nan_far_away():
    y_p = np.array([0.0, 1e-3])
    prof = gaussian_profile(y_p, 0.6, [0.0, 5e-4, 1.0], 4 * D)
    np.testing.assert_allclose(prof[:2], 0.6, rtol=1e-15)
    assert np.isnan(prof[2])  # exp underflows: no particle weighs in


def test_probability_density_integrates_to_one_and_matches_normal():
    rng = np.random.default_rng(4)
    n = 400_000
    v = rng.normal(0.6, 0.05, n)
    centres, pdf = probability_density(v, 60, range=(0.4, 0.8))
    width = 0.4 / 60
    assert np.sum(pdf * width) == pytest.approx(1.0, rel=1e-12)  # all samples lie in range (4 sigma)
    exact = np.exp(-0.5 * ((centres - 0.6) / 0.05) ** 2) / (0.05 * np.sqrt(2 * np.pi))
    sigma = np.sqrt(exact / (n * width))  # Poisson noise of a bin
    assert np.max(np.abs(pdf - exact) - 5 * sigma) < 0.01 * exact.max()
    # integer data with half-integer edges: the pdf of a Poisson(5) count
    cn = rng.poisson(5.0, n)
    centres, pdf = probability_density(np.append(cn, np.nan), np.arange(-0.5, 20.5))
    pois = np.array([math.exp(-5.0) * 5.0**k / math.factorial(k) for k in range(20)])
    np.testing.assert_allclose(centres, np.arange(20))
    assert np.max(np.abs(pdf - pois)) < 5 * np.sqrt(pois.max() / n)


def test_cn_vs_voronoi_against_loop():
    rng = np.random.default_rng(5)
    phi = rng.uniform(0.0, 0.7, 5000)
    cn = rng.poisson(10 * phi)
    centres, mean, counts = cn_vs_voronoi(cn, phi, 14, range=(0.0, 0.7), return_counts=True)
    edges = np.linspace(0.0, 0.7, 15)
    for k in range(14):
        sel = (phi >= edges[k]) & ((phi < edges[k + 1]) if k < 13 else (phi <= edges[k + 1]))
        assert counts[k] == sel.sum()
        assert mean[k] == pytest.approx(cn[sel].mean(), rel=1e-14)
    np.testing.assert_allclose(centres, 0.5 * (edges[1:] + edges[:-1]))
    c2, m2 = cn_vs_voronoi(cn, phi, [0.8, 0.9])
    assert np.isnan(m2).all()
