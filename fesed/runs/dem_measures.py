"""Measurements at the end of a DEM-only run: the bed slab (solid fraction, contacts) and the collision of two
spheres (restitution, contact time), against LAMMPS's bed.in and the analytic spring-dashpot."""

from __future__ import annotations

from types import ModuleType

import numpy as np

from fesed import parallel
from fesed.runs.dem_build import engine_module
from fesed.dem.params import contact_time
from fesed.scene.tables import Scene


class CollisionProbe:
    """Restitution |v_n after| / |v_n before| and duration of the first contact of the only two particles.

    Contact start and end times are interpolated linearly between steps where the gap (centre distance
    minus the sum of radii, m) changes sign; v_n (m/s) is the relative velocity along the line of centres.
    """

    def __init__(self, dem):
        self.t_start = self.t_end = self.v_after = None
        self._prev = (dem.time, *self._gap_and_vn(dem))
        self.v_before = self._prev[2]
        m = parallel.gather_particles(dem, {"mass": dem.mass}, root_only=False)["mass"]
        self.m_eff = float(m[0] * m[1] / (m[0] + m[1]))
        r = parallel.gather_particles(dem, {"radius": dem.radius}, root_only=False)["radius"]
        self.r_eff = float(r[0] * r[1] / (r[0] + r[1]))

    @staticmethod
    def _gap_and_vn(dem) -> tuple[float, float]:
        a = parallel.gather_particles(dem, {"x": dem.x, "v": dem.v, "radius": dem.radius}, root_only=False)
        i, j = np.argsort(a["ids"])[:2]
        x, v, r = a["x"], a["v"], a["radius"]
        dx = x[j] - x[i]
        dist = float(np.linalg.norm(dx))
        return dist - float(r[i] + r[j]), float(np.dot(v[j] - v[i], dx / dist))

    @property
    def done(self) -> bool:
        return self.t_end is not None

    def after_step(self, dem) -> None:
        t0, gap0, _ = self._prev
        t = dem.time
        gap, vn = self._gap_and_vn(dem)
        if self.t_start is None and gap < 0 <= gap0:
            self.t_start = t0 + (t - t0) * gap0 / (gap0 - gap)
        elif self.t_start is not None and self.t_end is None and gap >= 0 > gap0:
            self.t_end, self.v_after = t0 + (t - t0) * -gap0 / (gap - gap0), vn
        self._prev = (t, gap, vn)

    def result(self, scene: Scene) -> dict:
        c = scene.contact
        e_in = c.restitution
        if c.law == "hertz-mindlin":
            # the viscoelastic dashpot's e and t_c at the measured approach speed (fesed.dem.hertz)
            from fesed.dem import hertz

            e_star = hertz.effective_modulus(c.youngs_modulus, c.poisson_ratio)
            e_in, t_c = hertz.head_on(e_star, self.r_eff, self.m_eff, c.restitution, c.impact_speed,
                                      abs(self.v_before))
        else:
            t_c = contact_time(c.kn, self.m_eff, e_in)
        out = {
            "restitution_input": e_in,
            "contact_time_analytic_s": t_c,
            "approach_speed": abs(self.v_before),
            "restitution": None,
            "contact_time_s": None,
        }
        if self.done:
            e = abs(self.v_after) / abs(self.v_before)
            tc = self.t_end - self.t_start
            out.update(
                restitution=e,
                contact_time_s=tc,
                restitution_rel_error=e / e_in - 1.0,
                contact_time_rel_error=tc / t_c - 1.0,
                separation_speed=abs(self.v_after),
            )
        return out


def measure_slab(dem, scene: Scene, engine: ModuleType | None = None) -> dict:
    """Solid fraction and mean pair contacts per grain of the grains with ylo < y < yhi (bed.in's slab)."""
    ylo, yhi = scene.measure.slab
    a = parallel.gather_particles(dem, {"x": dem.x, "radius": dem.radius, "counts": dem.contact_counts()},
                                  root_only=False)  # all particles on every rank (collective)
    x, radius, counts = a["x"], a["radius"], a["counts"]
    area = (scene.domain.hi[0] - scene.domain.lo[0]) * (scene.domain.hi[2] - scene.domain.lo[2])
    inside = (x[:, 1] > ylo) & (x[:, 1] < yhi)
    return {
        "ylo": ylo,
        "yhi": yhi,
        "n_particles": int(inside.sum()),
        "solid_fraction": float(engine_module(engine).slab_solid_fraction(x, radius, ylo, yhi, area)),
        "mean_contacts": float(counts[inside].mean()) if inside.any() else float("nan"),
    }


__all__ = ["CollisionProbe", "measure_slab"]
