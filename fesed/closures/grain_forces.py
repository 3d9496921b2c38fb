r"""The grain-force registry: every fluid force on a grain but the drag, by name, one record each.

A grain force is a :class:`GrainForce`: a name, a function ``fn(grains, c, out)`` and the names and default
values of its constants. :func:`fesed.closures.fluid_forces` calls ``fn`` once per call (once per coupling
step), from Python, for each active force:

- ``grains``: a :class:`GrainInputs`, the per-grain arrays by name (SI, checked and converted on first
  access: (N, 3) or (N,) float64, C-contiguous): ``d`` [m], ``U_s`` [m/s], ``U_f`` [m/s], ``eps_f`` [1],
  ``grad_p`` [Pa/m], ``grad_p_mean`` (3,) [Pa/m], ``vorticity`` [1/s], ``DU_f_Dt``, ``a_s`` [m/s^2],
  ``x`` [m], the scalars ``rho_f`` [kg/m^3], ``mu_f`` [Pa s], and ``rho_s`` [kg/m^3] or None,
  ``walls`` (points, unit normals) or None. ``grains.has(name)`` tells whether an input was given;
  ``grains.n`` is N.
- ``c``: the constants, a float64 array in the order of ``params``, overrides applied
  (``FluidForceConfig.grain_force_params``; for the built-ins, the config fields of the same names).
- ``out``: the (N, 3) force on each grain [N] to fill (its old contents are undefined).

The per-grain work is NumPy code or a Numba kernel that ``fn`` calls: the built-ins are two-line
wrappers of the Numba kernels of :mod:`fesed.closures.forces`, so no Python object enters an inner loop
(the Python cost is one call per force and step; the default forces measured against the driver before
the registry, in one process: +6 us per call at 100 grains (31 vs 25 us), equal at 10^4 (806 vs 807 us),
+1 % at 10^5 (8.33 vs 8.23 ms); benchmarks/grain_force_registry.py).
``needs`` names the inputs the force reads: the coupling evaluates the vorticity only if an active force
needs it, and gives the grain positions ``x`` only to forces that need them.

Register one without touching a loop::

    def uniform_push(grains, c, out):        # a force c [N] along x on every grain
        out[:] = 0.0
        out[:, 0] = c[0]

    register_grain_force(GrainForce("push", uniform_push, (("f_x", 1e-9),)))
    FluidForceConfig(grain_forces=("push",), grain_force_params={"push": {"f_x": 2e-9}})

The fluid receives minus every active force that its own equations do not already hold (the coupling's
``feedback``, :class:`fesed.coupling.config.CouplingConfig`): a registered force is fed back unless the
coupling's ``feedback`` names the forces explicitly without it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from fesed.closures import forces as fk

#: shapes of the per-grain inputs by name ("n": the number of grains)
INPUT_SHAPES = {"d": ("n",), "U_s": ("n", 3), "U_f": ("n", 3), "eps_f": ("n",), "grad_p": ("n", 3),
                "grad_p_mean": (3,), "vorticity": ("n", 3), "DU_f_Dt": ("n", 3), "a_s": ("n", 3),
                "x": ("n", 3)}
#: the inputs that are not per-grain arrays
SCALAR_INPUTS = ("rho_f", "mu_f", "rho_s", "walls")


def checked_array(name: str, a, shape: tuple[int, ...]) -> np.ndarray:
    """a as a writeable C-contiguous float64 array of the given shape (a copy only where needed)."""
    if a is None:
        raise ValueError(f"fluid_forces: {name} is required by the active forces")
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"fluid_forces: {name} has shape {arr.shape}, expected {shape}")
    return arr if arr.flags.writeable else arr.copy()


class GrainInputs:
    """The per-grain inputs of the grain forces by name (module docstring), each checked on first access."""

    def __init__(self, n: int, raw: Mapping[str, object], checked: Mapping[str, np.ndarray] = ()):
        self.n = n
        self._raw = dict(raw)
        self._checked = dict(checked)

    def has(self, name: str) -> bool:
        return name in self._checked or self._raw.get(name) is not None

    def __getitem__(self, name: str):
        try:
            return self._checked[name]
        except KeyError:
            pass
        if name in SCALAR_INPUTS:
            return self._raw.get(name)
        spec = INPUT_SHAPES.get(name)
        if spec is None:
            raise KeyError(f"GrainInputs: no input {name!r}; known: {sorted(INPUT_SHAPES) + list(SCALAR_INPUTS)}")
        arr = checked_array(name, self._raw.get(name), (self.n,) + spec[1:] if spec[0] == "n" else spec)
        self._checked[name] = arr
        return arr


@dataclass(frozen=True)
class GrainForce:
    """A fluid force on the grains (module docstring): ``fn(grains, c, out)``, its constants and inputs.

    name: the registry key and the key of the force in ``fluid_forces``' result.
    fn: fills ``out`` (N, 3) [N] from ``grains`` (:class:`GrainInputs`) and ``c`` (float64 constants).
    params: names and default values of the constants, in order.
    needs: the inputs ``fn`` reads (keys of :data:`INPUT_SHAPES` or :data:`SCALAR_INPUTS`).
    reference: where the force comes from.
    """

    name: str
    fn: Callable
    params: tuple[tuple[str, float], ...] = ()
    needs: tuple[str, ...] = ()
    reference: str = ""
    _names: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"GrainForce.name = {self.name!r}: a non-empty string is required")
        if not callable(self.fn):
            raise ValueError(f"GrainForce {self.name!r}: fn = {self.fn!r} is not callable")
        params = tuple((str(k), float(v)) for k, v in self.params)
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "_names", tuple(k for k, _ in params))
        needs = tuple(self.needs)
        unknown = [k for k in needs if k not in INPUT_SHAPES and k not in SCALAR_INPUTS]
        if unknown:
            raise ValueError(f"GrainForce {self.name!r}: needs {unknown} are no inputs; allowed "
                             f"{sorted(INPUT_SHAPES) + list(SCALAR_INPUTS)}")
        object.__setattr__(self, "needs", needs)

    def constants(self, overrides: Mapping[str, float] | None = None) -> np.ndarray:
        """The array ``c`` passed to ``fn``: the defaults, ``overrides`` by name (ValueError if unknown)."""
        values = dict(self.params)
        for key, value in (overrides or {}).items():
            if key not in values:
                allowed = ", ".join(self._names) or "none"
                raise ValueError(f"grain force {self.name!r} has no constant {key!r}: allowed {allowed}")
            values[key] = float(value)
        return np.array([values[k] for k in self._names] or [0.0], dtype=np.float64)

    @property
    def param_names(self) -> tuple[str, ...]:
        return self._names


# ---- the built-in forces: thin wrappers of the Numba kernels (fesed.closures.forces) -------------------
def _lift(g: GrainInputs, c: np.ndarray, out: np.ndarray) -> None:
    fk.lift_kernel(float(c[0]), g["d"], g["U_s"], g["U_f"], g["vorticity"], g["rho_f"], g["mu_f"], out)


def _pressure(g: GrainInputs, c: np.ndarray, out: np.ndarray) -> None:
    if not g.has("grad_p") and not g.has("grad_p_mean"):
        raise ValueError("fluid_forces: the pressure force needs grad_p or grad_p_mean (or both)")
    gp = np.zeros((0, 3)) if not g.has("grad_p") else g["grad_p"]
    gm = np.zeros(3) if not g.has("grad_p_mean") else g["grad_p_mean"]
    fk.pressure_gradient_kernel(g["d"], gp, gm, out)


def _buoyancy(g: GrainInputs, c: np.ndarray, out: np.ndarray) -> None:
    fk.buoyancy_kernel(g["d"], g["rho_f"], c[:3].copy(), out)


def _added_mass(g: GrainInputs, c: np.ndarray, out: np.ndarray) -> None:
    missing = [k for k in ("DU_f_Dt", "a_s") if not g.has(k)]
    if missing:
        raise ValueError(f"fluid_forces: the added-mass force needs {', '.join(missing)}")
    c_a, rho_f, rho_s = float(c[0]), g["rho_f"], g["rho_s"]
    if rho_s is not None and g.n and c_a * rho_f / float(np.min(rho_s)) >= 1.0:
        raise ValueError(f"fluid_forces: explicit added mass is unstable for C_a rho_f / rho_s = "
                         f"{c_a * rho_f / float(np.min(rho_s)):.3g} >= 1")
    fk.added_mass_kernel(c_a, g["d"], g["DU_f_Dt"], g["a_s"], rho_f, out)


def _lubrication(g: GrainInputs, c: np.ndarray, out: np.ndarray) -> None:
    points, normals = wall_planes(() if g["walls"] is None else g["walls"])
    fk.lubrication_kernel(g["d"], g["x"], g["U_s"], g["mu_f"], points, normals, float(c[0]), float(c[1]),
                          out)


#: the built-in grain forces, keyed as FluidForceConfig switches them (their constants are config fields)
BUILTIN_GRAIN_FORCES: dict[str, GrainForce] = {
    "lift": GrainForce("lift", _lift, (("lift_coefficient", 1.6),), ("d", "U_s", "U_f", "vorticity"),
                       "Saffman (1965, 1968); paper eq. 9"),
    "pressure": GrainForce("pressure", _pressure, (), ("d", "grad_p", "grad_p_mean"),
                           "-V_p (grad p + grad p_mean)"),
    "buoyancy": GrainForce("buoyancy", _buoyancy, (("g_x", 0.0), ("g_y", -9.81), ("g_z", 0.0)), ("d",),
                           "Archimedes: -rho_f V_p g"),
    "added_mass": GrainForce("added_mass", _added_mass, (("added_mass_coefficient", 0.5),),
                             ("d", "DU_f_Dt", "a_s", "rho_s"), "C_a rho_f V_p (DU_f/Dt - a_s), explicit"),
    "lubrication": GrainForce("lubrication", _lubrication,
                              (("lubrication_gap_min", 1e-4), ("lubrication_gap_max", 0.1)),
                              ("d", "x", "U_s", "walls"), "Brenner (1961), normal to plane walls"),
}

#: every registered grain force by name: the built-ins and the user's (:func:`register_grain_force`)
GRAIN_FORCES: dict[str, GrainForce] = dict(BUILTIN_GRAIN_FORCES)
#: names no registered force may take: the drag (its own registry) and the drag coefficient output
RESERVED = ("drag", "drag_coefficient")


def grain_force(name: str | GrainForce) -> GrainForce:
    """The registered force called ``name`` (a GrainForce passes through); ValueError lists the names."""
    if isinstance(name, GrainForce):
        return name
    try:
        return GRAIN_FORCES[name]
    except (KeyError, TypeError):
        allowed = ", ".join(repr(k) for k in GRAIN_FORCES)
        raise ValueError(f"unknown grain force {name!r}: allowed {allowed}") from None


def register_grain_force(force: GrainForce, *, replace: bool = False) -> GrainForce:
    """Add ``force`` to :data:`GRAIN_FORCES` under ``force.name`` (ValueError if taken, unless ``replace``;
    the built-ins and the names in :data:`RESERVED` cannot be replaced)."""
    if not isinstance(force, GrainForce):
        raise ValueError(f"register_grain_force: expected a GrainForce, not {type(force).__name__}")
    if force.name in RESERVED or force.name in BUILTIN_GRAIN_FORCES:
        raise ValueError(f"grain force {force.name!r} is built in (reserved: "
                         f"{', '.join(RESERVED + tuple(BUILTIN_GRAIN_FORCES))})")
    if force.name in GRAIN_FORCES and not replace:
        raise ValueError(f"grain force {force.name!r} is already registered (pass replace=True to override)")
    GRAIN_FORCES[force.name] = force
    return force


def unregister_grain_force(name: str) -> None:
    """Remove a user's force from :data:`GRAIN_FORCES` (the built-ins stay)."""
    if name in BUILTIN_GRAIN_FORCES:
        raise ValueError(f"grain force {name!r} is built in")
    GRAIN_FORCES.pop(name, None)


def wall_planes(walls: Iterable) -> tuple[np.ndarray, np.ndarray]:
    """(points, unit normals), each (W, 3), from objects with .point and .normal (fesed.dem.PlaneWall)."""
    pts = [getattr(w, "point", None) for w in walls]
    nrm = [getattr(w, "normal", None) for w in walls]
    if any(p is None for p in pts) or any(n is None for n in nrm):
        raise ValueError("fluid_forces: each wall needs .point and .normal (e.g. fesed.dem.PlaneWall)")
    points = np.array(pts, dtype=np.float64).reshape(-1, 3)
    normals = np.array(nrm, dtype=np.float64).reshape(-1, 3)
    length = np.linalg.norm(normals, axis=1)
    if np.any(length == 0):
        raise ValueError("fluid_forces: a wall normal is zero")
    return points, np.ascontiguousarray(normals / length[:, None])
