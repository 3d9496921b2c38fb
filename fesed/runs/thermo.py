"""Thermo output of a run with grains, in the manner of LAMMPS's ``thermo`` command: one row every N steps.

Columns (``thermo.csv`` in the run folder, the same on the terminal when the CLI asks for it):

===================  =====================================================================================
``step``             the run's step: DEM steps in a DEM-only run, coupling (fluid) steps in a coupled run
``t_s``              simulated time [s]
``kinetic_energy_J`` translational plus rotational kinetic energy of the mobile grains [J]
                     (``dem.kinetic_energy()``: sum of m v^2 / 2 + I w^2 / 2, I = 2/5 m r^2)
``max_overlap_d``    largest pair overlap / d_min of the touching pairs [-] (d_min: the smaller diameter of
                     the pair; pairs of two frozen grains left out; fesed.runs.stability, whose blow-up
                     limit is 0.1)
``contacts``         touching grain pairs (``dem.contacts()``; wall contacts not counted)
``q_m2_s``           sheet flow only: the latest sample of the transport rate q(t) of eq. 14 [m^2/s]
                     (fesed.sheetflow.recorder, ``transport.csv``'s ``q_fluid_m2_s``); NaN before the first
===================  =====================================================================================

Rows are written at step 0 (or the step a restart goes on from), at every multiple of N and at the last
step. The run loops end a chunk at every multiple of N (:meth:`Thermo.next_step`); their chunks join bit for
bit, so thermo changes no result. Under MPI every rank computes (collective sums and maxima) and rank 0
writes and prints. A restart keeps the rows of an existing ``thermo.csv`` before its step.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path
from typing import TextIO

import numpy as np

from fesed import parallel
from fesed.runs.stability import max_overlap_ratio

THERMO_FILE = "thermo.csv"
COLUMNS = ("step", "t_s", "kinetic_energy_J", "max_overlap_d", "contacts")
SHEETFLOW_COLUMNS = COLUMNS + ("q_m2_s",)
#: terminal headers, LAMMPS style
HEADERS = {"step": "Step", "t_s": "Time", "kinetic_energy_J": "KinEng", "max_overlap_d": "MaxOvlp/d",
           "contacts": "Contacts", "q_m2_s": "q"}
#: rows of the default interval: N = planned steps / AUTO_ROWS
AUTO_ROWS = 10
AUTO = "auto"


def default_every(nsteps: int) -> int:
    """The default thermo interval [steps] of a run of ``nsteps`` steps: a row every 10 % of the run."""
    return max(1, int(nsteps) // AUTO_ROWS)


def grain_values(dem) -> tuple[float, float, int]:
    """(kinetic energy [J], max overlap / d [-], touching pairs) of ``dem``, over all ranks (collective for
    a distributed engine, whose ranks list each pair across a boundary once). NaN / -1 for what an engine
    does not offer."""
    comm = parallel.comm_of(dem)
    ke = float(dem.kinetic_energy()) if hasattr(dem, "kinetic_energy") else math.nan  # (already reduced)
    ratio = max_overlap_ratio(dem)
    if hasattr(dem, "contacts"):
        pairs = int(len(dem.contacts().i)) if dem.n else 0
    else:
        pairs = -1
    if comm is not None:
        ratio = float(parallel.reduce(comm, ratio, "max"))
        pairs = int(parallel.reduce(comm, pairs))
    return ke, ratio, pairs


class Thermo:
    """The thermo rows of one run (module docstring).

    out_dir: the run folder; every: N [steps] (>= 1); sheetflow: add the q column; comm: the run's
    communicator (None: serial); echo: print the rows to ``stream`` (stdout) too; bar: the run's
    fesed.runs.progress.Progress, cleared before and redrawn after a printed row; start_step: the first
    step of this run (a restart's), rows of an earlier thermo.csv from there on are dropped.
    """

    def __init__(self, out_dir: Path, every: int, *, sheetflow: bool = False, comm=None, echo: bool = False,
                 bar=None, start_step: int = 0, stream: TextIO | None = None):
        if int(every) < 1:
            raise ValueError(f"thermo interval = {every!r} steps: must be >= 1")
        self.path = Path(out_dir) / THERMO_FILE
        self.every, self.comm, self.echo, self.bar = int(every), comm, echo, bar
        self.columns = SHEETFLOW_COLUMNS if sheetflow else COLUMNS
        self.stream = stream
        self.rows = 0
        self.last_step, self.last = None, None
        parallel.on_root(comm, self._start, int(start_step))

    def _start(self, start_step: int) -> None:
        kept = []
        if start_step > 0 and self.path.is_file():  # a restart: the rows before it
            with open(self.path, newline="") as fh:
                reader = csv.reader(fh)
                if next(reader, None) == list(self.columns):
                    kept = [r for r in reader if r and int(r[0]) < start_step]
        with open(self.path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(self.columns)
            w.writerows(kept)

    def next_step(self, step: int) -> int:
        """The first step after ``step`` at which a row is due."""
        return (int(step) // self.every + 1) * self.every

    def due(self, step: int, last: int) -> bool:
        """Whether a row is due at ``step`` (a multiple of N, or the run's ``last`` step)."""
        return step % self.every == 0 or step == last

    def record(self, step: int, t: float, dem, q: float | None = None) -> tuple:
        """Write (and print) the row of ``step`` at time ``t`` [s]; collective. Returns the row."""
        ke, ratio, pairs = grain_values(dem)
        row = (int(step), float(t), ke, ratio, pairs)
        if len(self.columns) > len(COLUMNS):
            row += (math.nan if q is None else float(q),)
        parallel.on_root(self.comm, self._write, row)
        self.rows += 1
        self.last_step, self.last = int(step), row
        return row

    def summary(self) -> dict:
        """summary.json's ``thermo``: the file, interval [steps], rows written by this run, the last row."""
        last = None if self.last is None else {c: (None if isinstance(v, float) and not math.isfinite(v)
                                                  else v) for c, v in zip(self.columns, self.last)}
        return {"file": THERMO_FILE, "every_steps": self.every, "rows": self.rows,
                "columns": list(self.columns), "last": last}

    def _write(self, row: tuple) -> None:
        with open(self.path, "a", newline="") as fh:
            csv.writer(fh).writerow([repr(v) if isinstance(v, float) else str(v) for v in row])
        if self.echo:
            stream = self.stream if self.stream is not None else sys.stdout
            lines = ([format_header(self.columns)] if self.rows == 0 else []) + [format_row(row)]
            if self.bar is not None:
                self.bar.clear()
            stream.write("\n".join(lines) + "\n")
            stream.flush()
            if self.bar is not None:
                self.bar.redraw()


def start_thermo(out_dir: Path, every: int | str | None, nsteps: int, **kwargs) -> Thermo | None:
    """The :class:`Thermo` of a run of ``nsteps`` planned steps: a row every ``every`` steps ("auto":
    :func:`default_every`, what ``fesed run`` does without ``--thermo``; None or 0: no thermo, None
    returned, the default of the Python run functions); ``kwargs`` as :class:`Thermo`."""
    if every is None or every == 0:
        return None
    return Thermo(out_dir, default_every(nsteps) if every == AUTO else int(every), **kwargs)


def format_header(columns) -> str:
    """The terminal header of the thermo rows."""
    return " ".join(f"{HEADERS[c]:>12}" for c in columns)


def format_row(row: tuple) -> str:
    """One thermo row for the terminal: step as an integer, the rest to 6 significant digits."""
    out = []
    for v in row:
        if isinstance(v, (int, np.integer)):
            out.append(f"{int(v):>12d}")
        else:
            out.append(f"{v:>12.6g}")
    return " ".join(out)


def read_thermo(run_dir) -> dict[str, np.ndarray]:
    """The columns of a run's thermo.csv as arrays (name -> (rows,))."""
    with open(Path(run_dir) / THERMO_FILE, newline="") as fh:
        reader = csv.reader(fh)
        names = next(reader)
        rows = [r for r in reader if r]
    return {n: np.array([float(r[k]) for r in rows]) for k, n in enumerate(names)}


__all__ = ["AUTO", "AUTO_ROWS", "COLUMNS", "SHEETFLOW_COLUMNS", "THERMO_FILE", "Thermo", "default_every",
           "format_header", "format_row", "grain_values", "read_thermo", "start_thermo"]
