"""Scene.replace: the Python route to ``--set``, with the same validation and the same messages."""

import pytest

from fesed.scene.tables import SceneError, load_scene


def _errors(call) -> list[str]:
    with pytest.raises(SceneError) as e:
        call()
    return e.value.errors


def test_replace_equals_set_and_returns_a_new_scene():
    scene = load_scene("bed-settle")
    t_end = scene.run.t_end / 2
    new = scene.replace("run.t_end", t_end)
    assert new == load_scene("bed-settle", [f"run.t_end={t_end!r}"])
    assert new.run.t_end == t_end and scene.run.t_end == 2 * t_end  # the original is untouched
    both = scene.replace({"run.t_end": t_end, "contact.friction": 0.25})
    assert both == load_scene("bed-settle", [f"run.t_end={t_end!r}", "contact.friction=0.25"])
    assert both.contact.friction == 0.25 and both.run.t_end == t_end


def test_replace_resolves_derived_defaults_again():
    # kn doubled with kt removed: kt follows as 2/7 kn, as in a scene file without kt
    scene = load_scene("bed-settle")
    kn = 2 * scene.contact.kn
    kept = scene.replace("contact.kn", kn)
    derived = scene.replace({"contact.kn": kn, "contact.kt": None})
    assert kept.contact.kt == scene.contact.kt
    assert derived.contact.kt == 2.0 / 7.0 * kn
    # a smaller grain with the skin left to its default: 0.2 d_max of the new grain
    smaller = scene.replace({"particles.lattice.diameter": 2.5e-4, "dem.skin": None})
    assert smaller.dem.skin == 0.2 * 2.5e-4 != scene.dem.skin


def test_bad_value_is_refused_with_key_value_and_range_as_set_does():
    scene = load_scene("bed-settle")
    errs = _errors(lambda: scene.replace("contact.restitution", 2.0))
    assert errs == _errors(lambda: load_scene("bed-settle", ["contact.restitution=2.0"]))
    assert errs == ["contact.restitution = 2 is outside the allowed range (0, 1] (dimensionless)"]


def test_unknown_key_names_the_nearest_one():
    scene = load_scene("bed-settle")
    errs = _errors(lambda: scene.replace({"contact.restitutio": 0.5}))
    (set_err,) = _errors(lambda: load_scene("bed-settle", ["contact.restitutio=0.5"]))
    assert errs == [set_err.removeprefix("--set ")]
    assert "did you mean 'contact.restitution'?" in errs[0]


def test_cross_table_violation_is_caught():
    # a stiffer spring shortens the contact time below 20 DEM steps: the dt guard of fesed.scene.dem_checks
    scene = load_scene("bed-settle")
    kn = 100 * scene.contact.kn
    errs = _errors(lambda: scene.replace("contact.kn", kn))
    assert errs == _errors(lambda: load_scene("bed-settle", [f"contact.kn={kn!r}"]))
    assert len(errs) == 1
    assert errs[0].startswith(f"dem.dt = {scene.dem.dt:.6g} is outside the allowed range (0, ")
    assert "t_c/20" in errs[0]


def test_replace_of_a_table_and_wrong_calls():
    scene = load_scene("bed-settle")
    moved = scene.replace("walls[0].point", (0.0, -0.001, 0.0))
    assert moved.walls[0].point == (0.0, -0.001, 0.0)
    assert _errors(lambda: scene.replace("walls[5].point", (0.0, 0.0, 0.0))) == [
        "walls[5].point: 'walls' has 1 entries, so [5] does not exist"]
    with pytest.raises(TypeError):
        scene.replace("run.t_end")
