"""What every kind of run (DEM, fluid, coupled) does around its time loop."""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager


# Signals that ask a checkpointing run to stop at its next consistent point: Ctrl-C; SIGTERM, which
# batch schedulers send before a kill (SLURM's KillWait, 30 s by default) and which Open MPI's mpirun
# sends every rank on Ctrl-C (then SIGKILL 1 s later, odls_base_sigkill_timeout: too soon for a
# checkpoint); SIGUSR1, which mpirun forwards to every rank: `kill -USR1 <mpirun pid>` stops an MPI run
# with a final checkpoint.
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGUSR1") if hasattr(signal, name))


@contextmanager
def deferred_interrupt(run):
    """While inside: the first stop signal (Ctrl-C, SIGTERM, SIGUSR1; :data:`STOP_SIGNALS`) only sets
    ``run.stop_requested``, so the loop stops at the end of its current chunk with a consistent state to
    checkpoint; a second one interrupts at once. Outside the main thread (where no signal handler can be
    set) nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        if run.stop_requested:
            raise KeyboardInterrupt
        run.stop_requested = True
        name = signal.Signals(signum).name
        print(f"\nfesed: {name}: stopping at the end of this chunk and writing a checkpoint "
              f"(Ctrl-C again to stop at once, without one)", file=sys.stderr, flush=True)

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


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
        comm = getattr(run, "comm", None)
        if comm is not None and comm.Get_size() > 1:
            # one rank failed while the others wait in the step's collectives: a summary would need them
            # (gathers), so stop every rank now with this rank's traceback; the last checkpoint stays
            abort_all(comm, e)
        run.status, run.error = "error", f"{type(e).__name__}: {e}"
        run.finish()
        raise
    return run.finish()


def abort_all(comm, error: BaseException) -> None:
    """Print ``error``'s traceback from this rank (stderr, even where the rank's output is silenced) and end
    every rank of ``comm`` with exit status 1 (MPI_Abort)."""
    import traceback

    print(f"fesed: error on MPI rank {comm.Get_rank()} of {comm.Get_size()}; stopping all ranks",
          file=sys.__stderr__, flush=True)
    traceback.print_exception(error, file=sys.__stderr__)
    sys.__stderr__.flush()
    comm.Abort(1)
