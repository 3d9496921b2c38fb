"""Scenes: one simulation described by typed, frozen dataclasses, loaded from TOML and validated once.

A scene comes from a TOML file (the built-ins live in ``fesed/scene/builtin/``), is patched by ``--set key=value``
overrides and becomes a :class:`Scene`. Every check happens at this edge, so the engine and the output
code can trust each field: unknown keys (with the nearest valid key), wrong types, missing keys, ranges
(with units), all done by the generic machinery of :mod:`fesed.scene.schema`, and the cross-field physics
(particles inside the domain, no initial overlap, the time step against the contact time; the fluid's
forcing and the solvers' own validation) of :mod:`fesed.scene.checks`. Derived defaults (``contact.kt``,
``dem.skin``, ``dem.max_speed``, ``fluid.column.dt``, ...) are filled in, so a loaded scene is fully
resolved and ``Scene.from_dict(scene.to_dict()) == scene``.
Units are SI; each field carries ``units``, ``range`` (or ``choices``) and ``doc`` in its dataclass metadata.

A scene is DEM-only (``[particles]`` with ``[domain]``, ``[contact]``, ``[dem]``), fluid-only (``[fluid]``,
none of the DEM tables) or coupled (both, with an optional ``[coupling]``; run by :mod:`fesed.runs.coupled`).
The ``[fluid]`` tables mirror the solvers' configuration dataclasses: ``[fluid.channel]`` is
``fesed.fluid.ChannelConfig`` with its ``FluidConfig`` (``[fluid.channel.scheme]`` = ``SchemeConfig``,
``[fluid.channel.sgs]`` = ``SGSConfig``), ``[fluid.column]`` is ``fesed.column.ColumnConfig``, and
``[fluid.forcing]`` (the wave of eq. 12-13 or a constant pressure gradient) feeds either. Their fields,
defaults and metadata are read from those classes by :func:`_mirror`, so a field added to a solver's
dataclass appears in the scene; :func:`fesed.scene.checks.fluid_config` builds the solver's configuration
from the scene. ``[coupling]`` (forces, averaging, inflow) becomes ``fesed.coupling.loop.CouplingConfig`` in
:mod:`fesed.runs.coupled`.

This module holds the tables and the loading; the names of :mod:`fesed.scene.schema` and
:mod:`fesed.scene.checks` that callers use are re-exported here, so ``from fesed.scene.tables import ...`` works
for all of them.

Adding a table, e.g. ``[sediment]``:

1. Declare it here with ``@scene_table`` and one ``param(doc, units, default=..., gt=/ge=/lt=/le=...,
   choices=...)`` per key (a nested table is ``table(Cls, doc)``, an array of tables is typed
   ``tuple[Cls, ...]``, free-form options ``dict[str, Scalar]``), or mirror a solver's dataclass with
   ``_mirror(...)``.
2. Add a field to :class:`Scene`: ``sediment: Sediment = table(Sediment, "...")`` (an optional table whose
   keys all have defaults), ``param("...", default=None)`` (an optional table that is absent unless
   given, like ``fluid``), ``table(Cls, "...", required_with="particles")`` (required when another
   top-level table is present) or ``table(Cls, "...", required=True)`` (listed before ``description``:
   dataclass fields without a default come first). Parsing, nearest-key errors, ``--set sediment.x=...``,
   ``to_dict``/``to_toml`` and ``fesed schema`` follow from the declaration.
3. A key whose default is derived from others: ``default=None, derived="how"`` here, and fill it in
   :func:`_resolve_defaults`.
4. Checks that involve several tables: a ``_check_sediment(scene)`` in :mod:`fesed.scene.checks`, called
   from ``check_scene``.
"""

from __future__ import annotations

import ast
import collections.abc
import dataclasses
import difflib
import re
import tomllib
import types
import typing
from collections.abc import Iterable, Iterator
from importlib import resources
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from fesed.scene import schema
from fesed.runs.outside import POLICIES as OUTSIDE_POLICIES
from fesed.column.config import CLOSURES, ColumnConfig
from fesed.column.config import GRAIN_VELOCITIES as COLUMN_GRAIN_VELOCITIES
from fesed.column.config import MIXING_LENGTHS as COLUMN_MIXING_LENGTHS
from fesed.column.config import FORCING_CONTROLS as COLUMN_FORCING_CONTROLS
from fesed.column.config import STARTS as COLUMN_STARTS
from fesed.fluid.config import ChannelConfig, FluidConfig, OscillatoryForcing, SchemeConfig, SGSConfig
from fesed.scene.checks import (
    Derived,
    FluidDerived,
    Population,
    check_initial_state,
    check_scene,
    contact_time,
    derive,
    derive_fluid,
    effective_gravity,
    fluid_config,
    max_speed,
    population,
    scene_contact_time,
)
from fesed.scene.schema import (
    AUTO,
    Interval,
    IntOrAuto,
    Scalar,
    SceneError,
    default_text,
    is_table_array,
    out_of_range,
    param,
    parse_value,
    scene_table,
    table,
    to_plain,
    toml_document,
    type_text,
)

