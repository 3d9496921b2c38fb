"""Grains that leave the domain: the policy of ``coupling.outside`` and ``dem.outside``.

Where "outside" is. A coupled run: a grain in no cell of the fluid mesh (the 1DV column: below its bottom
or above its top H; a channel: beyond a non-periodic face of its mesh), i.e. where it would feel no fluid
force. A DEM-only run: a grain beyond an open face of the box [lo, hi], a face of a non-periodic axis that
no wall closes (a wall closes the lo face of axis a if its normal is +e_a, the hi face if -e_a; a grain
that tunnels through a wall is the blow-up check's business). Only mobile grains count: frozen ones never
move (a frozen bed grain outside the fluid is the scene's choice).

The policies (:data:`POLICIES`):

- ``error`` (default): the run stops with the step, the time, the ids and positions of the grains outside
  (:class:`GrainsOutside`): status "grains-outside" (:data:`STOPPED`), exit status 3, a final checkpoint
  where checkpointing is on (``fesed run --restart DIR --set coupling.outside=...`` goes on from it);
- ``reflect``: each grain is mirrored back across the face it crossed, its normal velocity reversed; the
  grain count is conserved; counted (a grain may be reflected many times);
- ``freeze``: held where it is, velocity and spin zero, never integrated again (a frozen grain: it still
  pushes grains that touch it); counted;
- ``remove``: taken out of the DEM with its per-grain state; counted, ids and times reported.

A run that reflected, froze or removed any grain ends with the status "grains-reflected", "grains-frozen"
or "grains-removed" (:data:`STATUS`), never "ok", and the CLI prints what happened.

When. Coupled runs: at the start of every coupling step, from that step's location of the grains (no extra
cost), and once at the end of the run; DEM runs: at step multiples of nsteps // 100 (1 % of the run, counted
from step 0, so checkpoints move nothing) and at the end. A reflected grain is mirrored from where it is
then, as if the face were a frictionless elastic wall.

MPI (mpirun): ``error`` only, the count allreduced and the grains gathered (every rank raises the same
report); the others change the rows of a slab-decomposed DEM between its migrations and are refused
before any work (:func:`mpi_problem`).
"""
from __future__ import annotations

import numpy as np

POLICIES = ("error", "reflect", "freeze", "remove")
STOPPED = "grains-outside"
STATUS = {"reflect": "grains-reflected", "freeze": "grains-frozen", "remove": "grains-removed"}
_PAST = {"reflect": "reflected", "freeze": "frozen", "remove": "removed"}
MAX_LISTED = 1000   # grain ids (and error positions) listed in a summary
MAX_EVENTS = 100    # handling events listed in a summary (all are counted)
MAX_IN_MESSAGE = 5  # grains named in the error line


class GrainsOutside(RuntimeError):
    """Grains left the domain under the ``error`` policy; ``report``: the summary's ``outside`` block."""

    def __init__(self, report: dict):
        super().__init__(report["message"])
        self.report = report


def mpi_problem(policy: str, key: str, ranks: int) -> str | None:
    """The one-line refusal of a policy other than ``error`` on several MPI ranks, or None."""
    if ranks > 1 and policy != "error":
        return (f'{key} = "{policy}" is not supported under mpirun ({ranks} ranks; allowed there: "error"): '
                f"it changes the rows of the slab-decomposed DEM; run it without mpirun")
    return None


