"""Every kind of bad input to ``fesed run``, in one table: bad scene values (sizes, densities, stiffness,
restitution, friction, time steps, positions), unknown drag laws and models, wrong types, missing and
unknown keys, unreadable scene files, bad ``--set`` syntax, bad ``--checkpoint-every``, bad ``--restart``
and output folders that cannot be written.

Each case runs the CLI (fesed.cli.main) into an existing output folder that holds a sentinel file and the
summary.json of an earlier run, with ``--overwrite`` (so only the bad input can stop it) and checks: exit
status 2, one error (one line) on stderr naming the key and the offending value, no traceback, and the
folder exactly as it was (same files, bytes and modification times).

More variants per table live in tests/fesed/test_fesed_scene_errors.py (DEM), test_fesed_fluid_errors.py
(fluid) and test_fesed_coupled_errors.py (coupled); this table is the overview, one or more cases per kind.
Meshes: no scene key reads a mesh file yet (the channel and the column build their meshes), so there is
no unreadable-mesh case at the CLI.
"""

from __future__ import annotations

import gzip
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from fesed.cli import main
from fesed.scene.threads import available_threads

BED, TWO, SG = "bed-settle", "two-sphere-collision", "settling-grain"
ONE_D = "stokes-layer-1dv"
CHANNEL = "stokes-layer"
CORES = available_threads()[0]  # where this test runs: one more thread than that is refused
LONG = "n" * 300  # a file name longer than NAME_MAX (255 bytes)

GOOD_FILE = """
name = "file-scene"
[run]
t_end = 4e-6
output_every = 2e-6
[domain]
lo = [0.0, 0.0, 0.0]
hi = [1e-3, 1e-3, 1e-3]
[contact]
kn = 20.0
restitution = 0.5
friction = 0.4
[dem]
dt = 1e-6
[[particles.list]]
position = [5e-4, 5e-4, 5e-4]
diameter = 2.7e-4
density = 2650.0
"""


@dataclass(frozen=True)
class Case:
    """argv after ``run`` ({FILE}: the scene file written from ``text``; {OUT}: the output folder; {CKPT}:
    a finished run with checkpoints); the key and the value the error must name; ``out``: how the output
    folder is passed ("overwrite": --out OUT --overwrite; "given": argv names it; "readonly")."""

    argv: tuple[str, ...]
    key: str
    value: str | None
    text: str | bytes | None = None
    out: str = "overwrite"
    also: tuple[str, ...] = field(default=())


def S(scene: str, *overrides: str, key: str, value: str | None, also=()) -> Case:
    return Case((scene, *[a for o in overrides for a in ("--set", o)]), key, value, also=tuple(also))


def F(text: str, key: str, value: str | None, also=()) -> Case:
    return Case(("{FILE}",), key, value, text=text, also=tuple(also))


def without_list(text: str) -> str:
    """``text`` without its [[particles.list]] entry."""
    return text[: text.index("[[particles.list]]")]


