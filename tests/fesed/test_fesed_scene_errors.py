"""Bad scenes and overrides: each error names its key (and range / units), and nothing reaches the disk."""

import pytest

from fesed.cli import main
from fesed_cli_checks import check_bad_file, check_bad_override

TWO = "two-sphere-collision"
BED = "bed-settle"

# (scene, --set overrides, substrings the error must contain)
OVERRIDE_CASES = {
    "unknown key, nearest suggested": (
        BED,
        ["contact.restitutoin=0.5"],
        ["unknown key 'contact.restitutoin'", "did you mean 'contact.restitution'"],
    ),
    "unknown table": (BED, ["cntact.kn=3"], ["'cntact.kn'", "did you mean 'contact.kn'"]),
    "key in the wrong table": (BED, ["run.dt=1e-6"], ["'run.dt'", "did you mean 'dem.dt'"]),
    "negative diameter": (
        BED,
        ["particles.lattice.diameter=-2.7e-4"],
        ["particles.lattice.diameter = -0.00027", "(0, inf)", "units: m"],
    ),
    "restitution zero": (
        BED,
        ["contact.restitution=0"],
        ["contact.restitution = 0", "(0, 1]", "dimensionless"],
    ),
    "restitution above one": (BED, ["contact.restitution=1.5"], ["contact.restitution = 1.5", "(0, 1]"]),
    "negative friction": (BED, ["contact.friction=-0.1"], ["contact.friction = -0.1", "[0, inf)"]),
    "zero stiffness": (BED, ["contact.kn=0"], ["contact.kn = 0", "(0, inf)", "N/m"]),
    "dt above t_c/20": (BED, ["dem.dt=2e-5"], ["dem.dt = 2e-05", "(0, 7.28331e-06]", "units: s", "t_c/20"]),
    "zero threads": (BED, ["dem.threads=0"], ["dem.threads = 0", "[1, inf)"]),
    "particle outside domain": (
        TWO,
        ["particles.list[0].position=[0.5, 0, 0]"],
        ["particles.list[0].position", "outside the domain"],
    ),
    "lattice outside domain": (
        BED,
        ["particles.lattice.origin=[0, 0.03, 0]"],
        ["particles.lattice", "outside the domain"],
    ),
    "lattice spacing overlaps": (
        BED,
        ["particles.lattice.spacing=2.8e-4"],
        ["particles.lattice.spacing = 0.00028", "[0.000297, inf)", "allow_overlap"],
    ),
    "listed particles overlap": (
        TWO,
        ["particles.list[1].position=[-1.0e-4, 0, 0]"],
        ["particles.list[0] and particles.list[1] overlap"],
    ),
    "lattice crosses wall": (BED, ["walls[0].point=[0, 1e-3, 0]"], ["particles.lattice", "walls[0]"]),
    "wall along periodic axis": (BED, ["walls[0].normal=[1, 1, 0]"], ["walls[0].normal", "periodic axis x"]),
    "periodic box too short": (
        BED,
        ["domain.hi=[5e-4, 0.02673, 0.00594]", "particles.lattice.counts=[1, 31, 20]"],
        ["periodic length along x", "dem.skin"],
    ),
    "wrong type: string for number": (
        BED,
        ['run.t_end="soon"'],
        ["run.t_end", "expected a number", "string"],
    ),
    "wrong type: float for integer": (BED, ["run.seed=1.5"], ["run.seed", "expected an integer"]),
    "wrong array length": (
        BED,
        ["particles.lattice.counts=[40, 31]"],
        ["particles.lattice.counts", "array of 3 integers"],
    ),
    "non-finite value": (BED, ["run.t_end=inf"], ["run.t_end", "finite"]),
    "no such array entry": (BED, ["walls[3].point=[0, 0, 0]"], ["walls", "[3] does not exist"]),
    "bad --set syntax: no value": (BED, ["run.t_end"], ["expected KEY=VALUE"]),
    "bad --set syntax: bad literal": (BED, ["run.t_end=[1,"], ["run.t_end", "cannot parse"]),
    "slab outside domain": (BED, ["measure.slab=[0.01, 0.05]"], ["measure.slab[1] = 0.05", "[0, 0.02673]"]),
    "collision needs two particles": (BED, ["measure.collision=true"], ["measure.collision", "exactly two"]),
    "t_end shorter than a step": (TWO, ["run.t_end=1e-7"], ["run.t_end = 1e-07", "[8e-07, inf)"]),
    "unknown scene name": ("bed-setle", [], ["unknown scene 'bed-setle'", "did you mean 'bed-settle'"]),
}

