"""The package's import structure: no import circles between fesed's modules (function-level imports
included, where circles used to hide), and no private name imported across modules (issue 19)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# the import name of each source folder (pyproject.toml's package-dir)
FOLDERS = {"fesed": ROOT / "fesed", "fesed.forms": ROOT / "forms", "fesed.dem": ROOT / "dem"}


def modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its own name, for its __init__)."""
    out = {}
    for prefix, folder in FOLDERS.items():
        for path in folder.rglob("*.py"):
            parts = path.relative_to(folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join((prefix,) + parts)] = path
    return out


def imports_of(name: str, path: Path, known: dict[str, Path]) -> list[tuple[str, list[str], int]]:
    """(module imported, names taken from it, line) for every import in the file, at any depth."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in known:
                    found.append((alias.name, [], node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module or ""
            if not (src == "fesed" or src.startswith("fesed.")):
                continue
            plain = []
            for alias in node.names:
                sub = f"{src}.{alias.name}"
                if sub in known:  # `from fesed.x import submodule`
                    found.append((sub, [], node.lineno))
                else:
                    plain.append(alias.name)
            if plain and src in known:
                found.append((src, plain, node.lineno))
    return found


def graph() -> dict[str, set[str]]:
    known = modules()
    edges = {m: set() for m in known}
    for name, path in known.items():
        for target, _, _ in imports_of(name, path, known):
            if target != name:
                edges[name].add(target)
    return edges


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def package_init_edges_removed(edges):
    """A package's __init__ importing its own submodules is not a circle with them: Python runs the
    __init__ first and the submodule then finds the package initialised."""
    return {m: {t for t in ts if not (m.startswith(t + ".") and t in edges)} for m, ts in edges.items()}


def test_finds_a_planted_circle():
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(edges) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circles():
    found = cycles(package_init_edges_removed(graph()))
    assert found == [], "import circles (function-level imports count): " + "; ".join(" <-> ".join(c) for c in found)


def test_no_private_names_across_modules():
    known = modules()
    bad = []
    for name, path in known.items():
        for target, names, line in imports_of(name, path, known):
            for n in names:
                if n.startswith("_") and not n.startswith("__") and target != name:
                    bad.append(f"{path.relative_to(ROOT)}:{line} imports {n} from {target}")
    assert bad == [], "private names imported across modules:\n" + "\n".join(bad)


@pytest.mark.parametrize("name", ["fesed.scene.tables", "fesed.coupling.loop", "fesed.runs.coupled"])
def test_graph_sees_the_package(name):
    # the scan must find the modules the other tests reason about, or they would pass vacuously
    edges = graph()
    assert name in edges and edges[name], f"{name}: no imports found"
