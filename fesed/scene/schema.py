"""Typed, frozen configuration tables read from TOML: declaration, validation, ``--set`` overrides, writing.

A schema is a tree of frozen dataclasses made with :func:`scene_table`, whose fields are declared with
:func:`param` (a value with its doc, SI units and allowed range) or :func:`table` (a nested table); a
field typed ``tuple[SomeTable, ...]`` is an array of tables (``[[walls]]``). The root class of the tree
is passed to :func:`parse` and :func:`apply_overrides`. Parsing collects every problem, each naming its
dotted key (unknown keys with the nearest valid key, wrong types, missing keys, out-of-range values),
and raises them together as one :class:`SceneError`. Writing the tables back out is
:mod:`fesed.scene.toml_writer`'s.

This module knows nothing of DEM or of any concrete table; those live in the ``*_tables`` modules of
:mod:`fesed.scene`, gathered by :class:`fesed.scene.tables.Scene`.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import json
import math
import re
import sys
import tomllib
import types
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import MISSING, dataclass, field
from typing import Any, Union, get_args, get_origin, get_type_hints

from fesed.scene.toml_writer import to_plain, toml_value


class SceneError(ValueError):
    """An invalid scene file or override. ``errors`` holds one message per problem, each naming its key."""

    def __init__(self, errors: str | Iterable[str], source: str | None = None):
        self.errors = [errors] if isinstance(errors, str) else list(errors)
        self.source = source
        prefix = f"{source}: " if source else ""
        super().__init__("\n".join(prefix + e for e in self.errors))


@dataclass(frozen=True)
class Interval:
    """Allowed range of a parameter; open ends are exclusive, ``None`` is unbounded."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, v: float) -> bool:
        above = self.lo is None or (v > self.lo if self.lo_open else v >= self.lo)
        below = self.hi is None or (v < self.hi if self.hi_open else v <= self.hi)
        return above and below

    def __str__(self) -> str:
        left = "(-inf" if self.lo is None else ("(" if self.lo_open else "[") + fmt(self.lo)
        right = "inf)" if self.hi is None else fmt(self.hi) + (")" if self.hi_open else "]")
        return f"{left}, {right}"


def fmt(v: Any) -> str:
    """A value as it reads in messages: floats to 6 significant digits."""
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def units_text(units: str | None) -> str:
    """Units as they follow a value in messages: "", " (dimensionless)" or " (units: m/s)"."""
    return {None: "", "1": " (dimensionless)"}.get(units, f" (units: {units})")


def out_of_range(path: str, value: Any, rng: Interval, units: str | None, why: str = "") -> str:
    """The standard out-of-range message: key, value, allowed range, units (and why, if given)."""
    return f"{path} = {fmt(value)} is outside the allowed range {rng}{units_text(units)}" + (
        f": {why}" if why else ""
    )


def did_you_mean(word: str, words: Iterable[str]) -> str:
    """ "; did you mean 'nearest'?" for a word outside ``words`` (empty when there are none)."""
    near = difflib.get_close_matches(word, list(words), n=1, cutoff=0.0)
    return f"; did you mean '{near[0]}'?" if near else ""


def not_a_choice(path: str, value: Any, choices: Iterable[Any]) -> str:
    """The standard message for a value outside a list of choices, naming the nearest one."""
    choices = tuple(choices)
    words = [str(c) for c in choices]
    nearest = difflib.get_close_matches(str(value), words, n=1, cutoff=0.0) if isinstance(value, str) else []
    hint = f"; did you mean {toml_value(choices[words.index(nearest[0])])}?" if nearest else ""
    return f"{path} = {toml_value(value)} is not an allowed value{hint} (allowed: {choices_text(choices)})"


# ------------------------------------------------------------------------------------------ declaring
def param(
    doc: str,
    units: str | None = None,
    *,
    default: Any = MISSING,
    gt=None,
    ge=None,
    lt=None,
    le=None,
    derived: str | None = None,
    choices: Iterable[Any] | None = None,
    default_factory: Any = MISSING,
):
    """A scene field with its documentation, SI units ("1" = dimensionless) and allowed range.

    ``derived`` describes the value a ``None`` default is resolved to when the scene is loaded;
    ``choices`` lists the allowed values of a string (or integer) key.
    """
    rng = None
    if any(b is not None for b in (gt, ge, lt, le)):
        rng = Interval(
            gt if gt is not None else ge, lt if lt is not None else le, gt is not None, lt is not None
        )
    md = {
        "doc": doc,
        "units": units,
        "range": rng,
        "derived": derived,
        "choices": tuple(choices) if choices is not None else None,
    }
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=md)
    return field(default=default, metadata=md)


