#!/usr/bin/env python3
"""Settling-bed benchmark of fesed's DEM against LAMMPS (the engine SediFoam couples to).

Reproduces ../shared/peers/lammps/bed.in: medium sand of the seed paper (d = 0.27 mm, rho_s = 2650 kg/m3,
kn = 20 N/m, e = 0.01, mu = 0.4, dt = 2e-6 s, skin 0.2 d), nx (ny + 1) nz grains on a simple-cubic lattice
of spacing a = 1.1 d starting at y = a, each displaced by a uniform offset of at most 0.05 d per axis
(seed 12345), in a box 0..nx a, 0..3 ny a, 0..nz a, periodic in x and z, frictional plane wall at y = 0,
buoyancy-reduced gravity g (1 - rho_f / rho_s). Phase "settle" runs NSETTLE steps from rest, phase "packed"
NPACKED more on the settled bed; each is timed (time.perf_counter around DEM.run; JIT compilation is done
beforehand on a tiny bed and is not timed). Then, like bed.in, in the slab 5 d < y < 20 d:
solid_fraction = count pi/6 d^3 / (Lx Lz 15 d) and mean_contacts = mean pair contacts (positive overlap)
per grain with centre in the slab.

Where `lmp` is on PATH (and --no-lammps is not given) the same scene is run with LAMMPS through
../shared/peers/lammps/run-bed.sh, after fesed's run (never at the same time, so the timings are fair).

Prints one JSON line (and writes it to --json PATH): throughput in particle-steps per second for both
phases, solid fraction, mean contacts, memory, LAMMPS's figures and the ratios ours / LAMMPS.

Both engines are timed by the wall clock, so on a shared machine a ratio moves with the other jobs' load:
each run records its cpu_share (CPU seconds / wall seconds / threads; LAMMPS: over its whole run), and
--repeat N runs fesed and LAMMPS N times in turn and reports the best throughput of each (best of N),
with every repetition's figures under "repeats".

    .venv/bin/python benchmarks/dem_bed.py                       # default 40 x 30 x 20 = 24,800 grains
    .venv/bin/python benchmarks/dem_bed.py --nx 10 --ny 30 --nz 10 --nsettle 40000 --npacked 5000
    .venv/bin/python benchmarks/dem_bed.py --threads 1 --repeat 3      # best of 3, one thread
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
# As ./run and ./test do: keep Numba's cache in the venv, apart from any cache written while dem/ was
# imported as a top-level `dem` (such a cache cannot be loaded as fesed.dem). Must precede importing numba.
if (REPO / ".venv").is_dir():
    os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".venv" / "numba-cache"))

# Scene constants of bed.in (SI units).
D = 2.7e-4            # grain diameter [m]
RHO_S = 2650.0        # grain density [kg/m3]
RHO_F = 1000.0        # fluid density, for buoyancy-reduced gravity [kg/m3]
KN = 20.0             # normal stiffness [N/m]
RESTITUTION = 0.01
FRICTION = 0.4
DT = 2.0e-6           # [s]
SPACING = 1.1 * D     # lattice constant a [m]
JITTER = 0.05 * D     # [m]
SEED = 12345
SKIN = 0.2 * D        # [m]
SLAB = (5.0 * D, 20.0 * D)   # measurement slab [m]


def shared_dir() -> Path | None:
    """The shared/ folder beside the repository (<repo>/../shared), or None."""
    p = REPO.parent / "shared"
    return p if p.is_dir() else None


def run_bed_script() -> Path | None:
    s = shared_dir()
    p = s / "peers" / "lammps" / "run-bed.sh" if s else None
    return p if p and p.is_file() else None


def make_bed(nx: int, ny: int, nz: int, threads: int = 1):
    """The DEM of bed.in with an nx x (ny + 1) x nz lattice of grains."""
    from fesed.dem import DEM, ContactParams, PlaneWall, lattice_positions

    x = lattice_positions(counts=(nx, ny + 1, nz), spacing=SPACING, origin=(0.0, SPACING, 0.0),
                          jitter=JITTER, seed=SEED)
    n = len(x)
    return DEM(x, radius=np.full(n, D / 2), density=np.full(n, RHO_S),
               lo=(0.0, 0.0, 0.0), hi=(nx * SPACING, 3 * ny * SPACING, nz * SPACING),
               periodic=(True, False, True),
               contact=ContactParams(kn=KN, restitution=RESTITUTION, friction=FRICTION),
               dt=DT, skin=SKIN, walls=[PlaneWall(point=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))],
               gravity=(0.0, -9.81 * (1.0 - RHO_F / RHO_S), 0.0), threads=threads)


def warm_up(threads: int = 1) -> float:
    """Compiles the engine's kernels on a tiny bed (4 x 4 x 4 lattice, 2 steps); returns the seconds it took."""
    t0 = time.perf_counter()
    dem = make_bed(4, 3, 4, threads)
    dem.run(2)
    dem.contact_counts()
    dem.memory_bytes()
    return time.perf_counter() - t0