__all__ = [
    # tables
    "Bed",
    "Body",
    "ChannelTable",
    "ColumnTable",
    "Contact",
    "Coupling",
    "DemSettings",
    "Domain",
    "Fluid",
    "Forcing",
    "Lattice",
    "Measure",
    "Output",
    "ParticleSpec",
    "Particles",
    "Run",
    "SGSTable",
    "Scene",
    "SheetFlow",
    "SchemeTable",
    "Vec3",
    "Wall",
    # loading
    "apply_overrides",
    "builtin_scenes",
    "load_scene",
    "read_raw",
    "scene_from_dict",
    "schema_fields",
    # re-exported from fesed.scene.schema
    "Interval",
    "SceneError",
    "default_text",
    "is_table_array",
    "out_of_range",
    "param",
    "parse_value",
    "scene_table",
    "table",
    "type_text",
    # re-exported from fesed.scene.checks
    "Derived",
    "FluidDerived",
    "Population",
    "check_scene",
    "contact_time",
    "derive",
    "derive_fluid",
    "effective_gravity",
    "fluid_config",
    "max_speed",
    "population",
    "scene_contact_time",
]

Vec3 = tuple[float, float, float]
THREADS_DOC = (
    "Numba threads of {what}: \"auto\" = the cores available to the process (its affinity; "
    "NUMBA_NUM_THREADS if set; under mpirun shared among the ranks of a node, at least 1), or a count of "
    "at most that; summary.json records the count used. More threads change the summation order of the "
    "contact forces (results within round-off, not bit for bit: README, Threads); may change at a restart"
)
OUTSIDE_DOC = (
    "error: stop the run with the step, time, ids and positions (status grains-outside, exit 3; a final "
    "checkpoint with --checkpoint-every); reflect: mirror the grain back across the face it crossed, normal "
    "velocity reversed; freeze: hold it there, velocity zero, never integrated again; remove: take it out "
    "of the DEM. reflect / freeze / remove: counted in summary.json's outside block, status "
    "grains-reflected / grains-frozen / grains-removed, not under mpirun (fesed.runs.outside)"
)


@scene_table
class Run:
    """Run control: how long to simulate and how often to write snapshots."""

    t_end: float = param("simulated end time", "s", gt=0)
    output_every: float = param(
        "interval between outputs: particle snapshots, fluid profiles and fields (also written at t=0 and "
        "t_end)",
        "s",
        gt=0,
    )
    seed: int = param("seed of the random lattice jitter", default=0, ge=0)
    progress: bool = param("show a progress bar on stderr", default=True)
    max_steps: float = param(
        "largest planned number of time steps (DEM steps; fluid steps without particles): a scene that plans "
        "more is refused, since it cannot finish (e.g. dem.dt = 1e-300 plans 4e296 steps). Default 1e8: ten "
        "times the largest built-in scene (sheetflow-case1/2: 1e7 DEM steps); raise it for longer runs",
        "1", default=1e8, gt=0,
    )
    max_output_gb: float = param(
        "largest estimated volume of the outputs (particle snapshots: 1.7 kB + 36 bytes per grain each, as "
        "measured on bed-settle; channel fields: 40 bytes per velocity node each): a scene that plans more "
        "is "
        "refused (e.g. run.output_every = 1e-12 on bed-settle: 60,001 snapshots, 54 GB). Default 20 GB: "
        "about "
        "five times the largest built-in scene (sheetflow-case1: 401 snapshots of 256,000 grains, 3.7 GB) "
        "and what a laptop's free disk holds; raise it for bigger outputs",
        "GB", default=20.0, gt=0,
    )


@scene_table
class Domain:
    """Simulation box [lo, hi] and which axes are periodic."""

    lo: Vec3 = param("lower corner", "m")
    hi: Vec3 = param("upper corner", "m")
    periodic: tuple[bool, bool, bool] = param("periodic flag per axis x, y, z", default=(False, False, False))


@scene_table
class Wall:
    """Infinite frictional plane wall; particles live on the side its normal points to."""

    point: Vec3 = param("a point on the plane", "m")
    normal: Vec3 = param("normal pointing into the particles (normalised when used)", "1")


