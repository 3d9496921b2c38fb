#!/usr/bin/env python3
"""Benchmark: the Re_tau = 180 channel LES of fesed and its OpenFOAM twin, side by side, against Moser, Kim
& Mansour (1999).

One invocation runs both, one core each, as two processes: fesed in this process, pimpleFoam
(benchmarks/peers/openfoam/channel.py: Debian's channel395 tutorial at Re_tau = 180, WALE or kEqn) as a
child process started just before fesed's time loop. Both are reduced by fesed.fluid.channel_statistics
to the same profiles in wall units and the same error measures, and the CPU-time ratio at equal error is
formed from the two codes' running-error curves.

fesed's case (wall units: half-height delta = 1 m, u_tau = 1 m/s, so lengths are in delta and times in
delta / u_tau): the open (half) channel the fluid solver supports -- no-slip bed at y = 0, free-slip top at
y = delta (u_y = 0, no shear: the symmetry plane of MKM's closed channel), periodic in x and z -- driven by
the constant body force f_x = u_tau^2 / delta = 1 m/s^2, nu = 1 / 178.12 m^2/s (MKM's Re_tau). Box
Lx x 1 x Lz (default pi x 1 x pi/2), nx x ny x nz boxes (tetrahedra or hexahedra), graded toward the bed
(``--grading``: top / bed layer height). Scheme ``--scheme`` (default "fractional-step", the P1-P1 LES
scheme, when this fesed has it; otherwise the run says so and falls back to "ipcs", P2-P1 Taylor-Hood with
IPCS / BDF2), SGS kEqn (Ck 0.094, Ce 1.048, Delta = cube root of the cell volume) unless ``--sgs``.
Time step ``--dt`` or, with ``--cfl``, the one at which the solver's cell Courant number of the start is
that value (OpenFOAM's tutorial runs near 0.3).
Start: Reichardt's wall law U+(y+) plus divergence-free perturbations (the curl of a random vector
potential, fixed seed) plus de Villiers' near-wall streaks; or ``--load-state`` a checkpoint
(``--save-state``: the solver's get_state, pickled; --load-state restores it with set_state).

The OpenFOAM twin: full channel 0..2 delta (its centre plane is fesed's free-slip top), box
Lx x 2 delta x Lz as fesed's unless ``--of-box``, held at Re_b = U_b 2 delta / nu = 5600 by its
meanVelocityForce, started from the tutorial's turbulent field; its grid (``--of-grid nx ny_half nz``)
defaults to the tutorial's spacing ratios scaled so that its unknowns (4 per cell: u, v, w, p) equal
fesed's dofs; the same time windows in delta / u_tau; the Courant number ``--of-cfl`` (the tutorial's
0.3). ``--no-openfoam`` (or no pimpleFoam installed: then said in the JSON) skips it.

Time windows (delta / u_tau): ``--t-transient`` then ``--t-average`` (the issue: >= 20 after the
transient, with the flow turbulent throughout); ``--max-wall`` stops both codes (statistics then cover what
was reached, and say so).

Statistics (both codes; fesed.fluid.channel_statistics): plane-and-time averages over the averaging window
of the layer averages (fesed: sampled every ``--sample-every`` steps, exact integrals over each cell layer;
OpenFOAM: its fieldAverage UMean / UPrime2Mean per cell, then per layer), in wall units with each code's
attained u_tau from its wall shear stress (fesed: nu <du_x/dy> on the bed, time-averaged; OpenFOAM:
nu U_1 / y_1 of the wall cells); JSON ``statistics`` and ``openfoam.statistics``: y_plus, U_plus,
uv_plus (negative), k_plus, urms_plus, vrms_plus, wrms_plus. Errors (``errors``, ``openfoam.errors``):
max relative U+ error for y+ > 30, peak -u'v'+ and peak k+ relative errors, rms peaks. fesed's errors with
the nominal u_tau = 1 are reported as well (``errors_nominal_u_tau``).

Cost: fesed's wall seconds per step (median, first step apart), per step per dof, ``dof_steps_per_s``, split
by sub-solve into assembly (matrix + right-hand side), KSP (solve + back-substitution) and other (the rest
of the step outside the sub-solves, e.g. nu_sgs and vector updates; the diagnostics' sampling is outside the
timed step); OpenFOAM's CPU seconds per step and per cell-step from its log. fesed's step times are wall
times, its cost curve and OpenFOAM's numbers CPU times (both one process on one core).
``ratio_to_openfoam_at_equal_error``: from the two codes' running-error curves (the statistics recomputed
at ~10 times of the averaging window, against the code's CPU time since its start; rule in
fesed.fluid.channel_statistics.ratio_at_equal_error).

``--quick``: a ~1-2 minute smoke run on tiny grids (JSON ``fluid_channel_les_quick.json``).

    .venv/bin/python benchmarks/fluid_channel_les.py [--quick] [--max-wall 6000] [--t-transient 10]
        [--t-average 20] [--nx 16 --ny 16 --nz 12] [--scheme fractional-step] [--no-openfoam]
    .venv/bin/python benchmarks/fluid_channel_les.py --reanalyse   # fesed's part again from the samples
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import pickle  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks" / "peers" / "openfoam"))
import channel as openfoam_channel  # noqa: E402

from fesed.fluid import channel_statistics as cs  # noqa: E402

RESULTS = REPO / "benchmarks" / "results"
MKM = REPO.parent / "shared" / "data" / "mkm_channel_retau180" / "DNS_channel_Retau_180.d"
RE_TAU = 178.12
KAPPA, B_LOG = 0.41, 5.2
DEFAULT_SCHEME = "fractional-step"


# ------------------------------------------------------------------------------------------- start
def reichardt(y_plus: np.ndarray) -> np.ndarray:
    """Reichardt's (1951) wall law U+(y+), kappa = 0.41."""
    return (np.log1p(KAPPA * y_plus) / KAPPA
            + 7.8 * (1.0 - np.exp(-y_plus / 11.0) - y_plus / 11.0 * np.exp(-y_plus / 3.0)))