def measure_bed(dem, lx: float, lz: float) -> dict:
    """Solid fraction and mean pair contacts in the slab 5 d < y < 20 d, as bed.in measures them."""
    from fesed.dem import slab_solid_fraction

    x = np.asarray(dem.x)
    cn = np.asarray(dem.contact_counts())
    inside = (x[:, 1] > SLAB[0]) & (x[:, 1] < SLAB[1])
    return {
        "solid_fraction": slab_solid_fraction(x, np.asarray(dem.radius), SLAB[0], SLAB[1], lx * lz),
        "mean_contacts": float(cn[inside].mean()) if inside.any() else float("nan"),
        "slab_particles": int(inside.sum()),
        "bed_top_over_d": float(x[:, 1].max() / D),   # highest grain centre / d
        "pair_contacts": int(cn.sum()) // 2,
    }


def _timers_delta(before: dict, after: dict) -> dict:
    return {k: float(after[k]) - float(before.get(k, 0.0)) for k in after}


def run_fesed(nx: int, ny: int, nz: int, nsettle: int, npacked: int, threads: int = 1,
              log=sys.stderr) -> dict:
    """Runs the bed with fesed's DEM; returns the result dict (engine "fesed")."""
    jit_s = warm_up(threads)
    print(f"dem_bed: JIT warm-up {jit_s:.1f} s (not timed)", file=log, flush=True)
    dem = make_bed(nx, ny, nz, threads)
    n = len(dem.x)
    phases = {}
    for name, steps in (("settle", nsettle), ("packed", npacked)):
        t_before = dict(dem.timers)
        c0 = time.process_time()
        t0 = time.perf_counter()
        dem.run(steps)
        elapsed = time.perf_counter() - t0
        cpu = time.process_time() - c0
        phases[name] = {"steps": steps, "seconds": elapsed, "cpu_seconds": cpu,
                        "cpu_share": cpu / (elapsed * threads) if elapsed > 0 else None,
                        "timers": _timers_delta(t_before, dict(dem.timers))}
        rate = n * steps / elapsed if elapsed > 0 else float("nan")
        print(f"dem_bed: {name}: {steps} steps of {n} grains in {elapsed:.2f} s = {rate:.4g} "
              "particle-steps/s", file=log, flush=True)
    bed = measure_bed(dem, nx * SPACING, nz * SPACING)
    mem = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in dict(dem.memory_bytes()).items()}
    total = mem.get("total")
    if isinstance(total, (int, float)):
        mem["bytes_per_particle"] = total / n
        mem["bytes_per_contact"] = total / bed["pair_contacts"] if bed["pair_contacts"] else None
    return {
        "engine": "fesed",
        "particles": n,
        "settle_particle_steps_per_s": n * nsettle / phases["settle"]["seconds"] if nsettle else None,
        "packed_particle_steps_per_s": n * npacked / phases["packed"]["seconds"] if npacked else None,
        "solid_fraction": bed["solid_fraction"],
        "mean_contacts": bed["mean_contacts"],
        "threads": threads,
        "memory": mem,
        "scene": {"nx": nx, "ny": ny, "nz": nz, "nsettle": nsettle, "npacked": npacked, "dt": DT,
                  "slab_particles": bed["slab_particles"], "bed_top_over_d": bed["bed_top_over_d"],
                  "pair_contacts": bed["pair_contacts"], "simulated_time_s": float(dem.time)},
        "phases": phases,
        "jit_warmup_s": jit_s,
        "timing_note": "time.perf_counter around DEM.run per phase; JIT compilation done beforehand on a "
                       "tiny bed (jit_warmup_s) and excluded",
    }


