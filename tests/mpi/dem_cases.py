"""DEM cases of the MPI tests, run as a program under 1 or more ranks (``mpirun -n P python dem_cases.py CASE
OUT``): the serial engine with one rank, fesed.dem.decomposition.DistributedDEM with more. Rank 0 writes
OUT (.npz): the final per-particle arrays sorted by id plus the case's own checks."""
from __future__ import annotations

import json
import sys
import time

import numpy as np
from mpi4py import MPI

from fesed.dem import ContactParams, PlaneWall, lattice_positions
from fesed.dem.decomposition import make_dem

D = 2.7e-4
RHO = 2650.0
COMM = MPI.COMM_WORLD


def gathered(dem, **arrays):
    """Per-particle arrays sorted by id on rank 0 (the serial engine's rows are its ids' order)."""
    if hasattr(dem, "gather"):
        return dem.gather(arrays)
    order = np.argsort(dem.ids)
    return {"ids": np.asarray(dem.ids)[order], **{k: np.asarray(v)[order] for k, v in arrays.items()}}


def shaken_box(steps=3000):
    """~400 grains in a box periodic along x and z on a frictional floor, packed close (contacts from the
    start, across the rank boundary and the periodic faces), random velocities and spins, polydisperse."""
    rng = np.random.default_rng(7)
    x = lattice_positions((16, 5, 5), 1.05 * D, origin=(0.0, 0.6 * D, 0.0), jitter=0.02 * D, seed=3)
    n = len(x)
    v = rng.normal(0.0, 0.05, (n, 3))
    w = rng.normal(0.0, 0.05 / D, (n, 3))
    r = 0.5 * D * rng.uniform(0.9, 1.1, n)
    dem = make_dem(x, r, RHO, (0.0, 0.0, 0.0), (16 * 1.05 * D, 20 * D, 5 * 1.05 * D), (True, False, True),
                   contact=ContactParams(kn=20.0, restitution=0.3, friction=0.4), dt=1.5e-6, skin=0.1 * D,
                   walls=[PlaneWall((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))], gravity=(0.0, -9.81, 0.0), v=v,
                   omega=w, comm=COMM)
    dem.run(steps)
    return dem, {}


NSAMPLES, SAMPLE_EVERY = 3, 1000


def bed(nx=16, ny=8, nz=16, steps=14000, spacing=1.02, g=30.0, slab=(1.5, 4.5)):
    """A small bed of bed-settle's grains and contact law (d = 0.27 mm, e = 0.01, mu = 0.4, jitter 0.05 d),
    from a lattice of spacing 1.02 d under g = 30 m/s^2 (settled fast: the contacts change by 0.2 % per
    1000 steps after 12,000 steps), on a wall; packing fraction and mean pair contacts in the slab
    1.5 d < y < 4.5 d, averaged over the last NSAMPLES outputs, SAMPLE_EVERY steps apart."""
    a = spacing * D
    x = lattice_positions((nx, ny, nz), a, origin=(0.0, a, 0.0), jitter=0.05 * D, seed=12345)
    lx, lz = nx * a, nz * a
    dem = make_dem(x, D / 2, RHO, (0.0, 0.0, 0.0), (lx, 3 * ny * a, lz), (True, False, True),
                   contact=ContactParams(kn=20.0, restitution=0.01, friction=0.4), dt=2e-6, skin=0.2 * D,
                   walls=[PlaneWall((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))],
                   gravity=(0.0, -g, 0.0), comm=COMM)
    samples = []
    dem.run(steps - (NSAMPLES - 1) * SAMPLE_EVERY)
    for k in range(NSAMPLES):
        if k:
            dem.run(SAMPLE_EVERY)
        g = gathered(dem, counts=dem.contact_counts(), x=dem.x)
        if g is not None:
            ylo, yhi = slab[0] * D, slab[1] * D
            inside = (g["x"][:, 1] > ylo) & (g["x"][:, 1] < yhi)
            phi = float(inside.sum() * np.pi / 6 * D**3 / (lx * lz * (yhi - ylo)))
            samples.append((phi, float(g["counts"][inside].mean()), int(inside.sum()),
                            float(g["x"][:, 1].max() / D)))
    out = {}
    if samples:
        phi, cn, count, top = np.array(samples).T
        out = {"solid_fraction": float(phi.mean()), "mean_contacts": float(cn.mean()),
               "samples": samples, "slab_particles": int(count[-1]), "bed_top_over_d": float(top[-1])}
    return dem, out


