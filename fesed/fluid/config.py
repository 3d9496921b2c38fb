"""Parameters of the fluid solver: frozen dataclasses with SI units, validated once on construction.

Nothing here imports DOLFINx, so the scene layer can build and check a configuration cheaply. Every field
carries ``doc``, ``units`` ("1" = dimensionless) and ``range`` in its dataclass metadata (the same keys as
``fesed.scene.tables.param``). An invalid value raises ``ValueError`` naming the field, the value and the allowed
range.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from fesed.fluid.sgs_models import check_coefficients, model_names
from fesed.fluid.wave import free_stream, free_stream_harmonics

CELL_TYPES_2D = ("triangle", "quadrilateral")
CELL_TYPES_3D = ("tetrahedron", "hexahedron")
SCHEMES = ("ipcs", "coupled", "fractional-step")
K_DISSIPATIONS = ("crank-nicolson", "implicit")
CONVECTION = ("newton", "implicit", "explicit", "none")
CONVECTION_FORMS = ("skew", "conservative")
FORCING_CONTROLS = ("none", "free-stream")
PRESSURE_MODELS = ("A", "B")
SGS_MODELS = ("none", "smagorinsky", "keqn")  # the built-ins; sgs_models.model_names(): all registered
SGS_WALL_DAMPINGS = ("none", "van-driest")
STARTS = ("stokes", "rest")
SUBSOLVES = ("momentum", "pressure", "correction", "pressure_update", "sgs", "coupled", "fs_velocity",
             "fs_pressure", "fs_sgs")


def _p(doc: str, units: str | None, rng: str | None, default: Any = dataclasses.MISSING, **kw):
    md = {"doc": doc, "units": units, "range": rng}
    if "default_factory" in kw:
        return field(default_factory=kw["default_factory"], metadata=md)
    return field(default=default, metadata=md)


def _fail(cls: str, name: str, value: Any, allowed: str, units: str | None = None) -> None:
    u = "" if not units else (" (dimensionless)" if units == "1" else f" (units: {units})")
    raise ValueError(f"{cls}.{name} = {value!r} is out of range: allowed {allowed}{u}")


def _check_positive(obj: Any, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        f = next(f for f in dataclasses.fields(obj) if f.name == name)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v <= 0:
            _fail(type(obj).__name__, name, v, "(0, inf)", f.metadata.get("units"))


def _check_choice(obj: Any, name: str, choices: tuple) -> None:
    v = getattr(obj, name)
    if v not in choices:
        _fail(type(obj).__name__, name, v, "one of " + ", ".join(map(repr, choices)))


@dataclass(frozen=True)
class OscillatoryForcing:
    """Free stream u_inf(t) = u1 sin(w t) - u2 cos(2 w t), w = 2 pi / period (eq. 12 of the paper).

    The channel is driven by the body force f_x(t) = d u_inf / dt = u1 w cos(w t) + 2 u2 w sin(2 w t)
    (eq. 13), a driving pressure gradient per unit mass.
    """

    u1: float = _p("first-harmonic amplitude", "m/s", "[0, inf)", 1.06)
    u2: float = _p("second-harmonic amplitude (asymmetry)", "m/s", "[0, inf)", 0.22)
    period: float = _p("wave period T", "s", "(0, inf)", 5.0)

    def __post_init__(self):
        _check_positive(self, "period")
        for name in ("u1", "u2"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                _fail("OscillatoryForcing", name, v, "[0, inf)", "m/s")

    @property
    def omega(self) -> float:
        """Angular frequency w [rad/s]."""
        return 2.0 * math.pi / self.period

    @property
    def amplitude(self) -> float:
        """max_t |u_inf(t)| [m/s], sampled over one period."""
        n = 2000
        return max(abs(self.u_inf(self.period * i / n)) for i in range(n))

    def u_inf(self, t: float) -> float:
        """Free-stream velocity [m/s] at time t [s]."""
        return free_stream(t, self.u1, self.u2, self.period)

    def f_x(self, t: float) -> float:
        """Body force per unit mass [m/s^2] at time t [s]: d u_inf / dt."""
        w = self.omega
        return self.u1 * w * math.cos(w * t) + 2 * self.u2 * w * math.sin(2 * w * t)

    def harmonics(self) -> list[tuple[int, complex]]:
        """u_inf(t) = Re sum_m A_m exp(i m w t): the pairs (m, A_m)."""
        return free_stream_harmonics(self.u1, self.u2)


@dataclass(frozen=True)
class SteadyForcing:
    """A constant body force f_x [m/s^2] (a steady driving pressure gradient per unit mass)."""

    f_x_value: float = _p("body force per unit mass along x", "m/s^2", "(-inf, inf)", 0.0)

    def __post_init__(self):
        if not isinstance(self.f_x_value, (int, float)) or not math.isfinite(self.f_x_value):
            _fail("SteadyForcing", "f_x_value", self.f_x_value, "a finite number", "m/s^2")

    def f_x(self, t: float) -> float:
        return float(self.f_x_value)


@dataclass(frozen=True)
class SchemeConfig:
    """Time stepping and pressure-velocity coupling.

    BDF2 in time (BDF1 on the first step unless the start provides u at t0 - dt), Taylor-Hood P_k-P_(k-1)
    (Q_k-Q_(k-1) on quadrilaterals/hexahedra) in space.
    """

    scheme: str = _p("'ipcs' (incremental pressure correction), 'coupled' (monolithic, direct) or "
                     "'fractional-step' (P1-P1, explicit AB2 convection, Crank-Nicolson viscosity, constant "
                     "matrices: the fast LES scheme, fesed.fluid.fractional_step; needs degree = 1)", None,
                     str(SCHEMES), "ipcs")
    rotational: bool = _p("rotational form of the IPCS pressure update (Timmermans / Guermond-Shen)", None,
                          None, True)
    convection: str = _p("'newton' (linearised about the BDF2 extrapolation, O(dt^4)), 'implicit' (the "
                         "extrapolation advects the unknown), 'explicit' or 'none'; keep the cell Courant "
                         "number below ~1 ('implicit': ~0.5)", None, str(CONVECTION), "newton")
    convection_form: str = _p("'skew' (energy-neutral, consistent with eq. 2a) or 'conservative' "
                              "(div(eps_f u u) as printed)", None, str(CONVECTION_FORMS), "skew")
    pressure_model: str = _p("'A': eps_f grad p (SediFoam's code); 'B': grad p as printed in eq. 2b", None,
                             str(PRESSURE_MODELS), "B")
    quadrature_degree: int | None = _p("quadrature degree of all forms (None: UFL's estimate, or 2 degree "
                                       "+ 2 with an SGS model)", "1",
                                       "[1, 30]", None)
    matrix_refresh_every: int = _p("fractional-step: when eps_f changes, reassemble the matrices that "
                                   "depend on it only every this many steps (1: every step; the lag is "
                                   "carried on the right-hand side, second order)", "1", "[1, inf)", 1)
    k_dissipation: str = _p("fractional-step kEqn: the dissipation Ce k^(3/2) / Delta on the lumped diagonal "
                            "as 'crank-nicolson' (half on k^n, half on k^(n+1): second order; oscillates and "
                            "can grow where dt Ce sqrt(k) / Delta > 2, e.g. under a van Driest Delta) or "
                            "'implicit' (all on k^(n+1), sqrt(k) extrapolated: first order, positive for "
                            "any dt, as OpenFOAM's kEqn)", None, str(K_DISSIPATIONS), "crank-nicolson")
    petsc_options: Mapping[str, Mapping[str, Any]] = _p(
        "PETSc options per sub-solve, e.g. {'pressure': {'pc_type': 'gamg'}}; keys: " + ", ".join(SUBSOLVES)
        + " (prefix fesed_<key>_)", None, None, default_factory=dict)

    def __post_init__(self):
        _check_choice(self, "scheme", SCHEMES)
        _check_choice(self, "convection", CONVECTION)
        _check_choice(self, "convection_form", CONVECTION_FORMS)
        _check_choice(self, "pressure_model", PRESSURE_MODELS)
        _check_choice(self, "k_dissipation", K_DISSIPATIONS)
        if not isinstance(self.rotational, bool):
            _fail("SchemeConfig", "rotational", self.rotational, "true or false")
        m = self.matrix_refresh_every
        if not isinstance(m, int) or isinstance(m, bool) or m < 1:
            _fail("SchemeConfig", "matrix_refresh_every", m, "[1, inf)", "1")
        q = self.quadrature_degree
        if q is not None and (not isinstance(q, int) or not 1 <= q <= 30):
            _fail("SchemeConfig", "quadrature_degree", q, "[1, 30] or None", "1")
        for key, opts in self.petsc_options.items():
            if key not in SUBSOLVES:
                _fail("SchemeConfig", "petsc_options", key, "keys " + ", ".join(SUBSOLVES))
            if not isinstance(opts, Mapping):
                _fail("SchemeConfig", f"petsc_options[{key!r}]", opts, "a mapping of PETSc options")


@dataclass(frozen=True)
class SGSConfig:
    """Sub-grid-scale model. Delta is delta_coeff times the cube root of the cell volume (square root of the
    area in 2D).

    'keqn': one-equation eddy viscosity (Yoshizawa & Horiuti 1985, OpenFOAM kEqn),
    nu_sgs = Ck sqrt(k) Delta; 'smagorinsky': nu_sgs = (Cs Delta)^2 |S|, |S| = sqrt(2 S:S); 'none'.
    """

    model: str = _p("'none', 'smagorinsky', 'keqn' or a model registered with "
                    "fesed.fluid.sgs_models.register_closure", None, str(SGS_MODELS), "none")
    Ck: float = _p("kEqn eddy-viscosity coefficient", "1", "(0, inf)", 0.094)
    Ce: float = _p("kEqn dissipation coefficient", "1", "(0, inf)", 1.048)
    Cs: float = _p("Smagorinsky coefficient", "1", "(0, inf)", 0.17)
    delta_coeff: float = _p("factor on Delta, the cube root of the cell volume (OpenFOAM's cubeRootVol "
                            "deltaCoeff); 0.5 on P2 elements makes Delta the node spacing", "1", "(0, inf)", 1.0)
    k_degree: int = _p("polynomial degree of k_sgs", "1", "[1, 2]", 1)
    k_init: float = _p("initial k_sgs (k = 0 is a fixed point of the model)", "m^2/s^2", "(0, inf)", 1e-6)
    wall_damping: str = _p("filter width near the bed: 'none' (cube root of the cell volume) or 'van-driest' "
                           "(OpenFOAM's vanDriest delta: min(Delta, kappa/C_delta y (1 - exp(-y+/A+))), y the "
                           "height above the bed, y+ with the bed-mean friction velocity of the last step)",
                           None, str(SGS_WALL_DAMPINGS), "none")
    A_plus: float = _p("van Driest damping constant A+", "1", "(0, inf)", 26.0)
    C_delta: float = _p("van Driest C_delta (OpenFOAM 0.158: kappa/C_delta y is the log-layer width)", "1",
                        "(0, inf)", 0.158)
    kappa: float = _p("von Karman constant of the van Driest filter width", "1", "(0, inf)", 0.41)
    coefficients: Mapping[str, float] = _p("a registered model's own coefficients, name -> value (units and "
                                           "ranges declared with the model; the built-ins use the fields "
                                           "above)", None, None, default_factory=dict)

    def __post_init__(self):
        _check_choice(self, "model", model_names())
        why = check_coefficients(self.model, self.coefficients)
        if why is not None:
            raise ValueError(f"SGSConfig.coefficients{why}")
        _check_choice(self, "wall_damping", SGS_WALL_DAMPINGS)
        _check_positive(self, "A_plus", "C_delta", "kappa")
        _check_positive(self, "Ck", "Ce", "Cs", "k_init")
        if self.k_degree not in (1, 2):
            _fail("SGSConfig", "k_degree", self.k_degree, "[1, 2]", "1")


@dataclass(frozen=True)
class FluidConfig:
    """Physical properties and discretisation of the fluid, independent of the geometry."""

    nu: float = _p("kinematic viscosity", "m^2/s", "(0, inf)", 1.0e-6)
    rho: float = _p("fluid density rho_f", "kg/m^3", "(0, inf)", 1.0e3)
    dt: float = _p("fluid time step", "s", "(0, inf)", 1.0e-3)
    degree: int = _p("velocity degree k of the Taylor-Hood pair P_k-P_(k-1) (scheme 'fractional-step': 1, "
                     "the P1-P1 pair)", "1", "[1, 4]", 2)
    eps_degree: int = _p("degree of the continuous fields eps_f, eps_s U_s and F_fp", "1", "[1, 4]", 1)
    gravity: tuple[float, ...] | None = _p("gravity vector g (None: absent, e.g. absorbed in p)", "m/s^2",
                                            None, None)
    scheme: SchemeConfig = _p("time stepping and coupling", None, None, default_factory=SchemeConfig)
    sgs: SGSConfig = _p("sub-grid-scale model", None, None, default_factory=SGSConfig)

    def __post_init__(self):
        _check_positive(self, "nu", "rho", "dt")
        if self.scheme.scheme == "fractional-step":
            if self.degree != 1:
                _fail("FluidConfig", "degree", self.degree, "1 with scheme = 'fractional-step' (P1-P1)", "1")
        elif not isinstance(self.degree, int) or not 2 <= self.degree <= 4:
            _fail("FluidConfig", "degree", self.degree, "[2, 4] (Taylor-Hood needs k >= 2)", "1")
        if not isinstance(self.eps_degree, int) or not 1 <= self.eps_degree <= 4:
            _fail("FluidConfig", "eps_degree", self.eps_degree, "[1, 4]", "1")
        if self.gravity is not None and not all(math.isfinite(g) for g in self.gravity):
            _fail("FluidConfig", "gravity", self.gravity, "finite components", "m/s^2")


@dataclass(frozen=True)
class ChannelConfig:
    """A periodic channel: x streamwise (periodic), y vertical (no-slip bed at y = 0, free-slip top at
    y = height), z lateral (periodic; absent in 2D). Defaults: Case 1 of Table 1 (medium sand).

    The layers are graded toward the bed: ``grading`` is the ratio of the top layer's height to the bed
    layer's (OpenFOAM's expansion ratio); consecutive layers grow by grading**(1 / (ny - 1)).
    """

    length: float = _p("streamwise length Lx", "m", "(0, inf)", 0.0374)
    height: float = _p("height Ly", "m", "(0, inf)", 0.075)
    depth: float | None = _p("lateral thickness Lz (None: a 2D channel in x-y)", "m", "(0, inf)", 0.0216)
    nx: int = _p("cells along x", "1", "[1, inf)", 80)
    ny: int = _p("cell layers along y", "1", "[1, inf)", 180)
    nz: int = _p("cells along z (3D only)", "1", "[1, inf)", 40)
    grading: float = _p("top / bed layer-height ratio (1: uniform)", "1", "[1e-3, 1e3]", 1.0)
    cell: str = _p("cell type: triangle, quadrilateral (2D); tetrahedron, hexahedron (3D)", None,
                   str(CELL_TYPES_2D + CELL_TYPES_3D), "hexahedron")
    fluid: FluidConfig = _p("fluid properties and numerics", None, None, default_factory=FluidConfig)
    forcing: OscillatoryForcing | SteadyForcing | Callable[[float], float] | None = _p(
        "driving body force f_x(t): OscillatoryForcing, SteadyForcing or a callable t -> f_x [m/s^2]",
        None, None, default_factory=OscillatoryForcing)
    start: str = _p("'stokes': laminar periodic Stokes-layer solution at t0 (needs OscillatoryForcing); "
                    "'rest': u = 0", None, str(STARTS), "stokes")
    t0: float = _p("initial time", "s", "(-inf, inf)", 0.0)
    forcing_control: str = _p("'none': eq. 13 alone (open loop; a mean current can grow); 'free-stream': "
                              "eq. 13 plus a uniform correction every step that keeps the plane-averaged "
                              "top velocity on eq. 12 (a U-tube; fesed.fluid.control; needs the wave)", None,
                              str(FORCING_CONTROLS), "none")
    mesh: str | None = _p("mesh file of the domain, read with meshio (e.g. meshes/triangle-duct.xdmf; its "
                          "bounding box must be 0..length x 0..height (x 0..depth); periodic in x, other "
                          "boundaries no-slip but a flat top; nx, ny, nz only describe it: the bed cell "
                          "reported is height / ny); None: the built box",
                          None, None, None)
    extra_terms: tuple[str, ...] = _p("names of registered momentum terms added to eq. 2b "
                                      "(fesed.fluid.momentum_terms.register_momentum_term, e.g. in a file "
                                      "given to fesed run --plugin)", None, None, ())

    def __post_init__(self):
        from fesed.fluid.momentum_terms import check_term_names

        check_term_names("ChannelConfig", self.extra_terms)
        names = ("length", "height") + (("depth",) if self.depth is not None else ())
        _check_positive(self, *names)
        for name in ("nx", "ny", "nz"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                _fail("ChannelConfig", name, v, "[1, inf)", "1")
        g = self.grading
        if not isinstance(g, (int, float)) or not math.isfinite(g) or not 1e-3 <= g <= 1e3:
            _fail("ChannelConfig", "grading", g, "[1e-3, 1e3]", "1")
        allowed = CELL_TYPES_2D if self.depth is None else CELL_TYPES_3D
        if self.cell not in allowed:
            _fail("ChannelConfig", "cell", self.cell,
                  f"one of {', '.join(allowed)} for a {'2D' if self.depth is None else '3D'} channel")
        _check_choice(self, "start", STARTS)
        _check_choice(self, "forcing_control", FORCING_CONTROLS)
        if self.forcing_control != "none" and not isinstance(self.forcing, OscillatoryForcing):
            _fail("ChannelConfig", "forcing_control", self.forcing_control,
                  "'none' unless forcing is an OscillatoryForcing (the wave)")
        if self.start == "stokes" and not isinstance(self.forcing, OscillatoryForcing):
            _fail("ChannelConfig", "start", self.start, "'rest' unless forcing is an OscillatoryForcing")
        if self.forcing is not None and not (
            isinstance(self.forcing, (OscillatoryForcing, SteadyForcing)) or callable(self.forcing)
        ):
            _fail("ChannelConfig", "forcing", self.forcing, "OscillatoryForcing, SteadyForcing, a callable")
        if self.mesh is not None:
            from fesed.fluid.mesh_file import mesh_file_problem

            if not isinstance(self.mesh, str) or not self.mesh.strip():
                raise ValueError(f"ChannelConfig.mesh = {self.mesh!r}: give the path of a mesh file")
            problem = mesh_file_problem(self.mesh, self.length, self.height, self.depth)
            if problem:
                raise ValueError(f"ChannelConfig.mesh = {self.mesh!r}: {problem}")

    @property
    def dim(self) -> int:
        return 2 if self.depth is None else 3

    def f_x(self, t: float) -> float:
        """Driving body force per unit mass [m/s^2] at time t [s] (0 without forcing)."""
        if self.forcing is None:
            return 0.0
        if isinstance(self.forcing, (OscillatoryForcing, SteadyForcing)):
            return self.forcing.f_x(t)
        return float(self.forcing(t))
