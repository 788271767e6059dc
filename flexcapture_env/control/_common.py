"""Shared pieces of the controllers: gain vectors, references, torque limits."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: ``reference(t) -> (position, velocity, acceleration)``, each a vector.
Reference = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


def gain_vector(value, n: int, name: str, *, allow_zero: bool = False) -> np.ndarray:
    """A per-axis gain: a scalar (same for every axis) or shape (n,), finite and > 0
    (>= 0 with ``allow_zero``); ValueError naming ``name`` otherwise."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    if allow_zero and np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0, got {arr}")
    if not allow_zero and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0, got {arr}")
    return arr


#: What a reference returns, in order (names for the error messages).
REFERENCE_LABELS = ("position", "velocity", "acceleration")


def evaluate_reference(reference: Reference, t: float, n: int,
                       what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pos, vel, acc) of ``reference(t)``, each checked to a float vector of shape (n,);
    ValueError naming ``what`` otherwise."""
    values = reference(t)
    if len(values) != len(REFERENCE_LABELS):
        raise ValueError(f"{what} reference must return (position, velocity, acceleration), "
                         f"got {len(values)} values")
    pos, vel, acc = (np.asarray(value, dtype=float) for value in values)
    shape = (n,)
    if pos.shape != shape or vel.shape != shape or acc.shape != shape:
        for label, arr in zip(REFERENCE_LABELS, (pos, vel, acc)):
            if arr.shape != shape:
                raise ValueError(f"{what} reference {label} must have shape ({n},), "
                                 f"got {arr.shape}")
    return pos, vel, acc


def constant_reference(value) -> Reference:
    """A reference holding ``value`` at rest: (value, 0, 0) at every t."""
    position = np.array(value, dtype=float)
    if position.ndim != 1:
        raise ValueError(f"reference value must be a vector, got shape {position.shape}")
    zero = np.zeros_like(position)

    def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return position.copy(), zero.copy(), zero.copy()

    return reference


class TorqueLimit:
    """Symmetric actuator saturation |tau_i| <= limit_i (None: unlimited).

    ``saturated`` tells whether the last command was clipped.
    """

    def __init__(self, limit_Nm, n: int) -> None:  # noqa: N803 - unit suffix
        self.limit_Nm = None if limit_Nm is None else gain_vector(limit_Nm, n, "torque_limit_Nm")
        self.saturated = False

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        """tau clipped to [-limit_Nm, limit_Nm] [N m] (the ufuncs of ``np.clip`` without its
        Python wrapper: the same values, NaN propagated)."""
        limit = self.limit_Nm
        if limit is None:
            self.saturated = False
            return tau
        clipped = np.minimum(np.maximum(tau, -limit), limit)
        self.saturated = bool((clipped != tau).any())
        return clipped
