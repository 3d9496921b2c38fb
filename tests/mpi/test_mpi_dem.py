"""The slab-decomposed DEM (fesed.dem.decomposition) under `mpirun -n 2` against the serial engine.

Each case (tests/mpi/dem_cases.py) runs as a program with 1 rank (the serial engine) and with 2 ranks;
rank 0 saves the final state sorted by id.

Round-off. A rank computes the force of a pair that crosses the rank boundary from its own side: the value
is bit-identical to the serial one (the kernel is odd in the separation, relative velocity and history),
but a grain's pair forces are summed in another order (its rows and neighbour list differ), which differs
by ~1e-16 relative per step, and a dense frictional packing amplifies that difference exponentially over
many steps. The same happens in serial when the rows are merely permuted: over the 3000 steps of
shaken-box positions then differ by up to 7e-15 m (2.6e-11 d), velocities by 3.2e-11 m/s (5e-10 of the
largest speed), spins by 4.3e-7 rad/s (3e-10 of the largest spin); 2 ranks against serial measured 3.9e-15
m, 1.2e-11 m/s and 9.4e-8 rad/s. The tolerances, 1e-9 d for positions and 1e-8 of the largest value for
velocities and spins, are 20-70x the permutation spread and orders of magnitude below the effect of a lost
contact, a lost history or a wrong ghost for a single step (a velocity change of order 1e-3 of the speeds
here).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
D = 2.7e-4


def run_case(mpirun, python, tmp_path, case, nranks, timeout=120.0, env=None):
    out = tmp_path / f"{case}-{nranks}.npz"
    mpirun(nranks, [python, str(HERE / "dem_cases.py"), case, str(out)], timeout=timeout, env=env)
    data = np.load(out)
    return {k: data[k] for k in ("ids", "x", "v", "omega")}, json.loads(str(data["info"]))


def test_mpi_dem_matches_serial_to_round_off(mpirun, python, tmp_path):
    """~400 polydisperse frictional, spinning grains packed in a box periodic along x and z over a floor:
    3000 steps with contacts across the rank boundary and the periodic faces, list rebuilds and
    migrations."""
    s, info1 = run_case(mpirun, python, tmp_path, "shaken-box", 1)
    p, info2 = run_case(mpirun, python, tmp_path, "shaken-box", 2)
    assert info2["ranks"] == 2 and info2["migrated"] > 10, info2
    assert info1["rebuilds"] == info2["rebuilds"] > 10
    np.testing.assert_array_equal(s["ids"], p["ids"])
    dx = np.abs(s["x"] - p["x"]).max()
    dv = np.abs(s["v"] - p["v"]).max()
    dw = np.abs(s["omega"] - p["omega"]).max()
    print(f"2 ranks vs serial: |dx| {dx:.3g} m, |dv| {dv:.3g} m/s, |domega| {dw:.3g} rad/s, "
          f"{info2['migrated']} migrations")
    vscale = np.abs(s["v"]).max()
    wscale = np.abs(s["omega"]).max()
    assert dx <= 1e-9 * D
    assert dv <= 1e-8 * vscale
    assert dw <= 1e-8 * wscale
    # the case is not trivial: the grains moved, spun and are still in contact
    assert vscale > 1e-3 and wscale > 10.0


def test_mpi_bed_statistics_match_serial(mpirun, python, tmp_path):
    """A 2,048-grain bed (bed-settle's grains and contact law, dem_cases.bed) settles for 14,000 steps:
    packing fraction and mean pair contacts of the slab 1.5 d < y < 4.5 d (averaged over the last 3
    outputs) agree within 1 % between 1 and 2 ranks. The two runs are different realisations once the
    round-off has grown; four realisations (serial, 2 ranks, serial with permuted rows twice) measured the
    same packing fraction and contacts from 4.7721 to 4.7734 (0.03 %)."""
    _, one = run_case(mpirun, python, tmp_path, "bed", 1, timeout=180.0)
    _, two = run_case(mpirun, python, tmp_path, "bed", 2, timeout=180.0)
    print(f"serial: phi {one['solid_fraction']:.4f}, contacts {one['mean_contacts']:.3f}; 2 ranks: phi "
          f"{two['solid_fraction']:.4f}, contacts {two['mean_contacts']:.3f} ({two['migrated']} migrations)")
    assert one["mean_contacts"] > 4.0, "the bed has not settled"
    for key in ("solid_fraction", "mean_contacts"):
        assert abs(two[key] / one[key] - 1.0) <= 0.01, key


def test_mpi_migrations_conserve_particles_and_momentum(mpirun, python, tmp_path):
    """144 grains driven along x at 200 m/s^2 over a frictionless floor travel ~4 box lengths in 6,000
    steps: the count and the set of ids are checked at 60 outputs (DistributedDEM.gather raises on a particle lost or owned
    twice), and the x momentum is N m g_x t to round-off (no force counted twice or lost at the boundary).
    FESED_MPI_DEBUG=1: the count and id checksum are also allreduced and checked at every step."""
    _, info = run_case(mpirun, python, tmp_path, "drift", 2, env={"FESED_MPI_DEBUG": "1"})
    assert info["counts"] == [144] * 60
    assert info["migrations"] > 500
    assert info["distance_m"] > 3 * 12 * 1.15 * D
    assert abs(info["px"] - info["px_expected"]) <= 1e-12 * info["px_scale"]