# TOML files with a defect; the test writes each next to the out folder and runs it.
GOOD = """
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
FILE_CASES = {
    "file: unknown key": (
        GOOD.replace("friction = 0.4", "friction = 0.4\nrestitutoin = 0.5"),
        ["unknown key 'contact.restitutoin'", "did you mean 'contact.restitution'"],
    ),
    "file: missing required key": (
        GOOD.replace("kn = 20.0\n", ""),
        ["missing required key 'contact.kn'", "N/m"],
    ),
    "file: missing required table": (
        GOOD.replace("[run]\nt_end = 4e-6\noutput_every = 2e-6\n", ""),
        ["missing required table [run]"],
    ),
    "file: wrong type": (
        GOOD.replace("density = 2650.0", 'density = "heavy"'),
        ["particles.list[0].density", "expected a number"],
    ),
    "file: table expected": (
        GOOD.replace("[dem]\ndt = 1e-6", "").replace("[run]", "dem = 3\n[run]"),
        ["dem: expected a table, got integer 3"],
    ),
    "file: key in a table by mistake": (
        GOOD.replace("friction = 0.4", "friction = 0.4\ndt = 1e-6"),
        ["unknown key 'contact.dt'", "did you mean 'dem.dt'"],
    ),
    "file: invalid TOML": (GOOD.replace("kn = 20.0", "kn = = 20"), ["invalid TOML"]),
    "file: bad name": (GOOD.replace('"file-scene"', '"my scene/1"'), ["name", "output folder"]),
}


@pytest.mark.parametrize("scene, overrides, expected", OVERRIDE_CASES.values(), ids=OVERRIDE_CASES.keys())
@pytest.mark.parametrize("command", ["check", "run"])
def test_bad_override_is_reported_and_nothing_written(command, scene, overrides, expected, tmp_path, capsys):
    check_bad_override(command, scene, overrides, expected, tmp_path, capsys)


@pytest.mark.parametrize("text, expected", FILE_CASES.values(), ids=FILE_CASES.keys())
def test_bad_scene_file_is_reported_and_nothing_written(text, expected, tmp_path, capsys):
    check_bad_file(text, expected, tmp_path, capsys)


def test_the_good_file_is_valid(tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text(GOOD)
    assert main(["check", str(path)]) == 0, capsys.readouterr().err


def test_several_problems_reported_at_once(capsys):
    assert main(["check", BED, "--set", "contact.kn=0", "--set", "contact.friction=-1"]) == 2
    err = capsys.readouterr().err
    assert "contact.kn = 0" in err and "contact.friction = -1" in err


def test_non_empty_out_is_refused_and_left_alone(tmp_path, capsys, fake_engine):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    rc = main(["run", TWO, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and str(out) in err and "not empty" in err and "--overwrite" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert (out / "notes.txt").read_text() == "mine"
    assert not fake_engine.DEM.instances, "work started despite the refused folder"


def test_out_that_cannot_be_created_is_named(tmp_path, capsys, fake_engine):
    blocker = tmp_path / "file"
    blocker.write_text("")
    rc = main(["run", TWO, "--out", str(blocker / "sub")])
    err = capsys.readouterr().err
    assert rc == 2 and str(blocker / "sub") in err and "Traceback" not in err
    assert not fake_engine.DEM.instances
