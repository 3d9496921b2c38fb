"""What every kind of run (DEM, fluid, coupled) does around its time loop."""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager


@contextmanager
def deferred_interrupt(run):
    """While inside: the first Ctrl-C (SIGINT) only sets ``run.stop_requested``, so the loop stops at the
    end of its current chunk with a consistent state to checkpoint; a second one interrupts at once.
    Outside the main thread (where no signal handler can be set) nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        if run.stop_requested:
            raise KeyboardInterrupt
        run.stop_requested = True
        print("\nfesed: interrupt: stopping at the end of this chunk and writing a checkpoint "
              "(Ctrl-C again to stop at once, without one)", file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def execute(run) -> dict:
    """Advance ``run`` to its end and write its summary whatever happens; returns the summary dict.

    ``run`` has ``advance()``, ``finish() -> dict`` and the attributes ``status`` and ``error``. Ctrl-C
    ends the run with status "interrupted" and a summary; any other exception is recorded as status
    "error", the summary is written, and the exception is re-raised. A run with ``defer_interrupt`` true
    (one that writes checkpoints) and a ``stop_requested`` attribute gets the first Ctrl-C as a request
    (:func:`deferred_interrupt`); its loop raises KeyboardInterrupt at the next consistent point and
    ``finish`` writes the final checkpoint.
    """
    if getattr(run, "defer_interrupt", False):
        with deferred_interrupt(run):
            return _execute(run)
    return _execute(run)


def _execute(run) -> dict:
    try:
        run.advance()
    except KeyboardInterrupt:
        run.status = "interrupted"
    except Exception as e:
        run.status, run.error = "error", f"{type(e).__name__}: {e}"
        run.finish()
        raise
    return run.finish()
