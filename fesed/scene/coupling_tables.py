"""The coupling table of a scene, ``[coupling]``: which fluid forces act on the grains (and their closure
coefficients), the averaging filter, the inflow and the coupling kernels' threads; it becomes
``fesed.coupling.loop.CouplingConfig`` with its ``fesed.closures.FluidForceConfig``
(:func:`fesed.scene.coupling_config.coupling_config`)."""

from __future__ import annotations

from fesed.runs.outside import POLICIES as OUTSIDE_POLICIES
from fesed.scene.run_tables import OUTSIDE_DOC, THREADS_DOC
from fesed.scene.schema import AUTO, IntOrAuto, param, scene_table

#: The closure coefficients' defaults: fesed.closures.FluidForceConfig's own (a test holds them equal), so
#: that a scene that leaves them out builds the forces it built before they were scene keys, bit for bit.
#: Written out rather than read from FluidForceConfig: importing fesed.closures compiles Numba kernels,
#: and loading a scene stays light.
FORCE_DEFAULTS = {"lift_coefficient": 1.6, "added_mass_coefficient": 0.5, "lubrication_gap_min": 1e-4,
                  "lubrication_gap_max": 0.1}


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
    drag_params: dict[str, float] = param(
        "overrides of the drag law's constants by name ([coupling.drag_params]; fesed.closures.DragLaw "
        "params), e.g. c1 = 0.8, d1 = 2.65 for syamlal-obrien (MFiX's tuning: d1 = 1.28 + ln(c1) / "
        "ln(0.85)), switch = 0.8, blend = 0 for gidaspow; di-felice and stokes have none. The built-in laws' constants are "
        "dimensionless; unknown names are refused. Empty: the law's own values",
        "1",
        default_factory=dict,
    )
    lift: bool = param("Saffman lift (eq. 9)", default=False)
    lift_coefficient: float = param("C_l of the Saffman lift (eq. 9)", "1",
                                    default=FORCE_DEFAULTS["lift_coefficient"], ge=0)
    pressure_gradient: bool = param("pressure-gradient force -V_p grad p", default=True)
    buoyancy: bool = param("buoyancy -rho_f V_p g", default=True)
    added_mass: bool = param("added mass C_a rho_f V_p (DU_f/Dt - a_s), explicit", default=False)
    added_mass_coefficient: float = param(
        "C_a of the added mass (0.5: a sphere in potential flow)", "1",
        default=FORCE_DEFAULTS["added_mass_coefficient"], ge=0)
    lubrication: bool = param(
        "particle-wall normal lubrication (Brenner 1961) against the scene's [[walls]]; section 2.3 of the "
        "paper leaves it out", default=False)
    lubrication_gap_min: float = param(
        "gap over d below which the lubrication force is held at its value there", "1",
        default=FORCE_DEFAULTS["lubrication_gap_min"], gt=0)
    lubrication_gap_max: float = param(
        "gap over d beyond which there is no lubrication force (above coupling.lubrication_gap_min)", "1",
        default=FORCE_DEFAULTS["lubrication_gap_max"], gt=0)
    grain_forces: tuple[str, ...] = param(
        "further fluid forces on the grains, by name: forces registered with "
        "fesed.closures.register_grain_force (e.g. in a file given to fesed run --plugin), computed after "
        "the built-ins (which have their own switches above) and fed back to the fluid",
        default=())
    grain_force_params: dict[str, dict[str, float]] = param(
        "overrides of the further grain forces' constants, by force name then constant name "
        "([coupling.grain_force_params.NAME]; units as the force declares them)",
        default_factory=dict)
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


