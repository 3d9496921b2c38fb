"""Pair-by-pair tangential cases run by both fesed and LAMMPS (gran/hooke/history, fix wall/gran).

Used by test_lammps_tangential.py and, as a script, to regenerate lammps_tangential_reference.json:

    .venv/bin/python tests/dem/lammps_tangential_cases.py     (needs /usr/bin/lmp)

Parameter mapping (SI units on both sides). fesed's dashpots are coefficients [kg/s] fixed by the
restitution e pair by pair, gamma_n = 2 zeta sqrt(kn m_eff) and gamma_t = ratio gamma_n (dem/params.py).
LAMMPS's gran/hooke/history and fix wall/gran hooke/history take gamma_n, gamma_t per unit effective mass
[1/s]: the force is m_eff gamma_n v_n with m_eff = m_i m_j / (m_i + m_j) for a pair and m_eff = m_i against
a wall. So LAMMPS gets gamma_n = 2 zeta sqrt(kn / m_eff) for each case's own pair (or grain, for the wall)
and gamma_t = ratio gamma_n; kt = NULL (2/7 kn, LAMMPS's default) whenever fesed's kt is left to its
default, so that a changed default in fesed shows up; dampflag = 1 unless the ratio is 0.

Integrator: LAMMPS fix nve/sphere is velocity Verlet in which the forces of a step see the half-step
velocity; fesed does the same operations with dem.predict_velocity = false, so the two trajectories
differ only by floating-point rounding (summation order, fast-math in the kernels). Set-up: both codes
evaluate the forces once before the first half kick, with pair and wall contacts and without advancing
the tangential history. LAMMPS there also drops the tangential force of a contact whose history is zero
and whose damping alone exceeds Coulomb's limit (fesed cuts it to the limit, as in every other step), so
no case starts touching with a tangential speed that large (see lammps_tangential_reference.md).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import lammps_runs as runs

HERE = Path(__file__).resolve().parent
REFERENCE = HERE / "lammps_tangential_reference.json"

D = 2.7e-4  # m, medium sand (the bed scene's grain)
RHO = 2650.0  # kg/m^3
KN = 20.0  # N/m
E = 0.5  # restitution
MU = 0.4  # friction
DT = 1.5e-6  # s: t_c/56 of an equal pair (t_c = 8.41e-5 s), t_c/79 against the wall
G = 9.81  # m/s^2


def _mass(d, rho):
    return rho * 4.0 / 3.0 * math.pi * (d / 2.0) ** 3


def damping_ratio(e):
    le = math.log(e)
    return -le / math.sqrt(math.pi**2 + le * le)


def _oblique(name, theta_deg, phi_deg=0.0, speed=0.2, d2=D, rho2=RHO, omega1=(0.0, 0.0, 0.0),
             kt=None, ratio=0.5, steps=260, gap=0.05 * D):
    """Grain 2 (diameter d2) moving at `speed` along -x hits grain 1 (diameter D, at rest at the origin,
    spin omega1) with the contact normal at theta from the x axis, turned by phi about x; gap: along x
    at t = 0 (negative: already touching)."""
    th, ph = math.radians(theta_deg), math.radians(phi_deg)
    rsum = 0.5 * (D + d2)
    b = rsum * math.sin(th)
    x2 = (rsum * math.cos(th) + gap, b * math.cos(ph), b * math.sin(ph))
    grains = [dict(x=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), omega=omega1, d=D, rho=RHO),
              dict(x=x2, v=(-speed, 0.0, 0.0), omega=(0.0, 0.0, 0.0), d=d2, rho=rho2)]
    return dict(name=name, kind="pair", theta_deg=theta_deg, grains=grains, kt=kt, ratio=ratio, mu=MU,
                mu_wall=MU, gravity=0.0, steps=steps, every=10)


def _wall(name, v0, mu_wall, steps, kt=None, ratio=0.5, resting=False):
    """A grain released 1 nm above the plane y = 0 with velocity v0 along x and no spin: it slides, then
    rolls. resting: it starts at its resting overlap m g / kn instead, touching the wall at t = 0."""
    y0 = D / 2 - _mass(D, RHO) * G / KN if resting else D / 2 + 1e-9
    grains = [dict(x=(0.0, y0, 0.0), v=(v0, 0.0, 0.0), omega=(0.0, 0.0, 0.0), d=D, rho=RHO)]
    return dict(name=name, kind="wall", grains=grains, kt=kt, ratio=ratio, mu=MU, mu_wall=mu_wall,
                gravity=G, v0=v0, steps=steps, every=200)


# theta: Walton's criterion for equal spheres, gross sliding through the whole contact when
# tan(theta) > 7/2 mu (1 + e) = 2.1 (theta > 64.5 deg): 10-50 deg stick for part of the contact.
CASES = [
    _oblique("oblique-10", 10.0),
    _oblique("oblique-30", 30.0),
    _oblique("oblique-50-3d", 50.0, phi_deg=30.0),
    _oblique("oblique-75-sliding", 75.0),
    _oblique("oblique-40-unequal-spin", 40.0, phi_deg=-20.0, d2=2.0e-4, rho2=1500.0,
             omega1=(800.0, -1500.0, 2500.0)),
    _oblique("oblique-30-kt-explicit-undamped", 30.0, kt=0.5 * KN, ratio=0.0),
    # touching at t = 0 (overlap 0.9 % d, tangential speed 0.1 m/s): the set-up force call
    # (scenes refuse overlapping grains, so this case and the next run through the engine only)
    dict(_oblique("oblique-30-touching-at-start", 30.0, gap=-0.01 * D, steps=120), scene=False),
    # t_roll = 2 v0 / (7 mu g) = 7.28e-3 s (mu 0.4) or 1.165e-2 s (mu 0.25); about 1.4 t_roll simulated
    _wall("wall-slide-roll", 0.1, MU, 7000),
    _wall("wall-slide-roll-mu-0.25", 0.1, 0.25, 11000),
    # resting on the wall at t = 0 and nudged at 10 um/s: static friction (the tangential spring) holds it
    dict(_wall("wall-resting-nudged", 1e-5, MU, 2000, resting=True), scene=False),
]


def case(name):
    return next(c for c in CASES if c["name"] == name)


def pair_meff(c):
    g1, g2 = c["grains"][0], c["grains"][1] if len(c["grains"]) > 1 else None
    m1 = _mass(g1["d"], g1["rho"])
    if g2 is None:
        return m1  # against the wall
    m2 = _mass(g2["d"], g2["rho"])
    return m1 * m2 / (m1 + m2)


# ---------------------------------------------------------------------------------------- fesed
def fesed_scene_dict(c):
    """The case as a fesed scene (TOML tables as a dict): built through the scene layer so that its
    derived defaults (kt, wall friction) are the ones exercised."""
    contact = {"kn": KN, "restitution": E, "friction": c["mu"], "tangential_damping_ratio": c["ratio"]}
    if c["kt"] is not None:
        contact["kt"] = c["kt"]
    if c["mu_wall"] != c["mu"]:
        contact["wall_friction"] = c["mu_wall"]
    return runs.scene_dict(c, contact, D, DT)


def build_fesed(c, via="scene"):
    """fesed's DEM for case c, built from a scene ("scene") or straight from the engine ("engine",
    ContactParams with kt and wall friction left to the engine's defaults where the case leaves them)."""
    from fesed.dem import ContactParams

    if via == "scene":
        return runs.scene_dem(fesed_scene_dict(c))
    contact = ContactParams(KN, E, c["mu"], kt=c["kt"], tangential_damping_ratio=c["ratio"],
                            wall_friction=None if c["mu_wall"] == c["mu"] else c["mu_wall"])
    return runs.engine_dem(c, contact, D, DT)


