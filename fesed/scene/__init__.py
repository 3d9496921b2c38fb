"""Scenes: typed tables loaded from TOML, checked once, and resolved into each part's configuration.

- the root table :class:`Scene` and its validating constructors (``tables``: ``load_scene``,
  ``Scene.replace``), the generic schema machinery (``schema``) and where scenes come from (``sources``,
  ``builtin/*.toml``);
- the tables by area: ``run_tables``, ``dem_tables``, ``fluid_tables`` (mirroring the solvers' dataclasses
  through ``mirror``), ``coupling_tables``, ``sheetflow_tables``; their derived defaults (``defaults``);
- the cross-table checks by area (``checks`` runs them: ``dem_checks``, ``fluid_checks``,
  ``coupling_checks``, ``sheetflow_checks``, ``threads``, ``work``);
- derived values: ``dem_derived``, ``fluid_config`` (the solver's configuration), ``fluid_derived``,
  ``active_terms``;
- ``coupling_config``: the coupling's configuration from ``[coupling]``.

A run resolves its scene once, at the top, into one typed part per module below it
(:func:`fesed.runs.plan.plan_run`: DEM, fluid, coupling, sheet flow, output).

The names below load their module on first use, so that importing a light submodule
(``fesed.scene.schema``) stays light.
"""

__all__ = ["Scene", "SceneError", "load_scene"]

_WHERE = {"Scene": "tables", "SceneError": "schema", "load_scene": "tables"}


def __getattr__(name: str):
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(f"fesed.scene.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'fesed.scene' has no attribute {name!r}")
