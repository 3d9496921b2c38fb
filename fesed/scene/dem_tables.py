"""The DEM tables of a scene: the box (``[domain]``, ``[[walls]]``), the contact law (``[contact]``), body
forces (``[body]``), integration settings (``[dem]``) and the initial particles (``[particles]``: a lattice,
an explicit list or a sheet-flow bed)."""

from __future__ import annotations

from fesed.runs.outside import POLICIES as OUTSIDE_POLICIES
from fesed.scene.run_tables import OUTSIDE_DOC, THREADS_DOC
from fesed.scene.schema import AUTO, IntOrAuto, param, scene_table

Vec3 = tuple[float, float, float]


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


