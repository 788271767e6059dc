"""Compiled twin of ``ObservationLayout.scale`` for one observation row (the single env's step).

``observation.ObservationLayout.scale`` with ``observation.finish`` is the readable law: obs =
raw * inv_scale (+ (noise_std * n) * noisy), NaN -> 0, clipped to +-bound, float32. numpy's
per-call overhead makes those ~10 small array operations ~5 us per step of a 37-entry row; this
loop does the same arithmetic in the same order (so the same float64 values and the same float32
rounding) in one call. The noise n is drawn by the caller from the env's generator exactly as
``scale`` draws it (``standard_normal(raw.shape)``), so seeding stays bitwise reproducible.
``tests/test_env.py::test_compiled_observation_scaling_equals_the_layouts`` holds the two equal.
"""
from __future__ import annotations

from numba import njit


@njit(cache=True)
def scale_row(raw, inv_scale, noisy, noise_std, noise, bound, out):
    """``out`` (float32) = ``ObservationLayout.scale(raw, noise_std, rng)`` with rng's draw
    ``noise`` (ignored when noise_std is 0); ``noisy`` the layout's mask as 0.0 / 1.0."""
    for k in range(raw.shape[0]):
        v = raw[k] * inv_scale[k]
        if noise_std > 0.0:
            v = v + (noise_std * noise[k]) * noisy[k]
        if v != v:  # NaN (numpy: maximum/minimum keep it, then it is set to 0)
            v = 0.0
        else:
            v = min(max(v, -bound), bound)
        out[k] = v
