r"""Diffusion-based averaging (eq. 10-11 of the paper; Sun & Xiao 2015): the implicit filter step.

Particle data deposited on the mesh (eq. 10) are the initial condition of the diffusion equation in a
pseudo-time :math:`\tau`,

.. math::

    \partial_\tau \phi = \nabla^2 \phi \quad\text{in } \Omega, \qquad
    \nabla\phi\cdot n = 0 \text{ on walls}, \qquad \phi \text{ periodic on periodic pairs},   \quad (11)

solved to :math:`\tau = b^2/4`. In free space its solution from a point source of unit mass is the
heat kernel :math:`(4\pi\tau)^{-d/2} \exp(-|x|^2/4\tau) = (\pi b^2)^{-d/2}\exp(-|x|^2/b^2)`: a Gaussian
of variance :math:`2\tau = b^2/2` per axis, the kernel of eq. (A.2) with bandwidth :math:`b`.

Weak form, for all v in the (periodic) P1/Q1 space, no boundary term (zero flux through walls),

.. math::

    \int \frac{a_0\phi - a_1\phi^n + a_2\phi^{n-1}}{\Delta\tau}\, v \,dx_m
        + \int \nabla\phi\cdot\nabla v \,dx = 0,

with :math:`(a_0, a_1, a_2) = (1, 1, 0)` for backward Euler and :math:`(3/2, 2, 1/2)` for BDF2. Taking
:math:`v = 1` shows that :math:`\int \phi\,dx_m` is conserved exactly by every step. :math:`dx_m` is the
exact measure (consistent mass) or the vertex rule (lumped mass: for P1 on simplices and Q1 on
parallelogram cells the vertex rule gives the row sums :math:`\int\phi_i\,dx` of the consistent mass
matrix on the diagonal).

Pure UFL: builders take UFL objects and return UFL forms (no PETSc, no assembly). ``fesed.coupling.averaging``
assembles the time-independent parts once and recombines them.
"""

from __future__ import annotations

from typing import Any

import ufl
from ufl import grad, inner

Expr = Any

BACKWARD_EULER = (1.0, 1.0, 0.0)
BDF2 = (1.5, 2.0, 0.5)

# The vertex rule per cell: built in for triangles and tetrahedra, Gauss-Lobatto-Legendre with two points per
# direction (the trapezoidal rule) for intervals, quadrilaterals and hexahedra.
_VERTEX_RULE = {"interval": "GLL", "triangle": "vertex", "tetrahedron": "vertex",
                "quadrilateral": "GLL", "hexahedron": "GLL"}


def vertex_measure(msh) -> ufl.Measure:
    """dx with the vertex quadrature rule of the mesh's cell: the mass form ``u v dx_v`` is the row-sum
    lumped mass matrix of P1/Q1 on affine cells (simplices, parallelograms, parallelepipeds)."""
    rule = _VERTEX_RULE[ufl.domain.as_domain(msh).ufl_cell().cellname()]  # pure UFL: any DOLFINx version
    return ufl.Measure("dx", domain=msh, metadata={"quadrature_rule": rule, "quadrature_degree": 1})


def stiffness(u: Expr, v: Expr, dx: Any = ufl.dx) -> ufl.Form:
    """The Laplacian of eq. (11) in weak form, grad u . grad v dx (no boundary term: zero flux)."""
    return inner(grad(u), grad(v)) * dx


def mass(u: Expr, v: Expr, dx: Any = ufl.dx) -> ufl.Form:
    """u v dx (consistent mass, or lumped with ``dx = vertex_measure(mesh)``)."""
    return inner(u, v) * dx


def lumped_mass(v: Expr, dx: Any = ufl.dx) -> ufl.Form:
    """v dx: the vector of the integrals of the basis functions, i.e. the row sums of the consistent mass
    matrix (the basis is a partition of unity) [m^d]. Dividing a deposited vector by it gives a density
    whose integral equals the deposited total exactly."""
    return v * dx


def diffusion_step(u: Expr, v: Expr, history: tuple[Expr, Expr], dtau: Expr, coeffs, *, dx: Any = ufl.dx,
                   dx_mass: Any = None) -> tuple[ufl.Form, ufl.Form]:
    """(a, L) of one implicit step of eq. (11), scaled by the step dtau:

    a = a0 u v dx_m + dtau grad u . grad v dx,   L = (a1 phi^n - a2 phi^{n-1}) v dx_m.

    Args:
        u, v: trial and test function of the (scalar) filter space.
        history: (phi^n, phi^{n-1}) (the second is ignored when a2 == 0) [field units].
        dtau: pseudo-time step [m^2] (a float or a UFL Constant).
        coeffs: (a0, a1, a2): :data:`BACKWARD_EULER` or :data:`BDF2` (floats or UFL Constants).
        dx: measure of the stiffness term; dx_m (default: dx, consistent mass) that of the mass terms,
            :func:`vertex_measure` for lumped mass.
    """
    dxm = dx if dx_mass is None else dx_mass
    a0, a1, a2 = coeffs
    phi_n, phi_nm1 = history
    a = a0 * mass(u, v, dxm) + dtau * stiffness(u, v, dx)
    rhs = a1 * phi_n if (isinstance(a2, float) and a2 == 0.0) else a1 * phi_n - a2 * phi_nm1
    return a, inner(rhs, v) * dxm
