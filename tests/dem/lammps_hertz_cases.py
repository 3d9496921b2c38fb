"""Pair-by-pair Hertz-Mindlin cases run by both fesed and LAMMPS (gran/hertz/history, fix wall/gran
hertz/history).

Used by test_lammps_hertz.py and, as a script, to regenerate lammps_hertz_reference.json:

    .venv/bin/python tests/dem/lammps_hertz_cases.py     (needs /usr/bin/lmp)

Parameter mapping (SI units on both sides; fesed.dem.hertz). LAMMPS gran/hertz/history multiplies the
Hookean law by a = sqrt(R* delta): F_n = a (Kn delta - m_eff gamma_n v_n), F_t = -a (Kt xi + m_eff gamma_t
v_t); fesed's law hertz-mindlin is that with Kn = 4/3 E*, Kt = 8 G* (explicit, pressure units) and the
dashpot m_eff gamma_n = c_h (m_eff^2 / R*)^(1/5) that gives the restitution e at the impact speed v_ref. So
LAMMPS gets gamma_n = c_h (m_eff^2 / R*)^(1/5) / m_eff for each case's own pair (R* = r_i r_j / (r_i + r_j),
m_eff = m_i m_j / (m_i + m_j)) or, for fix wall/gran, for the grain (R* = r, m_eff = m), gamma_t = ratio
gamma_n, dampflag 1. Integrator and set-up as in lammps_tangential_cases.py (fesed with
predict_velocity = false does LAMMPS's nve/sphere steps).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import lammps_runs as runs
import lammps_tangential_cases as lt

HERE = Path(__file__).resolve().parent
REFERENCE = HERE / "lammps_hertz_reference.json"

D = lt.D  # 0.27 mm
RHO = lt.RHO  # 2650 kg/m3
YOUNG = 5.0e6  # Pa: a soft grain, so that dt = 1e-6 s resolves the contact (t_c ~ 5e-5 s at 0.2 m/s)
POISSON = 0.3
E = 0.5  # restitution at the impact speed V_REF
V_REF = 0.2  # m/s
MU = 0.4
DT = 1.0e-6  # s: t_c/56 for the equal pair at V_REF (t_c = 5.6e-5 s)
G = 9.81


def contact(c):
    from fesed.dem import ContactParams

    return ContactParams(None, c["e"], c["mu"], tangential_damping_ratio=c["ratio"], law="hertz-mindlin",
                         youngs_modulus=YOUNG, poisson_ratio=POISSON, impact_speed=V_REF,
                         wall_friction=None if c["mu_wall"] == c["mu"] else c["mu_wall"])


def _oblique(name, theta_deg, phi_deg=0.0, speed=V_REF, omega1=(0.0, 0.0, 0.0), e=E, ratio=0.5, steps=140):
    th, ph = math.radians(theta_deg), math.radians(phi_deg)
    b = D * math.sin(th)
    x2 = (D * math.cos(th) + 0.05 * D, b * math.cos(ph), b * math.sin(ph))
    grains = [dict(x=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), omega=omega1, d=D, rho=RHO),
              dict(x=x2, v=(-speed, 0.0, 0.0), omega=(0.0, 0.0, 0.0), d=D, rho=RHO)]
    return dict(name=name, kind="pair", grains=grains, e=e, ratio=ratio, mu=MU, mu_wall=MU, gravity=0.0,
                steps=steps, every=2)


def _wall(name, v0, mu_wall, steps):
    grains = [dict(x=(0.0, D / 2 + 1e-9, 0.0), v=(v0, -0.05, 0.0), omega=(0.0, 0.0, 0.0), d=D, rho=RHO)]
    return dict(name=name, kind="wall", grains=grains, e=E, ratio=0.5, mu=MU, mu_wall=mu_wall, gravity=G,
                steps=steps, every=50)


# Walton's angle for equal spheres, gross sliding when tan(theta) > 7/2 mu (1 + e) = 2.1 (64.5 deg)
CASES = [
    _oblique("hertz-head-on-undamped", 0.0, e=1.0),
    _oblique("hertz-oblique-30", 30.0),
    _oblique("hertz-oblique-50-3d-spin", 50.0, phi_deg=30.0, omega1=(800.0, -1500.0, 2500.0)),
    _oblique("hertz-oblique-75-sliding", 75.0),
    # dropped at 5 cm/s onto the wall while moving at 0.1 m/s: bounces, slides, then rolls
    _wall("hertz-wall-bounce-slide-roll", 0.1, MU, 8000),
]


def case(name):
    return next(c for c in CASES if c["name"] == name)


def _mass(g):
    return g["rho"] * math.pi / 6.0 * g["d"] ** 3


def meff_reff(c):
    gs = c["grains"]
    if c["kind"] == "wall":
        return _mass(gs[0]), gs[0]["d"] / 2
    m1, m2 = _mass(gs[0]), _mass(gs[1])
    r1, r2 = gs[0]["d"] / 2, gs[1]["d"] / 2
    return m1 * m2 / (m1 + m2), r1 * r2 / (r1 + r2)


def lammps_coefficients(c):
    """(Kn, Kt [Pa], gamma_n, gamma_t [1/(m s)]) of gran/hertz/history for the case's pair (or grain)."""
    kn, kt, c_h = contact(c).kernel_constants()
    m_eff, r_eff = meff_reff(c)
    from fesed.dem import hertz

    gn = hertz.pair_damping(c_h, m_eff, r_eff) / m_eff
    return kn, kt, gn, c["ratio"] * gn


