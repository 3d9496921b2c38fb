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

import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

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
    raw = {
        "name": c["name"],
        "run": {"t_end": c["steps"] * DT, "output_every": c["steps"] * DT, "progress": False},
        "domain": {"lo": [-4 * D, -4 * D, -4 * D], "hi": [60 * D, 4 * D, 4 * D]},
        "contact": contact,
        "dem": {"dt": DT, "skin": 0.2 * D, "predict_velocity": False},
        "particles": {"list": [{"position": list(g["x"]), "velocity": list(g["v"]), "omega": list(g["omega"]),
                                "diameter": g["d"], "density": g["rho"]} for g in c["grains"]]},
        "body": {"gravity": [0.0, -c["gravity"], 0.0]},
    }
    if c["kind"] == "wall":
        raw["walls"] = [{"point": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0]}]
    return raw


def build_fesed(c, via="scene"):
    """fesed's DEM for case c, built from a scene ("scene") or straight from the engine ("engine",
    ContactParams with kt and wall friction left to the engine's defaults where the case leaves them)."""
    from fesed.dem import DEM, ContactParams, PlaneWall

    if via == "scene":
        from fesed.runs.dem_only import build_dem
        from fesed.scene.tables import scene_from_dict

        return build_dem(scene_from_dict(fesed_scene_dict(c)))
    gs = c["grains"]
    contact = ContactParams(KN, E, c["mu"], kt=c["kt"], tangential_damping_ratio=c["ratio"],
                            wall_friction=None if c["mu_wall"] == c["mu"] else c["mu_wall"])
    walls = [PlaneWall((0, 0, 0), (0, 1, 0))] if c["kind"] == "wall" else []
    with warnings.catch_warnings():
        # dt = t_c/27 for the unequal pair's lightest-pair estimate (m_eff = m_min/2): still far inside
        # the t_c/10 limit, and LAMMPS integrates the same steps
        warnings.filterwarnings("ignore", message="DEM time step")
        return DEM([g["x"] for g in gs], [g["d"] / 2 for g in gs], [g["rho"] for g in gs], (-4 * D,) * 3,
                   (60 * D, 4 * D, 4 * D), contact=contact, dt=DT, skin=0.2 * D, walls=walls,
                   gravity=(0.0, -c["gravity"], 0.0), v=[g["v"] for g in gs], omega=[g["omega"] for g in gs],
                   predict_velocity=False)


def fesed_pair_history_force(dem, c):
    """The tangential force on grain 1 from its stored history, as LAMMPS's pair single() (compute
    pair/local p1 p2 p3) evaluates it: -(kt xi + m_eff gamma_t v_t) at the end-of-step velocities, cut
    to Coulomb's limit (to zero where the history is zero). Zero when the pair does not touch."""
    x, v, w, r = dem.x, dem.v, dem.omega, dem.radius
    delta = x[0] - x[1]
    dist = math.sqrt(delta @ delta)
    if dist >= r[0] + r[1]:
        return np.zeros(3)
    start, nbr = dem._start, dem._nbr
    k = next(k for k in range(start[0], start[2]) if start[0] <= k < start[1] and nbr[k] == 1
             or start[1] <= k < start[2] and nbr[k] == 0)
    xi = dem._shear[k] * (1.0 if k < start[1] else -1.0)  # history of row 0 against 1
    ct = dem.contact
    n = delta / dist
    meff = pair_meff(c)
    gamma_n = 2 * damping_ratio(E) * math.sqrt(KN * meff)
    vr = v[0] - v[1]
    vt = vr - (vr @ n) * n - np.cross(r[0] * w[0] + r[1] * w[1], n)
    ft = -(ct.kt_value * xi + ct.tangential_damping_ratio * gamma_n * vt)
    fn = KN * (r[0] + r[1] - dist) - gamma_n * (vr @ n)
    fs, fmax = math.sqrt(ft @ ft), ct.friction * abs(fn)
    if fs > fmax:
        ft = ft * (fmax / fs) if math.sqrt(xi @ xi) != 0.0 else np.zeros(3)
    return ft


def run_fesed(c, via="scene", every=None):
    """Trajectory samples every `every` (default c['every']) steps: dict of arrays step (S,), x, v, omega,
    f, torque (S, N, 3), ft_hist (S, 3) (pair cases), wall_hist (S, 3) (wall cases: the stored spring)."""
    dem = build_fesed(c, via)
    every = every or c["every"]
    out = {k: [] for k in ("step", "x", "v", "omega", "f", "torque", "ft_hist", "wall_hist")}
    for s in range(0, c["steps"] + 1, every):
        if s:
            dem.run(every)
        out["step"].append(s)
        for key, arr in (("x", dem.x), ("v", dem.v), ("omega", dem.omega), ("f", dem.force),
                         ("torque", dem.torque)):
            out[key].append(np.array(arr))
        if c["kind"] == "pair":
            out["ft_hist"].append(fesed_pair_history_force(dem, c))
        else:
            out["wall_hist"].append(np.array(dem._wall_shear[0, 0]))
    return {k: np.array(v) for k, v in out.items() if len(v)}


