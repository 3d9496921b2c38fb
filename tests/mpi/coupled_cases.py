"""Coupled 1DV-column cases of the MPI tests, run as a program (``mpirun -n P python coupled_cases.py CASE
OUT [shared|replicated] [KEY=VALUE ...]``): the scene's CoupledSimulation with the serial DEM (1 rank) or
the slab-decomposed one (several; the column replicated on every rank, deposits summed over the ranks; the
filter's columns shared out among the ranks, or with "replicated" each rank filtering all of them). Rank 0
writes OUT (.npz): the grains sorted by id, the column's u and eps_s, and per step the momentum-exchange
residual |A int F_fp dy + sum f_feedback,x| (all ranks' grains) and the global grain count."""
from __future__ import annotations

import json
import sys
import time

import numpy as np
import ufl
from dolfinx import fem
from mpi4py import MPI

from fesed.runs.coupled import build_simulation
from fesed.parallel import gather_particles
from fesed.scene.tables import load_scene

COMM = MPI.COMM_WORLD
CASES = {
    # 320 grains fluidized at q = 6 mm/s in a 4.5 d wide periodic column: grains cross the slab boundary;
    # the steps and cells before the scene's defaults changed (test_mpi_coupled's measured figures)
    "fluidized-bed": ("fluidized-bed", ["run.t_end=0.02", "dem.dt=2e-6", "fluid.column.dt=2e-4",
                                        "fluid.column.n_cells=60"]),
    # one grain: one rank owns nothing
    "settling-grain": ("settling-grain", ["run.t_end=0.01"]),
}
STIR = 0.2  # [m/s] the fluidized bed thrown along x at the start (plus a spread by id)


def main():
    case, out = sys.argv[1], sys.argv[2]
    name, sets = CASES[case]
    scene = load_scene(name, sets + sys.argv[4:])
    sim = build_simulation(scene, comm=COMM if COMM.size > 1 else None)
    if len(sys.argv) > 3 and sys.argv[3] == "replicated":  # every rank filters every column itself
        sim.averager.share_filter = False
    if case == "fluidized-bed":  # thrown along x: grains cross the rank boundary and the periodic faces,
        ids = np.asarray(sim.dem.ids, dtype=float)  # and give x momentum to the column through the drag
        sim.dem.v[:, 0] = STIR * (1.0 + 0.2 * np.sin(1.7 * ids))
        sim.dem.v[:, 2] = 0.2 * STIR * np.cos(2.3 * ids)
    col = sim.fluid.solver
    fp = fem.form(col.F_fp * ufl.dx)
    nsteps = round(scene.run.t_end / sim.fluid.dt)
    residual, counts, scale = [], [], []
    t0 = time.perf_counter()
    for _ in range(nsteps):
        fb = sim.feedback_force().sum(axis=0)
        fb = COMM.allreduce(fb) if COMM.size > 1 else fb
        sim.step()
        exchanged = sim.fluid.area * fem.assemble_scalar(fp)  # the column on COMM_SELF: every rank's copy
        residual.append(abs(exchanged + fb[0]))
        scale.append(abs(fb[0]))
        counts.append(COMM.allreduce(sim.dem.n) if COMM.size > 1 else sim.dem.n)
    wall = time.perf_counter() - t0
    g = gather_particles(sim.dem, {"x": sim.dem.x, "v": sim.dem.v, "omega": sim.dem.omega,
                                   "drag": sim.forces.get("drag", np.zeros((sim.dem.n, 3)))})
    # the replicated column must be the same on every rank
    u, eps = col.u.x.array.copy(), sim.fields.eps_s.x.array.copy()
    same = all(np.array_equal(a, u) for a in COMM.allgather(u)) and all(
        np.array_equal(a, eps) for a in COMM.allgather(eps))
    migrated = COMM.allreduce(getattr(sim.dem, "migrated", 0))
    momentum, transit = sim.particle_momentum().tolist(), sim.momentum_in_transit.tolist()  # collective
    if COMM.rank == 0:
        info = {"ranks": COMM.size, "wall_s": wall, "steps": nsteps, "counts": counts, "migrated": migrated,
                "column_same_on_ranks": bool(same), "max_residual_N": float(max(residual)),
                "max_exchange_N": float(max(scale)), "particle_momentum": momentum,
                "momentum_in_transit": transit, "n_outside": sim.n_outside,
                "filter_iterations": int(sim.averager.iterations),
                "filter_s": float(sim.averager.timings["smooth"])}
        np.savez(out, ids=g["ids"], x=g["x"], v=g["v"], omega=g["omega"], drag=g["drag"], u=u, eps_s=eps,
                 info=json.dumps(info))


if __name__ == "__main__":
    main()