def initial_velocity(lx: float, lz: float, nu: float, amplitude: float, seed: int = 1, streaks: float = 0.0):
    """x -> Reichardt's profile + curl of a random vector potential (a_x, 0, a_z) + ``streaks`` times de
    Villiers' near-wall streaks (OpenFOAM's perturbU: u' = (U_b/2) cos(beta z) 0.0025 y+ exp(-s y+^2 + 1/2),
    w' = (U_b/200) sin(alpha x) y+ exp(-s y+^2), s = 0.00055, with the box's wavenumbers nearest to
    lambda_x+ = 500 and lambda_z+ = 200; divergence-free, zero on the bed); values (3, n).

    a = sum_modes A g(y) cos(alpha x + phase) cos(beta z + phase'); g(y) = y^2 (1 - y) vanishes with its
    slope on the bed (u = 0 there) and on the top (u_y = 0 there), plus a near-wall family with
    g(y) = y^2 exp(-y / 0.05) (streaks and vortices at y+ ~ 10-30). Divergence-free analytically."""
    rng = np.random.default_rng(seed)
    modes = []
    for family, (gy, dgy) in enumerate((
            (lambda y: y**2 * (1 - y), lambda y: 2 * y - 3 * y**2),
            (lambda y: y**2 * np.exp(-y / 0.05), lambda y: (2 * y - y**2 / 0.05) * np.exp(-y / 0.05)))):
        for i in range(1, 4):
            for k in range(1, 5):
                alpha, beta = 2 * math.pi * i / lx, 2 * math.pi * k / lz
                modes.append((gy, dgy, alpha, beta, *rng.uniform(0, 2 * math.pi, 4), *rng.normal(size=2),
                              family))

    def u0(x: np.ndarray) -> np.ndarray:
        X, Y, Z = x[0], x[1], x[2]
        out = np.zeros((3, x.shape[1]))
        out[0] = reichardt(Y / nu)
        du = np.zeros((3, x.shape[1]))
        for gy, dgy, a, b, p1, p2, p3, p4, cx, cz, fam in modes:
            w = 0.4 if fam == 0 else 36.0  # u_rms ~ 1.5 at y+ ~ 10-20, v_rms ~ 0.9 in the bulk
            g, dg = w * gy(Y), w * dgy(Y)
            # a_x = cx g cos(a x + p1) cos(b z + p2); a_z = cz g cos(a x + p3) cos(b z + p4)
            cx1, cz1 = np.cos(a * X + p1), np.cos(b * Z + p2)
            cx3, cz3 = np.cos(a * X + p3), np.cos(b * Z + p4)
            du[0] += cz * dg * cx3 * cz3                                  # d a_z / dy
            du[1] += (-cx * g * cx1 * b * np.sin(b * Z + p2)              # d a_x / dz
                      + cz * g * a * np.sin(a * X + p3) * cz3)            # - d a_z / dx
            du[2] += -cx * dg * cx1 * cz1                                 # - d a_x / dy
        return out, du

    ub, sigma = 15.6, 0.00055  # MKM's bulk velocity [u_tau]
    alpha = 2 * math.pi / lx * max(1, round(lx / (500 * nu)))
    beta = 2 * math.pi / lz * max(1, round(lz / (200 * nu)))

    def scaled(x: np.ndarray) -> np.ndarray:
        base, du = u0(x)
        out = base + amplitude * du
        if streaks:
            yp = x[1] / nu
            out[0] += streaks * 0.5 * ub * np.cos(beta * x[2]) * 0.0025 * yp * np.exp(-sigma * yp**2 + 0.5)
            out[2] += streaks * ub / 200 * np.sin(alpha * x[0]) * yp * np.exp(-sigma * yp**2)
        return out

    return scaled, u0


# ------------------------------------------------------------------------------------------- profiling
class SubSolveTimer:
    """Wall seconds of matrix assembly, right-hand side assembly, KSP and back-substitution per sub-solve,
    and KSP iterations, by wrapping the solver's ``LinearSubSolve`` objects and the two compat calls that
    ``LinearSubSolve.solve`` makes (installed for the lifetime of the context)."""

    def __init__(self):
        self.table: dict[str, dict[str, float]] = {}
        self._current = None

    def _add(self, name: str, key: str, value: float) -> None:
        row = self.table.setdefault(name, {"matrix_s": 0.0, "rhs_s": 0.0, "ksp_s": 0.0, "backsub_s": 0.0,
                                           "solve_calls": 0, "matrix_calls": 0, "ksp_iterations": 0})
        row[key] += value

    def reset(self) -> None:
        self.table.clear()

    @contextlib.contextmanager
    def installed(self, subsolves):
        from fesed.fluid.linear import compat  # the module LinearSubSolve calls

        orig_rhs, orig_bs = compat.mpc_assemble_rhs, compat.mpc_backsubstitution

        def rhs(*a):
            t0 = time.perf_counter()
            out = orig_rhs(*a)
            self._add(self._current, "rhs_s", time.perf_counter() - t0)
            return out

        def backsub(*a):
            t0 = time.perf_counter()
            out = orig_bs(*a)
            self._add(self._current, "backsub_s", time.perf_counter() - t0)
            return out

        saved = []
        for sub in subsolves:
            saved.append((sub, sub.assemble_matrix, sub.solve))

            def assemble(sub=sub, orig=sub.assemble_matrix):
                t0 = time.perf_counter()
                orig()
                self._add(sub.name, "matrix_s", time.perf_counter() - t0)
                self._add(sub.name, "matrix_calls", 1)

            def solve(x, *, step, t, sub=sub, orig=sub.solve):
                if not sub.assembled:
                    sub.assemble_matrix()
                self._current = sub.name
                t0 = time.perf_counter()
                try:
                    return orig(x, step=step, t=t)
                finally:
                    self._add(sub.name, "ksp_s", time.perf_counter() - t0)  # minus rhs/backsub below
                    self._add(sub.name, "solve_calls", 1)
                    self._add(sub.name, "ksp_iterations", sub.iterations)

            sub.assemble_matrix, sub.solve = assemble, solve
        compat.mpc_assemble_rhs, compat.mpc_backsubstitution = rhs, backsub
        try:
            yield self
        finally:
            compat.mpc_assemble_rhs, compat.mpc_backsubstitution = orig_rhs, orig_bs
            for sub, am, so in saved:
                sub.assemble_matrix, sub.solve = am, so

    def per_step(self, steps: int) -> dict[str, dict[str, float]]:
        out = {}
        for name, row in self.table.items():
            r = dict(row)
            r["ksp_s"] -= r["rhs_s"] + r["backsub_s"]
            out[name] = {k: v / max(steps, 1) for k, v in r.items()}
        return out


