"""Named user momentum terms: the registry behind ``fluid.channel.extra_terms`` and
``fluid.column.extra_terms``, so that a scene run from the command line can use a term a researcher wrote.

A term is a callable ``term(c: fesed.forms.terms.MomentumTermInputs) -> ufl.Form`` (a momentum source per
unit mass of fluid, tested with ``c.v``; see fesed.forms.terms). Registered by name, e.g. in a file given
to ``fesed run --plugin FILE``::

    import ufl
    from fesed.fluid.momentum_terms import register_momentum_term

    def push(c):                                    # 0.01 m/s^2 along x
        return ufl.inner(ufl.as_vector([0.01, 0.0, 0.0]), c.v) * c.dx

    register_momentum_term("push", push)

and named in the scene (``[fluid.channel] extra_terms = ["push"]``). The solver adds the named terms to
the ones passed as ``extra_terms=`` in Python. Nothing here imports UFL (the scene layer checks names).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

MOMENTUM_TERMS: dict[str, Callable] = {}


def register_momentum_term(name: str, term: Callable, *, replace: bool = False) -> Callable:
    """Register ``term`` under ``name``; ValueError if the name is taken (unless ``replace``)."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"register_momentum_term: name = {name!r}: a non-empty string")
    if not callable(term):
        raise ValueError(f"register_momentum_term({name!r}): {term!r} is not callable "
                         "(expected (MomentumTermInputs) -> ufl.Form)")
    if name in MOMENTUM_TERMS and not replace:
        raise ValueError(f"momentum term {name!r} is already registered (pass replace=True to override)")
    MOMENTUM_TERMS[name] = term
    return term


def unregister_momentum_term(name: str) -> None:
    MOMENTUM_TERMS.pop(name, None)


def check_term_names(owner: str, names) -> None:
    """ValueError naming ``owner``.extra_terms, the bad entry and the registered names."""
    if not isinstance(names, (tuple, list)) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{owner}.extra_terms = {names!r}: give a list of registered momentum-term names")
    for n in names:
        if n not in MOMENTUM_TERMS:
            known = ", ".join(sorted(MOMENTUM_TERMS)) or "none yet"
            raise ValueError(f"{owner}.extra_terms: {n!r} is not a registered momentum term (registered: "
                             f"{known}; register one with fesed.fluid.momentum_terms.register_momentum_term, "
                             "e.g. from a file given to fesed run --plugin)")


def named_terms(names: Sequence[str], given=None) -> tuple:
    """The registered terms of ``names`` followed by the callables ``given`` (the Python argument)."""
    return tuple(MOMENTUM_TERMS[n] for n in names) + tuple(given or ())


__all__ = ["MOMENTUM_TERMS", "check_term_names", "named_terms", "register_momentum_term",
           "unregister_momentum_term"]
