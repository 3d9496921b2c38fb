"""What the pair-by-pair LAMMPS comparisons share, whatever the contact law (lammps_tangential_cases.py,
lammps_hertz_cases.py and their tests; the bed comparisons test_lammps_bed.py, test_lammps_hertz.py).

A case is a dict: name, kind ("pair": two grains; "wall": one grain and the plane y = 0), grains (x, v,
omega [m, m/s, 1/s], d [m], rho [kg/m^3]), mu, mu_wall, gravity [m/s^2], steps, every. Only the contact
table (fesed) and the gran style and its coefficients (LAMMPS) differ from law to law.
"""
from __future__ import annotations

import json
import math
import subprocess
import tempfile
import warnings
from pathlib import Path

import numpy as np

TOL = 1e-9  # of each quantity's largest magnitude over a case: only rounding separates the two codes
QUANTITIES = ("x", "v", "omega", "f", "torque", "ft_hist")


# ---------------------------------------------------------------------------------------- fesed
def scene_dict(c, contact, d, dt):
    """Case c as a fesed scene (TOML tables as a dict) with the contact table `contact`; box and skin in
    grain diameters d [m], time step dt [s]."""
    raw = {
        "name": c["name"],
        "run": {"t_end": c["steps"] * dt, "output_every": c["steps"] * dt, "progress": False},
        "domain": {"lo": [-4 * d, -4 * d, -4 * d], "hi": [60 * d, 4 * d, 4 * d]},
        "contact": contact,
        "dem": {"dt": dt, "skin": 0.2 * d, "predict_velocity": False},
        "particles": {"list": [{"position": list(g["x"]), "velocity": list(g["v"]), "omega": list(g["omega"]),
                                "diameter": g["d"], "density": g["rho"]} for g in c["grains"]]},
        "body": {"gravity": [0.0, -c["gravity"], 0.0]},
    }
    if c["kind"] == "wall":
        raw["walls"] = [{"point": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0]}]
    return raw


def scene_dem(raw):
    """fesed's DEM built from a scene dict through the scene layer (its derived defaults exercised)."""
    from fesed.runs.dem_only import build_dem
    from fesed.scene.tables import scene_from_dict

    return build_dem(scene_from_dict(raw))


def engine_dem(c, contact, d, dt):
    """fesed's DEM for case c straight from the engine, with ContactParams `contact` (the box and time
    step of scene_dict)."""
    from fesed.dem import DEM, PlaneWall

    gs = c["grains"]
    walls = [PlaneWall((0, 0, 0), (0, 1, 0))] if c["kind"] == "wall" else []
    with warnings.catch_warnings():
        # the lightest-pair estimate of the time step limit (m_eff = m_min/2) can warn for the unequal pair
        # (dt = t_c/27: still far inside the t_c/10 limit), and LAMMPS integrates the same steps
        warnings.filterwarnings("ignore", message="DEM time step")
        return DEM([g["x"] for g in gs], [g["d"] / 2 for g in gs], [g["rho"] for g in gs], (-4 * d,) * 3,
                   (60 * d, 4 * d, 4 * d), contact=contact, dt=dt, skin=0.2 * d, walls=walls,
                   gravity=(0.0, -c["gravity"], 0.0), v=[g["v"] for g in gs], omega=[g["omega"] for g in gs],
                   predict_velocity=False)


def pair_state(dem):
    """The two grains' contact as LAMMPS's pair single() sees it, or None where they do not touch:
    (xi [m], the stored tangential history of grain 0 against 1; n, the unit normal from 1 to 0; overlap
    [m]; vr = v_0 - v_1 and vt, the tangential contact-point velocity [m/s])."""
    x, v, w, r = dem.x, dem.v, dem.omega, dem.radius
    delta = x[0] - x[1]
    dist = math.sqrt(delta @ delta)
    if dist >= r[0] + r[1]:
        return None
    start, nbr = dem._start, dem._nbr
    k = next(k for k in range(start[0], start[2]) if start[0] <= k < start[1] and nbr[k] == 1
             or start[1] <= k < start[2] and nbr[k] == 0)
    xi = dem._shear[k] * (1.0 if k < start[1] else -1.0)  # history of row 0 against 1
    n = delta / dist
    vr = v[0] - v[1]
    vt = vr - (vr @ n) * n - np.cross(r[0] * w[0] + r[1] * w[1], n)
    return xi, n, r[0] + r[1] - dist, vr, vt


