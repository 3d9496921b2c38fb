"""The sub-grid-scale (eddy-viscosity) registry of the VANS channel: ``register_closure(name, builder)``.

``SGSConfig.model`` names a registered model; the built-ins "none", "smagorinsky" and "keqn" (the forms in
fesed.forms.sgs) are registered like a user's, by fesed.fluid.sgs_builtin (which the solver imports). A
builder receives :class:`SGSInputs` and returns :class:`SGSParts`: the eddy viscosity nu_sgs [m^2/s] that enters eq. (2b) as R = nu grad u + 2 nu_sgs S(u)
(fesed.forms.vans.stress) and, for a transported model, its k levels and sub-solve. A constant eddy
viscosity, for example::

    from fesed.fluid.sgs_models import SGSParts, register_closure
    from fesed.column.closures import ClosureCoefficient

    register_closure("constant", lambda c: SGSParts(nu_sgs=c.coefficients["nu_t"]),
                     coefficients=[ClosureCoefficient("nu_t", "m^2/s", (0.0, None), "eddy viscosity", 0.0,
                                                      open_low=False)])
    SGSConfig(model="constant", coefficients={"nu_t": 1e-4})

A model's declared coefficients are ``SGSConfig.coefficients`` (name -> value), checked against their
units and ranges when the config is built; the built-ins' are SGSConfig's own fields (Cs; Ck, Ce, k_init,
k_degree). Nothing here imports DOLFINx at import time (config checks stay cheap).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from fesed.column.closures import ClosureCoefficient

Expr = Any


@dataclass(frozen=True)
class SGSInputs:
    """What an SGS builder receives. u: the solver's velocity Function u^{n+1} [m/s]; u_adv: the advecting
    velocity (BDF extrapolation of u^n, u^{n-1}) [m/s], which nu_sgs should use to keep the momentum
    system linear; delta: the filter width [m] (a DG0 Function, van-Driest-damped if configured); nu
    [m^2/s], dt [s], bdf (fesed.forms.time), eps (eps_f levels or None), dx: the solver's Constants and
    measure; config: the SGSConfig; coefficients: the model's declared coefficients; solver: the
    VANSSolver (mesh, domain, comm, config)."""

    u: Expr
    u_adv: Expr
    delta: Expr
    nu: Expr
    dt: Expr
    bdf: tuple
    eps: tuple | None
    dx: Any
    config: Any
    coefficients: Mapping[str, float]
    solver: Any


@dataclass(frozen=True)
class SGSParts:
    """nu_sgs [m^2/s] (UFL); for a transported model its k Functions (k^{n+1}, k^n, k^{n-1}) [m^2/s^2], the
    periodic constraint of their space and the LinearSubSolve of its equation (solved after the
    momentum-pressure steps, k clipped at 0), else None."""

    nu_sgs: Expr
    k: tuple | None = None
    constraint: Any = None
    solve: Any = None


@dataclass(frozen=True)
class SGSModel:
    """A registered SGS model: builder(SGSInputs) -> SGSParts (None for "none"), its coefficients."""

    name: str
    builder: Callable[[SGSInputs], SGSParts] | None
    coefficients: tuple[ClosureCoefficient, ...] = ()

    def coefficient_values(self, overrides: Mapping[str, float]) -> dict[str, float]:
        out = {c.name: c.default for c in self.coefficients if c.default is not None}
        out.update(overrides)
        return out


_REGISTRY: dict[str, SGSModel] = {}


def register_closure(name: str, builder: Callable[[SGSInputs], SGSParts] | None, *,
                     coefficients: Sequence[ClosureCoefficient] = (), replace: bool = False) -> SGSModel:
    """Register an SGS model under ``name`` (SGSConfig.model = name). ValueError if taken (unless replace)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"register_closure: name = {name!r}: a non-empty string")
    if (name in _REGISTRY or name in BUILTIN_NAMES) and not replace:
        raise ValueError(f"register_closure: an SGS model {name!r} is registered already (replace=True to "
                         "replace it)")
    if builder is not None and not callable(builder):
        raise ValueError(f"register_closure({name!r}): builder = {builder!r} is not callable")
    _REGISTRY[name] = SGSModel(name, builder, tuple(coefficients))
    return _REGISTRY[name]


def unregister_closure(name: str) -> None:
    """Remove a user's SGS model (the built-ins stay)."""
    if name in BUILTIN_NAMES:
        raise ValueError(f"unregister_closure: {name!r} is a built-in SGS model")
    _REGISTRY.pop(name, None)


def model_names() -> tuple[str, ...]:
    """The registered SGS models' names, built-ins first."""
    return BUILTIN_NAMES + tuple(n for n in _REGISTRY if n not in BUILTIN_NAMES)


def get_model(name: str) -> SGSModel:
    if name not in _REGISTRY:
        raise ValueError(f"SGS model {name!r} is not registered; registered: {', '.join(model_names())}")
    return _REGISTRY[name]


def check_coefficients(name: str, values: Mapping[str, Any]) -> str | None:
    """None if every entry is a declared coefficient of model ``name`` within its range, else why."""
    entry = _REGISTRY.get(name)
    declared = {c.name: c for c in (entry.coefficients if entry else ())}
    for key, value in values.items():
        if key not in declared:
            return (f"[{key!r}]: not a coefficient of SGS model {name!r} (its coefficients: "
                    f"{', '.join(declared) or 'none; the built-ins use SGSConfig fields'})")
        why = declared[key].check(value)
        if why is not None:
            return f"[{key!r}] = {value!r} is out of range: allowed {why} (units: {declared[key].units})"
    return None


#: the built-in models, registered by fesed.fluid.sgs_builtin (imported by the solver)
BUILTIN_NAMES = ("none", "smagorinsky", "keqn")


__all__ = ["BUILTIN_NAMES", "SGSInputs", "SGSModel", "SGSParts", "check_coefficients", "get_model",
           "model_names",
           "register_closure", "unregister_closure"]
