"""The structure of fesed.scene: its modules import one another without a circle (counting every import,
function-level and TYPE_CHECKING ones included), and none imports a private (_x) name of another module."""

import ast
from pathlib import Path

import fesed.scene

PACKAGE = Path(fesed.scene.__file__).parent


def _imports(path: Path) -> list[ast.ImportFrom | ast.Import]:
    return [n for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, (ast.Import, ast.ImportFrom))]


def _scene_modules_imported(path: Path) -> set[str]:
    out = set()
    for node in _imports(path):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
        if isinstance(node, ast.ImportFrom) and node.module == "fesed.scene":  # from fesed.scene import tables
            names = [f"fesed.scene.{a.name}" for a in node.names]
        out |= {n.split(".")[2] for n in names if n.startswith("fesed.scene.")}
    return out


def _graph() -> dict[str, set[str]]:
    return {p.stem: _scene_modules_imported(p) - {p.stem} for p in PACKAGE.glob("*.py") if p.stem != "__init__"}


def test_the_graph_sees_the_imports():
    graph = _graph()
    assert {"checks", "defaults", "schema", "sources"} <= graph["tables"]
    assert "tables" in graph["plan"]


def test_no_import_circle_in_fesed_scene():
    graph, done, path = _graph(), set(), []

    def visit(module):
        assert module not in path, f"import circle: {' -> '.join(path[path.index(module):] + [module])}"
        if module in done:
            return
        path.append(module)
        for other in sorted(graph.get(module, ())):
            visit(other)
        path.pop()
        done.add(module)

    for module in sorted(graph):
        visit(module)


def test_no_private_name_crosses_a_module_boundary():
    crossing = [
        f"{p.name}:{node.lineno} imports {alias.name} from {node.module}"
        for p in PACKAGE.glob("*.py")
        for node in _imports(p)
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("fesed")
        for alias in node.names
        if alias.name.startswith("_") and not alias.name.startswith("__")
    ]
    assert crossing == []
