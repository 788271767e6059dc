"""Input checks shared by the model, planning and control layers."""
from __future__ import annotations

import numpy as np


def as_finite_vector(value, n: int, name: str) -> np.ndarray:
    """``value`` as a contiguous finite float vector of shape (n,), else a ValueError naming ``name``."""
    arr = np.ascontiguousarray(value, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinity: {arr}")
    return arr
