"""What every kind of run (DEM, fluid, coupled) does around its time loop."""

from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
from contextlib import contextmanager
from pathlib import Path


# Signals that ask a checkpointing run to stop at its next consistent point: Ctrl-C; SIGTERM, which
# batch schedulers send before a kill (SLURM's KillWait, 30 s by default) and which Open MPI's mpirun
# sends every rank on Ctrl-C (then SIGKILL 1 s later, odls_base_sigkill_timeout: too soon for a
# checkpoint); SIGUSR1, which mpirun forwards to every rank: `kill -USR1 <mpirun pid>` stops an MPI run
# with a final checkpoint.
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGUSR1") if hasattr(signal, name))
# Without checkpoints SIGTERM and SIGUSR1 end a run as Ctrl-C does (Python's KeyboardInterrupt): status
# "interrupted" in summary.json, exit 130; by default they would kill it without a summary.
TERM_SIGNALS = tuple(s for s in STOP_SIGNALS if s != signal.SIGINT)


class RunIOError(RuntimeError):
    """An output of a run could not be written mid-run: one line naming the file, what was saved (the last
    checkpoint, summary.json) and how to go on."""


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
        if getattr(run, "ckpt", None) is None:  # (an MPI run without checkpoints: see execute)
            print(f"\nfesed: {name}: stopping at the end of this chunk (no checkpoints)", file=sys.stderr,
                  flush=True)
            return
        print(f"\nfesed: {name}: stopping at the end of this chunk and writing a checkpoint "
              f"(Ctrl-C again to stop at once, without one)", file=sys.stderr, flush=True)

    with _handlers(STOP_SIGNALS, handler):
        yield


@contextmanager
def interrupt_like_ctrl_c(signals=TERM_SIGNALS):
    """While inside: ``signals`` (SIGTERM, SIGUSR1) raise KeyboardInterrupt, as Ctrl-C does, so that a run
    without checkpoints ends with an "interrupted" summary. Outside the main thread nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        print(f"\nfesed: {signal.Signals(signum).name}: stopping (no checkpoints: the run ends here)",
              file=sys.stderr, flush=True)
        raise KeyboardInterrupt

    with _handlers(signals, handler):
        yield


@contextmanager
def _handlers(signals, handler):
    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def execute(run) -> dict:
    """Advance ``run`` to its end and write its summary whatever happens; returns the summary dict.

    ``run`` has ``advance()``, ``finish() -> dict`` and the attributes ``status`` and ``error``. Ctrl-C
    (and SIGTERM, SIGUSR1) ends the run with status "interrupted" and a summary. An OSError (an output that
    cannot be written) ends it with status "io-error": temporary files removed, the state checkpointed if
    the run checkpoints and the state is complete, the summary written if it can be, then RunIOError
    (:func:`end_after_io_error`). Any other exception is recorded as status "error", the summary is
    written, and the exception is re-raised. A run with ``defer_interrupt`` true (one that writes
    checkpoints) and a ``stop_requested`` attribute gets the first stop signal as a request
    (:func:`deferred_interrupt`); its loop raises KeyboardInterrupt at the next consistent point and
    ``finish`` writes the final checkpoint. Under mpirun a run without checkpoints is stopped the same way
    (at a chunk end all ranks agree on), so that no rank is left waiting in a collective of the summary.
    """
    comm = getattr(run, "comm", None)
    if comm is not None and comm.Get_size() > 1 and hasattr(run, "stop_requested"):
        run.defer_interrupt = True
    if getattr(run, "defer_interrupt", False):
        with deferred_interrupt(run):
            return _execute(run)
    with interrupt_like_ctrl_c():
        return _execute(run)


def _execute(run) -> dict:
    try:
        run.advance()
    except KeyboardInterrupt:
        run.status = "interrupted"
    except OSError as e:
        comm = getattr(run, "comm", None)
        if comm is not None and comm.Get_size() > 1 and not getattr(e, "on_every_rank", False):
            abort_all(comm, e)  # an I/O error of this rank alone: the others wait in a collective
        end_after_io_error(run, e)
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


def io_error_text(e: OSError) -> str:
    """"cannot write FILE: reason" of an OSError: the target of a rename, else the file it names, as the
    run's file (``x.tmp`` as ``x``; a file of ``ckpt-N.partial/`` as that file of the checkpoint ``ckpt-N``)."""
    name = e.filename2 or e.filename
    reason = e.strerror or str(e)
    if not name:
        return f"I/O error: {reason}"
    name = os.fsdecode(name)
    parts = Path(name).parts
    partial = [i for i, part in enumerate(parts) if part.endswith(".partial")]
    if partial:
        i = partial[0]
        name = str(Path(*parts[:i], parts[i][:-len(".partial")], *parts[i + 1:]))
    elif name.endswith(".tmp"):
        name = name[:-len(".tmp")]
    return f"cannot write {name}: {reason}"


