"""Run the same scenes with the code of two checkouts and compare their outputs bit for bit.

    .venv/bin/python tools/bit_for_bit.py OLD_CHECKOUT NEW_CHECKOUT OUT_DIR

Each checkout needs its own .venv (tools/bootstrap.sh there). Compares every particle snapshot (points and
point data), transport.csv, profiles.csv and summary.json profiles; writes OUT_DIR/bitcompare.json. Used to
show that a refactor (issue 19: the package layout) changed no result."""
import json, subprocess, sys, os
from pathlib import Path
import numpy as np
import meshio

OLD, NEW, OUT = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
SF = ["--set", "domain.hi=[0.004780460228890102, 0.075, 0.00276]", "--set", "fluid.column.dt=0.000625",
      "--set", "run.t_end=0.025", "--set", "run.output_every=0.0125", "--set", "sheetflow.phases=[0.0, 0.004]",
      "--set", "sheetflow.sample_every=0.00125"]
CASES = {
    "bed-settle": ["--set", "particles.lattice.counts=[10,8,5]", "--set", "run.t_end=0.004", "--set", "run.output_every=0.002"],
    "two-sphere-collision": [],
    "settling-grain": ["--set", "run.t_end=0.02"],
    "fluidized-bed": ["--set", "run.t_end=0.03", "--set", "run.output_every=0.01"],
    "stokes-layer": ["--set", "run.t_end=0.25", "--set", "run.output_every=0.125"],
    "sheetflow-mini": SF,
}


def run(tree, name, args, out):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tree / ".venv" / "numba-cache"))
    extra = ["--set", f'particles.bed.cache="{out.parent / "beds"}"'] if name == "sheetflow-mini" else []
    p = subprocess.run([str(tree / ".venv/bin/fesed"), "run", name, "--out", str(out), "--no-progress", *args, *extra],
                       cwd=tree, env=env, capture_output=True, text=True)
    if p.returncode:
        print(p.stdout[-2000:], p.stderr[-2000:])
    return p.returncode


rows = []
for name, args in CASES.items():
    a, b = OUT / "old" / name, OUT / "new" / name
    ra, rb = run(OLD, name, args, a), run(NEW, name, args, b)
    same, compared = True, []
    for f in sorted(a.glob("particles_*.vtu")):
        ma, mb = meshio.read(f), meshio.read(b / f.name)
        ok = np.array_equal(ma.points, mb.points) and all(
            np.array_equal(ma.point_data[k], mb.point_data[k]) for k in ma.point_data)
        same &= ok
        compared.append(f.name)
    for f in ("transport.csv", "profiles.csv"):
        if (a / f).exists():
            ok = (a / f).read_bytes() == (b / f).read_bytes()
            same &= ok
            compared.append(f)
    sa, sb = json.loads((a / "summary.json").read_text()), json.loads((b / "summary.json").read_text())
    for key in ("profiles",):
        if key in sa:
            ok = sa[key] == sb[key]
            same &= ok
            compared.append(f"summary.{key}")
    def flat(tree, prefix=""):
        if isinstance(tree, dict):
            return {k2: v2 for k, v in tree.items() for k2, v2 in flat(v, f"{prefix}.{k}").items()}
        return {prefix: tree}

    ma_, mb_ = flat(sa.get("measurements", {})), flat(sb.get("measurements", {}))
    # the physics measured, not the machine: wall times and speeds differ run to run
    num = {k: v for k, v in ma_.items() if isinstance(v, (int, float)) and not isinstance(v, bool)
           and not any(w in k for w in ("wall", "per_s", "timing", "speed_"))}
    ok = all(mb_.get(k) == v for k, v in num.items())
    same &= ok
    compared.append(f"{len(num)} measurements")
    rows.append({"scene": name, "rc": [ra, rb], "bit_for_bit": bool(same), "compared": compared})
    print(name, ra, rb, "SAME" if same else "DIFFERENT", compared, flush=True)
(OUT / "bitcompare.json").write_text(json.dumps(rows, indent=1))