@scene_table
class Contact:
    """Grain contact with Coulomb friction: Hookean spring-dashpot (LAMMPS gran/hooke/history) or
    Hertz-Mindlin (gran/hertz/history); walls use it too."""

    restitution: float = param(
        "normal coefficient of restitution e (sets the normal damping)", "1", gt=0, le=1
    )
    friction: float = param(
        "Coulomb friction coefficient mu (sand, glass: 0.1-0.8; a warning above 1, an error above 10, where "
        "sliding needs a tangential spring displacement of 35 normal overlaps: never, the same as no slip)",
        "1", ge=0)
    law: str = param(
        "contact law: \"linear\" (Hookean spring-dashpot, LAMMPS gran/hooke/history) or \"hertz-mindlin\" "
        "(Hertz normal force 4/3 E* sqrt(R*) delta^1.5, Mindlin no-slip tangential stiffness 8 G* sqrt(R* "
        "delta), viscoelastic dashpot: LAMMPS gran/hertz/history; fesed.dem.hertz)",
        default="linear", choices=("linear", "hertz-mindlin"))
    kn: float | None = param("normal spring stiffness (linear law: required; hertz-mindlin: not allowed)",
                             "N/m", default=None, gt=0)
    youngs_modulus: float | None = param(
        "Young's modulus E of grains and walls (hertz-mindlin: required; soft-sphere DEM takes 1e6-1e8 Pa, "
        "far below quartz's 7e10, so that dt stays practical)", "Pa", default=None, gt=0)
    poisson_ratio: float = param("Poisson ratio nu of grains and walls (hertz-mindlin)", "1", default=0.3,
                                 ge=0, lt=0.5)
    impact_speed: float | None = param(
        "normal impact speed at which hertz-mindlin's viscoelastic dashpot gives contact.restitution (slower "
        "impacts rebound more) and the time-step check takes the contact time (hertz-mindlin: required)",
        "m/s", default=None, gt=0)
    kt: float | None = param(
        "tangential spring stiffness", "N/m", default=None, ge=0, derived="2/7 kn (LAMMPS)"
    )
    tangential_damping_ratio: float = param("tangential / normal damping coefficient", "1", default=0.5, ge=0)
    wall_friction: float | None = param(
        "Coulomb friction coefficient against walls", "1", default=None, ge=0, derived="contact.friction"
    )


@scene_table
class Body:
    """Body forces: gravity, reduced by buoyancy in DEM-only scenes."""

    gravity: Vec3 = param("gravitational acceleration", "m/s2", default=(0.0, 0.0, 0.0))
    buoyancy_density: float = param(
        "fluid density whose buoyancy scales gravity by 1 - rho_f/rho_s (0: none)", "kg/m3", default=0.0, ge=0
    )


@scene_table
class DemSettings:
    """DEM integration settings."""

    dt: float = param("time step; at most t_c/20 (t_c/10 with predict_velocity = false; error), t_c/50 "
                      "recommended, at least t_c/10000 (error: smaller steps gain nothing)", "s", gt=0)
    skin: float | None = param(
        "neighbour-list skin distance", "m", default=None, gt=0, derived="0.2 x largest diameter"
    )
    threads: IntOrAuto = param(THREADS_DOC.format(what="the DEM kernels"), default=AUTO, ge=1)
    predict_velocity: bool = param(
        "dashpots see a second-order estimate of the end-of-step velocity "
        "(false: LAMMPS's half-step velocity)",
        default=True,
    )
    reproducible: bool = param(
        "sum the pair forces in 4 fixed chunks whatever the thread count, so that 1 to 4 threads give "
        "the same results bit for bit (false: the thread count sets the summation order, round-off)",
        default=False,
    )
    max_speed: float | None = param(
        "blow-up guard: any faster particle stops the run",
        "m/s",
        default=None,
        gt=0,
        derived="from the scene's energy and dt, see scene.max_speed()",
    )
    outside: str = param(
        "DEM-only scenes: what happens to a mobile grain beyond an open face of the box (a face of a "
        "non-periodic axis that no wall with normal along the axis closes), checked every 1 % of the run "
        "and at its end (a coupled scene uses coupling.outside). " + OUTSIDE_DOC,
        default="error",
        choices=OUTSIDE_POLICIES,
    )


@scene_table
class Lattice:
    """Simple-cubic lattice of equal spheres at origin + (i, j, k) * spacing, each displaced by jitter."""

    counts: tuple[int, int, int] = param("number of lattice sites along x, y, z", ge=1)
    spacing: float = param("lattice spacing", "m", gt=0)
    diameter: float = param("particle diameter", "m", gt=0)
    density: float = param("particle density", "kg/m3", gt=0)
    origin: Vec3 = param("position of site (0, 0, 0)", "m", default=(0.0, 0.0, 0.0))
    jitter: float = param("maximum uniform random displacement per axis", "m", default=0.0, ge=0)


@scene_table
class ParticleSpec:
    """One explicitly placed particle."""

    position: Vec3 = param("centre position", "m")
    diameter: float = param("diameter", "m", gt=0)
    density: float = param("density", "kg/m3", gt=0)
    velocity: Vec3 = param("initial velocity", "m/s", default=(0.0, 0.0, 0.0))
    omega: Vec3 = param("initial angular velocity", "rad/s", default=(0.0, 0.0, 0.0))
    frozen: bool = param("held fixed (a wall grain)", default=False)


