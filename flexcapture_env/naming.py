"""The project's one "did you mean" hint for unknown names in error messages.

Every place that rejects a name (config keys, env keyword arguments, env ids, algorithms,
hyperparameters) words the suggestion the same way, through :func:`did_you_mean`::

    >>> did_you_mean("residual_scal", ["residual_scale", "action_mode"])
    " (did you mean 'residual_scale'?)"
    >>> quote_with_hints(["lerning_rate", "zzz"], ["learning_rate", "gamma"])
    "'lerning_rate' (did you mean 'learning_rate'?), 'zzz'"

The suggestion is the closest choice by :func:`difflib.get_close_matches` (ratio >= ``CUTOFF``);
no suggestion when nothing is that close or the name is not a string.
"""
from __future__ import annotations

import difflib
from collections.abc import Iterable

#: minimum difflib similarity ratio (0..1) of a suggestion (difflib's own default)
CUTOFF = 0.6


def closest(name: object, choices: Iterable[str]) -> str | None:
    """The choice closest to ``name``, or None (no string choice is at least ``CUTOFF`` similar)."""
    if not isinstance(name, str):
        return None
    found = difflib.get_close_matches(name, [c for c in choices if isinstance(c, str)], n=1, cutoff=CUTOFF)
    return found[0] if found else None


def did_you_mean(name: object, choices: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` for the closest choice ``x`` to ``name``, else ``""``."""
    match = closest(name, choices)
    return f" (did you mean {match!r}?)" if match is not None else ""


def quote_with_hints(names: Iterable[object], choices: Iterable[str]) -> str:
    """``"'a' (did you mean 'b'?), 'c'"``: each of ``names`` quoted, with its hint."""
    choices = list(choices)
    return ", ".join(f"{n!r}{did_you_mean(n, choices)}" for n in names)
