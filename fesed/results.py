"""A finished run as typed objects: what :func:`fesed.run` returns and :func:`fesed.read_run` opens.

::

    res = fesed.read_run("runs/sheetflow-mini")
    res.status, res.t_end, res.wall_time        # "ok", 2.5 (s), 170.3 (s)
    res.paths.summary                           # runs/sheetflow-mini/summary.json
    prof = res.profiles()                       # height profiles U_f,x(y, t), eps_s(y, t)
    q = res.transport()                         # sheet flow: q(t) of eq. 14 and the net rate
    phases = res.phase_profiles()               # sheet flow: the profiles at the wave phases
    grains = res.particles()                    # the last snapshot (meshio reads the .vtu)
    grains = res.particles(t=0.5)               # the snapshot nearest t = 0.5 s

Everything is read from the run folder's files (summary.json, particles.pvd and its .vtu, the sheet-flow
transport and profiles), so a result opened later is the one the run returned. SI units throughout.
"""
from __future__ import annotations

import csv
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np


class RunFolderError(ValueError):
    """A folder that is not (or not yet) a finished fesed run, or lacks the output asked for; the
    message names the path."""


@dataclass(frozen=True)
class RunPaths:
    """The files of a run folder; None where the run did not write one."""

    run_dir: Path
    summary: Path                # summary.json
    scene: Path                  # scene.toml, the resolved scene
    snapshots: Path | None       # particles.pvd (the .vtu series of the grains)
    fields: Path | None          # fluid.xdmf (the fluid fields at the outputs)
    transport: Path | None       # transport.csv (sheet flow: q(t))
    profiles: Path | None        # profiles.npz (sheet flow: the phase-averaged profiles)
    report: Path | None          # report.md (fesed report)

    @classmethod
    def of(cls, run_dir: Path, summary: Mapping) -> RunPaths:
        def found(name: str | None) -> Path | None:
            return run_dir / name if name and (run_dir / name).is_file() else None

        snaps = summary.get("snapshots") or {}
        fields = summary.get("fields")
        if isinstance(fields, dict):  # coupled runs: {"xdmf", "count"}
            fields = fields.get("xdmf")
        if fields is None:  # fluid-only runs name it under "outputs"
            fields = (summary.get("outputs") or {}).get("fields")
        return cls(run_dir=run_dir, summary=run_dir / "summary.json", scene=run_dir / "scene.toml",
                   snapshots=found(snaps.get("pvd")), fields=found(fields and Path(fields).name),
                   transport=found("transport.csv"), profiles=found("profiles.npz"),
                   report=found("report.md"))