@scene_table
class Bed:
    """A sheet-flow bed (paper section 4.1; fesed.sheetflow.bed): frozen hexagonally close-packed bottom
    layers (rows of grains along z, rows sqrt(3)/2 d apart along x: the box must tile, domain x length an
    even number of sqrt(3)/2 d, z length a whole number of d) and mobile grains poured above them as a
    jittered loose lattice and settled by the DEM alone under buoyant gravity (1 - rho_f/rho_s) g. Give the
    size as count or depth. Cached as bed-<hash of every bed parameter>.npz."""

    diameter: float = param("grain diameter d", "m", gt=0)
    density: float = param("grain density rho_s", "kg/m3", gt=0)
    frozen_layers: int = param("frozen close-packed (ABC-stacked) bottom layers (paper: 3)", "1", default=3,
                               ge=1)
    count: int | None = param(
        "total number of grains, the frozen ones included (Table 1: 256,000 and 108,000); or give depth",
        "1", default=None, ge=1, derived="from depth",
    )
    depth: float | None = param(
        "bed size in diameters: count = depth x the grains of one close-packed layer of the box (the bed "
        "depth in d at solid fraction pi/(3 sqrt 3) = 0.605; Table 1: 20 for case 1, 15 for case 2); or "
        "give count", "1", default=None, gt=0, derived="from count",
    )
    seed: int = param("seed of the pour lattice's random jitter (numpy PCG64)", "1", default=1, ge=0)
    spacing: float = param("pour lattice spacing, in diameters", "1", default=1.2, ge=1)
    jitter: float = param("largest random displacement of a pour site per axis, in diameters", "1",
                          default=0.1, ge=0, lt=0.5)
    settle_time: float = param("longest DEM settling time (it stops once settled)", "s", default=0.6, gt=0)
    settle_ke: float = param(
        "settled once the mean translational kinetic energy per mobile grain is below settle_ke m g' d "
        "(g' the buoyant gravity)",
        "1", default=1e-6, gt=0,
    )
    cache: str = param(
        'where the settled bed is kept as bed-<hash>.npz and found again: a folder (relative to the working '
        'folder), "run" (the output folder) or "off"', default="meshes/beds",
    )


@scene_table
class Particles:
    """Initial particles: a lattice, an explicit list or a sheet-flow bed."""

    lattice: Lattice | None = param("lattice fill ([particles.lattice])", default=None)
    list: tuple[ParticleSpec, ...] = param("explicit particles ([[particles.list]])", default=())
    bed: Bed | None = param("sheet-flow bed: frozen hexagonal layers and settled grains ([particles.bed])",
                            default=None)
    allow_overlap: bool = param("accept initially overlapping particles or walls", default=False)


@scene_table
class Measure:
    """Measurements reported in the run summary."""

    slab: tuple[float, float] | None = param(
        "y-range [ylo, yhi] for solid fraction and mean contacts", "m", default=None
    )
    collision: bool = param("measure restitution and contact time of a two-particle collision", default=False)


@scene_table
class Output:
    """What a run writes besides summary.json and scene.toml."""

    particles: bool = param("write particle snapshots (.vtu + particles.pvd)", default=True)
    fields: bool = param("write the fluid fields (fluid.xdmf + fluid.h5, channel mode)", default=True)
    plots: bool = param("write plots of the fluid profiles (profiles.png)", default=True)


# ------------------------------------------------------------------------------------------------ fluid
# The fluid tables mirror the solvers' configuration dataclasses (fesed.fluid.config, fesed.column.config):
# their fields, types, defaults and doc/units/range metadata are read from those classes, so a field added
# there appears here. ColumnConfig documents its fields in comments only, so its metadata is supplied in
# _COLUMN_METADATA (a field missing there still appears, with a placeholder doc).