def table(
    cls: type,
    doc: str,
    required: bool = False,
    *,
    required_with: str | None = None,
    required_without: str | None = None,
):
    """A nested scene table; optional tables default to their class's defaults.

    ``required_with="particles"``: the table is required when its sibling key ``particles`` is present
    (and defaults to None otherwise); ``required_without="fluid"``: required when ``fluid`` is absent.
    """
    md = {"doc": doc, "units": None, "range": None}
    if required_with or required_without:
        md.update(required_with=required_with, required_without=required_without)
        return field(default=None, metadata=md)
    return field(metadata=md) if required else field(default_factory=cls, metadata=md)


def scene_table(cls: type) -> type:
    """Make ``cls`` a frozen dataclass and append its fields, units and ranges to its docstring."""
    cls = dataclass(frozen=True)(cls)
    lines = ["", "Attributes", "----------"]
    for f in dataclasses.fields(cls):
        rng, choices = f.metadata.get("range"), f.metadata.get("choices")
        extra = (f", allowed {rng}" if rng else "") + (f", one of {choices_text(choices)}" if choices else "")
        cond = conditional_text(f)
        extra += "" if _required(f) else (f", {cond}" if cond else f", default {default_text(f)}")
        units = f.metadata.get("units")
        lines.append(f"{f.name}{f' [{units}]' if units else ''}: {f.metadata.get('doc', '')}{extra}")
    cls.__doc__ = (cls.__doc__ or "").rstrip() + "\n" + "\n    ".join(lines)
    return cls


def _required(f: dataclasses.Field) -> bool:
    return f.default is MISSING and f.default_factory is MISSING


def conditional_text(f: dataclasses.Field) -> str | None:
    """ "required with [particles]" / "required without [fluid]" for a conditionally required table."""
    if f.metadata.get("required_with"):
        return f"required with [{f.metadata['required_with']}]"
    if f.metadata.get("required_without"):
        return f"required without [{f.metadata['required_without']}]"
    return None


def choices_text(choices: Iterable[Any]) -> str:
    """Allowed values as they read in messages: "channel", "column"."""
    return ", ".join(toml_value(c) for c in choices)


def default_text(f: dataclasses.Field) -> str:
    """How a field's default reads in documentation."""
    if conditional_text(f):
        return conditional_text(f)
    if f.default_factory is not MISSING:
        value = f.default_factory()
        return "the table's defaults" if dataclasses.is_dataclass(value) else toml_value(value)
    if f.default is None:
        return f.metadata.get("derived") or "not set"
    return toml_value(list(f.default) if isinstance(f.default, tuple) else f.default)


# ------------------------------------------------------------------------------------- introspection
@functools.cache
def _hints(cls: type) -> dict:
    # Annotations are strings (``from __future__ import annotations``), resolved in the table's module.
    return get_type_hints(cls, globalns=vars(sys.modules[cls.__module__]))


class IntOrAuto:
    """Type marker of a count that may be left to the machine: a positive integer, or the string "auto"
    (resolved where the run starts, e.g. :func:`fesed.scene.threads.resolve_threads`). A range applies to
    the integer only."""


AUTO = "auto"


class Scalar:
    """Type marker of a free-form value: any TOML scalar (string, integer, float or boolean).

    ``dict[str, Scalar]`` is a table of free-form options (e.g. PETSc options), ``dict[str, dict[str,
    Scalar]]`` a table of such tables; their keys are not checked against a schema.
    """


def is_options(tp: Any) -> bool:
    """Whether a scene type is a free-form options table (``dict[str, ...]``)."""
    return get_origin(tp) is dict


def _strip_optional(tp: Any) -> Any:
    if get_origin(tp) in (Union, types.UnionType):
        return next(a for a in get_args(tp) if a is not type(None))
    return tp