class Diagnostics:
    """Plane (layer) averages and boundary integrals of the channel state; collective."""

    def __init__(self, ch):
        import ufl
        from dolfinx import fem

        from fesed.fluid.linear import compat  # the module LinearSubSolve calls

        s, d = ch.solver, ch.domain
        self.ch, self.s, self.av = ch, s, ch.averager
        self.comm = s.comm
        u = s.u
        msh = d.mesh
        ds = ufl.Measure("ds", domain=msh, subdomain_data=d.facet_tags)
        one = fem.Constant(msh, 1.0)
        self.area = compat.assemble_scalar(fem.form(one * ds(d.markers["bed"])), self.comm)
        self.volume = compat.assemble_scalar(fem.form(one * ufl.dx(domain=msh)), self.comm)
        self.f_tau = fem.form(s._nu * u[0].dx(1) * ds(d.markers["bed"]))
        self.f_top = fem.form(u[0] * ds(d.markers["top"]))
        self.f_bulk = fem.form(u[0] * ufl.dx)
        self.f_div2 = fem.form(ufl.div(u) ** 2 * ufl.dx)
        # optional diagnostics of the IPCS solver's forms (absent for a scheme without them)
        self.f_tau_cell = self.f_tau_cell_nu = self.f_conv = None
        try:
            # the stress the discrete equations let the wall carry: -int R(u) : grad(e_x psi) / A, psi = 1
            # on the bed nodes of V (0 elsewhere); with an SGS model it includes nu_sgs inside the bed cells
            # (k_sgs vanishes at the bed nodes only), which nu <du_x/dy>_bed does not see
            from fesed.forms import vans

            P = compat.lagrange_space(msh, s.config.degree)
            psi = fem.Function(P)
            psi.x.array[fem.locate_dofs_topological(P, msh.topology.dim - 1, d.facets("bed"))] = 1.0
            R = vans.stress(u, s.coefficients)
            self.f_tau_cell = fem.form(-ufl.inner(R[0, :], ufl.grad(psi)) * s.dx)
            self.f_tau_cell_nu = fem.form(-s._nu * ufl.inner(ufl.grad(u[0]), ufl.grad(psi)) * s.dx)
            # net x-momentum the convection term removes per unit volume (its integral against e_x; zero for
            # a solenoidal velocity in this periodic / no-slip / free-slip box): the solver's linearisation
            # about the BDF2 extrapolation w of the next step, evaluated at the current velocity
            V = u.function_space
            ex = fem.Function(V)
            ex.interpolate(lambda x: np.stack([np.ones(x.shape[1])] + [0 * x[0]] * (s.dim - 1)))
            w = 2.0 * s.u_n - s.u_nm1
            form = s.config.scheme.convection_form
            c = s.coefficients
            self.f_conv = fem.form(vans.convection(u, ex, w, c, form) + vans.convection(w, ex, u, c, form)
                                   - vans.convection(w, ex, w, c, form))
        except (AttributeError, TypeError, KeyError) as e:  # another scheme's solver
            self.optional_missing = f"{type(e).__name__}: {e}"
        self.exprs = {"u": u[0], "v": u[1], "w": u[2], "uu": u[0] * u[0], "vv": u[1] * u[1],
                      "ww": u[2] * u[2], "uv": u[0] * u[1]}
        if s.k_sgs is not None:
            self.exprs["k_sgs"] = s.k_sgs
        if s.nu_sgs is not None:
            self.exprs["nu_sgs"] = s.nu_sgs
        self.assemble = lambda f: compat.assemble_scalar(f, self.comm)

    def scalars(self) -> dict[str, float]:
        return {"t": self.s.t, "step": self.s.step_count,
                "u_bulk": self.assemble(self.f_bulk) / self.volume,
                "tau_w": self.assemble(self.f_tau) / self.area,
                "u_top": self.assemble(self.f_top) / self.area,
                "div_rms": math.sqrt(max(self.assemble(self.f_div2), 0.0) / self.volume),
                "courant": self.s.courant_number(),
                **({} if self.f_conv is None else {
                    "tau_bedcell": self.assemble(self.f_tau_cell) / self.area,
                    "tau_bedcell_nu_only": self.assemble(self.f_tau_cell_nu) / self.area,
                    "conv_sink": self.assemble(self.f_conv) / self.volume})}

    def profiles(self) -> dict[str, np.ndarray]:
        return {name: self.av.average(e) for name, e in self.exprs.items()}


def subsolves(solver) -> list:
    """Every LinearSubSolve of the solver's scheme (any scheme: found by type) and the SGS solve."""
    from fesed.fluid.linear import LinearSubSolve

    if not hasattr(solver, "scheme"):  # the fractional-step solver times its own sub-steps (own_breakdown)
        return []
    subs = [v for v in vars(solver.scheme).values() if isinstance(v, LinearSubSolve)]
    sgs = getattr(solver, "sgs_solve", None)
    if isinstance(sgs, LinearSubSolve):
        subs.append(sgs)
    return subs


def own_breakdown(solver, steps: int) -> dict | None:
    """The fractional-step solver's own timings (``solver.timings``: seconds per named sub-step) per step,
    in the rows of ``SubsolveTimer.per_step``: "<sub>_assembly" as right-hand side assembly (its matrices
    are assembled once, at set-up), "<sub>_ksp" as KSP, the rest ("_other", the correction, matrix
    refreshes) as other work of that sub-solve; None for a solver without them."""
    tim = getattr(solver, "timings", None)
    if tim is None or hasattr(solver, "scheme"):
        return None
    out: dict[str, dict[str, float]] = {}
    for name, sec in tim.items():
        sub, _, kind = name.rpartition("_")
        if kind not in ("assembly", "ksp"):
            sub, kind = name, "other"
        sub = {"momentum": "velocity"}.get(sub, sub)
        row = out.setdefault(sub, {"matrix_s": 0.0, "rhs_s": 0.0, "ksp_s": 0.0, "backsub_s": 0.0,
                                   "other_s": 0.0})
        row[{"assembly": "rhs_s", "ksp": "ksp_s", "other": "other_s"}[kind]] += sec / max(steps, 1)
    return out


def cost_split(breakdown: dict, step_s: float) -> dict:
    """Seconds per step in assembly (matrix + right-hand side), KSP (solve + back-substitution) and other
    (the step's remainder), and their shares of the mean step ``step_s``."""
    asm = sum(r["matrix_s"] + r["rhs_s"] for r in breakdown.values())
    ksp = sum(r["ksp_s"] + r["backsub_s"] for r in breakdown.values())
    other = step_s - asm - ksp
    return {"assembly_s_per_step": asm, "ksp_s_per_step": ksp, "other_s_per_step": other,
            "share": {"assembly": asm / step_s, "ksp": ksp / step_s, "other": other / step_s},
            "by_subsolve": breakdown}


# ------------------------------------------------------------------------------------------- the run
def resolve_scheme(requested: str) -> tuple[str, str | None]:
    """The scheme to run and a message when the requested one is not in this fesed (then 'ipcs')."""
    from fesed.fluid.config import SCHEMES

    if requested in SCHEMES:
        return requested, None
    msg = (f"scheme {requested!r} is not in this fesed (fesed.fluid.config.SCHEMES = {tuple(SCHEMES)}); "
           "running 'ipcs' (P2-P1 IPCS) instead")
    if requested != DEFAULT_SCHEME:
        raise SystemExit(f"--scheme {requested!r}: allowed {tuple(SCHEMES)}")
    return "ipcs", msg


def petsc_options(rtol: float | None) -> dict:
    """KSP relative tolerance of the velocity-type sub-solves (None: the solver's defaults, 1e-8); the
    pressure Poisson solve (which sets the divergence) keeps its default."""
    if rtol is None:
        return {}
    return {k: {"ksp_rtol": rtol} for k in ("momentum", "correction", "pressure_update", "sgs")}


def build(args, nx, ny, nz, cell, sgs_model="keqn"):
    from fesed.fluid import ChannelConfig, FluidConfig, SchemeConfig, SGSConfig, SteadyForcing
    from fesed.fluid.channel import VANSChannel

    nu = 1.0 / RE_TAU
    scheme_kw = {"scheme": args.scheme_used, "quadrature_degree": args.quadrature,
                 "petsc_options": petsc_options(args.rtol)}
    if args.scheme_used in ("ipcs", "coupled"):
        scheme_kw.update(convection="newton", convection_form=args.convection_form)
    else:
        scheme_kw.update(k_dissipation=args.k_dissipation)
    fluid = FluidConfig(nu=nu, rho=1.0, dt=args.dt, degree=args.degree, scheme=SchemeConfig(**scheme_kw),
                        sgs=SGSConfig(model=sgs_model, k_init=args.k_init, wall_damping=args.wall_damping,
                                      delta_coeff=args.delta_coeff))
    cfg = ChannelConfig(length=args.lx, height=1.0, depth=args.lz, nx=nx, ny=ny, nz=nz, grading=args.grading,
                        cell=cell, fluid=fluid, forcing=SteadyForcing(1.0), start="rest")
    ch = VANSChannel(cfg)
    u0, _ = initial_velocity(args.lx, args.lz, nu, args.perturbation, seed=args.seed, streaks=args.streaks)
    ch.solver.initialize(u0)
    return ch


