"""What the two 3D/2D channel solvers share (:class:`~fesed.fluid.solver.VANSSolver` and
:class:`~fesed.fluid.fractional_step.FractionalStepSolver`): coefficient fields, the time loop, timers,
the cell Courant number, the checkpoint's partition key and rank checks, the output fields.

A solver using it has ``domain``, ``config`` (with ``dt`` and ``eps_degree``), ``comm``, ``dim``, ``u``,
``p``, ``V``, ``Q``, ``eps_f``, ``k_sgs``, ``t``, ``timings`` and a ``step()``.
"""
from __future__ import annotations

import time
import zlib
from typing import Callable

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import ufl
from dolfinx import fem

from fesed import dolfinx_compat as compat


class SolverCommon:
    """Mixin of the channel solvers (module docstring)."""

    def _field(self, spec, shape: str, value: float, name: str):
        """None/False -> None; True -> a new Function (value); a Function or UFL expression -> itself."""
        if spec is None or spec is False:
            return None
        if spec is True:
            space = compat.lagrange_space(self.domain.mesh, self.config.eps_degree, shape)
            f = fem.Function(space, name=name)
            f.x.array[:] = value
            return f
        return spec

    def _set_initial_velocity(self, u0, p0, u_prev) -> None:
        """u and p at t0 from u0 / p0 (callable x -> values, Function, or None: zero), u_n = u, and u_nm1 =
        u_prev (u(t0 - dt)) or u."""
        for target, src in ((self.u, u0), (self.p, p0)):
            if src is None:
                target.x.array[:] = 0.0
            else:
                target.interpolate(src)
            target.x.scatter_forward()
        self.u_n.x.array[:] = self.u.x.array
        if u_prev is not None:
            self.u_nm1.interpolate(u_prev)
            self.u_nm1.x.scatter_forward()
        else:
            self.u_nm1.x.array[:] = self.u.x.array

    def _cell_filter_width(self) -> fem.Function:
        """Delta [m] on DG0: delta_coeff |K|^(1/dim), |K| the cell volume (fesed.forms.sgs.filter_width)."""
        D = compat.dg0_space(self.domain.mesh)
        vol = fem.petsc.assemble_vector(fem.form(ufl.TestFunction(D) * ufl.dx))
        vol.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        delta = fem.Function(D, name="Delta")
        delta.x.array[: vol.getLocalSize()] = self.config.sgs.delta_coeff * vol.array ** (1.0 / self.dim)
        delta.x.scatter_forward()
        vol.destroy()
        return delta

    # --- van Driest filter width (SGSConfig.wall_damping = "van-driest") -----------------------------------
    def _setup_wall_damping(self) -> None:
        """Keep the geometric Delta and the cell-midpoint heights above the bed (DG0 dofs sit at the
        midpoints) for :meth:`_damp_filter_width`."""
        if "bed" not in self.domain.markers:
            raise ValueError("SGSConfig.wall_damping = 'van-driest' needs a 'bed' boundary (y = lo_y) to "
                             f"measure heights from; this mesh has {sorted(self.domain.markers)}")
        self._delta_geometric = self.delta.x.array.copy()
        self._delta_height = (self.delta.function_space.tabulate_dof_coordinates()[:, 1]
                              - float(self.domain.lo[1]))

    def _damp_filter_width(self) -> None:
        """Delta = min(Delta_cell, kappa/C_delta y (1 - exp(-y+/A+))) (OpenFOAM's vanDriestDelta; van Driest
        1956; kappa, C_delta, A+ of SGSConfig), y+ with the bed-mean friction velocity of u_n: the SGS
        viscosity vanishes at the bed like the turbulence it models, instead of ~ Delta_cell."""
        cfg = self.config.sgs
        y = self._delta_height
        y_plus = y * self.friction_velocity() / float(self._nu.value)
        damped = cfg.kappa / cfg.C_delta * y * (1.0 - np.exp(-y_plus / cfg.A_plus))
        self.delta.x.array[:] = np.minimum(self._delta_geometric, damped)

    def friction_velocity(self) -> float:
        """sqrt(|tau_bed| / rho) [m/s] from the bed-mean wall shear nu du/dy of u_n; collective."""
        if not hasattr(self, "_bed_shear_forms"):
            if "bed" not in self.domain.markers:
                raise ValueError("friction_velocity: this domain has no 'bed' boundary")
            ds = ufl.Measure("ds", domain=self.domain.mesh, subdomain_data=self.domain.facet_tags)(
                self.domain.markers["bed"])
            self._bed_shear_forms = [fem.form(self._nu * self.u_n[i].dx(1) * ds)
                                     for i in range(self.dim) if i != 1]
            self._bed_area = self.comm.allreduce(fem.assemble_scalar(fem.form(1.0 * ds)), op=MPI.SUM)
        tau = [self.comm.allreduce(fem.assemble_scalar(f), op=MPI.SUM) / self._bed_area
               for f in self._bed_shear_forms]
        return float(np.hypot.reduce(np.abs(tau))) ** 0.5

    def advance(self, t_end: float, callback: Callable | None = None) -> None:
        """Step until t reaches t_end [s] (to within dt / 1000), calling callback(self) after each step."""
        while self.t < t_end - 1e-3 * self.config.dt:
            self.step()
            if callback is not None:
                callback(self)

    def timer(self, name: str):
        """A context manager adding its wall seconds to ``timings[name]``."""
        return _Timer(self.timings, name)

    def _partition_key(self) -> list[int]:
        """This rank's part of the mesh (its cells in input order, its nodes): a state's local arrays fit
        only the partition they were saved on."""
        msh = self.domain.mesh
        cells = np.ascontiguousarray(msh.topology.original_cell_index, dtype=np.int64)
        nodes = np.ascontiguousarray(msh.geometry.x, dtype=np.float64)
        return [int(cells.size), zlib.crc32(cells.tobytes()), zlib.crc32(nodes.tobytes())]

    def _pack_state(self, functions: dict, common: dict) -> dict:
        """The state of get_state: serial {"functions", **common}; under MPI (collective) every rank's
        arrays with its partition key as the list "ranks" on rank 0 (None on the others)."""
        if self.comm.Get_size() == 1:
            return {"functions": functions, **common}
        parts = self.comm.gather({"functions": functions, "partition": self._partition_key()}, root=0)
        return {"ranks": parts, **common}

    def _saved_functions(self, state: dict) -> dict:
        """This rank's arrays in ``state``; ValueError on every rank if the state was saved on another
        number of ranks or another partition of the mesh (collective under MPI)."""
        who = f"{type(self).__name__}.set_state"
        size, ranks = self.comm.Get_size(), state.get("ranks")
        if ranks is None and size == 1:
            return state["functions"]
        if ranks is None:
            raise ValueError(f"{who}: the state was saved by a serial run, this one has {size} MPI ranks; "
                             f"restart it without mpirun")
        if len(ranks) != size:
            raise ValueError(f"{who}: the state was saved on {len(ranks)} MPI rank(s), this run has {size}; "
                             f"restart it with mpirun -n {len(ranks)}")
        part = ranks[self.comm.Get_rank()]
        same = [int(v) for v in part["partition"]] == self._partition_key()
        if not all(self.comm.allgather(same)):
            raise ValueError(f"{who}: the mesh is partitioned otherwise than in the run that saved the state "
                             "(another mesh, partitioner or ghost mode); restart with the same scene and "
                             "rank count")
        return part["functions"]

    def _restore_functions(self, state: dict) -> None:
        """Every state function's local values from ``state`` (get_state's layout); ValueError if the fields
        or their sizes differ from this solver's."""
        who = f"{type(self).__name__}.set_state"
        funcs, saved = self._state_functions(), self._saved_functions(state)
        if set(funcs) != set(saved):
            raise ValueError(f"{who}: the state holds the fields {sorted(saved)}, this solver {sorted(funcs)}; "
                             "build it from the same configuration")
        for name, f in funcs.items():
            if f.x.array.shape != saved[name].shape:
                raise ValueError(f"{who}: {name} has {saved[name].shape[0]} values, this solver "
                                 f"{f.x.array.shape[0]}; build it from the same configuration")
            f.x.array[:] = saved[name]

    def courant_number(self) -> float:
        """max over cells of dt sum_i |u_i| / h_i, u at the cell midpoint, h_i the cell's extent along
        axis i (OpenFOAM's cell Courant number); collective."""
        if not hasattr(self, "_u_cell"):
            self._u_cell = fem.Function(compat.dg0_space(self.domain.mesh, "vector"))
        self._u_cell.interpolate(self.u)
        inv_h, cell_dofs = self._cell_extents()
        u = self._u_cell.x.array.reshape(-1, self.dim)[cell_dofs]
        local = float(np.max(np.sum(np.abs(u) * inv_h, axis=1), initial=0.0)) * self.config.dt
        return self.comm.allreduce(local, op=MPI.MAX)

    def _cell_extents(self) -> tuple[np.ndarray, np.ndarray]:
        """1 / h_i per local cell and axis (h_i its extent along axis i) and each cell's DG0 dof (cached;
        the DG0 dof layout is the same for scalar and blocked spaces)."""
        if not hasattr(self, "_inv_h"):
            msh = self.domain.mesh
            xc = compat.cell_node_coordinates(msh)
            self._inv_h = 1.0 / (xc.max(axis=1) - xc.min(axis=1))
            self._cell_dofs = np.asarray(compat.dg0_space(msh).dofmap.list.array)[: len(xc)]
        return self._inv_h, self._cell_dofs

    @property
    def num_dofs(self) -> int:
        """Global number of velocity + pressure unknowns (before the periodic reduction)."""
        return sum(S.dofmap.index_map.size_global * S.dofmap.index_map_bs for S in (self.V, self.Q))

    def fields(self) -> dict[str, fem.Function]:
        """The output fields: u, p and, where present, eps_f and k_sgs."""
        out = {"u": self.u, "p": self.p}
        if isinstance(self.eps_f, fem.Function):
            out["eps_f"] = self.eps_f
        if self.k_sgs is not None:
            out["k_sgs"] = self.k_sgs
        return out


class _Timer:
    def __init__(self, table: dict[str, float], name: str):
        self.table, self.name = table, name

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.table[self.name] = self.table.get(self.name, 0.0) + time.perf_counter() - self.t0
