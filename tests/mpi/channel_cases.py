"""Coupled VANS channel cases of the MPI tests, run as a program (``mpirun -n P python channel_cases.py CASE
OUT [tight]``): the scene's CoupledSimulation (fesed.runs.coupled.build_simulation) with the serial DEM (1
rank) or with the channel mesh and the DEM in the same x slabs (several). The grains are thrown along x at
the start (-0.2 to 0.6 m/s by id) so that they cross the rank boundaries and the periodic x faces both ways,
and give x momentum to the fluid through the drag. "tight": every fluid and averaging sub-solve at
ksp_rtol 1e-13. Rank 0 writes OUT (.npz): the grains sorted by id, the fluid velocity and pressure at their
dofs sorted by dof coordinate, the horizontal profiles of u_x and eps_s, the grain positions before every
step and at the end (sorted by id), and per step the global grain count and the momentum-exchange
residual |rho_f A_t int F_fp dx + sum f_feedback| (all ranks' grains, all cells)."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

TIGHT = 1e-13  # ksp_rtol of every fluid and averaging sub-solve with the argument "tight"
if "tight" in sys.argv[3:]:  # (before fesed.coupling.averaging reads the options database at import)
    for key in ("momentum", "pressure", "correction", "pressure_update", "averaging"):
        PETSc.Options()[f"fesed_{key}_ksp_rtol"] = TIGHT

import ufl  # noqa: E402
from dolfinx import fem  # noqa: E402

from fesed.runs.coupled import build_simulation  # noqa: E402
from fesed.fluid.profiles import dof_height_mean  # noqa: E402
from fesed.parallel import gather_particles  # noqa: E402
from fesed.scene.tables import load_scene  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, when run as a program
from coupled_channel_scene import CHANNEL_2D  # noqa: E402

COMM = MPI.COMM_WORLD


# the same grains in a 3D channel 2 mm deep (hexahedra), z periodic too
CHANNEL_3D = (CHANNEL_2D.replace("depth = 0.0\nnx = 8\nny = 16", "depth = 0.002\nnx = 8\nny = 8\nnz = 2")
              .replace('cell = "quadrilateral"', 'cell = "hexahedron"'))

CASES = {"2d": (CHANNEL_2D, []), "3d": (CHANNEL_3D, ["run.t_end=0.002"]),
         # triangles (two per lattice square): the structured locator's several candidates per lattice cell
         "2d-triangle": (CHANNEL_2D, ['fluid.channel.cell="triangle"', "run.t_end=0.002"])}
STIR = 0.4  # [m/s] grains thrown along x (-0.2 to 0.6 m/s by id)


def dof_values(func):
    """(coordinates (n, 3), values (n, bs)) of a Function's owned dofs on every rank, gathered to rank 0
    and sorted by coordinate (None elsewhere)."""
    V = func.function_space
    owned = V.dofmap.index_map.size_local
    bs = V.dofmap.index_map_bs
    xyz = V.tabulate_dof_coordinates()[:owned]
    vals = np.asarray(func.x.array).reshape(-1, bs)[:owned]
    parts = COMM.gather((xyz, vals), root=0)
    if parts is None:
        return None
    xyz = np.concatenate([p[0] for p in parts])
    vals = np.concatenate([p[1] for p in parts])
    key = np.round(xyz / 1e-9).astype(np.int64)
    order = np.lexsort(key.T[::-1])
    return xyz[order], vals[order]


def main():
    case, out = sys.argv[1], Path(sys.argv[2])
    text, sets = CASES[case]
    path = out.with_suffix(".toml")
    if COMM.rank == 0:
        path.write_text(text)
    COMM.Barrier()
    scene = load_scene(str(path), sets)
    t0 = time.perf_counter()
    sim = build_simulation(scene, comm=COMM if COMM.size > 1 else None)
    setup = time.perf_counter() - t0
    ids = np.asarray(sim.dem.ids, dtype=float)
    sim.dem.v[:, 0] = STIR * (0.5 + np.sin(1.7 * ids + 0.3))  # mostly +x, some -x: both faces of the slabs
    s = sim.fluid.solver
    depth = sim.fluid.depth or 1.0
    forms = [fem.form(s.force[i] * ufl.dx) for i in range(sim.fluid.dim)]
    nsteps = round(scene.run.t_end / sim.fluid.dt)
    residual, counts, scale, history = [], [], [], []
    t0 = time.perf_counter()
    for _ in range(nsteps):
        h = gather_particles(sim.dem, {"x": sim.dem.x})  # (sorted by id, on rank 0)
        if COMM.rank == 0:
            history.append(np.array(h["x"]))
        fb = sim.feedback_force().sum(axis=0)
        fb = COMM.allreduce(fb) if COMM.size > 1 else fb
        sim.step()
        F = np.array([COMM.allreduce(fem.assemble_scalar(f)) for f in forms]) * s.config.rho * depth
        residual.append(float(np.abs(F + fb[: sim.fluid.dim]).max()))
        scale.append(float(np.abs(fb).max()))
        counts.append(COMM.allreduce(sim.dem.n) if COMM.size > 1 else sim.dem.n)
    wall = time.perf_counter() - t0
    owned = COMM.gather(sim.dem.n, root=0)
    g = gather_particles(sim.dem, {"x": sim.dem.x, "v": sim.dem.v, "omega": sim.dem.omega,
                                   "drag": sim.forces.get("drag", np.zeros((sim.dem.n, 3)))})
    u = dof_values(s.u)
    p = dof_values(s.p)
    y, ux = dof_height_mean(s.u)  # (collective)
    ye, eps = dof_height_mean(sim.fields.eps_s)
    migrated = COMM.allreduce(getattr(sim.dem, "migrated", 0))
    momentum, transit = sim.particle_momentum().tolist(), sim.momentum_in_transit.tolist()  # collective
    fluid_momentum = sim.fluid.momentum().tolist()
    eps_total = float(sim.averager.integral(sim.fields.eps_s)[0])
    if COMM.rank == 0:
        info = {"ranks": COMM.size, "wall_s": wall, "setup_s": setup, "steps": nsteps, "counts": counts,
                "migrated": migrated, "max_residual_N": float(max(residual)),
                "max_exchange_N": float(max(scale)), "particle_momentum": momentum,
                "momentum_in_transit": transit, "fluid_momentum": fluid_momentum, "n_outside": sim.n_outside,
                "eps_s_integral": eps_total, "x_cuts": (None if sim.fluid.domain.x_cuts is None
                                                        else sim.fluid.domain.x_cuts.tolist()),
                "dem_cuts": np.asarray(getattr(sim.dem, "cuts", [])).tolist(), "owned": owned}
        history.append(np.array(g["x"]))
        np.savez(out, ids=g["ids"], x=g["x"], v=g["v"], omega=g["omega"], drag=g["drag"], u_xyz=u[0], u=u[1],
                 p_xyz=p[0], p=p[1], y=y, ux=ux, ye=ye, eps_s=eps, history=np.array(history),
                 info=json.dumps(info))


if __name__ == "__main__":
    main()