def dt_for_courant(args, cfl: float) -> float:
    """The dt [delta / u_tau] at which the solver's cell Courant number of the start is ``cfl`` (measured
    at the current dt on the same grid and start, then scaled: the number is linear in dt)."""
    s = build(args, args.nx, args.ny, args.nz, args.cell, sgs_model=args.sgs).solver
    start_field(s, args)
    return args.dt * cfl / s.courant_number()


def start_field(s, args):
    """--load-state (the same run continued) or --load-nodal (a stored field on any grid, from t = 0),
    else the built start stays; returns what the run started from (None: the built start)."""
    if args.load_state:
        return load_state(s, args.load_state)
    if args.load_nodal:
        from fesed.fluid.nodal_state import read_nodal_state, start_from_nodal_state

        state = read_nodal_state(args.load_nodal)
        start_from_nodal_state(s, state, t0=0.0)
        return {"nodal_state": str(args.load_nodal), "stored": state.meta}
    return None


def save_state(s, path) -> None:
    """The solver's checkpoint (get_state: every level, KSP guesses, time, BDF order), pickled by rank 0
    (under MPI it holds every rank's part; collective)."""
    state = s.get_state()
    if s.comm.rank == 0:
        with open(path, "wb") as fh:
            pickle.dump({"state": state, "sgs": s.config.sgs.model}, fh)


def load_state(s, path) -> dict:
    """Continue from :func:`save_state` of a run on the same mesh, elements, scheme and rank count
    (set_state: each rank reads the file and takes its part)."""
    with open(path, "rb") as fh:
        z = pickle.load(fh)
    s.set_state(z["state"])
    return {"from": str(path), "t": float(s.t), "previous_sgs": z["sgs"], "previous_steps": int(s.step_count)}


def resolved_k(p: dict[str, np.ndarray]) -> np.ndarray:
    """0.5 <u_i' u_i'> of one sample's layer averages (fluctuations about the plane mean)."""
    return 0.5 * (p["uu"] - p["u"] ** 2 + p["vv"] - p["v"] ** 2 + p["ww"] - p["w"] ** 2)


def run_fesed(args, on_loop_start=None) -> dict:
    """fesed's LES: build, (optionally) call ``on_loop_start(n_dofs)`` (the OpenFOAM twin's start) right
    before the time loop, step to t_transient + t_average or the wall budget, sampling; returns the run's
    record."""
    import ufl  # noqa: F401  (dolfinx stack loaded before timing)

    from fesed.fluid.linear import FluidSolveError

    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    cpu0 = time.process_time()

    def cpu_s():  # CPU seconds of all ranks since the start (collective)
        return comm.allreduce(time.process_time() - cpu0, op=MPI.SUM)

    samples_path = args.samples if comm.rank == 0 else None
    say = print if comm.rank == 0 else (lambda *a, **k: None)
    t_build = time.perf_counter()
    ch = build(args, args.nx, args.ny, args.nz, args.cell, sgs_model=args.sgs)
    s = ch.solver
    restart = start_field(s, args)
    diag = Diagnostics(ch)
    setup_s = time.perf_counter() - t_build
    n_dofs = s.num_dofs
    y, edges = ch.averager.y, ch.averager.edges
    timer = SubSolveTimer()
    samples_scalar, samples_prof = [], []
    failure = None
    stop_reason = "t_end reached"
    t_end = args.t_transient + args.t_average
    nsteps_target = int(round((t_end - s.t) / args.dt))
    say(f"fesed: {args.nx}x{args.ny}x{args.nz} {args.cell}, scheme {args.scheme_used}, "
          f"degree {args.degree}, {n_dofs} dofs, dt = {args.dt}, {nsteps_target} steps to t = {t_end}; "
          f"set-up {setup_s:.1f} s",
          flush=True)

    def sample():
        sc = diag.scalars()
        pr = diag.profiles()
        sc["k_res_max"] = float(np.max(resolved_k(pr)))
        sc["vv_max"] = float(np.max(pr["vv"] - pr["v"] ** 2))
        sc["ww_max"] = float(np.max(pr["ww"] - pr["w"] ** 2))
        sc["nu_sgs_over_nu_max"] = float(np.max(pr["nu_sgs"]) * RE_TAU) if "nu_sgs" in pr else 0.0
        sc["cpu_s"] = cpu_s()
        samples_scalar.append(sc)
        samples_prof.append(pr)
        return sc

    fmt = ("t {t:7.3f} step {step:6d} U_b {u_bulk:7.3f} tau_w {tau_w:7.3f} U_top {u_top:7.3f} "
           "k_res_max {k_res_max:6.3f} CFL {courant:5.2f}")
    say(fmt.format(**sample()), flush=True)
    if on_loop_start is not None:
        on_loop_start(n_dofs)
    t_loop = time.perf_counter()
    step_walls = []
    last_write = t_loop
    with timer.installed(subsolves(s)):
        for n in range(1, nsteps_target + 1):
            snapshot = {k: dict(v) for k, v in timer.table.items()}
            t0 = time.perf_counter()
            try:
                s.step()
            except FluidSolveError as e:
                failed = {k: {kk: vv - snapshot.get(k, {}).get(kk, 0.0) for kk, vv in v.items()}
                          for k, v in timer.table.items()}
                timer.table.clear()
                timer.table.update(snapshot)
                failure = {"message": str(e), "subsolve": e.subsolve, "step": e.step, "t": e.t,
                           "failed_step_wall_s": time.perf_counter() - t0, "failed_step_timings": failed}
                stop_reason = "solver failure"
                say("STOP:", e, flush=True)
                break
            step_walls.append(time.perf_counter() - t0)
            if n == 1:
                timer.reset()  # the first step (BDF1, first assemblies, preconditioner set-ups) apart
                if hasattr(s, "timings"):
                    s.timings.clear()
            if n % args.sample_every == 0 or n == nsteps_target:
                sc = sample()
                if not all(math.isfinite(v) for v in sc.values()):
                    failure = {"message": f"non-finite diagnostics at step {n} (t = {s.t:.6g}): {sc}",
                               "subsolve": None, "step": n, "t": s.t}
                    stop_reason = "non-finite state"
                    say("STOP:", failure["message"], flush=True)
                    break
                if n % (args.sample_every * args.print_every) == 0:
                    el = time.perf_counter() - t_loop
                    say(fmt.format(**sc) + f"  wall {el:7.0f} s ({el / n:.3f} s/step)", flush=True)
            # rank 0's clock decides for all ranks (they must stop at the same step)
            if args.max_wall and comm.bcast(time.perf_counter() - t_loop > args.max_wall, root=0):
                stop_reason = f"wall budget {args.max_wall:g} s reached"
                if samples_scalar[-1]["step"] != s.step_count:
                    sample()
                break
            if time.perf_counter() - last_write > 300:  # progress on disk every 5 minutes
                last_write = time.perf_counter()
                save_samples(samples_path, y, edges, samples_scalar, samples_prof)
    loop_s = time.perf_counter() - t_loop
    steps = len(step_walls)
    breakdown = own_breakdown(s, max(steps - 1, 1)) or timer.per_step(max(steps - 1, 1))
    save_samples(samples_path, y, edges, samples_scalar, samples_prof)
    if args.save_state:
        save_state(s, args.save_state)
    if args.save_nodal:
        from fesed.fluid.nodal_state import write_nodal_state

        write_nodal_state(s, args.save_nodal, meta={
            "made_by": "benchmarks/fluid_channel_les.py " + " ".join(sys.argv[1:]), "nu": 1.0 / RE_TAU,
            "grid": [args.nx, args.ny, args.nz], "cell": args.cell, "scheme": args.scheme_used,
            "dt": args.dt, "grading": args.grading, "box": [args.lx, 1.0, args.lz], "sgs": args.sgs,
            "delta_coeff": args.delta_coeff,
            "units": "delta = 1 m, u_tau = 1 m/s"})
    res = {
        "case": {"domain_delta": [args.lx, 1.0, args.lz],
                 "domain_wall_units": [args.lx * RE_TAU, RE_TAU, args.lz * RE_TAU],
                 "boundaries": "no-slip bed y = 0, free-slip top y = delta (half channel), periodic x, z",
                 "nu": 1.0 / RE_TAU, "re_tau_nominal": RE_TAU, "body_force": 1.0, "u_tau_nominal": 1.0,
                 "grid": [args.nx, args.ny, args.nz], "cell": args.cell, "degree": args.degree,
                 "grading": args.grading, "layer_edges": edges.tolist(),
                 "scheme": args.scheme_used, "scheme_requested": args.scheme,
                 "sgs": {"model": args.sgs, "Ck": 0.094, "Ce": 1.048, "k_init": args.k_init,
                         "wall_damping": args.wall_damping, "delta_coeff": args.delta_coeff,
                         "k_dissipation": args.k_dissipation if args.scheme_used == "fractional-step" else None},
                 "restart": restart,
                 "start": "Reichardt wall law + curl of random vector potential "
                          f"(amplitude {args.perturbation}, seed {args.seed}) + {args.streaks} x de "
                          "Villiers' streaks" if restart is None else
                          (f"checkpoint {args.load_state}" if args.load_state else
                           f"nodal state {args.load_nodal} at t = 0"),
                 "quadrature_degree": args.quadrature, "ksp_rtol": args.rtol or 1e-8},
        "dt": args.dt, "t_end_requested": t_end, "t_reached": s.t, "steps": steps,
        "stop_reason": stop_reason, "failure": failure, "n_dofs": n_dofs, "setup_s": setup_s,
        "loop_s": loop_s,
        "cpu_s_total": cpu_s(), "ranks": comm.size,
        "first_step_s": step_walls[0] if step_walls else None,
        "step_s_median": float(np.median(step_walls[1:])) if steps > 1 else None,
        "step_s_mean": float(np.mean(step_walls[1:])) if steps > 1 else None,
        "courant_max": float(max(r["courant"] for r in samples_scalar)),
        "diagnostics_missing": getattr(diag, "optional_missing", None),
    }
    if steps > 1:
        res["cost_per_step_per_dof_s"] = res["step_s_median"] / n_dofs
        res["dof_steps_per_s"] = n_dofs / res["step_s_median"]
        res["cost_split"] = cost_split(breakdown, res["step_s_mean"])
    return res


