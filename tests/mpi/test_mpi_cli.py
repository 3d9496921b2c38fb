"""`mpirun -n 2 fesed run SCENE` against `fesed run SCENE`: the DEM-only built-in scenes give the serial
results (one snapshot series written by rank 0, particles sorted by id, the summary with an "mpi" block)."""
from __future__ import annotations

import meshio
import numpy as np

from cli_runs import run_scene

D = 2.7e-4


def snapshot(out, k):
    return meshio.read(out / f"particles_{k:06d}.vtu")


def test_mpi_two_sphere_collision_is_the_serial_run(mpirun, fesed_exe, tmp_path):
    """One grain per rank, the contact across the rank boundary: restitution, contact time and every
    snapshot identical to the serial run, bit for bit (a two-grain contact has one summation order)."""
    one, _ = run_scene(mpirun, fesed_exe, tmp_path / "one", 1, "two-sphere-collision")
    two, proc = run_scene(mpirun, fesed_exe, tmp_path / "two", 2, "two-sphere-collision")
    assert proc.stdout.count("two-sphere-collision: ok") == 1  # rank 0 prints, the other is silent
    assert two["status"] == "ok" and two["mpi"]["ranks"] == 2
    assert [r["particles"] for r in two["mpi"]["per_rank"]] == [1, 1]
    assert two["measurements"] == one["measurements"]
    assert one["measurements"]["collision"]["restitution"] is not None
    pvd = [(tmp_path / run / "particles.pvd").read_text() for run in ("one", "two")]
    assert pvd[0] == pvd[1]
    assert two["snapshots"]["count"] == one["snapshots"]["count"] == 21
    for k in range(21):
        a, b = snapshot(tmp_path / "one", k), snapshot(tmp_path / "two", k)
        np.testing.assert_array_equal(a.points, b.points)
        for name in a.point_data:
            np.testing.assert_array_equal(a.point_data[name], b.point_data[name], err_msg=name)


def test_mpi_bed_settle_matches_serial(mpirun, fesed_exe, tmp_path):
    """bed-settle (24,800 grains) for its first 1,000 steps (the lattice starting to fall, the first
    contacts, across the rank boundary and the periodic faces): the snapshots agree with serial to
    round-off (1e-9 d, as test_mpi_dem explains) and the particle count is that of the scene."""
    sets = ("run.t_end=0.002", "run.output_every=0.001")
    one, _ = run_scene(mpirun, fesed_exe, tmp_path / "one", 1, "bed-settle", *sets)
    two, _ = run_scene(mpirun, fesed_exe, tmp_path / "two", 2, "bed-settle", *sets)
    assert two["status"] == "ok" and two["n_particles"] == one["n_particles"] == 24800
    assert sum(r["particles"] for r in two["mpi"]["per_rank"]) == 24800
    assert min(r["particles"] for r in two["mpi"]["per_rank"]) > 0.45 * 24800  # balanced slabs
    for k in range(3):
        a, b = snapshot(tmp_path / "one", k), snapshot(tmp_path / "two", k)
        np.testing.assert_array_equal(a.point_data["id"], b.point_data["id"])
        assert np.abs(a.points - b.points).max() <= 1e-9 * D
        np.testing.assert_array_equal(a.point_data["frozen"], b.point_data["frozen"])
    v = snapshot(tmp_path / "one", 2).point_data["velocity"]
    assert np.abs(v).max() > 1e-3  # the grains are moving
    s1, s2 = one["measurements"]["slab"], two["measurements"]["slab"]
    assert s1["n_particles"] == s2["n_particles"]
    assert abs(s1["solid_fraction"] - s2["solid_fraction"]) <= 1e-12
    # a contact at zero overlap may count on one side of the round-off and not on the other
    assert abs(s1["mean_contacts"] - s2["mean_contacts"]) <= 2.0 / s1["n_particles"]
