"""Contact-law parameters and the analytic contact properties of the linear spring-dashpot.

The normal law is Hookean with a viscous dashpot, F_n = k_n delta n - gamma_n v_n (eq. 1 of the paper,
LAMMPS gran/hooke/history). The dashpot is chosen so that a binary collision of effective mass m_eff
rebounds with the restitution coefficient e:

    zeta    = -ln e / sqrt(pi^2 + ln^2 e)          (damping ratio)
    gamma_n = 2 zeta sqrt(k_n m_eff)               [kg/s]
    t_c     = pi / (omega_0 sqrt(1 - zeta^2)),     omega_0 = sqrt(k_n / m_eff)

(t_c: time from touch until the overlap returns to zero.)

law = "hertz-mindlin" selects the Hertz-Mindlin contact of LAMMPS gran/hertz/history instead (hertz.py),
from Young's modulus, Poisson ratio, and the restitution at a reference impact speed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


#: the contact laws and the integer id the kernels branch on (no Python objects in the inner loop)
LAWS = {"linear": 0, "hertz-mindlin": 1}
LINEAR, HERTZ = 0, 1


@dataclass(frozen=True)
class ContactParams:
    """Linear spring-dashpot (or Hertz-Mindlin) contact with tangential history and Coulomb friction.

    kn: normal stiffness [N/m] (linear law; None with hertz-mindlin); kt: tangential stiffness [N/m]
    (None -> 2/7 kn, LAMMPS's NULL default);
    restitution: normal restitution coefficient e, 0 < e <= 1 [-]; friction: Coulomb coefficient mu >= 0 [-];
    tangential_damping_ratio: gamma_t / gamma_n [-] (0.5 as LAMMPS's NULL default);
    wall_friction: mu for particle-wall contacts (None -> friction) [-].
    law: "linear" or "hertz-mindlin" (LAMMPS gran/hertz/history, k_n = 4/3 E*, k_t = 8 G*: hertz.py);
    for hertz-mindlin youngs_modulus E [Pa] > 0, poisson_ratio nu in [0, 0.5), impact_speed [m/s] > 0: the
    head-on impact speed at which a pair rebounds with `restitution` (its dashpot is viscoelastic) and at
    which the time-step guard takes the contact time; kt must be None there (k_t follows from E, nu).
    """

    kn: float | None
    restitution: float
    friction: float
    kt: float | None = None
    tangential_damping_ratio: float = 0.5
    wall_friction: float | None = None
    law: str = "linear"
    youngs_modulus: float | None = None
    poisson_ratio: float = 0.3
    impact_speed: float | None = None

    def __post_init__(self):
        if self.law not in LAWS:
            raise ValueError(f"law = {self.law!r}: allowed {', '.join(map(repr, LAWS))}")
        if self.law == "hertz-mindlin":
            if self.youngs_modulus is None or not self.youngs_modulus > 0:
                raise ValueError(f"youngs_modulus = {self.youngs_modulus!r} Pa: must be > 0 (hertz-mindlin)")
            if not 0 <= self.poisson_ratio < 0.5:
                raise ValueError(f"poisson_ratio = {self.poisson_ratio!r}: allowed range [0, 0.5)")
            if self.impact_speed is None or not self.impact_speed > 0:
                raise ValueError(f"impact_speed = {self.impact_speed!r} m/s: must be > 0 (hertz-mindlin)")
            if self.kt is not None:
                raise ValueError(f"kt = {self.kt!r} N/m: the linear law's; hertz-mindlin's is 8 G* (E, nu)")
        elif self.kn is None or not self.kn > 0:
            raise ValueError(f"kn = {self.kn!r} N/m: must be > 0")
        if not 0 < self.restitution <= 1:
            raise ValueError(f"restitution = {self.restitution!r}: allowed range (0, 1]")
        if not self.friction >= 0:
            raise ValueError(f"friction = {self.friction!r}: must be >= 0")
        if self.kt is not None and not self.kt >= 0:
            raise ValueError(f"kt = {self.kt!r} N/m: must be >= 0")
        if not self.tangential_damping_ratio >= 0:
            raise ValueError(f"tangential_damping_ratio = {self.tangential_damping_ratio!r}: must be >= 0")
        if self.wall_friction is not None and not self.wall_friction >= 0:
            raise ValueError(f"wall_friction = {self.wall_friction!r}: must be >= 0")

    @property
    def kt_value(self) -> float:
        """Tangential stiffness [N/m]."""
        return 2.0 / 7.0 * self.kn if self.kt is None else float(self.kt)

    @property
    def zeta(self) -> float:
        """Damping ratio of the normal dashpot [-]."""
        return damping_ratio(self.restitution)

    @property
    def mu_wall(self) -> float:
        return self.friction if self.wall_friction is None else float(self.wall_friction)

    @property
    def law_id(self) -> int:
        """The integer the force kernels branch on (LINEAR, HERTZ)."""
        return LAWS[self.law]

    def kernel_constants(self) -> tuple[float, float, float]:
        """(kn, kt, zeta) as the force kernels take them: the linear law's kn [N/m], kt [N/m] and damping
        ratio [-]; for hertz-mindlin 4/3 E* [Pa], 8 G* [Pa] and the damping prefactor c_h of hertz.py."""
        if self.law_id == LINEAR:
            return self.kn, self.kt_value, self.zeta
        from . import hertz

        e_star = hertz.effective_modulus(self.youngs_modulus, self.poisson_ratio)
        g_star = hertz.effective_shear_modulus(self.youngs_modulus, self.poisson_ratio)
        return (4.0 / 3.0 * e_star, 8.0 * g_star,
                hertz.damping_prefactor(self.restitution, e_star, self.impact_speed))

    def pair_contact_time(self, m_eff: float, r_eff: float) -> float:
        """Contact time t_c [s] of a pair of effective mass m_eff [kg] and radius r_eff [m] (linear: t_c
        does not depend on r_eff; hertz-mindlin: a head-on impact at impact_speed)."""
        if self.law_id == LINEAR:
            return contact_time(self.kn, m_eff, self.restitution)
        from . import hertz

        e_star = hertz.effective_modulus(self.youngs_modulus, self.poisson_ratio)
        return hertz.contact_time(e_star, r_eff, m_eff, self.restitution, self.impact_speed)


def damping_ratio(e: float) -> float:
    """Damping ratio zeta [-] that gives restitution e for the linear spring-dashpot."""
    if e >= 1.0:
        return 0.0
    le = math.log(e)
    return -le / math.sqrt(math.pi**2 + le * le)


def normal_damping(kn: float, m_eff: float, e: float) -> float:
    """Normal dashpot coefficient gamma_n [kg/s] for stiffness kn [N/m], effective mass m_eff [kg]."""
    return 2.0 * damping_ratio(e) * math.sqrt(kn * m_eff)


def contact_time(kn: float, m_eff: float, e: float) -> float:
    """Duration t_c [s] of a binary collision (touch to zero overlap) of the linear spring-dashpot."""
    zeta = damping_ratio(e)
    return math.pi / (math.sqrt(kn / m_eff) * math.sqrt(1.0 - zeta * zeta))


def max_steps_fraction(predict_velocity: bool) -> float:
    """The DEM time-step guard: dt may not exceed t_c / this number.

    10 for LAMMPS's half-step dashpot velocity. 20 with the second-order velocity estimate (the default),
    whose stability region is smaller: a settling e = 0.01 bed gains energy from dt = t_c/15 and runs away
    at t_c/10 (benchmarks/stability_map.py), while it stays stable at t_c/20.
    """
    return 20.0 if predict_velocity else 10.0


@dataclass(frozen=True)
class PlaneWall:
    """Infinite plane wall through `point` [m] with unit `normal` pointing into the domain."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]

    def __post_init__(self):
        n = [float(c) for c in self.normal]
        norm = math.sqrt(sum(c * c for c in n))
        if norm == 0.0:
            raise ValueError("PlaneWall normal must be non-zero")
        object.__setattr__(self, "normal", tuple(c / norm for c in n))
        object.__setattr__(self, "point", tuple(float(c) for c in self.point))