def save_samples(path, y, edges, scal, prof) -> None:
    if not path:
        return
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    keys = list(prof[0].keys())
    skeys = list(scal[0].keys())
    np.savez(path, y=y, edges=edges, scalars_keys=np.array(skeys),
             scalars=np.array([[row.get(k, np.nan) for k in skeys] for row in scal]),
             **{f"p_{k}": np.array([p[k] for p in prof]) for k in keys})


def load_samples(path) -> tuple:
    z = np.load(path)
    keys = [str(k) for k in z["scalars_keys"]]
    scal = {k: z["scalars"][:, i] for i, k in enumerate(keys)}
    prof = {k[2:]: z[k] for k in z.files if k.startswith("p_")}
    return z["y"], z["edges"], scal, prof


# ------------------------------------------------------------------------------------------- statistics
def turbulent_mask(scal: dict) -> np.ndarray:
    """Per sample: max over layers of the resolved k > 1 and of <v'v'>, <w'w'> > 0.1 u_tau^2 (MKM peaks:
    k+ 4.1, v'v'+ 0.66, w'w'+ 1.1; a laminar flow, streaks included, has <v'v'> ~ 0)."""
    return (scal["k_res_max"] > 1.0) & (scal["vv_max"] > 0.1) & (scal["ww_max"] > 0.1)


def fesed_statistics(y, scal, prof, t_start: float, t_end: float, mkm) -> dict:
    """Profiles (wall units, attained u_tau from the mean nu <du_x/dy>_bed), errors, Re_tau over the
    window."""
    nu = 1.0 / RE_TAU
    t = scal["t"]
    sel = (t >= t_start - 1e-9) & (t <= t_end + 1e-9)
    if sel.sum() < 2:
        return {"note": f"fewer than two samples in [{t_start}, {t_end}]: no statistics",
                "samples_averaged": int(sel.sum())}
    m = cs.time_average_samples(t, prof, t_start=t_start - 1e-9, t_end=t_end + 1e-9)
    w = cs.time_weights(t[sel])
    tau = float(np.dot(w, scal["tau_w"][sel]))
    u_tau = math.sqrt(tau) if tau > 0 else float("nan")
    out = {"window": [m["t_start"], m["t_end"]], "averaging_time": m["t_end"] - m["t_start"],
           "samples_averaged": m["n_samples"], "tau_w_mean": tau, "u_tau_attained": u_tau,
           "re_tau_attained": u_tau / nu, "u_bulk_mean": float(np.dot(w, scal["u_bulk"][sel])),
           "flow_turbulent_throughout_window": bool(turbulent_mask(scal)[sel].all()),
           "flow_turbulent_at_end": bool(turbulent_mask(scal)[-1])}
    if not tau > 0:
        return out
    st = cs.wall_units(y, m, nu, u_tau)
    out["profiles"] = {k: np.asarray(v).tolist() for k, v in st.items()}
    out["profiles"]["y"] = np.asarray(y).tolist()
    if "k_sgs" in prof:
        out["profiles"]["k_sgs_plus"] = (np.dot(w, prof["k_sgs"][sel]) / u_tau**2).tolist()
    if mkm is not None:
        out["errors"] = cs.mkm_errors(st, mkm)
        out["errors_nominal_u_tau"] = cs.mkm_errors(cs.wall_units(y, m, nu, 1.0), mkm)
    return out


