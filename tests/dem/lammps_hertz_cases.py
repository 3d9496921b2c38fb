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

import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np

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
    raw = {
        "name": c["name"],
        "run": {"t_end": c["steps"] * DT, "output_every": c["steps"] * DT, "progress": False},
        "domain": {"lo": [-4 * D, -4 * D, -4 * D], "hi": [60 * D, 4 * D, 4 * D]},
        "contact": ct,
        "dem": {"dt": DT, "skin": 0.2 * D, "predict_velocity": False},
        "particles": {"list": [{"position": list(g["x"]), "velocity": list(g["v"]), "omega": list(g["omega"]),
                                "diameter": g["d"], "density": g["rho"]} for g in c["grains"]]},
        "body": {"gravity": [0.0, -c["gravity"], 0.0]},
    }
    if c["kind"] == "wall":
        raw["walls"] = [{"point": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0]}]
    return raw


def build_fesed(c, via="engine"):
    from fesed.dem import DEM, PlaneWall

    if via == "scene":
        from fesed.runs.dem_only import build_dem
        from fesed.scene.tables import scene_from_dict

        return build_dem(scene_from_dict(scene_dict(c)))
    gs = c["grains"]
    walls = [PlaneWall((0, 0, 0), (0, 1, 0))] if c["kind"] == "wall" else []
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="DEM time step")
        return DEM([g["x"] for g in gs], [g["d"] / 2 for g in gs], [g["rho"] for g in gs], (-4 * D,) * 3,
                   (60 * D, 4 * D, 4 * D), contact=contact(c), dt=DT, skin=0.2 * D, walls=walls,
                   gravity=(0.0, -c["gravity"], 0.0), v=[g["v"] for g in gs], omega=[g["omega"] for g in gs],
                   predict_velocity=False)


def history_force(dem, c):
    """The tangential force on grain 1 from its stored history, as gran/hertz/history's single() (compute
    pair/local p1-p3): -a (Kt xi + m_eff gamma_t v_t) at the end-of-step velocities, cut to Coulomb's limit
    (to zero where the history is zero)."""
    x, v, w, r = dem.x, dem.v, dem.omega, dem.radius
    delta = x[0] - x[1]
    dist = math.sqrt(delta @ delta)
    if dist >= r[0] + r[1]:
        return np.zeros(3)
    start, nbr = dem._start, dem._nbr
    k = next(k for k in range(start[0], start[2]) if start[0] <= k < start[1] and nbr[k] == 1
             or start[1] <= k < start[2] and nbr[k] == 0)
    xi = dem._shear[k] * (1.0 if k < start[1] else -1.0)
    kn, kt, gn, gt = lammps_coefficients(c)
    m_eff, r_eff = meff_reff(c)
    a = math.sqrt(r_eff * (r[0] + r[1] - dist))
    n = delta / dist
    vr = v[0] - v[1]
    vt = vr - (vr @ n) * n - np.cross(r[0] * w[0] + r[1] * w[1], n)
    ft = -a * (kt * xi + m_eff * gt * vt)
    fn = a * (kn * (r[0] + r[1] - dist) - m_eff * gn * (vr @ n))
    fs, fmax = math.sqrt(ft @ ft), c["mu"] * abs(fn)
    if fs > fmax:
        ft = ft * (fmax / fs) if math.sqrt(xi @ xi) != 0.0 else np.zeros(3)
    return ft


def run_fesed(c, via="engine", every=None):
    """Samples every `every` (default c['every']) steps: step (S,), x, v, omega, f, torque (S, N, 3) and, for
    pairs, ft_hist (S, 3)."""
    dem = build_fesed(c, via)
    every = every or c["every"]
    out = {k: [] for k in ("step", "x", "v", "omega", "f", "torque", "ft_hist")}
    for s in range(0, c["steps"] + 1, every):
        if s:
            dem.run(every)
        out["step"].append(s)
        for key, arr in (("x", dem.x), ("v", dem.v), ("omega", dem.omega), ("f", dem.force),
                         ("torque", dem.torque)):
            out[key].append(np.array(arr))
        if c["kind"] == "pair":
            out["ft_hist"].append(history_force(dem, c))
    return {k: np.array(v) for k, v in out.items() if len(v)}