# issue 20: one or more cases per defect; each of them failed on ad8bf6f (a traceback, a run that started,
# a hang, a blow-up at step 1 or a message without the key, the value or the range)
ISSUE_20 = {
    # 4: thread counts against the cores (NUMBA_NUM_THREADS if set)
    "dem.threads above the cores": S(TWO, f"dem.threads={CORES + 1}", key="dem.threads", value=str(CORES + 1),
                                     also=[f"[1, {CORES}]"]),
    "dem.threads far above the cores": S(BED, "dem.threads=100000", key="dem.threads", value="100000",
                                         also=[f"[1, {CORES}]"]),
    "coupling.threads above the cores": S(SG, f"coupling.threads={CORES + 1}", "run.t_end=4e-4",
                                          key="coupling.threads", value=str(CORES + 1),
                                          also=[f"[1, {CORES}]"]),
    "dem.threads above the cores in a file": F(GOOD_FILE.replace("dt = 1e-6",
                                                                 f"dt = 1e-6\nthreads = {CORES + 1}"),
                                               key="dem.threads", value=str(CORES + 1)),
    # 5: files that are not UTF-8, no particles, grains whose mass is not a finite number, long names
    "gzip-compressed scene file": F(gzip.compress(GOOD_FILE.encode(), mtime=0), key="not a UTF-8 text file",
                                    value="0x8b", also=["binary data"]),
    "Latin-1 scene file": F(("# S\u00e9diment fin\n" + GOOD_FILE).encode("latin-1"),
                            key="not a UTF-8 text file",
                            value="0xe9", also=["Latin-1"]),
    "UTF-16 scene file": F(GOOD_FILE.encode("utf-16"), key="not a UTF-8 text file", value="0xff",
                           also=["UTF-16", "byte-order mark"]),
    "UTF-16 scene file without a byte-order mark": F(GOOD_FILE.encode("utf-16-be"),
                                                     key="not a UTF-8 text file",
                                                     value="NUL", also=["UTF-16"]),
    "empty particle list by --set": S(TWO, "particles.list=[]", key="particles.list", value="[]",
                                      also=["no particles"]),
    "empty particle list in a file": F(without_list(GOOD_FILE) + "[particles]\nlist = []\n",
                                       key="particles.list",
                                       value="[]"),
    "diameter 1e-300 (mass underflows)": S(TWO, "particles.list[0].diameter=1e-300",
                                           key="particles.list[0].diameter", value="1e-300", also=["mass 0"]),
    "lattice diameter 1e-300": S(BED, "particles.lattice.diameter=1e-300", key="particles.lattice.diameter",
                                 value="1e-300"),
    "density 1e308 (mass overflows)": S(TWO, "particles.list[0].density=1e+308",
                                        key="particles.list[0].density",
                                        value="1e+308", also=["mass inf"]),
    "lattice density 1e308": S(BED, "particles.lattice.density=1e308", key="particles.lattice.density",
                               value="1e+308"),
    "gravity whose weight overflows": S(TWO, "body.gravity=[1e308, 1e308, 0]", key="body.gravity",
                                        value="1e+308", also=["weight inf"]),
    "--out component over 255 bytes": Case((TWO, "--out", "{OUT}/" + LONG), "--out", "300 bytes", out="given",
                                           also=("[1, 255]",)),
    "--out parent component over 255 bytes": Case((TWO, "--out", "{OUT}/" + LONG + "/run"), "--out",
                                                  "300 bytes",
                                                  out="given"),
    "--restart component over 255 bytes": Case(("--restart", "{OUT}/" + LONG), "--restart", "300 bytes",
                                               out="given"),
    "scene file name over 255 bytes": Case(("{OUT}/" + LONG + ".toml",), "cannot read scene file",
                                           "File name too long"),
    # 6: work that can never finish; the limits and their override keys
    "dem.dt 1e-300 (4e296 steps)": S(TWO, "dem.dt=1e-300", key="dem.dt", value="1e-300",
                                     also=["t_c/10000", "[8.40639e-09, 4.20319e-06]"]),
    "dem.dt below t_c/10000": S(TWO, "dem.dt=5e-9", key="dem.dt", value="5e-09", also=["t_c/10000"]),
    "output every 1e-12 s (54 GB)": S(BED, "run.output_every=1e-12", key="run.output_every", value="1e-12",
                                      also=["GB in all", "run.max_output_gb = 20 GB"]),
    "end time 1000 s (1.25e9 steps)": S(TWO, "run.t_end=1e3", "output.particles=false", key="run.t_end",
                                        value="1000", also=["1.25e+09 steps", "run.max_steps = 1e+08"]),
    "end time 1e300 s": S(TWO, "run.t_end=1e300", key="run.t_end", value="1e+300", also=["[1, 1e+08]"]),
    "fluid end time 1e9 s": S(ONE_D, "run.t_end=1e9", key="run.t_end", value="1e+09",
                              also=["fluid.column.dt"]),
    "fluid dt 1e-300": S(ONE_D, "fluid.column.dt=1e-300", key="fluid.column.dt", value="1e-300",
                         also=["run.max_steps"]),
    "channel fields of 42 GB": S(CHANNEL, "fluid.channel.nx=400000", key="run.output_every", value="0.125",
                                 also=["GB in all"]),
    "run.max_steps below the planned steps": S(TWO, "run.max_steps=100", key="run.max_steps = 100",
                                               value="plans 500 steps"),
    "run.max_output_gb below the planned volume": S(TWO, "run.max_output_gb=1e-6",
                                                    key="run.max_output_gb = 1e-06",
                                                    value="GB in all"),
    "run.max_steps zero": S(TWO, "run.max_steps=0", key="run.max_steps", value="0", also=["(0, inf)"]),
    "run.max_output_gb negative": S(TWO, "run.max_output_gb=-1", key="run.max_output_gb", value="-1",
                                    also=["(0, inf)", "units: GB"]),
    "run.max_steps not a number": S(TWO, 'run.max_steps="lots"', key="run.max_steps", value="lots",
                                    also=["expected a number"]),
    # 7: empty names
    "empty scene name": Case(("",), "SCENE", "''", also=("empty scene name",)),
    "blank scene name": Case(("  ",), "SCENE", "'  '", also=("empty scene name",)),
    "empty --out": Case((TWO, "--out", ""), "--out", "''", out="given", also=("empty folder name",)),
    "empty --restart": Case(("--restart", ""), "--restart", "''", out="given", also=("empty folder name",)),
    # 9: an initial state beyond the blow-up detectors
    "initial speed above the derived max_speed": S(TWO, "particles.list[0].velocity=[1e3, 0, 0]",
                                                   key="particles.list[0].velocity", value="1000",
                                                   also=["dem.max_speed = 16.875"]),
    "initial speed above a given max_speed": S(TWO, "dem.max_speed=0.05", key="particles.list[0].velocity",
                                               value="0.1", also=["dem.max_speed = 0.05"]),
    "initial speed 1e308": S(TWO, "particles.list[1].velocity=[-1e308, 0, 0]",
                             key="particles.list[1].velocity",
                             value="1e+308"),
    # 10: messages
    "scene path is a folder": Case(("{OUT}/..",), "is a folder", "{OUT}/..", also=("not a scene file",)),
    "scene path is a run folder": Case(("{OUT}",), "is a folder", "{OUT}", also=("{OUT}/scene.toml",)),
    "lattice behind a wall": S(BED, "walls[0].point=[0, 0.005, 0]", key="particles.lattice",
                               value="behind walls[0] by 0.0047165 m"),
    "listed grain behind a wall": S(TWO, "walls=[{point=[0, 0, 0], normal=[1, 0, 0]}]",
                                    key="particles.list[0]",
                                    value="behind walls[0] by 0.0001485 m"),
    "listed grain overlapping a wall": S(TWO, "walls=[{point=[-2.5e-4, 0, 0], normal=[1, 0, 0]}]",
                                         key="particles.list[0]", value="0.0001015 m from the wall",
                                         also=["radius 0.000135 m"]),
    "stiffness 1e308 (t_c underflows)": S(TWO, "contact.kn=1e308", key="contact.kn", value="1e+308",
                                          also=["t_c"]),
    # 11: accepted without a word
    "duplicate wall": S(BED,
                        "walls=[{point=[0, 0, 0], normal=[0, 1, 0]}, {point=[0, 0, 0], normal=[0, 1, 0]}]",
                        key="walls[1]", value="normal = [0.0, 1.0, 0.0]", also=["same plane as walls[0]"]),
    "duplicate wall, other point and normal length": S(
        BED, "walls=[{point=[0, 0, 0], normal=[0, 1, 0]}, {point=[0.005, 0, 0.001], normal=[0, 2, 0]}]",
        key="walls[1]", value="normal = [0.0, 2.0, 0.0]", also=["same plane as walls[0]"]),
    "friction 1e4": S(TWO, "contact.friction=1e4", key="contact.friction", value="10000", also=["[0, 10]"]),
    "wall friction 1e4": S(BED, "contact.wall_friction=1e4", key="contact.wall_friction", value="10000",
                           also=["[0, 10]"]),
    "friction 11 in a file": F(GOOD_FILE.replace("friction = 0.4", "friction = 11.0"), key="contact.friction",
                               value="11"),
    "grain bigger than a wall-less box": S(TWO, "particles.list=[{position=[0, 0, 0], diameter=3e-3, "
                                           "density=2650}]", "measure.collision=false",
                                           key="particles.list[0].diameter", value="0.003",
                                           also=["larger than the domain"]),
    # gaps found after the first pass: a stiff tangential spring, a wave the fluid step cannot follow, a
    # filter wider than the water
    "kt 1e308 (tangential period 0)": S(BED, "contact.kt=1e308", key="contact.kt", value="1e+308",
                                        also=["tangential period"]),
    "kt 10 kn in a file": F(GOOD_FILE.replace("friction = 0.4", "friction = 0.4\nkt = 200.0"),
                            key="contact.kt", value="200", also=["2/7 kn"]),
    "wave period below the fluid step": S(ONE_D, "fluid.forcing.period=1e-300", key="fluid.column.dt",
                                          value="0.025", also=["fluid.forcing.period = 1e-300 s"]),
    "fluid step above a tenth of the period": S(ONE_D, "fluid.column.dt=0.6", key="fluid.column.dt",
                                                value="0.6", also=["(0, 0.5]"]),
    "bandwidth 1e308": S("sheetflow-mini", "coupling.bandwidth=1e308", key="coupling.bandwidth",
                         value="1e+308", also=["[0, 0.075]"]),
}


