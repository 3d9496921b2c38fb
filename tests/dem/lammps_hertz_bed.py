"""The reference settling bed (../shared/peers/lammps/bed.in) under the Hertz-Mindlin law, in fesed and
in LAMMPS (gran/hertz/history, fix wall/gran hertz/history).

Used by test_lammps_hertz.py and, as a script, to regenerate lammps_hertz_bed_reference.json:

    .venv/bin/python tests/dem/lammps_hertz_bed.py      (needs /usr/bin/lmp; about a minute)

The scene is bed.in's (d = 0.27 mm, rho_s = 2650 kg/m3, mu = 0.4, buoyancy-reduced gravity, dt = 2e-6 s,
skin 0.2 d, periodic x and z, a frictional wall at y = 0, grains on a jittered simple-cubic lattice of
spacing 1.1 d, slab 5 d < y < 20 d) with the linear spring replaced by Hertz-Mindlin: E = 5 MPa, nu = 0.3
(so that the deepest grains of the bed overlap about 1e-3 d, as with bed.in's kn = 20 N/m) and the
viscoelastic dashpot set for e = 0.01 at 0.2 m/s, as bed.in's e = 0.01 (t_c = 1.73e-4 s at that speed,
dt = t_c/87). The LAMMPS input is bed.in with the pair style and the wall fix exchanged (hertz_input);
the coefficients follow lammps_hertz_cases.py's mapping, for the equal pair (m_eff = m/2, R* = d/4) and
for the wall (m_eff = m, R* = d/2). The jitter differs (LAMMPS's own random numbers), so the two beds are
two samples of the same packing: compared are the slab's solid fraction and mean contacts.
"""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REFERENCE = HERE / "lammps_hertz_bed_reference.json"
SHARED_BED_IN = HERE.parents[1].parent / "shared" / "peers" / "lammps" / "bed.in"  # <repo>/../shared

D, RHO_S, RHO_F = 2.7e-4, 2650.0, 1000.0
YOUNG, POISSON, RESTITUTION, V_REF, FRICTION = 5.0e6, 0.3, 0.01, 0.2, 0.4
DT = 2.0e-6
SPACING, JITTER, SEED, SKIN = 1.1 * D, 0.05 * D, 12345, 0.2 * D
SLAB = (5.0 * D, 20.0 * D)
NX, NY, NZ = 10, 30, 10
NSETTLE, NPACKED = 40000, 5000


def contact():
    from fesed.dem import ContactParams

    return ContactParams(None, RESTITUTION, FRICTION, law="hertz-mindlin", youngs_modulus=YOUNG,
                         poisson_ratio=POISSON, impact_speed=V_REF)


def lammps_coefficients():
    """(Kn, Kt [Pa], gamma_n pair, gamma_n wall [1/(m s)]) of gran/hertz/history."""
    from fesed.dem import hertz

    kn, kt, c_h = contact().kernel_constants()
    m = RHO_S * math.pi / 6.0 * D**3
    return kn, kt, hertz.pair_damping(c_h, m / 2, D / 4) / (m / 2), hertz.pair_damping(c_h, m, D / 2) / m


def hertz_input(bed_in: str) -> str:
    """bed.in with gran/hooke/history (pair and wall) replaced by gran/hertz/history."""
    kn, kt, gn, gw = lammps_coefficients()
    out, swapped = [], 0
    for line in bed_in.splitlines():
        if line.startswith("pair_style"):
            line = f"pair_style gran/hertz/history {kn!r} {kt!r} {gn!r} {0.5 * gn!r} {FRICTION!r} 1"
            swapped += 1
        elif line.startswith("fix       3 all wall/gran"):
            line, swapped = (f"fix       3 all wall/gran hertz/history {kn!r} {kt!r} {gw!r} {0.5 * gw!r} "
                             f"{FRICTION!r} 1 yplane 0.0 NULL"), swapped + 1
        out.append(line)
    assert swapped == 2, "bed.in changed: its pair_style or wall fix line was not found"
    return "\n".join(out) + "\n"


