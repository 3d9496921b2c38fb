"""The results of a coupled run (fesed.runs.coupled.CoupledRun): the final measurements (a settling grain
against its drag law, a fluidized bed's pressure drop against its buoyant weight) and their plots."""

from __future__ import annotations

import math

import numpy as np

from fesed import parallel

SETTLING_PLOT, BED_PLOT = "settling.png", "bed.png"


def coupled_measurements(run) -> dict:
    """The final measurements of a coupled run: ``settling`` of one grain (against the drag law's
    terminal velocity), ``bed`` of a fluidized bed (pressure drop against the buoyant weight, eps_f of the
    core); collective under MPI."""
    from fesed.closures import settling_velocity

    sim, scene, out = run.sim, run.scene, {}
    dem, comm = sim.dem, run.comm
    rho_f, mu_f = sim.fluid.rho, sim.fluid.mu
    g = float(np.linalg.norm(scene.body.gravity))
    d = 2.0 * np.asarray(dem.radius)
    rho_s = np.asarray(sim.rho_s)
    n = parallel.n_global(dem)
    if n == 1 and comm is not None:  # the one grain, on every rank (collective)
        one = parallel.gather_particles(dem, {"d": d, "rho_s": rho_s, "v": dem.v, "x": dem.x},
                                        root_only=False)
        d, rho_s, v, x = one["d"], one["rho_s"], one["v"], one["x"]
    else:
        v, x = np.asarray(dem.v), np.asarray(dem.x)
    if n == 1 and scene.coupling.drag != "none" and g > 0 and rho_s[0] > rho_f:
        w_law = settling_velocity(scene.coupling.drag, float(d[0]), float(rho_s[0]), rho_f=rho_f,
                                  mu_f=mu_f, g=g)
        w = -float(v[0, 1])
        out["settling"] = {
            "diameter_m": float(d[0]),
            "terminal_velocity_m_s": w,
            "drag_law": scene.coupling.drag,
            "drag_law_terminal_velocity_m_s": w_law,
            "rel_error": w / w_law - 1.0,
            "height_m": float(x[0, 1]),
        }
    elif n > 1 and run.samples["t"] and not run.sheetflow:  # a fluidized bed's, not a sheet flow's
        weight = buoyant_weight(run)
        dp = float(np.mean(run.samples["dp"]))
        speed = np.linalg.norm(v, axis=1)
        vy_sum, vmax = parallel.reduce(comm, float(np.sum(v[:, 1]))), float(np.max(speed, initial=0.0))
        out["bed"] = {
            "samples": len(run.samples["t"]),
            "from_t_s": run.samples["t"][0],
            "mean_eps_f_core": float(np.nanmean(run.samples["eps_core"])),
            "pressure_drop_Pa": dp,
            "buoyant_weight_per_area_Pa": weight,
            "pressure_drop_over_weight": dp / weight if weight else math.nan,
            "mean_bed_top_m": float(np.mean(run.samples["bed_top"])),
            "mean_vy_m_s": (float(np.mean(v[:, 1])) if comm is None else vy_sum / n),
            "max_speed_m_s": (float(np.max(speed)) if comm is None
                              else float(parallel.reduce(comm, vmax, "max"))),
            "inflow_m_s": scene.coupling.inflow,
        }
    return out


def plot_results(run, measurements: dict, weight: float) -> tuple[str | None, list[str]]:
    """(file name, warnings): settling.png (one grain) or bed.png (several; ``weight``: the buoyant
    weight per area [Pa], None: no bed plot); a plotting problem is a warning in the summary, never a
    failed run. Rank 0 only under MPI (of replicated records)."""
    from fesed.output import fluid_plots as plots

    title = f"{run.scene.name}: coupled CFD-DEM, {run.sim.substeps} DEM sub-steps per fluid step"
    h = run.history
    try:
        if "settling" in measurements:
            s = measurements["settling"]
            t_ode, w_ode = settling_ode(run, s["diameter_m"])
            path = run.out_dir / SETTLING_PLOT
            plots.plot_settling(h["t"], h["w"], path, w_terminal=s["drag_law_terminal_velocity_m_s"],
                                t_ode=t_ode, w_ode=w_ode, law=s["drag_law"], diameter=s["diameter_m"],
                                title=title)
        elif weight is not None:  # several grains, a column, no sheet flow (it has its own plots)
            path = run.out_dir / BED_PLOT
            plots.plot_bed(run.profiles, h, path, weight=weight, title=title)
        else:
            return None, []
    except Exception as e:  # noqa: BLE001 - a plot never fails a run
        return None, [f"plot not written: {type(e).__name__}: {e}"]
    return path.name, []

def buoyant_weight(run) -> float:
    """Buoyant weight of all grains per unit column area [Pa] (over all ranks' grains: collective)."""
    sim = run.sim
    d = 2.0 * np.asarray(sim.dem.radius)
    g = float(np.linalg.norm(run.scene.body.gravity))
    total = parallel.reduce(run.comm, float(np.sum((np.asarray(sim.rho_s) - sim.fluid.rho) * np.pi / 6.0
                                                    * d**3)))
    return float(total) * g / sim.fluid.area

def settling_ode(run, d: float):
    """(t, w) of m dw/dt = (rho_s - rho_f) V g - K(w) w from rest with the scene's drag law at eps_f = 1
    (scipy LSODA, rtol 1e-10), over the run."""
    from scipy.integrate import solve_ivp

    from fesed.closures import drag_law

    sim = run.sim
    rho_f, mu = sim.fluid.rho, sim.fluid.mu
    rho_s = float(np.asarray(sim.rho_s)[0])
    g = float(np.linalg.norm(run.scene.body.gravity))
    vol = np.pi / 6.0 * d**3
    m, weight, law = rho_s * vol, (rho_s - rho_f) * vol * g, drag_law(run.scene.coupling.drag)
    t_end = max(run.history["t"][-1], 1e-12)
    t = np.linspace(0.0, t_end, 400)
    sol = solve_ivp(lambda _, w: [(weight - law(d, abs(w[0]), 1.0, rho_f, mu) * w[0]) / m], (0.0, t_end),
                    [0.0], t_eval=t, rtol=1e-10, atol=1e-14, method="LSODA")
    return sol.t, sol.y[0]


__all__ = ["BED_PLOT", "SETTLING_PLOT", "buoyant_weight", "coupled_measurements", "plot_results", "settling_ode"]
