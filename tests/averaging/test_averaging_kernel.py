"""The diffusion filter (eq. 11) against its analytic kernel.

Eq. (11) run to tau = b^2/4 turns a point source into the heat kernel (4 pi tau)^(-d/2) exp(-r^2/(4 tau)) =
(pi b^2)^(-d/2) exp(-r^2/b^2), a Gaussian of variance 2 tau = b^2/2 per axis (eq. A.2 with b = sqrt(4 tau)).
In a box with zero-flux walls and periodic pairs the exact solution is the product over the axes of 1D
image sums (walls mirror the source, periodic pairs repeat it), which is the reference here.

Tolerances. (1) The second moment is exact for any scheme and step count (the discrete Laplacian of a
lumped P1/Q1 structured mesh maps x^2 to -2 m exactly, and backward Euler and BDF2 integrate its linear
growth in tau exactly): asserted to 1e-6. (2) The L2 error against the kernel has a time part, known in
closed form from the scheme's Fourier symbol (1D test: the FE result matches the time-discrete kernel to
the spatial error, 0.3%, and the Gaussian to the predicted time error), and a spatial part O((h/b)^2);
the resolved cases (b/h = 6-8, 12-16 BDF2 steps: time error <= 1%) are held to the issue's 3%.
Lengths are in units of b.
"""
from __future__ import annotations

from mpi4py import MPI

import numpy as np
import pytest

import dolfinx.mesh as dmesh
from dolfinx import fem

from fesed.coupling.averaging import Averager, AveragingParams, constraint_for_domain
from fesed.fluid.mesh import tag_box_boundaries
from fesed.coupling.locate import make_locator

R_UNIT = (3.0 / (4.0 * np.pi)) ** (1.0 / 3.0)  # radius of a sphere of unit volume


def make_averager(cell: str, n: int, L: float, periodic=(), b: float = 1.0, petsc_options=None, **params):
    """An Averager on [0, L]^d with n cells per axis; periodic: particle axes ('x', 'z')."""
    dim = {"interval": 1, "triangle": 2, "quadrilateral": 2, "tetrahedron": 3, "hexahedron": 3}[cell]
    ct = getattr(dmesh.CellType, cell)
    if dim == 1:
        msh = dmesh.create_interval(MPI.COMM_SELF, n, [0.0, L])
    elif dim == 2:
        msh = dmesh.create_rectangle(MPI.COMM_SELF, [np.zeros(2), np.full(2, L)], [n, n], ct)
    else:
        msh = dmesh.create_box(MPI.COMM_SELF, [np.zeros(3), np.full(3, L)], [n, n, n], ct)
    V = fem.FunctionSpace(msh, ("Lagrange", 1))
    mpc = None
    if periodic:
        lo, hi = np.zeros(3), np.zeros(3)
        hi[:dim] = L
        mpc = constraint_for_domain(V, tag_box_boundaries(msh, lo, hi, periodic=periodic))
    locator = make_locator(msh, periodic=periodic or None)
    return Averager(V, locator, AveragingParams(bandwidth=b, **params), constraint=mpc,
                    transverse_measure=None if dim == 3 else 1.0, petsc_options=petsc_options)


def mesh_axes(dim: int):
    """Particle axes of the mesh coordinates (the 1D mesh is vertical: y)."""
    return {1: (1,), 2: (0, 1), 3: (0, 1, 2)}[dim]


def particle(xm):
    """(1, 3) particle position from mesh coordinates."""
    x = np.zeros((1, 3))
    x[0, list(mesh_axes(len(xm)))] = xm
    return x


def box_kernel(pts, xm, tau, L, periodic_mesh_axes, nimg=3):
    """Exact solution in [0, L]^d from a unit source at xm: per axis, images at walls / periodic copies."""
    out = np.ones(len(pts))
    for a in range(len(xm)):
        s = pts[:, a]
        g = np.zeros(len(pts))
        for k in range(-nimg, nimg + 1):
            if a in periodic_mesh_axes:
                g += _g1(s - xm[a] - k * L, tau)
            else:
                g += _g1(s - xm[a] - 2 * k * L, tau) + _g1(s + xm[a] - 2 * k * L, tau)
        out *= g
    return out


def _g1(z, tau):
    return np.exp(-z * z / (4 * tau)) / np.sqrt(4 * np.pi * tau)