def remove_temporaries(out_dir: Path) -> list[str]:
    """Remove what a failed write leaves in ``out_dir``: snapshot, series, summary and table files being
    written (``*.vtu.tmp``, ``*.pvd.tmp``, ``*.json.tmp``, ``*.csv.tmp``, ``*.tmp.npz``) and checkpoint
    folders being written (``checkpoints/ckpt-*.partial``); returns their names."""
    from fesed.runs.checkpoint import CHECKPOINT_DIR

    out_dir, gone = Path(out_dir), []
    for pattern in ("*.vtu.tmp", "*.pvd.tmp", "*.json.tmp", "*.csv.tmp", "*.tmp.npz"):
        for p in out_dir.rglob(pattern):
            try:
                p.unlink()
                gone.append(str(p))
            except OSError:
                pass
    for p in (out_dir / CHECKPOINT_DIR).glob("ckpt-*.partial"):
        shutil.rmtree(p, ignore_errors=True)
        if not p.exists():
            gone.append(str(p))
    return gone


def _inside(name, folder: Path) -> bool:
    try:
        Path(os.path.abspath(name)).relative_to(os.path.abspath(folder))
    except ValueError:
        return False
    return True


def end_after_io_error(run, e: OSError) -> None:
    """End ``run`` after the OSError ``e`` of one of its writes: status "io-error" with the failed file in
    ``error``; temporary files removed; a final checkpoint when the run checkpoints, its state is complete
    (``_consistent``: between chunks, or at an output that a restart redoes) and the failure was not in
    the checkpoints folder; summary.json written if it can be; then RunIOError with one line saying all
    that. Under MPI every rank calls it at the same point (the error came through fesed.parallel.on_root)."""
    from fesed import parallel
    from fesed.runs.checkpoint import CHECKPOINT_DIR, restart_command

    what = io_error_text(e)
    comm = getattr(run, "comm", None)
    comm = comm if comm is not None and comm.Get_size() > 1 else None
    run.status, run.error = "io-error", what
    parallel.on_root(comm, remove_temporaries, run.out_dir)
    notes = []
    ckpt = getattr(run, "ckpt", None)
    if ckpt is not None:
        failed_here = _inside(e.filename2 or e.filename or "", run.out_dir / CHECKPOINT_DIR)
        if getattr(run, "_consistent", False) and ckpt.last_step != run.step and not failed_here:
            try:
                run._checkpoint()
            except OSError as e2:
                parallel.on_root(comm, remove_temporaries, run.out_dir)
                notes.append(f"no final checkpoint ({io_error_text(e2)})")
        if ckpt.last is not None:
            notes.append(f"last checkpoint {ckpt.last} (t = {ckpt.last_time:.6g} s); once the folder can be "
                         f"written, continue with: {restart_command(run.out_dir)}")
        else:
            notes.append("no checkpoint was written")
    else:
        notes.append("no checkpoint (add --checkpoint-every to keep one)")
    try:
        summary = run.finish()
    except OSError as e3:
        parallel.on_root(comm, remove_temporaries, run.out_dir)
        notes.append(f"summary.json not written ({io_error_text(e3)})")
    else:
        notes.insert(0, f"the run stopped at t = {summary['time_reached']:.6g} s")
        notes.append(f"status \"io-error\" in {run.out_dir / 'summary.json'}")
    raise RunIOError(f"{what}; " + "; ".join(notes)) from None


def abort_all(comm, error: BaseException) -> None:
    """Print ``error``'s traceback from this rank (stderr, even where the rank's output is silenced) and end
    every rank of ``comm`` with exit status 1 (MPI_Abort)."""
    import traceback

    print(f"fesed: error on MPI rank {comm.Get_rank()} of {comm.Get_size()}; stopping all ranks",
          file=sys.__stderr__, flush=True)
    traceback.print_exception(error, file=sys.__stderr__)
    sys.__stderr__.flush()
    comm.Abort(1)