# ---------------------------------------------------------------------------------------- LAMMPS
def lammps_input(c, dump, local):
    zeta = damping_ratio(E)
    meff = pair_meff(c)
    gn = 2 * zeta * math.sqrt(KN / meff)  # per unit effective mass [1/s]
    kt = "NULL" if c["kt"] is None else repr(c["kt"])
    gt = repr(c["ratio"] * gn)
    damp = 1 if c["ratio"] > 0 else 0
    lines = [
        "units si", "atom_style sphere", "dimension 3", "boundary f f f", "newton off",
        "comm_modify vel yes",
        f"region box block {-4 * D!r} {60 * D!r} {-4 * D!r} {4 * D!r} {-4 * D!r} {4 * D!r} units box",
        "create_box 1 box",
    ]
    for i, g in enumerate(c["grains"], start=1):
        lines += [f"create_atoms 1 single {g['x'][0]!r} {g['x'][1]!r} {g['x'][2]!r} units box",
                  f"set atom {i} diameter {g['d']!r}", f"set atom {i} density {g['rho']!r}",
                  f"set atom {i} vx {g['v'][0]!r} vy {g['v'][1]!r} vz {g['v'][2]!r}",
                  f"set atom {i} omega {g['omega'][0]!r} {g['omega'][1]!r} {g['omega'][2]!r}"]
    # the wall case has no pairs, but the pair style gives the neighbour list that atom_style sphere needs
    lines += [f"pair_style gran/hooke/history {KN!r} {kt} {gn!r} {gt} {c['mu']!r} {damp}",
              "pair_coeff * *"]
    every = c["every"]
    if c["kind"] == "pair":
        lines += ["compute pl all pair/local p1 p2 p3 p4", "compute pid all property/local patom1 patom2",
                  f"dump loc all local {every} {local} c_pid[1] c_pid[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4]",
                  "dump_modify loc format float %.17g"]
    else:
        lines += [f"fix wall all wall/gran hooke/history {KN!r} {kt} {gn!r} {gt} {c['mu_wall']!r} {damp} "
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


def _read_dump(path, nrows_of):
    """Blocks of a LAMMPS dump: list of (step, rows as float arrays)."""
    lines = Path(path).read_text().splitlines()
    blocks, i = [], 0
    while i < len(lines):
        assert lines[i].startswith("ITEM: TIMESTEP"), lines[i]
        step = int(lines[i + 1])
        n = int(lines[i + 3])
        head = next(j for j in range(i + 4, len(lines)) if lines[j].startswith("ITEM: ATOMS")
                    or lines[j].startswith("ITEM: ENTRIES"))
        rows = [list(map(float, ln.split())) for ln in lines[head + 1: head + 1 + n]]
        blocks.append((step, np.array(rows, dtype=float).reshape(n, -1) if n else np.zeros((0, 0))))
        i = head + 1 + n
    return blocks


def run_lammps(c, workdir, lmp="lmp"):
    """Run LAMMPS on case c in workdir; the same dict of arrays as run_fesed (ft_hist: pair/local's
    history force on grain 1, zero when not touching; no wall_hist: fix wall/gran does not output it)."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    dump, local = workdir / f"{c['name']}.dump", workdir / f"{c['name']}.local"
    (workdir / "in.lmp").write_text(lammps_input(c, dump.name, local.name))
    subprocess.run([lmp, "-in", "in.lmp", "-log", "none", "-screen", "none", "-nocite"], cwd=workdir,
                   check=True, timeout=60)
    out = {k: [] for k in ("step", "x", "v", "omega", "f", "torque")}
    for step, rows in _read_dump(dump, None):
        out["step"].append(step)
        for key, cols in (("x", slice(1, 4)), ("v", slice(4, 7)), ("omega", slice(7, 10)),
                          ("f", slice(10, 13)), ("torque", slice(13, 16))):
            out[key].append(rows[:, cols])
    res = {k: np.array(v) for k, v in out.items()}
    if c["kind"] == "pair":
        ft = []
        for _, rows in _read_dump(local, None):
            if len(rows) == 0:
                ft.append(np.zeros(3))
                continue
            (a, _b, f1, f2, f3, _fs), = rows
            ft.append(np.array([f1, f2, f3]) * (1.0 if a == 1 else -1.0))
        res["ft_hist"] = np.array(ft)
    return res


def lammps_version(lmp="lmp"):
    text = subprocess.run([lmp, "-h"], capture_output=True, text=True, timeout=30).stdout
    return next(ln.strip() for ln in text.splitlines() if ln.startswith("Large-scale"))


def write_reference(lmp="lmp", workdir=None):
    import tempfile

    ref = {"lammps": lammps_version(lmp), "made_by": "tests/dem/lammps_tangential_cases.py", "cases": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for c in CASES:
            res = run_lammps(c, Path(workdir or tmp) / c["name"], lmp)
            ref["cases"][c["name"]] = {k: v.tolist() for k, v in res.items()}
    REFERENCE.write_text(json.dumps(ref, separators=(",", ":")) + "\n")
    return REFERENCE


def load_reference(name):
    ref = json.loads(REFERENCE.read_text())
    return {k: np.array(v) for k, v in ref["cases"][name].items()}


if __name__ == "__main__":
    print(write_reference(sys.argv[1] if len(sys.argv) > 1 else "lmp"))
