"""What the coupling computes (:class:`CouplingConfig`): the grain forces, the averaging, the feedback to the
fluid, the implicit drag, turbulent dispersion, threads and the policy for grains outside the fluid."""
from __future__ import annotations

from dataclasses import dataclass, field

from fesed.closures import FluidForceConfig
from fesed.closures.dispersion import TurbulentDispersion
from fesed.coupling.averaging import AveragingParams
from fesed.runs.outside import POLICIES as OUTSIDE_POLICIES


@dataclass(frozen=True)
class CouplingConfig:
    """What the coupling computes; SI units.

    forces: the fluid forces on the grains (drag law, lift, pressure, buoyancy, ...).
    averaging: the diffusion averaging (None: bandwidth 6 d_max, SediFoam's choice).
    feedback: names of the forces returned to the fluid (None: every active force, registered grain forces
        included, but those the fluid's pressure model already holds: pressure gradient and buoyancy in
        model A, buoyancy in model B; fesed.coupling.loop); must be active in ``forces``.
    threads: Numba threads of the locate / evaluate kernels, set at every step (None: leave Numba's
        setting); 1 is fastest below a few thousand grains, where waking a thread pool costs more than
        the work (milliseconds on a loaded machine).
    """

    forces: FluidForceConfig = field(default_factory=FluidForceConfig)
    averaging: AveragingParams | None = None
    feedback: tuple[str, ...] | None = None
    threads: int | None = None
    implicit_drag: bool = False
    #: stochastic turbulent dispersion of the grains by a RANS fluid (fesed.closures.dispersion); None: off
    dispersion: TurbulentDispersion | None = None
    #: what happens to a mobile grain found outside the fluid mesh (fesed.runs.outside): "error" (the step
    #: raises fesed.runs.outside.GrainsOutside), "reflect", "freeze" or "remove"
    outside: str = "error"

    def __post_init__(self):
        if not isinstance(self.forces, FluidForceConfig):
            raise ValueError(f"CouplingConfig.forces = {self.forces!r}: expected a FluidForceConfig")
        if self.averaging is not None and not isinstance(self.averaging, AveragingParams):
            raise ValueError(f"CouplingConfig.averaging = {self.averaging!r}: expected AveragingParams or None")
        if self.threads is not None and (not isinstance(self.threads, int) or self.threads < 1):
            raise ValueError(f"CouplingConfig.threads = {self.threads!r}: an integer >= 1 or None")
        if self.feedback is not None:
            object.__setattr__(self, "feedback", tuple(self.feedback))
        if self.outside not in OUTSIDE_POLICIES:
            raise ValueError(f"CouplingConfig.outside = {self.outside!r}: one of {OUTSIDE_POLICIES}")
        if self.implicit_drag and self.forces.drag is None:
            raise ValueError("CouplingConfig.implicit_drag needs a drag law in forces")
        if self.dispersion is not None:
            if not isinstance(self.dispersion, TurbulentDispersion):
                raise ValueError(f"CouplingConfig.dispersion = {self.dispersion!r}: expected a "
                                 f"TurbulentDispersion or None")
            if self.forces.drag is None:
                raise ValueError("CouplingConfig.dispersion needs a drag law in forces (u' acts through the "
                                 "drag)")

    def feedback_for(self, pressure_model: str) -> tuple[str, ...]:
        """The forces returned to a fluid with pressure model "A" (eps_f grad p) or "B" (grad p)."""
        on = self.forces.enabled
        if self.feedback is not None:
            missing = [f for f in self.feedback if f not in on]
            if missing:
                raise ValueError(f"CouplingConfig.feedback = {self.feedback!r}: {missing} not active in "
                                 f"forces (active: {on})")
            return tuple(self.feedback)
        held = {"A": ("pressure", "buoyancy"), "B": ("buoyancy",)}[pressure_model]
        return tuple(f for f in on if f not in held)
