"""Flattening of nested checkpoint / summary states into (dotted path, leaf) pairs, for tests that compare two
runs leaf by leaf (tests/checkpoint, tests/mpi). Importable because pytest puts tests/ (conftest.py's
folder) on sys.path."""


def flat(tree, prefix=""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from flat(v, f"{prefix}.{k}")
    elif isinstance(tree, (list, tuple)):
        for i, v in enumerate(tree):
            yield from flat(v, f"{prefix}[{i}]")
    else:
        yield prefix, tree