# ---------------------------------------------------------------------------------------- LAMMPS
def lammps_input(c, dump, local):
    kn, kt, gn, gt = lammps_coefficients(c)
    lines = [
        "units si", "atom_style sphere", "dimension 3", "boundary f f f", "newton off", "comm_modify vel yes",
        f"region box block {-4 * D!r} {60 * D!r} {-4 * D!r} {4 * D!r} {-4 * D!r} {4 * D!r} units box",
        "create_box 1 box",
    ]
    for i, g in enumerate(c["grains"], start=1):
        lines += [f"create_atoms 1 single {g['x'][0]!r} {g['x'][1]!r} {g['x'][2]!r} units box",
                  f"set atom {i} diameter {g['d']!r}", f"set atom {i} density {g['rho']!r}",
                  f"set atom {i} vx {g['v'][0]!r} vy {g['v'][1]!r} vz {g['v'][2]!r}",
                  f"set atom {i} omega {g['omega'][0]!r} {g['omega'][1]!r} {g['omega'][2]!r}"]
    lines += [f"pair_style gran/hertz/history {kn!r} {kt!r} {gn!r} {gt!r} {c['mu']!r} 1", "pair_coeff * *"]
    every = c["every"]
    if c["kind"] == "pair":
        lines += ["compute pl all pair/local p1 p2 p3 p4", "compute pid all property/local patom1 patom2",
                  f"dump loc all local {every} {local} c_pid[1] c_pid[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4]",
                  "dump_modify loc format float %.17g"]
    else:
        lines += [f"fix wall all wall/gran hertz/history {kn!r} {kt!r} {gn!r} {gt!r} {c['mu_wall']!r} 1 "
                  "yplane 0.0 NULL"]
    if c["gravity"]:
        lines.append(f"fix grav all gravity {c['gravity']!r} vector 0 -1 0")
    lines += [
        "fix nve all nve/sphere", f"neighbor {0.2 * D!r} bin", "neigh_modify delay 0 every 1 check yes",
        f"timestep {DT!r}",
        f"dump traj all custom {every} {dump} id x y z vx vy vz omegax omegay omegaz fx fy fz tqx tqy tqz",
        "dump_modify traj sort id format float %.17g", "thermo 0", f"run {c['steps']}",
    ]
    return "\n".join(lines) + "\n"


def run_lammps(c, workdir, lmp="lmp"):
    """LAMMPS's trajectory of case c (as run_fesed's; ft_hist from pair/local for pairs)."""
    import subprocess

    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    dump, local = workdir / f"{c['name']}.dump", workdir / f"{c['name']}.local"
    (workdir / "in.lmp").write_text(lammps_input(c, dump.name, local.name))
    subprocess.run([lmp, "-in", "in.lmp", "-log", "none", "-screen", "none", "-nocite"], cwd=workdir,
                   check=True, timeout=60)
    out = {k: [] for k in ("step", "x", "v", "omega", "f", "torque")}
    for step, rows in lt._read_dump(dump, None):
        out["step"].append(step)
        for key, cols in (("x", slice(1, 4)), ("v", slice(4, 7)), ("omega", slice(7, 10)),
                          ("f", slice(10, 13)), ("torque", slice(13, 16))):
            out[key].append(rows[:, cols])
    res = {k: np.array(v) for k, v in out.items()}
    if c["kind"] == "pair":
        ft = []
        for _, rows in lt._read_dump(local, None):
            if len(rows) == 0:
                ft.append(np.zeros(3))
                continue
            (a, _b, f1, f2, f3, _fs), = rows
            ft.append(np.array([f1, f2, f3]) * (1.0 if a == 1 else -1.0))
        res["ft_hist"] = np.array(ft)
    return res


def write_reference(lmp="lmp"):
    import tempfile

    ref = {"lammps": lt.lammps_version(lmp), "made_by": "tests/dem/lammps_hertz_cases.py", "cases": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for c in CASES:
            res = run_lammps(c, Path(tmp) / c["name"], lmp)
            ref["cases"][c["name"]] = {k: v.tolist() for k, v in res.items()}
    REFERENCE.write_text(json.dumps(ref, separators=(",", ":")) + "\n")
    return REFERENCE


def load_reference(name):
    ref = json.loads(REFERENCE.read_text())
    return {k: np.array(v) for k, v in ref["cases"][name].items()}


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    print(write_reference(sys.argv[1] if len(sys.argv) > 1 else "lmp"))
