"""Progress bar on stderr for a run from t = 0 to t_end (simulated seconds).

On a terminal the bar redraws in place with a carriage return; in a log (not a tty) it prints one line at
every 10 % of simulated time. Nothing is shown during the first ``delay`` wall seconds, so short runs
stay quiet.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO


def format_duration(seconds: float) -> str:
    """Wall time as 42.0s, 3m07s or 2h05m."""
    if not math.isfinite(seconds):
        return "?"
    if seconds < 60:
        return f"{seconds:.1f}s"
    minutes, sec = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes}m{sec:02d}s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m"


class Progress:
    """Reports simulated time, wall time and ETA of a run to ``t_end`` (s).

    Call :meth:`update` with the simulated time (s) as often as convenient (it throttles itself) and
    :meth:`close` at the end.
    """

    def __init__(
        self,
        t_end: float,
        *,
        label: str = "",
        stream: TextIO | None = None,
        enabled: bool = True,
        delay: float = 1.0,
        min_interval: float = 0.2,
        width: int = 24,
    ):
        self.t_end = t_end
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.delay = delay
        self.min_interval = min_interval
        self.width = width
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._start = time.perf_counter()
        self._last_draw = -float("inf")
        self._next_decile = 1  # in a log, the next 10 % mark to print
        self._drawn = False
        self._shown = ""  # the bar now on the terminal line (tty), "" when cleared

    def _line(self, t: float, wall: float) -> str:
        frac = min(max(t / self.t_end, 0.0), 1.0)
        eta = wall * (1.0 - frac) / frac if frac > 0 else float("nan")
        filled = round(frac * self.width)
        bar = f"[{'#' * filled}{'.' * (self.width - filled)}] " if self.tty else ""
        return (
            f"{self.label + ' ' if self.label else ''}{bar}{100 * frac:5.1f}%"
            f"  t = {t:.4g} / {self.t_end:.4g} s  wall {format_duration(wall)}  ETA {format_duration(eta)}"
        )

    def update(self, t: float) -> None:
        """Record that the simulation has reached time ``t`` (s)."""
        if not self.enabled:
            return
        now = time.perf_counter()
        wall = now - self._start
        if wall < self.delay:
            return
        if self.tty:
            if now - self._last_draw >= self.min_interval:
                self._shown = self._line(t, wall)
                self.stream.write("\r" + self._shown + "\033[K")
                self.stream.flush()
                self._last_draw, self._drawn = now, True
        elif t >= self._next_decile * self.t_end / 10.0 * (1 - 1e-12):
            self._next_decile = int(10.0 * t / self.t_end * (1 + 1e-12)) + 1
            self.stream.write(self._line(t, wall) + "\n")
            self.stream.flush()
            self._drawn = True

    def clear(self) -> None:
        """Take the bar off its terminal line, so that another line (a thermo row) can be printed there."""
        if self.enabled and self.tty and self._shown:
            self.stream.write("\r\033[K")
            self.stream.flush()

    def redraw(self) -> None:
        """Draw the bar again below what :meth:`clear` made room for."""
        if self.enabled and self.tty and self._shown:
            self.stream.write(self._shown)
            self.stream.flush()

    def close(self, t: float | None = None) -> None:
        """Draw the final state (if anything was shown) and end the line."""
        if not (self.enabled and self._drawn):
            return
        wall = time.perf_counter() - self._start
        if self.tty:
            self.stream.write("\r" + self._line(self.t_end if t is None else t, wall) + "\033[K\n")
        elif t is not None and t < self.t_end * (1 - 1e-12):
            self.stream.write(self._line(t, wall) + "  (stopped)\n")
        self.stream.flush()
