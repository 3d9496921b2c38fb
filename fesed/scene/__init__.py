"""Scenes: typed tables loaded from TOML (``tables``), the cross-table checks and derived values
(``checks``), the schema machinery (``schema``), the active-terms listing and the built-in scenes
(``builtin/*.toml``).

``Scene``, ``SceneError`` and ``load_scene`` load ``tables`` on first use, so that importing a light
submodule (``fesed.scene.schema``) stays light.
"""

__all__ = ["Scene", "SceneError", "load_scene"]


def __getattr__(name: str):
    if name in __all__:
        from fesed.scene import tables

        return getattr(tables, name)
    raise AttributeError(f"module 'fesed.scene' has no attribute {name!r}")
