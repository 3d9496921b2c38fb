"""Flattening of nested checkpoint / summary states into (dotted path, leaf) pairs, and the leaf-by-leaf
comparison of two runs' final checkpoints, for the tests that restart runs (tests/checkpoint, tests/mpi).
Importable because pytest puts tests/ (conftest.py's folder) on sys.path."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

# wall-clock timers, factorisation counts (a restart refactorises the same matrix once) and NumPy's global
# random state (seeded per process; nothing draws from it during a run)
NOT_COMPARED = ("timers", "timings", "seconds", "assemblies", "rng")


def flat(tree, prefix=""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from flat(v, f"{prefix}.{k}")
    elif isinstance(tree, (list, tuple)):
        for i, v in enumerate(tree):
            yield from flat(v, f"{prefix}[{i}]")
    else:
        yield prefix, tree


def same_leaf(a, b) -> bool:
    """Arrays bit for bit (NaN equal to NaN: blank profile cells), floats with NaN equal to NaN (the
    channel's pressure-drop history), anything else with ==."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        both = isinstance(a, np.ndarray) and isinstance(b, np.ndarray)
        return both and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def checkpoint_differences(dir_a: Path, dir_b: Path, skip=()) -> tuple[list[str], int]:
    """(keys of the final checkpoints' states in two run folders that differ or are in one only, number
    of arrays compared), leaving out keys containing NOT_COMPARED or ``skip``."""
    from fesed.runs.checkpoint import latest_checkpoint, read_checkpoint

    a, b = (dict(flat(read_checkpoint(latest_checkpoint(d)).state)) for d in (dir_a, dir_b))
    skipped = NOT_COMPARED + tuple(skip)
    keep = [k for k in sorted(set(a) | set(b)) if not any(s in k for s in skipped)]
    out = [k for k in keep if k not in a or k not in b or not same_leaf(a[k], b[k])]
    return out, sum(isinstance(a.get(k), np.ndarray) for k in keep)
