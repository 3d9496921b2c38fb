#!/usr/bin/env python3
"""Strong scaling of the slab-decomposed DEM (fesed.dem.decomposition) from 1 to 2 MPI ranks, with the time
split per phase, and a cost model of the full sheetflow-case1 (256,000 grains) on 64-512 ranks.

The scene is the settling bed of benchmarks/dem_bed.py (LAMMPS bed.in: d = 0.27 mm, kn = 20 N/m, e = 0.01,
mu = 0.4, dt = 2e-6 s, skin 0.2 d, periodic x and z, a wall at y = 0), nx x (ny + 1) x nz grains. The
serial engine first settles it for `--presettle` steps (the lattice has collapsed into a bed by then:
contacts everywhere, grains still moving); from those positions and velocities (contact histories start
from zero) each rank count runs `--warmup` untimed steps and then `--steps` timed ones, `--repeat` times
alternating between the rank counts (the machine is shared). Every count runs under `mpirun -n P` as a
worker process of this script.

Phases per rank, from the engine's timers (seconds in the timed window):
    compute    integrate + force + wall + the list build and history transfer (neighbor - migrate - halo)
    exchange   the per-step ghost exchange (pack, MPI, unpack, periodic images: timer "ghosts") plus the
               halo set-up at rebuilds ("halo")
    migration  wrap, counts check, rebalancing and migration at rebuilds ("migrate")
    sync       the rebuild decision (an Allreduce of the largest displacement every step)
Waiting for a slower (or descheduled) rank appears in exchange and sync. The worker also measures the bare
MPI costs under the same load: an Allreduce of one double and a halo-sized Sendrecv, 2000 times each.

With one rank the serial engine runs; the time loop's two hooks (_must_rebuild, _update_ghosts) are
compared with the loop as it was before them (DEM.run of git HEAD~ ... the last commit without them,
found with `git log -S _must_rebuild`; skipped where git is missing) on the same bed, alternately.

    .venv/bin/python benchmarks/scaling.py                   # 40 x 30 x 20 = 24,800 grains, 3000 steps
    .venv/bin/python benchmarks/scaling.py --nx 20 --steps 1000 --repeat 1

Writes benchmarks/results/scaling.json (and prints a summary). The machine is shared with other users:
the JSON records the load average and the CPU count, and timings from a loaded machine overstate the
waiting phases; read the per-phase split, not the speed-up, as the result.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if (REPO / ".venv").is_dir():
    os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".venv" / "numba-cache"))
sys.path.insert(0, str(REPO / "benchmarks"))

import dem_bed  # noqa: E402  (the bed's constants)

RESULTS = REPO / "benchmarks" / "results" / "scaling.json"
PHASE_KEYS = ("compute", "exchange", "migration", "sync")


# ----------------------------------------------------------------------------------------------- worker
def make_bed(nx, ny, nz, comm, state=None):
    """The bed of dem_bed.py (serial DEM, or distributed over comm), from the lattice or from a saved
    state (npz with x, v, omega)."""
    from fesed.dem import ContactParams, PlaneWall, lattice_positions
    from fesed.dem.decomposition import make_dem

    a = dem_bed.SPACING
    x = lattice_positions(counts=(nx, ny + 1, nz), spacing=a, origin=(0.0, a, 0.0), jitter=dem_bed.JITTER,
                          seed=dem_bed.SEED)
    v = omega = None
    if state is not None:
        saved = np.load(state)
        x, v, omega = saved["x"], saved["v"], saved["omega"]
    return make_dem(x, dem_bed.D / 2, dem_bed.RHO_S, (0.0, 0.0, 0.0), (nx * a, 3 * ny * a, nz * a),
                    (True, False, True), contact=ContactParams(kn=dem_bed.KN, restitution=dem_bed.RESTITUTION,
                                                               friction=dem_bed.FRICTION),
                    dt=dem_bed.DT, skin=dem_bed.SKIN, walls=[PlaneWall((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))],
                    gravity=(0.0, -9.81 * (1.0 - dem_bed.RHO_F / dem_bed.RHO_S), 0.0), v=v, omega=omega,
                    comm=comm)


def presettle(args, path: Path) -> dict:
    """Settle the bed serially for args.presettle steps; save x, v, omega (by id) to path."""
    dem = make_bed(args.nx, args.ny, args.nz, None)
    t0 = time.perf_counter()
    dem.run(args.presettle)
    wall = time.perf_counter() - t0
    np.savez(path, x=dem.x, v=dem.v, omega=dem.omega)
    cn = dem.contact_counts()
    return {"steps": args.presettle, "wall_s": wall, "mean_contacts": float(cn.mean()),
            "bed_top_over_d": float(dem.x[:, 1].max() / dem_bed.D), "max_speed_m_s":
            float(np.linalg.norm(dem.v, axis=1).max())}


def phases(timers: dict) -> dict:
    t = {k: float(timers.get(k, 0.0)) for k in ("integrate", "force", "wall", "neighbor", "ghosts", "migrate",
                                                  "halo", "sync")}
    return {"compute": t["integrate"] + t["force"] + t["wall"] + t["neighbor"] - t["migrate"] - t["halo"],
            "exchange": t["ghosts"] + t["halo"], "migration": t["migrate"], "sync": t["sync"]}


def mpi_micro(comm, dem) -> dict:
    """Bare MPI costs under the current load: Allreduce of one double; Sendrecv of the halo's messages."""
    from mpi4py import MPI

    reps = 2000
    buf = np.zeros(1)
    comm.Barrier()
    t0 = time.perf_counter()
    for _ in range(reps):
        comm.Allreduce(MPI.IN_PLACE, buf, op=MPI.MAX)
    allreduce = (time.perf_counter() - t0) / reps
    send = np.zeros((dem._idx_r.size, 9))
    recv = np.zeros((dem._recv_l.shape[0], 9))
    comm.Barrier()
    t0 = time.perf_counter()
    for _ in range(reps):
        comm.Sendrecv(send, dest=dem._right, recvbuf=recv, source=dem._left)
    sendrecv = (time.perf_counter() - t0) / reps
    return {"allreduce_1_double_s": comm.allreduce(allreduce, op=MPI.MAX),
            "sendrecv_halo_message_s": comm.allreduce(sendrecv, op=MPI.MAX),
            "halo_message_bytes": int(send.nbytes)}