def coulomb_cut(ft, fn, mu, xi):
    """ft cut to Coulomb's limit mu |fn|, and to zero where the history xi is zero (pair single())."""
    fs, fmax = math.sqrt(ft @ ft), mu * abs(fn)
    if fs > fmax:
        ft = ft * (fmax / fs) if math.sqrt(xi @ xi) != 0.0 else np.zeros(3)
    return ft


def sample_fesed(dem, c, every, history_force, wall_history=False):
    """Samples of dem every `every` steps up to c['steps']: dict of arrays step (S,), x, v, omega, f,
    torque (S, N, 3) and ft_hist (S, 3) (pairs: history_force(dem, c) [N]) or, with wall_history, wall_hist
    (S, 3) (walls: the stored spring [m])."""
    out = {k: [] for k in ("step", "x", "v", "omega", "f", "torque", "ft_hist", "wall_hist")}
    for s in range(0, c["steps"] + 1, every):
        if s:
            dem.run(every)
        out["step"].append(s)
        for key, arr in (("x", dem.x), ("v", dem.v), ("omega", dem.omega), ("f", dem.force),
                         ("torque", dem.torque)):
            out[key].append(np.array(arr))
        if c["kind"] == "pair":
            out["ft_hist"].append(history_force(dem, c))
        elif wall_history:
            out["wall_hist"].append(np.array(dem._wall_shear[0, 0]))
    return {k: np.array(v) for k, v in out.items() if len(v)}


# ---------------------------------------------------------------------------------------- LAMMPS
def lammps_input(c, dump, local, style, coefficients, damp, d, dt):
    """LAMMPS input for case c: pair_style gran/<style> and, for walls, fix wall/gran <style>, both with
    `coefficients` (Kn Kt gamma_n gamma_t as text), the case's friction and dampflag `damp`; trajectory
    dumped to `dump`, the pair's history force (compute pair/local) to `local`."""
    lines = [
        "units si", "atom_style sphere", "dimension 3", "boundary f f f", "newton off", "comm_modify vel yes",
        f"region box block {-4 * d!r} {60 * d!r} {-4 * d!r} {4 * d!r} {-4 * d!r} {4 * d!r} units box",
        "create_box 1 box",
    ]
    for i, g in enumerate(c["grains"], start=1):
        lines += [f"create_atoms 1 single {g['x'][0]!r} {g['x'][1]!r} {g['x'][2]!r} units box",
                  f"set atom {i} diameter {g['d']!r}", f"set atom {i} density {g['rho']!r}",
                  f"set atom {i} vx {g['v'][0]!r} vy {g['v'][1]!r} vz {g['v'][2]!r}",
                  f"set atom {i} omega {g['omega'][0]!r} {g['omega'][1]!r} {g['omega'][2]!r}"]
    # the wall case has no pairs, but the pair style gives the neighbour list that atom_style sphere needs
    lines += [f"pair_style gran/{style} {coefficients} {c['mu']!r} {damp}", "pair_coeff * *"]
    every = c["every"]
    if c["kind"] == "pair":
        lines += ["compute pl all pair/local p1 p2 p3 p4", "compute pid all property/local patom1 patom2",
                  f"dump loc all local {every} {local} c_pid[1] c_pid[2] c_pl[1] c_pl[2] c_pl[3] c_pl[4]",
                  "dump_modify loc format float %.17g"]
    else:
        lines += [f"fix wall all wall/gran {style} {coefficients} {c['mu_wall']!r} {damp} yplane 0.0 NULL"]
    if c["gravity"]:
        lines.append(f"fix grav all gravity {c['gravity']!r} vector 0 -1 0")
    lines += [
        "fix nve all nve/sphere", f"neighbor {0.2 * d!r} bin", "neigh_modify delay 0 every 1 check yes",
        f"timestep {dt!r}",
        f"dump traj all custom {every} {dump} id x y z vx vy vz omegax omegay omegaz fx fy fz tqx tqy tqz",
        "dump_modify traj sort id format float %.17g", "thermo 0", f"run {c['steps']}",
    ]
    return "\n".join(lines) + "\n"


def read_dump(path):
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