def fesed_pair_history_force(dem, c):
    """The tangential force on grain 1 from its stored history, as LAMMPS's pair single() (compute
    pair/local p1 p2 p3) evaluates it: -(kt xi + m_eff gamma_t v_t) at the end-of-step velocities, cut
    to Coulomb's limit (to zero where the history is zero). Zero when the pair does not touch."""
    state = runs.pair_state(dem)
    if state is None:
        return np.zeros(3)
    xi, n, overlap, vr, vt = state
    ct = dem.contact
    meff = pair_meff(c)
    gamma_n = 2 * damping_ratio(E) * math.sqrt(KN * meff)
    ft = -(ct.kt_value * xi + ct.tangential_damping_ratio * gamma_n * vt)
    fn = KN * overlap - gamma_n * (vr @ n)
    return runs.coulomb_cut(ft, fn, ct.friction, xi)


def run_fesed(c, via="scene", every=None):
    """Trajectory samples every `every` (default c['every']) steps: dict of arrays step (S,), x, v, omega,
    f, torque (S, N, 3), ft_hist (S, 3) (pair cases), wall_hist (S, 3) (wall cases: the stored spring)."""
    return runs.sample_fesed(build_fesed(c, via), c, every or c["every"], fesed_pair_history_force,
                             wall_history=True)


# ---------------------------------------------------------------------------------------- LAMMPS
def lammps_input(c, dump, local):
    zeta = damping_ratio(E)
    meff = pair_meff(c)
    gn = 2 * zeta * math.sqrt(KN / meff)  # per unit effective mass [1/s]
    kt = "NULL" if c["kt"] is None else repr(c["kt"])
    gt = repr(c["ratio"] * gn)
    damp = 1 if c["ratio"] > 0 else 0
    return runs.lammps_input(c, dump, local, "hooke/history", f"{KN!r} {kt} {gn!r} {gt}", damp, D, DT)


def run_lammps(c, workdir, lmp="lmp"):
    """Run LAMMPS on case c in workdir; the same dict of arrays as run_fesed (ft_hist: pair/local's
    history force on grain 1, zero when not touching; no wall_hist: fix wall/gran does not output it)."""
    return runs.run_lammps(c, workdir, lammps_input, lmp)


def write_reference(lmp="lmp", workdir=None):
    return runs.write_reference(REFERENCE, "tests/dem/lammps_tangential_cases.py", CASES, run_lammps, lmp,
                                workdir)


def load_reference(name):
    return runs.load_reference(REFERENCE, name)


if __name__ == "__main__":
    print(write_reference(sys.argv[1] if len(sys.argv) > 1 else "lmp"))