def is_table_array(tp: Any) -> bool:
    """Whether a scene type is an array of tables ([[walls]], [[particles.list]])."""
    return get_origin(tp) is tuple and dataclasses.is_dataclass(get_args(tp)[0])


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def type_text(tp: Any) -> str:
    """How a scene type reads in messages: "a number", "an array of 3 integers", ..."""
    tp = _strip_optional(tp)
    if dataclasses.is_dataclass(tp):
        return "a table"
    if is_options(tp):
        item = get_args(tp)[1]
        if item is float:
            return "a table of numbers"
        return "a table of " + (
            "tables of options" if is_options(item) else "options (string, number or boolean values)"
        )
    if tp is Scalar:
        return "a string, number or boolean"
    if tp is IntOrAuto:
        return 'an integer or "auto"'
    if is_table_array(tp):
        return "an array of tables"
    if get_origin(tp) is tuple:
        args = get_args(tp)
        item = {float: "numbers", int: "integers", bool: "booleans"}.get(args[0], "values")
        if len(args) == 2 and args[1] is Ellipsis:
            return f"an array of {item}"
        return f"an array of {len(args)} {item}"
    return {float: "a number", int: "an integer", bool: "a boolean (true or false)", str: "a string"}[tp]


def _value_text(v: Any) -> str:
    kind = {bool: "boolean", int: "integer", float: "float", str: "string", list: "array", dict: "table"}
    return f"{kind.get(type(v), type(v).__name__)} {json.dumps(v) if not isinstance(v, dict) else '{...}'}"


def walk_fields(cls: type, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field, Any]]:
    """Every field under table ``cls``, depth first: (dotted path, dataclass field, type without Optional).

    Entries of arrays of tables appear once, as ``walls[0].point``.
    """
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        path, tp = _join(prefix, f.name), _strip_optional(hints[f.name])
        yield path, f, tp
        if dataclasses.is_dataclass(tp):
            yield from walk_fields(tp, path)
        elif is_table_array(tp):
            yield from walk_fields(get_args(tp)[0], path + "[0]")


@functools.cache
def _paths_by_name(root: type) -> dict[str, list[str]]:
    """Field name -> every dotted path under ``root`` where it occurs, to point a misplaced key home."""
    out: dict[str, list[str]] = {}
    for path, f, _ in walk_fields(root):
        out.setdefault(f.name, []).append(path)
    return out


def _unknown_key(root: type, prefix: str, key: str, cls: type, rest: Iterable[str] = ()) -> str:
    """Message for an unknown key, naming the nearest valid one (the same name elsewhere, else difflib)."""
    names = [f.name for f in dataclasses.fields(cls)]
    tail = "".join("." + r for r in rest)
    elsewhere = [p for p in _paths_by_name(root).get(key, []) if p != _join(prefix, key)]
    if elsewhere:
        nearest = elsewhere[0] + tail
    else:
        nearest = _join(prefix, difflib.get_close_matches(key, names, n=1, cutoff=0.0)[0]) + tail
    where = f"in [{prefix}]" if prefix else "at the top level"
    return (
        f"unknown key '{_join(prefix, key)}{tail}'; did you mean '{nearest}'? "
        f"(valid keys {where}: {', '.join(names)})"
    )


# -------------------------------------------------------------------------------------------- parsing
_BAD = object()  # marks a value that failed validation (its error is already recorded)


def parse(root: type, raw: Any, source: str | None = None) -> Any:
    """Type-check a raw nested dict into an instance of table ``root`` or raise :class:`SceneError`.

    Only the per-field checks happen here (keys, types, ranges); defaults left ``None`` stay ``None``.
    """
    errs: list[str] = []
    obj = _parse_table(root, root, raw, "", errs)
    if errs:
        raise SceneError(errs, source)
    return obj