def nodal(avg, f):
    """(dof coordinates (n_owned, d), values, lumped weights counting each periodic dof once)."""
    d = avg.V.mesh.geometry.dim
    x = avg.V.tabulate_dof_coordinates()[: avg.n_owned, :d]
    w = avg.dof_weights
    return x, f.x.array[: avg.n_owned], w


def l2_rel(w, e, g):
    return float(np.sqrt(np.sum(w * (e - g) ** 2) / np.sum(w * g * g)))


@pytest.mark.parametrize("cell", ["interval", "quadrilateral", "triangle", "hexahedron", "tetrahedron"])
@pytest.mark.parametrize("scheme", ["bdf2", "backward-euler"])
def test_averaging_variance_is_b2_over_2_per_axis(cell, scheme):
    # walls 8 b from the source: the moments are those of free space (the time-discrete kernels have
    # exponential tails, so at 4 b the reflected tail would still take 2e-4 off the variance); the
    # identity does not need resolution, so h = b in 2D and 3D
    dim = {"interval": 1, "triangle": 2, "quadrilateral": 2, "tetrahedron": 3, "hexahedron": 3}[cell]
    n, L = (32, 16.0) if dim == 1 else (16, 16.0)
    h = L / n
    X = 0.3                                   # off-node: the deposit adds h^2 X (1 - X) per axis
    xm = np.full(dim, L / 2 + X * h)
    avg = make_averager(cell, n, L, steps=3, scheme=scheme, petsc_options={"ksp_rtol": 1e-12})
    eps = avg.solid_fraction(particle(xm), R_UNIT)
    x, e, w = nodal(avg, eps)
    mass = np.sum(w * e)
    assert mass == pytest.approx(1.0, rel=1e-12)
    for a in range(dim):
        var = np.sum(w * e * (x[:, a] - xm[a]) ** 2) / mass
        assert var == pytest.approx(0.5 + h * h * X * (1 - X), rel=1e-6), f"axis {a}"
        assert np.sum(w * e * (x[:, a] - xm[a])) / mass == pytest.approx(0.0, abs=1e-7)


RESOLVED = [  # cell, n, L, steps, source (fraction of L), periodic
    ("quadrilateral", 24, 3.0, 16, (0.5, 0.5), ()),
    ("triangle", 24, 3.0, 16, (0.5, 0.5), ()),
    ("quadrilateral", 24, 3.0, 16, (0.45, 0.1), ()),          # 0.3 b from the wall y = 0
    ("quadrilateral", 24, 3.0, 16, (0.97, 0.1), ("x",)),      # across the periodic face, near a wall
    ("hexahedron", 18, 3.0, 12, (0.5, 0.5, 0.5), ()),
    ("tetrahedron", 18, 3.0, 12, (0.5, 0.5, 0.5), ()),
    ("hexahedron", 18, 3.0, 16, (0.52, 0.1, 0.5), ()),        # near the wall
    ("hexahedron", 18, 3.0, 12, (0.97, 0.1, 0.02), ("x", "z")),  # periodic corner and a wall
]


@pytest.mark.parametrize("cell,n,L,steps,frac,periodic", RESOLVED)
def test_averaging_single_particle_matches_the_gaussian_kernel(cell, n, L, steps, frac, periodic):
    dim = len(frac)
    avg = make_averager(cell, n, L, periodic=periodic, steps=steps)
    xm = np.array(frac) * L
    eps = avg.solid_fraction(particle(xm), R_UNIT)
    x, e, w = nodal(avg, eps)
    per = [a for a, name in enumerate("xyz"[:dim]) if name in periodic and dim > 1]
    g = box_kernel(x, xm, 0.25, L, per)
    assert l2_rel(w, e, g) < 0.03
    assert np.sum(w * e) == pytest.approx(1.0, rel=1e-12)
    assert e.min() >= -1e-12 * e.max()