CASES = {
    # sizes, densities, stiffness
    "negative grain diameter": S(BED, "particles.lattice.diameter=-2.7e-4", key="particles.lattice.diameter",
                                 value="-0.00027", also=["(0, inf)", "units: m"]),
    "zero grain diameter": S(TWO, "particles.list[0].diameter=0", key="particles.list[0].diameter",
                             value="0"),
    "zero lattice spacing": S(BED, "particles.lattice.spacing=0", key="particles.lattice.spacing", value="0"),
    "zero-size domain": S(BED, "domain.hi=[0.0, 0.02673, 0.00594]", key="domain.hi[0]", value="0 m"),
    "zero lattice count": S(BED, "particles.lattice.counts=[0, 31, 20]", key="particles.lattice.counts[0]",
                            value="0"),
    "negative density": S(TWO, "particles.list[1].density=-2650", key="particles.list[1].density",
                          value="-2650", also=["units: kg/m3"]),
    "zero lattice density": S(BED, "particles.lattice.density=0", key="particles.lattice.density", value="0"),
    "negative fluid density": S(ONE_D, "fluid.column.rho=-1000", key="fluid.column.rho", value="-1000"),
    "negative buoyancy density": S(BED, "body.buoyancy_density=-1", key="body.buoyancy_density", value="-1"),
    "zero normal stiffness": S(BED, "contact.kn=0", key="contact.kn", value="0", also=["units: N/m"]),
    "negative normal stiffness": S(TWO, "contact.kn=-20", key="contact.kn", value="-20"),
    "negative tangential stiffness": S(BED, "contact.kt=-1", key="contact.kt", value="-1"),
    "zero skin": S(BED, "dem.skin=0", key="dem.skin", value="0"),
    # restitution in (0, 1], friction >= 0
    "restitution zero": S(BED, "contact.restitution=0", key="contact.restitution", value="0",
                          also=["(0, 1]"]),
    "restitution above one": S(TWO, "contact.restitution=1.5", key="contact.restitution", value="1.5"),
    "restitution negative": S(TWO, "contact.restitution=-0.3", key="contact.restitution", value="-0.3"),
    "negative friction": S(BED, "contact.friction=-0.1", key="contact.friction", value="-0.1",
                           also=["[0, inf)"]),
    "negative wall friction": S(BED, "contact.wall_friction=-0.5", key="contact.wall_friction", value="-0.5"),
    # time steps
    "dt above t_c/20": S(BED, "dem.dt=2e-5", key="dem.dt", value="2e-05", also=["t_c/20", "units: s"]),
    "dt above t_c/10 (half-step velocity)": S(BED, "dem.dt=1.6e-5", "dem.predict_velocity=false", key="dem.dt",
                                              value="1.6e-05", also=["t_c/10", "(0, 1.45666e-05]"]),
    "negative dt": S(TWO, "dem.dt=-1e-6", key="dem.dt", value="-1e-06"),
    "zero fluid dt": S(ONE_D, "fluid.column.dt=0", key="fluid.column.dt", value="0"),
    "fluid dt not a multiple of dem.dt": S(SG, "dem.dt=3e-6", key="fluid.column.dt", value="3e-06"),
    "zero output interval": S(BED, "run.output_every=0", key="run.output_every", value="0"),
    "negative end time": S(TWO, "run.t_end=-1", key="run.t_end", value="-1"),
    # particles outside the domain
    "particle outside the domain": S(TWO, "particles.list[0].position=[0.5, 0, 0]",
                                     key="particles.list[0].position", value="0.5"),
    "lattice outside the domain": S(BED, "particles.lattice.origin=[0, 0.03, 0]", key="particles.lattice",
                                    value="origin = [0, 0.03, 0] m", also=["outside the domain"]),
    "grain above the fluid column": S(SG, "particles.list[0].position=[0.005, 0.03, 0.005]",
                                      key="particles.list[0].position", value="0.03"),
    # models by name
    "unknown drag law": S(SG, "coupling.drag=stoke", key="coupling.drag", value="'stoke'",
                          also=["did you mean 'stokes'"]),
    "drag law in the wrong case": S(SG, "coupling.drag=Stokes", key="coupling.drag", value="'Stokes'"),
    "unknown closure": S(ONE_D, "fluid.column.closure=k-omga", key="fluid.column.closure", value='"k-omga"'),
    "unknown fluid mode": S(ONE_D, "fluid.mode=chanel", key="fluid.mode", value='"chanel"'),
    "negative viscosity": S(ONE_D, "fluid.column.nu=-1e-6", key="fluid.column.nu", value="-1e-06"),
    "eps_s cap above one": S(SG, "coupling.eps_s_cap=1.5", key="coupling.eps_s_cap", value="1.5"),
    # wrong types
    "string for a number": S(BED, 'run.t_end="soon"', key="run.t_end", value="soon",
                             also=["expected a number"]),
    "float for an integer": S(BED, "dem.threads=1.5", key="dem.threads", value="1.5",
                              also=["expected an integer"]),
    "integer for a boolean": S(TWO, "domain.periodic=[false, 1, false]", key="domain.periodic[1]", value="1",
                               also=["expected a boolean"]),
    "string for a number in a file": F(GOOD_FILE.replace("density = 2650.0", 'density = "heavy"'),
                                       key="particles.list[0].density", value="heavy"),
    "non-finite velocity": S(TWO, "particles.list[0].velocity=[nan, 0, 0]",
                             key="particles.list[0].velocity[0]", value="nan"),
    # missing and unknown keys
    "missing required key": F(GOOD_FILE.replace("kn = 20.0\n", ""), key="contact.kn", value=None,
                              also=["missing required key", "N/m"]),
    "hertz-mindlin without a Young's modulus": F(GOOD_FILE.replace("kn = 20.0\n", 'law = "hertz-mindlin"\n'
                                                                   "impact_speed = 0.1\n"),
                                                 key="contact.youngs_modulus", value=None,
                                                 also=["missing required key", "Pa"]),
    "hertz-mindlin with the linear kn": F(GOOD_FILE.replace("kn = 20.0\n", 'law = "hertz-mindlin"\n'
                                                            "kn = 20.0\nyoungs_modulus = 5e6\n"
                                                            "impact_speed = 0.1\n"),
                                          key="contact.kn", value="20", also=["linear law"]),
    "unknown contact law": S(TWO, 'contact.law="hooke"', key="contact.law", value='"hooke"',
                             also=["hertz-mindlin"]),
    "missing end time": F(GOOD_FILE.replace("t_end = 4e-6\n", ""), key="run.t_end", value=None,
                          also=["missing required key"]),
    "missing table": F(GOOD_FILE.replace("[contact]\nkn = 20.0\nrestitution = 0.5\nfriction = 0.4\n", ""),
                       key="[contact]", value=None, also=["missing required table"]),
    "unknown key by --set": S(BED, "contact.restitutoin=0.5", key="contact.restitutoin", value=None,
                              also=["did you mean 'contact.restitution'"]),
    "unknown key in a file": F(GOOD_FILE.replace("[dem]\n", "[dem]\nd_t = 1e-6\n"), key="dem.d_t", value=None,
                               also=["unknown key"]),
    # scene files
    "missing scene file": Case(("{OUT}/../no-such-scene.toml",), key="no such scene file",
                               value="no-such-scene.toml"),
    "unreadable scene file (invalid TOML)": F(GOOD_FILE.replace("kn = 20.0", "kn = = 20"), key="invalid TOML",
                                              value="line"),
    # --set syntax
    "--set without a value": S(BED, "run.t_end", key="--set", value="'run.t_end'", also=["KEY=VALUE"]),
    "--set with a broken literal": S(BED, "run.t_end=[1,", key="run.t_end", value="'[1,'"),
    # --checkpoint-every
    "--checkpoint-every negative": Case((TWO, "--checkpoint-every", "-1"), "--checkpoint-every", "-1",
                                        also=("units: s",)),
    "--checkpoint-every zero": Case((TWO, "--checkpoint-every", "0"), "--checkpoint-every", "0"),
    "--checkpoint-every not a number": Case((TWO, "--checkpoint-every", "often"), "--checkpoint-every",
                                            "'often'"),
    "--checkpoint-every NaN": Case((TWO, "--checkpoint-every", "nan"), "--checkpoint-every", "nan"),
    "--checkpoint-every below one step": Case((TWO, "--checkpoint-every", "1e-9"), "--checkpoint-every",
                                              "1e-09", also=("[8e-07, inf)",)),
    "--checkpoint-every infinite": Case((TWO, "--checkpoint-every", "inf"), "--checkpoint-every", "inf"),
    # --restart
    "--restart of a folder without a checkpoint": Case(("--restart", "{OUT}"), "--restart", "{OUT}",
                                                       out="given", also=("no checkpoint",)),
    "--restart of a missing folder": Case(("--restart", "{OUT}/nowhere"), "--restart", "nowhere", out="given",
                                          also=("no such folder",)),
    "--restart with a scene": Case((TWO, "--restart", "{OUT}"), "SCENE", "'two-sphere-collision'",
                                   out="given"),
    "--restart with --out": Case(("--restart", "{CKPT}", "--out", "{OUT}"), "--out", "{OUT}", out="given"),
    "--restart that changes the physics": Case(("--restart", "{CKPT}", "--set", "contact.kn=30"),
                                               "contact.kn", "30", out="given", also=("differs", "20")),
    "--restart that ends before its checkpoint": Case(("--restart", "{CKPT}", "--set", "run.t_end=1e-4"),
                                                      "run.t_end", "0.0001", out="given",
                                                      also=("[0.0004, inf)",)),
    "--restart with a step that misses the checkpoint time": Case(
        ("--restart", "{CKPT}", "--set", "dem.dt=7e-7", "--set", "run.t_end=8e-4"), "dem.dt", "7e-07",
        out="given", also=("not a multiple",)),
    # output folders
    "output folder not writable": Case((TWO,), "output folder", "{OUT}", out="readonly",
                                       also=("not writable",)),
    "output folder is a file": Case((TWO, "--out", "{OUT}/sentinel.txt"), "output folder", "sentinel.txt",
                                    out="given", also=("not a folder",)),
    "output folder not empty, no --overwrite": Case((TWO, "--out", "{OUT}"), "output folder", "{OUT}",
                                                    out="given", also=("not empty", "--overwrite")),
    **ISSUE_20,
}


