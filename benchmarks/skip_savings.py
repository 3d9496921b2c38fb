#!/usr/bin/env python3
"""What each skip of work a scene does not need saves: wall time with the skip against without it.

1. DEM-only scene, no DOLFINx: the seconds a fresh process spends importing the fluid stack (dolfinx, ufl,
   petsc4py, dolfinx_mpc), which a DEM-only run never pays (tests/fesed/test_fesed_no_dolfinx.py);
   against the import of fesed's DEM side alone.
2. Fluid-only scene, no DEM kernels: the seconds a fresh process spends getting the DEM kernels ready for a
   first step (loading them from Numba's on-disk cache; ``--cold`` also compiles them from scratch into an
   empty cache), which a fluid-only run never pays (tests/skip). Its import of ``fesed.dem`` (the scene
   checks use its contact time) is measured too: that one is paid.
3. Zero friction, no tangential history: a periodic bed settling under gravity, mu = 0, the engine's
   normal-only kernels against the tangential-history path forced on with mu = 0 (bit-equal results,
   tests/skip); time per DEM step.
4. No lift, no velocity gradient at the particles: ``ColumnFluid.at_particles`` and ``ChannelFluid.
   at_particles`` with ``vorticity=False`` (values only) against ``True`` (values and gradients).
5. Structured box mesh, arithmetic location: ``StructuredLocator.locate`` against ``TreeLocator.locate``
   (DOLFINx bounding-box tree) on the same meshes.

Each timing is the best of ``--repeat`` runs after a warm-up. Prints and writes one JSON document
(``--json``, default benchmarks/results/skip_savings.json).

    .venv/bin/python benchmarks/skip_savings.py [--quick] [--cold] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def best(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def subprocess_seconds(code: str, repeat: int, env=None) -> float:
    """Best wall seconds of ``python -c code`` (the code prints its own elapsed time: interpreter start-up
    excluded)."""
    out = []
    for _ in range(repeat):
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=900)
        if r.returncode != 0:
            raise RuntimeError(r.stderr[-2000:])
        out.append(float(r.stdout.strip().splitlines()[-1]))
    return min(out)


TIMED = "import time; t0 = time.perf_counter()\n{body}\nprint(time.perf_counter() - t0)"


def dolfinx_import(repeat: int) -> dict:
    fluid = subprocess_seconds(TIMED.format(body="import dolfinx, ufl, petsc4py, dolfinx_mpc\n"
                                                 "from petsc4py import PETSc"), repeat)
    dem = subprocess_seconds(TIMED.format(body="import fesed.dem, fesed.runs.dem_only"), repeat)
    return {"skip": "DEM-only scene never imports DOLFINx", "with_skip_s": dem, "without_skip_s": dem + fluid,
            "saved_s": fluid, "what": "fresh-process import of dolfinx, ufl, petsc4py, dolfinx_mpc (saved) "
            "on top of fesed.dem + fesed.runs.dem_only (paid)"}


KERNELS = """
import numpy as np
from fesed.dem import DEM, ContactParams, PlaneWall, lattice_positions
import time
t0 = time.perf_counter()
x = lattice_positions((3, 3, 3), spacing=3e-4, origin=(1.5e-4, 3e-4, 1.5e-4))
for mu in (0.4, 0.0):
    for threads in (1, 2):
        dem = DEM(x, 1.35e-4, 2650.0, (0, 0, 0), (9e-4, 2e-3, 9e-4), (True, False, True),
                  contact=ContactParams(20.0, 0.01, mu), dt=1e-6, skin=5e-5,
                  walls=[PlaneWall((0, 0, 0), (0, 1, 0))], gravity=(0, -9.81, 0), threads=threads)
        dem.run(2)
        dem.contacts(); dem.contact_counts()
