"""Wall-clock phase timers of the run loops (DEM, fluid, coupled): ``timers_s`` in summary.json."""

from __future__ import annotations

import time
from contextlib import contextmanager


@contextmanager
def timed(timers: dict, phase: str):
    """Add the wall seconds [s] of the ``with`` block to ``timers[phase]`` (created at 0)."""
    t0 = time.perf_counter()
    try:
        yield
    finally:
        timers[phase] = timers.get(phase, 0.0) + time.perf_counter() - t0


__all__ = ["timed"]
