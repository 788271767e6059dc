"""Input checks shared by the model, planning and control layers."""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np


def as_finite_vector(value, n: int, name: str) -> np.ndarray:
    """``value`` as a contiguous finite float vector of shape (n,), else a ValueError naming ``name``."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (n,) and value.flags.c_contiguous:
        arr = value  # the hot path (the simulator's own state): no conversion
    else:
        arr = np.ascontiguousarray(value, dtype=float)
        if arr.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    # a finite sum proves every entry finite (NaN and inf propagate); only an overflowing sum of
    # huge finite entries needs the element-wise check (the sum of the Python floats: a third of
    # np.add.reduce's call overhead on these short vectors)
    total = sum(arr.tolist())
    if not math.isfinite(total) and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinity: {arr}")
    return arr


def overridden_numbers(defaults: Mapping[str, float], overrides: Mapping[str, float] | None, *, kwarg: str,
                       item: str, value: str, valid: str, positive: bool, note: str = "") -> dict[str, float]:
    """``defaults`` updated by ``overrides`` (a partial dict option such as ``reward_weights``);
    ValueError naming ``kwarg`` for a non-dict, an unknown key (listing the ``valid`` ones) or a
    value that is not finite and >= 0 (``positive``: > 0), ``note`` appended to that message."""
    out = dict(defaults)
    if overrides is None:
        return out
    if not isinstance(overrides, Mapping):
        raise ValueError(f"{kwarg} must be a dict of {item} -> {value}, got {type(overrides).__name__}")
    for key, raw in overrides.items():
        if key not in out:
            raise ValueError(f"{kwarg}: unknown {item} {key!r}; {valid}: {', '.join(defaults)}")
        try:
            number = float(raw)
        except (TypeError, ValueError):
            raise ValueError(f"{kwarg}[{key!r}] must be a number, got {raw!r}") from None
        if not math.isfinite(number) or number < 0 or (positive and number == 0):
            raise ValueError(f"{kwarg}[{key!r}] must be finite and {'>' if positive else '>='} 0{note}, got {raw!r}")
        out[key] = number
    return out