def tree(folder: Path) -> dict:
    """Every file under ``folder``: relative path -> (bytes, modification time in ns)."""
    return {str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def checkpointed_run(tmp_path_factory) -> Path:
    """A finished two-sphere run (t_end 4e-4 s) with checkpoints, to restart with bad arguments."""
    out = tmp_path_factory.mktemp("ckpt") / "two"
    assert main(["run", TWO, "--out", str(out), "--checkpoint-every", "1e-4", "--no-progress"]) == 0
    return out


def previous_run_folder(tmp_path: Path) -> Path:
    out = tmp_path / "out"
    out.mkdir()
    (out / "sentinel.txt").write_text("my notes: do not lose\n")
    (out / "summary.json").write_text(json.dumps({"status": "ok", "scene_name": "earlier run"}) + "\n")
    return out


def _readonly_folder(tmp_path: Path) -> Path:
    out = previous_run_folder(tmp_path)
    os.chmod(out, 0o555)
    if os.geteuid() != 0:
        return out
    os.chmod(out, 0o755)  # root writes anywhere by permission; use a place that refuses even root
    probe = Path("/sys/fesed-badinput-probe")
    try:
        probe.mkdir()
    except OSError:
        return probe
    probe.rmdir()
    pytest.skip("no folder here refuses writing to root")


@pytest.mark.parametrize("case", CASES.values(), ids=CASES.keys())
def test_bad_input_is_one_clear_error_and_leaves_the_folder_alone(case, tmp_path, capsys, request):
    out = _readonly_folder(tmp_path) if case.out == "readonly" else previous_run_folder(tmp_path)
    ckpt = request.getfixturevalue("checkpointed_run") if any("{CKPT}" in a for a in case.argv) else None
    path = tmp_path / "scene.toml"
    if isinstance(case.text, bytes):
        path.write_bytes(case.text)
    elif case.text is not None:
        path.write_text(case.text)
    subst = {"{FILE}": str(path), "{OUT}": str(out), "{CKPT}": str(ckpt)}

    def fill(text):
        for k, v in subst.items():
            text = text.replace(k, v)
        return text

    argv = ["run", *map(fill, case.argv), "--no-progress"]
    if case.out in ("overwrite", "readonly"):
        argv += ["--out", str(out), "--overwrite"]
    watched = [p for p in (out, ckpt) if p is not None and p.exists()]
    before = [tree(p) for p in watched]

    rc = main(argv)
    err = capsys.readouterr().err

    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fesed: error: "), err
    for text in (case.key, case.value, *case.also):
        if text is not None:
            assert fill(text) in err, f"{fill(text)!r} not in the error:\n{err}"
    assert [tree(p) for p in watched] == before, "the output folder changed"
    if case.text is not None:
        assert str(path) in err  # names the file
    if case.out == "readonly" and out.parent == tmp_path:
        os.chmod(out, 0o755)


def test_the_table_covers_every_kind_the_issue_lists():
    kinds = {
        "negative or zero size": ["negative grain diameter", "zero grain diameter", "zero-size domain"],
        "density": ["negative density", "zero lattice density"],
        "stiffness": ["zero normal stiffness", "negative normal stiffness"],
        "e outside (0, 1]": ["restitution zero", "restitution above one"],
        "mu below 0": ["negative friction"],
        "dt above the guard": ["dt above t_c/20", "dt above t_c/10 (half-step velocity)"],
        "particles outside the domain": ["particle outside the domain", "lattice outside the domain"],
        "unknown drag law": ["unknown drag law"],
        "unreadable or missing scene": ["missing scene file", "unreadable scene file (invalid TOML)"],
        "wrong types": ["string for a number", "float for an integer", "integer for a boolean"],
        "missing required keys": ["missing required key", "missing table"],
        "unknown keys": ["unknown key by --set", "unknown key in a file"],
        "output folder not writable": ["output folder not writable", "output folder is a file"],
        "bad --set syntax": ["--set without a value", "--set with a broken literal"],
        "bad --checkpoint-every": ["--checkpoint-every negative", "--checkpoint-every not a number"],
        "--restart without a checkpoint": ["--restart of a folder without a checkpoint"],
    }
    assert all(name in CASES for names in kinds.values() for name in names)
    assert len(CASES) >= 100