def _parse_table(root: type, cls: type, raw: Any, path: str, errs: list[str]) -> Any:
    if not isinstance(raw, dict):
        errs.append(f"{path or 'scene'}: expected a table, got {_value_text(raw)}")
        return _BAD
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = _hints(cls)
    bad = False
    for key in raw:
        if key not in fields:
            errs.append(_unknown_key(root, path, key, cls))
            bad = True
    kwargs = {}
    for name, f in fields.items():
        key = _join(path, name)
        if name in raw:
            value = _convert(root, hints[name], raw[name], key, f.metadata, errs)
            bad |= value is _BAD
            kwargs[name] = value
        elif _required(f) or _conditionally_required(f, raw):
            tp = _strip_optional(hints[name])
            what = f"table [{key}]" if dataclasses.is_dataclass(tp) else f"key '{key}'"
            units = units_text(f.metadata.get("units"))
            msg = f"missing required {what}: {f.metadata['doc']}{units}, {type_text(tp)}"
            if f.metadata.get("required_with"):
                msg += f" (needed with [{_join(path, f.metadata['required_with'])}])"
            elif f.metadata.get("required_without"):
                other = _join(path, f.metadata["required_without"])
                msg += f"; the scene has neither [{key}] nor [{other}] (give one of them, or both)"
            errs.append(msg)
            bad = True
    return _BAD if bad else cls(**kwargs)


def _conditionally_required(f: dataclasses.Field, raw: dict) -> bool:
    md = f.metadata
    if md.get("required_with"):
        return md["required_with"] in raw
    if md.get("required_without"):
        return md["required_without"] not in raw
    return False


def _convert(root: type, tp: Any, value: Any, path: str, meta: dict, errs: list[str]) -> Any:
    tp = _strip_optional(tp)
    if dataclasses.is_dataclass(tp):
        return _parse_table(root, tp, value, path, errs)
    if is_options(tp):
        if not isinstance(value, dict):
            errs.append(f"{path}: expected {type_text(tp)}, got {_value_text(value)}")
            return _BAD
        items = {k: _convert(root, get_args(tp)[1], v, _join(path, k), {}, errs) for k, v in value.items()}
        return _BAD if any(v is _BAD for v in items.values()) else items
    if get_origin(tp) is tuple:
        args = get_args(tp)
        variadic = len(args) == 2 and args[1] is Ellipsis
        if not isinstance(value, list) or (not variadic and len(value) != len(args)):
            errs.append(f"{path}: expected {type_text(tp)}, got {_value_text(value)}")
            return _BAD
        item_types = [args[0]] * len(value) if variadic else args
        items = [
            _convert(root, t, v, f"{path}[{i}]", meta, errs)
            for i, (t, v) in enumerate(zip(item_types, value))
        ]
        return _BAD if any(v is _BAD for v in items) else tuple(items)
    return _scalar(tp, value, path, meta, errs)


def _scalar(tp: type, value: Any, path: str, meta: dict, errs: list[str]) -> Any:
    is_number = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok = {
        bool: isinstance(value, bool),
        str: isinstance(value, str),
        int: is_number and isinstance(value, int),
        float: is_number,
        Scalar: isinstance(value, (bool, str)) or is_number,
        IntOrAuto: (is_number and isinstance(value, int)) or value == AUTO,
    }[tp]
    if not ok:
        errs.append(f"{path}: expected {type_text(tp)}, got {_value_text(value)}")
        return _BAD
    if tp is float or (tp is Scalar and isinstance(value, float)):
        value = float(value)
        if not math.isfinite(value):
            errs.append(f"{path} = {value} must be a finite number")
            return _BAD
    choices = meta.get("choices")
    if choices and value not in choices:
        errs.append(not_a_choice(path, value, choices))
        return _BAD
    rng = meta.get("range")
    if rng is not None and not (tp is IntOrAuto and value == AUTO) and value not in rng:
        errs.append(out_of_range(path, value, rng, meta.get("units")))
        return _BAD
    return value


# ------------------------------------------------------------------------------------------ overrides
_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?")
_BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")