def start_lammps(bed_in: Path, workdir: Path, lmp="lmp") -> subprocess.Popen:
    """LAMMPS on the Hertz bed in a subprocess (read it with finish_lammps)."""
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "bed-hertz.in").write_text(hertz_input(bed_in.read_text()))
    cmd = [lmp, "-in", "bed-hertz.in", "-var", "NSETTLE", str(NSETTLE), "-var", "NPACKED", str(NPACKED),
           "-var", "nx", str(NX), "-var", "ny", str(NY), "-var", "nz", str(NZ), "-log", "none", "-nocite"]
    return subprocess.Popen(cmd, cwd=workdir, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish_lammps(proc: subprocess.Popen) -> dict:
    """LAMMPS's particle count, solid fraction and mean contacts in the slab (bed.in's RESULT line)."""
    out, err = proc.communicate(timeout=1800)
    if proc.returncode != 0:
        raise RuntimeError(f"lmp failed ({proc.returncode}):\n{err[-4000:]}")
    res = dict(re.findall(r"(\w+)=([0-9.eE+-]+)", re.search(r"RESULT .*", out).group(0)))
    return {"engine": "lammps", "particles": int(float(res["natoms"])), "solid_fraction": float(res["phi"]),
            "mean_contacts": float(res["cn"])}


def run_lammps(bed_in: Path, workdir: Path, lmp="lmp") -> dict:
    return finish_lammps(start_lammps(bed_in, workdir, lmp))


def run_fesed(threads=1) -> dict:
    from fesed.dem import DEM, PlaneWall, lattice_positions, slab_solid_fraction

    x = lattice_positions(counts=(NX, NY + 1, NZ), spacing=SPACING, origin=(0.0, SPACING, 0.0),
                          jitter=JITTER, seed=SEED)
    n = len(x)
    lx, lz = NX * SPACING, NZ * SPACING
    dem = DEM(x, radius=np.full(n, D / 2), density=np.full(n, RHO_S), lo=(0.0, 0.0, 0.0),
              hi=(lx, 3 * NY * SPACING, lz), periodic=(True, False, True), contact=contact(), dt=DT,
              skin=SKIN,
              walls=[PlaneWall(point=(0.0, 0.0, 0.0), normal=(0.0, 1.0, 0.0))],
              gravity=(0.0, -9.81 * (1.0 - RHO_F / RHO_S), 0.0), threads=threads)
    dem.run(NSETTLE)
    dem.run(NPACKED)
    x = np.asarray(dem.x)
    cn = np.asarray(dem.contact_counts())
    inside = (x[:, 1] > SLAB[0]) & (x[:, 1] < SLAB[1])
    return {"engine": "fesed", "particles": n, "t_contact": dem.contact_time(),
            "solid_fraction": slab_solid_fraction(x, np.asarray(dem.radius), SLAB[0], SLAB[1], lx * lz),
            "mean_contacts": float(cn[inside].mean()), "bed_top_over_d": float(x[:, 1].max() / D),
            "slab_particles": int(inside.sum())}


def write_reference(bed_in: Path, lmp="lmp") -> Path:
    import tempfile

    sys.path.insert(0, str(HERE))
    import lammps_runs

    with tempfile.TemporaryDirectory() as tmp:
        res = run_lammps(bed_in, Path(tmp), lmp)
    res.update({"lammps": lammps_runs.lammps_version(lmp), "made_by": "tests/dem/lammps_hertz_bed.py",
                "scene": {"nx": NX, "ny": NY, "nz": NZ, "nsettle": NSETTLE, "npacked": NPACKED,
                          "youngs_modulus": YOUNG, "poisson_ratio": POISSON, "restitution": RESTITUTION,
                          "impact_speed": V_REF, "friction": FRICTION, "dt": DT}})
    REFERENCE.write_text(json.dumps(res, indent=1) + "\n")
    return REFERENCE


if __name__ == "__main__":
    print(write_reference(Path(sys.argv[1]) if len(sys.argv) > 1 else SHARED_BED_IN))