# ---------------------------------------------------------------------------------------- fesed
def scene_dict(c):
    """The case as a fesed scene (TOML tables as a dict), through the scene layer's contact keys."""
    ct = {"law": "hertz-mindlin", "youngs_modulus": YOUNG, "poisson_ratio": POISSON, "impact_speed": V_REF,
          "restitution": c["e"], "friction": c["mu"], "tangential_damping_ratio": c["ratio"]}
    return runs.scene_dict(c, ct, D, DT)


def build_fesed(c, via="engine"):
    if via == "scene":
        return runs.scene_dem(scene_dict(c))
    return runs.engine_dem(c, contact(c), D, DT)


def history_force(dem, c):
    """The tangential force on grain 1 from its stored history, as gran/hertz/history's single() (compute
    pair/local p1-p3): -a (Kt xi + m_eff gamma_t v_t) at the end-of-step velocities, cut to Coulomb's limit
    (to zero where the history is zero)."""
    state = runs.pair_state(dem)
    if state is None:
        return np.zeros(3)
    xi, n, overlap, vr, vt = state
    kn, kt, gn, gt = lammps_coefficients(c)
    m_eff, r_eff = meff_reff(c)
    a = math.sqrt(r_eff * overlap)
    ft = -a * (kt * xi + m_eff * gt * vt)
    fn = a * (kn * overlap - m_eff * gn * (vr @ n))
    return runs.coulomb_cut(ft, fn, c["mu"], xi)


def run_fesed(c, via="engine", every=None):
    """Samples every `every` (default c['every']) steps: step (S,), x, v, omega, f, torque (S, N, 3) and, for
    pairs, ft_hist (S, 3)."""
    return runs.sample_fesed(build_fesed(c, via), c, every or c["every"], history_force)


# ---------------------------------------------------------------------------------------- LAMMPS
def lammps_input(c, dump, local):
    kn, kt, gn, gt = lammps_coefficients(c)
    return runs.lammps_input(c, dump, local, "hertz/history", f"{kn!r} {kt!r} {gn!r} {gt!r}", 1, D, DT)


def run_lammps(c, workdir, lmp="lmp"):
    """LAMMPS's trajectory of case c (as run_fesed's; ft_hist from pair/local for pairs)."""
    return runs.run_lammps(c, workdir, lammps_input, lmp)


def write_reference(lmp="lmp"):
    return runs.write_reference(REFERENCE, "tests/dem/lammps_hertz_cases.py", CASES, run_lammps, lmp)


def load_reference(name):
    return runs.load_reference(REFERENCE, name)


if __name__ == "__main__":
    print(write_reference(sys.argv[1] if len(sys.argv) > 1 else "lmp"))