@dataclass(frozen=True)
class Profiles:
    """Horizontally averaged height profiles recorded at the outputs of a fluid or coupled run.

    ``y`` (n_y,) heights [m]; ``t`` (n_t,) output times [s]; ``ux`` (n_t, n_y) the fluid's streamwise
    velocity [m/s]; ``eps_s`` (n_t, n_y) the solid volume fraction [-] (zeros in a fluid-only run)."""

    y: np.ndarray
    t: np.ndarray
    ux: np.ndarray
    eps_s: np.ndarray

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(ux, eps_s) of the output nearest ``t`` [s]."""
        k = int(np.argmin(np.abs(self.t - t)))
        return self.ux[k], self.eps_s[k]


@dataclass(frozen=True)
class PhaseProfiles:
    """Sheet flow: the profiles averaged at the wave phases (profiles.npz of fesed.sheetflow.writers).

    ``y`` (n_y,) height above the initial bed top [m]; ``phases`` (n_p,) t/T; ``ux`` U_f,x [m/s],
    ``eps_s`` [-], ``phi_fluid`` = eps_s U_f,x and ``phi_particle`` = eps_s U_s,x [m/s], each (n_p, n_y);
    ``periods_averaged`` (n_p,) how many periods each phase averages."""

    y: np.ndarray
    phases: np.ndarray
    ux: np.ndarray
    eps_s: np.ndarray
    phi_fluid: np.ndarray
    phi_particle: np.ndarray
    periods_averaged: np.ndarray


@dataclass(frozen=True)
class Transport:
    """Sheet flow: the transport rate of eq. 14 against time (transport.csv; the net rates from
    summary.json).

    ``t`` (n,) [s]; ``q`` (n,) the fluid-flux rate int_0^y_s eps_s U_f,x dy [m^2/s]; ``q_particle`` (n,)
    int_0^y_s eps_s U_s,x dy [m^2/s]; ``q_grains`` (n,) sum V_p u_p,x / A over the mobile grains below
    y_s [m^2/s]; ``y_s`` (n,) the sheet-flow height above the initial bed top [m]; ``u_top`` (n,) the
    fluid velocity at the column top [m/s]; ``net_rate``, ``net_rate_particle`` the means of q and
    q_particle over the whole periods after spin-up [m^2/s] (None until one such period has been
    simulated); ``period`` [s]."""

    t: np.ndarray
    q: np.ndarray
    q_particle: np.ndarray
    q_grains: np.ndarray
    y_s: np.ndarray
    u_top: np.ndarray
    net_rate: float | None
    net_rate_particle: float | None
    period: float


@dataclass(frozen=True)
class Particles:
    """One snapshot of the grains (a .vtu of particles.pvd, read with meshio).

    ``time`` [s]; ``x`` (n, 3) positions [m]; ``radius`` (n,) [m]; ``velocity`` (n, 3) [m/s]; ``data``:
    every point array of the snapshot by name (omega [rad/s], force [N], contacts, id, frozen, and the
    fluid force components of a coupled run [N]); ``file`` the .vtu read."""

    time: float
    x: np.ndarray
    radius: np.ndarray
    velocity: np.ndarray
    data: Mapping[str, np.ndarray]
    file: Path


@dataclass(frozen=True)
class RunResult:
    """A finished run: its summary (typed essentials and the whole summary.json) and its files."""

    status: str                  # "ok", "blow-up", "solver-failure", "interrupted", "grains-...", ...
    kind: str                    # "dem", "fluid" or "coupled"
    scene_name: str
    t_end: float                 # the simulated time reached [s]
    wall_time: float             # [s]
    summary: Mapping             # summary.json, read-only
    paths: RunPaths

    @property
    def ok(self) -> bool:
        """True when the run reached its end without a blow-up, failure or interruption."""
        return self.status == "ok" or self.status in ("grains-reflected", "grains-frozen", "grains-removed")

    def profiles(self) -> Profiles:
        """The height profiles of a fluid or coupled run (summary.json's ``profiles``)."""
        p = self.summary.get("profiles")
        if not p or p.get("y") is None:
            raise RunFolderError(f"{self.paths.summary}: this {self.kind} run recorded no height profiles "
                                 f"(only fluid and coupled runs do)")
        y, t = np.asarray(p["y"], float), np.asarray(p["t"], float)
        ux = np.asarray(p["ux"], float).reshape(t.size, y.size)
        eps = np.asarray(p["eps_s"], float).reshape(t.size, y.size) if "eps_s" in p else np.zeros_like(ux)
        return Profiles(y=y, t=t, ux=ux, eps_s=eps)

    def phase_profiles(self) -> PhaseProfiles:
        """Sheet flow: the phase-averaged profiles (profiles.npz)."""
        path = self.paths.profiles
        if path is None:
            raise RunFolderError(f"{self.paths.run_dir}: no profiles.npz (only sheet-flow runs write it)")
        with np.load(path) as f:
            return PhaseProfiles(y=f["y"], phases=f["phases"], ux=f["U_f_x"], eps_s=f["eps_s"],
                                 phi_fluid=f["phi_fluid"], phi_particle=f["phi_particle"],
                                 periods_averaged=f["periods_averaged"])

    def transport(self) -> Transport:
        """Sheet flow: q(t) and the net transport rate (transport.csv and summary.json's ``transport``)."""
        tr, path = self.summary.get("transport"), self.paths.transport
        if not tr or path is None:
            raise RunFolderError(f"{self.paths.run_dir}: no sheet-flow transport (only coupled runs with "
                                 f"[sheetflow] outputs write transport.csv)")
        try:
            with open(path, newline="") as fh:
                rows = list(csv.DictReader(fh))
            col = {k: np.array([float(r[k]) for r in rows]) for k in
                   ("t_s", "q_fluid_m2_s", "q_particle_m2_s", "q_grains_m2_s", "y_s_m", "u_top_m_s")}
        except (OSError, KeyError, ValueError, TypeError) as e:
            raise RunFolderError(f"{path}: not a readable transport table ({type(e).__name__}: {e})") \
                from None
        sheet = self.summary.get("sheetflow") or {}
        return Transport(t=col["t_s"], q=col["q_fluid_m2_s"], q_particle=col["q_particle_m2_s"],
                         q_grains=col["q_grains_m2_s"], y_s=col["y_s_m"], u_top=col["u_top_m_s"],
                         net_rate=tr.get("net_rate"), net_rate_particle=tr.get("net_rate_particle"),
                         period=float(sheet.get("period_s", math.nan)))

    def snapshot_times(self) -> list[tuple[float, Path]]:
        """(time [s], .vtu path) of every particle snapshot, in time order (from particles.pvd)."""
        pvd = self.paths.snapshots
        if pvd is None:
            raise RunFolderError(f"{self.paths.run_dir}: no particle snapshots (particles.pvd)")
        try:
            root = ET.parse(pvd).getroot()
        except (OSError, ET.ParseError) as e:
            raise RunFolderError(f"{pvd}: not a readable .pvd collection ({e})") from None
        return [(float(d.get("timestep")), pvd.parent / d.get("file")) for d in root.iter("DataSet")]

    def particles(self, t: float | None = None) -> Particles:
        """The grains of the last snapshot, or of the one nearest ``t`` [s]."""
        import meshio

        series = self.snapshot_times()
        if not series:
            raise RunFolderError(f"{self.paths.snapshots}: holds no snapshot")
        k = len(series) - 1 if t is None else int(np.argmin([abs(s - t) for s, _ in series]))
        time, path = series[k]
        try:
            mesh = meshio.read(path)
        except Exception as e:  # noqa: BLE001 - meshio raises several types; name the file
            raise RunFolderError(f"{path}: not a readable particle snapshot ({type(e).__name__}: {e})") \
                from None
        data = MappingProxyType(dict(mesh.point_data))
        return Particles(time=time, x=np.asarray(mesh.points), radius=data["radius"],
                         velocity=data["velocity"], data=data, file=path)


def read_run(run_dir: str | Path) -> RunResult:
    """Open the finished run in ``run_dir`` (its summary.json); RunFolderError naming the path if the
    folder or its summary is missing or unreadable."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunFolderError(f"run folder {run_dir}: no such folder")
    path = run_dir / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except FileNotFoundError:
        raise RunFolderError(f"{path}: no summary.json (not a fesed run folder, or the run has not "
                             f"ended)") from None
    except (OSError, ValueError) as e:
        raise RunFolderError(f"{path}: not readable ({e})") from None
    return result_of(run_dir, summary)


def result_of(run_dir: Path, summary: dict) -> RunResult:
    """The RunResult of a run folder and its summary dict (paths made absolute)."""
    try:
        return RunResult(status=summary["status"], kind=summary["kind"], scene_name=summary["scene_name"],
                         t_end=float(summary["time_reached"]), wall_time=float(summary["wall_time_s"]),
                         summary=MappingProxyType(summary),
                         paths=RunPaths.of(Path(run_dir).absolute(), summary))  # valid after a chdir
    except KeyError as e:
        raise RunFolderError(f"{Path(run_dir) / 'summary.json'}: no {e.args[0]!r} entry (not a summary "
                             f"of fesed's)") from None