_COLUMN_METADATA: dict[str, dict[str, Any]] = {
    "H": {
        "doc": "column height; no-slip bed at y = 0, free-slip top at y = H",
        "units": "m",
        "range": "(0, inf)",
    },
    "n_cells": {"doc": "number of cells", "units": "1", "range": "[1, inf)"},
    "grading": {
        "doc": "tanh grading toward the bed (0: uniform; top / bed cell ratio about cosh(grading)^2)",
        "units": "1",
        "range": "[0, 10]",
    },
    "degree": {"doc": "Lagrange degree of u", "units": "1", "range": "[1, 2]"},
    "turbulence_degree": {
        "doc": "Lagrange degree of k and ln(omega) (k-omega)",
        "units": "1",
        "range": "[1, 2]",
    },
    "nu": {"doc": "kinematic viscosity", "units": "m^2/s", "range": "(0, inf)"},
    "rho": {"doc": "fluid density", "units": "kg/m^3", "range": "(0, inf)"},
    "dt": {
        "doc": "time step",
        "units": "s",
        "range": "(0, inf)",
        "derived": "fluid.forcing.period / 200 (wave forcing; required with a pressure gradient)",
    },
    "closure": {
        "doc": "turbulence closure: laminar, k-omega (Wilcox 2006), spalart-allmaras (Spalart & Allmaras "
        "1994, SA-noft2; wall distance = height above y = 0: clear fluid over a smooth wall) or "
        "mixing-length (see mixing_length)",
        "range": str(CLOSURES),
    },
    "t0": {"doc": "initial time", "units": "s"},
    "start": {
        "doc": "initial state: auto (laminar-periodic with the wave, else rest), laminar-periodic (the exact "
        "periodic laminar Stokes layer), rest, wall-law (Reichardt's law; constant pressure gradient)",
        "range": str(COLUMN_STARTS),
    },
    "intensity_init": {
        "doc": "k-omega start (not wall-law): turbulence intensity, k = 1.5 (intensity u_ref)^2",
        "units": "1",
        "range": "(0, inf)",
    },
    "nut_ratio_init": {
        "doc": "k-omega start (not wall-law): omega = k / (nut_ratio nu)",
        "units": "1",
        "range": "(0, inf)",
    },
    "low_re": {"doc": "k-omega: Wilcox's (2006) low-Reynolds-number variant (resolved walls)"},
    "quadrature_degree": {
        "doc": "spalart-allmaras: Gauss quadrature degree of its forms",
        "units": "1",
        "range": "[2, 30]",
    },
    "ks": {"doc": "Nikuradse roughness of the bed (0: smooth wall)", "units": "m", "range": "[0, inf)"},
    "kappa": {"doc": "von Karman constant (mixing length, wall law)", "units": "1", "range": "(0, inf)"},
    "a_plus": {"doc": "van Driest damping constant A+", "units": "1", "range": "(0, inf)"},
    "lm_max": {"doc": "cap of the mixing length", "units": "m", "range": "(0, inf)", "derived": "no cap"},
    "mixing_length": {
        "doc": "mixing-length closure: van-driest (smooth wall at y = 0, l = kappa y (1 - exp(-y+/A+))) or "
        "bed-integral (a mobile bed inside the column, Drake & Calantoni 2001: l = kappa int_0^y (1 - "
        "eps_s/eps_s_max) dy', no damping)",
        "range": str(COLUMN_MIXING_LENGTHS),
    },
    "eps_s_max": {
        "doc": "bed-integral mixing length: packed-bed solid fraction at which l stops growing",
        "units": "1",
        "range": "(0, 1]",
        "derived": "the largest eps_s of the column at each step",
    },
    "drag_damping": {
        "doc": "k-omega: turbulence damped by the drag of the grains (Hsu, Jenkins & Liu 2004): sink "
        "2 beta (1 - t_mf) k / rho in k, c3_omega times it in omega; needs coupling.implicit_drag"
    },
    "bed_length_limit": {
        "doc": "k-omega with grains: the turbulence length sqrt(k)/(beta*^(1/4) omega) bounded by the "
        "bed-integral mixing length kappa int_0^y (1 - eps_s/eps_s_max) dy' (no eddies in the packed bed)"
    },
    "drag_t_mf": {
        "doc": "k-omega drag damping: fluid-grain velocity correlation t_mf (0: full damping)",
        "units": "1",
        "range": "[0, 1)",
    },
    "grain_velocity": {
        "doc": "coupled runs: the x velocity the grains see: point (u at the grain centre) or filtered (u "
        "smoothed by the coupling's averaging filter, its adjoint: the grains' implicit drag then equals the "
        "fluid's; point differs by O(1) where u changes over the filter width, as across a bed top)",
        "range": str(COLUMN_GRAIN_VELOCITIES),
    },
    "forcing_control": {
        "doc": "wave forcing: none (eq. 13 alone; a period-mean offshore current grows from the bed's "
        "asymmetric friction, -0.03 m/s at the top by the third period of sheetflow-case2-small) or "
        "free-stream (a uniform pressure-gradient correction, every step, keeps the top velocity on eq. 12 "
        "to solver tolerance, as a U-tube's piston fixes the free stream)",
        "range": str(COLUMN_FORCING_CONTROLS),
    },
    "drag_c3_omega": {
        "doc": "k-omega drag damping: coefficient of the omega sink (0: none; 0.2 is Hsu et al.'s "
        "C3eps = 1.2)",
        "units": "1",
        "range": "[0, inf)",
    },
    "petsc_options": {
        "doc": "PETSc option overrides, full names without the dash, prefix fesed_column_momentum_ (laminar, "
        "mixing-length) or fesed_column_komega_ (k-omega), e.g. fesed_column_komega_snes_max_it = 80"
    },
}

_RANGE = re.compile(r"\s*([\[(])\s*([^,]+?)\s*,\s*([^,]+?)\s*([\])])\s*")


def _range_metadata(text: str | None) -> dict[str, Any]:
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


