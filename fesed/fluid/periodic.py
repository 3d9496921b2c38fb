"""Periodic constraints (dolfinx_mpc) and the checks that a domain's boundaries make sense.

All periodic pairs of a domain form one constraint: a slave point on ``x_max`` (or ``z_max``) equals the
point shifted back by the period, and a point on both slave faces (an edge in 3D) maps to the corner
master in one go, so no slave is ever its own master's slave. The checks run before any assembly and
raise ``ValueError`` naming the boundary.
"""

from __future__ import annotations

from mpi4py import MPI

import numpy as np
from scipy.spatial import cKDTree

from fesed import dolfinx_compat as compat
from fesed.fluid.mesh import AXES, FluidDomain

SLAVE_TAG = 1


def periodic_relation(domain: FluidDomain):
    """x -> x shifted from the slave faces to the master faces (x of shape (3, n))."""
    pairs = [(AXES[p.axis], domain.hi[AXES[p.axis]], p.shift) for p in domain.periodic]
    tol = domain.tol

    def relation(x: np.ndarray) -> np.ndarray:
        out = np.array(x, dtype=float, copy=True)
        for axis, hi, shift in pairs:
            on = np.abs(x[axis] - hi) < tol
            out[axis] = np.where(on, x[axis] - shift, x[axis])
        return out

    return relation


def slave_tags(domain: FluidDomain):
    """MeshTags with SLAVE_TAG on the facets of all slave faces."""
    names = [p.slave for p in domain.periodic]
    facets = np.unique(np.concatenate([domain.facets(n) for n in names])) if names else np.empty(0, np.int32)
    return compat.facet_tags(domain.mesh, facets, np.full(len(facets), SLAVE_TAG, dtype=np.int32))


def periodic_constraint(V, domain: FluidDomain, bcs, subspaces=None):
    """A finalised MultiPointConstraint on V: periodicity of ``domain`` on V (or on each of ``subspaces``
    of a mixed V), Dirichlet dofs in ``bcs`` excluded; collective."""
    mpc = compat.multipoint_constraint(V)
    if domain.periodic:
        tags = slave_tags(domain)
        relation = periodic_relation(domain)
        for W in subspaces if subspaces is not None else [V]:
            compat.periodic_topological(mpc, W, tags, SLAVE_TAG, relation, list(bcs))
    mpc.finalize()
    return mpc


def _gather_points(comm: MPI.Comm, pts: np.ndarray) -> np.ndarray:
    parts = comm.allgather(np.ascontiguousarray(pts))
    return np.concatenate(parts) if parts else pts


def check_markers(domain: FluidDomain, required=("bed", "top")) -> None:
    """Raise ValueError unless every exterior facet carries exactly one known marker and every named
    boundary exists, lies on the exterior, and the periodic faces are planes of the bounding box;
    collective."""
    comm, tags = domain.comm, domain.facet_tags
    for name in required:
        if name not in domain.markers:
            raise ValueError(f"boundary '{name}' is missing from the markers {domain.markers}")
    for p in domain.periodic:
        for n in (p.slave, p.master):
            if n not in domain.markers:
                raise ValueError(f"periodic boundary '{n}' is missing from the markers {domain.markers}")
    ext = compat.exterior_facets(domain.mesh)
    n_owned_facets = domain.mesh.topology.index_map(domain.mesh.topology.dim - 1).size_local
    for name, value in domain.markers.items():
        facets = tags.indices[tags.values == value]
        count = comm.allreduce(int(np.sum(facets < n_owned_facets)), op=MPI.SUM)
        if count == 0:
            raise ValueError(f"boundary '{name}' (marker {value}) has no facets")
        interior = comm.allreduce(int(np.sum(~np.isin(facets, ext))), op=MPI.SUM)
        if interior:
            raise ValueError(f"boundary '{name}' (marker {value}): {interior} of its facets are interior "
                             "facets, not on the boundary of the domain")
    known = set(domain.markers.values())
    unknown = set(np.unique(tags.values).tolist()) - known
    unknown = sorted(set().union(*comm.allgather(unknown)))
    if unknown:
        raise ValueError(f"facet tags hold marker values {unknown} that name no boundary; the markers are "
                         f"{domain.markers}")
    untagged = comm.allreduce(int(np.sum(~np.isin(ext[ext < n_owned_facets], tags.indices))), op=MPI.SUM)
    if untagged:
        raise ValueError(f"{untagged} boundary facets carry no marker (markers {domain.markers})")
    tdim = domain.mesh.topology.dim
    for p in domain.periodic:
        axis = AXES[p.axis]
        for n, plane in ((p.slave, domain.hi[axis]), (p.master, domain.lo[axis])):
            mid = compat.compute_midpoints(domain.mesh, tdim - 1, domain.facets(n))
            off = comm.allreduce(float(np.max(np.abs(mid[:, axis] - plane), initial=0.0)), op=MPI.MAX)
            if off > domain.tol:
                raise ValueError(f"periodic boundary '{n}' is not the plane {p.axis} = {plane:.6g} m "
                                 f"(facets up to {off:.3g} m off it)")


def check_periodic(domain: FluidDomain) -> None:
    """Raise ValueError unless each slave facet matches a master facet after the periodic shift (facet
    midpoints compared within the domain tolerance); collective."""
    tdim = domain.mesh.topology.dim
    for p in domain.periodic:
        mid_s = compat.compute_midpoints(domain.mesh, tdim - 1, domain.facets(p.slave))
        mid_m = compat.compute_midpoints(domain.mesh, tdim - 1, domain.facets(p.master))
        axis = AXES[p.axis]
        shifted = mid_s.copy()
        shifted[:, axis] -= p.shift
        all_m = _gather_points(domain.comm, mid_m)
        if len(all_m) == 0:
            raise ValueError(f"periodic boundary '{p.master}' has no facets")
        dist, _ = cKDTree(all_m).query(shifted) if len(shifted) else (np.zeros(0), None)
        bad = domain.comm.allreduce(int(np.sum(dist > 1e3 * domain.tol)), op=MPI.SUM)
        worst = domain.comm.allreduce(float(np.max(dist, initial=0.0)), op=MPI.MAX)
        total = domain.comm.allreduce(len(shifted), op=MPI.SUM)
        if bad:
            raise ValueError(
                f"the mesh is not periodic in {p.axis}: {bad} of {total} facets on '{p.slave}' have no "
                f"partner on '{p.master}' after the shift {p.shift:.6g} m (worst mismatch {worst:.3g} m)")
