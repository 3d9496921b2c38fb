"""Where a scene comes from: the built-in scenes (``fesed/scene/builtin/*.toml``, by name) and TOML files,
read into a raw nested dict with a label for error messages."""

from __future__ import annotations

import difflib
import tomllib
from importlib import resources
from pathlib import Path

from fesed.scene.schema import SceneError


def builtin_scenes() -> dict[str, Path]:
    """Built-in scene name -> path of its TOML file."""
    folder = resources.files("fesed.scene") / "builtin"
    return {
        Path(p.name).stem: Path(str(p))
        for p in sorted(folder.iterdir(), key=lambda p: Path(p.name).stem)
        if p.name.endswith(".toml")
    }


def read_raw(scene: str | Path) -> tuple[dict, str]:
    """Raw dict and a label for error messages, from a .toml path or a built-in scene name."""
    if not str(scene).strip():
        raise SceneError(f"SCENE = {str(scene)!r}: an empty scene name; give a built-in scene (fesed scenes) "
                         f"or a .toml path")
    path = Path(scene)
    builtins = builtin_scenes()
    try:
        is_file, is_dir = path.is_file(), path.is_dir()
    except OSError as e:  # e.g. a name longer than the file system allows
        raise SceneError(f"cannot read scene file {str(scene)!r}: {e.strerror or e}") from None
    if is_dir:
        raise SceneError(f"scene path {scene} is a folder, not a scene file: give a .toml file "
                         f"(a run folder's scene is {path / 'scene.toml'})")
    if is_file:
        label = str(path)
    elif str(scene) in builtins:
        path, label = builtins[str(scene)], f"built-in scene '{scene}'"
    elif path.suffix == ".toml" or "/" in str(scene):
        raise SceneError(f"no such scene file: {scene}")
    else:
        nearest = difflib.get_close_matches(str(scene), list(builtins), n=1, cutoff=0.0)
        hint = f"; did you mean '{nearest[0]}'?" if nearest else ""
        raise SceneError(
            f"unknown scene '{scene}'{hint} (built-in scenes: {', '.join(builtins)}; or give a .toml path)"
        )
    try:
        with open(path, "rb") as fh:
            data = fh.read()
        return tomllib.loads(_utf8_text(data, label)), label
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"invalid TOML: {e}", label) from None
    except OSError as e:
        raise SceneError(f"cannot read scene file: {e}", label) from None


def _utf8_text(data: bytes, label: str) -> str:
    """The text of a scene file, which TOML requires to be UTF-8 (and free of NUL); SceneError naming the
    first bad byte and the likely encoding (UTF-16, binary data, else Latin-1 or similar)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        bad = f"byte 0x{data[e.start]:02x} at offset {e.start} is not UTF-8"
    else:
        if "\x00" not in text:
            return text
        bad = f"it holds NUL bytes (the first at offset {data.index(0)})"
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        kind = "UTF-16 text (it starts with a UTF-16 byte-order mark)"
    elif len(data) >= 4 and max(data[0::2].count(0), data[1::2].count(0)) > len(data) // 4:
        kind = "UTF-16 text without a byte-order mark (every other byte is NUL)"
    elif b"\x00" in data:
        kind = "binary data"
    else:
        kind = "text in another encoding (e.g. Latin-1)"
    raise SceneError(f"not a UTF-8 text file: {bad}; the file looks like {kind}; TOML scene files must be "
                     f"UTF-8 (re-save it as UTF-8)", label)