def drift(steps=6000):
    """Grains driven along x by a body force of 200 m/s^2 over a frictionless floor (plus gravity): they
    cross the rank boundaries and the periodic faces many times. Contacts are internal and the floor exerts
    no x force, so the total x momentum must be N m g_x t; the count and the ids must never change."""
    rng = np.random.default_rng(11)
    x = lattice_positions((12, 3, 4), 1.15 * D, origin=(0.0, 0.6 * D, 0.0), jitter=0.05 * D, seed=5)
    n = len(x)
    gx = 200.0
    dem = make_dem(x, D / 2, RHO, (0.0, 0.0, 0.0), (12 * 1.15 * D, 10 * D, 4 * 1.15 * D), (True, False, True),
                   contact=ContactParams(kn=20.0, restitution=0.5, friction=0.4, wall_friction=0.0), dt=2e-6,
                   skin=0.1 * D, walls=[PlaneWall((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))],
                   gravity=(gx, -9.81, 0.0), v=rng.normal(0.0, 0.02, (n, 3)), comm=COMM)
    p0 = dem.momentum()
    counts, migrations = [], 0
    owned0 = set(np.asarray(dem.ids).tolist())
    for _ in range(60):
        dem.run(steps // 60)
        g = gathered(dem)  # raises OwnershipError on a lost or doubly owned particle
        if g is not None:
            counts.append(len(g["ids"]))
        now = set(np.asarray(dem.ids).tolist())
        migrations += len(now - owned0)
        owned0 = now
    migrations = COMM.allreduce(migrations)
    m = float(np.asarray(dem.mass)[0])
    px = float(dem.momentum()[0])
    expected = float(p0[0]) + n * m * gx * dem.time
    return dem, {"counts": counts, "migrations": migrations, "px": px, "px_expected": expected,
                 "px_scale": n * m * gx * dem.time, "distance_m": 0.5 * gx * dem.time**2}


def state():
    """Checkpoint state of the distributed engine: every array it holds is saved per rank or rebuilt, and
    set_state(get_state()) on a second engine built from the same grains continues bit for bit (the
    shaken box: contacts, histories and migrations across the rank boundary)."""
    dem, _ = shaken_box(steps=500)
    saved = COMM.bcast(dem.get_state() if COMM.size > 1 else {"ranks": [dem.get_state()]})
    twin, _ = shaken_box(steps=0)
    twin.set_state(saved if COMM.size > 1 else saved["ranks"][0])
    for d in (dem, twin):
        d.run(500)
    a, b = (gathered(d, x=d.x, v=d.v, omega=d.omega) for d in (dem, twin))
    rebuilt = {"lo", "hi", "periodic", "gravity", "_wall_point", "_wall_normal", "_fbuf", "_tbuf", "_rowbuf",
               "_bounds", "_send_r", "_send_l", "_recv_l", "_recv_r", "_red", "_all_ids"}
    listed = set(dem.STATE_ARRAYS) | set(getattr(dem, "RANK_ARRAYS", ("_mass",)))
    unlisted = sorted({k for k, v in vars(dem).items() if isinstance(v, np.ndarray)} - listed - rebuilt)
    out = {"unlisted": COMM.allreduce(unlisted)}
    if a is not None:
        out["restored_equal"] = all(np.array_equal(a[k], b[k]) for k in ("ids", "x", "v", "omega"))
    return dem, out


CASES = {"shaken-box": shaken_box, "bed": bed, "drift": drift, "state": state}


def main():
    case, out = sys.argv[1], sys.argv[2]
    t0 = time.perf_counter()
    dem, extra = CASES[case]()
    wall = time.perf_counter() - t0
    g = gathered(dem, x=dem.x, v=dem.v, omega=dem.omega)
    timers = COMM.gather(dict(dem.timers))
    migrated = COMM.allreduce(getattr(dem, "migrated", 0))
    if COMM.rank == 0:
        info = {"ranks": COMM.size, "wall_s": wall, "rebuilds": int(dem.rebuilds), "timers": timers,
                "migrated": migrated, **extra}
        np.savez(out, ids=g["ids"], x=g["x"], v=g["v"], omega=g["omega"], info=json.dumps(info))


if __name__ == "__main__":
    main()
