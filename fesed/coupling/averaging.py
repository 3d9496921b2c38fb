r"""Diffusion-based averaging of particle data into Eulerian fields (eq. 10-11; Sun & Xiao 2015).

Per coupling step, for each particle quantity w_p (volume V_p, volume flux V_p U_p, fluid force f_p):

1. **deposit** (Numba, O(N), the kernels in ``fesed.coupling.deposit``): b_i = sum_p w_p phi_i(x_p), the P1/Q1
   basis functions at the particle centre (``deposit="basis"``), or eq. (10)'s cell average spread over the
   cell's DOFs by int_c phi_i / |c| (``deposit="cell"``). Both are partitions of unity: sum_i b_i = sum_p w_p.
2. **density**: phi = b / (m A_t) with m_i = int phi_i dx the lumped mass (``mass="lumped"``), or
   M phi = b / A_t (``mass="consistent"``). A_t is the measure of the directions the mesh does not resolve:
   the horizontal area of the 1DV column [m^2], the spanwise depth of a 2D mesh [m], 1 in 3D. So
   A_t int phi dx = sum_p w_p exactly (the integral of a P1/Q1 function is sum_i m_i phi_i).
3. **smooth**: ``steps`` implicit steps of eq. (11) to tau = b^2/4 (forms in ``fesed.forms.averaging``),
   backward Euler or BDF2 after a backward-Euler start; zero flux through walls, periodic pairs through a
   dolfinx_mpc constraint. The operators a0 M + dtau K are assembled once (two for BDF2) with their KSPs
   (PETSc prefix ``fesed_averaging_``; the consistent-mass projection ``fesed_averaging_mass_``). A step
   conserves sum_i m_i phi_i up to the KSP residual; that share (~rtol) is given back afterwards in
   proportion to |phi_i| (signs and zeros kept), so the integrals equal the deposited totals to round-off.
4. eps_s is capped at ``cap`` (SediFoam: 0.70), the capped DOFs counted; eps_f = 1 - eps_s.

Accuracy. One particle becomes the Gaussian of eq. (A.2), (pi b^2)^(-d/2) exp(-r^2/b^2), variance b^2/2 per
axis (the second moment is exact for any scheme and step count: both schemes integrate its linear growth
exactly), mirrored at walls. The differences are the time discretisation (L2, a point source in 3D, BDF2:
16% / 5% / 2% / 0.4% for 4 / 6 / 8 / 16 steps; backward Euler only as 1/n) and the spatial error, which
dominates on coupling meshes: 8-19% at b/h = 2.5 (any steps >= 4), 2-4% at b/h = 4 and 2% at b/h = 8 with
8 steps (Q1, measured). Smooth many-particle fields are much more accurate.

1DV. An interval mesh in the vertical, particles located by height (``fesed.coupling.locate`` axes (1,)), A_t the
horizontal area: the deposit is the horizontal average, then the vertical filter; no other code path. On a
structured Q1 box the horizontal average of the 3D result equals the 1DV result (tested).

Vectors have the components ``vector_axes`` (particle axes: (0, 1, 2) in 3D, (0, 1) in 2D, (0,) for the 1DV
streamwise component). ``momentum_source`` is minus the force density over rho_f: A_t int F_fp dx =
-sum_p f_p / rho_f to round-off, the discrete momentum exchange.

Usage, per coupling step (build the Averager once; the Location is the one the interpolation uses)::

    avg = Averager(V_eps, locator, AveragingParams(bandwidth=6 * d),
                   constraint=constraint_for_domain(V_eps, domain))
    loc = locator.locate(x)
    res = avg.average(loc, radius, velocity=v, force=f_fluid_on_particles, rho_f=rho_f)
    transfer(res.eps_f, fluid.eps_f)
    transfer(res.flux, fluid.particle_flux)
    transfer(res.source, fluid.force)
    warnings.capped_dofs += res.n_capped

MPI: collective-safe. Replicated particles (every rank passes all of them): each rank deposits those located
in its owned cells; distributed particles (``Averager.distributed_particles``: each particle on one rank
only, the coupled channel with the slab-decomposed DEM): each rank deposits its own particles in any local
cell, owned or ghost. Either way the ghost rows are summed into their owners, reductions are allreduced;
tested under mpirun -n 2 with the coupled channel (tests/mpi/test_mpi_channel.py: fields equal the serial
ones to solver tolerance). A mesh replicated on every rank with distributed particles (the 1DV column):
``particle_comm``; each rank deposits its own grains, one Allreduce sums the deposits, and the filter's
columns (volume, flux, force, ...) are shared out among the ranks, each filtered on one rank and broadcast:
the replicated result bit for bit, at about 1/P of the filter's cost per rank (1/2 with 3 columns on 2
ranks, the turns rotating between calls).

Threads. No kernel here depends on the thread count: the deposit is a serial loop in particle order and the
filter is PETSc's on the process's own mesh, so ``coupling.threads`` leaves the fields unchanged bit for bit
(tests/coupled/test_coupled_threads.py).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat
from fesed.coupling.deposit import cell_basis_weights, deposit_basis, deposit_cell, expand, fold
from fesed.forms.averaging import BACKWARD_EULER, BDF2, lumped_mass, mass, stiffness
from fesed.coupling.locate import Location
from fesed.coupling.mesh_data import SpaceData
SCHEMES = {"bdf2": BDF2, "backward-euler": BACKWARD_EULER}
PREFIX = "fesed_averaging_"
DEFAULT_OPTIONS = {"ksp_type": "cg", "pc_type": "jacobi", "ksp_rtol": 1e-8, "ksp_atol": 1e-300,
                   "ksp_max_it": 2000}
# Options given on the command line (or set before import) for the averaging prefixes win over everything.
_USER_OPTIONS = {k: v for k, v in PETSc.Options().getAll().items() if k.startswith(PREFIX)}


class AveragingSolveError(RuntimeError):
    """A KSP of the averaging diverged or produced NaN/Inf."""


@dataclass(frozen=True)
class AveragingParams:
    """Parameters of the diffusion-based averaging.

    bandwidth: b [m] (SediFoam: 6 d); the filter runs to tau = b^2/4 [m^2]; 0: no smoothing.
    steps: implicit pseudo-time steps [-].
    scheme: "bdf2" (backward-Euler start, then BDF2, SediFoam's second-order implicit) or "backward-euler".
    cap: upper bound of eps_s [-] (SediFoam: 0.70).
    mass: "lumped" (deposit divided by m; lumped filter) or "consistent" (mass-matrix solves).
    deposit: "basis" (basis functions at the particle centre) or "cell" (eq. 10, cell averages).
    eps_s_min: below this eps_s [-] the particle velocity U_s is 0.
    """

    bandwidth: float
    steps: int = 6
    scheme: str = "bdf2"
    cap: float = 0.70
    mass: str = "lumped"
    deposit: str = "basis"
    eps_s_min: float = 1e-10

    def __post_init__(self):
        checks = [("bandwidth", math.isfinite(self.bandwidth) and self.bandwidth >= 0, ">= 0"),
                  ("steps", isinstance(self.steps, int) and self.steps >= 1, "an integer >= 1"),
                  ("scheme", self.scheme in SCHEMES, f"one of {sorted(SCHEMES)}"),
                  ("cap", 0 < self.cap <= 1, "in (0, 1]"),
                  ("mass", self.mass in ("lumped", "consistent"), "'lumped' or 'consistent'"),
                  ("deposit", self.deposit in ("basis", "cell"), "'basis' or 'cell'"),
                  ("eps_s_min", self.eps_s_min >= 0, ">= 0")]
        for name, ok, what in checks:
            if not ok:
                raise ValueError(f"AveragingParams.{name} = {getattr(self, name)!r}: must be {what}")

    @property
    def tau(self) -> float:
        """Pseudo-time of the filter, b^2/4 [m^2]."""
        return 0.25 * self.bandwidth**2


@dataclass
class AveragedFields:
    """The fields of one coupling step (the Averager's Functions, overwritten by the next call).

    eps_s (capped), eps_f [-]; flux = eps_s U_s [m/s]; U_s [m/s]; force: density of the particle forces
    [N/m^3]; source: -force / rho_f, the fluid's momentum source; n_capped: capped DOFs; capped_volume: solid
    volume the cap removed [m^3]; n_outside: particles in no owned cell (not deposited).
    """

    eps_s: fem.Function
    eps_f: fem.Function
    flux: fem.Function | None = None
    U_s: fem.Function | None = None
    force: fem.Function | None = None
    source: fem.Function | None = None
    n_capped: int = 0
    capped_volume: float = 0.0
    n_outside: int = 0


def constraint_for_domain(V, domain):
    """The periodic constraint of a ``fesed.fluid.mesh.FluidDomain`` on V (no Dirichlet dofs); collective."""
    from fesed.fluid.periodic import periodic_constraint

    return periodic_constraint(V, domain, [])


def _assemble_matrix(a, mpc) -> PETSc.Mat:
    """P^T A P with 1 on the diagonal of slave rows."""
    A = compat.mpc_assemble_matrix(None, fem.form(a), mpc, [], diagval=1.0)
    A.assemble()
    return A


def _assemble_vector(L, mpc) -> PETSc.Vec:
    """P^T b, ghost contributions summed (0 at slaves)."""
    return compat.mpc_assemble_vector(None, fem.form(L), mpc)


class Averager:
    """Deposit + diffusion filter + cap on a P1/Q1 space (see the module docstring); collective.

    Parameters
    ----------
    V: scalar continuous Lagrange space of degree 1 (P1; Q1 on quadrilaterals and hexahedra).
    locator: a ``fesed.coupling.locate`` locator of V's mesh (used where positions, not a Location, are given).
    params: :class:`AveragingParams`.
    V_vector: the vector space (default: V's element with one component per vector axis; it must share
        V's dofmap).
    constraint: a finalised dolfinx_mpc constraint on V (periodic pairs, e.g. :func:`constraint_for_domain`),
        or None.
    transverse_measure: A_t [m^(3-d)]: horizontal area of a 1DV column, spanwise depth of a 2D mesh;
        required for 1D and 2D meshes, 1 in 3D.
    vector_axes: particle axes of the vector components (see the module docstring).
    petsc_options: options of the prefix ``fesed_averaging_`` (keys without it); the command line wins.

    Attributes: ``eps_s, eps_f, flux, U_s, force, source`` (the output Functions; ``beta, beta_U_s``
    those of :meth:`drag_fields`), ``n_capped``,
    ``m`` (int phi_i dx of the owned DOFs, folded onto the periodic masters), ``dof_weights``,
    ``timings`` (seconds per phase, summed; reset freely), ``iterations`` (KSP iterations, summed).
    """

    def __init__(self, V, locator, params: AveragingParams, *, V_vector=None, constraint=None,
                 transverse_measure: float | None = None, vector_axes=None, petsc_options=None):
        t0 = time.perf_counter()
        self.V, self.locator, self.params = V, locator, params
        self.comm = V.mesh.comm
        self.space = sd = SpaceData.from_space(V)
        if sd.degree != 1 or sd.ncomp != 1:
            raise ValueError("the averaging space must be scalar Lagrange of degree 1 (P1/Q1)")
        if locator.mesh_data.num_cells != sd.dofs.shape[0]:
            raise ValueError("the locator belongs to another mesh")
        gdim = V.mesh.geometry.dim
        if transverse_measure is None and gdim < 3:
            raise ValueError(f"a {gdim}D mesh needs transverse_measure (horizontal area or spanwise depth)")
        self.transverse = 1.0 if transverse_measure is None else float(transverse_measure)
        self.vector_axes = tuple({3: (0, 1, 2), 2: (0, 1), 1: (0,)}[gdim] if vector_axes is None
                                 else vector_axes)
        self.V_vector = V_vector if V_vector is not None else compat.vector_space(
            V.mesh, compat.element_family_degree(V)[0], 1, len(self.vector_axes))
        if not (self.V_vector.dofmap.index_map_bs == len(self.vector_axes) and np.array_equal(
                compat.cell_dofs(self.V_vector), compat.cell_dofs(V))):
            raise ValueError("V_vector must be V's element with one component per vector axis")
        self.mpc = constraint if constraint is not None else compat.empty_constraint(V)
        self._slaves, self._offsets, self._masters, self._coeffs = compat.constraint_arrays(self.mpc)
        # work arrays in the constraint's layout: V's local dofs, then the off-rank masters as extra ghosts
        self._work = fem.Function(self.mpc.function_space)
        imap = self.mpc.function_space.dofmap.index_map
        self.n_owned, self.n_local = imap.size_local, imap.size_local + imap.num_ghosts
        self.n_owned_cells = compat.num_owned_cells(V.mesh)
        self._cell_w = (cell_basis_weights(locator.mesh_data, sd) if params.deposit == "cell"
                        else np.zeros((1, 1)))
        self.options = {**DEFAULT_OPTIONS, **(petsc_options or {})}
        self.timings = {"deposit": 0.0, "smooth": 0.0}
        self.iterations = 0
        self.n_capped = 0
        self.eps_s_peak = None
        # a communicator over which the deposits are summed when every rank holds the whole (replicated)
        # mesh and its own particles: the MPI-parallel DEM with the 1DV column (set by the coupling)
        self.particle_comm = None
        self._smooth_calls = 0  # filter calls under particle_comm: whose turn a column is (_column_owners)
        self.share_filter = True  # False: every rank filters every column (the replicated reference)
        # each particle on one rank only, in a local (owned or ghost) cell of the distributed mesh: deposits
        # from ghost cells too (set by the coupling for the slab-partitioned channel)
        self.distributed_particles = False
        self.n_local_cells = compat.num_local_cells(V.mesh)
        self._build_operators()
        names = ("eps_s", "eps_f", "eps_s_U_s", "U_s", "f_p_density", "F_fp")
        self.eps_s, self.eps_f, self.flux, self.U_s, self.force, self.source = (
            fem.Function(V if i < 2 else self.V_vector, name=n) for i, n in enumerate(names))
        self.beta = fem.Function(V, name="beta")                         # drag_fields' [kg/(m^3 s)]
        self.beta_U_s = fem.Function(self.V_vector, name="beta_U_s")     # and [kg/(m^2 s^2)]
        self.timings["setup"] = time.perf_counter() - t0

    def _build_operators(self):
        """m (lumped mass, folded onto masters), A = a0 M + dtau K per scheme coefficient set, KSPs."""
        V, mpc, p = self.V, self.mpc, self.params
        u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
        m = _assemble_vector(lumped_mass(v), mpc)
        self.m = m.array_r[: self.n_owned].copy()
        self._is_slave = np.zeros(self.n_owned, dtype=bool)
        self._is_slave[self._slaves[self._slaves < self.n_owned]] = True
        self.dtau = p.tau / p.steps
        K = _assemble_matrix(stiffness(u, v), mpc)
        if p.mass == "consistent":
            self._M = _assemble_matrix(mass(u, v), mpc)
            self._mass_ksp = self._ksp(self._M, PREFIX + "mass_")
        self._ops = {}
        for coeffs in [BACKWARD_EULER] + ([BDF2] if p.scheme == "bdf2" and p.steps > 1 else []):
            A = K.copy()
            A.scale(self.dtau)
            if p.mass == "lumped":
                d = m.duplicate()
                d.array_w[:] = coeffs[0] * m.array_r
                A.setDiagonal(d, addv=PETSc.InsertMode.ADD_VALUES)
            else:
                A.axpy(coeffs[0], self._M, structure=PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            A.assemble()
            self._ops[coeffs] = (A, self._ksp(A, PREFIX))
        self._b, self._x = m.duplicate(), m.duplicate()

    def _ksp(self, A, prefix):
        """CG on A; options defaults < petsc_options < command line, set for setFromOptions and removed
        again, so that Averagers with other options do not see them."""
        ksp = PETSc.KSP().create(self.comm)
        ksp.setOperators(A)
        ksp.setOptionsPrefix(prefix)
        user = {k[len(prefix):]: v for k, v in _USER_OPTIONS.items()
                if k.startswith(prefix) and (prefix != PREFIX or not k.startswith(PREFIX + "mass_"))}
        merged = {**self.options, **user}
        db = PETSc.Options()
        for k, val in merged.items():
            db[prefix + k] = val
        ksp.setFromOptions()
        for k in merged:
            if prefix + k not in _USER_OPTIONS:
                db.delValue(prefix + k)
        ksp.setInitialGuessNonzero(True)
        return ksp

    @property
    def dof_weights(self) -> np.ndarray:
        """(n_owned,) m with 0 at the periodic slaves: A_t sum_i w_i f_i = A_t int f dx, each DOF once."""
        return np.where(self._is_slave, 0.0, self.m)

    # ---- the phases --------------------------------------------------------------------------------
    def locate(self, x) -> Location:
        """A Location of positions (N, 3) by the locator; a Location is passed through."""
        return x if isinstance(x, Location) else self.locator.locate(x)

    def deposit(self, loc: Location, weights) -> tuple[np.ndarray, np.ndarray]:
        """(b, totals): b (n_owned, ncomp) = sum_p w_p phi_i(x_p), folded onto the periodic masters (0 at
        slaves), ghost rows summed; totals (ncomp,): the deposited sum of w over all ranks; collective."""
        t0 = time.perf_counter()
        w = np.ascontiguousarray(weights, dtype=np.float64)
        w = w[:, None] if w.ndim == 1 else w
        cells = np.ascontiguousarray(loc.cells, dtype=np.int32)
        b = np.zeros((self.n_local, w.shape[1]))
        sd = self.space
        ncells = self.n_local_cells if self.distributed_particles else self.n_owned_cells
        if self.params.deposit == "basis":
            deposit_basis(cells, np.ascontiguousarray(loc.X), w, ncells, sd.tensor, sd.F, sd.P1d,
                          sd.E, sd.C, sd.dofs, b)
        else:
            deposit_cell(cells, w, ncells, self._cell_w, sd.dofs, b)
        inside = (cells >= 0) & (cells < ncells)
        totals = self.comm.allreduce(np.ascontiguousarray(w[inside].T).sum(axis=1), op=MPI.SUM)  # pairwise
        if self.particle_comm is not None:  # replicated mesh: every rank adds the other ranks' particles
            self.particle_comm.Allreduce(MPI.IN_PLACE, b, op=MPI.SUM)
            totals = self.particle_comm.allreduce(totals, op=MPI.SUM)
        fold(b, self._slaves, self._offsets, self._masters, self._coeffs)
        b = self._sum_ghosts(b)
        self.timings["deposit"] += time.perf_counter() - t0
        return b, totals

    def density(self, b: np.ndarray) -> np.ndarray:
        """phi (n_owned, ncomp) with A_t int phi_k dx = sum_i b_ik (0 at slaves); collective."""
        if self.params.mass == "lumped":
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where(self._is_slave[:, None], 0.0, b / (self.m[:, None] * self.transverse))
        return np.column_stack([self._solve(self._mass_ksp, b[:, k] / self.transverse, np.zeros(self.n_owned))
                                for k in range(b.shape[1])])

    def smooth(self, phi: np.ndarray, totals=None) -> np.ndarray:
        """The filter on every column of phi (n_owned, ncomp), in place; with ``totals`` (ncomp,) the
        integrals A_t int phi_k dx are then restored to them exactly (module docstring); collective."""
        t0 = time.perf_counter()
        owner = self._column_owners(phi.shape[1])
        if owner is None:
            for k in range(phi.shape[1]):
                phi[:, k] = self._filter(phi[:, k])
        else:
            self._smooth_shared(phi, owner)
        if totals is not None:
            self._restore_integrals(phi, np.asarray(totals, dtype=float) / self.transverse)
        self.timings["smooth"] += time.perf_counter() - t0
        return phi

    def _filter(self, u0: np.ndarray) -> np.ndarray:
        """``steps`` implicit steps of eq. (11) from u0 (n_owned,)."""
        p = self.params
        u_n = u_nm1 = u0.copy()
        for step in range(p.steps):
            key = BACKWARD_EULER if step == 0 or p.scheme == "backward-euler" else BDF2
            a0, a1, a2 = key
            rhs = a1 * u_n - a2 * u_nm1
            rhs = self.m * rhs if p.mass == "lumped" else self._mass_times(rhs)
            guess = 2.0 * u_n - u_nm1 if step > 0 else u_n      # extrapolated: fewer iterations
            u_nm1, u_n = u_n, self._solve(self._ops[key][1], rhs, guess)
        return u_n

    def _smooth_shared(self, phi: np.ndarray, owner: np.ndarray) -> None:
        """The columns of phi filtered by their owner ranks and exchanged in one allgather; a failed solve
        on any rank raises on every rank (no rank left waiting); the iterations count as in one process."""
        comm, before = self.particle_comm, self.iterations
        mine, failure = {}, None
        for k in np.flatnonzero(owner == comm.Get_rank()):
            try:
                mine[int(k)] = self._filter(phi[:, k])
            except AveragingSolveError as e:
                failure = str(e)
                break
        parts = comm.allgather((failure, mine, self.iterations - before))
        failures = [f for f, _, _ in parts if f]
        if failures:
            raise AveragingSolveError(failures[0])
        for _, columns, _ in parts:
            for k, column in columns.items():
                phi[:, k] = column
        self.iterations = before + sum(n for _, _, n in parts)

    # ---- the fields --------------------------------------------------------------------------------
    def solid_fraction(self, x, radius, out=None) -> fem.Function:
        """eps_s [-] (capped, ``n_capped`` set) of spheres at x ((N, 3) or a Location) with radii [m]
        (scalar or (N,)); ``eps_f`` is set too; collective."""
        loc = self.locate(x)
        self._cap_and_store(self._average(loc, _volumes(radius, len(loc)))[:, 0])
        return transfer(self.eps_s, out)

    def solid_fraction_cells(self, x, radius) -> np.ndarray:
        """Eq. (10): per owned cell, the volume of the particles in it over the cell volume (times A_t) [-],
        unsmoothed and uncapped (a DG0 field's values in cell order)."""
        loc = self.locate(x)
        c = loc.cells
        ok = (c >= 0) & (c < self.n_owned_cells)
        vol = np.bincount(c[ok], weights=_volumes(radius, len(loc))[ok], minlength=self.n_owned_cells)
        return vol / (self.locator.mesh_data.volume[: self.n_owned_cells] * self.transverse)

    def particle_flux(self, x, radius, velocity, out=None) -> fem.Function:
        """eps_s U_s [m/s], the density of V_p U_p (A_t int = sum V_p U_p exactly); collective."""
        loc = self.locate(x)
        vol = _volumes(radius, len(loc))
        self._store(self.flux, self._average(loc, vol[:, None] * self._components(velocity)))
        return transfer(self.flux, out)

    def particle_velocity(self, x, radius, velocity, out=None) -> fem.Function:
        """U_s [m/s] = smoothed V_p U_p / smoothed V_p (uncapped), 0 where eps_s < eps_s_min; collective."""
        loc = self.locate(x)
        vol = _volumes(radius, len(loc))
        phi = self._average(loc, np.column_stack([vol, vol[:, None] * self._components(velocity)]))
        self._velocity_from(phi[:, 0], phi[:, 1:])
        return transfer(self.U_s, out)

    def force_density(self, x, force, out=None) -> fem.Function:
        """The density [N/m^3] of the particle forces f_p (N, 3) [N]: A_t int = sum_p f_p; collective."""
        loc = self.locate(x)
        self._store(self.force, self._average(loc, self._components(force)))
        return transfer(self.force, out)

    def momentum_source(self, x, force, rho_f: float = 1.0, out=None) -> fem.Function:
        """F_fp = -(density of the fluid forces f_p on the particles) / rho_f, the fluid's momentum source:
        A_t int F_fp dx = -sum_p f_p / rho_f to round-off. rho_f = 1: [N/m^3] (the 1DV column's F_fp); the
        fluid density: the VANS solver's F_fp / rho_f [m/s^2]; collective."""
        loc = self.locate(x)
        self._store(self.source, self._average(loc, self._components(force) * (-1.0 / rho_f)))
        return transfer(self.source, out)

    def average(self, x, radius, velocity=None, force=None, rho_f: float | None = None) -> AveragedFields:
        """Every field of a coupling step from one deposit and one filter pass: eps_s and eps_f; with
        ``velocity`` (N, 3) flux and U_s; with ``force`` (fluid forces on the particles, (N, 3)) the force
        density and, given rho_f, the momentum source; collective."""
        loc = self.locate(x)
        vol = _volumes(radius, len(loc))
        nv = len(self.vector_axes)
        cols = [vol[:, None]]
        cols += [vol[:, None] * self._components(velocity)] if velocity is not None else []
        cols += [self._components(force)] if force is not None else []
        phi = self._average(loc, np.hstack(cols))
        res = AveragedFields(self.eps_s, self.eps_f, n_outside=int(np.count_nonzero(loc.cells < 0)))
        j = 1
        if velocity is not None:
            self._store(self.flux, phi[:, j:j + nv])
            self._velocity_from(phi[:, 0], phi[:, j:j + nv])
            res.flux, res.U_s, j = self.flux, self.U_s, j + nv
        if force is not None:
            self._store(self.force, phi[:, j:j + nv])
            res.force = self.force
            if rho_f is not None:
                self._store(self.source, phi[:, j:j + nv] * (-1.0 / rho_f))
                res.source = self.source
        res.capped_volume = self._cap_and_store(phi[:, 0])
        res.n_capped = self.n_capped
        return res

    def drag_fields(self, x, K, U_s) -> tuple[fem.Function, fem.Function]:
        """The semi-implicit drag's fields (fesed.coupling.loop, module docstring) from one deposit and one
        filter pass: beta, the density of the grains' drag coefficients K (N,) [kg/s] ([kg/(m^3 s)]: A_t
        int beta dx = sum_p K_p), and beta U_s, that of K_p U_s,p for the velocities U_s (N, 3) [m/s]
        ([kg/(m^2 s^2)], vector axes), both to round-off. The Averager's Functions ``beta`` and
        ``beta_U_s``, overwritten by the next call; collective."""
        loc = self.locate(x)
        phi = self._average(loc, np.column_stack([K, K[:, None] * self._components(U_s)]))
        self._store(self.beta, phi[:, :1])
        self._store(self.beta_U_s, phi[:, 1:])
        return self.beta, self.beta_U_s

    def integral(self, f: fem.Function) -> np.ndarray:
        """A_t int f_k dx per component, for f on V or V_vector (sum of m_i f_i: exact); collective."""
        bs = f.function_space.dofmap.index_map_bs
        vals = f.x.array[: self.n_owned * bs].reshape(self.n_owned, bs)
        own = self.dof_weights @ vals
        return self.comm.allreduce(own, op=MPI.SUM) * self.transverse

    # ---- helpers -----------------------------------------------------------------------------------
    def _average(self, loc: Location, weights: np.ndarray) -> np.ndarray:
        b, totals = self.deposit(loc, weights)
        phi = self.density(b)
        if self.params.bandwidth > 0:
            self.smooth(phi, totals)
        return phi

    def _column_owners(self, ncomp: int) -> np.ndarray | None:
        """Which rank filters each column when every rank holds the whole (replicated) mesh and the same
        deposit (``particle_comm``, the 1DV column under mpirun): round-robin, starting one rank further at
        every call so that odd column counts even out; None (every column here) otherwise. Each column's
        filter is a solve on this rank's own copy of the mesh, so the result is the replicated one bit for
        bit; the columns are then broadcast (collective)."""
        comm = self.particle_comm
        if comm is None or comm.Get_size() == 1 or self.comm.Get_size() != 1 or not self.share_filter:
            return None
        start, self._smooth_calls = self._smooth_calls, self._smooth_calls + 1
        return (start + np.arange(ncomp)) % comm.Get_size()

    def _components(self, vec) -> np.ndarray:
        vec = np.asarray(vec, dtype=np.float64)
        if vec.ndim != 2 or vec.shape[1] != 3:
            raise ValueError(f"particle vectors must be (N, 3), got {vec.shape}")
        return np.ascontiguousarray(vec[:, list(self.vector_axes)])

    def _solve(self, ksp, rhs: np.ndarray, guess: np.ndarray) -> np.ndarray:
        self._b.array_w[:] = np.where(self._is_slave, 0.0, rhs)
        self._x.array_w[:] = np.where(self._is_slave, 0.0, guess)
        ksp.solve(self._b, self._x)
        self.iterations += ksp.getIterationNumber()
        out = self._x.array_r.copy()
        if ksp.getConvergedReason() < 0 or not np.all(np.isfinite(out)):
            raise AveragingSolveError(f"averaging KSP {ksp.getOptionsPrefix()!r} failed: reason "
                                      f"{ksp.getConvergedReason()}, {ksp.getIterationNumber()} iterations")
        return out

    def _mass_times(self, u: np.ndarray) -> np.ndarray:
        self._x.array_w[:] = np.where(self._is_slave, 0.0, u)
        self._M.mult(self._x, self._b)
        return self._b.array_r.copy()

    def _restore_integrals(self, phi: np.ndarray, targets: np.ndarray) -> None:
        """phi_k += (target_k - int phi_k) |phi_k| / int |phi_k| (a relative change of about rtol)."""
        mw = self.dof_weights
        now = self.comm.allreduce(mw @ phi, op=MPI.SUM)
        absw = self.comm.allreduce(mw @ np.abs(phi), op=MPI.SUM)
        for k in np.flatnonzero(absw > 0):
            phi[:, k] += (targets[k] - now[k]) * np.abs(phi[:, k]) / absw[k]

    def _sum_ghosts(self, b: np.ndarray) -> np.ndarray:
        """The owned rows of b plus the ghost rows of the other ranks (a copy in serial)."""
        if self.comm.size == 1:
            return b[: self.n_owned].copy()
        out = np.empty((self.n_owned, b.shape[1]))
        w = self._work.x
        for k in range(b.shape[1]):
            w.array[:] = b[:, k]
            compat.scatter_reverse_add(self._work)
            out[:, k] = w.array[: self.n_owned]
        return out

    def _store(self, f: fem.Function, phi: np.ndarray) -> None:
        """Owned values phi (n_owned, bs) into f, slaves from their masters (in the constraint's layout,
        which holds the off-rank masters), then f's ghosts updated."""
        bs = f.function_space.dofmap.index_map_bs
        dst = f.x.array[: self.n_owned * bs].reshape(self.n_owned, bs)
        w = self._work.x
        for k in range(bs):
            w.array[: self.n_owned] = phi[:, k]
            w.scatter_forward()
            expand(w.array[:, None], self._slaves, self._offsets, self._masters, self._coeffs)
            dst[:, k] = w.array[: self.n_owned]
        f.x.scatter_forward()

    def _cap_and_store(self, eps: np.ndarray) -> float:
        """eps_s = min(eps, cap), eps_f = 1 - eps_s; n_capped set; returns the volume removed [m^3]."""
        cap = self.params.cap
        over = (eps > cap) & ~self._is_slave
        self.n_capped = int(self.comm.allreduce(int(np.count_nonzero(over)), op=MPI.SUM))
        # (uncapped value, local dof) of this rank's largest eps_s where any was capped (fesed.runs.stability)
        self.eps_s_peak = (float(eps[np.argmax(eps)]), int(np.argmax(eps))) if over.any() else None
        removed = self.comm.allreduce(float(self.m[over] @ (eps[over] - cap)), op=MPI.SUM)
        self._store(self.eps_s, np.minimum(eps, cap)[:, None])
        self.eps_f.x.array[:] = 1.0 - self.eps_s.x.array
        return removed * self.transverse

    def _velocity_from(self, eps: np.ndarray, flux: np.ndarray) -> None:
        ok = eps > self.params.eps_s_min
        self._store(self.U_s, np.where(ok[:, None], flux / np.where(ok, eps, 1.0)[:, None], 0.0))


def transfer(src: fem.Function, out=None):
    """src, or out set to src: copied where out has src's layout (also a scalar out for a one-component
    src, e.g. the 1DV column's F_fp), otherwise interpolated (exact for P1 into P_k: integrals kept)."""
    if out is None:
        return src
    Vs, Vo = src.function_space, out.function_space
    if (out.x.array.shape == src.x.array.shape
            and compat.element_family_degree(Vs) == compat.element_family_degree(Vo)
            and np.array_equal(compat.cell_dofs(Vs), compat.cell_dofs(Vo))):
        out.x.array[:] = src.x.array
    else:
        out.interpolate(src)
    return out


def _volumes(radius, n: int) -> np.ndarray:
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
    return (4.0 / 3.0 * np.pi) * r**3
