"""Post-processing a finished run: height profiles, and the grains read with meshio.

A single sand grain (d = 0.27 mm, rho_s = 2650 kg/m^3) settles through water in the 1DV column (the
built-in ``settling-grain``). The run is made first (as ``fesed run settling-grain`` would), then opened
again from its folder with :func:`fesed.read_run`, the way a post-processing script meets a run made
earlier, and three things are taken from its files and checked against each other and the physics:

1. the solid fraction profile eps_s(y, t) the coupling averaged from the grain (summary.json's
   profiles): it holds the grain's volume, int eps_s dy Lx Lz = pi d^3 / 6, and its centroid is the
   grain's height;
2. the grain's trajectory from the particle snapshots (``particles_*.vtu``, read with meshio): the
   height change between snapshots is the integral of the recorded velocity;
3. the settling velocity at the end against the terminal velocity the drag law predicts.

    python examples/postprocess_run.py                     # 0.1 s of settling
    FESED_EXAMPLES_QUICK=1 python examples/postprocess_run.py    # 0.02 s, seconds
"""
import math
import os

import meshio
import numpy as np

import fesed

QUICK = os.environ.get("FESED_EXAMPLES_QUICK") == "1"
T_END = 0.02 if QUICK else 0.1          # [s]; the grain's velocity relaxes in ~3 ms
EVERY = 0.002                           # snapshots and profiles every 10 fluid steps [s]

# --- The run -------------------------------------------------------------------------------------------
fesed.run("settling-grain", out="settling", overrides=[f"run.t_end={T_END}", f"run.output_every={EVERY}"])

# --- Open it again -------------------------------------------------------------------------------------
run = fesed.read_run("settling")
print(f"{run.scene_name}: {run.kind} run, status {run.status}, t = {run.t_end:.4g} s, "
      f"wall {run.wall_time:.1f} s; files in {run.paths.run_dir}")
assert run.ok
scene = run.summary["scene"]
d = scene["particles"]["list"][0]["diameter"]
lo, hi = np.array(scene["domain"]["lo"]), np.array(scene["domain"]["hi"])
area = (hi[0] - lo[0]) * (hi[2] - lo[2])            # the column's horizontal cross-section [m^2]

# --- 1. Profiles ---------------------------------------------------------------------------------------
# eps_s(y) at each output, on the column's nodes; the averaging (a Gaussian kernel of bandwidth b, with
# its mass kept inside the walls) spreads the grain's volume without losing any. t = 0 is before the first
# coupling step, when nothing has been averaged yet.
prof = run.profiles()
volume = math.pi * d ** 3 / 6
for k in range(1, prof.t.size):
    held = np.trapz(prof.eps_s[k], prof.y) * area           # exact: eps_s is piecewise linear
    assert abs(held / volume - 1) < 1e-9, f"t = {prof.t[k]}: the profile holds {held / volume} grains"
centroid = np.trapz(prof.y * prof.eps_s[1:], prof.y, axis=1) / np.trapz(prof.eps_s[1:], prof.y, axis=1)
print(f"profiles: {prof.y.size} heights x {prof.t.size} times; each holds the grain's volume "
      f"{volume:.4g} m^3 to 1e-9")

# --- 2. Particles --------------------------------------------------------------------------------------
# The snapshots are ParaView .vtu files (point data: radius, velocity, force, the fluid force parts, ...).
# fesed's accessor reads them with meshio; a script may as well call meshio itself:
times, files = zip(*run.snapshot_times())
heights = np.array([meshio.read(f).points[0, 1] for f in files])
w = np.array([run.particles(t=t).velocity[0, 1] for t in times])   # vertical velocity [m/s]
last = run.particles()
print(f"particles: {len(times)} snapshots; the last ({last.file.name}) has "
      f"{', '.join(sorted(last.data))}")

# The eps_s centroid is the grain's height at the start of each coupling step, one fluid step before the
# output (the averaged fields lag the fluid by one step): allow that step's fall, |w| dt_f.
dt_f = run.summary["fluid_dt"]
lag = np.abs(centroid - heights[1:])
assert np.all(lag <= np.abs(w[1:]) * dt_f * 1.01 + 1e-9), f"centroid off the grain by {lag.max():.3g} m"
# Height changes against the velocity integrated by the trapezoid rule between snapshots: the velocity
# is smooth on the 2 ms between snapshots after the first few ms of acceleration.
dy = np.diff(heights)
dy_w = 0.5 * (w[1:] + w[:-1]) * np.diff(times)
assert np.allclose(dy[2:], dy_w[2:], rtol=0.02), (dy, dy_w)
print(f"trajectory: fell {1e3 * (heights[0] - heights[-1]):.3f} mm; centroid within one fluid step of "
      f"the grain (max {1e6 * lag.max():.2f} um)")

# --- 3. Terminal velocity ------------------------------------------------------------------------------
# The drag law's terminal velocity (buoyant weight = drag, solved by the run's summary for this law).
settling = run.summary["measurements"]["settling"]
w_t = settling["drag_law_terminal_velocity_m_s"]
rel = abs(-w[-1] / w_t - 1)
print(f"settling velocity at t = {times[-1]:.3g} s: {-1e3 * w[-1]:.2f} mm/s, {settling['drag_law']} "
      f"terminal velocity {1e3 * w_t:.2f} mm/s ({100 * rel:.1f} % apart)")
assert rel < 0.03, "the grain has not reached the drag law's terminal velocity"