def test_averaging_wall_reflects_the_mass():
    # source 0.3 b above the wall y = 0: the field is the Gaussian plus its mirror image (zero flux), which
    # near the wall is about twice the free-space Gaussian; the integral stays exactly the particle volume
    avg = make_averager("quadrilateral", 24, 3.0, steps=16)
    xm = np.array([1.5, 0.3])
    x, e, w = nodal(avg, avg.solid_fraction(particle(xm), R_UNIT))
    mirrored = box_kernel(x, xm, 0.25, 3.0, [])
    free = _g1(x[:, 0] - xm[0], 0.25) * _g1(x[:, 1] - xm[1], 0.25)
    assert l2_rel(w, e, mirrored) < 0.01
    assert l2_rel(w, e, free) > 0.3
    wall = np.abs(x[:, 1]) < 1e-12
    assert np.sum(e[wall] * w[wall]) / np.sum(free[wall] * w[wall]) == pytest.approx(2.0, rel=0.05)
    assert np.sum(w * e) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("scheme,steps", [("bdf2", 4), ("backward-euler", 4), ("bdf2", 8)])
def test_averaging_1d_error_is_the_predicted_time_discretisation_error(scheme, steps):
    # h = b/40: the FE field equals the time-discrete kernel (the inverse Fourier transform of the scheme's
    # amplification (1 + k^2 dtau)^-1 ... applied to a delta) up to the spatial error, so its distance to
    # the Gaussian is the time error predicted by the symbol (BE ~ 1/n, BDF2 ~ 1/n^2)
    L, n = 10.0, 400
    avg = make_averager("interval", n, L, steps=steps, scheme=scheme)
    xm = np.array([L / 2])
    x, e, w = nodal(avg, avg.solid_fraction(particle(xm), R_UNIT))
    gauss = _g1(x[:, 0] - xm[0], 0.25)
    discrete = _time_discrete_kernel(x[:, 0] - xm[0], 0.25, steps, scheme)
    predicted = l2_rel(w, discrete, gauss)
    assert l2_rel(w, e, discrete) < 0.003
    assert l2_rel(w, e, gauss) == pytest.approx(predicted, abs=0.003)
    assert predicted > 0.003  # the time error is resolved by this test (it can fail)


def _time_discrete_kernel(s, tau, steps, scheme, Lf=200.0, nf=2**16):
    """The continuous-space solution of `steps` implicit steps from a unit delta, at offsets s."""
    k = 2 * np.pi * np.fft.fftfreq(nf, d=Lf / nf)
    z = k * k * tau / steps
    u_nm1, u_n = np.ones_like(k), 1.0 / (1.0 + z)
    for _ in range(steps - 1):
        u_nm1, u_n = u_n, (u_n / (1.0 + z) if scheme == "backward-euler" else
                           (2.0 * u_n - 0.5 * u_nm1) / (1.5 + z))
    f = np.fft.fftshift(np.fft.ifft(u_n).real) * nf / Lf
    grid = (np.arange(nf) - nf // 2) * (Lf / nf)
    return np.interp(s, grid, f)


def test_averaging_periodic_wrap_conserves_and_is_symmetric():
    # quadrilaterals periodic in x, L = 4 b: a particle on the periodic face x = 0 gives a field symmetric
    # about it, f(x, y) = f(L - x, y); one at x = -d (outside, wrapped) is the one at L - d; mirror of +d
    L, n = 4.0, 32
    avg = make_averager("quadrilateral", n, L, periodic=("x",), steps=8, petsc_options={"ksp_rtol": 1e-12})
    x, _, w = nodal(avg, avg.eps_s)
    order = np.lexsort((x[:, 1], np.round(x[:, 0], 9) % L))
    mirror = np.lexsort((x[:, 1], np.round(L - x[:, 0], 9) % L))
    y0 = 1.5
    on_face = avg.solid_fraction(np.array([[0.0, y0, 0.0]]), R_UNIT).x.array[: avg.n_owned].copy()
    assert np.max(np.abs(on_face[order] - on_face[mirror])) < 1e-9 * on_face.max()
    assert np.sum(w * on_face) == pytest.approx(1.0, rel=1e-12)
    d = 0.37
    left = avg.solid_fraction(np.array([[-d, y0, 0.0]]), R_UNIT).x.array[: avg.n_owned].copy()
    wrapped = avg.solid_fraction(np.array([[L - d, y0, 0.0]]), R_UNIT).x.array[: avg.n_owned].copy()
    right = avg.solid_fraction(np.array([[d, y0, 0.0]]), R_UNIT).x.array[: avg.n_owned].copy()
    assert np.max(np.abs(left - wrapped)) < 1e-12 * left.max()
    assert np.max(np.abs(left[order] - right[mirror])) < 1e-9 * left.max()