def pack_cost(dem) -> float:
    """Seconds per ghost per step of packing and unpacking the state (no MPI)."""
    from fesed.dem.decomposition import pack_state, unpack_state

    n = max(dem.n, 1)
    idx = np.arange(min(n, 4000), dtype=np.int64)
    buf = np.zeros((idx.size, 9))
    x, v, w = dem._x.copy(), dem._v.copy(), dem._omega.copy()
    pack_state(x, v, w, idx, 0.0, buf)
    unpack_state(buf, x, v, w, 0)
    reps = 200
    t0 = time.perf_counter()
    for _ in range(reps):
        pack_state(x, v, w, idx, 0.0, buf)
        unpack_state(buf, x, v, w, 0)
    return (time.perf_counter() - t0) / reps / max(idx.size, 1)


def worker(args) -> None:
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    dem = make_bed(args.nx, args.ny, args.nz, comm if comm.Get_size() > 1 else None, args.state)
    dem.run(args.warmup)
    for k in dem.timers:
        dem.timers[k] = 0.0
    rebuilds0 = dem.rebuilds
    migrated0 = getattr(dem, "migrated", 0)
    comm.Barrier()
    t0 = time.perf_counter()
    dem.run(args.steps)
    comm.Barrier()
    wall = time.perf_counter() - t0
    per_rank = comm.gather({"particles": int(dem.n), "ghosts": int(dem.ng), "timers": dict(dem.timers),
                            "phases": phases(dem.timers),
                            "migrated": int(getattr(dem, "migrated", 0) - migrated0)})
    micro = mpi_micro(comm, dem) if comm.Get_size() > 1 else None
    pack = pack_cost(dem)
    if comm.Get_rank() == 0:
        out = {"ranks": comm.Get_size(), "particles": int(getattr(dem, "n_global", dem.n)),
               "steps": args.steps,
               "wall_s": wall, "rebuilds": int(dem.rebuilds - rebuilds0), "per_rank": per_rank,
               "mpi_micro": micro, "pack_unpack_s_per_ghost": pack}
        Path(args.out).write_text(json.dumps(out))