def fesed_cost_curve(y, scal, prof, t_start: float, mkm, n_points: int = 10) -> dict:
    """Running errors: the statistics over [t_start, t_k] at n_points times t_k of the window, against the
    CPU seconds of this process at t_k (build and transient included)."""
    t = scal["t"]
    after = t[t > t_start]
    if len(after) < 2 or mkm is None:
        return {"cpu_s": [], "errors": [], "t_wall_units": []}
    ends = np.unique(after[np.linspace(0, len(after) - 1, min(n_points, len(after))).astype(int)])
    cpu, errs, tk = [], [], []
    for te in ends:
        st = fesed_statistics(y, scal, prof, t_start, te, mkm)
        if "errors" in st:
            cpu.append(float(np.interp(te, t, scal["cpu_s"])))
            errs.append(st["errors"])
            tk.append(float(te))
    return {"cpu_s": cpu, "errors": errs, "t_wall_units": tk,
            "kind": "running statistics of one run (averaging window growing)"}


def timeseries(scal: dict) -> dict:
    keys = ("t", "cpu_s", "u_bulk", "tau_w", "u_top", "k_res_max", "vv_max", "ww_max", "nu_sgs_over_nu_max",
            "courant", "div_rms", "tau_bedcell", "conv_sink")
    return {k: [float(v) for v in scal[k]] for k in keys if k in scal}


# ------------------------------------------------------------------------------------------- OpenFOAM
def openfoam_grid(args, n_dofs: int) -> tuple[int, int, int]:
    """--of-grid, else the tutorial's spacings (dx 0.1, dz 1/15 delta, 25 layers per half) scaled by one
    factor so that 4 x cells (u, v, w, p per cell) ~ fesed's dofs, in the twin's box."""
    if args.of_grid:
        return tuple(args.of_grid)
    lx, lz = args.of_box or (args.lx, args.lz)
    target = max(n_dofs / 4.0, 64.0)
    nx0, ny0, nz0 = lx / 0.1, 25.0, lz / (2.0 / 30.0)
    s = (target / (nx0 * 2 * ny0 * nz0)) ** (1 / 3)
    return max(4, round(nx0 * s)), max(4, round(ny0 * s)), max(4, round(nz0 * s))


class OpenFOAMTwin:
    """The pimpleFoam run beside fesed's: prepared before fesed's loop, started at its start, awaited and
    analysed after it."""

    def __init__(self, args, n_dofs: int):
        self.args = args
        nx, ny, nz = openfoam_grid(args, n_dofs)
        lx, lz = args.of_box or (args.lx, args.lz)
        self.par = openfoam_channel.case_parameters(
            nx, ny, nz, lx=lx, lz=lz, cfl=args.of_cfl, t_transient=args.t_transient,
            t_average=args.t_average, sgs=args.of_sgs)
        self.workdir = Path(args.of_workdir)
        self.proc = None
        self.t_start = None

    def prepare(self) -> None:
        t0 = time.perf_counter()
        openfoam_channel.prepare(self.workdir, self.par)
        self.prepare_s = time.perf_counter() - t0
        p = self.par
        print(f"OpenFOAM twin: {p['cells']} cells ({p['nx']}x{p['ny']}x{p['nz']}), "
              f"dt = {self.par['dt']:.4g} s (dt+ {self.par['dt_plus']:.3f}), "
              f"{self.par['n_transient'] + self.par['n_average']} steps; in {self.workdir}", flush=True)

    def start(self) -> None:
        self.proc = openfoam_channel.start(self.workdir, nice=self.args.of_nice)
        self.t_start = time.perf_counter()

    def finish(self, max_wall: float | None) -> dict:
        stop = "endTime reached"
        remaining = None if not max_wall else max(1.0, max_wall - (time.perf_counter() - self.t_start))
        try:
            self.proc.wait(timeout=remaining)
        except subprocess.TimeoutExpired:
            self.proc.terminate()
            self.proc.wait()
            stop = f"wall budget {max_wall:g} s reached (terminated)"
        wall = time.perf_counter() - self.t_start
        mkm = cs.read_mkm(MKM) if MKM.is_file() else None
        if self.proc.returncode not in (0, -15):
            return {"failed": f"pimpleFoam exit {self.proc.returncode}; see {self.workdir}/log.pimpleFoam",
                    "parameters": self.par}
        res = openfoam_channel.analyse(self.workdir, self.par, mkm)
        res.update({"prepare_s": self.prepare_s, "pimpleFoam_wall_s": wall, "stop_reason": stop,
                    "workdir": str(self.workdir), "cores": 1})
        if not self.args.of_keep_times:
            openfoam_channel.prune(self.workdir)
        return res


# ------------------------------------------------------------------------------------------- stability
def les_cfl_case(cfl: float, *, scheme: str = DEFAULT_SCHEME, grid=(4, 6, 3), t_end: float = 0.5,
                 sgs: str = "keqn", cell: str = "tetrahedron", wall_damping: str = "none") -> dict:
    """One row of benchmarks/stability_map.py (its ``--les`` family): this benchmark's channel LES on a
    small grid, from its perturbed start, at the time step that gives the solver's cell Courant number
    ``cfl`` at t = 0 (measured at a trial dt, then scaled: the Courant number is linear in dt), run for
    t_end [delta / u_tau] under fesed.runs.stability's detectors (non-finite velocity, speed above 10 x
    the initial maximum, KSP failure with its sub-solve, step and time). The row has the keys of
    fesed.runs.stress_cases' rows."""
    from fesed.runs.stability import StabilityMonitor, finite_or_none, guarded_run

    args = build_parser().parse_args([])
    args.nx, args.ny, args.nz = grid
    args.cell, args.wall_damping = cell, wall_damping
    args.sgs, args.dt = sgs, 0.01
    args.quadrature, args.rtol = None, args.rtol or None
    args.scheme_used, fallback = resolve_scheme(scheme)
    args.degree = 1 if args.scheme_used == "fractional-step" else 2
    args.dt = dt_for_courant(args, cfl)
    solver = build(args, *grid, args.cell, sgs_model=sgs).solver
    cfl0 = solver.courant_number()
    umax0 = float(np.max(np.abs(solver.u.x.array)))
    mon = StabilityMonitor(1.0, fluid_max_speed=10.0 * umax0)
    nsteps = max(2, int(math.ceil(t_end / args.dt)))
    t0 = time.perf_counter()
    diffusion = [0.0]  # the largest explicit SGS diffusion number seen (fractional step; 0 otherwise)

    def check(k):
        if hasattr(solver, "diffusion_number"):
            d = solver.diffusion_number()
            diffusion[0] = max(diffusion[0], d) if math.isfinite(d) else diffusion[0]
        return mon.check_fluid(solver, k, solver.t)

    res = guarded_run(solver.step, nsteps, check, time=lambda: solver.t)
    wall = time.perf_counter() - t0
    ok = res.status == "ok"
    status = {"ok": "stable", "caught": "caught", "error": "error"}[res.status]
    metrics = {"courant_start": cfl0, "courant_end": solver.courant_number() if ok else None,
               "u_max_start": umax0, "u_max_end": float(np.max(np.abs(solver.u.x.array))) if ok else None,
               "wall_s_per_step": wall / max(res.steps, 1), "sgs_diffusion_number_max": diffusion[0]}
    params = {"cfl": cfl, "scheme": args.scheme_used, "scheme_fallback": fallback,
              "dt_delta_over_u_tau": args.dt, "grid": list(grid), "cell": args.cell, "degree": args.degree,
              "sgs": sgs, "wall_damping": wall_damping, "t_end": t_end}
    return {"case": "les_cfl", "params": params,
            "status": status, "failure": None if res.failure is None else res.failure.to_dict(),
            "error": res.error, "events": [e.to_dict() for e in res.events], "steps": res.steps,
            "metrics": {k: finite_or_none(v) if isinstance(v, float) else v for k, v in metrics.items()},
            "wall_s": wall}


