"""Which fluid forces act on the grains, and their constants: one frozen dataclass, validated once.

Every field carries ``doc``, ``units`` ("1" = dimensionless) and ``range`` in its metadata (the keys of
``fesed.fluid.config``); a bad value raises ``ValueError`` naming the field, the value and what is allowed.
The defaults are the paper's set: Syamlal-O'Brien drag, Saffman lift, pressure-gradient force and
buoyancy; added mass and lubrication off (section 2.3: "not considered in the present simulations").
"""

from __future__ import annotations

import math
import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fesed.closures.drag import DragLaw, drag_law
from fesed.closures.grain_forces import BUILTIN_GRAIN_FORCES, RESERVED, GrainForce, grain_force

#: the built-in forces, in the order fluid_forces computes (and total_force sums) them
FORCE_NAMES = ("drag", "lift", "pressure", "buoyancy", "added_mass", "lubrication")
# the FluidForceConfig fields that are the built-in grain forces' constants, in their params' order
_BUILTIN_CONSTANTS = {"lift": ("lift_coefficient",), "pressure": (), "buoyancy": ("gravity",),
                      "added_mass": ("added_mass_coefficient",),
                      "lubrication": ("lubrication_gap_min", "lubrication_gap_max")}


def _p(doc: str, units: str | None, rng: str | None, default: Any = None, factory=None):
    md = {"doc": doc, "units": units, "range": rng}
    if factory is not None:
        return field(default_factory=factory, metadata=md)
    return field(default=default, metadata=md)


def _fail(name: str, value: Any, allowed: str, units: str | None = None) -> None:
    u = "" if not units else (" (dimensionless)" if units == "1" else f" (units: {units})")
    raise ValueError(f"FluidForceConfig.{name} = {value!r} is out of range: allowed {allowed}{u}")


def _real(v: Any) -> bool:
    numeric = isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)
    return numeric and math.isfinite(v)