def start_lammps(nx: int, ny: int, nz: int, nsettle: int, npacked: int) -> subprocess.Popen | None:
    """Starts run-bed.sh (None where lmp or the script is missing); read it with finish_lammps."""
    script = run_bed_script()
    if shutil.which("lmp") is None or script is None:
        return None
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.Popen(["bash", str(script), str(nsettle), str(npacked), str(nx), str(ny), str(nz)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.started = (time.perf_counter(), usage.ru_utime + usage.ru_stime)  # for finish_lammps's cpu_share
    return proc


def finish_lammps(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate()
    wall = time.perf_counter() - proc.started[0]
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = usage.ru_utime + usage.ru_stime - proc.started[1]  # lmp is reaped by run-bed.sh, so it counts
    if proc.returncode != 0:
        raise RuntimeError(f"run-bed.sh failed ({proc.returncode}):\n{err[-4000:]}")
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if not lines:
        raise RuntimeError(f"run-bed.sh printed no JSON line:\n{out[-4000:]}\n{err[-4000:]}")
    res = json.loads(lines[-1])
    res["cpu_share"] = cpu / wall if wall > 0 else None  # whole run, set-up included (a concurrent run
    return res                                           # of another child of this process would count)


def rel_diff(ours, ref):
    if ours is None or ref is None or not ref:
        return None
    return (ours - ref) / ref


def compare(ours: dict, lammps: dict | None) -> dict:
    """Adds "lammps", the throughput ratios ours / LAMMPS and the relative differences of the physics."""
    res = dict(ours)
    res["lammps"] = lammps
    for phase in ("settle", "packed"):
        key = f"{phase}_particle_steps_per_s"
        res[f"ratio_{phase}"] = (ours[key] / lammps[key]
                                 if lammps and ours.get(key) and lammps.get(key) else None)
    for key in ("solid_fraction", "mean_contacts"):
        res[f"{key}_rel_diff"] = rel_diff(ours.get(key), lammps.get(key)) if lammps else None
    return res


RATES = ("settle_particle_steps_per_s", "packed_particle_steps_per_s")


def _headline(r: dict) -> dict:
    keys = (*RATES, "solid_fraction", "mean_contacts", "threads")
    out = {k: r[k] for k in keys}
    if "phases" in r:
        out["cpu_share"] = {p: v.get("cpu_share") for p, v in r["phases"].items()}
    return out


def best_of(results: list[dict]) -> dict:
    """The first result with each phase's throughput replaced by the best over all (the physics of a
    deterministic engine is the same in every repetition; "phases" stays the first one's)."""
    best = dict(results[0])
    for key in RATES:
        vals = [r[key] for r in results if r.get(key)]
        best[key] = max(vals) if vals else best.get(key)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--nx", type=int, default=40)
    ap.add_argument("--ny", type=int, default=30)
    ap.add_argument("--nz", type=int, default=20)
    ap.add_argument("--nsettle", type=int, default=50000, help="steps of phase settle")
    ap.add_argument("--npacked", type=int, default=10000, help="steps of phase packed")
    ap.add_argument("--threads", default="1,2",
                    help="comma-separated thread counts of fesed's DEM; the first gives the headline figures "
                         "and ratios (LAMMPS: 1 rank), the others are reported under 'by_threads'")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run fesed and LAMMPS this many times in turn; report the best throughput of each")
    ap.add_argument("--json", type=Path, help="also write the JSON result here")
    ap.add_argument("--no-lammps", action="store_true", help="do not run LAMMPS even where lmp exists")
    a = ap.parse_args(argv)

    counts = [int(t) for t in str(a.threads).split(",") if t.strip()]
    reps = []
    for _ in range(max(a.repeat, 1)):
        runs = [run_fesed(a.nx, a.ny, a.nz, a.nsettle, a.npacked, t) for t in counts]
        lammps = None
        if not a.no_lammps:
            proc = start_lammps(a.nx, a.ny, a.nz, a.nsettle, a.npacked)   # after ours: no competing for cores
            if proc is None:
                print("dem_bed: lmp or ../shared/peers/lammps/run-bed.sh not found; no LAMMPS comparison",
                      file=sys.stderr)
            else:
                print("dem_bed: running LAMMPS (run-bed.sh)", file=sys.stderr, flush=True)
                lammps = finish_lammps(proc)
                lammps.setdefault("threads", 1)
        reps.append((runs, lammps))
    runs = [best_of([rep[0][c] for rep in reps]) for c in range(len(counts))]
    lammps = best_of([rep[1] for rep in reps]) if reps[0][1] is not None else None
    ours = runs[0]
    res = compare(ours, lammps)
    res["by_threads"] = {str(r["threads"]): compare(_headline(r), lammps) for r in runs}
    res["best_of"] = len(reps)
    res["repeats"] = [{"by_threads": {str(r["threads"]): compare(_headline(r), lm) for r in rs}, "lammps": lm}
                      for rs, lm in reps]
    line = json.dumps(res, allow_nan=True)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(line + "\n")
    print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
