"""The turbulence-closure registry of the 1DV column: ``register_closure(name, builder, ...)``.

A closure gives the eddy viscosity nu_t of the column's momentum equation (fesed.forms.column) and, for a
transported closure, the residuals of its own fields, solved together with u in one Newton system. The
built-ins ("laminar", "mixing-length", "k-omega", "spalart-allmaras") are registered like any user closure,
by fesed.column.builtin_closures when it is imported (the solver imports it); their names and declared
coefficients are known here already, so that a configuration is checked without UFL. A user's closure,
e.g. a constant eddy viscosity::

    from fesed.column.closures import ClosureCoefficient, ClosureForms, register_closure

    def constant_nu_t(c):                        # c: ClosureInputs
        return ClosureForms(nu_t=c.coefficients["nu_t"])

    register_closure("constant", constant_nu_t, linear=True,
                     coefficients=[ClosureCoefficient("nu_t", "m^2/s", (0.0, None), "eddy viscosity", 0.0)])
    ColumnConfig(closure="constant", closure_coefficients={"nu_t": 1e-5}, ...)

Every coefficient a closure declares is a ColumnConfig field: ``closure_coefficients`` (name -> value),
checked against the declared units and range when the config is built. Nothing here imports DOLFINx or
UFL (the scene layer checks names cheaply); builders run inside the solver.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

Expr = Any


@dataclass(frozen=True)
class ClosureCoefficient:
    """A coefficient of a closure, settable as ``ColumnConfig.closure_coefficients[name]``.

    units: SI units ("1" dimensionless); bounds: (low, high), None for unbounded, the low bound exclusive
    when ``open_low`` (e.g. > 0); default: the value the closure uses when it is not set (None: the
    builder's own, e.g. fesed.forms.turbulence.WILCOX2006).
    """

    name: str
    units: str
    bounds: tuple[float | None, float | None]
    doc: str
    default: float | None = None
    open_low: bool = True

    @property
    def range(self) -> str:
        lo, hi = self.bounds
        left = "(-inf" if lo is None else ("(" if self.open_low else "[") + f"{lo:g}"
        return f"{left}, {'inf)' if hi is None else f'{hi:g}]'}"

    def check(self, value: Any) -> str | None:
        """None if value is allowed, else the reason."""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return "a finite number"
        lo, hi = self.bounds
        if lo is not None and (value <= lo if self.open_low else value < lo):
            return self.range
        if hi is not None and value > hi:
            return self.range
        return None


@dataclass(frozen=True)
class ClosureInputs:
    """What a closure builder receives (UFL objects on the column's interval mesh, SI units).

    u: velocity at t + dt [m/s] (the unknown, or its component of the mixed unknown); v: its test function.
    u_n, u_nm1: velocity at t and t - dt. fields: name -> (new, at t, at t - dt, test function) of each
    transported field. eps: (eps_f at t + dt, t, t - dt) [1]. nu [m^2/s], rho [kg/m^3], dt [s]: Constants;
    bdf: the BDF weights (fesed.forms.time). y: the height above the bed [m]. u_tau: the friction velocity
    extrapolated to t + dt [m/s] (a Constant). config: the ColumnConfig. coefficients: the closure's
    declared coefficients, name -> value (ColumnConfig.closure_coefficients over the declared defaults).
    solver: the ColumnSolver (its Functions l_m, beta, ... and h_bed).
    """

    u: Expr
    v: Expr
    u_n: Expr
    u_nm1: Expr
    fields: Mapping[str, tuple]
    eps: tuple
    nu: Expr
    rho: Expr
    dt: Expr
    bdf: tuple
    y: Expr
    u_tau: Expr
    config: Any
    coefficients: Mapping[str, float]
    solver: Any


@dataclass(frozen=True)
class ClosureForms:
    """What a builder returns: nu_t at t + dt (may depend on u) [m^2/s]; nu_t_state the same at t (for the
    profiles; None: not output); residual the transported fields' residual form (None without);
    turbulence (k, omega) at t as UFL expressions for ``turbulence_by_cell`` (None: local equilibrium from
    nu_t and |du/dy|); quadrature_degree: a fixed rule for the whole residual (None: UFL's estimate)."""

    nu_t: Expr
    nu_t_state: Expr | None = None
    residual: Any = None
    turbulence: tuple | None = None
    quadrature_degree: int | None = None


@dataclass(frozen=True)
class ColumnClosure:
    """A registered closure. builder(ClosureInputs) -> ClosureForms. transported: the names of its fields
    in the mixed unknown after u. linear: the momentum residual stays linear in u (one KSP solve, the
    operator refactorised only when dt, the BDF order or eps_f change) else Newton (SNES). prefix: PETSc
    options prefix of the sub-solve. Hooks for transported closures, each taking the solver first:
    boundary_conditions(solver, bed_facets) -> Dirichlet conditions of the fields (default: 0 at the bed);
    initialise(solver, start) sets the fields at t and t - dt; floors(solver) -> the Newton test's floor
    of each field; before_step(solver, u_tau) updates wall values."""

    name: str
    builder: Callable[[ClosureInputs], ClosureForms]
    transported: tuple[str, ...] = ()
    linear: bool = False
    prefix: str = "fesed_column_momentum_"
    coefficients: tuple[ClosureCoefficient, ...] = ()
    boundary_conditions: Callable | None = None
    initialise: Callable | None = None
    floors: Callable | None = None
    before_step: Callable | None = None
    doc: str = field(default="", compare=False)

    def coefficient_values(self, overrides: Mapping[str, float]) -> dict[str, float]:
        """The declared defaults (those not None) overridden by ``overrides``."""
        out = {c.name: c.default for c in self.coefficients if c.default is not None}
        out.update(overrides)
        return out


#: the built-in closures (registered by fesed.column.builtin_closures) and their declared coefficients
BUILTIN_NAMES = ("laminar", "k-omega", "spalart-allmaras", "mixing-length")
K_OMEGA_COEFFICIENTS = tuple(ClosureCoefficient(n, "1", (0.0, None), d) for n, d in (
    ("alpha", "production coefficient alpha (13/25)"), ("beta0", "omega sink beta0 (0.0708)"),
    ("beta_star", "k sink beta* (9/100)"), ("sigma", "omega diffusivity sigma (1/2)"),
    ("sigma_star", "k diffusivity sigma* (3/5)"), ("sigma_do", "cross-diffusion sigma_do (1/8)"),
    ("c_lim", "stress limiter C_lim (7/8)"), ("alpha0", "low-Re alpha0 (1/9)"),
    ("r_beta", "low-Re R_beta (8)"), ("r_k", "low-Re R_k (6)"), ("r_omega", "low-Re R_omega (2.61)")))
SA_COEFFICIENTS = tuple(ClosureCoefficient(n, "1", (0.0, None), d) for n, d in (
    ("cb1", "production cb1 (0.1355)"), ("sigma", "diffusivity sigma (2/3)"), ("cb2", "cb2 (0.622)"),
    ("kappa", "von Karman constant of the wall distance (0.41)"), ("cw2", "cw2 (0.3)"), ("cw3", "cw3 (2)"),
    ("cv1", "fv1 damping cv1 (7.1)"), ("c2", "S~ limiter c2 (0.7)"), ("c3", "S~ limiter c3 (0.9)")))
BUILTIN_COEFFICIENTS = {"k-omega": K_OMEGA_COEFFICIENTS, "spalart-allmaras": SA_COEFFICIENTS}

_REGISTRY: dict[str, ColumnClosure] = {}


def register_closure(name: str, builder: Callable[[ClosureInputs], ClosureForms], *,
                     transported: Sequence[str] = (), linear: bool = False,
                     prefix: str = "fesed_column_momentum_", coefficients: Sequence[ClosureCoefficient] = (),
                     boundary_conditions=None, initialise=None, floors=None, before_step=None,
                     doc: str = "", replace: bool = False) -> ColumnClosure:
    """Register a column closure under ``name`` (ColumnConfig.closure = name); see :class:`ColumnClosure`.
    ValueError if the name is taken (unless replace=True) or a transported closure is declared linear."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"register_closure: name = {name!r}: a non-empty string")
    if (name in _REGISTRY or name in BUILTIN_NAMES) and not replace:
        raise ValueError(f"register_closure: a closure {name!r} is registered already (replace=True to "
                         "replace it)")
    if not callable(builder):
        raise ValueError(f"register_closure({name!r}): builder = {builder!r} is not callable")
    if linear and transported:
        raise ValueError(f"register_closure({name!r}): a closure with transported fields is not linear")
    entry = ColumnClosure(name, builder, tuple(transported), bool(linear), prefix, tuple(coefficients),
                          boundary_conditions, initialise, floors, before_step, doc)
    _REGISTRY[name] = entry
    return entry


def unregister_closure(name: str) -> None:
    """Remove a user's closure (the built-ins stay)."""
    if name in BUILTIN_NAMES:
        raise ValueError(f"unregister_closure: {name!r} is a built-in closure")
    _REGISTRY.pop(name, None)


def closure_names() -> tuple[str, ...]:
    """The registered closures' names, built-ins first."""
    return BUILTIN_NAMES + tuple(n for n in _REGISTRY if n not in BUILTIN_NAMES)


def get_closure(name: str) -> ColumnClosure:
    """The closure registered as ``name``; ValueError listing the registered ones (the built-ins are
    registered once fesed.column.builtin_closures is imported, as by the solver)."""
    if name not in _REGISTRY:
        raise ValueError(f"closure {name!r} is not registered; registered: {', '.join(closure_names())}")
    return _REGISTRY[name]


def check_coefficients(name: str, values: Mapping[str, Any]) -> str | None:
    """None if every entry of ``values`` is a declared coefficient of closure ``name`` within its range,
    else the message (naming key, value, units and the allowed range)."""
    entry = _REGISTRY.get(name)
    declared = {c.name: c for c in (entry.coefficients if entry else BUILTIN_COEFFICIENTS.get(name, ()))}
    for key, value in values.items():
        if key not in declared:
            allowed = ", ".join(declared) or "none"
            return f"[{key!r}]: not a coefficient of closure {name!r} (its coefficients: {allowed})"
        why = declared[key].check(value)
        if why is not None:
            return f"[{key!r}] = {value!r} is out of range: allowed {why} (units: {declared[key].units})"
    return None


__all__ = ["BUILTIN_NAMES", "ClosureCoefficient", "ClosureForms", "ClosureInputs", "ColumnClosure",
           "check_coefficients",
           "closure_names", "get_closure", "register_closure", "unregister_closure"]
