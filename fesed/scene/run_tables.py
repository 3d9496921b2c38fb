"""Run control and output tables of a scene: ``[run]`` (how long, how often to write), ``[measure]``
(measurements in the summary) and ``[output]`` (which files a run writes); and the texts shared by the
thread and outside-grain keys of ``[dem]`` and ``[coupling]``."""

from __future__ import annotations

from fesed.scene.schema import param, scene_table

THREADS_DOC = (
    "Numba threads of {what}: \"auto\" = the cores available to the process (its affinity; "
    "NUMBA_NUM_THREADS if set; under mpirun shared among the ranks of a node, at least 1), or a count of "
    "at most that; summary.json records the count used. More threads change the summation order of the "
    "contact forces (results within round-off, not bit for bit: README, Threads); may change at a restart"
)
OUTSIDE_DOC = (
    "error: stop the run with the step, time, ids and positions (status grains-outside, exit 3; a final "
    "checkpoint with --checkpoint-every); reflect: mirror the grain back across the face it crossed, normal "
    "velocity reversed; freeze: hold it there, velocity zero, never integrated again; remove: take it out "
    "of the DEM. reflect / freeze / remove: counted in summary.json's outside block, status "
    "grains-reflected / grains-frozen / grains-removed, not under mpirun (fesed.runs.outside)"
)


@scene_table
class Run:
    """Run control: how long to simulate and how often to write snapshots."""

    t_end: float = param("simulated end time", "s", gt=0)
    output_every: float = param(
        "interval between outputs: particle snapshots, fluid profiles and fields (also written at t=0 and "
        "t_end)",
        "s",
        gt=0,
    )
    seed: int = param("seed of the random lattice jitter", default=0, ge=0)
    progress: bool = param("show a progress bar on stderr", default=True)
    max_steps: float = param(
        "largest planned number of time steps (DEM steps; fluid steps without particles): a scene that plans "
        "more is refused, since it cannot finish (e.g. dem.dt = 1e-300 plans 4e296 steps). Default 1e8: ten "
        "times the largest built-in scene (sheetflow-case1/2: 1e7 DEM steps); raise it for longer runs",
        "1", default=1e8, gt=0,
    )
    max_output_gb: float = param(
        "largest estimated volume of the outputs (particle snapshots: 1.7 kB + 36 bytes per grain each, as "
        "measured on bed-settle; channel fields: 40 bytes per velocity node each): a scene that plans more "
        "is "
        "refused (e.g. run.output_every = 1e-12 on bed-settle: 60,001 snapshots, 54 GB). Default 20 GB: "
        "about "
        "five times the largest built-in scene (sheetflow-case1: 401 snapshots of 256,000 grains, 3.7 GB) "
        "and what a laptop's free disk holds; raise it for bigger outputs",
        "GB", default=20.0, gt=0,
    )


@scene_table
class Measure:
    """Measurements reported in the run summary."""

    slab: tuple[float, float] | None = param(
        "y-range [ylo, yhi] for solid fraction and mean contacts", "m", default=None
    )
    collision: bool = param("measure restitution and contact time of a two-particle collision", default=False)


@scene_table
class Output:
    """What a run writes besides summary.json and scene.toml."""

    particles: bool = param("write particle snapshots (.vtu + particles.pvd)", default=True)
    fields: bool = param("write the fluid fields (fluid.xdmf + fluid.h5, channel mode)", default=True)
    plots: bool = param("write plots of the fluid profiles (profiles.png)", default=True)