def _scene_type(tp: Any) -> Any:
    """The scene type of a solver field's type; None where the scene cannot express it (callables ...)."""
    args = get_args(tp)
    optional = get_origin(tp) in (typing.Union, types.UnionType) and type(None) in args
    base = next(a for a in args if a is not type(None)) if optional and len(args) == 2 else tp
    if optional and len(args) > 2:
        return None
    if base in (float, int, bool, str):
        return base | None if optional else base
    if get_origin(base) in (collections.abc.Mapping, dict):
        item = get_args(base)[1] if get_args(base) else Any
        inner = _scene_type(item) if get_origin(item) in (collections.abc.Mapping, dict) else Scalar
        return dict[str, inner] if inner is not None else None
    return None


def _mirror(
    name: str,
    doc: str,
    sources: list[tuple[type, tuple[str, ...]]],
    *,
    overrides=None,
    supplement=None,
    nested=None,
) -> type:
    """A scene table whose fields are those of the solver dataclasses in ``sources``.

    ``sources``: (dataclass, excluded field names). Metadata (doc, units, range / choices) and defaults come
    from each dataclass field, then ``supplement[field]`` where the dataclass has none, then
    ``overrides[field]`` (e.g. a derived default). ``nested``: extra fields name -> (table class, doc).
    The table's ``__mirror__`` maps each field to (source dataclass, source field name).
    """
    overrides, supplement, nested = overrides or {}, supplement or {}, nested or {}
    annotations, namespace, mirror = {}, {}, {}
    for cls, excluded in sources:
        hints = get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.name in excluded or f.name in nested:
                continue
            tp = _scene_type(hints[f.name])
            if tp is None:
                raise TypeError(
                    f"{cls.__name__}.{f.name}: type {hints[f.name]} has no scene form; exclude it"
                )
            md = dict(f.metadata) if f.metadata.get("doc") else dict(supplement.get(f.name, {}))
            md.update(overrides.get(f.name, {}))
            rng = md.pop("range", None)
            spec = _range_metadata(rng) if isinstance(rng, (str, type(None))) else {"range": rng}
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
    namespace.update(__annotations__=annotations, __doc__=doc, __module__=__name__, __qualname__=name)
    cls = scene_table(type(name, (), namespace))
    cls.__mirror__ = mirror
    return cls


SchemeTable = _mirror(
    "SchemeTable",
    "Time stepping and pressure-velocity coupling of the VANS channel (mirrors fesed.fluid.SchemeConfig).",
    [(SchemeConfig, ())],
    overrides={
        "quadrature_degree": {"derived": "UFL's estimate (2 degree + 2 with an SGS model)"},
        "petsc_options": {
            "doc": "PETSc options per sub-solve ([fluid.channel.scheme.petsc_options.pressure] pc_type = "
            '"gamg", ...); sub-solves: momentum, pressure, correction, pressure_update, sgs, coupled '
            "(prefix fesed_<sub-solve>_)"
        },
    },
)
SGSTable = _mirror(
    "SGSTable",
    "Sub-grid-scale model of the VANS channel (mirrors fesed.fluid.SGSConfig).",
    [(SGSConfig, ())],
)
ChannelTable = _mirror(
    "ChannelTable",
    "The periodic VANS channel (fluid.mode = 'channel'): x streamwise and z lateral periodic, no-slip bed "
    "at y = 0, free-slip top at y = height; mirrors fesed.fluid.ChannelConfig and its FluidConfig.",
    [(ChannelConfig, ("fluid", "forcing")), (FluidConfig, ("gravity",))],
    overrides={
        "depth": {"doc": "lateral thickness Lz (0: a 2D channel in x-y)", "range": "[0, inf)"},
        "cell": {"default": None, "derived": "hexahedron in 3D, quadrilateral in 2D"},
        "start": {
            "default": None,
            "derived": "stokes with the wave forcing, else rest",
            "doc": "initial state: stokes (the laminar periodic Stokes-layer solution at t0; wave forcing) "
            "or rest",
        },
    },
    nested={
        "scheme": (SchemeTable, "time stepping and coupling ([fluid.channel.scheme])"),
        "sgs": (SGSTable, "sub-grid-scale model ([fluid.channel.sgs])"),
    },
)
ColumnTable = _mirror(
    "ColumnTable",
    "The 1DV column (fluid.mode = 'column'): horizontally averaged momentum on 0 < y < H with a RANS "
    "closure; mirrors fesed.column.ColumnConfig (its forcing keys are in [fluid.forcing]).",
    [(ColumnConfig, ("u1", "u2", "period", "dpdx"))],
    supplement=_COLUMN_METADATA,
)

FORCING_KINDS = ("wave", "pressure-gradient")
_WAVE_DEFAULTS = {f.name: f.default for f in dataclasses.fields(OscillatoryForcing)}


