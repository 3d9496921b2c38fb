#!/usr/bin/env python3
"""Cost of ``fesed.closures.fluid_forces`` with the default forces, to show that the grain-force registry
(issue 19: the non-drag forces as registry records, called through Python wrappers of their Numba kernels)
does not slow the default path.

Inputs: N random grains (d 0.2-0.5 mm, velocities ~5 cm/s, eps_f 0.4-1, grad p ~100 Pa/m, vorticity ~10 1/s);
forces: the default ``FluidForceConfig()`` (Syamlal-O'Brien drag with K, Saffman lift, pressure gradient,
buoyancy), output arrays reused as in the coupling (``out=`` the previous result). Each N is timed in
``--repeats`` blocks of ``--calls`` calls after a warm-up (JIT); the best block's mean per call is reported,
in microseconds, and per grain in nanoseconds. ``--with-user-force`` adds a registered NumPy force (a constant
push) to show the cost of one more registered force.

Run it on the code before and after a change (``PYTHONPATH=<old tree>``) on the same machine to compare.
Prints one JSON line and writes it to --json (default benchmarks/results/grain_force_registry.json).

    .venv/bin/python benchmarks/grain_force_registry.py [--sizes 100,1000,10000,100000] [--calls 200]
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from fesed.closures import FluidForceConfig, fluid_forces


def grains(n: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return dict(d=rng.uniform(2e-4, 5e-4, n), U_s=rng.normal(0, 0.05, (n, 3)), U_f=rng.normal(0, 0.05, (n, 3)),
                eps_f=rng.uniform(0.4, 1.0, n), grad_p=rng.normal(0, 100.0, (n, 3)),
                grad_p_mean=np.array([-50.0, 0.0, 0.0]), vorticity=rng.normal(0, 10.0, (n, 3)),
                rho_f=1000.0, mu_f=1e-3, rho_s=2650.0)


def time_calls(cfg, inp, calls: int, repeats: int) -> float:
    out = fluid_forces(cfg, **inp, drag_coefficient=True)
    for _ in range(5):
        out = fluid_forces(cfg, **inp, drag_coefficient=True, out=out)
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            out = fluid_forces(cfg, **inp, drag_coefficient=True, out=out)
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="100,1000,10000,100000")
    ap.add_argument("--calls", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--with-user-force", action="store_true")
    ap.add_argument("--json", default=str(Path(__file__).parent / "results" / "grain_force_registry.json"))
    args = ap.parse_args()
    cfg = FluidForceConfig()
    if args.with_user_force:
        from fesed.closures import GrainForce, register_grain_force

        def push(g, c, out):
            out[:] = c[:3]

        register_grain_force(GrainForce("benchmark-push", push, (("f_x", 1e-9), ("f_y", 0.0), ("f_z", 0.0))))
        cfg = FluidForceConfig(grain_forces=("benchmark-push",))
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        inp = grains(n)
        calls = max(5, args.calls * 1000 // max(n, 1000))
        t = time_calls(cfg, inp, calls, args.repeats)
        rows.append({"n": n, "us_per_call": 1e6 * t, "ns_per_grain": 1e9 * t / n, "calls": calls})
    import fesed.closures as fc

    result = {"benchmark": "grain_force_registry", "forces": list(cfg.enabled),
              "registry": hasattr(fc, "GRAIN_FORCES"), "rows": rows, "repeats": args.repeats,
              "machine": platform.node(), "python": platform.python_version()}
    line = json.dumps(result)
    print(line)
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(line + "\n")


if __name__ == "__main__":
    main()