# ----------------------------------------------------------------------------------------------- hooks A/B
def reference_run():
    """DEM.run as it was before the MPI hooks (from git), bound as a function, or None."""
    if shutil.which("git") is None:
        return None
    try:
        rev = subprocess.run(["git", "log", "-S", "_must_rebuild", "--format=%H", "--", "dem/engine.py"],
                             cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
        base = f"{rev[-1]}~1" if rev else "HEAD"
        src = subprocess.run(["git", "show", f"{base}:dem/engine.py"], cwd=REPO, capture_output=True,
                             text=True, check=True).stdout
    except (subprocess.CalledProcessError, IndexError):
        return None
    start = src.index("    def run(self, nsteps: int):")
    end = src.index("\n    # ----", start)
    body = "\n".join(line[4:] for line in src[start:end].splitlines())
    import fesed.dem.engine as engine

    ns = dict(vars(engine))
    exec(compile(body, "dem/engine.py@" + base, "exec"), ns)  # noqa: S102 - our own file from git
    return ns["run"], base


def hook_overhead(nx, ny, nz, steps, repeat, state=None) -> dict | None:
    ref = reference_run()
    if ref is None:
        return None
    run_ref, base = ref
    import fesed.dem.engine as engine

    dems = {"hooks": make_bed(nx, ny, nz, None, state), "reference": make_bed(nx, ny, nz, None, state)}
    for d in dems.values():
        d.run(20)
    best = {"hooks": math.inf, "reference": math.inf}
    for _ in range(repeat):
        for name, d in dems.items():
            t0 = time.perf_counter()
            if name == "hooks":
                engine.DEM.run(d, steps)
            else:
                run_ref(d, steps)
            best[name] = min(best[name], (time.perf_counter() - t0) / steps)
    same = bool(np.array_equal(dems["hooks"].x, dems["reference"].x))
    return {"reference": f"DEM.run of {base}", "steps_per_trial": steps, "trials": repeat,
            "best_s_per_step_hooks": best["hooks"], "best_s_per_step_reference": best["reference"],
            "relative_overhead": best["hooks"] / best["reference"] - 1.0, "identical_positions": same}


# ----------------------------------------------------------------------------------------------- model
def sheetflow_model(c_p: float, f_g: float, alpha_local: float, allreduce_local: float, pack: float,
                    rebuild_every: float, migrate_per_rebuild: float) -> dict:
    """Per-step DEM time of sheetflow-case1 (Table 1 of the seed paper) on P ranks from the per-phase costs.

    t_step = c_p (n + f_g g) (1 + 3/sqrt(n))          compute of n owned grains and g ghosts, the slowest rank
           + m alpha + 72 g / B + pack g                 halo: m messages, 72 bytes per ghost, pack/unpack
           + alpha_red ceil(log2 P)                      the rebuild decision
           + t_mig / K                                   migration every K steps
    with n = N / P; the grains fill the lower part of the box uniformly in x and z, so a sub-domain of
    w_x x w_z (x-z pencils; slabs are pencils with P_z = 1) with a halo h = 2 d_max + skin = 1.2 d has
    g = n ((w_x + 2h)(w_z + 2h) / (w_x w_z) - 1) ghosts. Slabs need w_x >= h; pencils (P_x, P_z) are
    chosen for the fewest ghosts with both widths >= h and exchange in two stages (x, then z with the x
    ghosts, as LAMMPS): m = 4. Network constants (alpha = 2 us per message, B = 5 GB/s, alpha_red = 2 us per
    tree level) are typical of an InfiniBand cluster and are assumptions, not measurements; the
    shared-memory values measured here are given alongside.
    """
    N, Lx, Lz, h = 256_000, 139.0, 80.0, 1.2  # grains; lengths in d
    alpha, bw, alpha_red = 2e-6, 5e9, 2e-6
    serial = c_p * N
    rows = []
    for P in (64, 128, 256, 512):
        best, slab = None, None
        for px in range(1, P + 1):
            if P % px:
                continue
            pz = P // px
            wx, wz = Lx / px, Lz / pz
            if wx < h or wz < h:
                continue
            n = N / P
            grow_x = (wx + 2 * h) / wx
            grow_z = (wz + 2 * h) / wz if pz > 1 else 1.0
            g = n * (grow_x * grow_z - 1.0)
            m = 2 if pz == 1 else 4
            compute = c_p * (n + f_g * g) * (1.0 + 3.0 / math.sqrt(n))
            halo = m * alpha + 72.0 * g / bw + pack * g
            sync = alpha_red * math.ceil(math.log2(P))
            mig = migrate_per_rebuild * (n / 12400.0) / rebuild_every
            t = compute + halo + sync + mig
            row = {"ranks": P, "layout": f"{px} x {pz} (x x z)", "subdomain_d": [round(wx, 2), round(wz, 2)],
                   "owned": round(n), "ghosts": round(g), "compute_s": compute, "halo_s": halo,
                   "sync_s": sync,
                   "migration_s": mig, "step_s": t, "speedup": serial / t, "efficiency": serial / t / P,
                   "wave_period_hours": t * 2.5e6 / 3600.0}
            if best is None or t < best["step_s"]:
                best = row
            if pz == 1:
                slab = row
        keys = ("ghosts", "step_s", "efficiency", "wave_period_hours")
        best["slabs_along_x"] = None if slab is None else {k: slab[k] for k in keys}
        rows.append(best)
    return {
        "case": "sheetflow-case1: 256,000 grains, d = 0.27 mm, box 139 d x 278 d x 80 d (Table 1)",
        "formula": sheetflow_model.__doc__.strip(),
        "inputs": {"c_p_s_per_particle_step": c_p, "ghost_cost_factor_f_g": f_g,
                   "network_alpha_s": alpha, "network_bandwidth_B_per_s": bw, "allreduce_alpha_s_per_level":
                   alpha_red, "measured_here_message_s": alpha_local, "measured_here_allreduce_s":
                   allreduce_local, "pack_unpack_s_per_ghost": pack, "rebuild_every_steps": rebuild_every,
                   "migration_s_per_rebuild_per_12400_grains": migrate_per_rebuild},
        "serial_step_s": serial,
        "serial_wave_period_hours": serial * 2.5e6 / 3600.0,
        "rows": rows,
        "reading": ("Slabs along x (what decomposition.py implements) stop at P = Lx / h = 115 ranks "
                    "(139 d / 1.2 d): at 64 ranks a slab is 2.2 d wide and holds more ghosts than grains "
                    "(efficiency about 0.45). Beyond, the cut must also go along z (x-z pencils, not "
                    "implemented). With pencils the DEM keeps the 'efficiency' column: the loss is the "
                    "ghosts' pair work (at 512 ranks a rank owns 500 grains and has 650 ghosts; every "
                    "cross-boundary pair is computed on both sides, newton off) and the imbalance of small "
                    "sub-domains, not the messages (about 20 us per step). Computing each cross pair once "
                    "and returning the force (newton on, one more exchange per step) would halve the ghost "
                    "term; a non-blocking Allreduce of the rebuild decision would hide its latency. One wave "
                    "period (T = 5 s) is 2.5 million DEM steps. The fluid (576,000 cells, DOLFINx) and the "
                    "coupling are not in this model: they are not yet parallel."),
    }


def model_from(res: dict) -> dict | None:
    """sheetflow_model with the inputs measured in ``res`` (the results of 1 and 2 ranks)."""
    one, two = res.get("1"), res.get("2")
    if not one or not two:
        return None
    n1 = one["particles"] * one["steps"]
    c_p = one["phases_max_s"]["compute"] / n1
    # a ghost costs the pair work of a grain (its pairs with owned grains are all computed here) and no
    # integration: f_g = the force share of the serial compute
    t1 = one["per_rank"][0]["timers"]
    f_g = t1["force"] / one["phases_max_s"]["compute"]
    # the same from the 2-rank compute beyond c_p n, per ghost-step (distorted by the machine's load)
    extra = [r["phases"]["compute"] - c_p * r["particles"] * two["steps"] for r in two["per_rank"]]
    ghost_steps = [r["ghosts"] * two["steps"] for r in two["per_rank"]]
    f_two = float(np.mean([e / (c_p * g) for e, g in zip(extra, ghost_steps) if g]))
    micro = two["mpi_micro"]
    mig = max(r["phases"]["migration"] for r in two["per_rank"]) / max(two["rebuilds"], 1)
    model = sheetflow_model(c_p, f_g, micro["sendrecv_halo_message_s"], micro["allreduce_1_double_s"],
                            two["pack_unpack_s_per_ghost"], two["steps"] / max(two["rebuilds"], 1), mig)
    model["inputs"]["ghost_cost_factor_note"] = "force / compute of the serial run"
    model["inputs"]["ghost_cost_factor_from_2_ranks"] = f_two
    model["inputs"]["ghost_cost_factor_from_2_ranks_note"] = (
        "compute of a 2-rank rank beyond c_p n per ghost-step: inflated by time a rank spent descheduled "
        "inside its compute on the loaded machine; not used")
    return model


# ----------------------------------------------------------------------------------------------- driver
def launch(nranks: int, args, tmp: Path) -> dict:
    out = tmp / f"scaling-{nranks}.json"
    cmd = [sys.executable, __file__, "--worker", "--out", str(out), "--nx", str(args.nx),
           "--ny", str(args.ny), "--nz", str(args.nz), "--steps", str(args.steps),
           "--warmup", str(args.warmup), "--state", str(tmp / "state.npz")]
    if nranks > 1:
        cmd = ["mpirun", "-n", str(nranks), "--oversubscribe", *cmd]
    env = dict(os.environ)
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
        env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env.setdefault("OMPI_MCA_mpi_yield_when_idle", "1")
    subprocess.run(cmd, check=True, env=env, cwd=REPO)
    return json.loads(out.read_text())


def summarise(runs: list[dict]) -> dict:
    """The fastest repeat of a rank count, with per-phase max and mean over its ranks."""
    best = min(runs, key=lambda r: r["wall_s"])
    ph = [r["phases"] for r in best["per_rank"]]
    best = dict(best)
    best["phases_max_s"] = {k: max(p[k] for p in ph) for k in PHASE_KEYS}
    best["phases_mean_s"] = {k: sum(p[k] for p in ph) / len(ph) for k in PHASE_KEYS}
    best["other_s"] = best["wall_s"] - sum(best["phases_max_s"].values())
    best["particle_steps_per_s"] = best["particles"] * best["steps"] / best["wall_s"]
    best["walls_of_repeats_s"] = [r["wall_s"] for r in runs]
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nx", type=int, default=40)
    ap.add_argument("--ny", type=int, default=30)
    ap.add_argument("--nz", type=int, default=20)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--presettle", type=int, default=20000)
    ap.add_argument("--state", help=argparse.SUPPRESS)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", default=str(RESULTS))
    ap.add_argument("--model-only", action="store_true",
                    help="recompute the model from the results already in --json (no runs)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return
    if args.model_only:
        path = Path(args.json)
        out = json.loads(path.read_text())
        out["model"] = model_from(out["results"])
        from fesed.output.summary import jsonable

        path.write_text(json.dumps(jsonable(out), indent=2) + "\n")
        report(out, path)
        return
    import tempfile

    load_before = os.getloadavg()
    t_start = time.time()
    runs = {p: [] for p in args.ranks}
    with tempfile.TemporaryDirectory() as tmp:
        pre = presettle(args, Path(tmp) / "state.npz")
        print(f"scaling: pre-settled {pre}", file=sys.stderr, flush=True)
        for rep in range(args.repeat):
            for p in args.ranks:
                r = launch(p, args, Path(tmp))
                runs[p].append(r)
                print(f"scaling: {p} rank(s), repeat {rep + 1}: {r['wall_s']:.2f} s", file=sys.stderr,
                      flush=True)
        hooks = hook_overhead(args.nx, args.ny, args.nz, min(args.steps, 1000), 3, Path(tmp) / "state.npz")
    load_after = os.getloadavg()
    res = {str(p): summarise(r) for p, r in runs.items()}
    one = res.get("1")
    for p, r in res.items():
        if one:
            r["speedup"] = one["wall_s"] / r["wall_s"]
            r["efficiency"] = r["speedup"] / int(p)
    model = model_from(res)
    out = {
        "benchmark": "benchmarks/scaling.py",
        "scene": {"bed": "benchmarks/dem_bed.py (LAMMPS bed.in)", "nx": args.nx, "ny": args.ny, "nz": args.nz,
                  "particles": args.nx * (args.ny + 1) * args.nz, "steps_timed": args.steps,
                  "warmup_steps": args.warmup, "presettle": pre,
                  "phase": "late settling: from the state after the pre-settling, histories from zero"},
        "machine": {"cpus": os.cpu_count(), "loadavg_before": load_before, "loadavg_after": load_after,
                    "note": ("shared machine: other users' processes ran during the benchmark (see the load "
                             "averages); two ranks that step in lock-step lose time whenever either is "
                             "descheduled, which shows as exchange and sync time. Do not read the speed-up "
                             "as that of an idle node.")},
        "started": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(t_start)),
        "results": res,
        "serial_hooks": hooks,
        "model": model,
    }
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    from fesed.output.summary import jsonable

    path.write_text(json.dumps(jsonable(out), indent=2) + "\n")
    report(out, path)


def report(out: dict, path: Path) -> None:
    res, hooks, model = out["results"], out["serial_hooks"], out["model"]
    for p, r in res.items():
        ph = ", ".join(f"{k} {v:.2f}" for k, v in r["phases_max_s"].items())
        print(f"{p} rank(s): {r['wall_s']:.2f} s, {r['particle_steps_per_s']:.3g} particle-steps/s, speed-up "
              f"{r.get('speedup', float('nan')):.2f}; phases (max over ranks, s): {ph}")
    if hooks:
        print(f"serial hooks: {100 * hooks['relative_overhead']:+.2f} % per step against "
              f"{hooks['reference']}")
    if model:
        for row in model["rows"]:
            sl = row["slabs_along_x"]
            sl = (f"; slabs: {1e6 * sl['step_s']:.0f} us/step, efficiency {sl['efficiency']:.2f}" if sl
                  else "; slabs impossible (Lx / P < halo)")
            print(f"model {row['ranks']:4d} ranks ({row['layout']}): {1e6 * row['step_s']:.0f} us/step, "
                  f"efficiency {row['efficiency']:.2f}, {row['wave_period_hours']:.2f} h per wave period{sl}")
    print(f"written to {path}")


if __name__ == "__main__":
    main()