@scene_table
class Forcing:
    """Driving force of the fluid: the wave of eq. 12-13 or a constant pressure gradient."""

    kind: str = param(
        "wave: free stream u_inf = u1 sin(w t) - u2 cos(2 w t), w = 2 pi / period (eq. 12), driven by "
        "(1/rho) dp/dx = -du_inf/dt (eq. 13); pressure-gradient: a constant dpdx",
        default="wave",
        choices=FORCING_KINDS,
    )
    u1: float | None = param(
        "first-harmonic free-stream amplitude (wave)",
        "m/s",
        default=None,
        ge=0,
        derived=f"{_WAVE_DEFAULTS['u1']} (Table 1) for the wave",
    )
    u2: float | None = param(
        "second-harmonic amplitude, the asymmetry (wave)",
        "m/s",
        default=None,
        ge=0,
        derived=f"{_WAVE_DEFAULTS['u2']} (Table 1) for the wave",
    )
    period: float | None = param(
        "wave period T", "s", default=None, gt=0, derived=f"{_WAVE_DEFAULTS['period']} (Table 1) for the wave"
    )
    dpdx: float | None = param(
        "constant pressure gradient dp/dx (pressure-gradient; negative drives the flow along +x)",
        "Pa/m",
        default=None,
        derived='not set (required with kind = "pressure-gradient")',
    )


FLUID_MODES = ("channel", "column")
#: t/T of the paper's figures 6-10 (0, 0.21, 0.71), the flow reversal 0.5, and tenths of the cycle for the
#: profile panels of figures 3-4 (the text does not list their phases)
SHEETFLOW_PHASES = (0.0, 0.1, 0.21, 0.3, 0.4, 0.5, 0.6, 0.71, 0.8, 0.9)


@scene_table
class SheetFlow:
    """Sheet-flow outputs of a coupled scene with [particles.bed] and the wave forcing (section 4;
    fesed.sheetflow.output.SheetFlowRecorder): transport rate q(t) of eq. 14, net rate, profiles and
    micromechanics at phases t/T of the wave of eq. 12 (absolute time: t/T = 0 at t = 0)."""

    phases: tuple[float, ...] = param(
        "phases t/T of the phase-averaged profiles, micromechanics and force networks", "1",
        default=SHEETFLOW_PHASES, ge=0, lt=1,
    )
    spin_up_periods: int = param(
        "whole periods left out of the phase averages and of the net transport rate", "1", default=1, ge=0
    )
    sample_every: float | None = param(
        "interval of the transport-rate time series q(t)", "s", default=None, gt=0,
        derived="fluid.forcing.period / 100",
    )


@scene_table
class Coupling:
    """CFD-DEM coupling of a scene with both [particles] and [fluid] (fesed.coupling.loop.CouplingConfig).

    One fluid step per n = fluid dt / dem.dt DEM sub-steps (n implied by the two time steps). Gravity is
    [body].gravity for both phases; buoyancy is a fluid force here (leave body.buoyancy_density at 0).
    """

    drag: str = param(
        "drag law: a name in fesed.closures.DRAG_LAWS (syamlal-obrien, di-felice, gidaspow, stokes, or one "
        'registered with register_drag_law) or "none"',
        default="syamlal-obrien",
    )
    lift: bool = param("Saffman lift (eq. 9)", default=False)
    pressure_gradient: bool = param("pressure-gradient force -V_p grad p", default=True)
    buoyancy: bool = param("buoyancy -rho_f V_p g", default=True)
    added_mass: bool = param("added mass (explicit, C_a = 0.5)", default=False)
    bandwidth: float | None = param(
        "averaging bandwidth b (diffusion filter to tau = b^2/4)", "m", default=None, ge=0,
        derived="6 x largest diameter (SediFoam)",
    )
    averaging_steps: int = param("implicit pseudo-time steps of the averaging filter", default=6, ge=1)
    eps_s_cap: float = param(
        "upper bound of the averaged solid fraction eps_s (SediFoam: 0.70)", "1", default=0.70, gt=0, le=1
    )
    inflow: float = param(
        "superficial upward mixture velocity q through the permeable bed at y = 0 (1DV column; 0: closed)",
        "m/s",
        default=0.0,
    )
    threads: IntOrAuto = param(THREADS_DOC.format(what="the locate / average / evaluate kernels"),
                               default=AUTO, ge=1)
    implicit_drag: bool = param(
        "semi-implicit drag: the averaged drag coefficient enters the fluid momentum operator (stable at "
        "dense packing with large fluid steps; 1DV column)",
        default=False,
    )
    dispersion: bool = param(
        "stochastic turbulent dispersion: each grain's drag sees a Langevin velocity fluctuation of variance "
        "2k/3 and time scale C_T k/epsilon from the RANS closure (1DV column; fesed.closures.dispersion)",
        default=False,
    )
    dispersion_time_scale: float = param(
        "C_T of the dispersion's Lagrangian time scale T_L = C_T k/epsilon", "1", default=0.15, gt=0
    )
    dispersion_seed: int = param("seed of the dispersion's reproducible noise", default=0, ge=0)
    outside: str = param(
        "what happens to a mobile grain outside the fluid (in no cell of its mesh: the 1DV column below 0 "
        "or above H; where it would feel no fluid force), checked at the start of every coupling step and "
        "at the end of the run. " + OUTSIDE_DOC,
        default="error",
        choices=OUTSIDE_POLICIES,
    )