@dataclass(frozen=True)
class FluidForceConfig:
    """The fluid-particle forces of eq. (4-9), each switched on or off, with their constants (SI)."""

    drag: str | DragLaw | None = _p("drag law: a name in DRAG_LAWS, a DragLaw, or None (no drag)", None,
                                    None, "syamlal-obrien")
    drag_params: Mapping[str, float] = _p("overrides of the drag law's constants by name, e.g. "
                                          "{'c1': 0.8, 'd1': 2.65} for syamlal-obrien", None, None,
                                          factory=dict)
    lift: bool = _p("Saffman lift (eq. 9); needs the vorticity at the particles", None, None, True)
    lift_coefficient: float = _p("C_l of the Saffman lift", "1", "[0, inf)", 1.6)
    pressure_gradient: bool = _p("pressure-gradient force -V_p (grad p + grad p_mean)", None, None, True)
    buoyancy: bool = _p("buoyancy -rho_f V_p g (off where grad p holds the hydrostatic part)", None, None,
                        True)
    gravity: tuple[float, float, float] = _p("gravity g for the buoyancy", "m/s^2", "finite",
                                             (0.0, -9.81, 0.0))
    added_mass: bool = _p("added mass C_a rho_f V_p (DU_f/Dt - a_s), explicit", None, None, False)
    added_mass_coefficient: float = _p("C_a of the added mass", "1", "[0, inf)", 0.5)
    lubrication: bool = _p("particle-wall normal lubrication (Brenner 1961)", None, None, False)
    lubrication_gap_min: float = _p("gap below which the lubrication force is held, over d", "1",
                                    "(0, lubrication_gap_max)", 1e-4)
    lubrication_gap_max: float = _p("gap beyond which there is no lubrication force, over d", "1",
                                    "(lubrication_gap_min, inf)", 0.1)
    grain_forces: tuple[str | GrainForce, ...] = _p(
        "further grain forces: names in fesed.closures.GRAIN_FORCES or GrainForce records, computed after "
        "the built-ins", None, None, ())
    grain_force_params: Mapping[str, Mapping[str, float]] = _p(
        "overrides of the further grain forces' constants by force name, e.g. {'push': {'f_x': 1e-9}}", None,
        None, factory=dict)

    def __post_init__(self):
        if self.drag is not None:
            law = drag_law(self.drag)  # ValueError naming the unknown law and the allowed ones
            if not isinstance(self.drag_params, Mapping):
                _fail("drag_params", self.drag_params, "a mapping of constant names to numbers")
            for key, value in self.drag_params.items():
                if not _real(value):
                    _fail(f"drag_params[{key!r}]", value, "a finite number")
            law.constants(self.drag_params)  # ValueError on an unknown constant
        elif self.drag_params:
            _fail("drag_params", dict(self.drag_params), "empty when drag is None")
        object.__setattr__(self, "drag_params", types.MappingProxyType(dict(self.drag_params)))
        for name in ("lift", "pressure_gradient", "buoyancy", "added_mass", "lubrication"):
            if not isinstance(getattr(self, name), bool):
                _fail(name, getattr(self, name), "True or False")
        for name in ("lift_coefficient", "added_mass_coefficient"):
            v = getattr(self, name)
            if not _real(v) or v < 0:
                _fail(name, v, "[0, inf)", "1")
        g = tuple(self.gravity) if isinstance(self.gravity, (tuple, list, np.ndarray)) else ()
        if len(g) != 3 or not all(_real(c) for c in g):
            _fail("gravity", self.gravity, "three finite components", "m/s^2")
        object.__setattr__(self, "gravity", tuple(float(c) for c in g))
        lo, hi = self.lubrication_gap_min, self.lubrication_gap_max
        if not _real(lo) or lo <= 0:
            _fail("lubrication_gap_min", lo, "(0, lubrication_gap_max)", "1")
        if not _real(hi) or hi <= lo:
            _fail("lubrication_gap_max", hi, f"({lo!r}, inf)", "1")
        self._check_grain_forces()

    def _check_grain_forces(self) -> None:
        extra = self.grain_forces
        if isinstance(extra, (str, GrainForce)) or not isinstance(extra, (tuple, list)):
            _fail("grain_forces", extra, "a tuple of grain force names or GrainForce records")
        records = [grain_force(f) for f in extra]  # ValueError naming an unknown force and the allowed ones
        names = [f.name for f in records]
        for name in names:
            if name in RESERVED or name in BUILTIN_GRAIN_FORCES or names.count(name) > 1:
                _fail("grain_forces", tuple(extra), f"distinct names other than {RESERVED + FORCE_NAMES[1:]} "
                      f"(the built-ins are switched by their own fields)")
        object.__setattr__(self, "grain_forces", tuple(extra))
        params = self.grain_force_params
        if not isinstance(params, Mapping):
            _fail("grain_force_params", params, "a mapping of force names to mappings of constants")
        frozen = {}
        for name, values in params.items():
            if name not in names:
                _fail("grain_force_params", dict(params), f"keys among grain_forces {names}")
            if not isinstance(values, Mapping) or not all(_real(v) for v in values.values()):
                _fail(f"grain_force_params[{name!r}]", values, "a mapping of constant names to finite numbers")
            records[names.index(name)].constants(values)  # ValueError on an unknown constant
            frozen[name] = types.MappingProxyType(dict(values))
        object.__setattr__(self, "grain_force_params", types.MappingProxyType(frozen))
        # the plan of fluid_forces, resolved once (a force re-registered later is not picked up): the
        # active grain forces and their constants (read-only arrays), and the names of all active forces
        on = (self.lift, self.pressure_gradient, self.buoyancy, self.added_mass, self.lubrication)
        plan = tuple(BUILTIN_GRAIN_FORCES[k] for k, b in zip(FORCE_NAMES[1:], on) if b) + tuple(records)
        constants = tuple(self._constants_of(f) for f in plan)
        for c in constants:
            c.flags.writeable = False
        object.__setattr__(self, "_plan", plan)
        object.__setattr__(self, "_plan_constants", dict(zip((f.name for f in plan), constants)))
        drag = ("drag",) if self.drag is not None else ()
        object.__setattr__(self, "_enabled", drag + tuple(f.name for f in plan))

    @property
    def drag_law(self) -> DragLaw | None:
        """The DragLaw record, or None."""
        return None if self.drag is None else drag_law(self.drag)

    def drag_constants(self) -> np.ndarray:
        """The constants array ``c`` of the drag law, overrides applied."""
        return self.drag_law.constants(self.drag_params)

    @property
    def enabled(self) -> tuple[str, ...]:
        """Names of the active forces, the keys :func:`fesed.closures.fluid_forces` returns: the active
        built-ins in :data:`FORCE_NAMES` order, then ``grain_forces``."""
        return self._enabled

    @property
    def grain_force_records(self) -> tuple[GrainForce, ...]:
        """The active grain forces (all but the drag) as registry records, in ``enabled`` order (resolved
        when the config was made)."""
        return self._plan

    def grain_force_constants(self, force: GrainForce) -> np.ndarray:
        """The constants array ``c`` of an active grain force (read-only): a built-in's from this config's
        fields, a further force's from its defaults with ``grain_force_params`` applied."""
        c = self._plan_constants.get(force.name)
        return self._constants_of(force) if c is None else c

    def _constants_of(self, force: GrainForce) -> np.ndarray:
        if force.name in _BUILTIN_CONSTANTS:
            values = [getattr(self, k) for k in _BUILTIN_CONSTANTS[force.name]]
            flat = [float(c) for v in values for c in (v if isinstance(v, tuple) else (v,))]
            return force.constants(dict(zip(force.param_names, flat)))
        return force.constants(self.grain_force_params.get(force.name))

    def needs(self, name: str) -> bool:
        """Whether an active force reads the input ``name`` (e.g. "vorticity", "x"; GrainForce.needs)."""
        return any(name in f.needs for f in self.grain_force_records)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FluidForceConfig:
        """From a TOML table (``drag = "none"`` for no drag); ValueError names an unknown key."""
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"FluidForceConfig: unknown key(s) {', '.join(map(repr, unknown))}; "
                             f"allowed {', '.join(sorted(known))}")
        kw = dict(data)
        if kw.get("drag") == "none":  # TOML has no null
            kw["drag"] = None
        if "gravity" in kw:
            kw["gravity"] = tuple(kw["gravity"])
        if "grain_forces" in kw:
            kw["grain_forces"] = tuple(kw["grain_forces"])
        return cls(**kw)
