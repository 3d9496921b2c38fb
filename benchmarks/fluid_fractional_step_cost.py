"""Cost of one step of the fractional-step scheme (fesed.fluid.fractional_step) on the Re_tau = 180 half
channel (pi x 1 x pi/2 in delta, no-slip bed, free-slip top, u_tau = 1, nu = 1/180, body force 1), kEqn:
wall and CPU seconds per step and per dof, dof-steps per second, split by sub-step, over NSTEPS steps after
WARMUP steps. The flow is a wall-law-like profile (15 at the top) with smooth 3D perturbations: the cost,
not the turbulence, is measured (the iteration counts of a turbulent state are reported by
benchmarks/fluid_channel_les.py). One process, or under ``mpirun -n N`` (N cores: the wall time is the
slowest rank's, the CPU time the sum over ranks); run with OMP_NUM_THREADS=1.

    python benchmarks/fluid_fractional_step_cost.py [nx ny nz [cell [sgs [scheme]]]]
    (default 40 30 24 hexahedron keqn fractional-step; scheme ipcs: the P2-P1 VANSSolver, for comparison)

Writes benchmarks/results/fluid_fractional_step_cost[_<tag>][_np<N>].json. CPU time (time.process_time) is
reported beside the wall time because a shared machine's wall time counts the other processes' time
slices (the load average is recorded)."""
from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from fesed.fluid.channel import VANSChannel
from fesed.fluid.config import ChannelConfig, FluidConfig, SchemeConfig, SGSConfig, SteadyForcing

WARMUP, NSTEPS = 10, 50


def u0(x: np.ndarray) -> np.ndarray:
    y = x[1]
    out = np.zeros((3, x.shape[1]))
    out[0] = 15.0 * (1.0 - (1.0 - y) ** 2) + 2.0 * np.sin(4 * x[2]) * np.sin(np.pi * y) * np.cos(2 * x[0])
    out[1] = np.sin(2 * x[0]) * np.sin(np.pi * y) ** 2 * np.cos(4 * x[2])
    out[2] = np.cos(2 * x[0]) * np.sin(np.pi * y)
    return out


def main(argv: list[str]) -> dict:
    nx, ny, nz = (int(a) for a in (argv[:3] or ["40", "30", "24"]))
    cell = argv[3] if len(argv) > 3 else "hexahedron"
    sgs = argv[4] if len(argv) > 4 else "keqn"
    scheme = argv[5] if len(argv) > 5 else "fractional-step"
    warmup, nsteps = (WARMUP, NSTEPS) if scheme == "fractional-step" else (3, 10)
    cfg = ChannelConfig(length=math.pi, height=1.0, depth=math.pi / 2, nx=nx, ny=ny, nz=nz, grading=5.0,
                        cell=cell, forcing=SteadyForcing(1.0), start="rest",
                        fluid=FluidConfig(nu=1 / 180.0, rho=1.0, dt=1.5e-3,
                                          degree=1 if scheme == "fractional-step" else 2,
                                          scheme=SchemeConfig(scheme=scheme),
                                          sgs=SGSConfig(model=sgs)))
    t0 = time.perf_counter()
    s = VANSChannel(cfg).solver
    s.initialize(u0)
    setup = time.perf_counter() - t0
    for _ in range(warmup):
        s.step()
    before = dict(s.timings)
    w0, c0 = time.perf_counter(), time.process_time()
    its = {}
    for _ in range(nsteps):
        s.step()
        for k, v in getattr(s, "iterations", {}).items():
            its[k] = its.get(k, 0) + v
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    comm = s.comm
    wall, cpu = comm.allreduce(wall, op=MPI.MAX), comm.allreduce(cpu, op=MPI.SUM)
    split = {k: (v - before.get(k, 0.0)) / nsteps for k, v in s.timings.items()}
    step = split.pop("step", wall / nsteps)
    split["other"] = step - sum(split.values())
    n = s.num_dofs
    out = {
        "grid": [nx, ny, nz], "cell": cell, "sgs": sgs, "dofs": n, "cores": comm.size, "scheme": scheme,
        "steps": nsteps,
        "warmup_steps": warmup, "setup_s": setup, "courant": s.courant_number(),
        "wall_s_per_step": wall / nsteps, "cpu_s_per_step": cpu / nsteps,
        "wall_s_per_dof_step": wall / nsteps / n, "cpu_s_per_dof_step": cpu / nsteps / n,
        "dof_steps_per_s": n * nsteps / wall, "dof_steps_per_cpu_s": n * nsteps / cpu,
        "dof_steps_per_s_per_core": n * nsteps / wall / comm.size,
        "split_wall_s_per_step": split, "ksp_iterations_per_step": {k: v / nsteps for k, v in its.items()},
        "load_average": os.getloadavg(), "platform": platform.processor() or platform.machine(),
    }
    tag = ("" if argv == [] else "_" + "_".join(argv)) + ("" if comm.size == 1 else f"_np{comm.size}")
    path = Path(__file__).parent / "results" / f"fluid_fractional_step_cost{tag}.json"
    if comm.rank == 0:
        path.write_text(json.dumps(out, indent=1) + "\n")
        print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
