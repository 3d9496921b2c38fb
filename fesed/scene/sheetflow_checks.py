"""The checks of ``[sheetflow]``: it belongs to a coupled scene with a bed and the wave forcing."""

from __future__ import annotations


def check_sheetflow(scene) -> list[str]:
    """[sheetflow] belongs to a coupled scene with a bed and the wave; its phases are distinct."""
    sf = scene.sheetflow
    if sf is None:
        return []
    errs, missing = [], []
    if scene.particles is None or scene.particles.bed is None:
        missing.append("[particles.bed]")
    if scene.fluid is None or scene.fluid.forcing.kind != "wave":
        missing.append('fluid.forcing.kind = "wave"')
    if missing:
        errs.append(f"[sheetflow] records the sheet flow of a coupled scene with [particles.bed] and the "
                    f"wave forcing; this scene lacks {' and '.join(missing)}: remove [sheetflow] or add them")
    if not sf.phases:
        errs.append("sheetflow.phases = []: give at least one phase t/T in [0, 1)")
    elif len(set(sf.phases)) != len(sf.phases):
        errs.append(f"sheetflow.phases = {list(sf.phases)}: each phase once")
    return errs

