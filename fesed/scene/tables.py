"""Scenes: one simulation described by typed, frozen dataclasses, loaded from TOML and validated once.

A scene comes from a TOML file (the built-ins live in ``fesed/scene/builtin/``, :mod:`fesed.scene.sources`),
is patched by ``--set key=value`` overrides (or :meth:`Scene.replace` in Python) and becomes a
:class:`Scene`. Every check happens at this edge, so the engine and the output code can trust each field:
unknown keys (with the nearest valid key), wrong types, missing keys, ranges (with units), all done by the
generic machinery of :mod:`fesed.scene.schema`, and the cross-field physics (particles inside the domain,
no initial overlap, the time step against the contact time; the fluid's forcing and the solvers' own
validation) of :func:`fesed.scene.checks.check_scene`. Derived defaults (``contact.kt``, ``dem.skin``,
``dem.max_speed``, ``fluid.column.dt``, ...) are filled in (:mod:`fesed.scene.defaults`), so a loaded scene
is fully resolved and ``Scene.from_dict(scene.to_dict()) == scene``. Units are SI; each field carries
``units``, ``range`` (or ``choices``) and ``doc`` in its dataclass metadata.

A scene is DEM-only (``[particles]`` with ``[domain]``, ``[contact]``, ``[dem]``), fluid-only (``[fluid]``,
none of the DEM tables) or coupled (both, with an optional ``[coupling]``; run by :mod:`fesed.runs.coupled`).
The tables are declared by area: :mod:`fesed.scene.run_tables` (run, measure, output),
:mod:`fesed.scene.dem_tables`, :mod:`fesed.scene.fluid_tables` (mirroring the solvers' dataclasses),
:mod:`fesed.scene.coupling_tables` and :mod:`fesed.scene.sheetflow_tables`; this module holds the root
table :class:`Scene` and its validating constructors. :func:`fesed.runs.plan.plan_run` turns a scene into
the typed configuration of each part of a run.

Imports go one way: this module imports the tables, the checks and the defaults; none of those imports
this module (they receive a :class:`Scene` as an argument and read its attributes).

Adding a table, e.g. ``[sediment]``:

1. Declare it in the module of its area with ``@scene_table`` and one ``param(doc, units, default=...,
   gt=/ge=/lt=/le=..., choices=...)`` per key (a nested table is ``table(Cls, doc)``, an array of tables is
   typed ``tuple[Cls, ...]``, free-form options ``dict[str, Scalar]``), or mirror a solver's dataclass with
   :func:`fesed.scene.mirror.mirror_table`.
2. Add a field to :class:`Scene`: ``sediment: Sediment = table(Sediment, "...")`` (an optional table whose
   keys all have defaults), ``param("...", default=None)`` (an optional table that is absent unless
   given, like ``fluid``), ``table(Cls, "...", required_with="particles")`` (required when another
   top-level table is present) or ``table(Cls, "...", required=True)`` (listed before ``description``:
   dataclass fields without a default come first). Parsing, nearest-key errors, ``--set sediment.x=...``,
   ``Scene.replace``, ``to_dict``/``to_toml`` and ``fesed schema`` follow from the declaration.
3. A key whose default is derived from others: ``default=None, derived="how"``, and fill it in
   :func:`fesed.scene.defaults.resolve_defaults`.
4. Checks that involve several tables: a ``check_sediment(scene)`` in a checks module of its area, called
   from :func:`fesed.scene.checks.check_scene`; the part's typed configuration in
   :func:`fesed.runs.plan.plan_run`.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from fesed.scene import schema
from fesed.scene.checks import check_scene
from fesed.scene.coupling_tables import Coupling
from fesed.scene.defaults import resolve_defaults
from fesed.scene.dem_checks import check_initial_state
from fesed.scene.dem_derived import max_speed
from fesed.scene.dem_tables import Body, Contact, DemSettings, Domain, Particles, Wall
from fesed.scene.fluid_tables import Fluid
from fesed.scene.run_tables import Measure, Output, Run
from fesed.scene.schema import SceneError, param, scene_table, table
from fesed.scene.sheetflow_tables import SheetFlow
from fesed.scene.sources import read_raw
from fesed.scene.toml_writer import to_plain, toml_document

__all__ = ["Scene", "SceneError", "apply_overrides", "load_scene", "scene_from_dict", "schema_fields"]

_NO_VALUE = object()  # Scene.replace called with a mapping (no second argument)


@scene_table
class Scene:
    """A complete scene, fully resolved (no derived default left as None once loaded).

    DEM-only (particles, no fluid), fluid-only (``[fluid]``, no particles) or coupled (both, plus the
    optional ``[coupling]``).
    The DEM tables (domain, contact, dem) are required with particles; particles without a fluid.
    """

    name: str = param("scene name; also the default output folder runs/<name>")
    run: Run = table(Run, "run control", required=True)
    domain: Domain | None = table(Domain, "simulation box", required_with="particles")
    contact: Contact | None = table(Contact, "contact law", required_with="particles")
    dem: DemSettings | None = table(DemSettings, "DEM settings", required_with="particles")
    particles: Particles | None = table(Particles, "initial particles", required_without="fluid")
    description: str = param("one-line description", default="")
    walls: tuple[Wall, ...] = param("plane walls ([[walls]])", default=())
    body: Body = table(Body, "body forces")
    measure: Measure = table(Measure, "measurements")
    output: Output = table(Output, "output switches")
    fluid: Fluid | None = param("fluid phase ([fluid])", default=None)
    coupling: Coupling | None = param(
        "CFD-DEM coupling ([coupling]; scenes with both [particles] and [fluid])",
        default=None,
        derived="the table's defaults in a coupled scene",
    )
    sheetflow: SheetFlow | None = param(
        "sheet-flow outputs ([sheetflow]; coupled scenes with [particles.bed] and fluid.forcing.kind = "
        '"wave")',
        default=None,
        derived="the table's defaults in a coupled scene with a bed and the wave",
    )

    @property
    def kind(self) -> str:
        """ "dem", "fluid" or "coupled"."""
        if self.fluid is None:
            return "dem"
        return "coupled" if self.particles is not None else "fluid"

    @classmethod
    def from_toml(cls, scene: str | Path, overrides: Iterable[str] = ()) -> Scene:
        """Load a built-in scene by name or a .toml file, apply ``key=value`` overrides and validate."""
        return load_scene(scene, overrides)

    @classmethod
    def from_dict(cls, raw: dict, source: str | None = None) -> Scene:
        """Validate a nested dict (as parsed from TOML or saved in summary.json)."""
        return scene_from_dict(raw, source)

    def to_dict(self) -> dict:
        """Nested dict of every parameter (TOML/JSON types; fields left None are omitted)."""
        return to_plain(self)

    def to_toml(self) -> str:
        """The resolved scene as a TOML document that loads back to an equal scene."""
        return toml_document(self.to_dict())


    def replace(self, changes: str | Mapping[str, Any], value: Any = _NO_VALUE) -> Scene:
        """A new scene with keys changed, validated as ``--set`` validates them: ``scene.replace(
        "coupling.drag", "di-felice")`` or ``scene.replace({"coupling.drag": "di-felice", "run.t_end":
        0.5})``. Keys are dotted paths (``walls[0].point``); values are Python values (tuples for arrays;
        ``None`` removes the key, so that its default or derived value applies again).

        The keys are set in the source the scene was loaded from (its TOML table with the overrides), so
        the derived defaults follow the new values (``contact.kt = 2/7 kn`` after a new ``contact.kn``) and
        ``load_scene(name).replace(key, v) == load_scene(name, [f"{key}={v}"])``. A scene made otherwise
        (``Scene(...)``, ``dataclasses.replace``, which checks nothing) starts from its :meth:`to_dict`.
        Raises :class:`SceneError` with the same messages as ``--set``: the key, the value and the allowed
        range, and the cross-table checks."""
        if value is not _NO_VALUE:
            if not isinstance(changes, str):
                raise TypeError("Scene.replace(key, value): the key is a dotted string, e.g. 'coupling.drag'")
            changes = {changes: value}
        elif isinstance(changes, str):
            raise TypeError(f"Scene.replace({changes!r}): give a value, or a mapping of keys to values")
        raw, source = self.__dict__.get("_source", (self.to_dict(), None))
        try:
            raw = schema.set_values(Scene, raw, changes)
        except SceneError as e:
            raise SceneError(e.errors, source) from None
        return scene_from_dict(raw, source)


# -------------------------------------------------------------------------------------- loading
def schema_fields(cls: type | None = None, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field, Any]]:
    """Every field of the scene schema, depth first: (dotted path, dataclass field, type without Optional).

    Entries of arrays of tables appear once, as ``walls[0].point``.
    """
    return schema.walk_fields(cls or Scene, prefix)


def apply_overrides(raw: dict, overrides: Iterable[str]) -> dict:
    """A copy of ``raw`` with each ``dotted.key=value`` applied, the keys checked against the schema."""
    return schema.apply_overrides(Scene, raw, overrides)


def load_scene(scene: str | Path, overrides: Iterable[str] = ()) -> Scene:
    """Load a built-in scene (by name) or a .toml file, apply ``--set`` overrides and validate."""
    raw, label = read_raw(scene)
    try:
        raw = apply_overrides(raw, overrides)
    except SceneError as e:
        raise SceneError(e.errors, label) from None
    return scene_from_dict(raw, label)


def scene_from_dict(raw: dict, source: str | None = None) -> Scene:
    """Validate a raw nested dict into a fully resolved :class:`Scene` or raise :class:`SceneError`."""
    scene = resolve_defaults(schema.parse(Scene, raw, source))
    errs = check_scene(scene)
    if errs:
        raise SceneError(errs, source)
    if scene.particles is not None and scene.dem.max_speed is None:  # needs the checked particles and dt
        scene = dataclasses.replace(scene, dem=dataclasses.replace(scene.dem, max_speed=max_speed(scene)))
    if scene.particles is not None:
        errs = check_initial_state(scene)
        if errs:
            raise SceneError(errs, source)
    # the source the scene came from, for Scene.replace (not a field: equality and to_dict ignore it)
    object.__setattr__(scene, "_source", (copy.deepcopy(raw), source))
    return scene
