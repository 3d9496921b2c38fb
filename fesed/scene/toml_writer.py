"""Scene tables written out: :func:`to_plain` (a table as a nested dict of TOML/JSON types),
:func:`toml_document` (such a dict as a TOML document that loads back to it) and :func:`toml_value` (one
value as TOML writes it, also in messages)."""

from __future__ import annotations

import dataclasses
import json
import re
from typing import Any


def to_plain(obj: Any) -> Any:
    """A table as a nested dict of TOML/JSON types (tuples become lists; fields left None are omitted)."""
    if dataclasses.is_dataclass(obj):
        return {
            f.name: to_plain(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if getattr(obj, f.name) is not None
        }
    if isinstance(obj, tuple):
        return [to_plain(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    return obj


def toml_document(d: dict) -> str:
    """A nested dict (as from :func:`to_plain`) as a TOML document."""
    return _toml_table(d, "") + "\n"


def toml_value(v: Any) -> str:
    """One value as TOML writes it: true, 1.5, \"text\", [1, 2], {a = 1}."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # JSON string escapes are valid TOML basic-string escapes
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    return "[" + ", ".join(toml_value(x) for x in v) + "]"


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_\-]+", k) else json.dumps(k)


def _toml_table(d: dict, prefix: str) -> str:
    def is_tables(v):
        return isinstance(v, list) and v and all(isinstance(x, dict) for x in v)

    # Plain keys come first (TOML puts them before any sub-table); [] is an empty [[array]], left out.
    plain = {k: v for k, v in d.items() if not isinstance(v, dict) and not is_tables(v) and v != []}
    lines = [f"{_toml_key(k)} = {toml_value(v)}" for k, v in plain.items()]
    for k, v in d.items():
        path = (f"{prefix}.{_toml_key(k)}" if prefix else _toml_key(k))
        if isinstance(v, dict):
            lines += ["", f"[{path}]", _toml_table(v, path)]
        elif is_tables(v):
            for item in v:
                lines += ["", f"[[{path}]]", _toml_table(item, path)]
    return "\n".join(lines).replace("\n\n\n", "\n\n")
