"""Cross-field checks of a scene: :func:`check_scene` runs, on a type-checked scene whose derived defaults
(``contact.kt``, ``dem.skin``) are filled in, the checks of each area and returns one message per problem:
which tables a scene of its kind (DEM, fluid, coupled) may have and its name (here); thread counts
(:mod:`fesed.scene.threads`); the DEM tables (:mod:`fesed.scene.dem_checks`); the fluid
(:mod:`fesed.scene.fluid_checks`); the coupling (:mod:`fesed.scene.coupling_checks`); sheet flow
(:mod:`fesed.scene.sheetflow_checks`); the planned work (:mod:`fesed.scene.work`).

None of the checks modules imports :mod:`fesed.scene.tables` (which imports them): they receive the scene.
"""

from __future__ import annotations

import re

from fesed.scene.coupling_checks import check_coupling
from fesed.scene.dem_checks import check_dem
from fesed.scene.fluid_checks import check_fluid
from fesed.scene.sheetflow_checks import check_sheetflow
from fesed.scene.threads import check_threads
from fesed.scene.work import check_work


def check_scene(scene) -> list[str]:
    """Cross-field checks of a type-checked scene; returns one message per problem."""
    errs = _check_name(scene) + _check_tables(scene) + check_threads(scene)
    if scene.particles is not None:
        errs += check_dem(scene, sound=not errs)
    if scene.fluid is not None:
        fluid = check_fluid(scene)
        errs += fluid
        if scene.particles is not None and not (errs or fluid):
            errs += check_coupling(scene)
    errs += check_sheetflow(scene)
    if not errs:
        errs += check_work(scene)
    if scene.coupling is not None and (scene.particles is None or scene.fluid is None):
        missing = "[particles]" if scene.particles is None else "[fluid]"
        errs.append(
            f"[coupling] couples particles to a fluid, but the scene has no {missing}: remove [coupling] "
            f"or add {missing}"
        )
    return errs



def _check_tables(scene) -> list[str]:
    """A scene without particles has no DEM tables (they would be ignored)."""
    if scene.particles is not None:
        return []
    errs = [
        f"[{name}] is a DEM table, but the scene has no [particles]: remove it (a fluid-only scene takes "
        f"its geometry from [fluid]) or add [particles]"
        for name in ("domain", "contact", "dem")
        if getattr(scene, name) is not None
    ]
    if scene.walls:
        errs.append(
            "[[walls]] are DEM walls, but the scene has no [particles]: remove them or add [particles]"
        )
    for name in ("body", "measure"):
        if getattr(scene, name) != type(getattr(scene, name))():
            errs.append(
                f"[{name}] acts on particles, but the scene has no [particles]: remove it or add [particles]"
            )
    return errs


def _check_name(scene) -> list[str]:
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.\-]*", scene.name):
        return [f"name = {scene.name!r}: use letters, digits, '_', '-', '.' (it names the output folder)"]
    return []

