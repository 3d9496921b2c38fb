"""The references a fluid-only run is compared with: the analytic laminar Stokes layer (eqs. 12-13) for a
wave-driven laminar scene, and a pressure-driven channel's friction velocity, Re_tau and U+ against the MKM
DNS at Re_tau = 180 (Moser, Kim & Mansour 1999, in the shared data folder)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from fesed.scene.fluid_derived import FluidDerived
from fesed.scene.tables import Scene

MKM_FILE = Path("mkm_channel_retau180") / "DNS_channel_Retau_180.d"


def shared_data_dir() -> Path | None:
    """The shared data folder: $FESED_SHARED_DATA, else <repo>/../shared/data; None where absent."""
    env = os.environ.get("FESED_SHARED_DATA")
    path = Path(env) if env else Path(__file__).resolve().parents[3] / "shared" / "data"
    return path if path.is_dir() else None


def stokes_reference(scene: Scene, derived: FluidDerived, profiles: dict, edges: np.ndarray | None) -> dict:
    """The analytic periodic Stokes layer at the output times, averaged as ``ux`` is, and the error.

    Channel: layer means (6-point Gauss-Legendre per layer, exact to ~1e-10 for these layers); column:
    values at the cell centres. Returns ``ux_analytic`` (nt, ny) and the measurement dict.
    """
    from fesed.column.reference import stokes_layer
    from fesed.fluid.config import OscillatoryForcing

    f = scene.fluid.forcing
    cfg = derived.config
    nu, height = (cfg.fluid.nu, cfg.height) if derived.mode == "channel" else (cfg.nu, cfg.H)
    kw = {"nu": nu, "H": height, "u1": f.u1, "u2": f.u2, "period": f.period}
    t = np.asarray(profiles["t"], dtype=float)
    if edges is not None:
        xg, wg = np.polynomial.legendre.leggauss(6)
        lo, hi = edges[:-1], edges[1:]
        yq = 0.5 * (lo + hi)[:, None] + 0.5 * (hi - lo)[:, None] * xg[None, :]  # (ny, 6)
        vals = stokes_layer(yq[None, :, :], t[:, None, None], **kw)  # (nt, ny, 6)
        ua = 0.5 * (vals * wg).sum(axis=2)
    else:
        ua = stokes_layer(np.asarray(profiles["y"])[None, :], t[:, None], **kw)
    amplitude = OscillatoryForcing(u1=f.u1, u2=f.u2, period=f.period).amplitude
    ux = np.asarray(profiles["ux"])
    err = np.abs(ux - ua) / amplitude if ux.size else np.zeros((0, len(profiles["y"])))
    worst = np.unravel_index(int(np.argmax(err)), err.shape) if err.size else None
    return ua, {
        "reference": "analytic periodic laminar Stokes layer of the finite depth (fesed.column.reference)",
        "averaging": "layer means" if edges is not None else "cell-centre values",
        "amplitude": amplitude,
        "max_error": float(err.max()) if err.size else None,
        "max_error_at": {"t": float(t[worst[0]]), "y": float(profiles["y"][worst[1]])} if worst else None,
        "rms_error": float(np.sqrt(np.mean(err**2))) if err.size else None,
        "n_outputs": len(t),
        "period": f.period,
        "u1": f.u1,
        "u2": f.u2,
        "nu": nu,
        "height": height,
        "t0": derived.t0,
        "stokes_thickness": derived.facts.get("stokes_thickness_m"),
    }


def channel_reference(scene: Scene, derived: FluidDerived, profiles: dict, run) -> dict:
    """Wall units of a pressure-driven half channel: u_tau, Re_tau, U+ at the centreline, steadiness and,
    where the MKM (1999) DNS file is found, the relative error of U+ against it."""
    cfg, f = derived.config, scene.fluid.forcing
    nu, rho, height = (
        (cfg.nu, cfg.rho, cfg.H) if derived.mode == "column" else (cfg.fluid.nu, cfg.fluid.rho, cfg.height)
    )
    u_tau = math.sqrt(height * abs(f.dpdx) / rho)
    if u_tau == 0.0:  # dpdx = 0 (e.g. a flow driven by a user's momentum term only): no wall units
        return {}
    ux = np.asarray(profiles["ux"])
    if not len(ux):
        return {}
    y, last = np.asarray(profiles["y"]), ux[-1]
    out = {
        "u_tau": u_tau,
        "re_tau": u_tau * height / nu,
        "u_plus_top_cell": float(last[-1] / u_tau),
        "bulk_velocity": float(np.trapz(last, y) / height) if len(y) > 1 else float(last[0]),
        "steady_change": float(np.max(np.abs(ux[-1] - ux[-2])) / max(np.max(np.abs(ux[-1])), 1e-300))
        if len(ux) > 1
        else None,
    }
    if derived.mode == "column":
        out["wall_shear_over_u_tau2"] = float(nu * run.solver.wall_shear_rate() / u_tau**2)
    mkm = mkm_reference(derived, out["re_tau"])
    if mkm is not None:
        y_plus, u_plus = y * u_tau / nu, last / u_tau
        for lo in (30.0, 50.0):
            sel = (mkm["y_plus"] > lo) & (mkm["y_plus"] <= y_plus.max())
            model = np.interp(mkm["y_plus"][sel], y_plus, u_plus)
            out[f"mkm_max_rel_error_y_plus_gt_{int(lo)}"] = float(
                np.max(np.abs(model - mkm["U_plus"][sel]) / mkm["U_plus"][sel])
            )
        out["mkm_file"] = mkm["path"]
        out["mkm_re_tau"] = float(mkm["y_plus"].max())
    return out


def mkm_reference(derived: FluidDerived, re_tau: float) -> dict | None:
    """The MKM (1999) Re_tau = 178 DNS profile, for a turbulence model at Re_tau within 10 % of it and where
    the data file is found (see :func:`shared_data_dir`); else None."""
    turbulent = derived.active.get("closure") not in ("laminar", None)
    data = shared_data_dir()
    if not turbulent or abs(re_tau / 178.12 - 1.0) > 0.1 or data is None or not (data / MKM_FILE).is_file():
        return None
    from fesed.column.reference import read_mkm_channel

    return {**read_mkm_channel(data / MKM_FILE), "path": str(data / MKM_FILE)}


# ------------------------------------------------------------------------------------------------- run


__all__ = ["MKM_FILE", "channel_reference", "mkm_reference", "shared_data_dir", "stokes_reference"]
