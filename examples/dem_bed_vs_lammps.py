"""A settling sand bed with fesed's DEM, checked against LAMMPS.

Grains of medium sand (the seed paper's case 1: d = 0.27 mm, rho_s = 2650 kg/m^3, kn = 20 N/m,
e = 0.01, mu = 0.4) start at rest on a loose simple-cubic lattice (spacing a = 1.1 d, each grain
displaced by at most 0.05 d per axis), fall under buoyancy-reduced gravity g (1 - rho_f / rho_s) onto a
frictional wall at y = 0 and settle into a random packing. Two statistics of the packed bed, in a slab
away from the wall and from the bed top, are compared with LAMMPS (GRANULAR package, the engine
SediFoam couples to) running the same scene:

- the solid fraction phi = N_slab pi d^3 / 6 / (Lx Lz h_slab) [-] (random close packing of
  frictional spheres: about 0.58);
- the mean number of pair contacts (positive overlap) per grain in the slab [-].

The scene is the built-in ``bed-settle`` (the LAMMPS reference bed of ../shared/peers/lammps/bed.in),
shrunk with ``--set``-style overrides. LAMMPS runs an input this script writes itself, key for key
the same scene, where ``lmp`` is on PATH; elsewhere the LAMMPS figures measured for this script are used.

    python examples/dem_bed_vs_lammps.py              # 10 x 31 x 10 = 3,100 grains, ~1 minute
    FESED_EXAMPLES_QUICK=1 python examples/dem_bed_vs_lammps.py    # 4 x 13 x 4 = 208 grains, seconds
"""
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import fesed

QUICK = os.environ.get("FESED_EXAMPLES_QUICK") == "1"

# --- The bed -------------------------------------------------------------------------------------------
D = 2.7e-4                  # grain diameter [m]
A = 1.1 * D                 # lattice spacing [m]
DT = 2.0e-6                 # DEM step [s] (t_c / 73 for kn = 20 N/m)
if QUICK:
    # 4 x 13 x 4 grains: the bed settles to ~10 d; the slab 3 d < y < 7 d skips the wall's layering
    # (~2 d) and the loose top. 25,000 steps let the top layer (14 d up) fall and come to rest, 2,500
    # more on the packed bed.
    NX, NY1, NZ, STEPS, SLAB = 4, 13, 4, 27_500, (3 * D, 7 * D)
else:
    # the size of tests/dem/test_lammps_bed.py: 10 x 31 x 10, 40,000 + 5,000 steps, slab 5 d .. 20 d
    NX, NY1, NZ, STEPS, SLAB = 10, 31, 10, 45_000, (5 * D, 20 * D)

LX, LY, LZ = NX * A, 3 * (NY1 - 1) * A, NZ * A       # the box of bed.in: 3 ny a tall, open top

# --- Tolerance -----------------------------------------------------------------------------------------
# The two engines draw the lattice jitter from different random generators, so the beds are two
# independent realisations of the same random packing and differ by its sampling spread. The full bed
# (~1,000 grains in the slab) agrees within 3 % (tests/dem/test_lammps_bed.py). For the quick bed (~85
# grains in the slab) that spread was measured with LAMMPS over 8 jitter seeds (this script's input,
# seeds 1007 ... 8007): phi 0.5696 +- 0.0101 (1.8 %), contacts 4.700 +- 0.155 (3.3 %) (mean +- sample
# standard deviation). Two independent beds then differ by sqrt(2) sigma on average; 3 sqrt(2) sigma
# is the tolerance: 7.5 % for phi, 14 % for the contacts.
TOL = {"solid_fraction": 0.075, "mean_contacts": 0.14} if QUICK else {"solid_fraction": 0.03,
                                                                       "mean_contacts": 0.03}
# LAMMPS's figures where lmp is not installed: quick, the mean over the 8 seeds above; full, those of
# tests/dem/lammps_reference.json (LAMMPS 29 Sep 2021, the same bed).
LAMMPS_MEASURED = ({"solid_fraction": 0.5696, "mean_contacts": 4.700} if QUICK
                   else {"solid_fraction": 0.581295610374971, "mean_contacts": 4.79404466501241})

# --- fesed ---------------------------------------------------------------------------------------------
# Overrides of bed-settle, the same syntax as `fesed run bed-settle --set key=value`.
overrides = [
    f"particles.lattice.counts=[{NX}, {NY1}, {NZ}]",
    f"domain.hi=[{LX!r}, {LY!r}, {LZ!r}]",
    f"run.t_end={STEPS * DT!r}",
    f"run.output_every={STEPS * DT!r}",      # snapshots at the start and the end only
    f"measure.slab=[{SLAB[0]!r}, {SLAB[1]!r}]",
    "dem.threads=1",
]
res = fesed.run("bed-settle", out="bed-fesed", overrides=overrides)
assert res.ok, f"fesed run ended with status {res.status}"
slab = res.summary["measurements"]["slab"]
ours = {"solid_fraction": slab["solid_fraction"], "mean_contacts": slab["mean_contacts"]}
grains = res.particles()           # the settled bed, read back from the last .vtu
print(f"fesed: {len(grains.x)} grains, bed top at {grains.x[:, 1].max() / D:.1f} d, "
      f"{slab['n_particles']} in the slab; wall time {res.wall_time:.1f} s")