print(time.perf_counter() - t0)
"""


def dem_kernels(repeat: int, cold: bool) -> dict:
    env = dict(os.environ)
    imp = subprocess_seconds(TIMED.format(body="import fesed.dem"), repeat, env)
    warm = subprocess_seconds("import fesed.dem\n" + KERNELS, repeat, env)
    out = {"skip": "fluid-only scene compiles no DEM kernel", "with_skip_s": 0.0, "without_skip_s": warm,
           "saved_s": warm, "cache": "warm (kernels loaded from the on-disk cache)",
           "import_fesed_dem_s": imp,
           "what": "first DEM steps of a fresh process, both friction paths, 1 and 2 threads, contacts(): "
           "kernel load/compile and first call (saved); the import of fesed.dem (paid)"}
    if cold:
        with tempfile.TemporaryDirectory() as tmp:
            env["NUMBA_CACHE_DIR"] = tmp
            out["cold_compile_s"] = subprocess_seconds("import fesed.dem\n" + KERNELS, 1, env)
    return out


def tangential(repeat: int, quick: bool) -> dict:
    from fesed.dem import DEM, ContactParams, PlaneWall, lattice_positions

    d = 2.7e-4
    counts = (10, 12, 10) if quick else (20, 15, 20)
    x = lattice_positions(counts, spacing=1.05 * d, origin=(0.5 * d, d, 0.5 * d), jitter=0.03 * d, seed=7)
    box = (counts[0] * 1.05 * d, (counts[1] + 4) * 1.05 * d, counts[2] * 1.05 * d)

    def build():
        return DEM(x, 0.5 * d, 2650.0, (0, 0, 0), box, (True, False, True),
                   contact=ContactParams(kn=20.0, restitution=0.01, friction=0.0), dt=2e-6, skin=0.2 * d,
                   walls=[PlaneWall((0, 0, 0), (0, 1, 0))], gravity=(0, -6.1, 0))

    skip = build()
    skip.run(20_000)  # 40 ms: settled into a packed bed, contacts everywhere
    full = build()
    full.set_state(skip.get_state())
    full.tangential = True  # the tangential-history path with mu = 0 (what the skip avoids)
    full._shear = np.zeros((full._nbr.shape[0], 3))
    full._wall_shear = np.zeros((1, full.n, 3))
    steps = 300 if quick else 1000
    t_skip = best(lambda: skip.run(steps), repeat) / steps
    t_full = best(lambda: full.run(steps), repeat) / steps
    same = bool(np.array_equal(skip.x, full.x) and np.array_equal(skip.v, full.v))
    return {"skip": "zero friction skips the tangential history", "particles": int(skip.n),
            "mean_contacts": float(skip.contact_counts().mean()), "with_skip_s": t_skip,
            "without_skip_s": t_full,
            "saved_s": t_full - t_skip, "saved_share": 1.0 - t_skip / t_full, "per": "DEM step",
            "bit_equal": same, "memory_saved_bytes": int(full._shear.nbytes + full._wall_shear.nbytes)}


def lift_gradient(repeat: int, quick: bool) -> dict:
    from fesed.column import ColumnConfig, ColumnSolver
    from fesed.coupling.loop import ChannelFluid, ColumnFluid
    from fesed.fluid import ChannelConfig, FluidConfig
    from fesed.fluid.channel import VANSChannel

    rng = np.random.default_rng(0)
    n = 20_000 if quick else 100_000
    out = {"skip": "no lift skips the velocity gradient at the particles", "particles": n,
           "per": "at_particles call"}
    ccfg = ColumnConfig(H=0.075, n_cells=150, grading=0.0, period=5.0, closure="laminar", dt=0.025)
    col = ColumnFluid(ColumnSolver(ccfg), 1e-4)
    xc = rng.uniform((0, 0, 0), (0.01, 0.075, 0.01), (n, 3))
    hcfg = ChannelConfig(length=0.0374, height=0.075, depth=None, nx=20, ny=40, cell="quadrilateral",
                         grading=10.0, fluid=FluidConfig(dt=0.025))
    ch = VANSChannel(hcfg, eps_f=True, particle_flux=True, force=True)
    chf = ChannelFluid(ch.solver, depth=0.01)
    xh = rng.uniform((0, 0, 0), (0.0374, 0.075, 0.01), (n, 3))
    for name, fluid, x in (("column_P2", col, xc), ("channel_2d_Q2", chf, xh)):
        loc = fluid.locator.locate(x)
        t_skip = best(lambda: fluid.at_particles(loc, vorticity=False), repeat)
        t_full = best(lambda: fluid.at_particles(loc, vorticity=True), repeat)
        out[name] = {"with_skip_s": t_skip, "without_skip_s": t_full, "saved_s": t_full - t_skip,
                     "saved_share": 1.0 - t_skip / t_full}
    return out


def structured_locate(repeat: int, quick: bool) -> dict:
    from mpi4py import MPI

    from fesed.column.mesh import graded_interval
    from fesed.fluid import ChannelConfig
    from fesed.fluid.mesh import build_channel
    from fesed.coupling.locate import StructuredLocator, TreeLocator, locator_for_domain

    rng = np.random.default_rng(0)
    n = 20_000 if quick else 100_000
    out = {"skip": "a structured box mesh takes the arithmetic location path", "particles": n,
           "per": "locate call"}
    cases = []
    column_mesh = graded_interval(MPI.COMM_WORLD, 0.075, 150, 2.0)[0]
    cases.append(("column_150_graded", column_mesh, (1,), (0.01, 0.075, 0.01), None))
    for cell, depth, dims in (("quadrilateral", None, (80, 120, 1)), ("hexahedron", 0.0216, (20, 40, 20))):
        cfg = ChannelConfig(length=0.0374, height=0.075, depth=depth, nx=dims[0], ny=dims[1], nz=dims[2],
                            cell=cell, grading=10.0, forcing=None, start="rest")
        dom = build_channel(cfg)
        name = f"channel_{cell}_{dims[0]}x{dims[1]}" + (f"x{dims[2]}" if depth else "")
        cases.append((name, dom.mesh, None, (0.0374, 0.075, depth or 0.01), dom))
    for name, msh, axes, hi, dom in cases:
        x = rng.uniform((0, 0, 0), hi, (n, 3))
        fast = locator_for_domain(dom) if dom is not None else StructuredLocator(msh, axes=axes)
        periodic = tuple(p.axis for p in dom.periodic) if dom is not None else None
        tree = TreeLocator(msh, periodic=periodic, axes=axes, mesh_data=fast.mesh_data)
        assert isinstance(fast, StructuredLocator)
        a, b = fast.locate(x), tree.locate(x)
        differ = a.cells != b.cells
        t_skip = best(lambda: fast.locate(x), repeat)
        t_full = best(lambda: tree.locate(x), repeat)
        out[name] = {"with_skip_s": t_skip, "without_skip_s": t_full, "saved_s": t_full - t_skip,
                     "speed_up": t_full / t_skip, "cells_differ": int(differ.sum()),
                     # points near a facet the tree does not find (cell -1) while the lattice does
                     "tree_missed": int(np.count_nonzero(differ & (b.cells < 0) & (a.cells >= 0)))}
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--cold", action="store_true", help="also compile the DEM kernels into an empty cache")
    ap.add_argument("--repeat", type=int, default=None)
    ap.add_argument("--json", default=str(RESULTS / "skip_savings.json"))
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    import numba

    numba.set_num_threads(1)
    repeat = args.repeat or (2 if args.quick else 3)
    t0 = time.perf_counter()
    many = 2 * repeat + 1  # the millisecond timings: more repeats against the noise of a shared machine
    rows = {"dolfinx_import": dolfinx_import(repeat), "dem_kernels": dem_kernels(repeat, args.cold),
            "tangential_history": tangential(repeat, args.quick),
            "lift_gradient": lift_gradient(many, args.quick),
            "structured_locate": structured_locate(many, args.quick)}
    out = {"benchmark": "skip_savings", "quick": args.quick, "machine": platform.machine(),
           "python": platform.python_version(), "numba_threads": 1, "repeat": repeat,
           "wall_s": time.perf_counter() - t0, "skips": rows}
    text = json.dumps(out, indent=1)
    print(text)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(text + "\n")
    return out


if __name__ == "__main__":
    main()
