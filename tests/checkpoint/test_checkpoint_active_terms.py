"""The active terms and models (fesed.scene.active_terms): printed once at start-up and kept in summary.json
``active``, for a DEM-only, a fluid-only and a coupled scene; each entry is checked against the scene and
against the objects the run actually builds from it (engine flags, coupling configuration)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fesed.scene.active_terms import active_terms, format_active_terms
from fesed.cli import main
from fesed.scene.tables import load_scene

SMALL_BED = ["particles.lattice.counts=[6,4,4]", "run.t_end=0.001", "run.output_every=0.001"]


def run_and_read(scene, overrides, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["run", scene, "--out", str(out), "--no-progress"] + [a for o in overrides for a in ("--set", o)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    return json.loads((out / "summary.json").read_text())["active"], printed


def test_dem_scene_lists_its_contact_terms(tmp_path, capsys):
    active, printed = run_and_read("bed-settle", SMALL_BED, tmp_path, capsys)
    assert printed.count("active terms and models:") == 1
    assert "fluid      off" in printed and "friction mu = 0.4, walls 0.4 (tangential history)" in printed
    assert "buoyancy (reduced gravity)" in printed and "periodic x, z" in printed
    expected = {"kind": "dem", "fluid": False, "fluid_mode": None, "particles": 96, "drag": None,
                "lift": False, "pressure_gradient": False, "added_mass": False, "lubrication": False,
                "rotation": True, "friction": True, "walls": 1, "periodic_axes": ["x", "z"],
                "buoyancy": "reduced gravity", "averaging": None, "implicit_drag": False,
                "gravity": [0.0, -9.81, 0.0]}
    assert {k: active[k] for k in expected} == expected

    from fesed.runs.dem_only import build_dem

    scene = load_scene("bed-settle", SMALL_BED)
    dem = build_dem(scene)
    assert dem.tangential == active["friction"] and len(dem.walls) == active["walls"]
    assert [a for a, p in zip("xyz", dem.periodic) if p] == active["periodic_axes"]
    assert dem.gravity[1] == pytest.approx(-9.81 * (1 - 1000 / 2650))  # the reduced gravity it reports
    assert dem._f_ext is None  # and no external buoyancy force


def test_dem_scene_without_friction_has_no_history_or_rotation(tmp_path, capsys):
    overrides = ["contact.friction=0", "contact.wall_friction=0"]
    active, printed = run_and_read("two-sphere-collision", overrides, tmp_path, capsys)
    assert active["friction"] is False and active["rotation"] is False
    assert active["walls"] == 0 and active["periodic_axes"] == [] and active["gravity"] is None
    assert active["buoyancy"] is None and "no friction (no tangential history)" in printed
    assert "no gravity" in printed

    from fesed.runs.dem_only import build_dem

    dem = build_dem(load_scene("two-sphere-collision", overrides))
    assert dem.tangential is False and dem._shear.shape == (0, 3)  # no history is kept


def test_mixed_densities_make_buoyancy_an_external_force():
    mixed = ["particles.list[1].density=1500", "body.buoyancy_density=1000"]
    assert active_terms(load_scene("two-sphere-collision", mixed))["buoyancy"] is None  # no gravity
    scene = load_scene("two-sphere-collision", [*mixed, "body.gravity=[0, -9.81, 0]"])
    assert active_terms(scene)["buoyancy"] == "external force"

    from fesed.runs.dem_only import build_dem

    dem = build_dem(scene)
    assert np.any(dem.f_ext != 0)  # the engine holds it as f_ext, as the list says


def test_fluid_scene_lists_its_models(tmp_path, capsys):
    active, printed = run_and_read("stokes-layer-1dv", ["run.t_end=0.05", "run.output_every=0.025"], tmp_path,
                                   capsys)
    assert active["kind"] == "fluid" and active["fluid"] is True and active["fluid_mode"] == "column"
    assert active["closure"] == "laminar" and active["turbulence"] == "laminar"
    assert active["particles"] == 0 and active["drag"] is None and active["averaging"] is None
    assert active["periodic_axes"] == ["x", "z"] and active["fluid_dt"] == 0.025
    assert "fluid      column (1DV, 100 cells, P2 (u)" in printed and "particles  none" in printed

    les = active_terms(load_scene("channel-les"))
    assert les["turbulence"].startswith("k-omega (Wilcox 2006")
    channel = active_terms(load_scene("stokes-layer"))
    assert channel["fluid_mode"] == "channel" and channel["sgs_model"] == "none"
    assert channel["periodic_axes"] == ["x"] and channel["dimension"] == 2


def test_coupled_scene_lists_forces_and_averaging(tmp_path, capsys):
    active, printed = run_and_read("fluidized-bed", ["run.t_end=0.0008", "run.output_every=0.0004"], tmp_path,
                                   capsys)
    expected = {"kind": "coupled", "fluid": True, "fluid_mode": "column", "closure": "laminar",
                "particles": 320, "drag": "syamlal-obrien", "lift": False, "pressure_gradient": True,
                "buoyancy": "fluid force", "added_mass": False, "lubrication": False, "implicit_drag": False,
                "velocity_gradient_at_particles": False, "friction": True, "rotation": True, "walls": 1,
                "periodic_axes": ["x", "z"]}
    assert {k: active[k] for k in expected} == expected
    assert active["averaging"] == {"fields": ["eps_s", "eps_f", "particle_flux", "force_density"],
                                   "bandwidth_m": 8.1e-4, "steps": 6, "eps_s_cap": 0.7}
    assert "drag syamlal-obrien; pressure gradient; off: lift, added mass, lubrication" in printed
    assert "drag explicit" in printed


def test_coupled_list_matches_the_simulation_it_builds():
    overrides = ["coupling.drag=di-felice", "coupling.lift=true", "coupling.added_mass=true",
                 "coupling.implicit_drag=true", "coupling.buoyancy=false", "contact.friction=0",
                 "contact.wall_friction=0"]
    scene = load_scene("settling-grain", overrides)
    active = active_terms(scene)
    from fesed.runs.coupled import build_simulation

    sim = build_simulation(scene)
    fc = sim.config.forces
    assert active["drag"] == fc.drag == "di-felice"
    assert active["lift"] is fc.lift is True and active["velocity_gradient_at_particles"] is True
    assert active["added_mass"] is fc.added_mass is True
    assert active["pressure_gradient"] is fc.pressure_gradient is True
    assert active["buoyancy"] is None and "buoyancy" not in fc.enabled
    assert active["lubrication"] is fc.lubrication is False
    assert active["implicit_drag"] is True and sim.implicit_axes == (0,)
    assert active["averaging"]["fields"][-2:] == ["beta", "beta_U_s"]
    assert active["averaging"]["bandwidth_m"] == sim.averager.params.bandwidth
    assert active["averaging"]["steps"] == sim.averager.params.steps
    assert active["friction"] is sim.dem.tangential is False
    assert active["particles"] == sim.dem.n == 1


def test_sheetflow_bed_counts_its_grains():
    # The bed's count follows from the box (rows x columns x depth): 24 x 10 x 15 = 3600 for case 2 small.
    active = active_terms(load_scene("sheetflow-case2-small"))
    assert active["particles"] == 3600
    assert "particles  3600; rotation on" in format_active_terms(active)