def run_lammps(c, workdir, input_text, lmp="lmp"):
    """Run LAMMPS on case c in workdir with the input input_text(c, dump name, local name); the dict of
    arrays of sample_fesed (ft_hist: pair/local's history force on grain 1, zero when not touching; no
    wall_hist: fix wall/gran does not output it)."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    dump, local = workdir / f"{c['name']}.dump", workdir / f"{c['name']}.local"
    (workdir / "in.lmp").write_text(input_text(c, dump.name, local.name))
    subprocess.run([lmp, "-in", "in.lmp", "-log", "none", "-screen", "none", "-nocite"], cwd=workdir,
                   check=True, timeout=60)
    out = {k: [] for k in ("step", "x", "v", "omega", "f", "torque")}
    for step, rows in read_dump(dump):
        out["step"].append(step)
        for key, cols in (("x", slice(1, 4)), ("v", slice(4, 7)), ("omega", slice(7, 10)),
                          ("f", slice(10, 13)), ("torque", slice(13, 16))):
            out[key].append(rows[:, cols])
    res = {k: np.array(v) for k, v in out.items()}
    if c["kind"] == "pair":
        ft = []
        for _, rows in read_dump(local):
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


def write_reference(reference, made_by, cases, run, lmp="lmp", workdir=None):
    """Run LAMMPS (run(c, workdir, lmp)) on every case and write the trajectories to `reference` (JSON)."""
    ref = {"lammps": lammps_version(lmp), "made_by": made_by, "cases": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for c in cases:
            res = run(c, Path(workdir or tmp) / c["name"], lmp)
            ref["cases"][c["name"]] = {k: v.tolist() for k, v in res.items()}
    reference.write_text(json.dumps(ref, separators=(",", ":")) + "\n")
    return reference


def load_reference(reference, name):
    ref = json.loads(reference.read_text())
    return {k: np.array(v) for k, v in ref["cases"][name].items()}


# ---------------------------------------------------------------------------------------- tests
def live_runner(cases, tmp_path_factory, lmp, still_runs):
    """Case name -> LAMMPS's trajectory (cases.run_lammps), run on first use; skips the test where `lmp`
    is absent (still_runs: the test that compares with the committed reference instead)."""
    import pytest

    if lmp is None:
        pytest.skip(f"LAMMPS (`lmp`) is not on PATH: the live comparison needs it ({still_runs} still runs)")
    done = {}

    def get(name):
        if name not in done:
            done[name] = cases.run_lammps(cases.case(name), tmp_path_factory.mktemp(name), lmp)
        return done[name]

    return get


def assert_same_trajectory(ours, ref, name, floor=None):
    """ours equals LAMMPS's ref to TOL of each quantity's largest magnitude, or of floor[key] where that is
    larger (a quantity LAMMPS has identically zero is compared on the scale of the one it derives from)."""
    assert np.array_equal(ours["step"], ref["step"])
    floor = floor or {}
    report = []
    for key in QUANTITIES:
        if key not in ref:
            continue
        scale = max(np.abs(ref[key]).max(), floor.get(key, 0.0))
        err = np.abs(ours[key] - ref[key]).max() / scale
        report.append(f"{key} {err:.1e}")
        assert err <= TOL, f"{name}: {key} differs from LAMMPS by {err:.2e} of its largest value {scale:.3e}"
    print(name, ", ".join(report))


def run_beside(proc, run):
    """run() while the LAMMPS subprocess proc (or None) runs alongside; proc is killed if run() fails."""
    try:
        return run()
    except BaseException:
        if proc is not None:
            proc.kill()
            proc.wait()
        raise


def assert_bed_agrees(ours, ref, source, tol=0.03):
    """The settled bed's solid fraction and mean pair contacts in the slab within tol (relative) of
    LAMMPS's (ref, from `source`)."""
    report = (f"fesed phi={ours['solid_fraction']:.4f} cn={ours['mean_contacts']:.3f}; "
              f"LAMMPS ({source}) phi={ref['solid_fraction']:.4f} cn={ref['mean_contacts']:.3f}")
    print(report)
    for key in ("solid_fraction", "mean_contacts"):
        rel = abs(ours[key] - ref[key]) / ref[key]
        assert rel <= tol, f"{key} differs by {100 * rel:.1f} % (> {100 * tol:.0f} %): {report}"
