"""PETSc options given to ``fesed run`` after the scene, e.g. ``-fesed_pressure_ksp_type cg -ksp_monitor``.

They go into PETSc's options database (``petsc4py.PETSc.Options()``) before any solver is built, so every
sub-solve reads them through its prefix when it calls ``setFromOptions`` (fesed.fluid.linear: prefixes
``fesed_momentum_``, ``fesed_pressure_``, ...; fesed.column.subsolve: ``fesed_column_momentum_``, ...).
PETSc's rules apply: a token ``-name`` is an option; the token after it is its value unless it starts with
``-`` (a negative number is a value). Options given this way win over the ``PETSC_OPTIONS`` environment
variable (read by PETSc when it starts), which works too. They are taken out of the database again when
the run ends, so a second run in the same process (tests, drivers) starts clean.
"""

from __future__ import annotations

import re
from contextlib import contextmanager

#: fesed's own one-letter switches, which are not PETSc options (``-q``, ``-v``, ``-vv``, ``-h``)
FESED_SHORT = re.compile(r"^-[qvh]+$")
_NUMBER = re.compile(r"^-?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def is_petsc_option(token: str) -> bool:
    """Whether ``token`` is a PETSc option name: one dash, then a letter (``-ksp_monitor``), and not one
    of fesed's short switches or a negative number."""
    return (len(token) > 1 and token[0] == "-" and token[1] != "-" and token[1].isalpha()
            and not FESED_SHORT.match(token))


def split_petsc_args(argv: list[str]) -> tuple[list[str], dict[str, str | None]]:
    """(fesed's arguments, PETSc options name -> value or None) of a ``fesed run`` command line."""
    rest, options = [], {}
    i = 0
    while i < len(argv):
        token = argv[i]
        if token == "--":  # everything after it is fesed's
            rest += argv[i:]
            break
        if is_petsc_option(token):
            value = None
            if i + 1 < len(argv):
                nxt = argv[i + 1]
                if not nxt.startswith("-") or _NUMBER.match(nxt):
                    value, i = nxt, i + 1
            options[token[1:]] = value
        else:
            rest.append(token)
        i += 1
    return rest, options


def format_options(options: dict[str, str | None]) -> str:
    """The options as they would be typed: ``-name value -flag``."""
    return " ".join(f"-{k}" + ("" if v is None else f" {v}") for k, v in options.items())


@contextmanager
def petsc_options(options: dict[str, str | None]):
    """While inside: ``options`` in PETSc's options database (over what was there); restored afterwards
    (fesed.fluid.linear.options_in_database with no prefix). Imports petsc4py (which starts PETSc, reading
    ``PETSC_OPTIONS``) only when there are options."""
    if not options:
        yield
        return
    from fesed.fluid.linear import options_in_database

    with options_in_database("", options):
        yield


__all__ = ["format_options", "is_petsc_option", "petsc_options", "split_petsc_args"]