# ------------------------------------------------------------------------------------------- plot
def plot(res: dict, mkm, path: Path) -> None:
    """U+, -u'v'+ and k+, and the rms, of both codes against MKM (each in its own attained wall units)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 4, figsize=(19, 4.4))
    codes = []
    st = res.get("statistics", {})
    if "U_plus" in st:
        codes.append((f"fesed {res['run']['case']['scheme']} ({res['run']['n_dofs']} dofs)", st, "C3", "o"))
    of = res.get("openfoam", {})
    if "statistics" in of:
        codes.append((f"OpenFOAM {of['parameters']['sgs']} ({of['cells']} cells)", of["statistics"],
                      "C0", "s"))
    ax = axs[0]
    yp = np.logspace(-1, math.log10(RE_TAU), 200)
    ax.semilogx(yp, yp, ":", color="0.5", lw=1, label="U+ = y+")
    ax.semilogx(yp[yp > 5], np.log(yp[yp > 5]) / KAPPA + B_LOG, "--", color="0.6", lw=1, label="log law")
    if mkm is not None:
        ax.semilogx(mkm["y_plus"][1:], mkm["U_plus"][1:], "k-", lw=1.5, label="MKM Re_tau 178")
    for name, p, c, mk in codes:
        ax.semilogx(p["y_plus"], p["U_plus"], mk + "-", color=c, ms=3, mfc="none", label=name)
    ax.set(xlabel="y+", ylabel="U+", xlim=(0.3, 250), ylim=(0, 24))
    ax.legend(fontsize=7, loc="upper left")
    for ax, key, lab, sign in ((axs[1], "uv_plus", "-u'v'+", -1.0), (axs[2], "k_plus", "k+", 1.0)):
        if mkm is not None:
            ax.plot(mkm["y_plus"], sign * mkm[key], "k-", label="MKM")
        for name, p, c, mk in codes:
            ax.plot(p["y_plus"], sign * np.asarray(p[key]), mk + "-", color=c, ms=3, mfc="none", label=name)
        ax.set(xlabel="y+", ylabel=lab, xlim=(0, RE_TAU))
        ax.legend(fontsize=7)
    ax = axs[3]
    for name, p, c, mk in codes:
        for key, ls in (("urms_plus", "-"), ("vrms_plus", "--"), ("wrms_plus", ":")):
            ax.plot(p["y_plus"], p[key], ls, marker=mk, color=c, ms=2, mfc="none",
                    label=f"{name.split(' (')[0]} {key[:4]}")
    ax.set(xlabel="y+", ylabel="rms+ (MKM's file has none)", xlim=(0, RE_TAU))
    ax.legend(fontsize=6)
    r = res.get("ratio_to_openfoam_at_equal_error")
    fig.suptitle(f"Re_tau 180 channel LES: fesed vs OpenFOAM, window {st.get('window')} delta/u_tau; "
                 f"CPU ratio at equal error {r if r is None else round(r, 3)}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------- main
def output_paths(args: argparse.Namespace) -> dict[str, Path]:
    """The files this run writes: the JSON (--json, default benchmarks/results/STEM.json) and, beside it
    unless given, the figure (--png: the JSON's path with .png) and the samples (--samples: the JSON's
    path without .json, + _samples.npz); sets them on ``args``."""
    stem = "fluid_channel_les_quick" if args.quick else "fluid_channel_les"
    args.json = args.json or str(RESULTS / f"{stem}.json")
    args.png = args.png or str(Path(args.json).with_suffix(".png"))
    args.samples = args.samples or str(Path(args.json).with_suffix("")) + "_samples.npz"
    return {"json": Path(args.json), "png": Path(args.png), "samples": Path(args.samples)}


QUICK = dict(nx=4, ny=6, nz=3, t_transient=0.15, t_average=0.15, dt=0.01, sample_every=3, print_every=2,
             max_wall=90.0)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a 1-2 minute smoke run on tiny grids")
    ap.add_argument("--scheme", default=DEFAULT_SCHEME,
                    help="fesed scheme (default fractional-step; falls back to ipcs, said, if absent)")
    ap.add_argument("--degree", type=int, default=None,
                    help="velocity degree (default: 1 for fractional-step, 2 for the Taylor-Hood schemes)")
    ap.add_argument("--nx", type=int, default=10)
    ap.add_argument("--ny", type=int, default=12)
    ap.add_argument("--nz", type=int, default=8)
    ap.add_argument("--lx", type=float, default=math.pi)
    ap.add_argument("--lz", type=float, default=math.pi / 2)
    ap.add_argument("--grading", type=float, default=20.0)
    ap.add_argument("--cell", default="tetrahedron", choices=("tetrahedron", "hexahedron"))
    ap.add_argument("--dt", type=float, default=0.002, help="fesed's time step [delta / u_tau]")
    ap.add_argument("--cfl", type=float, default=None,
                    help="set fesed's dt so that the solver's cell Courant number at t = 0 is this")
    ap.add_argument("--t-transient", type=float, default=10.0, help="[delta / u_tau] before the average")
    ap.add_argument("--t-average", type=float, default=20.0, help="averaging window [delta / u_tau]")
    ap.add_argument("--max-wall", type=float, default=6600.0,
                    help="wall seconds for the time loops of both codes (0: none)")
    ap.add_argument("--quadrature", type=int, default=0,
                    help="quadrature degree of all forms (0: the solver's)")
    ap.add_argument("--rtol", type=float, default=1e-6,
                    help="KSP rtol of momentum, correction, pressure update and k (0: the solver's 1e-8)")
    ap.add_argument("--k-init", type=float, default=1e-2)
    ap.add_argument("--k-dissipation", choices=["crank-nicolson", "implicit"], default="crank-nicolson",
                    help="(fractional-step) kEqn dissipation in time (SchemeConfig.k_dissipation)")
    ap.add_argument("--delta-coeff", type=float, default=1.0,
                    help="factor on the filter width (cube root of the cell volume); 0.5 on P2 = node spacing")
    ap.add_argument("--sgs", default="keqn", choices=("keqn", "smagorinsky", "none"))
    ap.add_argument("--wall-damping", default="none", choices=("none", "van-driest"))
    ap.add_argument("--convection-form", default="conservative", choices=("skew", "conservative"),
                    help="(ipcs) conservative: no net x-momentum source")
    ap.add_argument("--save-state", default=None, help="checkpoint at the end (pickle of get_state)")
    ap.add_argument("--save-nodal", default=None,
                    help="write the final u and k_sgs as a nodal state (fesed.fluid.nodal_state, npz)")
    ap.add_argument("--load-nodal", default=None,
                    help="start from a nodal state (any grid: interpolated), at t = 0")
    ap.add_argument("--load-state", default=None, help="continue from a --save-state checkpoint")
    ap.add_argument("--perturbation", type=float, default=1.0, help="amplitude of the vector potential")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--streaks", type=float, default=2.0, help="amplitude factor of de Villiers' streaks")
    ap.add_argument("--sample-every", type=int, default=10)
    ap.add_argument("--print-every", type=int, default=10, help="print every this many samples")
    ap.add_argument("--openfoam", action=argparse.BooleanOptionalAction, default=True,
                    help="run the OpenFOAM twin beside fesed")
    ap.add_argument("--of-grid", type=int, nargs=3, default=None, metavar=("NX", "NY_HALF", "NZ"))
    ap.add_argument("--of-box", type=float, nargs=2, default=None, metavar=("LX", "LZ"),
                    help="the twin's box [delta] (default fesed's Lx, Lz)")
    ap.add_argument("--of-cfl", type=float, default=0.3)
    ap.add_argument("--of-sgs", default="WALE", choices=("WALE", "kEqn"))
    ap.add_argument("--of-nice", type=int, default=0, help="nice increment of pimpleFoam")
    ap.add_argument("--of-workdir", default=str(REPO / "bench-out" / "openfoam_channel_twin"))
    ap.add_argument("--of-keep-times", action="store_true", help="keep all written time folders")
    ap.add_argument("--reanalyse", action="store_true",
                    help="fesed's statistics again from the saved samples")
    ap.add_argument("--json", default=None)
    ap.add_argument("--png", default=None, help="the figure (default: beside the JSON, .png)")
    ap.add_argument("--samples", default=None, help="npz of the samples (default next to the JSON)")
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.quick:
        for k, v in QUICK.items():
            if getattr(args, k) == ap.get_default(k):
                setattr(args, k, v)
    args.quadrature = args.quadrature or None
    args.rtol = args.rtol or None
    args.scheme_used, fallback = resolve_scheme(args.scheme)
    if fallback:
        print("NOTE:", fallback, flush=True)
    if args.degree is None:
        args.degree = 1 if args.scheme_used == "fractional-step" else 2
    output_paths(args)
    logging.disable(logging.INFO)  # FFCx chatter on a first (uncached) JIT
    mkm = cs.read_mkm(MKM) if MKM.is_file() else None
    if args.cfl and not args.reanalyse:
        args.dt = dt_for_courant(args, args.cfl)
        print(f"dt = {args.dt:.5g} delta / u_tau for cell Courant number {args.cfl} at t = 0", flush=True)
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    if args.reanalyse:
        if comm.rank != 0:
            return 0
        res = json.loads(Path(args.json).read_text())
    else:
        t0 = time.perf_counter()
        res = {"benchmark": "fluid_channel_les", "quick": args.quick, "machine": platform.machine(),
               "python": platform.python_version(), "argv": sys.argv[1:], "cores": comm.size,
               "scheme": {"requested": args.scheme, "used": args.scheme_used, "fallback": fallback},
               "note": f"fesed: {comm.size} MPI rank(s); OpenFOAM: 1 process; the two run at the same time, "
                       "fesed's ranks and OpenFOAM each on its own core where there are enough (this "
                       "machine: 2 shared cores; wall times include other users' load)"}
        twin = None
        if args.openfoam and not openfoam_channel.openfoam_available():
            res["openfoam"] = {"skipped": "pimpleFoam / blockMesh / mapFields or the channel395 tutorial "
                                          "not installed"}
        elif not args.openfoam:
            res["openfoam"] = {"skipped": "--no-openfoam"}

        def start_twin(n_dofs):
            nonlocal twin
            if args.openfoam and "openfoam" not in res and comm.rank == 0:
                twin = OpenFOAMTwin(args, n_dofs)
                twin.prepare()
                twin.start()

        try:
            res["run"] = run_fesed(args, on_loop_start=start_twin)
        except BaseException:
            if twin is not None and twin.proc is not None and twin.proc.poll() is None:
                twin.proc.terminate()  # no orphaned pimpleFoam
            raise
        if comm.rank != 0:
            return 0 if res["run"]["failure"] is None else 1
        if twin is not None:
            res["openfoam"] = twin.finish(args.max_wall or None)
        res["wall_s_total"] = time.perf_counter() - t0
    y, _, scal, prof = load_samples(args.samples)
    r = res["run"]
    t_avg0 = args.t_transient
    st = fesed_statistics(y, scal, prof, t_avg0, float(scal["t"][-1]), mkm)
    prof_st = st.pop("profiles", None)
    skip = ("errors", "errors_nominal_u_tau")
    res["statistics"] = {**(prof_st or {}), **{k: v for k, v in st.items() if k not in skip}}
    res["errors"] = st.get("errors")
    res["errors_nominal_u_tau"] = st.get("errors_nominal_u_tau")
    res["re_tau_attained"] = st.get("re_tau_attained")
    res["dof_steps_per_s"] = r.get("dof_steps_per_s")
    res["cost_per_step_per_dof_s"] = r.get("cost_per_step_per_dof_s")
    res["cost_split"] = r.get("cost_split")
    res["timeseries"] = timeseries(scal)
    res["cost_curve"] = fesed_cost_curve(y, scal, prof, t_avg0, mkm)
    of = res.get("openfoam", {})
    res["ratio_to_openfoam_at_equal_error"] = None
    if res["cost_curve"]["cpu_s"] and of.get("cost_curve", {}).get("cpu_s"):
        detail = cs.ratio_at_equal_error(res["cost_curve"], of["cost_curve"])
        res["ratio_to_openfoam_at_equal_error"] = detail["ratio"]
        res["ratio_to_openfoam_detail"] = detail
    if of.get("cpu_s_per_step_mean") and r.get("step_s_median"):
        res["cost_comparison"] = {
            "fesed_s_per_step": r["step_s_median"], "fesed_dofs": r["n_dofs"],
            "fesed_s_per_dof_step": r["cost_per_step_per_dof_s"],
            "openfoam_cpu_s_per_step": of["cpu_s_per_step_mean"], "openfoam_unknowns": of["unknowns"],
            "openfoam_s_per_unknown_step": of["cpu_s_per_step_mean"] / of["unknowns"],
            "note": "fesed: wall time of the step (one rank); OpenFOAM: CPU time (ExecutionTime)"}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(res, indent=1, default=float) + "\n")
    plot(res, mkm, Path(args.png))
    print(json.dumps({"fesed": {k: res.get(k) for k in ("re_tau_attained", "dof_steps_per_s")},
                      "fesed_errors": res["errors"] and {k: res["errors"][k] for k in (
                          "U_plus_max_rel_error_y+>30", "minus_uv_peak_rel_error", "k_peak_rel_error")},
                      "openfoam": {k: of.get(k) for k in ("cells", "cpu_s_per_step_mean", "re_tau_attained",
                                                          "flow_turbulent_throughout_window", "skipped")},
                      "ratio": res["ratio_to_openfoam_at_equal_error"]}, default=float),
          args.json, args.png, flush=True)
    return 0 if r["failure"] is None else 1


if __name__ == "__main__":
    sys.exit(main())
