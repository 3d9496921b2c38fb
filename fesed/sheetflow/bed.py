"""Sheet-flow beds as in the paper (section 4.1): frozen hexagonally close-packed bottom layers and mobile
grains settled on them by the DEM, reproducible from a seed and cached as ``.npz``.

Geometry (SI units; y vertical, the box [lo, hi] is the scene's domain, periodic in x and z):

* frozen layers (the paper: "three fixed layers arranged in hexagonal packing", after Kempe et al. 2014):
  close-packed (triangular) layers of touching spheres, rows of grains along z (spacing d) with the rows
  sqrt(3)/2 d apart along x, as in Table 1, whose boxes are exactly such a lattice (case 1: Lx = 80 sqrt(3)
  d = 37.4 mm, Lz = 80 d = 21.6 mm; case 2: 60 sqrt(3) d = 47.8 mm, 60 d = 27.6 mm), which is also why the
  paper's cells are sqrt(3) d x 2 d. So the x length must be an even number of row spacings and the z
  length a whole number of diameters (:func:`hex_grid`). Layers are ABC (fcc) stacked, each in the hollows
  of the one below, sqrt(2/3) d apart, the lowest touching the domain bottom (centres at lo_y + d/2). They
  are frozen: they never move, count in eps_s and feel and give drag with U_s = 0.
* mobile grains: count - frozen_layers x (grains per layer), placed on a loose lattice above the frozen
  layers (``spacing`` d between centres, fewer sites along x and z so that the lattice is periodic), every
  site moved by a uniform random offset in [-jitter, jitter] d per axis (numpy PCG64 from ``seed``), then
  settled by the DEM alone: no fluid, gravity reduced by buoyancy to g' = (1 - rho_f/rho_s) g (what
  ``[body] buoyancy_density`` does in DEM-only scenes), the scene's contact law and DEM time step, from rest,
  in chunks of ``SETTLE_CHECK`` s until the mean translational kinetic energy per mobile grain is below
  ``settle_ke`` m g' d (at most ``settle_time``; rotation is left out: without rolling resistance a grain
  can spin in place long after the bed has stopped). The coupled run then starts the grains from rest.

The bed is a pure function of its :class:`BedSpec` (same spec, same machine -> bit-identical arrays): the
DEM is deterministic, the chunking fixed. Its cache file ``bed-<key>.npz`` is keyed by a SHA-256 hash of
every field of the spec and of :data:`BED_FORMAT` (bumped whenever this algorithm changes), so a changed
parameter never reuses a stale bed.

Bed top (``y_bed``, the paper's y = 0 in column coordinates): the exact horizontal solid-fraction profile of
the settled grains (sphere slices in bins of d/20, :func:`solid_fraction_profile`), smoothed over one d to
remove the layering, has a bed value phi_bed, its mean over the lower half of the mobile part (from one d
above the frozen layers); ``y_bed`` is the highest height where the smoothed profile is still phi_bed / 2.
For a flat random bed this is the mean surface height (where half of the top layer's volume lies above);
unlike the highest grain it does not depend on a few loose grains. Outputs shift by it: y_paper = y - y_bed.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

BED_FORMAT = 1                   #: version of the bed algorithm in the cache key
ROW = math.sqrt(3.0) / 2.0       #: row spacing of a close-packed layer, in diameters
LAYER = math.sqrt(2.0 / 3.0)     #: vertical spacing of close-packed layers, in diameters
HEX_FRACTION = math.pi / (3.0 * math.sqrt(3.0))  #: solid fraction at which `depth` layers are `depth` d
SETTLE_CHECK = 0.005             #: settling chunk between kinetic-energy checks [s]
PROFILE_BIN = 0.05               #: bin of the solid-fraction profile, in diameters
GEOMETRY_TOL = 1e-6              #: relative tolerance of the box lengths against the hexagonal lattice
CACHE_OFF, CACHE_RUN = "off", "run"


class BedError(RuntimeError):
    """A bed could not be built (the DEM blew up while settling, or grains left the box)."""


# ----------------------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class HexGrid:
    """A close-packed layer that tiles the periodic box: ``n_rows`` rows along x (sqrt(3)/2 d apart),
    ``n_per_row`` grains per row along z (d apart); ``x_error`` and ``z_error``: relative mismatch of the
    box lengths against it (0 when it tiles exactly)."""

    n_rows: int
    n_per_row: int
    x_error: float
    z_error: float

    @property
    def per_layer(self) -> int:
        """Grains per close-packed layer [-]."""
        return self.n_rows * self.n_per_row


def hex_grid(lx: float, lz: float, d: float) -> HexGrid:
    """The close-packed layer nearest to a box of lengths lx, lz [m] for diameter d [m] (even row count)."""
    n_rows = max(2, 2 * round(lx / (2.0 * ROW * d)))
    n_per_row = max(1, round(lz / d))
    return HexGrid(n_rows, n_per_row, abs(lx / (n_rows * ROW * d) - 1.0), abs(lz / (n_per_row * d) - 1.0))


def total_count(grid: HexGrid, count: int | None, depth: float | None) -> int:
    """Total grains [-]: ``count``, or ``depth`` (in d) times the grains of one close-packed layer."""
    return int(count) if count is not None else int(round(depth * grid.per_layer))


def frozen_positions(grid: HexGrid, d: float, layers: int, lo: tuple[float, float, float]) -> np.ndarray:
    """Centres [m] (layers x per_layer, 3) of ``layers`` ABC-stacked close-packed layers, the lowest
    touching y = lo[1]; layer k is shifted in-plane by k (sqrt(3)/6 d, d/2) (the hollows of the one
    below) and lifted by k sqrt(2/3) d."""
    h = ROW * d
    rows = np.arange(grid.n_rows)
    cols = np.arange(grid.n_per_row)
    kk, ii = np.meshgrid(rows, cols, indexing="ij")  # row index (x), grain index in the row (z)
    x0 = (kk * h).ravel()
    z0 = (d * (ii + 0.5 * (kk % 2))).ravel()
    out = []
    for k in range(int(layers)):
        s = k % 3
        x = lo[0] + 0.5 * h + x0 + s * h / 3.0
        z = lo[2] + 0.25 * d + z0 + (0.5 * d if s == 1 else 0.0)
        lx, lz = grid.n_rows * h, grid.n_per_row * d
        x = lo[0] + np.mod(x - lo[0], lx)
        z = lo[2] + np.mod(z - lo[2], lz)
        y = np.full(x.size, lo[1] + 0.5 * d + k * LAYER * d)
        out.append(np.stack([x, y, z], axis=1))
    return np.ascontiguousarray(np.concatenate(out)) if out else np.zeros((0, 3))


def frozen_top(d: float, layers: int, y0: float) -> float:
    """Height [m] of the top of the frozen layers (centre of the highest plus d/2) above y0 [m]."""
    return y0 + d + (layers - 1) * LAYER * d


def pour_lattice_shape(n_mobile: int, lx: float, lz: float, d: float, spacing: float) -> tuple[int, int, int]:
    """Sites (nx, ny, nz) of the pour lattice: as many as fit at ``spacing`` d along the periodic x and z,
    and the layers needed for ``n_mobile`` grains."""
    nx = max(1, int(lx // (spacing * d)))
    nz = max(1, int(lz // (spacing * d)))
    return nx, max(1, math.ceil(n_mobile / (nx * nz))), nz


def pour_height(n_mobile: int, lx: float, lz: float, d: float, layers: int, spacing: float,
                jitter: float, y0: float) -> float:
    """Highest point [m] a poured grain reaches (its top), for the box check."""
    _, ny, _ = pour_lattice_shape(n_mobile, lx, lz, d, spacing)
    return pour_base(d, layers, spacing, jitter, y0) + (ny - 1) * spacing * d + (0.5 + jitter) * d


def pour_base(d: float, layers: int, spacing: float, jitter: float, y0: float) -> float:
    """Centre height [m] of the lowest pour layer: clear of the frozen top by (spacing - 1) d + jitter."""
    return frozen_top(d, layers, y0) + (0.5 + jitter) * d + (spacing - 1.0) * d


def pour_positions(n_mobile: int, lo, lx: float, lz: float, d: float, layers: int, spacing: float,
                   jitter: float, seed: int) -> np.ndarray:
    """Centres [m] (n_mobile, 3) of the jittered pour lattice, filled layer by layer from the bottom.

    Along x and z the sites are lx/nx and lz/nz apart (>= spacing d, periodic); along y spacing d.
    """
    nx, ny, nz = pour_lattice_shape(n_mobile, lx, lz, d, spacing)
    sx, sz, sy = lx / nx, lz / nz, spacing * d
    j, i, k = np.meshgrid(np.arange(ny), np.arange(nx), np.arange(nz), indexing="ij")  # y slowest
    x = np.stack([lo[0] + (i.ravel() + 0.5) * sx,
                  pour_base(d, layers, spacing, jitter, lo[1]) + j.ravel() * sy,
                  lo[2] + (k.ravel() + 0.5) * sz], axis=1)[:n_mobile]
    rng = np.random.default_rng(seed)
    x = x + rng.uniform(-jitter * d, jitter * d, size=x.shape)
    x[:, 0] = lo[0] + np.mod(x[:, 0] - lo[0], lx)
    x[:, 2] = lo[2] + np.mod(x[:, 2] - lo[2], lz)
    return np.ascontiguousarray(x)


# ----------------------------------------------------------------------------------- solid fraction
def solid_fraction_profile(x: np.ndarray, radius: np.ndarray, area: float, y0: float, y1: float,
                           dy: float) -> tuple[np.ndarray, np.ndarray]:
    """(bin centres [m], solid fraction [-]) of horizontal slabs of height dy [m] from y0 to y1 [m]:
    the exact volume of every sphere slice in each slab, divided by area dy (area [m^2]).

    The volume of a sphere (radius r, centre y_c) below a plane y is pi (r^2 (s + r) - (s^3 + r^3) / 3),
    s = clip(y - y_c, -r, r); each grain touches at most 2r/dy + 2 slabs, all handled at once.
    """
    x, r = np.asarray(x, dtype=float), np.asarray(radius, dtype=float)
    nb = max(1, int(math.ceil((y1 - y0) / dy - 1e-9)))
    edges = y0 + dy * np.arange(nb + 1)
    width = int(math.ceil(2.0 * float(r.max()) / dy)) + 2 if r.size else 1
    first = np.floor((x[:, 1] - r - y0) / dy).astype(np.int64)
    idx = first[:, None] + np.arange(width + 1)[None, :]           # edges around each grain
    ye = y0 + dy * idx
    s = np.clip(ye - x[:, 1:2], -r[:, None], r[:, None])
    below = np.pi * (r[:, None] ** 2 * (s + r[:, None]) - (s**3 + r[:, None] ** 3) / 3.0)
    vol = np.diff(below, axis=1)                                    # per slab idx[:, :-1]
    bins = idx[:, :-1]
    ok = (bins >= 0) & (bins < nb)
    phi = np.bincount(bins[ok], weights=vol[ok], minlength=nb)[:nb] / (area * dy)
    return 0.5 * (edges[1:] + edges[:-1]), phi


def bed_surface(y: np.ndarray, phi: np.ndarray, d: float, y_frozen_top: float) -> tuple[float, float]:
    """(y_bed [m], phi_bed [-]) of a solid-fraction profile (module docstring): smoothed over one d,
    phi_bed its mean over the lower half of the mobile part, y_bed the highest height where it is
    phi_bed / 2 (linear interpolation)."""
    dy = float(y[1] - y[0]) if len(y) > 1 else d
    w = max(1, int(round(d / dy)))
    smooth = np.convolve(phi, np.ones(w) / w, mode="same")
    above = np.flatnonzero(smooth > 1e-3)
    top_all = float(y[above[-1]]) if above.size else y_frozen_top
    lo, hi = y_frozen_top + d, y_frozen_top + 0.5 * max(top_all - y_frozen_top, 2.0 * d)
    core = (y >= lo) & (y <= max(hi, lo + d))
    if not core.any():
        core = y <= y_frozen_top
    phi_bed = float(smooth[core].mean())
    half = 0.5 * phi_bed
    k = np.flatnonzero(smooth >= half)
    if k.size == 0:
        return y_frozen_top, phi_bed
    k = int(k[-1])
    if k + 1 >= len(y):
        return float(y[k]), phi_bed
    f0, f1 = smooth[k], smooth[k + 1]
    return float(y[k] + (f0 - half) / (f0 - f1) * (y[k + 1] - y[k])), phi_bed


# --------------------------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class BedSpec:
    """Everything a bed depends on (SI units; lengths in m unless "in d").

    diameter [m], density rho_s [kg/m^3], fluid_density rho_f [kg/m^3] (buoyancy while settling), gravity
    g [m/s^2] (3,), lo, hi: the box [m]; frozen_layers, count (total grains, frozen included), seed;
    spacing, jitter: the pour lattice, in d; settle_time [s] (the longest settling), settle_ke [-]
    (kinetic-energy threshold per mobile grain, in m g' d); contact: (kn [N/m], restitution, friction,
    kt [N/m], tangential_damping_ratio, wall_friction); dt, skin: DEM step [s] and Verlet skin [m];
    threads, predict_velocity: DEM options (threads changes the summation order, so it is part of the key).
    """

    diameter: float
    density: float
    fluid_density: float
    gravity: tuple[float, float, float]
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    frozen_layers: int
    count: int
    seed: int
    spacing: float
    jitter: float
    settle_time: float
    settle_ke: float
    contact: tuple[float, float, float, float, float, float]
    dt: float
    skin: float
    threads: int = 1
    predict_velocity: bool = True

    @property
    def grid(self) -> HexGrid:
        return hex_grid(self.hi[0] - self.lo[0], self.hi[2] - self.lo[2], self.diameter)

    @property
    def lengths(self) -> tuple[float, float]:
        """(Lx, Lz) [m] of the close-packed layer (the box's, to GEOMETRY_TOL)."""
        g = self.grid
        return g.n_rows * ROW * self.diameter, g.n_per_row * self.diameter

    @property
    def n_frozen(self) -> int:
        return self.frozen_layers * self.grid.per_layer

    @property
    def n_mobile(self) -> int:
        return self.count - self.n_frozen

    @property
    def buoyant_gravity(self) -> np.ndarray:
        """g' = (1 - rho_f / rho_s) g [m/s^2] (3,)."""
        return np.asarray(self.gravity, dtype=float) * (1.0 - self.fluid_density / self.density)

    def key(self) -> str:
        """SHA-256 (first 20 hex digits) of every field and BED_FORMAT: the cache key."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        text = json.dumps({"format": BED_FORMAT, **fields}, sort_keys=True,
                          default=lambda v: list(v) if isinstance(v, tuple) else repr(v))
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def to_dict(self) -> dict:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class Bed:
    """A settled bed: centres x [m] (N, 3), radius [m] (N,), density [kg/m^3] (N,), frozen mask (N,),
    ``y_bed`` [m] (bed top, module docstring), ``phi_bed`` [-], the solid-fraction profile
    (``profile_y`` [m], ``profile_phi`` [-]), ``info`` (settling record), ``key``, and ``path`` / ``cached``
    (the cache file, None without one; whether it was loaded from it)."""

    x: np.ndarray
    radius: np.ndarray
    density: np.ndarray
    frozen: np.ndarray
    y_bed: float
    phi_bed: float
    profile_y: np.ndarray
    profile_phi: np.ndarray
    info: dict
    key: str
    path: Path | None = None
    cached: bool = False

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def particles(self) -> dict:
        """The arrays of :func:`fesed.runs.dem_only.initial_particles` (settled grains from rest)."""
        n = self.n
        return {"x": self.x.copy(), "radius": self.radius.copy(), "density": self.density.copy(),
                "v": np.zeros((n, 3)), "omega": np.zeros((n, 3)), "frozen": self.frozen.copy()}

    def summary(self) -> dict:
        """Numbers for summary.json (``bed``)."""
        d = float(self.radius.max() * 2.0)
        return {"key": self.key, "cache_file": str(self.path) if self.path else None,
                "from_cache": self.cached, "n_particles": self.n, "n_frozen": int(self.frozen.sum()),
                "n_mobile": int((~self.frozen).sum()),
                "y_bed_m": self.y_bed, "y_bed_over_d": self.y_bed / d, "phi_bed": self.phi_bed,
                "y_bed_definition": "highest height where the 1-d-smoothed horizontal solid fraction of the "
                                    "settled grains is half its bed value",
                **self.info}


# -------------------------------------------------------------------------------------------- build
def settle(spec: BedSpec, x: np.ndarray, frozen: np.ndarray) -> tuple[np.ndarray, dict]:
    """Settle the mobile grains of ``x`` (m) under the buoyant gravity by the DEM alone (module
    docstring); returns the settled centres [m] and the record: time [s], steps, kinetic energy [J] and
    its threshold [J], settled (bool), wall seconds."""
    from fesed.dem import DEM, ContactParams, PlaneWall

    t0 = time.perf_counter()
    d = spec.diameter
    kn, e, mu, kt, tdr, wmu = spec.contact
    contact = ContactParams(kn=kn, restitution=e, friction=mu, kt=kt, tangential_damping_ratio=tdr,
                            wall_friction=wmu)
    g = spec.buoyant_gravity
    lo, hi = spec.lo, spec.hi
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="DEM time step")
        dem = DEM(x, 0.5 * d, spec.density, lo, hi, periodic=(True, False, True), contact=contact, dt=spec.dt,
                  skin=spec.skin, walls=[PlaneWall(point=lo, normal=(0.0, 1.0, 0.0))], gravity=tuple(g),
                  frozen=frozen, threads=spec.threads, predict_velocity=spec.predict_velocity)
    mass = np.where(frozen, 0.0, np.asarray(dem.mass))
    m = float(mass[~frozen][0]) if (~frozen).any() else 0.0
    threshold = spec.settle_ke * m * float(np.linalg.norm(g)) * d
    chunk = max(1, round(SETTLE_CHECK / spec.dt))
    n_max = max(1, math.ceil(spec.settle_time / spec.dt - 1e-9))
    steps, ke, settled = 0, math.inf, False
    n_mob = max(int((~frozen).sum()), 1)
    while steps < n_max:
        k = min(chunk, n_max - steps)
        dem.run(k)
        steps += k
        xs, vs = np.asarray(dem.x), np.asarray(dem.v)
        if not (np.isfinite(xs).all() and np.isfinite(vs).all()):
            raise BedError(f"the bed blew up while settling (NaN/Inf after {steps} DEM steps of "
                           f"{spec.dt:g} s)")
        ke = 0.5 * float(np.sum(mass * np.sum(vs**2, axis=1))) / n_mob  # translational: a grain
        # can keep spinning in place (no rolling resistance) long after the bed has stopped moving
        if ke < threshold:
            settled = True
            break
    ids = np.asarray(dem.ids)
    order = np.argsort(ids)
    x_out = np.ascontiguousarray(np.asarray(dem.x)[order])
    if x_out[:, 1].max() + 0.5 * d > hi[1] or x_out[:, 1].min() - 0.5 * d < lo[1] - 0.1 * d:
        raise BedError(f"settled grains reach y = [{x_out[:, 1].min():.6g}, {x_out[:, 1].max():.6g}] m, "
                       f"outside the box [{lo[1]:.6g}, {hi[1]:.6g}] m")
    info = {"settle_time_s": steps * spec.dt, "settle_steps": steps, "settle_dt_s": spec.dt,
            "kinetic_energy_per_grain_J": float(ke), "kinetic_energy_threshold_J": threshold,
            "settled": settled, "settle_wall_s": time.perf_counter() - t0}
    if not settled:
        warnings.warn(f"sheet-flow bed not settled after {steps * spec.dt:.4g} s (mean translational kinetic "
                      f"energy per grain {ke:.3g} J > {threshold:.3g} J): raise particles.bed.settle_time",
                      stacklevel=2)
    return x_out, info


def build_bed(spec: BedSpec, cache_dir: str | Path | None = None) -> Bed:
    """The settled bed of ``spec``: loaded from ``cache_dir/bed-<key>.npz`` if there, else built (frozen
    layers, pour, :func:`settle`) and saved there (atomically; None: no cache)."""
    key = spec.key()
    path = Path(cache_dir) / f"bed-{key}.npz" if cache_dir is not None else None
    if path is not None and path.is_file():
        bed = _load(path, key)
        if bed is not None:
            return bed
    grid, d = spec.grid, spec.diameter
    lx, lz = spec.lengths
    xf = frozen_positions(grid, d, spec.frozen_layers, spec.lo)
    xm = pour_positions(spec.n_mobile, spec.lo, lx, lz, d, spec.frozen_layers, spec.spacing, spec.jitter,
                        spec.seed)
    x = np.concatenate([xf, xm])
    frozen = np.zeros(len(x), dtype=bool)
    frozen[: len(xf)] = True
    x, info = settle(spec, x, frozen)
    radius = np.full(len(x), 0.5 * d)
    area = lx * lz
    y_top = float(x[:, 1].max()) + d
    py, phi = solid_fraction_profile(x, radius, area, spec.lo[1], y_top, PROFILE_BIN * d)
    y_bed, phi_bed = bed_surface(py, phi, d, frozen_top(d, spec.frozen_layers, spec.lo[1]))
    info.update(spec=spec.to_dict(), format=BED_FORMAT, n_rows=grid.n_rows, n_per_row=grid.n_per_row,
                frozen_top_m=frozen_top(d, spec.frozen_layers, spec.lo[1]),
                top_grain_m=float(x[:, 1].max()), area_m2=area)
    bed = Bed(x, radius, np.full(len(x), spec.density), frozen, y_bed, phi_bed, py, phi, info, key, path)
    if path is not None:
        _save(path, bed)
    return bed


def _save(path: Path, bed: Bed) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.stem, suffix=".tmp.npz", dir=path.parent)
    os.close(fd)
    try:
        np.savez(tmp, x=bed.x, radius=bed.radius, density=bed.density, frozen=bed.frozen,
                 y_bed=bed.y_bed, phi_bed=bed.phi_bed, profile_y=bed.profile_y, profile_phi=bed.profile_phi,
                 info=json.dumps(bed.info), key=bed.key, format=BED_FORMAT)
        os.replace(tmp, path)  # another process writing the same key writes the same bytes
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _load(path: Path, key: str) -> Bed | None:
    """The bed in ``path`` if it is intact and has this key and format, else None (rebuilt)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key or int(z["format"]) != BED_FORMAT:
                return None
            return Bed(z["x"], z["radius"], z["density"], z["frozen"].astype(bool), float(z["y_bed"]),
                       float(z["phi_bed"]), z["profile_y"], z["profile_phi"], json.loads(str(z["info"])), key,
                       path, cached=True)
    except (OSError, KeyError, ValueError):
        return None


# -------------------------------------------------------------------------------------------- scene
def fluid_density(scene) -> float:
    """rho_f [kg/m^3] of a scene: its fluid's density, else body.buoyancy_density (DEM-only scenes)."""
    fl = scene.fluid
    if fl is not None:
        return float(fl.column.rho if fl.mode == "column" else fl.channel.rho)
    return float(scene.body.buoyancy_density)


def spec_from_scene(scene) -> BedSpec:
    """The :class:`BedSpec` of a scene with ``[particles.bed]`` (validated by fesed.scene.checks)."""
    b, dom, c = scene.particles.bed, scene.domain, scene.contact
    grid = hex_grid(dom.hi[0] - dom.lo[0], dom.hi[2] - dom.lo[2], b.diameter)
    return BedSpec(
        diameter=b.diameter, density=b.density, fluid_density=fluid_density(scene),
        gravity=tuple(float(v) for v in scene.body.gravity), lo=tuple(dom.lo), hi=tuple(dom.hi),
        frozen_layers=b.frozen_layers, count=total_count(grid, b.count, b.depth), seed=b.seed,
        spacing=b.spacing, jitter=b.jitter, settle_time=b.settle_time, settle_ke=b.settle_ke,
        contact=(c.kn, c.restitution, c.friction, c.kt, c.tangential_damping_ratio, c.wall_friction),
        dt=scene.dem.dt, skin=scene.dem.skin, threads=bed_threads(scene.dem.threads),
        predict_velocity=scene.dem.predict_velocity)


def bed_threads(threads: int | str) -> int:
    """DEM threads of the bed build: a count given in the scene, but one thread for "auto", so that a
    cached bed does not depend on the machine's cores or the MPI rank count (the thread count changes the
    summation order, and so the bed and its cache key) and every built-in scene finds the beds cached
    before threads became "auto"."""
    return 1 if threads == "auto" else int(threads)


def cache_folder(cache: str, run_dir: str | Path | None) -> Path | None:
    """The cache folder of ``particles.bed.cache``: "off" -> None, "run" -> the output folder (None without
    one), else the path (relative to the working folder)."""
    if cache == CACHE_OFF:
        return None
    if cache == CACHE_RUN:
        return Path(run_dir) if run_dir is not None else None
    return Path(cache)


def bed_of(part, run_dir: str | Path | None = None) -> Bed:
    """The settled bed of a run's bed part (fesed.runs.plan.BedPart: ``spec`` and ``cache``), through its
    cache (:func:`cache_folder`; "run": ``run_dir``)."""
    return build_bed(part.spec, cache_folder(part.cache, run_dir))


def scene_bed(scene, run_dir: str | Path | None = None) -> Bed:
    """The settled bed of a scene with ``[particles.bed]``, through its cache (:func:`cache_folder`)."""
    return build_bed(spec_from_scene(scene), cache_folder(scene.particles.bed.cache, run_dir))


__all__ = ["BED_FORMAT", "Bed", "BedError", "BedSpec", "HexGrid", "bed_of", "bed_surface", "build_bed", "cache_folder",
           "fluid_density", "frozen_positions", "frozen_top", "hex_grid", "pour_height", "pour_positions",
           "scene_bed", "settle", "solid_fraction_profile", "spec_from_scene", "total_count"]
