"""The bad-input checks of the ``fesed`` command line shared by the scene, fluid and coupled error tables:
exit status 2, every expected substring in the message, no traceback, and no output folder."""

from fesed.cli import main


def assert_clean_failure(rc, err, expected, out):
    assert rc == 2, err
    for text in expected:
        assert text in err, f"{text!r} not in error:\n{err}"
    assert "Traceback" not in err
    assert not out.exists(), "an output folder was created for an invalid scene"


def check_bad_override(command, scene, overrides, expected, tmp_path, capsys):
    """``fesed check|run SCENE --set ...`` fails cleanly, naming the ``expected`` substrings."""
    out = tmp_path / "out"
    argv = [command, scene] + [a for o in overrides for a in ("--set", o)]
    rc = main(argv + (["--out", str(out)] if command == "run" else []))
    assert_clean_failure(rc, capsys.readouterr().err, expected, out)


def check_bad_file(text, expected, tmp_path, capsys):
    """``fesed run FILE`` of a scene file holding ``text`` fails cleanly and names the file."""
    path = tmp_path / "scene.toml"
    path.write_text(text)
    out = tmp_path / "out"
    rc = main(["run", str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert_clean_failure(rc, err, expected, out)
    assert str(path) in err  # the message says which file