def open_box(domain, walls) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) [m] (3,) of the open faces of the box ``domain`` (lo, hi, periodic: a scene's [domain]),
    -inf / +inf where the axis is periodic or a wall closes the face (module docstring)."""
    lo, hi = np.array(domain.lo, dtype=float), np.array(domain.hi, dtype=float)
    normals = [np.asarray(w.normal, dtype=float) / np.linalg.norm(w.normal) for w in walls]
    for a in range(3):
        if domain.periodic[a] or any(nv[a] > 1.0 - 1e-9 for nv in normals):
            lo[a] = -np.inf
        if domain.periodic[a] or any(nv[a] < -1.0 + 1e-9 for nv in normals):
            hi[a] = np.inf
    return lo, hi


def beyond(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) True where a position x [m] (N, 3) lies beyond [lo, hi] on some axis."""
    x = np.asarray(x)
    return np.any((x < lo) | (x > hi), axis=1)


class OutsidePolicy:
    """What happens to grains outside the domain (module docstring), and its record.

    policy: one of :data:`POLICIES`; where: the domain in words ("the fluid", "the box"); key: the scene
    key, for messages; comm: the DEM's communicator (a distributed DEM) or None. ``count``: grains handled
    (reflections, freezes, removals); ``kept``: after a ``remove``, the mask of the rows kept (per-grain
    arrays held outside the DEM are cut with it), else None.
    """

    def __init__(self, policy: str = "error", where: str = "the fluid", key: str = "coupling.outside",
                 comm=None):
        if policy not in POLICIES:
            raise ValueError(f'{key} = "{policy}" is not an allowed value (allowed: '
                             f'{", ".join(repr(p) for p in POLICIES)})')
        if policy != "error" and comm is not None and comm.Get_size() > 1:
            raise NotImplementedError(mpi_problem(policy, key, comm.Get_size()))
        self.policy, self.where, self.key, self.comm = policy, where, key, comm
        self.count, self.n_events, self.events, self.kept = 0, 0, [], None
        self._ids: set[int] = set()

    def handle(self, dem, outside, step: int, t: float, lo=None, hi=None, step_name: str = "step") -> bool:
        """Apply the policy to the mobile grains of ``dem`` with ``outside`` (N,) true, at ``step`` and time
        ``t`` [s]; ``lo``, ``hi`` [m] (3,): the faces a reflection mirrors across. Returns whether the DEM
        changed; raises :class:`GrainsOutside` (on every rank) under ``error``. Collective."""
        self.kept = None
        rows = np.flatnonzero(np.asarray(outside, dtype=bool) & ~np.asarray(dem.frozen, dtype=bool))
        n = len(rows) if self.comm is None else int(self.comm.allreduce(len(rows)))
        if n == 0:
            return False
        ids, x = np.asarray(dem.ids)[rows], np.asarray(dem.x)[rows]
        if self.policy == "error":
            if self.comm is not None:
                ids = np.concatenate(self.comm.allgather(ids))
                x = np.concatenate(self.comm.allgather(x)).reshape(-1, 3)
            raise GrainsOutside(self._error_report(step, t, ids, x, step_name))
        if self.policy == "reflect":
            dem.reflect_particles(rows, lo, hi)
        elif self.policy == "freeze":
            dem.freeze_particles(rows)
        else:
            self.kept = dem.remove_particles(rows)
        self.count += n
        self.n_events += 1
        self._ids.update(int(i) for i in ids)
        if len(self.events) < MAX_EVENTS:
            self.events.append({"step": int(step), "time": float(t), "n": n,
                                "ids": sorted(int(i) for i in ids)[:MAX_LISTED]})
        return True

    def _error_report(self, step, t, ids, x, step_name) -> dict:
        order = np.argsort(ids)
        ids, x = ids[order], x[order]
        named = "; ".join(f"id {int(i)} at ({', '.join(f'{c:.6g}' for c in p)}) m"
                          for i, p in zip(ids[:MAX_IN_MESSAGE], x[:MAX_IN_MESSAGE]))
        more = f"; and {len(ids) - MAX_IN_MESSAGE} more" if len(ids) > MAX_IN_MESSAGE else ""
        return {"policy": self.policy, "domain": self.where, "step": int(step), "time": float(t),
                "count": int(len(ids)), "ids": ids[:MAX_LISTED].tolist(), "positions": x[:MAX_LISTED].tolist(),
                "message": (f"{len(ids)} grain(s) left {self.where} at {step_name} {step} (t = {t:.6g} s): "
                            f"{named}{more}; {self.key} = \"error\" stops the run (set it to reflect, "
                            f"freeze or remove to go on)")}

    def status(self, status: str) -> str:
        """A finished run's status: ``status`` unless it is "ok" and grains were handled."""
        return STATUS[self.policy] if status == "ok" and self.count else status

    def summary(self) -> dict:
        """The summary's ``outside`` block: policy, domain, count, distinct grains and their ids (the first
        :data:`MAX_LISTED`), first and last time, the first :data:`MAX_EVENTS` events and a message."""
        ids = sorted(self._ids)
        out = {"policy": self.policy, "domain": self.where, "count": self.count, "grains": len(ids),
               "ids": ids[:MAX_LISTED], "n_events": self.n_events, "events": list(self.events)}
        if self.events:
            out["first_time"] = self.events[0]["time"]
            out["message"] = self.message()
        return out

    def message(self) -> str:
        """One line on what was done, "" when nothing."""
        if not self.count:
            return ""
        ids = sorted(self._ids)
        listed = ", ".join(str(i) for i in ids[:10]) + (", ..." if len(ids) > 10 else "")
        times = f", the first at t = {self.events[0]['time']:.6g} s"
        return (f"{self.count} grain(s) left {self.where} and were {_PAST[self.policy]} ({self.key} = "
                f"\"{self.policy}\"; {len(ids)} distinct, ids {listed}{times})")

    def get_state(self) -> dict:
        return {"count": self.count, "n_events": self.n_events, "events": list(self.events),
                "ids": np.array(sorted(self._ids), dtype=np.int64)}

    def set_state(self, state: dict | None) -> None:
        if state is None:  # a checkpoint older than the policy: nothing had been handled
            return
        self.count, self.n_events = int(state["count"]), int(state["n_events"])
        self.events = [{"step": int(e["step"]), "time": float(e["time"]), "n": int(e["n"]),
                        "ids": [int(i) for i in e["ids"]]} for e in state["events"]]
        self._ids = {int(i) for i in state["ids"]}