def parse_value(text: str) -> Any:
    """A --set value: a TOML literal (number, true/false, array, "string", inline table) or a bare word."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    try:
        return float(text)  # lenient about forms TOML rejects, like ".5" or "1."
    except ValueError:
        pass
    if _BARE_WORD.fullmatch(text) and text not in ("inf", "nan"):
        return text
    raise ValueError(f'cannot parse {text!r} as a TOML value (number, true/false, [array], "string")')


def apply_overrides(root: type, raw: dict, overrides: Iterable[str]) -> dict:
    """A copy of ``raw`` with each ``dotted.key=value`` applied, the keys checked against table ``root``."""
    raw = copy.deepcopy(raw)
    errs = []
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            errs.append(f"--set {item!r}: expected KEY=VALUE, e.g. --set run.t_end=0.01")
            continue
        try:
            value = parse_value(text.strip())
        except ValueError as e:
            errs.append(f"--set {key}: {e}")
            continue
        problem = _set_path(root, raw, key, value)
        if problem:
            errs.append(f"--set {key}: {problem}")
    if errs:
        raise SceneError(errs)
    return raw


def set_values(root: type, raw: dict, values: Mapping[str, Any]) -> dict:
    """A copy of ``raw`` with each ``dotted.key`` set to a Python value (tuples and dataclasses become
    arrays and tables; ``None`` removes the key), the keys checked against table ``root`` as
    :func:`apply_overrides` checks them (the same messages, with the key in front)."""
    raw = copy.deepcopy(raw)
    errs = []
    for key, value in values.items():
        if not isinstance(key, str) or not key.strip():
            errs.append(f"{key!r}: expected a dotted key, e.g. 'run.t_end'")
            continue
        problem = _set_path(root, raw, key.strip(), _UNSET if value is None else to_plain(value))
        if problem:
            errs.append(f"{key.strip()}: {problem}")
    if errs:
        raise SceneError(errs)
    return raw


_UNSET = object()  # set_values(..., {key: None}): remove the key


def _put(node: dict | list, name: str | int, value: Any) -> None:
    if value is not _UNSET:
        node[name] = value
    elif isinstance(node, dict):
        node.pop(name, None)
    else:
        del node[name]


def _set_path(root: type, raw: dict, key: str, value: Any) -> str | None:
    """Set ``key`` (e.g. ``walls[0].point``) in ``raw``, walking the schema; returns a problem or None."""
    segments = key.split(".")
    cls, node, prefix = root, raw, ""
    for n, seg in enumerate(segments):
        m = _SEGMENT.fullmatch(seg)
        if not m:
            return f"'{seg}' is not a valid key segment (letters, digits, _, optional [index])"
        name, index = m.group(1), m.group(2)
        if name not in {f.name for f in dataclasses.fields(cls)}:
            return _unknown_key(root, prefix, name, cls, segments[n + 1 :])
        tp = _strip_optional(_hints(cls)[name])
        path, last = _join(prefix, name), n == len(segments) - 1
        if index is not None:
            entries = node.get(name)
            if not is_table_array(tp):
                return f"'{path}' is not an array of tables, so [{index}] does not apply"
            if not isinstance(entries, list) or int(index) >= len(entries):
                count = len(entries) if isinstance(entries, list) else 0
                return f"'{path}' has {count} entries, so [{index}] does not exist"
            if last:
                _put(entries, int(index), value)
                return None
            node, cls, prefix = entries[int(index)], get_args(tp)[0], f"{path}[{index}]"
        elif last:
            _put(node, name, value)
            return None
        elif dataclasses.is_dataclass(tp):
            node, cls, prefix = node.setdefault(name, {}), tp, path
        elif is_options(tp):
            return _set_option(node, name, tp, path, segments[n + 1 :], value)
        elif is_table_array(tp):
            return f"'{path}' is an array of tables; address one entry, e.g. {path}[0].{segments[n + 1]}"
        else:
            return f"'{path}' is a value, not a table"
        if not isinstance(node, dict):
            return f"'{prefix}' is not a table in this scene"
    return None


_OPTION_KEY = re.compile(r"[A-Za-z0-9_\-]+")


def _set_option(node: dict, name: str, tp: Any, path: str, keys: list[str], value: Any) -> str | None:
    """Set ``path.keys...`` inside the free-form options table ``node[name]`` (of type ``tp``)."""
    for i, key in enumerate(keys):
        if not isinstance(node.get(name, {}), dict):
            return f"'{path}' is not a table in this scene"
        if not _OPTION_KEY.fullmatch(key):
            return f"'{key}' is not a valid option name (letters, digits, _, -)"
        node, name, tp = node.setdefault(name, {}), key, get_args(tp)[1]
        path = f"{path}.{key}"
        if i < len(keys) - 1 and not is_options(tp):
            return f"'{path}' is an option value, not a table"
    _put(node, name, value)
    return None
