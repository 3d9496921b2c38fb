"""The terminal text of a coupled run: the run in one line, its headline results (a settling grain, a
fluidized bed, a sheet flow's transport and report), the last thermo row and where the outputs are."""

from __future__ import annotations

from pathlib import Path


def format_coupled_summary(summary: dict, verbose: bool = False) -> str:
    """A few lines for the terminal: the run, its headline results (settling velocity, bed, or the sheet
    flow's transport), the last thermo row and the outputs; ``verbose``: the phases' shares too."""
    from fesed.output.summary import format_checkpoints, format_thermo

    c = summary["coupling"]
    lines = [
        f"fesed: {summary['scene_name']}: {summary['status']}, t = {summary['time_reached']:.4g} s, "
        f"{summary['coupling_steps']} coupling steps x {c['substeps']} DEM sub-steps, wall "
        f"{summary['wall_time_s']:.1f} s",
    ]
    if verbose:
        shares = summary["timing_shares"]
        lines.append("  phases: " + ", ".join(f"{k[:-6]} {100 * v:.0f}%" for k, v in shares.items()))
    m = summary["measurements"]
    if "settling" in m:
        s = m["settling"]
        lines.append(
            f"  terminal velocity {1e3 * s['terminal_velocity_m_s']:.4g} mm/s, {s['drag_law']} predicts "
            f"{1e3 * s['drag_law_terminal_velocity_m_s']:.4g} mm/s ({100 * s['rel_error']:+.2f} %)"
        )
    if "bed" in m:
        b = m["bed"]
        lines.append(
            f"  bed: mean eps_f (core) {b['mean_eps_f_core']:.4f}; pressure drop "
            f"{b['pressure_drop_Pa']:.4g} Pa "
            f"vs buoyant weight per area {b['buoyant_weight_per_area_Pa']:.4g} Pa (ratio "
            f"{b['pressure_drop_over_weight']:.4f})"
        )
    lines += [f"  {line}" for line in format_sheetflow_headline(summary)]
    thermo = format_thermo(summary.get("thermo"))
    if thermo:
        lines.append(f"  {thermo}")
    if summary.get("checkpoints"):
        lines.append(f"  {format_checkpoints(summary['checkpoints'])}")
    lines.append(f"  output in {summary['out_dir']}")
    return "\n".join(lines)


def format_sheetflow_headline(summary: dict) -> list[str]:
    """The sheet-flow lines of a coupled run's headline (none without a recorder): the phase-folded
    transport peak q [m^2/s] and its phase t/T, the net rate over the whole periods after spin-up (or why
    there is none yet), the column's top velocity at the end [m/s] and the report's path."""
    tr = summary.get("transport")
    if not tr:
        return []
    sf = summary.get("sheetflow") or {}
    T = sf.get("period_s")
    lines = []
    if tr.get("peak_q") is not None:
        note = " (spin-up only: no whole period after spin-up yet)" if tr.get("spin_up_only") else ""
        lines.append(f"sheet flow: q peak {tr['peak_q']:.4g} m^2/s at t/T = {tr['peak_phase']:.2f}, trough "
                     f"{tr['trough_q']:.4g} m^2/s at t/T = {tr['trough_phase']:.2f}{note}")
    spin = tr.get("spin_up_periods", 0)
    if tr.get("net_rate") is not None:
        lines.append(f"net transport rate {tr['net_rate']:.4g} m^2/s over {tr['periods_averaged']} whole "
                     f"period(s) after {spin} spin-up period(s)"
                     + (f" (T = {T:g} s)" if T else ""))
    else:
        t_need = (spin + 1) * T if T else None
        lines.append("net transport rate: none yet, the run ends before a whole period after spin-up"
                     + (f" (needs t >= {t_need:.4g} s)" if t_need else ""))
    hist = summary.get("sheetflow_history") or {}
    if hist.get("u_top"):
        u = hist["u_top"][-1]
        lines.append(f"column top velocity {u:.4g} m/s at t = {hist['t'][-1]:.4g} s")
    if summary.get("report"):
        lines.append(f"report: {Path(summary['out_dir']) / summary['report']}")
    return lines


__all__ = ["format_coupled_summary", "format_sheetflow_headline"]
