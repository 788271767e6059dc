"""Input checks shared by the model, planning and control layers."""
from __future__ import annotations

import math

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
