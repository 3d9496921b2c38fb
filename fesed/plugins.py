"""User code loaded before a scene: ``fesed run --plugin FILE`` (or ``fesed.load_plugin(FILE)``).

A plugin is a Python file (or an importable module name) that registers what a scene then names:

- a drag law: ``fesed.closures.register_drag_law`` (``coupling.drag``);
- a grain force: ``fesed.closures.register_grain_force`` (``coupling.grain_forces``);
- a momentum term of the VANS channel or the column: ``fesed.fluid.momentum_terms.register_momentum_term``
  (``fluid.channel.extra_terms``, ``fluid.column.extra_terms``);
- a column closure: ``fesed.column.closures.register_closure`` (``fluid.column.closure``), an SGS model of
  the channel: ``fesed.fluid.sgs_models.register_closure`` (``fluid.channel.sgs.model``).

Plugins are loaded before the scene is read, so its names validate against the registries; under mpirun
every rank loads them. A run records its plugins in ``OUT/plugins.json`` (files by absolute path), and
``fesed run --restart OUT`` loads them again unless ``--plugin`` is given.
"""
from __future__ import annotations

import importlib
import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType


class PluginError(ValueError):
    """A plugin that cannot be found or that failed while loading (names the plugin)."""


def _is_file(spec: str) -> bool:
    """A plugin given as a file (a .py path or an existing path), not a module name."""
    return spec.endswith(".py") or Path(spec).exists()


def load_plugin(spec: str | Path) -> ModuleType:
    """Import the plugin ``spec``: a path to a .py file, or a module name on sys.path. Raises
    :class:`PluginError` naming it if it is missing or raises while it loads (the cause is chained)."""
    text = str(spec)
    path = Path(text)
    if _is_file(text):
        if not path.is_file():
            raise PluginError(f"--plugin {text}: no such file")
        name = f"fesed_plugin_{path.stem}"
        loader_spec = importlib.util.spec_from_file_location(name, path.resolve())
        if loader_spec is None or loader_spec.loader is None:
            raise PluginError(f"--plugin {text}: not a Python file")
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[name] = module  # so that dataclasses and pickling inside it find their module
        try:
            loader_spec.loader.exec_module(module)
        except Exception as e:
            sys.modules.pop(name, None)
            raise PluginError(f"--plugin {text}: {type(e).__name__} while loading it: {e}") from e
        return module
    try:
        return importlib.import_module(text)
    except ModuleNotFoundError as e:
        if e.name == text:
            raise PluginError(f"--plugin {text}: no such file or importable module") from e
        raise PluginError(f"--plugin {text}: {type(e).__name__} while loading it: {e}") from e
    except Exception as e:
        raise PluginError(f"--plugin {text}: {type(e).__name__} while loading it: {e}") from e


PLUGINS_FILE = "plugins.json"


def record_plugins(run_dir: Path, specs) -> None:
    """Write ``run_dir/plugins.json``: the plugins of the run, files by absolute path."""
    names = [str(Path(s).resolve()) if _is_file(str(s)) else str(s) for s in specs]
    (Path(run_dir) / PLUGINS_FILE).write_text(json.dumps(names, indent=1) + "\n")


def recorded_plugins(run_dir: str | Path) -> list[str]:
    """The plugins a run in ``run_dir`` recorded (none: [])."""
    path = Path(run_dir) / PLUGINS_FILE
    try:
        names = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    return [str(n) for n in names] if isinstance(names, list) else []


__all__ = ["PLUGINS_FILE", "PluginError", "load_plugin", "record_plugins", "recorded_plugins"]
