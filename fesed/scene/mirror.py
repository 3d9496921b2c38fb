"""Scene tables that mirror a solver's configuration dataclass: fields, types, defaults and doc/units/range
metadata read from the dataclass (``fesed.fluid.config``, ``fesed.column.config``), so that a field added
there appears in the scene; :func:`mirror_table` makes such a table."""

from __future__ import annotations

import ast
import collections.abc
import dataclasses
import re
import types
import typing
from typing import Any, get_args, get_origin, get_type_hints

from fesed.scene.schema import Interval, Scalar, param, scene_table, table

_RANGE = re.compile(r"\s*([\[(])\s*([^,]+?)\s*,\s*([^,]+?)\s*([\])])\s*")


def range_metadata(text: str | None) -> dict[str, Any]:
    """A solver's range text, "(0, inf)" or "('ipcs', 'coupled')", as schema metadata (range / choices)."""
    if not text:
        return {}
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        value = None
    if isinstance(value, tuple) and value and all(isinstance(v, str) for v in value):
        return {"choices": value}
    m = _RANGE.fullmatch(text)
    if not m:
        return {}
    bound = {"-inf": None, "inf": None}
    lo = bound[m.group(2)] if m.group(2) in bound else float(m.group(2))
    hi = bound[m.group(3)] if m.group(3) in bound else float(m.group(3))
    if lo is None and hi is None:
        return {}
    return {"range": Interval(lo, hi, m.group(1) == "(", m.group(4) == ")")}


def scene_type(tp: Any) -> Any:
    """The scene type of a solver field's type; None where the scene cannot express it (callables ...)."""
    args = get_args(tp)
    optional = get_origin(tp) in (typing.Union, types.UnionType) and type(None) in args
    base = next(a for a in args if a is not type(None)) if optional and len(args) == 2 else tp
    if optional and len(args) > 2:
        return None
    if base in (float, int, bool, str):
        return base | None if optional else base
    if get_origin(base) is tuple and get_args(base) in ((str, Ellipsis), (float, Ellipsis)):
        return base  # a list of names or numbers (e.g. extra_terms)
    if get_origin(base) in (collections.abc.Mapping, dict):
        item = get_args(base)[1] if get_args(base) else Any
        inner = scene_type(item) if get_origin(item) in (collections.abc.Mapping, dict) else Scalar
        return dict[str, inner] if inner is not None else None
    return None


def mirror_table(
    name: str,
    doc: str,
    sources: list[tuple[type, tuple[str, ...]]],
    *,
    overrides=None,
    supplement=None,
    nested=None,
    module: str = __name__,
) -> type:
    """A scene table whose fields are those of the solver dataclasses in ``sources``.

    ``sources``: (dataclass, excluded field names). Metadata (doc, units, range / choices) and defaults come
    from each dataclass field, then ``supplement[field]`` where the dataclass has none, then
    ``overrides[field]`` (e.g. a derived default). ``nested``: extra fields name -> (table class, doc).
    ``module``: the module the table is declared in (its ``__module__``).
    The table's ``__mirror__`` maps each field to (source dataclass, source field name).
    """
    overrides, supplement, nested = overrides or {}, supplement or {}, nested or {}
    annotations, namespace, mirror = {}, {}, {}
    for cls, excluded in sources:
        hints = get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.name in excluded or f.name in nested:
                continue
            tp = scene_type(hints[f.name])
            if tp is None:
                raise TypeError(
                    f"{cls.__name__}.{f.name}: type {hints[f.name]} has no scene form; exclude it"
                )
            md = dict(f.metadata) if f.metadata.get("doc") else dict(supplement.get(f.name, {}))
            md.update(overrides.get(f.name, {}))
            rng = md.pop("range", None)
            spec = range_metadata(rng) if isinstance(rng, (str, type(None))) else {"range": rng}
            default = md.get("default", f.default)
            kwargs = {}
            if "default" not in md and f.default is dataclasses.MISSING:
                kwargs["default_factory"] = f.default_factory
            interval = spec.get("range")
            annotations[f.name] = tp
            namespace[f.name] = param(
                md.get("doc") or f"{cls.__name__}.{f.name}",
                md.get("units"),
                default=default,
                ge=interval.lo if interval and not interval.lo_open else None,
                gt=interval.lo if interval and interval.lo_open else None,
                le=interval.hi if interval and not interval.hi_open else None,
                lt=interval.hi if interval and interval.hi_open else None,
                derived=md.get("derived"),
                choices=md.get("choices", spec.get("choices")),
                **kwargs,
            )
            mirror[f.name] = (cls, f.name)
    for field_name, (table_cls, table_doc) in nested.items():
        annotations[field_name] = table_cls
        namespace[field_name] = table(table_cls, table_doc)
    namespace.update(__annotations__=annotations, __doc__=doc, __module__=module, __qualname__=name)
    cls = scene_table(type(name, (), namespace))
    cls.__mirror__ = mirror
    return cls


