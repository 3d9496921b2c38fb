#!/usr/bin/env python3
"""Cost of one CFD-DEM coupling step, split by phase, on a dense bed of >= 5,000 grains (1DV column).

Set-up: sand grains (d = 0.27 mm, rho_s = 2650 kg/m^3) on a jittered simple-cubic lattice ``--layers``
(x, y, z) with 1.05 d between centres (eps_s ~ 0.45 in the bed: a dense, touching bed), resting on the bed
plane of a laminar 1DV water column of height 3 x the bed height (``--cells`` cells), periodic in x and z,
with a small upward inflow ``--q``. Coupling as SediFoam's bedload case: dt_f = 2e-4 s, dt_DEM = 2e-6 s,
n = 100 DEM sub-steps per fluid step; Syamlal-O'Brien drag, pressure gradient and buoyancy; diffusion
averaging with bandwidth 6 d (SediFoam's choice) in the default number of implicit steps.

After ``--warmup`` coupling steps (JIT of every kernel, first contacts), ``--steps`` steps are timed
with the phases of ``CoupledSimulation.timings`` (locate, average, fluid, evaluate, forces, dem). The
``average`` phase is split with the Averager's own timers into ``deposit`` (particle volume, flux and force
onto the FE basis), ``diffusion`` (the implicit diffusion filter, integrals restored) and
``average_other`` (the rest: mass-matrix density, storing into Functions, the eps_s cap). ``fluid`` is the
fluid solve including handing it the averaged fields; ``dem`` the n DEM sub-steps.

Target (issue 4): everything other than the fluid solve and the DEM (locate + deposit + diffusion +
average_other + evaluate + forces) at most 15 % of the step: ``coupling_share`` and ``meets_target``.

Each bed (``--layers``, default 5,200 and 20,800 grains) is timed in ``--repeats`` blocks; the block of
median coupling share is reported. Prints one JSON line and writes it to --json (default benchmarks/results/coupled_step.json).

    .venv/bin/python benchmarks/coupled_step.py [--layers '20,13,20;40,13,40'] [--steps 40] [--threads N]
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import time
from pathlib import Path

import numba
import numpy as np

from fesed.coupling.averaging import AveragingParams
from fesed.closures import FluidForceConfig
from fesed.column import ColumnConfig
from fesed.coupling.build import BedConfig, column_simulation
from fesed.coupling.loop import CouplingConfig
from fesed.dem import ContactParams, lattice_positions

D, RHO_S = 0.27e-3, 2650.0
FLUID_DT, DEM_DT = 2e-4, 2e-6
OVERHEAD = ("locate", "deposit", "diffusion", "average_other", "evaluate", "forces")
ORDER = ("locate", "deposit", "diffusion", "average_other", "fluid", "evaluate", "forces", "dem")


def dense_column(layers, *, cells: int, q: float, threads: int | None, spacing: float = 1.05):
    nx, ny, nz = layers
    s = spacing * D
    H = 3.0 * ny * s
    x = lattice_positions(layers, spacing=s, origin=(0.5 * s, 0.5 * s, 0.5 * s), jitter=0.02 * D, seed=1)
    bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(nx * s, H, nz * s), radius=0.5 * D, density=RHO_S,
                    contact=ContactParams(kn=20.0, restitution=0.1, friction=0.3), dt=DEM_DT)
    column = ColumnConfig(H=H, n_cells=cells, grading=0.0, period=None, dpdx=0.0, dt=FLUID_DT)
    coupling = CouplingConfig(forces=FluidForceConfig(drag="syamlal-obrien", lift=False),
                              averaging=AveragingParams(bandwidth=6.0 * D), threads=threads)
    sim = column_simulation(column, bed, coupling, q=q)
    return sim, {"n_grains": int(len(x)), "layers": list(layers), "spacing_d": spacing, "height_m": H,
                 "area_m2": bed.area, "cells": cells, "bed_eps_s_lattice": float(np.pi / 6 / spacing**3)}


def dense_channel(layers, *, cells: tuple[int, int], threads: int | None, spacing: float = 1.05):
    """The same bed in a closed 2D VANS channel (Q2/Q1 quadrilaterals, periodic in x, fluid at rest);
    the DEM box's z extent is the channel's spanwise depth."""
    from fesed.coupling.build import channel_simulation
    from fesed.fluid import ChannelConfig, FluidConfig

    nx, ny, nz = layers
    s = spacing * D
    L, H, depth = nx * s, 3.0 * ny * s, nz * s
    x = lattice_positions(layers, spacing=s, origin=(0.5 * s, 0.5 * s, 0.5 * s), jitter=0.02 * D, seed=1)
    ch = ChannelConfig(length=L, height=H, depth=None, nx=cells[0], ny=cells[1], cell="quadrilateral",
                       forcing=None, start="rest", fluid=FluidConfig(dt=FLUID_DT))
    bed = BedConfig(x=x, lo=(0.0, 0.0, 0.0), hi=(L, H, depth), radius=0.5 * D, density=RHO_S,
                    contact=ContactParams(kn=20.0, restitution=0.1, friction=0.3), dt=DEM_DT)
    coupling = CouplingConfig(forces=FluidForceConfig(drag="syamlal-obrien", lift=False),
                              averaging=AveragingParams(bandwidth=6.0 * D), threads=threads)
    sim = channel_simulation(ch, bed, coupling)
    return sim, {"n_grains": int(len(x)), "layers": list(layers), "spacing_d": spacing, "height_m": H,
                 "length_m": L, "depth_m": depth, "cells": list(cells),
                 "bed_eps_s_lattice": float(np.pi / 6 / spacing**3)}


def measure(sim, steps: int, warmup: int) -> dict:
    if warmup:
        sim.run(steps=warmup)
    for k in sim.timings:
        sim.timings[k] = 0.0
    avg_t = sim.averager.timings
    avg_t["deposit"] = avg_t["smooth"] = 0.0
    dem0 = sim.dem.nsteps
    t0 = time.perf_counter()
    sim.run(steps=steps)
    wall = time.perf_counter() - t0
    ph = dict(sim.timings)
    split = {"locate": ph["locate"], "deposit": avg_t["deposit"], "diffusion": avg_t["smooth"],
             "average_other": ph["average"] - avg_t["deposit"] - avg_t["smooth"], "fluid": ph["fluid"],
             "evaluate": ph["evaluate"], "forces": ph["forces"], "dem": ph["dem"]}
    total = sum(split.values())
    overhead = sum(split[k] for k in OVERHEAD)
    return {
        "timed_steps": steps,
        "warmup_steps": warmup,
        "substeps": int(sim.substeps),
        "dem_steps": int(sim.dem.nsteps - dem0),
        "wall_s": wall,
        "step_ms": 1e3 * total / steps,
        "phases_ms_per_step": {k: 1e3 * split[k] / steps for k in ORDER},
        "phases_share": {k: split[k] / total for k in ORDER},
        "average_ms_per_step": 1e3 * ph["average"] / steps,
        "coupling_share": overhead / total,
        "coupling_ms_per_step": 1e3 * overhead / steps,
        "target_share": 0.15,
        "meets_target": overhead / total <= 0.15,
        "max_speed_m_s": float(np.max(np.linalg.norm(sim.dem.v, axis=1))),
        "bed_top_m": float(np.max(sim.dem.x[:, 1])),
        "max_eps_s": float(np.max(sim.fields.eps_s.x.array)),
        "n_capped_steps": int(sim.n_capped_steps),
    }


def median_run(case: str, sim, setup: dict, args) -> dict:
    """``args.repeats`` timed blocks one after another; the block of median coupling share, all shares."""
    blocks = [measure(sim, args.steps, args.warmup if k == 0 else 0) for k in range(args.repeats)]
    shares = [b["coupling_share"] for b in blocks]
    res = blocks[int(np.argsort(shares)[len(shares) // 2])]
    return {"case": case, **setup, **res, "coupling_share_blocks": shares,
            "bandwidth_m": sim.averager.params.bandwidth, "averaging_steps": sim.averager.params.steps}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--layers", default="20,13,20;40,13,40",
                    help="beds, ';'-separated, each grains per axis x,y,z (default 5,200 and 20,800 grains)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="timed blocks per bed, one after another; the block of median coupling share is "
                         "reported, all blocks' shares beside it")
    ap.add_argument("--cells", type=int, default=60, help="column cells")
    ap.add_argument("--q", type=float, default=1e-3, help="superficial upward inflow [m/s]")
    ap.add_argument("--steps", type=int, default=40, help="timed coupling steps")
    ap.add_argument("--warmup", type=int, default=3, help="untimed coupling steps first")
    ap.add_argument("--threads", type=int, default=1,
                    help="Numba threads of the coupling kernels (default 1; 0: Numba's setting)")
    ap.add_argument("--channel", default="40,10,13",
                    help="bed of the 2D channel case, grains per axis x,y,z (default 5,200; '' for none)")
    ap.add_argument("--channel-cells", default="40,30", help="channel cells nx,ny")
    ap.add_argument("--json", default=str(Path(__file__).parent / "results" / "coupled_step.json"))
    args = ap.parse_args(argv)
    logging.getLogger().setLevel(logging.WARNING)
    threads = args.threads or None
    runs = []
    for spec in args.layers.split(";"):
        layers = tuple(int(v) for v in spec.split(","))
        sim, setup = dense_column(layers, cells=args.cells, q=args.q, threads=threads)
        runs.append(median_run("1DV column, dense bed", sim, setup, args))
    if args.channel:
        layers = tuple(int(v) for v in args.channel.split(","))
        cells = tuple(int(v) for v in args.channel_cells.split(","))
        sim, setup = dense_channel(layers, cells=cells, threads=threads)
        runs.append(median_run("2D VANS channel, dense bed", sim, setup, args))
    out = {"benchmark": "coupled_step", "d_m": D, "rho_s": RHO_S,
           "fluid_dt_s": FLUID_DT, "dem_dt_s": DEM_DT, "substeps": round(FLUID_DT / DEM_DT),
           "drag": "syamlal-obrien", "inflow_m_s": args.q, "target_share": 0.15,
           "overhead_phases": list(OVERHEAD),
           "meets_target": all(r["meets_target"] for r in runs),
           "runs": runs,
           "numba_threads": numba.get_num_threads(), "coupling_threads": threads,
           "cpu_count": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version(),
           "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    line = json.dumps(out)
    print(line)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