# --- LAMMPS --------------------------------------------------------------------------------------------
# The same scene in LAMMPS's words: gran/hooke/history with kt = 2/7 kn (NULL), gamma_t = gamma_n / 2,
# tangential damping on; gamma_n from e: zeta = -ln e / sqrt(pi^2 + ln^2 e), gamma_n = 2 zeta w0,
# w0 = sqrt(kn / m_eff), m_eff = m / 2 (what fesed derives from contact.restitution); the wall the same.
LAMMPS_INPUT = """
units si
atom_style sphere
boundary p f p
newton off
comm_modify vel yes
lattice sc ${a}
region box block 0 ${nx} 0 ${ny3} 0 ${nz}
create_box 1 box
region fill block 0 ${nx} 1 ${ny1} 0 ${nz}
create_atoms 1 region fill
set type 1 diameter ${d}
set type 1 density 2650.0
displace_atoms all random ${jit} ${jit} ${jit} ${seed} units box
velocity all set 0.0 0.0 0.0
pair_style gran/hooke/history 20.0 NULL ${gn} ${gt} 0.4 1
pair_coeff * *
fix 1 all nve/sphere
fix 2 all gravity ${g} vector 0 -1 0
fix 3 all wall/gran hooke/history 20.0 NULL ${gn} ${gt} 0.4 1 yplane 0.0 NULL
neighbor ${skin} bin
neigh_modify delay 0 every 1 check yes
timestep ${dt}
thermo 0
run ${steps}
compute cn all contact/atom
variable inslab atom "y > v_ylo && y < v_yhi"
variable cnslab atom c_cn*v_inslab
compute slab all reduce sum v_cnslab v_inslab
thermo_style custom step c_slab[1] c_slab[2]
run 0
variable cn equal c_slab[1]/c_slab[2]
variable phi equal c_slab[2]*PI/6*v_d^3/(lx*lz*(v_yhi-v_ylo))
print "RESULT phi=${phi} cn=${cn} natoms=$(atoms)"
"""


def run_lammps() -> dict | None:
    """The slab statistics of the same bed from LAMMPS, or None where lmp is not on PATH."""
    lmp = shutil.which("lmp")
    if lmp is None:
        return None
    m = 2650.0 * math.pi / 6 * D ** 3
    e = 0.01
    zeta = -math.log(e) / math.sqrt(math.pi ** 2 + math.log(e) ** 2)
    gn = 2 * zeta * math.sqrt(20.0 / (0.5 * m))
    values = {"a": A, "nx": NX, "ny1": NY1, "ny3": 3 * (NY1 - 1), "nz": NZ, "d": D, "jit": 0.05 * D,
              "seed": 12345, "gn": gn, "gt": 0.5 * gn, "g": 9.81 * (1 - 1000.0 / 2650.0), "skin": 0.2 * D,
              "dt": DT, "steps": STEPS, "ylo": SLAB[0], "yhi": SLAB[1]}
    Path("bed-lammps").mkdir(exist_ok=True)
    Path("bed-lammps/bed.in").write_text(LAMMPS_INPUT)
    args = [lmp, "-in", "bed.in", "-log", "none"]
    args += [a for k, v in values.items() for a in ("-var", k, repr(v))]
    out = subprocess.run(args, cwd="bed-lammps", capture_output=True, text=True, check=True).stdout
    found = re.search(r"RESULT phi=(\S+) cn=(\S+) natoms=(\d+)", out)
    assert found and int(found.group(3)) == NX * NY1 * NZ, f"unexpected LAMMPS output:\n{out[-2000:]}"
    return {"solid_fraction": float(found.group(1)), "mean_contacts": float(found.group(2))}


ref = run_lammps()
source = "LAMMPS, run here" if ref is not None else "LAMMPS, measured figures (lmp not on PATH)"
ref = ref or LAMMPS_MEASURED

# --- Compare -------------------------------------------------------------------------------------------
failed = []
for key, tol in TOL.items():
    rel = abs(ours[key] - ref[key]) / ref[key]
    print(f"{key:15s} fesed {ours[key]:.4f}  {source} {ref[key]:.4f}  difference {100 * rel:.1f} % "
          f"(tolerance {100 * tol:.1f} %)")
    if rel > tol:
        failed.append(key)
if failed:
    sys.exit(f"fesed and LAMMPS differ beyond the tolerance in {', '.join(failed)}")
print("fesed's bed agrees with LAMMPS's")