@scene_table
class Fluid:
    """The fluid phase: which solver (mode), its parameters and the forcing."""

    mode: str = param(
        "channel: VANS in the periodic 2D/3D channel (fesed.fluid); column: the 1DV horizontally averaged "
        "column with a RANS closure (fesed.column)",
        choices=FLUID_MODES,
    )
    forcing: Forcing = table(Forcing, "driving force ([fluid.forcing])")
    channel: ChannelTable | None = param(
        "channel parameters ([fluid.channel]; mode = 'channel' only)",
        default=None,
        derived="the table's defaults with mode = 'channel'",
    )
    column: ColumnTable | None = param(
        "column parameters ([fluid.column]; mode = 'column' only)",
        default=None,
        derived="the table's defaults with mode = 'column'",
    )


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


# -------------------------------------------------------------------------------------- loading / saving
def schema_fields(cls: type | None = None, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field, Any]]:
    """Every field of the scene schema, depth first: (dotted path, dataclass field, type without Optional).

    Entries of arrays of tables appear once, as ``walls[0].point``.
    """
    return schema.walk_fields(cls or Scene, prefix)


def apply_overrides(raw: dict, overrides: Iterable[str]) -> dict:
    """A copy of ``raw`` with each ``dotted.key=value`` applied, the keys checked against the schema."""
    return schema.apply_overrides(Scene, raw, overrides)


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
    scene = _resolve_defaults(schema.parse(Scene, raw, source))
    errs = check_scene(scene)
    if errs:
        raise SceneError(errs, source)
    if scene.particles is not None and scene.dem.max_speed is None:  # needs the checked particles and dt
        scene = dataclasses.replace(scene, dem=dataclasses.replace(scene.dem, max_speed=max_speed(scene)))
    if scene.particles is not None:
        errs = check_initial_state(scene)
        if errs:
            raise SceneError(errs, source)
    return scene


def _resolve_defaults(scene: Scene) -> Scene:
    """``scene`` with the derived defaults the cross-field checks rely on filled in."""
    if scene.fluid is not None:
        scene = dataclasses.replace(scene, fluid=_resolve_fluid(scene.fluid))
    if scene.particles is None or scene.contact is None or scene.dem is None:
        return scene
    if scene.fluid is not None:
        coupling = scene.coupling or Coupling()
        if coupling.bandwidth is None:
            coupling = dataclasses.replace(coupling, bandwidth=6.0 * population(scene.particles).d_max)
        scene = dataclasses.replace(scene, coupling=coupling)
        wave = scene.fluid.forcing.kind == "wave"
        if scene.particles.bed is not None and wave and scene.sheetflow is None:
            scene = dataclasses.replace(scene, sheetflow=SheetFlow())
        if scene.sheetflow is not None and wave and scene.sheetflow.sample_every is None:
            every = scene.fluid.forcing.period / 100.0
            scene = dataclasses.replace(scene, sheetflow=dataclasses.replace(scene.sheetflow,
                                                                             sample_every=every))
    contact, dem = scene.contact, scene.dem
    if contact.kt is None and contact.kn is not None:
        contact = dataclasses.replace(contact, kt=2.0 / 7.0 * contact.kn)  # LAMMPS' default for kt = NULL
    if contact.wall_friction is None:
        contact = dataclasses.replace(contact, wall_friction=contact.friction)
    if dem.skin is None:
        dem = dataclasses.replace(dem, skin=0.2 * population(scene.particles).d_max)
    return dataclasses.replace(scene, contact=contact, dem=dem)


def _resolve_fluid(fluid: Fluid) -> Fluid:
    """The fluid table with the selected mode's table and the derived defaults filled in."""
    forcing = fluid.forcing
    if forcing.kind == "wave":
        forcing = dataclasses.replace(
            forcing, **{k: _WAVE_DEFAULTS[k] for k in ("u1", "u2", "period") if getattr(forcing, k) is None}
        )
    wave = forcing.kind == "wave"
    channel, column = fluid.channel, fluid.column
    if fluid.mode == "channel":
        channel = channel or ChannelTable()
        if channel.cell is None:
            channel = dataclasses.replace(
                channel, cell="quadrilateral" if channel.depth == 0 else "hexahedron"
            )
        if channel.start is None:
            channel = dataclasses.replace(channel, start="stokes" if wave else "rest")
    if fluid.mode == "column":
        column = column or ColumnTable()
        if column.dt is None and wave and forcing.period is not None:
            column = dataclasses.replace(column, dt=forcing.period / 200.0)
    return dataclasses.replace(fluid, forcing=forcing, channel=channel, column=column)
